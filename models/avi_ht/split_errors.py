"""The vision-only and IMU-only models' errors on one split of a dataset, all frames and heavily
occluded ones: for checking a simulator change on validation (models/evaluate scores the test
split only, and is never used to choose).

    .venv/bin/python -m avi_ht.split_errors DATASET SPLIT MODELS_DIR [MODELS_DIR...]   (from models/)

Each MODELS_DIR holds umetrack_vision.onnx and/or imu_tracker.onnx."""
import sys
from pathlib import Path

import numpy as np
import torch

from . import data as D
from .evaluate import HEAVY_OCCLUSION, OnnxModel, landmark_errors, with_shard_index
from .hand import HandKinematics

MODELS = (("vision", "umetrack_vision"), ("imu", "imu_tracker"))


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
            row = [f"{d / name}"]
            for sel, label in ((slice(None), "all"), (heavy, "heavily occluded")):
                mkpe = f"MKPE {err[sel].mean():.2f} wrist {wrist[sel].mean():.2f} " if err is not None else ""
                row.append(f"{label}: {mkpe}MKPE.T {err_t[sel].mean():.2f} angle {np.degrees(angle[sel].mean()):.2f} deg")
            print(" | ".join(row), flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
