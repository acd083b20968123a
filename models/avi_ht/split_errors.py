"""The vision-only, IMU-only and fused models' errors on one split of a dataset, all frames and
heavily occluded ones: for checking a simulator or training change on validation (models/evaluate
scores the test split only, and is never used to choose).

    .venv/bin/python -m avi_ht.split_errors [--turn-crops] [--by-activity] [--no-glove] DATASET SPLIT MODELS_DIR...
    (from models/)

--turn-crops re-renders every crop with a camera turned as the training's fast-motion augmentation
turns it (`data.turn_crops`): a model that finds the hand in the pixels keeps its errors, one that reads
it off where the crop was placed (from the previous frame's true pose) does not. --by-activity adds,
per model with a wrist, its wrist errors on each activity's heavily occluded frames. --no-glove
scores the fused model a second time with every IMU missing (as the tracker reports a lost glove;
the fused model is trained with that on 3% of its frames) and, where the folder also holds
vision-only, splits the fused model's gain as the evaluation's "glove lost" section does
(evaluate.glove_lost_rows): its wrist-position part (no IMU input reaches it), the rest, and the
glove's share (no glove -> glove).

Each MODELS_DIR holds any of umetrack_vision.onnx, imu_tracker.onnx and avi_ht_ume.onnx. Where it
holds both the vision-only and the fused model it also prints the fused model's reductions
against vision (MKPE, F.MKPE; all frames and heavily occluded: issue 3's occlusion target asks
for larger ones on the occluded frames). For each model it also prints the wrist's position (mm)
and rotation (deg) errors (with the rotation's tilt part: gravity's direction in the wrist frame,
where the shards hold the headset's gravity; the rest is heading), and "hidden/seen": its
articulation error on landmarks the object hides in both views over the error on the same
landmarks where a camera sees them (landmark by landmark, weighted by how often each is hidden):
near 1 means a hidden fingertip can be read off what is seen."""
import sys
from pathlib import Path

import numpy as np
import torch

from . import data as D
from .evaluate import (HEAVY_OCCLUSION, OnnxModel, glove_lost_rows, landmark_errors, sensor_subset, with_shard_index,
                       wrist_position_error_mm, wrist_rotation_error_deg, wrist_tilt_error_deg)
from .hand import HandKinematics
from .losses import table_row

MODELS = (("vision", "umetrack_vision"), ("imu", "imu_tracker"), ("fused", "avi_ht_ume"))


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
    options = ("--turn-crops", "--by-activity", "--no-glove")
    turned, by_activity, no_glove = (o in argv for o in options)
    argv = [x for x in argv if x not in options]
    unknown = [x for x in argv if x.startswith("--")]
    if unknown:
        raise SystemExit(f"split_errors: unknown option {unknown[0]} (known: {', '.join(options)})\n{__doc__}")
    if len(argv) < 3:
        raise SystemExit(__doc__)
    data, split_name, dirs = Path(argv[0]), argv[1], [Path(a) for a in argv[2:]]
    for d in dirs:
        if not any((d / f"{name}.onnx").exists() for _, name in MODELS):
            raise SystemExit(f"{d}: holds none of " + ", ".join(f"{name}.onnx" for _, name in MODELS))
    torch.set_num_threads(2)
    split = with_shard_index(D.load_split(data, split_name))
    heavy = split.arrays["occlusion_ratio"] >= HEAVY_OCCLUSION
    fk = HandKinematics()
    if turned:
        D.turn_crops(split)
    print(f"{data} {split_name}: {len(split)} frames, {int(heavy.sum())} heavily occluded"
          + (", crops turned (--turn-crops)" if turned else ""))
    for d in dirs:
        tables, preds = {}, {}
        for kind, name in MODELS:
            if not (d / f"{name}.onnx").exists():
                continue
            model = OnnxModel(name, d)
            runs = [(kind, name, None)]
            if no_glove and kind == "fused":
                # Every IMU missing, as the tracker reports a lost glove (imu_valid 0, features zero).
                runs.append(("fused, no glove", f"{name} with every IMU missing", sensor_subset(split, [])))
            for label, shown, override in runs:
                preds[label] = model.run_split(split, imu_override=override)
                tables[label] = score(fk, split, heavy, preds[label], with_wrist=kind != "imu", shown=d / shown,
                                      by_activity=by_activity)
        if "vision" in tables and "fused" in tables:
            print(f"{d}: " + occlusion_gains(tables["vision"], tables["fused"]), flush=True)
            if no_glove:
                parts = glove_lost_rows(fk, split, heavy, preds["vision"], preds["fused, no glove"], preds["fused"])
                for step, g in parts["reductions"].items():
                    print(f"  {step}: " + ", ".join(f"{m} {g['all'][m]:.2f}% all, {g['heavy'][m]:.2f}% heavily occluded"
                                                    for m in ("MKPE", "F.MKPE")), flush=True)


