"""Model cards (models/<name>.md) from the export record, the training summary and the evaluation."""

import json
import os
from pathlib import Path

from .export import MODELS_DIR

# Where `avi_ht.train` runs (its relative --init-from paths are relative to it).
TRAINING_DIR = MODELS_DIR

DESCRIPTIONS = {
    "avi_ht_ume": ("AVI-HT-UME (fused)", "fused",
                   "Vision encoder + IMU encoder + hierarchical cross-sensor attention with the kinematic prior; "
                   "started from the trained vision-only model; trained with random per-sensor dropout.",
                   "AVI-HT-UME (ours)"),
    "umetrack_vision": ("UMETrack-style vision-only baseline", "vision",
                        "The same vision encoder and heads as AVI-HT-UME, without the IMU (`imu_attention` is zeros).",
                        "UMETrack (vision only)"),
    "umetrack_vision_control": ("Control: vision-only trained as long as AVI-HT-UME", "vision_control",
                                "The vision-only model trained on from its best checkpoint for as many epochs as the "
                                "fused model got on top of it, so that \"fused against vision\" is not \"more training "
                                "against less\". An evaluation row, not a tracker mode.",
                                "control: vision only, trained as long as AVI-HT-UME"),
    "imu_tracker": ("IMU-only baseline (IMU-Tracker row)", "imu",
                    "The IMU encoder and level-1 attention (a learned query in place of the vision token) to the 20 "
                    "finger angles; no wrist: `rig_from_wrist` is identity and `hand_present` says whether the glove "
                    "delivers.",
                    "IMU-Tracker (IMU only)"),
}


