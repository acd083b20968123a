"""The whole training job: dataset (if missing), vision-only, IMU-only, fused (from both), ONNX
export of each, a training-length control (exported beside them, committed as models/umetrack_vision_control.onnx), evaluation. Every stage is resumable: rerunning skips finished models and
resumes an interrupted one from its checkpoint.

    models/train                      # 2 CPU cores: ~89 min to the exports, dataset included (87 measured before the finger base); ~100 min with the evaluation (BENCHMARKS.md)
    models/train --skip-control       # no control run (no control row in the evaluation)
    models/train --profile cpu-long   # the same models on the longer schedule of the set before (~2 h 15 min)
    models/train --no-imu-finger-base # the fused model without the IMU finger base (nets.FingerBase)
    models/train --profile gpu --gpus 8
    models/train --skip-detector      # keep the committed hand detector (trained on its own shards)
    models/train --fine-tune --crop-recipe loop   # the committed camera models trained on (~40 min here, estimated)
"""

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

from .names import CONTROL_NAME, NAMES
from .progress import status_line

REPO = Path(__file__).resolve().parents[2]
MODELS = REPO / "models"

# Epochs per model and profile. `cpu` is sized for issue 3's 90 minutes on this project's slower 2-core
# VM (AMD EPYC): the dataset took 10.7 min, vision-only 37.2 (beside IMU-only), fused
# 37.6 (beside the control), with the exports 87 min from scratch (BENCHMARKS.md, "The 90-minute set");
# the IMU finger base since adds about 5% to the fused stage ("The IMU finger base").
# `cpu-long` is the schedule of the set before it (16 / 12 epochs, ~2 h 15 min there): in the one pair
# of runs compared, better on the validation shards (fused MKPE 10.00 vs 11.10), worse through the
# daemon (27.77 vs 23.10, the wrist lost on 6.9% vs 4.1% of the frames).
EPOCHS = {
    "cpu": {"vision": 11, "fused": 8, "imu": 24},
    "cpu-long": {"vision": 16, "fused": 12, "imu": 24},
    "cpu-small": {"vision": 18, "fused": 12, "imu": 20},
    "gpu": {"vision": 40, "fused": 40, "imu": 40},
}
# Pipeline profiles that are an epoch schedule for one of train.py's profiles (widths, batch).
TRAIN_PROFILE = {"cpu-long": "cpu"}
# The fused stage's articulation settings (train.py --aligned-weight, --imu-lr-scale; models/README.md,
# "Losses"): chosen on validation MKPE.T (BENCHMARKS.md, "The fused stage's articulation settings").
FUSED_ALIGNED_WEIGHT = 0.5
FUSED_IMU_LR_SCALE = 0.1
# The fused model's fingers start as the IMU-only model's (train.py --imu-finger-base, nets.FingerBase):
# chosen on validation (BENCHMARKS.md, "The IMU finger base").
FUSED_IMU_FINGER_BASE = True
# train.CROP_RECIPES' names, spelled out so that parsing the arguments does not import torch;
# tests/test_pipeline.py holds them equal.
CROP_RECIPE_NAMES = ["shard", "tracker", "loop", "shard-half", "plain"]
# The simulator's default distal flexion (sim/src/session.rs DEFAULT_DISTAL_FLEX_RAD, rad), which the
# committed models are trained on; tests/test_pipeline.py holds them equal.
DISTAL_FLEX_RAD = 0.5


# `--fine-tune`: the committed models rebuilt from their ONNX files (avi_ht.from_onnx) and trained on
# for this many epochs at this learning rate (x0.1 for the last quarter), chosen on validation through
# the daemon (BENCHMARKS.md, "Issue 24: the committed models fine-tuned on the loop recipe").
FINE_TUNE_EPOCHS = 5
FINE_TUNE_LR = 2e-4
# What --fine-tune trains on: every model that reads the cameras, so that each keeps its one-view
# wrist (the daemon's `detector.one_view_depth_gain` is one setting for the fused model and its
# vision-only fall-back), and the control with them (Table 1's control still gets as much training
# as the fused model). The IMU-only model stays as committed.
FINE_TUNED = {"fused": "avi_ht_ume", "vision": "umetrack_vision", "vision_control": CONTROL_NAME}


