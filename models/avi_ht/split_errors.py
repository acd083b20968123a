"""The vision-only and IMU-only models' errors on one split of a dataset, all frames and heavily
occluded ones: for checking a simulator change on validation (models/evaluate scores the test
split only, and is never used to choose).

    .venv/bin/python -m avi_ht.split_errors DATASET SPLIT MODELS_DIR [MODELS_DIR...]   (from models/)

Each MODELS_DIR holds umetrack_vision.onnx and/or imu_tracker.onnx. For each model it also prints
"hidden/seen": its articulation error on landmarks the object hides in both views over the error on
the same landmarks where a camera sees them (landmark by landmark, weighted by how often each is
hidden): near 1 means a hidden fingertip can be read off what is seen."""
import sys
from pathlib import Path

import numpy as np
import torch

from . import data as D
from .evaluate import HEAVY_OCCLUSION, OnnxModel, landmark_errors, with_shard_index
from .hand import HandKinematics

MODELS = (("vision", "umetrack_vision"), ("imu", "imu_tracker"))


def hidden_by_object(visibility):
    """[N,21]: the landmark is hidden by the object in at least one view and seen in none
    (visibility [N,2,21], docs/dataset.md: 0 seen, 1 out of view, 2 hidden by the object, 3 by the hand)."""
    return ((visibility == 1) | (visibility == 2)).all(1) & (visibility == 2).any(1)


def hidden_over_seen(split, err_t, min_hidden=50):
    """Ratio of the articulation errors [N,21] on landmarks hidden by the object in both views to the
    same landmarks' errors where at least one view sees them; landmarks hidden fewer than
    `min_hidden` times, or that the wrist fixes (no error), are left out."""
    vis = split.arrays["visibility"]
    seen = (vis == 0).any(1)
    by_object = hidden_by_object(vis)
    hidden_sum = seen_sum = 0.0
    for j in range(err_t.shape[1]):
        h, s = by_object[:, j], seen[:, j]
        if h.sum() < min_hidden or s.sum() == 0 or err_t[s, j].mean() < 1e-6:
            continue
        hidden_sum += err_t[h, j].sum()
        seen_sum += err_t[s, j].mean() * h.sum()
    return hidden_sum / seen_sum if seen_sum > 0 else float("nan")


def main(argv):
    if len(argv) < 3:
        raise SystemExit(__doc__)
    data, split_name, dirs = Path(argv[0]), argv[1], [Path(a) for a in argv[2:]]
    for d in dirs:
        if not any((d / f"{name}.onnx").exists() for _, name in MODELS):
            raise SystemExit(f"{d}: holds neither umetrack_vision.onnx nor imu_tracker.onnx")
    torch.set_num_threads(2)
    split = with_shard_index(D.load_split(data, split_name))
    heavy = split.arrays["occlusion_ratio"] >= HEAVY_OCCLUSION
    fk = HandKinematics()
    print(f"{data} {split_name}: {len(split)} frames, {int(heavy.sum())} heavily occluded")
    for d in dirs:
        for kind, name in MODELS:
            if not (d / f"{name}.onnx").exists():
                continue
            pred = OnnxModel(name, d).run_split(split)
            err, err_t = landmark_errors(fk, split, pred, with_wrist=kind == "vision")
            angle = np.abs(pred["joint_angles"][:, :20] - split.arrays["joint_angles"][:, :20]).mean(1)
            # The wrist's position error (mm; the IMU-only model holds no wrist).
            wrist = np.linalg.norm(pred["rig_from_wrist"][:, :3, 3] - split.arrays["rig_from_wrist"][:, :3, 3], axis=1)
            row = [f"{d / name}", f"hidden/seen {hidden_over_seen(split, err_t):.2f}"]
            for sel, label in ((slice(None), "all"), (heavy, "heavily occluded")):
                mkpe = f"MKPE {err[sel].mean():.2f} wrist {wrist[sel].mean():.2f} " if err is not None else ""
                row.append(f"{label}: {mkpe}MKPE.T {err_t[sel].mean():.2f} angle {np.degrees(angle[sel].mean()):.2f} deg")
            print(" | ".join(row), flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