def write_cards(runs: Path, results: dict | None):
    for name, (title, kind, what, row) in DESCRIPTIONS.items():
        info = json.loads((MODELS_DIR / "reference" / f"{name}.json").read_text())
        summary_path = runs / kind / "summary.json"
        summary = json.loads(summary_path.read_text()) if summary_path.exists() else None
        cfg = info["training"]["config"]
        lat = info["latency_ms_1_thread"]
        lines = [
            f"# {title}: `{name}.onnx`", "", what, "",
            "| | |", "|---|---|",
            f"| file | `models/{name}.onnx`, {info['bytes'] / 1e6:.2f} MB |",
            f"| sha256 | `{info['sha256']}` |",
            f"| contract | version {info['contract_version']} (`docs/model-contract.md`), ONNX opset {info['opset']}, batch 1 |",
            f"| recurrent state | `state_in`/`state_out` {info['state_shape']} |",
            f"| parameters | {info['parameters']:,} |",
            f"| data | `avi-ht dataset` defaults: {cfg['train_frames']:,} training frames (subjects 0-3), "
            f"{cfg['val_frames']:,} validation frames (subject 4); test = subject 5 |",
        ]
        first = cfg
        while first.get("fine_tuned_from"):  # the run that trained it from scratch
            first = first["fine_tuned_from"]
        lines += [
            "| command | `models/train` (all models, from scratch; resumes if interrupted) |",
            f"| epochs | {first['epochs']} (Adam lr {first['lr']}, weight decay {first['weight_decay']}, x0.1 at epoch "
            f"{first['decay_epoch']}), {first['clips_per_batch']} clips of {first['clip_len']} frames per step |",
        ]
        if cfg.get("fine_tuned_from"):
            lines.append(f"| fine-tuned | `models/train --fine-tune --crop-recipe {cfg.get('crop_recipe', 'shard')}`: the "
                         f"committed model (recipe `{first.get('crop_recipe', 'shard')}`) rebuilt from its ONNX file "
                         f"(`avi_ht.from_onnx`) and trained {cfg['epochs']} more epochs (lr {cfg['lr']}, x0.1 at epoch "
                         f"{cfg['decay_epoch']}) |")
        recipes = [first.get("crop_recipe", "shard")] + ([cfg.get("crop_recipe", "shard")] if first is not cfg else [])
        lines.append(f"| crop augmentation | recipe {', then '.join(f'`{r}`' for r in recipes)} (`models/README.md`) |")
        if cfg["widths"].get("head_gravity"):
            lines.append("| headset gravity | reads `gravity_in_rig`: the wrist's tilt is corrected towards the hand-back "
                         "IMU's gravity (`TiltCorrection`, `models/README.md`); without a head tracker it runs on "
                         "vision's tilt |")
        if cfg["widths"].get("wrist_from_fusion"):
            lines.append("| wrist from fusion | the per-view wrist pixel and depth also read the fused features (IMU tokens, "
                         "recurrent state), a zero-initialised residual (`wrist_refine`, `models/README.md`) |")
        if cfg["widths"].get("imu_finger_base"):
            lines.append("| fingers | start as the IMU-only model's: its query through the attention and its head's layers, "
                         "copied from `imu/best.pt`, plus the fused head's correction, zero at the start (`FingerBase`, "
                         "`models/README.md`) |")
        if cfg.get("aligned_weight", 0.1) != 0.1 or cfg.get("imu_lr_scale", 1.0) != 1.0:
            lines.append(f"| articulation | wrist-aligned landmark loss weight {cfg.get('aligned_weight', 0.1)}, IMU encoder "
                         f"learning rate x{cfg.get('imu_lr_scale', 1.0)} (`models/README.md`) |")
        if first.get("init_from"):
            sources = ", ".join(f"`{Path(p).parent.name}/{Path(p).name}`" for p in first["init_from"])
            lines.append(f"| initialised from | {sources} (later ones override where tensors match) |")
        if name == "umetrack_vision_control":
            lines += control_provenance(first)
        if summary:
            alone = ", the fine-tuning alone" if first is not cfg else ""
            lines.append(f"| training wall time | {summary['wall_s'] / 60:.1f} min on 2 CPU cores (profile `{cfg['profile']}`{alone}) |")
            best = min(summary["history"], key=lambda h: h["val_mkpe"] if h["val_mkpe"] is not None else h["val_mkpe_t"])
            v = f"MKPE {best['val_mkpe']:.2f} mm, " if best["val_mkpe"] is not None else ""
            lines.append(f"| best validation | epoch {best['epoch']}: {v}MKPE.T {best['val_mkpe_t']:.2f} mm |")
        elif (MODELS_DIR / f"{name}.md").exists():
            # models/evaluate on a clone without the training runs: keep what the card says of training.
            card = (MODELS_DIR / f"{name}.md").read_text().splitlines()
            lines += [x for x in card if x.startswith(("| training wall time |", "| best validation |"))]
        lines.append(f"| ONNX Runtime latency | p50 {lat['p50']:.3f} ms, p90 {lat['p90']:.3f} ms, p99 {lat['p99']:.3f} ms "
                     f"(1 intra-op thread, {lat['runs']} runs, this 2-core VM, onnxruntime {info['ort_version']}) |")
        lines.append(f"| ONNX Runtime vs PyTorch | max difference {info['ort_vs_torch_max_scaled_diff']:.1e} (absolute, relative for values above 1) over 24 consecutive test frames |")
        if results and row in results["table"]:
            r = results["table"][row]
            lines += ["", "## Test split (subject 5, unseen)", "",
                      "| " + " | ".join(r) + " |", "|" + "---|" * len(r), "| " + " | ".join(f"{x:.2f}" for x in r.values()) + " |",
                      "", "Full tables and plots: `models/eval/results.md` (`models/evaluate`)."]
        lines += ["", "Reference inputs/outputs for CI: `models/reference/" + name + ".npz` (checked by `tests/python/test_models.py`).", ""]
        (MODELS_DIR / f"{name}.md").write_text("\n".join(lines))


def control_provenance(control_cfg: dict) -> list:
    """A card line where the control did not start from the vision-only checkpoint the fused model
    started from (then the two compare in distribution, not pairwise)."""
    fused = json.loads((MODELS_DIR / "reference" / "avi_ht_ume.json").read_text())["training"]["config"]
    while fused.get("fine_tuned_from"):  # a fine-tuned pair compares by where each first started
        fused = fused["fine_tuned_from"]
    fused_vision = Path((fused.get("init_from") or [""])[-1])
    start = Path((control_cfg.get("init_from") or [""])[0])
    # Training runs from models/, so relative paths are relative to it (TRAINING_DIR: the models
    # folder the code is in, which a card written elsewhere still means).
    if os.path.normpath(TRAINING_DIR / start) == os.path.normpath(TRAINING_DIR / fused_vision):
        return []
    return [f"| started from | `{start}`, not the vision-only checkpoint the fused model started from "
            f"(`{fused_vision}`): a fresh vision-only run with the same recipe, so the control compares with "
            "the fused model in distribution, not pairwise (`BENCHMARKS.md`, \"The control: vision-only "
            "trained as long\") |"]