def run(cmd, **kw):
    print("+", " ".join(str(c) for c in cmd), flush=True)
    subprocess.run([str(c) for c in cmd], check=True, **kw)


def ensure_dataset(data: Path, distal_flex=None, bimanual=None):
    """Make the dataset if it is missing; with `distal_flex` (rad, `avi-ht dataset --distal-flex`) or
    `bimanual` (`avi-ht dataset --bimanual`, two-hand shards too) make it so, or refuse one that was
    made otherwise, so that a path never stands for other data."""
    manifest = data / "manifest.json"
    if manifest.exists():
        made = json.loads(manifest.read_text())
        made_with = made.get("distal_flex_rad")
        if distal_flex is not None and made_with != distal_flex:
            raise SystemExit(f"--distal-flex {distal_flex}: {data} was made with distal_flex_rad {made_with} "
                             f"({manifest}); give another --data or remove it")
        if bimanual is not None and bool(made.get("bimanual", False)) != bimanual:
            has = "has" if made.get("bimanual") else "has no"
            raise SystemExit(f"{'--bimanual' if bimanual else 'without --bimanual'}: {data} {has} two-hand shards "
                             f"({manifest}); give another --data or remove it")
        return
    run(["cargo", "build", "--release", "--bin", "avi-ht"], cwd=REPO)
    extra = [] if distal_flex is None else ["--distal-flex", distal_flex]
    extra += ["--bimanual"] if bimanual else []
    run([REPO / "target" / "release" / "avi-ht", "dataset", "-o", data, *extra], cwd=REPO)


class Stage:
    """One model to train: its run directory and its `avi_ht.train` command (without --threads)."""

    def __init__(self, kind, args, runs: Path, run_name=None, init_from=None, epochs=None, lr=None):
        self.run_dir = runs / (run_name or kind)
        epochs = epochs or args.epochs or EPOCHS[args.profile][kind]
        self.epochs = int(epochs)
        cmd = [sys.executable, "-m", "avi_ht.train"] if args.gpus <= 1 else [
            sys.executable, "-m", "torch.distributed.run", f"--nproc_per_node={args.gpus}", "-m", "avi_ht.train"]
        cmd += ["--kind", kind, "--data", args.data, "--run-dir", self.run_dir, "--epochs", epochs,
                "--profile", TRAIN_PROFILE.get(args.profile, args.profile), "--crop-recipe", args.crop_recipe]
        if kind == "fused" and init_from is None:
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
            if FUSED_IMU_FINGER_BASE and not args.no_imu_finger_base:
                cmd += ["--imu-finger-base"]
        if lr is not None:
            cmd += ["--lr", lr]
        self.cmd = [str(c) for c in cmd]

    @property
    def done(self):
        return (self.run_dir / "summary.json").exists()


