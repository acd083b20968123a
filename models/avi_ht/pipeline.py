"""The whole training job: dataset (if missing), vision-only, IMU-only, fused (from both), ONNX
export of each, a training-length control (exported beside them, committed as models/umetrack_vision_control.onnx), evaluation. Every stage is resumable: rerunning skips finished models and
resumes an interrupted one from its checkpoint.

    models/train                      # 2 CPU cores: the three models ~100 min, the control ~45 more
    models/train --skip-control       # no control run (no control row in the evaluation)
    models/train --profile gpu --gpus 8
"""

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
MODELS = REPO / "models"

# Epochs per model and profile. CPU: the three `cpu` models took ~100 min on 2 cores (BENCHMARKS.md).
EPOCHS = {
    "cpu": {"vision": 16, "fused": 12, "imu": 24},
    "cpu-small": {"vision": 18, "fused": 12, "imu": 20},
    "gpu": {"vision": 40, "fused": 40, "imu": 40},
}
# Exported file name of each model.
NAMES = {"vision": "umetrack_vision", "fused": "avi_ht_ume", "imu": "imu_tracker"}
CONTROL_NAME = "umetrack_vision_control"
# The fused stage's articulation settings (train.py --aligned-weight, --imu-lr-scale; models/README.md,
# "Losses"): chosen on validation MKPE.T on 2026-12-16 (BENCHMARKS.md).
FUSED_ALIGNED_WEIGHT = 0.5
FUSED_IMU_LR_SCALE = 0.1
# train.CROP_RECIPES' names, spelled out so that parsing the arguments does not import torch;
# tests/test_pipeline.py holds them equal.
CROP_RECIPE_NAMES = ["shard", "tracker", "shard-half", "plain"]


def run(cmd, **kw):
    print("+", " ".join(str(c) for c in cmd), flush=True)
    subprocess.run([str(c) for c in cmd], check=True, **kw)


def ensure_dataset(data: Path, distal_flex=None):
    """Make the dataset if it is missing; with `distal_flex` (rad, `avi-ht dataset --distal-flex`) make
    it so, or refuse one that was made otherwise, so that a path never stands for other data."""
    manifest = data / "manifest.json"
    if manifest.exists():
        made_with = json.loads(manifest.read_text()).get("distal_flex_rad")
        if distal_flex is not None and made_with != distal_flex:
            raise SystemExit(f"--distal-flex {distal_flex}: {data} was made with distal_flex_rad {made_with} "
                             f"({manifest}); give another --data or remove it")
        return
    run(["cargo", "build", "--release", "--bin", "avi-ht"], cwd=REPO)
    extra = [] if distal_flex is None else ["--distal-flex", distal_flex]
    run([REPO / "target" / "release" / "avi-ht", "dataset", "-o", data, *extra], cwd=REPO)


def train(kind, args, runs: Path, wall: dict, run_name=None, init_from=None, epochs=None):
    run_dir = runs / (run_name or kind)
    if (run_dir / "summary.json").exists():
        print(f"{run_dir.name}: already trained ({run_dir / 'summary.json'})", flush=True)
        return
    epochs = epochs or args.epochs or EPOCHS[args.profile][kind]
    cmd = [sys.executable, "-m", "avi_ht.train"] if args.gpus <= 1 else [
        sys.executable, "-m", "torch.distributed.run", f"--nproc_per_node={args.gpus}", "-m", "avi_ht.train"]
    cmd += ["--kind", kind, "--data", args.data, "--run-dir", run_dir, "--epochs", epochs, "--profile", args.profile,
            "--threads", args.threads, "--crop-recipe", args.crop_recipe]
    if kind == "fused":
        # As in the paper the fused model starts from the trained vision-only model; its IMU encoder
        # and attention start from the IMU-only model (vision weights override where both have them).
        # With the IMU encoder from scratch, 12 fine-tuning epochs left it behind the IMU-only model.
        init_from = [runs / "imu" / "best.pt", runs / "vision" / "best.pt"]
    if init_from is not None:
        cmd += ["--init-from", *([init_from] if isinstance(init_from, Path) else init_from)]
    if kind == "fused" and not args.no_head_gravity:
        cmd += ["--head-gravity"]
    if kind == "fused":
        cmd += ["--aligned-weight", FUSED_ALIGNED_WEIGHT, "--imu-lr-scale", FUSED_IMU_LR_SCALE]
    t0 = time.time()
    run(cmd, cwd=MODELS)
    wall[run_dir.name] = time.time() - t0


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--data", type=Path, default=REPO / "out" / "dataset")
    p.add_argument("--runs", type=Path, default=MODELS / "runs")
    p.add_argument("--profile", choices=list(EPOCHS), default="cpu")
    p.add_argument("--gpus", type=int, default=1, help="GPUs for DDP (torchrun); 1 = no DDP")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--epochs", type=int, help="override the profile's epochs (for quick trials)")
    p.add_argument("--crop-recipe", choices=CROP_RECIPE_NAMES, default="shard",
                   help="crop augmentation (models/README.md); 'shard' made the committed models")
    p.add_argument("--skip-control", action="store_true",
                   help="no control run (saves about as long as the fused stage; the evaluation then has no control row)")
    p.add_argument("--distal-flex", type=float,
                   help="rad: make the dataset with `avi-ht dataset --distal-flex`, or check that --data was made so")
    p.add_argument("--skip-eval", action="store_true")
    p.add_argument("--no-head-gravity", action="store_true",
                   help="a fused model without the headset-gravity tilt correction (nets.TiltCorrection), as before 2026-12-16")
    args = p.parse_args(argv)
    args.data = args.data.resolve()
    runs = args.runs.resolve()
    t0 = time.time()
    ensure_dataset(args.data, args.distal_flex)
    wall = {}
    for kind in ("vision", "imu", "fused"):
        train(kind, args, runs, wall)
    from .export import export  # imported late: the training stages do not need onnx
    for kind, name in NAMES.items():
        export(runs / kind / "best.pt", name, args.data, MODELS)
    control_args = ["--no-control"]
    if not args.skip_control:
        # Control for the evaluation: the vision-only model trained on from its best checkpoint for
        # as many epochs as the fused model got on top of it, so that "fused vs vision" is not "more
        # training vs less". Committed beside the models; its row is reported next to the baseline's.
        fused_epochs = args.epochs or EPOCHS[args.profile]["fused"]
        train("vision", args, runs, wall, run_name="vision_control", init_from=runs / "vision" / "best.pt", epochs=fused_epochs)
        export(runs / "vision_control" / "best.pt", CONTROL_NAME, args.data, MODELS)
        control_args = []
    elif (MODELS / f"{CONTROL_NAME}.onnx").exists():
        print(f"--skip-control: models/{CONTROL_NAME}.onnx is from an earlier run and no control of the new "
              "models; the evaluation leaves it out", flush=True)
    if not args.skip_eval:
        from . import evaluate
        evaluate.main(["--data", str(args.data), "--runs", str(runs), *control_args])
    print(f"pipeline done in {time.time() - t0:.0f} s", flush=True)


if __name__ == "__main__":
    main()
