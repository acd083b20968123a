"""How much of the distal finger flexion a model reads: the same validation sessions generated with
and without `avi-ht dataset --distal-flex` (docs/simulator.md) differ only in the PIP/DIP flexion
that the MCP does not share, so regressing a model's long-finger PIP minus the lockstep session's
true PIP on that difference gives the share it reads (slope 1: all of it; 0: none), split by
whether the finger's tip and DIP are hidden by the object in both views.

    .venv/bin/python -m avi_ht.distal_reading LOCKSTEP_DATASET DISTAL_DATASET MODELS_DIR [MODELS_DIR...]

(from models/). Each MODELS_DIR holds umetrack_vision.onnx and/or imu_tracker.onnx."""
import json
import sys
from pathlib import Path

import numpy as np
import torch

from . import data as D
from .evaluate import OnnxModel, with_shard_index
from .split_errors import hidden_by_object

PIP = [4 * f + 2 for f in range(1, 5)]  # the long fingers' PIP flexion DoFs
MODELS = ("umetrack_vision", "imu_tracker")


# Manifest fields that describe a generation run rather than the sessions in it.
RUN_FIELDS = {"frames", "bytes", "wall_s", "frames_per_s", "shards"}


def check_pair(lock_dir: Path, distal_dir: Path):
    """Refuse (SystemExit naming both) unless the two datasets were made with the same settings but
    `--distal-flex`, off in the first and on in the second (their manifests; read before the shards)."""
    lock_m, distal_m = (json.loads((d / "manifest.json").read_text()) for d in (lock_dir, distal_dir))
    flex = lambda m: m.get("distal_flex_rad", 0.0)  # manifests older than the knob: off
    if flex(lock_m) != 0.0 or flex(distal_m) <= 0.0:
        raise SystemExit(f"{lock_dir} must be made without --distal-flex and {distal_dir} with it "
                         f"(their distal_flex_rad: {flex(lock_m)}, {flex(distal_m)})")
    settings = lambda m: {k: v for k, v in m.items() if k not in RUN_FIELDS | {"distal_flex_rad"}}
    if settings(lock_m) != settings(distal_m):
        differ = sorted(k for k in settings(lock_m).keys() | settings(distal_m).keys()
                        if settings(lock_m).get(k) != settings(distal_m).get(k))
        raise SystemExit(f"{lock_dir} and {distal_dir} differ in more than --distal-flex: {', '.join(differ)}")


def check_same_sessions(lock_dir: Path, distal_dir: Path, lock, distal):
    """Refuse unless the two loaded validation splits are the same sessions (identical wrists)."""
    if not np.array_equal(lock.arrays["rig_from_wrist"], distal.arrays["rig_from_wrist"]):
        raise SystemExit(f"{lock_dir} and {distal_dir} are not the same sessions (their wrists differ)")


def tip_hidden_by_object(visibility):
    """[N,4]: the long finger's tip and DIP are hidden by the object (or out of view) in both views,
    and the object hides at least one of them (docs/dataset.md visibility codes)."""
    hidden = hidden_by_object(visibility)
    # Tip and DIP of each long finger (docs/hand-model.md landmark order).
    return np.stack([hidden[:, [f, 8 + 3 * (f - 1) + 2]].all(1) for f in range(1, 5)], 1)


def reading(true_distal, predicted_distal):
    """Least-squares slope through the origin of the predicted on the true distal flexion."""
    x, y = true_distal.ravel(), predicted_distal.ravel()
    return float((x * y).sum() / max((x * x).sum(), 1e-12))


def reading_row(label, true_distal, predicted_distal, hidden):
    """One printed line: the reading on all finger-frames, where the tip is seen, where it is hidden."""
    row = [f"{label}: reads"]
    for sel, name in ((np.ones_like(hidden), "all"), (~hidden, "tip seen"), (hidden, "tip hidden")):
        row.append(f"{name} {reading(true_distal[sel], predicted_distal[sel]):.2f}")
    return " | ".join(row)


def main(argv):
    if len(argv) < 3:
        raise SystemExit(__doc__)
    lock_dir, distal_dir, dirs = Path(argv[0]), Path(argv[1]), [Path(a) for a in argv[2:]]
    torch.set_num_threads(2)
    check_pair(lock_dir, distal_dir)
    lock = D.load_split(lock_dir, "val")
    distal = with_shard_index(D.load_split(distal_dir, "val"))
    check_same_sessions(lock_dir, distal_dir, lock, distal)
    lock_pip = lock.arrays["joint_angles"][:, PIP]
    true = distal.arrays["joint_angles"][:, PIP] - lock_pip
    hidden = tip_hidden_by_object(distal.arrays["visibility"])
    print(f"{distal_dir} val: distal flexion of the long fingers' PIP, standard deviation {true.std():.3f} rad; "
          f"{int(hidden.sum())} of {hidden.size} finger-frames with tip and DIP hidden by the object")
    for d in dirs:
        for name in MODELS:
            if not (d / f"{name}.onnx").exists():
                continue
            pred = OnnxModel(name, d).run_split(distal)["joint_angles"][:, PIP] - lock_pip
            print(reading_row(f"{d / name}", true, pred, hidden), flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
