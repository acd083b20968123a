"""Train the hand detector on `avi-ht detector-dataset` shards, choose its presence threshold on the
validation subject, export it to ONNX, and score it once on the test subject (docs/detector.md).

    python -m avi_ht.train_detector --data out/detector-dataset --out models --epochs 12

Writes models/hand_detector.onnx, its card models/hand_detector.md, models/reference/hand_detector.npz
(an input and ONNX Runtime's output, which tests/detector.rs holds the daemon to) and the run's
metrics to models/eval/hand_detector.json.
"""

import argparse
import hashlib
import json
import time
from pathlib import Path

import numpy as np
import onnx
import onnxruntime as ort
import torch

from . import detector as Det
from .constants import DETECTOR_GRID_H, DETECTOR_GRID_W, DETECTOR_HEIGHT, DETECTOR_KEYPOINTS, DETECTOR_WIDTH

NAME = "hand_detector"
DETECTOR_CONTRACT = "1"
OPSET = 17
KEYPOINT_NAMES = ["wrist", "index_knuckle", "middle_knuckle", "little_knuckle"]


DATASET_FORMAT = "avi-ht-detector-shards/2"


def load_split(data: Path, split: str):
    """Every view of the split's shards, with a label per hand side (a view may show both hands):
    images [N, 1, H, W] u8, present [N, 2], cell [N, 2, 2], keypoints [N, 2, K, 2], two_hands [N]
    (the session had both hands), activity [N], distractors [N]."""
    manifest = json.loads((data / "manifest.json").read_text())
    if manifest.get("format") != DATASET_FORMAT:
        raise SystemExit(f"{data}: shards of format {manifest.get('format')!r}, this trainer reads {DATASET_FORMAT!r} "
                         f"(regenerate them with `avi-ht detector-dataset -o {data}`)")
    parts = {k: [] for k in ("images", "present", "cell", "keypoints", "two_hands", "activity", "distractors")}
    for shard in manifest["shards"]:
        if shard["split"] != split:
            continue
        z = np.load(data / shard["file"])
        n = z["images"].shape[0]
        parts["images"].append(z["images"].reshape(n * 2, 1, DETECTOR_HEIGHT, DETECTOR_WIDTH))
        parts["present"].append(z["present"].reshape(n * 2, 2))
        parts["cell"].append(z["cell"].reshape(n * 2, 2, 2).astype(np.int64))
        parts["keypoints"].append(z["keypoints"].reshape(n * 2, 2, len(DETECTOR_KEYPOINTS), 2))
        parts["two_hands"].append(np.repeat(z["two_hands"], 2))
        parts["activity"].append(np.repeat(z["activity"], 2))
        parts["distractors"].append(np.repeat(z["distractors"], 2))
    if not parts["images"]:
        raise SystemExit(f"{data}: no shards of the {split} split (run `avi-ht detector-dataset -o {data}`)")
    return {k: np.concatenate(v) for k, v in parts.items()}


def photometric(images: torch.Tensor, gen: torch.Generator) -> torch.Tensor:
    """Exposure gain, gamma and sensor noise, per view (the cameras' auto-exposure and noise vary)."""
    b = images.shape[0]
    gain = torch.empty(b, 1, 1, 1).uniform_(0.6, 1.5, generator=gen)
    gamma = torch.empty(b, 1, 1, 1).uniform_(0.75, 1.3, generator=gen)
    noise = torch.randn(images.shape, generator=gen) * torch.empty(b, 1, 1, 1).uniform_(0.0, 0.03, generator=gen)
    return ((images.clamp(min=1e-4) ** gamma) * gain + noise).clamp(0, 1)


def run_batches(model, images_u8, batch=256):
    model.eval()
    outs = []
    with torch.no_grad():
        for i in range(0, len(images_u8), batch):
            outs.append(model(torch.from_numpy(images_u8[i:i + batch]).float() / 255.0).numpy())
    return np.concatenate(outs)


def auc(scores_pos: np.ndarray, scores_neg: np.ndarray) -> float:
    """Area under the ROC curve: the chance a random positive scores above a random negative."""
    if len(scores_pos) == 0 or len(scores_neg) == 0:
        return float("nan")
    s = np.concatenate([scores_pos, scores_neg])
    ranks = s.argsort().argsort().astype(np.float64) + 1
    return float((ranks[:len(scores_pos)].sum() - len(scores_pos) * (len(scores_pos) + 1) / 2)
                 / (len(scores_pos) * len(scores_neg)))