def score(fk, split, heavy, pred, with_wrist, shown, by_activity):
    """Prints one model's row (and its per-activity wrist lines) and returns its table rows, all
    frames and heavily occluded."""
    err, err_t = landmark_errors(fk, split, pred, with_wrist=with_wrist)
    tables = {label: table_row(None if err is None else err[sel], err_t[sel])
              for sel, label in ((slice(None), "all"), (heavy, "heavily occluded"))}
    angle = np.abs(pred["joint_angles"][:, :20] - split.arrays["joint_angles"][:, :20]).mean(1)
    # The wrist's position error (mm; the IMU-only model holds no wrist).
    wrist = wrist_position_error_mm(split, pred)
    wrist_deg = wrist_rotation_error_deg(split.arrays["rig_from_wrist"], pred["rig_from_wrist"])
    a = split.arrays
    tilt_deg = (wrist_tilt_error_deg(a["rig_from_wrist"], pred["rig_from_wrist"], a["gravity_in_rig"], a["hand_side"])
                if "gravity_in_rig" not in split.lacking else np.full(len(split), np.nan))
    row = [f"{shown}", f"hidden/seen {hidden_over_seen(split, err_t):.2f}"]
    for sel, label in ((slice(None), "all"), (heavy, "heavily occluded")):
        t = tables[label]
        mkpe = (f"MKPE {t['MKPE']:.2f} F.MKPE {t['F.MKPE']:.2f} wrist {wrist[sel].mean():.2f} mm "
                f"{wrist_deg[sel].mean():.2f} deg (tilt {np.nanmean(tilt_deg[sel]):.2f}) ") if err is not None else ""
        row.append(f"{label}: {mkpe}MKPE.T {t['MKPE.T']:.2f} angle {np.degrees(angle[sel].mean()):.2f} deg")
    print(" | ".join(row), flush=True)
    if by_activity and err is not None:
        print(wrist_by_activity(split, heavy, wrist, wrist_deg), flush=True)
    return tables


def wrist_by_activity(split, heavy, wrist_mm, wrist_deg, min_frames=20) -> str:
    """Per activity with at least `min_frames` heavily occluded frames: their count and the wrist's
    mean position (mm) and rotation (deg) errors on them."""
    activity = np.array([split.activities[int(a)] for a in split.arrays["activity"]])
    lines = []
    for name in sorted(set(activity)):
        sel = heavy & (activity == name)
        if sel.sum() >= min_frames:
            lines.append(f"  {name:28s} {int(sel.sum()):5d} occluded frames  wrist {wrist_mm[sel].mean():6.2f} mm "
                         f"{wrist_deg[sel].mean():5.2f} deg")
    return "\n".join(lines)


def occlusion_gains(vision: dict, fused: dict) -> str:
    """The fused model's reductions (%) against vision-only, all frames and heavily occluded."""
    parts = []
    for metric in ("MKPE", "F.MKPE"):
        gains = [100.0 * (vision[k][metric] - fused[k][metric]) / vision[k][metric] for k in ("all", "heavily occluded")]
        verdict = "larger" if gains[1] > gains[0] else "not larger"
        parts.append(f"{metric} reduction {gains[0]:.2f}% all, {gains[1]:.2f}% heavily occluded ({verdict} there)")
    return "; ".join(parts)


if __name__ == "__main__":
    main(sys.argv[1:])
