"""Train one model (vision, fused or imu) on the shards; resumable; DDP under torchrun.

    python -m avi_ht.train --kind vision --data out/dataset --run-dir models/runs/vision --epochs 16

Checkpoints (model, optimiser, scheduler, position inside the epoch, RNG) are written every
`--checkpoint-minutes` and at the end of each epoch; rerunning the same command resumes.
"""

import argparse
import dataclasses
import json
import os
import time
from pathlib import Path

import numpy as np
import torch
import torch.distributed as dist

from . import data as D
from .losses import landmarks_in_rig, training_loss
from .nets import FingerBase, TrackerModel, Widths

# The paper's optimiser.
LR = 7.89e-4
WEIGHT_DECAY = 1e-6
BETAS = (0.9, 0.999)
EPS = 1e-8

# Crop augmentation recipes (models/README.md, "Augmentations").
CROP_RECIPES = {
    # The committed models: crop errors of up to 6 deg / 12% only, hand_present = 1 on every shard frame.
    "shard": {"p_wide": 0.0, "fill_background": False, "view_dropout": 0.0, "graded_presence": False},
    # Trained and measured (BENCHMARKS.md, "Experiment ...: smaller models trained on the tracker's
    # crop errors"): 40% of the views aimed far off, one view
    # dropped in 10% of frames, hand_present = share of the hand inside the crops.
    "tracker": {"p_wide": 0.4, "fill_background": True, "view_dropout": 0.1, "graded_presence": True},
    # The tracking loop's needs without the pose cost `tracker` measured: the pose is trained on the
    # shard recipe's small crop errors, with one view dropped in 10% of the frames (the one-view wrist);
    # hand_present learns the share of the hand in the crops, and an extra presence-only pass shows it
    # crops aimed far off the hand (as a lost track plans them) beside the shuffled no-hand crops, so
    # the confidence learns "off the hand" without the pose head paying for those crops.
    "loop": {"p_wide": 0.0, "fill_background": False, "view_dropout": 0.1, "graded_presence": True,
             "off_hand_presence": True},
    # Diagnosis only (BENCHMARKS.md, "The shards' crops say where the hand is"): the committed loop
    # (clips, negatives) with half the views turned and half the frames photometric, and with neither
    # augmentation. Without the turn a model reads the wrist off the crop's placement and loses the
    # hand in the tracking loop.
    "shard-half": {"p_wide": 0.0, "fill_background": False, "view_dropout": 0.0, "graded_presence": False,
                   "p_turn": 0.5, "p_photometric": 0.5},
    "plain": {"p_wide": 0.0, "fill_background": False, "view_dropout": 0.0, "graded_presence": False,
              "p_turn": 0.0, "p_photometric": 0.0},
}