def metrics(out: np.ndarray, split: dict, threshold: float | None = None) -> dict:
    """Per view: a hand anywhere against none (the best presence of either side), and per hand
    shown (view, side): its side's presence, and its keypoints read at that side's best cell."""
    presence, keypoints = Det.decode(out)
    score = presence.max(axis=1)
    any_hand = split["present"].max(axis=1) == 1
    views, sides = np.nonzero(split["present"] == 1)  # every hand shown
    result = {"views": int(len(score)), "views_with_hand": int(any_hand.sum()),
              "hands_shown": int(len(views)),
              "views_with_two_hands": int((split["present"].sum(axis=1) == 2).sum()),
              "presence_auc": auc(score[any_hand], score[~any_hand])}
    if threshold is not None:
        result["threshold"] = threshold
        result["false_positive_rate"] = float((score[~any_hand] >= threshold).mean())
        result["recall"] = float((presence[views, sides] >= threshold).mean())
        two = split["present"][views].sum(axis=1) == 2
        result["recall_two_hands_in_view"] = float((presence[views[two], sides[two]] >= threshold).mean()) \
            if two.any() else float("nan")
        distractor_views = (~any_hand) & (split["distractors"] > 0)
        result["false_positive_rate_with_distractors"] = float((score[distractor_views] >= threshold).mean()) \
            if distractor_views.any() else float("nan")
    # Side: the hand's own side scores above the other side in views with only that hand.
    alone = split["present"][views].sum(axis=1) == 1
    result["side_accuracy"] = float((presence[views[alone], sides[alone]] > presence[views[alone], 1 - sides[alone]]).mean())
    kp = keypoints[views, sides]
    err = np.linalg.norm(kp - split["keypoints"][views, sides], axis=-1)  # detector pixels
    result["keypoint_error_px_p50"] = {n: float(np.median(err[:, k])) for k, n in enumerate(KEYPOINT_NAMES)}
    result["keypoint_error_px_p95"] = {n: float(np.percentile(err[:, k], 95)) for k, n in enumerate(KEYPOINT_NAMES)}
    return result


def choose_threshold(out: np.ndarray, split: dict, max_fpr: float) -> float:
    """The lowest presence threshold whose false-positive rate on the split's no-hand views is at most
    `max_fpr` (a hand shown when there is none is what a user sees; a missed one costs a frame)."""
    presence, _ = Det.decode(out)
    neg = np.sort(presence.max(axis=1)[split["present"].max(axis=1) == 0])
    if len(neg) == 0:
        return 0.5
    k = int(np.floor((1 - max_fpr) * len(neg)))
    return float(min(max(neg[min(k, len(neg) - 1)] + 1e-6, 0.05), 0.95))