def run_wave(stages, threads: int, jobs: int):
    """Train `stages`, which do not depend on each other, `jobs` at a time. One stage alone gets all
    `threads`; side by side each gets its share. On 2 cores two 1-thread stages side by side finish
    in about the time of one 2-thread stage alone (BENCHMARKS.md, "Training time"): PyTorch's second
    thread gains these small models little. Side by side each stage writes its output to
    `<run dir>/train.log`; a failed stage stops the others and is named with its log."""
    todo = []
    for s in stages:
        if s.done:
            print(f"{s.run_dir.name}: already trained ({s.run_dir / 'summary.json'})", flush=True)
        else:
            todo.append(s)
    if len(todo) <= 1 or jobs <= 1:
        for s in todo:
            run([*s.cmd, "--threads", threads], cwd=MODELS)
        return
    share = max(1, threads // min(jobs, len(todo)))
    pending, running = list(todo), []
    # On a terminal, one line that says how far each stage has got (their output is in their
    # logs); off a terminal nothing extra (the logs are the record).
    tty = sys.stdout.isatty()
    try:
        while pending or running:
            while pending and len(running) < jobs:
                s = pending.pop(0)
                s.run_dir.mkdir(parents=True, exist_ok=True)
                log = open(s.run_dir / "train.log", "a")
                cmd = [*s.cmd, "--threads", str(share)]
                print("+", " ".join(cmd), f"> {s.run_dir / 'train.log'}", flush=True)
                running.append((s, subprocess.Popen(cmd, cwd=MODELS, stdout=log, stderr=subprocess.STDOUT), log))
            time.sleep(1.0)
            if tty and running:
                line = status_line([(s.run_dir.name, s.run_dir / "train.log", s.epochs) for s, _, _ in running])
                print(f"\r\033[K{line}", end="", flush=True)
            for item in list(running):
                s, proc, log = item
                if proc.poll() is None:
                    continue
                running.remove(item)
                log.close()
                if tty:
                    print("\r\033[K", end="", flush=True)
                if proc.returncode != 0:
                    raise SystemExit(f"{s.run_dir.name}: training failed (exit {proc.returncode}); "
                                     f"see {s.run_dir / 'train.log'}")
                print(f"{s.run_dir.name}: trained", flush=True)
    finally:
        for s, proc, log in running:  # a failure or Ctrl-C: the others stop; rerunning resumes them
            proc.terminate()
            proc.wait()
            log.close()


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--data", type=Path, default=REPO / "out" / "dataset")
    p.add_argument("--runs", type=Path, default=MODELS / "runs")
    p.add_argument("--profile", choices=list(EPOCHS), default="cpu")
    p.add_argument("--gpus", type=int, default=1, help="GPUs for DDP (torchrun); 1 = no DDP")
    p.add_argument("--threads", type=int, default=2, help="PyTorch threads in all, shared by the stages that run side by side")
    p.add_argument("--jobs", type=int,
                   help="stages trained side by side (default: 2 for the CPU profiles, 1 with --gpus or --profile gpu)")
    p.add_argument("--epochs", type=int, help="override the profile's epochs (for quick trials)")
    p.add_argument("--crop-recipe", choices=CROP_RECIPE_NAMES, default="shard",
                   help="crop augmentation (models/README.md); 'shard' made the committed models")
    p.add_argument("--skip-control", action="store_true",
                   help="no control run (saves about as long as the fused stage; the evaluation then has no control row)")
    p.add_argument("--distal-flex", type=float, default=DISTAL_FLEX_RAD,
                   help="rad: make the dataset with `avi-ht dataset --distal-flex`, or check that --data was made so "
                        "(default: the simulator's, %(default)s)")
    p.add_argument("--bimanual", action="store_true",
                   help="train on the two-hand shards too (`avi-ht dataset --bimanual`, docs/dataset.md): a "
                        "crop may hold the other hand, as in the tracker's two-hand sessions")
    p.add_argument("--fine-tune", action="store_true",
                   help="train the committed fused, vision-only and control models on instead of training from "
                        "scratch: each rebuilt from its ONNX file (avi_ht.from_onnx), trained --epochs more (default "
                        f"{FINE_TUNE_EPOCHS}) at --lr, exported; the IMU-only and detector models stay")
    p.add_argument("--lr", type=float, help=f"learning rate of a --fine-tune run (default {FINE_TUNE_LR})")
    p.add_argument("--skip-eval", action="store_true")
    p.add_argument("--detector-data", type=Path, default=REPO / "out" / "detector-dataset",
                   help="the hand detector's shards (`avi-ht detector-dataset`; made if missing)")
    p.add_argument("--skip-detector", action="store_true",
                   help="keep the committed hand detector (it does not depend on the pose models)")
    p.add_argument("--no-head-gravity", action="store_true",
                   help="a fused model without the headset-gravity tilt correction (nets.TiltCorrection), as before 2026-12-16")
    p.add_argument("--no-imu-finger-base", action="store_true",
                   help="a fused model that learns its fingers in its own head, as before 2026-12-18 (nets.FingerBase)")
    args = p.parse_args(argv)
    if args.lr is not None and not args.fine_tune:
        p.error("--lr is for --fine-tune (training from scratch uses the paper's)")
    if args.jobs is None:
        args.jobs = 1 if args.profile == "gpu" or args.gpus > 1 else 2
    args.data = args.data.resolve()
    return args


def main(argv=None):
    args = parse_args(argv)
    runs = args.runs.resolve()
    t0 = time.time()
    ensure_dataset(args.data, args.distal_flex, args.bimanual)
    if args.fine_tune:
        fine_tune(args, runs)
        print(f"pipeline done in {time.time() - t0:.0f} s", flush=True)
        return
    # Two waves: vision-only and IMU-only do not depend on each other; the fused model starts from
    # both, the control from vision-only.
    run_wave([Stage("vision", args, runs), Stage("imu", args, runs)], args.threads, args.jobs)
    second = [Stage("fused", args, runs)]
    if not args.skip_control:
        # Control for the evaluation: the vision-only model trained on from its best checkpoint for
        # as many epochs as the fused model got on top of it, so that "fused vs vision" is not "more
        # training vs less". Committed beside the models; its row is reported next to the baseline's.
        fused_epochs = args.epochs or EPOCHS[args.profile]["fused"]
        second.append(Stage("vision", args, runs, run_name="vision_control", init_from=runs / "vision" / "best.pt",
                            epochs=fused_epochs))
    run_wave(second, args.threads, args.jobs)
    from .export import export  # imported late: the training stages do not need onnx
    for kind, name in NAMES.items():
        export(runs / kind / "best.pt", name, args.data, MODELS)
    control_args = ["--no-control"]
    if not args.skip_control:
        export(runs / "vision_control" / "best.pt", CONTROL_NAME, args.data, MODELS)
        control_args = []
    elif (MODELS / f"{CONTROL_NAME}.onnx").exists():
        print(f"--skip-control: models/{CONTROL_NAME}.onnx is from an earlier run and no control of the new "
              "models; the evaluation leaves it out", flush=True)
    if not args.skip_eval:
        from . import evaluate
        evaluate.main(["--data", str(args.data), "--runs", str(runs), *control_args])
    if not args.skip_detector:
        # The hand detector (docs/detector.md): its own shards, about 11 + 7 min on 2 cores.
        if not (args.detector_data / "manifest.json").exists():
            run(["cargo", "build", "--release", "--bin", "avi-ht"], cwd=REPO)
            run([REPO / "target" / "release" / "avi-ht", "detector-dataset", "-o", args.detector_data], cwd=REPO)
        run([sys.executable, "-m", "avi_ht.train_detector", "--data", args.detector_data, "--out", MODELS,
             "--threads", args.threads], cwd=MODELS)
    print(f"pipeline done in {time.time() - t0:.0f} s", flush=True)


def fine_tune_stages(args, runs: Path):
    """The --fine-tune stages: each committed model rebuilt into runs/onnx/<name>.pt, trained on."""
    epochs = args.epochs or FINE_TUNE_EPOCHS
    lr = args.lr if args.lr is not None else FINE_TUNE_LR
    stages = []
    for run_name, name in FINE_TUNED.items():
        if run_name == "vision_control" and args.skip_control:
            continue
        kind = "fused" if run_name == "fused" else "vision"
        stages.append((Stage(kind, args, runs, run_name=run_name, init_from=runs / "onnx" / f"{name}.pt",
                             epochs=epochs, lr=lr), name))
    return stages


def fine_tune(args, runs: Path):
    stages = fine_tune_stages(args, runs)
    for stage, name in stages:
        rebuilt = runs / "onnx" / f"{name}.pt"
        if not stage.done:  # always from the file committed now (a resumed stage reads its checkpoint instead)
            run([sys.executable, "-m", "avi_ht.from_onnx", "--onnx", MODELS / f"{name}.onnx", "--data", args.data,
                 "--out", rebuilt], cwd=MODELS)
    run_wave([s for s, _ in stages], args.threads, args.jobs)
    from .export import export
    for stage, name in stages:
        export(stage.run_dir / "best.pt", name, args.data, MODELS)
    if not args.skip_eval:
        from . import evaluate
        evaluate.main(["--data", str(args.data), "--runs", str(runs),
                       *(["--no-control"] if args.skip_control else [])])


if __name__ == "__main__":
    main()