PROFILES = {
    # 2 CPU cores, about 100 minutes for all three models (BENCHMARKS.md).
    "cpu": {"device": "cpu", "widths": Widths(), "clips_per_batch": 16},
    # Narrower: fused ~1.1 ms p50 in ONNX Runtime on one core against 1.88 ms. Two vision runs with the
    # shard recipe reached val MKPE 12.18 and 14.05 (committed: 12.35); the fused model of the second
    # was worse than the committed one (BENCHMARKS.md), so `cpu` stays the default.
    "cpu-small": {"device": "cpu", "widths": Widths(stages=(16, 32, 64), token=64, imu_lift=24, head_hidden=128),
                  "clips_per_batch": 16},
    # One or more GPUs: wider encoder, the paper's batch per GPU.
    "gpu": {"device": "cuda", "widths": Widths(stem=32, stages=(64, 128, 256), ftl_vectors=24, fused=128,
                                               state=64, token=192, imu_lift=64, head_hidden=384),
            "clips_per_batch": 16},
}


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--kind", required=True, choices=["vision", "fused", "imu"])
    p.add_argument("--data", type=Path, nargs="+", required=True,
                   help="dataset directory (avi-ht dataset -o ...); several are trained on together (e.g. a "
                        "one-hand one and `avi-ht dataset --bimanual --no-one-hand`)")
    p.add_argument("--run-dir", type=Path, required=True, help="run directory (checkpoints, log, final weights)")
    p.add_argument("--epochs", type=int, required=True)
    p.add_argument("--profile", choices=list(PROFILES), default="cpu")
    p.add_argument("--init-from", type=Path, nargs="+",
                   help="weights to start from, later files overriding earlier ones where tensors match "
                        "(the fused model starts from the IMU-only and then the vision-only model)")
    p.add_argument("--clip-len", type=int, help="frames per clip for the recurrent state (default 3; imu: 1)")
    p.add_argument("--max-train-shards", type=int, help="use only the first N training shards")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--checkpoint-minutes", type=float, default=3.0)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--crop-recipe", choices=list(CROP_RECIPES), default="shard",
                   help="crop augmentation (models/README.md): 'shard' made the committed models; 'tracker' "
                        "adds the tracker's own crop errors, view dropout and a graded hand_present; "
                        "'loop' keeps shard's pose training and adds view dropout and a graded hand_present that also sees crops "
                        "far off the hand; 'shard-half' and 'plain' augment half of the crops and none (diagnosis)")
    p.add_argument("--view-dropout", type=float,
                   help="share of the frames that lose one of their two views (D.view_dropout), instead of "
                        "the crop recipe's: the one-camera wrist's training")
    p.add_argument("--validate-turned", action="store_true",
                   help="also validate on crops turned as the fast-motion augmentation turns them "
                        "(val_turned_mkpe; logged, not used to pick best.pt): the check that a recipe "
                        "finds the hand in the pixels instead of reading where the crop sits")
    p.add_argument("--head-gravity", action="store_true",
                   help="fused only: correct the wrist's tilt with the headset's gravity (gravity_in_rig; "
                        "needs shards that have it)")
    p.add_argument("--wrist-from-fusion", action="store_true",
                   help="fused only: the wrist position also reads the fused features (nets.Widths)")
    p.add_argument("--imu-finger-base", action="store_true",
                   help="fused only: the finger angles are the IMU-only model's path (its query and head, copied "
                        "from --init-from's IMU-only checkpoint) plus the fused head's correction (nets.FingerBase)")
    p.add_argument("--aligned-weight", type=float, default=0.1,
                   help="weight of the wrist-aligned landmark error in the loss (losses.training_loss); "
                        "the articulation's share of the gradient in models that also predict the wrist")
    p.add_argument("--lr", type=float, default=LR,
                   help=f"learning rate (default {LR}, the paper's); lower to fine-tune a trained model")
    p.add_argument("--imu-lr-scale", type=float, default=1.0,
                   help="learning rate of the IMU encoder (`imu.*`) relative to the rest: the fused stage "
                        "starts it from the IMU-only model and can keep it close to it")
    return p.parse_args(argv)


def setup_distributed(device_kind):
    world = int(os.environ.get("WORLD_SIZE", "1"))
    rank = int(os.environ.get("RANK", "0"))
    local = int(os.environ.get("LOCAL_RANK", "0"))
    if world > 1:
        dist.init_process_group("nccl" if device_kind == "cuda" else "gloo")
    if device_kind == "cuda":
        torch.cuda.set_device(local)
        device = torch.device("cuda", local)
    else:
        device = torch.device("cpu")
    return rank, world, device