def train(args):
    torch.manual_seed(args.seed)
    gen = torch.Generator().manual_seed(args.seed)
    torch.set_num_threads(args.threads)
    train_set, val_set = load_split(args.data, "train"), load_split(args.data, "val")
    print(f"train views {len(train_set['present'])} ({train_set['present'].max(axis=1).mean():.2f} with a hand, "
          f"{(train_set['present'].sum(axis=1) == 2).mean():.2f} with two), val views {len(val_set['present'])}",
          flush=True)
    model = Det.HandDetector()
    opt = torch.optim.AdamW(model.parameters(), lr=args.lr, weight_decay=1e-4)
    n = len(train_set["images"])
    steps = args.epochs * (n // args.batch)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=args.lr, total_steps=steps, pct_start=0.15)
    tensors = {k: torch.from_numpy(v) for k, v in train_set.items()}
    best, best_state, started, step = -1.0, None, time.time(), 0
    for epoch in range(args.epochs):
        model.train()
        order = torch.randperm(n, generator=gen)
        totals = np.zeros(3)
        for i in range(n // args.batch):
            b = order[i * args.batch:(i + 1) * args.batch]
            images = photometric(tensors["images"][b].float() / 255.0, gen)
            batch = (images, tensors["present"][b].float(), tensors["cell"][b], tensors["keypoints"][b])
            if torch.rand(1, generator=gen).item() < 0.5:
                batch = Det.flip_views(*batch)
            total, pres, off = Det.loss(model(batch[0]), *batch[1:])
            opt.zero_grad()
            total.backward()
            opt.step()
            sched.step()
            step += 1
            totals += (total.item(), pres, off)
            if (i + 1) % 50 == 0:
                el = time.time() - started
                print(f"  epoch {epoch + 1} step {i + 1}/{n // args.batch}: loss {totals[0] / (i + 1):.4f} "
                      f"(presence {totals[1] / (i + 1):.4f}, offsets {totals[2] / (i + 1):.4f}); "
                      f"{el:.0f} s, about {el / step * (steps - step):.0f} s left", flush=True)
        val = metrics(run_batches(model, val_set["images"]), val_set)
        score = val["presence_auc"] - 0.01 * val["keypoint_error_px_p50"]["wrist"]
        print(f"epoch {epoch + 1}: val AUC {val['presence_auc']:.4f}, side {val['side_accuracy']:.3f}, "
              f"wrist p50 {val['keypoint_error_px_p50']['wrist']:.2f} px", flush=True)
        if score > best:
            best, best_state = score, {k: v.clone() for k, v in model.state_dict().items()}
    model.load_state_dict(best_state)
    return model, val_set, time.time() - started


def export(model, path: Path, threshold: float):
    model.eval()
    example = torch.zeros(2, 1, DETECTOR_HEIGHT, DETECTOR_WIDTH)
    torch.onnx.export(model, (example,), str(path), input_names=["images"], output_names=["detections"],
                      opset_version=OPSET, dynamo=False, do_constant_folding=True)
    m = onnx.load(str(path))
    for key, value in (("avi_ht_detector", DETECTOR_CONTRACT), ("avi_ht_presence_threshold", f"{threshold:.6f}")):
        entry = m.metadata_props.add()
        entry.key, entry.value = key, value
    onnx.save(m, str(path))


def ort_latency_ms(path: Path, runs=300) -> dict:
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = 1
    opts.inter_op_num_threads = 1
    s = ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
    x = np.random.default_rng(0).random((2, 1, DETECTOR_HEIGHT, DETECTOR_WIDTH), dtype=np.float32)
    for _ in range(30):
        s.run(None, {"images": x})
    times = []
    for _ in range(runs):
        t = time.perf_counter()
        s.run(None, {"images": x})
        times.append((time.perf_counter() - t) * 1e3)
    return {"p50": float(np.median(times)), "p99": float(np.percentile(times, 99))}


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--data", type=Path, default=Path("out/detector-dataset"))
    p.add_argument("--out", type=Path, default=Path(__file__).resolve().parents[1])
    p.add_argument("--epochs", type=int, default=12)
    p.add_argument("--batch", type=int, default=64)
    p.add_argument("--lr", type=float, default=3e-3)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--max-false-positive-rate", type=float, default=0.005,
                   help="the presence threshold keeps no-hand views above it at most this often (validation)")
    args = p.parse_args()
    model, val_set, train_s = train(args)
    val_out = run_batches(model, val_set["images"])
    threshold = choose_threshold(val_out, val_set, args.max_false_positive_rate)
    val = metrics(val_out, val_set, threshold)
    test_set = load_split(args.data, "test")
    test_out = run_batches(model, test_set["images"])
    test = metrics(test_out, test_set, threshold)
    path = args.out / f"{NAME}.onnx"
    export(model, path, threshold)
    # ONNX Runtime against PyTorch on real test views, and the reference pair for the Rust test.
    s = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    shown = test_set["present"].sum(axis=1)
    pick = [int(np.argmax(shown)), int(np.argmin(shown))]
    x = test_set["images"][pick].astype(np.float32) / 255.0
    ort_out = s.run(None, {"images": x})[0]
    with torch.no_grad():
        torch_out = model(torch.from_numpy(x)).numpy()
    diff = float(np.abs(ort_out - torch_out).max())
    (args.out / "reference").mkdir(exist_ok=True)
    np.savez(args.out / "reference" / f"{NAME}.npz", images=test_set["images"][pick], detections=ort_out)
    latency = ort_latency_ms(path)
    params = sum(p.numel() for p in model.parameters())
    record = {"name": NAME, "file": path.name, "sha256": hashlib.sha256(path.read_bytes()).hexdigest(),
              "bytes": path.stat().st_size, "parameters": params, "detector_contract": DETECTOR_CONTRACT,
              "presence_threshold": threshold, "ort_vs_torch_max_diff": diff, "train_s": train_s,
              "epochs": args.epochs, "latency_ms_1_thread_stereo": latency, "validation": val, "test": test,
              "data": str(args.data), "ort_version": ort.__version__, "torch_version": torch.__version__}
    (args.out / "eval").mkdir(exist_ok=True)
    (args.out / "eval" / f"{NAME}.json").write_text(json.dumps(record, indent=2) + "\n")
    write_card(args.out / f"{NAME}.md", record)
    print(json.dumps({k: record[k] for k in ("presence_threshold", "ort_vs_torch_max_diff",
                                             "latency_ms_1_thread_stereo", "validation", "test")}, indent=2))


def write_card(path: Path, r: dict):
    v, t = r["validation"], r["test"]
    kp = lambda m, q: ", ".join(f"{k} {m[f'keypoint_error_px_{q}'][k]:.1f}" for k in KEYPOINT_NAMES)
    path.write_text(f"""# Model card: {r['name']}

The hand detector (docs/detector.md): finds a hand in one camera's downsampled full frame
({DETECTOR_WIDTH} x {DETECTOR_HEIGHT}, a 4 x 4 box filter of the 640 x 512 image): per cell of a
{DETECTOR_GRID_W} x {DETECTOR_GRID_H} grid and per hand side a presence logit, and the wrist and the index,
middle and little knuckles as offsets from the cell. The daemon runs it on both views as one batch
of two, decodes it (`src/detector/`) and re-acquires the hand from the triangulated keypoints.

- File `{r['file']}`, {r['bytes']} bytes, {r['parameters']} parameters, sha256 `{r['sha256']}`.
- Input `images` [2, 1, {DETECTOR_HEIGHT}, {DETECTOR_WIDTH}] float32 (0..1); output `detections`
  [2, 18, {DETECTOR_GRID_H}, {DETECTOR_GRID_W}]. ONNX metadata `avi_ht_detector` = `{r['detector_contract']}`,
  `avi_ht_presence_threshold` = `{r['presence_threshold']:.4f}` (chosen on validation: no-hand views
  above it at most 0.5% of the time).
- Trained by `python -m avi_ht.train_detector --epochs {r['epochs']}` on `avi-ht detector-dataset`
  (simulated; subjects 0-3 train, 4 validation, 5 test; one-hand sessions of either hand and
  two-hand sessions of the bimanual activities, both hands labelled in every view; each session has
  time with a hand out of every view, 30% start without it, 60% have 1-4 hand-like distractors),
  {r['train_s'] / 60:.0f} min on 2 CPU cores. Photometric augmentation (gain, gamma, noise) and mirroring (a left
  hand becomes a right one and the right one a left one).
- ONNX Runtime against PyTorch: max difference {r['ort_vs_torch_max_diff']:.2e}.
- ONNX Runtime {r['ort_version']}, 1 thread, both views: p50 {r['latency_ms_1_thread_stereo']['p50']:.3f} ms,
  p99 {r['latency_ms_1_thread_stereo']['p99']:.3f} ms (Python, this VM; the daemon's figure is in BENCHMARKS.md).

| per view | validation (subject 4) | test (subject 5) |
|---|---|---|
| views (with a hand; with two) | {v['views']} ({v['views_with_hand']}; {v['views_with_two_hands']}) | {t['views']} ({t['views_with_hand']}; {t['views_with_two_hands']}) |
| presence AUC, hand vs none | {v['presence_auc']:.4f} | {t['presence_auc']:.4f} |
| recall at the threshold, per hand shown | {v['recall']:.3f} | {t['recall']:.3f} |
| ... of hands in a view with both | {v['recall_two_hands_in_view']:.3f} | {t['recall_two_hands_in_view']:.3f} |
| false positives on no-hand views | {v['false_positive_rate']:.4f} | {t['false_positive_rate']:.4f} |
| ... of those with distractors | {v['false_positive_rate_with_distractors']:.4f} | {t['false_positive_rate_with_distractors']:.4f} |
| side right (views with one hand) | {v['side_accuracy']:.3f} | {t['side_accuracy']:.3f} |
| keypoint error p50, detector px (x4 camera px) | {kp(v, 'p50')} | {kp(t, 'p50')} |
| keypoint error p95 | {kp(v, 'p95')} | {kp(t, 'p95')} |

Thresholds: at the acquisition threshold above, {100 * (1 - v['recall']):.0f}% of the hands shown are missed in a view
(a frame has two views, so fewer frames), which only delays a re-acquisition by a frame or two; the
daemon keeps a track down to 0.5 (`detector.keep_threshold`, docs/detector.md).

Limits: simulated images only (one glove's grey, the simulator's lighting); a hand with fewer than
6 landmarks in the image counts as none; one cell per side, so two hands of one side (another
person's) are one. Hand-like distractors are the hardest negatives (the row above).
""")


if __name__ == "__main__":
    main()