def make_model(kind, widths, init_from=None):
    model = TrackerModel(kind, widths)
    if isinstance(init_from, (str, Path)):
        init_from = [init_from]
    kinds = []
    model.fine_tuned_from = None  # the training config of a rebuilt committed model this run continues
    for path in init_from or []:
        state = torch.load(path, map_location="cpu", weights_only=False)
        kinds.append(state["config"]["kind"])
        if state["config"]["kind"] == kind and "rebuilt_from" in state["config"]:
            model.fine_tuned_from = state["config"]
        own = model.state_dict()
        shared = {k: v for k, v in state["model"].items() if k in own and own[k].shape == v.shape}
        if model.finger_base is not None and state["config"]["kind"] == "imu":
            shared.update(finger_base_from_imu_only(state["model"], own))
        if state["config"]["kind"] == kind and len(shared) != len(own):
            # Fine-tuning (a checkpoint of the same kind, e.g. from `avi_ht.from_onnx`) must start from
            # all of it: a tensor skipped for its shape means the widths or options differ.
            skipped = sorted(k for k in own if k not in shared)
            raise ValueError(f"{path}: a {kind} checkpoint whose tensors do not all fit this model "
                             f"(widths or --head-gravity/--imu-finger-base differ): {skipped[:8]}")
        model.load_state_dict(shared, strict=False)
        print(f"initialised {len(shared)}/{len(own)} tensors from {path}", flush=True)
    # A fused checkpoint already holds its finger base and the head's correction to it.
    if model.finger_base is not None and init_from and kind not in kinds:
        if "imu" not in kinds:
            raise ValueError("--imu-finger-base copies the IMU-only model's finger path, but none of --init-from "
                             f"({', '.join(str(p) for p in init_from)}) is an IMU-only checkpoint")
        # The fused head's angles become a correction to the finger base's: it starts at zero, so
        # the fused model starts with the IMU-only model's fingers.
        with torch.no_grad():
            model.head.angles.weight.zero_()
            model.head.angles.bias.zero_()
    return model


def finger_base_from_imu_only(imu_state, own):
    """The fused model's `finger_base.*` tensors from an IMU-only checkpoint (nets.FingerBase)."""
    picked = {}
    for mine, theirs in FingerBase.FROM_IMU_ONLY.items():
        for k, v in imu_state.items():
            if k.startswith(theirs):
                name = "finger_base." + mine + k[len(theirs):]
                if name in own and own[name].shape == v.shape:
                    picked[name] = v
    return picked


def patch_shuffle(crops, gen, patch=16):
    """No-hand negatives for hand_present: the crop cut into 16x16 patches in random order keeps the
    image statistics but no hand shape."""
    b, v, h, w = crops.shape
    n = (h // patch) * (w // patch)
    tiles = crops.reshape(b, v, h // patch, patch, w // patch, patch).permute(0, 1, 2, 4, 3, 5).reshape(b, v, n, patch, patch)
    perm = torch.randperm(n, generator=gen)
    tiles = tiles[:, :, perm]
    return tiles.reshape(b, v, h // patch, w // patch, patch, patch).permute(0, 1, 2, 4, 3, 5).reshape(b, v, h, w)


def run_clip(model, split, starts, clip_len, device, gen, aligned_weight, train=False, kind="vision",
             recipe=CROP_RECIPES["shard"]):
    """Forward a batch of clips, carrying the ConvGRU state; returns the summed loss and stats."""
    core = model.module if hasattr(model, "module") else model
    state = torch.zeros((len(starts),) + core.state_shape()[1:], device=device)
    total, stats = 0.0, []
    negatives = None
    for t in range(clip_len):
        batch = D.batch_tensors(split, starts + t, device)
        if train:
            if kind != "imu":
                D.fast_motion(batch, gen, p_wide=recipe["p_wide"], fill_background=recipe["fill_background"],
                              p_turn=recipe.get("p_turn", 1.0))
                if recipe["view_dropout"] > 0:
                    D.view_dropout(batch, gen, recipe["view_dropout"])
                D.photometric(batch, gen, p_apply=recipe.get("p_photometric", 1.0))
            if kind != "vision":
                D.sensor_dropout(batch, gen)
            if core.w.head_gravity:  # drawn only then: other runs keep their random streams
                D.head_gravity_dropout(batch, gen)
        out = model(batch["crops"], batch["crop_intrinsics"], batch["rig_from_crop"], batch["crop_valid"],
                    batch["imu_window"], batch["imu_valid"], state, batch["gravity_in_rig"])
        loss, s = training_loss(core.fk, out, batch, use_wrist=kind != "imu", aligned_weight=aligned_weight)
        if kind != "imu":
            if recipe["graded_presence"]:
                # hand_present learns how much of the hand the crops hold (soft target), so a crop the
                # tracker placed off the hand says so and the tracker searches again.
                target = D.hand_in_view(batch)[:, None]
                loss = loss + torch.nn.functional.binary_cross_entropy(out["hand_present"].clamp(1e-6, 1 - 1e-6), target)
            else:
                loss = loss - torch.log(out["hand_present"].clamp_min(1e-6)).mean()
            if train and t == clip_len - 1:
                negatives = batch
        total = total + loss
        stats.append(s)
        state = out["state_out"]
    if negatives is not None:
        # hand_present negatives: a quarter of the clips' last frames with shuffled crops, zero state.
        k = max(1, len(starts) // 4)
        crops = patch_shuffle(negatives["crops"][:k], gen)
        out = model(crops, negatives["crop_intrinsics"][:k], negatives["rig_from_crop"][:k],
                    negatives["crop_valid"][:k], negatives["imu_window"][:k], negatives["imu_valid"][:k],
                    torch.zeros((k,) + core.state_shape()[1:], device=device), negatives["gravity_in_rig"][:k])
        total = total + (-torch.log((1 - out["hand_present"]).clamp_min(1e-6)).mean())
        if recipe.get("off_hand_presence"):
            total = total + off_hand_presence_loss(model, core, negatives, k, gen, device)
    merged = {k: float(np.mean([s[k] for s in stats])) for k in stats[0]}
    return total / clip_len, merged


def off_hand_presence_loss(model, core, batch, k, gen, device):
    """hand_present on crops aimed far off the hand (the `loop` recipe): `k` of the batch's frames
    re-rendered with the `tracker` recipe's large crop errors (up to 16 deg, 20 of roll, zoom x0.67-1.5,
    background fill), zero state as after a re-acquisition, and the share of the hand still inside
    the crops as the target. Only the presence is trained here: the pose head is not asked to answer
    from crops the tracker would not keep."""
    part = {name: value[-k:].clone() for name, value in batch.items()}
    D.fast_motion(part, gen, p_wide=1.0, fill_background=True)
    target = D.hand_in_view(part)[:, None]
    out = model(part["crops"], part["crop_intrinsics"], part["rig_from_crop"], part["crop_valid"],
                part["imu_window"], part["imu_valid"], torch.zeros((k,) + core.state_shape()[1:], device=device),
                part["gravity_in_rig"])
    return torch.nn.functional.binary_cross_entropy(out["hand_present"].clamp(1e-6, 1 - 1e-6), target)


@torch.no_grad()
def validate(model, split, clip_len, device, kind, clips_per_batch=32, turn_crops=False):
    """Validation MKPE / MKPE.T on the shards' crops; with turn_crops, on crops re-rendered with the
    fast-motion turn (seeded, the same every epoch). The shards' crops are planned from the previous
    frame's true pose, so a model can score well on them by reading where the crop sits; the
    turned figure shows that (BENCHMARKS.md, "The shards' crops say where the hand is")."""
    model.eval()
    starts = split.clip_starts(clip_len)
    core = model.module if hasattr(model, "module") else model
    gen = torch.Generator().manual_seed(0)
    errs, errs_t = [], []
    for i in range(0, len(starts), clips_per_batch):
        s = starts[i:i + clips_per_batch]
        state = torch.zeros((len(s),) + core.state_shape()[1:], device=device)
        for t in range(clip_len):
            batch = D.batch_tensors(split, s + t, device)
            if turn_crops:
                D.fast_motion(batch, gen)
            out = model(batch["crops"], batch["crop_intrinsics"], batch["rig_from_crop"], batch["crop_valid"],
                        batch["imu_window"], batch["imu_valid"], state, batch["gravity_in_rig"])
            state = out["state_out"]
            gt = batch["landmarks_rig"]
            aligned = landmarks_in_rig(core.fk, out["joint_angles"], batch["rig_from_wrist"], batch["hand_side"], batch["hand_scale"])
            errs_t.append((aligned - gt).norm(dim=-1).mean().item())
            if kind != "imu":
                pred = landmarks_in_rig(core.fk, out["joint_angles"], out["rig_from_wrist"], batch["hand_side"], batch["hand_scale"])
                errs.append((pred - gt).norm(dim=-1).mean().item())
    model.train()
    prefix = "val_turned_" if turn_crops else "val_"
    return {f"{prefix}mkpe": float(np.mean(errs)) if errs else None, f"{prefix}mkpe_t": float(np.mean(errs_t))}


def main(argv=None):
    args = parse_args(argv)
    profile = PROFILES[args.profile]
    torch.set_num_threads(args.threads)
    rank, world, device = setup_distributed(profile["device"])
    torch.manual_seed(args.seed)
    run = args.run_dir
    run.mkdir(parents=True, exist_ok=True)
    clip_len = args.clip_len or (1 if args.kind == "imu" else 3)
    recipe = dict(CROP_RECIPES[args.crop_recipe])
    if args.view_dropout is not None:
        if not 0.0 <= args.view_dropout <= 1.0:
            raise SystemExit(f"--view-dropout {args.view_dropout}: a share of the frames, from 0 to 1")
        recipe["view_dropout"] = args.view_dropout
    widths = profile["widths"]
    if args.head_gravity:
        if args.kind != "fused":
            raise SystemExit("--head-gravity is for the fused model (--kind fused)")
        widths = dataclasses.replace(widths, head_gravity=True)
    for name, value in (("--aligned-weight", args.aligned_weight), ("--imu-lr-scale", args.imu_lr_scale),
                        ("--lr", args.lr)):
        if not value >= 0.0:
            raise SystemExit(f"{name} {value}: must be zero or positive")
    if args.wrist_from_fusion:
        if args.kind != "fused":
            raise SystemExit("--wrist-from-fusion is for the fused model (--kind fused)")
        widths = dataclasses.replace(widths, wrist_from_fusion=True)
    if args.imu_finger_base:
        if args.kind != "fused":
            raise SystemExit("--imu-finger-base is for the fused model (--kind fused)")
        widths = dataclasses.replace(widths, imu_finger_base=True)

    train = D.load_splits(args.data, "train", args.max_train_shards)
    val = D.load_splits(args.data, "val")
    if args.head_gravity and "gravity_in_rig" in train.lacking + val.lacking:
        raise SystemExit(f"{args.data}: the shards have no gravity_in_rig (made before the head tracker); "
                         "regenerate them with `avi-ht dataset` (docs/dataset.md)")
    starts_all = train.clip_starts(clip_len)
    cpb = profile["clips_per_batch"] * (3 if clip_len == 1 else 1)  # keep ~48 frames per step
    steps_per_epoch = len(starts_all) // (cpb * world)

    model = make_model(args.kind, widths, args.init_from).to(device, memory_format=torch.channels_last)
    # The IMU encoder, and the finger base copied from the IMU-only model, learn at --imu-lr-scale.
    slow = ("imu.", "finger_base.")
    imu_params = [p for n, p in model.named_parameters() if n.startswith(slow)]
    other_params = [p for n, p in model.named_parameters() if not n.startswith(slow)]
    groups = [{"params": other_params}]
    if imu_params:
        groups.append({"params": imu_params, "lr": args.lr * args.imu_lr_scale})
    opt = torch.optim.Adam(groups, lr=args.lr, betas=BETAS, eps=EPS, weight_decay=WEIGHT_DECAY)
    decay_epoch = max(1, round(0.75 * args.epochs))  # x0.1 step decay at 75% of the epochs
    sched = torch.optim.lr_scheduler.StepLR(opt, step_size=decay_epoch, gamma=0.1)

    ckpt_path = run / "checkpoint.pt"
    epoch, step, best, history, elapsed_before = 0, 0, float("inf"), [], 0.0
    if ckpt_path.exists():
        ck = torch.load(ckpt_path, map_location="cpu", weights_only=False)
        model.load_state_dict({k: v for k, v in ck["model"].items() if not k.startswith("fk.")})
        opt.load_state_dict(ck["optimizer"])
        sched.load_state_dict(ck["scheduler"])
        epoch, step, best, history = ck["epoch"], ck["step"], ck["best"], ck["history"]
        elapsed_before = ck["elapsed_s"]
        torch.set_rng_state(ck["torch_rng"])
        if rank == 0:
            print(f"resuming {ckpt_path}: epoch {epoch}, step {step}", flush=True)
    if world > 1:
        model = torch.nn.parallel.DistributedDataParallel(model, device_ids=[device.index] if device.type == "cuda" else None)
    core = model.module if world > 1 else model

    config = {"kind": args.kind, "epochs": args.epochs, "profile": args.profile, "widths": widths.to_dict(),
              "clip_len": clip_len, "crop_recipe": args.crop_recipe, "clips_per_batch": cpb, "world_size": world, "train_frames": len(train),
              "val_frames": len(val), "lr": args.lr, "weight_decay": WEIGHT_DECAY, "betas": BETAS, "eps": EPS,
              "decay_epoch": decay_epoch, "aligned_weight": args.aligned_weight, "imu_lr_scale": args.imu_lr_scale,
              "view_dropout": recipe["view_dropout"], "data": [str(d) for d in args.data],
              "init_from": [str(p) for p in args.init_from] if args.init_from else None,
              "fine_tuned_from": core.fine_tuned_from,
              "parameters": sum(p.numel() for p in core.parameters())}
    if rank == 0:
        (run / "config.json").write_text(json.dumps(config, indent=2))
        print(json.dumps(config), flush=True)

    def save(epoch_, step_):
        if rank != 0:
            return
        tmp = run / "checkpoint.pt.tmp"
        torch.save({"model": core.state_dict(), "optimizer": opt.state_dict(), "scheduler": sched.state_dict(),
                    "epoch": epoch_, "step": step_, "best": best, "history": history,
                    "elapsed_s": elapsed_before + time.time() - t_start, "torch_rng": torch.get_rng_state()}, tmp)
        os.replace(tmp, ckpt_path)  # atomic: an interrupted save leaves the previous checkpoint

    t_start = time.time()
    last_save = time.time()
    model.train()
    while epoch < args.epochs:
        order = np.random.default_rng(args.seed * 1000 + epoch).permutation(starts_all)
        order = order[rank::world]
        gen = torch.Generator().manual_seed(args.seed * 100003 + epoch * 1009 + step)
        running = []
        while step < steps_per_epoch:
            batch_starts = order[step * cpb:(step + 1) * cpb]
            loss, stats = run_clip(model, train, batch_starts, clip_len, device, gen, args.aligned_weight, train=True,
                                   kind=args.kind, recipe=recipe)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), 5.0)
            opt.step()
            step += 1
            running.append(stats)
            if rank == 0 and step % 25 == 0:
                m = {k: np.mean([r[k] for r in running]) for k in running[0]}
                print(f"epoch {epoch} step {step}/{steps_per_epoch} loss {float(loss):.3f} "
                      + " ".join(f"{k} {v:.2f}" for k, v in m.items())
                      + f" elapsed {elapsed_before + time.time() - t_start:.0f}s", flush=True)
                running = []
            if time.time() - last_save > args.checkpoint_minutes * 60:
                save(epoch, step)
                last_save = time.time()
        sched.step()
        epoch += 1
        step = 0
        if rank == 0:
            v = validate(core, val, clip_len, device, args.kind)  # unwrapped: only rank 0 runs it
            if args.validate_turned and args.kind != "imu":
                v.update(validate(core, val, clip_len, device, args.kind, turn_crops=True))
            v["epoch"] = epoch
            v["elapsed_s"] = elapsed_before + time.time() - t_start
            history.append(v)
            print("validation", json.dumps(v), flush=True)
            score = v["val_mkpe"] if v["val_mkpe"] is not None else v["val_mkpe_t"]
            if score < best:
                best = score
                torch.save({"model": core.state_dict(), "config": config, "validation": v}, run / "best.pt")
        save(epoch, 0)
        last_save = time.time()
        if world > 1:
            dist.barrier()  # the other ranks wait for validation and the checkpoint
    if rank == 0:
        summary = {"config": config, "history": history, "best_val": best,
                   "wall_s": elapsed_before + time.time() - t_start}
        (run / "summary.json").write_text(json.dumps(summary, indent=2))
        print("done", json.dumps({"best_val": best, "wall_s": summary["wall_s"]}), flush=True)
    if world > 1:
        dist.destroy_process_group()


if __name__ == "__main__":
    main()
