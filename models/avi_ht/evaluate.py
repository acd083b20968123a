"""Evaluation of the exported models on the held-out test split (unseen subjects), from ONNX Runtime:
the paper's Table 1 (all frames and heavily occluded frames), per-DoF angle errors and their CDF,
per-finger IMU contribution and per-activity heatmaps, IMU noise and time-shift sensitivity.
The EKF row runs the Rust EKF (`avi-ht ekf`) on the vision model's predictions, with its noise
settings chosen on the validation split.

    models/evaluate            (after models/train; writes models/eval/)
"""

import argparse
import json
import subprocess
import time
from pathlib import Path

import numpy as np
import onnxruntime as ort
import torch

from . import data as D
from .export import MODELS_DIR, session_options
from .hand import DOF_NAMES, FINGER_LANDMARKS, HandKinematics
from .losses import landmarks_in_rig, table_row
from .nets import OUTPUT_NAMES
from .names import CONTROL_NAME
from .progress import StepProgress

REPO = MODELS_DIR.parent
EVAL_DIR = MODELS_DIR / "eval"
HEAVY_OCCLUSION = 0.6  # heavily occluded: at least 60% of the landmarks hidden (mean of cameras); 21% of test frames
SHIFTS = [-4, -3, -2, -1, 0, 1, 2, 3, 4]  # in shard frames = 0.1 s (10 Hz shards)
NOISE_SCALES = [0.0, 0.5, 1.0, 1.5, 2.0]
# (white noise, bias instability) factors of the noise study: each knob x0..x2 with the other at x1,
# and white noise far beyond the floor, to show where it starts to matter.
NOISE_LEVELS = ([("white", k, 1.0) for k in NOISE_SCALES] + [("white", k, 1.0) for k in (10.0, 50.0)]
                + [("bias", 1.0, k) for k in NOISE_SCALES])
# The noise study regenerates the test split per level; to keep that short it uses these 6 of the
# 18 activities (all levels, x1 included, on the same subset).
NOISE_ACTIVITIES = "cutting_with_knife,cutting_with_scissors,using_screwdriver,typing_on_keyboard,opening_jar,hammering_nail"
ROWS = ["UMETrack (vision only)", "UMETrack + EKF", "IMU-Tracker (IMU only)", "AVI-HT-UME (ours)"]
CONTROL_ROW = "control: vision only, trained as long as AVI-HT-UME"
NO_GLOVE_ROW = "AVI-HT-UME (ours), every IMU missing"
WITH_FUSED_POSITION_ROW = "UMETrack (vision only) with AVI-HT-UME's wrist position"
GLOVE_LOST_COLUMNS = ("MKPE", "F.MKPE", "MKPE.T", "wrist mm", "wrist deg")


class OnnxModel:
    def __init__(self, name, models_dir=MODELS_DIR):
        path = models_dir / f"{name}.onnx"
        self.session = ort.InferenceSession(str(path), session_options(2), providers=["CPUExecutionProvider"])
        inputs = {i.name: i for i in self.session.get_inputs()}
        self.state_shape = list(inputs["state_in"].shape)
        # Contract version 1 models predate the headset's gravity input.
        self.takes_gravity = "gravity_in_rig" in inputs

    def run_split(self, split, imu_override=None, only_view=None):
        """Predictions for every frame, shard by shard, the recurrent state carried within a shard
        (one session) and reset at its start. imu_override(i) -> (window, valid) replaces the IMU;
        only_view = 0 or 1 drops the other camera as the tracker sends a view it could not crop
        (black crop, crop_valid 0, placeholder intrinsics)."""
        a = split.arrays
        n = len(split)
        angles = np.zeros((n, 22), np.float32)
        wrist = np.zeros((n, 4, 4), np.float32)
        attention = np.zeros((n, 12), np.float32)
        state = None
        for i in range(n):
            if i in split.shard_starts_set:
                state = np.zeros(self.state_shape, np.float32)
            window, valid = (a["imu_window"][i], a["imu_valid"][i]) if imu_override is None else imu_override(i)
            feed = {
                "crops": (a["crops"][i:i + 1].astype(np.float32) / 255.0),
                "crop_intrinsics": a["crop_intrinsics"][i:i + 1],
                "rig_from_crop": a["rig_from_crop"][i:i + 1],
                "crop_valid": a["crop_valid"][i:i + 1].astype(np.float32),
                "imu_window": window[None].astype(np.float32),
                "imu_valid": valid[None].astype(np.float32),
                "state_in": state,
            }
            if self.takes_gravity:
                feed["gravity_in_rig"] = a["gravity_in_rig"][i:i + 1].astype(np.float32)
            if only_view is not None:
                dropped = 1 - only_view
                feed["crops"][0, dropped] = 0.0
                feed["crop_valid"][0, dropped] = 0.0
                feed["crop_intrinsics"] = feed["crop_intrinsics"].copy()
                feed["crop_intrinsics"][0, dropped] = D.PLACEHOLDER_INTRINSICS
            out = dict(zip(OUTPUT_NAMES, self.session.run(OUTPUT_NAMES, feed)))
            state = out["state_out"]
            angles[i], wrist[i], attention[i] = out["joint_angles"][0], out["rig_from_wrist"][0], out["imu_attention"][0]
        return {"joint_angles": angles, "rig_from_wrist": wrist, "imu_attention": attention}


def landmark_errors(fk, split, pred, with_wrist=True):
    """Per-landmark errors [N,21] (mm): with the predicted wrist, and with the true wrist (.T)."""
    a = split.arrays
    t = lambda x: torch.from_numpy(np.ascontiguousarray(x)).float()
    side, scale, gt = t(a["hand_side"]), t(a["hand_scale"]), t(a["landmarks_rig"])
    angles = t(pred["joint_angles"])
    with torch.no_grad():
        aligned = landmarks_in_rig(fk, angles, t(a["rig_from_wrist"]), side, scale)
        err_t = (aligned - gt).norm(dim=-1).numpy()
        err = None
        if with_wrist:
            full = landmarks_in_rig(fk, angles, t(pred["rig_from_wrist"]), side, scale)
            err = (full - gt).norm(dim=-1).numpy()
    return err, err_t


def wrist_position_error_mm(split, pred):
    """[N] distance between the true and the predicted wrist position, mm."""
    return np.linalg.norm(pred["rig_from_wrist"][:, :3, 3] - split.arrays["rig_from_wrist"][:, :3, 3], axis=1)


def wrist_rotation_error_deg(rig_from_wrist_true, rig_from_wrist_pred):
    """[N] angle of the rotation between the true and the predicted wrist orientation, degrees."""
    r = np.einsum("nji,njk->nik", rig_from_wrist_true[:, :3, :3], rig_from_wrist_pred[:, :3, :3])
    cos = (np.trace(r, axis1=1, axis2=2) - 1.0) / 2.0
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def wrist_tilt_error_deg(rig_from_wrist_true, rig_from_wrist_pred, gravity_in_rig, hand_side):
    """[N] the part of the wrist's rotation error that gravity observes: the angle between the true
    and the predicted direction of gravity in the wrist frame (the rest is heading, about gravity).
    gravity_in_rig is the shards' (x negated for right hands, zeros when unknown: NaN there)."""
    g = gravity_in_rig.astype(np.float64).copy()
    g[:, 0] *= 1.0 - 2.0 * hand_side  # back to the rig frame
    norm = np.linalg.norm(g, axis=1)
    g = g / np.where(norm > 0, norm, 1.0)[:, None]
    in_true = np.einsum("nji,nj->ni", rig_from_wrist_true[:, :3, :3], g)
    in_pred = np.einsum("nji,nj->ni", rig_from_wrist_pred[:, :3, :3], g)
    cos = np.clip((in_true * in_pred).sum(1), -1.0, 1.0)
    return np.where(norm > 0.5, np.degrees(np.arccos(cos)), np.nan)


def glove_lost_rows(fk, split, heavy, vision: dict, no_glove: dict, fused: dict) -> dict:
    """Where the fused model's gain over vision-only comes from. Rows (errors on all and on heavily
    occluded frames): vision-only; vision-only with the fused model's wrist position (a composite:
    that position reads no IMU input, so this is the part of the gain the glove cannot give); the
    fused model without the glove; the fused model. Reductions: the whole gain, its wrist-position
    part, the rest (rotation and fingers), and the glove's share (no glove -> glove)."""
    with_fused_position = {**vision, "rig_from_wrist": vision["rig_from_wrist"].copy()}
    with_fused_position["rig_from_wrist"][:, :3, 3] = fused["rig_from_wrist"][:, :3, 3]
    preds = {ROWS[0]: vision, WITH_FUSED_POSITION_ROW: with_fused_position, NO_GLOVE_ROW: no_glove, ROWS[3]: fused}
    rows = {}
    for name, p in preds.items():
        err, err_t = landmark_errors(fk, split, p)
        wrist_mm = wrist_position_error_mm(split, p)
        wrist_deg = wrist_rotation_error_deg(split.arrays["rig_from_wrist"], p["rig_from_wrist"])
        rows[name] = {label: {**table_row(err[sel], err_t[sel]), "wrist mm": float(wrist_mm[sel].mean()),
                              "wrist deg": float(wrist_deg[sel].mean())}
                      for sel, label in ((slice(None), "all"), (heavy, "heavy"))}

    def reductions(base, new):
        def pct(b, x):
            return 100.0 * (b - x) / b if b > 0 else float("nan")
        return {label: {m: pct(rows[base][label][m], rows[new][label][m]) for m in ("MKPE", "F.MKPE", "MKPE.T")}
                for label in ("all", "heavy")}
    return {"rows": rows, "reductions": {
        "vision-only -> AVI-HT-UME (the occlusion target)": reductions(ROWS[0], ROWS[3]),
        "the wrist position (no IMU input reaches it): vision-only -> with AVI-HT-UME's position":
            reductions(ROWS[0], WITH_FUSED_POSITION_ROW),
        "the rest (wrist rotation, fingers): -> AVI-HT-UME": reductions(WITH_FUSED_POSITION_ROW, ROWS[3]),
        "the glove's share: AVI-HT-UME without the glove -> with it": reductions(NO_GLOVE_ROW, ROWS[3])}}


# Issue 3's required reductions against vision-only on the test split, %.
TARGET_MKPE_PCT, TARGET_FMKPE_PCT = 20.0, 25.0


def issue_targets(table_all: dict, table_heavy: dict, baseline: str) -> list:
    """Issue 3's targets for AVI-HT-UME against one vision-only row of Table 1 (`baseline`): each as
    {"target", "value", "met"}. The reductions are in % of the baseline; the occlusion targets compare
    the heavily occluded frames' reduction with all frames'. The MKPE.T and EKF targets do not depend
    on the baseline: the EKF runs on the vision-only model's output (ROWS[0])."""
    def reduction(table, metric):
        b = table[baseline][metric]
        return 100.0 * (b - table[ROWS[3]][metric]) / b

    out = []
    for metric, required in (("MKPE", TARGET_MKPE_PCT), ("F.MKPE", TARGET_FMKPE_PCT)):
        r = reduction(table_all, metric)
        out.append({"target": f"{metric} at least {required:g}% below vision-only", "value": f"{r:.1f}%",
                    "met": bool(r >= required)})
    for metric in ("MKPE", "F.MKPE"):
        r_all, r_heavy = reduction(table_all, metric), reduction(table_heavy, metric)
        out.append({"target": f"larger {metric} reduction on the heavily occluded frames than on all",
                    "value": f"{r_heavy:.1f}% vs {r_all:.1f}%", "met": bool(r_heavy > r_all)})
    fused_t, imu_t = table_all[ROWS[3]]["MKPE.T"], table_all[ROWS[2]]["MKPE.T"]
    out.append({"target": "AVI-HT-UME MKPE.T at or below IMU-only's", "value": f"{fused_t:.2f} vs {imu_t:.2f}",
                "met": bool(fused_t <= imu_t)})
    ekf_t, vision_t = table_all[ROWS[1]]["MKPE.T"], table_all[ROWS[0]]["MKPE.T"]
    out.append({"target": "EKF better than vision-only on MKPE.T (the EKF's own input)",
                "value": f"{ekf_t:.2f} vs {vision_t:.2f}", "met": bool(ekf_t < vision_t)})
    return out


def targets_markdown(targets_by_baseline: dict) -> list:
    """The targets table: one column per baseline, each cell the value and met/MISSED."""
    names = list(targets_by_baseline)
    lines = ["| target | " + " | ".join(f"against {n}" for n in names) + " |", "|---" * (len(names) + 1) + "|"]
    for i, t in enumerate(targets_by_baseline[names[0]]):
        cells = [f"{r[i]['value']}, {'met' if r[i]['met'] else 'MISSED'}" for r in targets_by_baseline.values()]
        lines.append(f"| {t['target']} | " + " | ".join(cells) + " |")
    return lines


def sensor_subset(split, keep):
    """IMU override keeping only sensors `keep` (the hand back is needed by every gyro feature)."""
    mask = np.zeros(12, np.float32)
    mask[keep] = 1.0

    def override(i):
        valid = split.arrays["imu_valid"][i].astype(np.float32) * mask
        window = split.arrays["imu_window"][i].copy()
        window[:, :12] *= valid[None, :, None]
        window[:, 12:] *= (valid[1:] * valid[0])[None, :, None]
        return window, valid
    return override


def time_shift(split, k):
    """IMU window taken from the frame k shard-frames later (k * 0.1 s), clamped inside the session."""
    a = split.arrays

    def override(i):
        s = split.shard_of_frame[i]
        begin = split.shard_starts[s]
        end = split.shard_starts[s + 1] if s + 1 < len(split.shard_starts) else len(split)
        j = min(max(i + k, begin), end - 1)
        return a["imu_window"][j], a["imu_valid"][j]
    return override


def save_predictions(split, pred, out_dir: Path):
    out_dir.mkdir(parents=True, exist_ok=True)
    starts = split.shard_starts + [len(split)]
    for s, name in enumerate(split.shard_names):
        sl = slice(starts[s], starts[s + 1])
        np.savez(out_dir / name, joint_angles=pred["joint_angles"][sl], rig_from_wrist=pred["rig_from_wrist"][sl])


def run_ekf(data, split_name, predictions, out, settings, vision_var, max_shards=None, wrist_tilt_share=0.0):
    binary = REPO / "target" / "release" / "avi-ht"
    if not binary.exists():
        subprocess.run(["cargo", "build", "--release", "--bin", "avi-ht"], cwd=REPO, check=True)
    cmd = [str(binary), "ekf", "--data", str(data), "--split", split_name, "--predictions", str(predictions),
           "-o", str(out), "--process-var", str(settings[0]), "--gravity-var", str(settings[1]),
           "--vision-var", ",".join(f"{v:.6g}" for v in vision_var), "--wrist-tilt-share", str(wrist_tilt_share)]
    if max_shards is not None:
        cmd += ["--max-shards", str(max_shards)]
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"avi-ht ekf failed:\n{done.stderr}")


def load_predictions(split, out_dir: Path):
    parts = [np.load(out_dir / name) for name in split.shard_names]
    return {k: np.concatenate([p[k] for p in parts]) for k in ("joint_angles", "rig_from_wrist")}


def with_shard_index(split):
    split.shard_starts_set = set(split.shard_starts)
    return split


# The motion settings a noise-study split must share with the evaluated dataset (manifest key -> `avi-ht
# dataset` flag): only the IMU noise may differ.
MOTION_SETTINGS = {"finger_lift_rad": "--finger-lift", "distal_flex_rad": "--distal-flex"}


def motion_settings(data: Path) -> dict:
    manifest = json.loads((data / "manifest.json").read_text())
    return {k: manifest.get(k, 0.0) for k in MOTION_SETTINGS}


def noise_study(noise_data: Path, fused, fk, timed, levels=None, activities=None, turn_crops=False, motion=None,
                note=lambda what: None):
    """Sensitivity to IMU noise: the test split regenerated with the white-noise densities or the bias
    instability (turn-on bias + bias walk) scaled, one knob at a time; one row per level. `motion`
    (motion_settings of the evaluated dataset) is passed on to the regeneration, and a split made
    with other settings is refused rather than scored."""
    motion = motion or {k: 0.0 for k in MOTION_SETTINGS}
    rows = []
    for knob, white, bias in levels or NOISE_LEVELS:
        d = noise_data / f"dataset-noise-{white:g}-bias-{bias:g}"
        if not (d / "manifest.json").exists():
            note(f"making the noise study's test split {d} (`avi-ht dataset`, about a minute)")
            flags = [str(a) for k, v in motion.items() for a in (MOTION_SETTINGS[k], v)]
            subprocess.run([str(REPO / "target" / "release" / "avi-ht"), "dataset", "-o", str(d), "--splits", "test",
                            "--imu-noise-scale", str(white), "--imu-bias-scale", str(bias),
                            "--activities", activities or NOISE_ACTIVITIES, *flags], check=True, capture_output=True)
        made_with = motion_settings(d)
        if made_with != motion:
            raise SystemExit(f"noise study: {d} was made with {made_with}, the evaluated dataset with {motion}; "
                             "remove it (or give another --noise-data) and it is made again")
        split = with_shard_index(D.load_split(d, "test"))
        if turn_crops:
            D.turn_crops(split)
        pn = timed(f"noise_{white}_{bias}", lambda s=split: fused.run_split(s))
        e, e_t = landmark_errors(fk, split, pn)
        scale = white if knob == "white" else bias
        rows.append({"knob": knob, "noise_scale": white, "bias_scale": bias, "scale": scale,
                     "MKPE": float(e.mean()), "MKPE.T": float(e_t.mean())})
    return rows


def fmt_table(rows: dict, columns) -> str:
    lines = ["| method | " + " | ".join(columns) + " |", "|---|" + "---|" * len(columns)]
    for name, row in rows.items():
        cells = [f"{row[c]:.2f}" if c in row else "-" for c in columns]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def last_wall_s(out_dir: Path):
    """How long the last whole evaluation into `out_dir` took (its results.json), if there was one:
    the estimate for the progress lines."""
    try:
        return float(json.loads((Path(out_dir) / "results.json").read_text())["wall_s"])
    except (OSError, ValueError, KeyError, TypeError):
        return None


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--data", type=Path, default=REPO / "out" / "dataset")
    p.add_argument("--runs", type=Path, default=MODELS_DIR / "runs")
    p.add_argument("--noise-data", type=Path, default=REPO / "out", help="where out/dataset-noise-<k> go")
    p.add_argument("--max-shards", type=int, help="evaluate on the first N shards only (quick check; no noise study)")
    p.add_argument("--models", type=Path, default=MODELS_DIR, help="directory with the .onnx files")
    p.add_argument("--out", type=Path, default=MODELS_DIR / "eval", help="where tables and plots go")
    p.add_argument("--control", type=Path,
                   help="a vision-only .onnx trained as long as the fused model (extra row; default the committed "
                        f"models/{CONTROL_NAME}.onnx, left out if that is missing)")
    p.add_argument("--no-control", action="store_true", help="no control row (models/train --skip-control)")
    p.add_argument("--turn-crops", action="store_true",
                   help="score every split on crops re-rendered with a turned camera (data.turn_crops), so that "
                        "where a crop sits no longer gives the wrist away; give it its own --out")
    args = p.parse_args(argv)
    if not (args.data / "manifest.json").exists():
        p.error(f"--data {args.data.resolve()}: no dataset there (no manifest.json); make one with "
                f"`avi-ht dataset -o {args.data.resolve()}`")
    if args.control is not None and not args.control.exists():
        p.error(f"--control {args.control}: no such file")
    control_path = None if args.no_control else (args.control or MODELS_DIR / f"{CONTROL_NAME}.onnx")
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t_start = time.time()
    torch.set_num_threads(2)
    global EVAL_DIR
    EVAL_DIR = args.out
    EVAL_DIR.mkdir(parents=True, exist_ok=True)
    work = REPO / "out" / "eval"
    fk = HandKinematics()
    test = with_shard_index(D.load_split(args.data, "test", args.max_shards))
    val = with_shard_index(D.load_split(args.data, "val", args.max_shards))
    if args.turn_crops:
        D.turn_crops(test)
        D.turn_crops(val)
    models = {k: OnnxModel(n, args.models) for k, n in (("vision", "umetrack_vision"), ("fused", "avi_ht_ume"), ("imu", "imu_tracker"))}
    timing = {}
    progress = StepProgress("evaluate", expected_s=last_wall_s(EVAL_DIR) if args.max_shards is None else None)

    def timed(key, fn):
        t0 = time.time()
        r = fn()
        timing[key] = {"s": time.time() - t0}
        progress.step(key, timing[key]["s"])
        return r

    pred = {k: timed(k, lambda m=m: m.run_split(test)) for k, m in models.items()}
    fps = {k: len(test) / timing[k]["s"] for k in pred}

    # EKF: vision variance per DoF and the two noise settings from the validation split.
    val_vision = models["vision"].run_split(val)
    vision_var = np.maximum(((val_vision["joint_angles"] - val.arrays["joint_angles"])[:, :20] ** 2).mean(0), 1e-5)
    save_predictions(val, val_vision, work / "vision_val")
    save_predictions(test, pred["vision"], work / "vision_test")
    grid = [(q, g) for q in (0.05, 0.5, 5.0, 50.0) for g in (0.001, 0.003, 0.01, 0.03, 0.1)]
    tuning = []
    for q, g in grid:
        run_ekf(args.data, "val", work / "vision_val", work / "ekf_val", (q, g), vision_var, args.max_shards)
        _, e_t = landmark_errors(fk, val, load_predictions(val, work / "ekf_val"))
        tuning.append({"process_var": q, "gravity_var": g, "val_mkpe_t": float(e_t.mean())})
    best = min(tuning, key=lambda r: r["val_mkpe_t"])
    # The wrist's tilt towards the glove's (needs the shards' headset gravity), chosen on validation MKPE.
    best["wrist_tilt_share"] = 0.0
    if "gravity_in_rig" not in val.lacking:
        settings = (best["process_var"], best["gravity_var"])
        for share in (0.0, 0.25, 0.5, 0.75, 1.0):
            run_ekf(args.data, "val", work / "vision_val", work / "ekf_val", settings, vision_var, args.max_shards, share)
            e, _ = landmark_errors(fk, val, load_predictions(val, work / "ekf_val"))
            tuning.append({**best, "wrist_tilt_share": share, "val_mkpe": float(e.mean())})
        best = min((r for r in tuning if "val_mkpe" in r), key=lambda r: r["val_mkpe"])
    run_ekf(args.data, "test", work / "vision_test", work / "ekf_test", (best["process_var"], best["gravity_var"]), vision_var,
            args.max_shards, best["wrist_tilt_share"])
    pred["ekf"] = load_predictions(test, work / "ekf_test")

    errs = {k: landmark_errors(fk, test, pred[k], with_wrist=k != "imu") for k in ("vision", "ekf", "imu", "fused")}
    heavy = test.arrays["occlusion_ratio"] >= HEAVY_OCCLUSION
    row_keys = dict(zip(("vision", "ekf", "imu", "fused"), ROWS))
    table_all = {row_keys[k]: table_row(*errs[k]) for k in errs}
    table_heavy = {row_keys[k]: table_row(None if errs[k][0] is None else errs[k][0][heavy], errs[k][1][heavy]) for k in errs}
    if control_path is not None and control_path.exists():
        control = OnnxModel(control_path.stem, control_path.parent).run_split(test)
        e, e_t = landmark_errors(fk, test, control)
        table_all[CONTROL_ROW] = table_row(e, e_t)
        table_heavy[CONTROL_ROW] = table_row(e[heavy], e_t[heavy])
    cols = ["MKPE", "F.MKPE", "MKPE.T", "F.MKPE.T", "P.A", "P.A.T"]

    # One camera: the other view dropped on every frame (the daemon's single_view_wrist question).
    table_one_view = {}
    for k in ("vision", "fused"):
        for v in (0, 1):
            pv = timed(f"{k}_view{v}", lambda k=k, v=v: models[k].run_split(test, only_view=v))
            e, e_t = landmark_errors(fk, test, pv)
            wrist_mm = wrist_position_error_mm(test, pv)
            table_one_view[f"{row_keys[k]}, camera {v} only"] = {
                **table_row(e, e_t), "wrist p50": float(np.median(wrist_mm)), "wrist > 50 mm %": float((wrist_mm > 50).mean() * 100)}
    for k in ("vision", "fused"):
        wrist_mm = wrist_position_error_mm(test, pred[k])
        table_one_view[f"{row_keys[k]}, both cameras"] = {
            **table_all[row_keys[k]], "wrist p50": float(np.median(wrist_mm)), "wrist > 50 mm %": float((wrist_mm > 50).mean() * 100)}

    # The glove lost: the degraded mode's accuracy, and where the fused model's gain over vision-only
    # comes from (its wrist position, which reads no IMU input; the rest; the glove's share).
    no_glove = timed("fused_no_glove", lambda: models["fused"].run_split(test, sensor_subset(test, [])))
    glove_lost = glove_lost_rows(fk, test, heavy, pred["vision"], no_glove, pred["fused"])

    def gain(table, metric):
        v, f = table[ROWS[0]][metric], table[ROWS[3]][metric]
        return 100.0 * (v - f) / v

    # Per-DoF angle errors (degrees) and their CDF.
    deg = {k: np.degrees(np.abs(pred[k]["joint_angles"] - test.arrays["joint_angles"])) for k in errs}
    fig, ax = plt.subplots(figsize=(13, 4))
    width = 0.2
    for j, k in enumerate(("vision", "ekf", "imu", "fused")):
        ax.bar(np.arange(22) + (j - 1.5) * width, deg[k].mean(0), width, label=row_keys[k])
    ax.set_xticks(np.arange(22), DOF_NAMES, rotation=60, ha="right", fontsize=8)
    ax.set_ylabel("mean |angle error| (deg)")
    ax.set_title("Per-DoF absolute joint-angle error, test split")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(EVAL_DIR / "per_dof_error.png", dpi=110)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(6, 4))
    thresholds = np.linspace(0, 30, 301)
    for k in ("vision", "ekf", "imu", "fused"):
        e = deg[k][:, :20].ravel()
        ax.plot(thresholds, [(e <= t).mean() * 100 for t in thresholds], label=row_keys[k])
    ax.set_xlabel("absolute joint-angle error threshold (deg), 20 finger DoFs")
    ax.set_ylabel("% of joint angles below")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(EVAL_DIR / "angle_error_cdf.png", dpi=110)
    plt.close(fig)

    # Per-finger IMU contribution: the fused model with the hand back + one finger group at a time.
    groups = list(D.SENSOR_GROUPS.items())
    finger_gap = np.zeros((len(groups), 5))
    activity_ids = sorted(set(int(a) for a in test.arrays["activity"]))
    activity_gap = np.zeros((len(groups) + 1, len(activity_ids)))
    vis_t = errs["vision"][1]
    group_tables = {}
    for g, (name, sensors) in enumerate(groups):
        pg = timed(f"group_{name}", lambda s=sensors: models["fused"].run_split(test, sensor_subset(test, [0] + s)))
        _, e_t = landmark_errors(fk, test, pg)
        group_tables[name] = float(e_t.mean())
        for f in range(5):
            finger_gap[g, f] = e_t[:, FINGER_LANDMARKS[f]].mean() - vis_t[:, FINGER_LANDMARKS[f]].mean()
        for c, act in enumerate(activity_ids):
            sel = test.arrays["activity"] == act
            activity_gap[g, c] = e_t[sel].mean() - vis_t[sel].mean()
    for c, act in enumerate(activity_ids):
        sel = test.arrays["activity"] == act
        activity_gap[-1, c] = errs["fused"][1][sel].mean() - vis_t[sel].mean()
    names = test.activities
    fig, axes = plt.subplots(1, 2, figsize=(16, 4.5), gridspec_kw={"width_ratios": [1, 3]})
    lim = max(abs(finger_gap).max(), abs(activity_gap).max(), 1e-3)
    im = axes[0].imshow(finger_gap, cmap="RdBu_r", vmin=-lim, vmax=lim)
    axes[0].set_xticks(range(5), D.FINGER_NAMES)
    axes[0].set_yticks(range(len(groups)), [f"{n} IMUs" for n, _ in groups])
    axes[0].set_xlabel("evaluated finger")
    for (i, j), v in np.ndenumerate(finger_gap):
        axes[0].text(j, i, f"{v:.1f}", ha="center", va="center", fontsize=8)
    axes[0].set_title("MKPE.T gap (mm), one sensor group")
    axes[1].imshow(activity_gap, cmap="RdBu_r", vmin=-lim, vmax=lim, aspect="auto")
    axes[1].set_xticks(range(len(activity_ids)), [names[a] for a in activity_ids], rotation=60, ha="right", fontsize=8)
    axes[1].set_yticks(range(len(groups) + 1), [f"{n} IMUs" for n, _ in groups] + ["all IMUs"])
    for (i, j), v in np.ndenumerate(activity_gap):
        axes[1].text(j, i, f"{v:.1f}", ha="center", va="center", fontsize=7)
    axes[1].set_title("MKPE.T gap (mm) by activity")
    fig.colorbar(im, ax=axes, shrink=0.8, label="AVI-HT - UMETrack, mm (negative: AVI-HT better)")
    fig.savefig(EVAL_DIR / "imu_contribution.png", dpi=110, bbox_inches="tight")
    plt.close(fig)

    # Sensitivity: time shift (IMU window from k * 0.1 s later) on frames where every shift stays inside the session.
    shift_rows = []
    inner = np.ones(len(test), bool)
    for s, begin in enumerate(test.shard_starts):
        end = test.shard_starts[s + 1] if s + 1 < len(test.shard_starts) else len(test)
        inner[begin:begin + max(SHIFTS)] = False
        inner[end - max(SHIFTS):end] = False
    for k in SHIFTS:
        pk = pred["fused"] if k == 0 else timed(f"shift_{k}", lambda k=k: models["fused"].run_split(test, time_shift(test, k)))
        e, e_t = landmark_errors(fk, test, pk)
        shift_rows.append({"shift_s": k * 0.1, "MKPE": float(e[inner].mean()), "MKPE.T": float(e_t[inner].mean())})
    noise_rows = [] if args.max_shards is not None else noise_study(args.noise_data, models["fused"], fk, timed,
                                                                     turn_crops=args.turn_crops,
                                                                     motion=motion_settings(args.data),
                                                                     note=progress.note)
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    for knob, style in (("white", "o-"), ("bias", "s--")):
        rows = [r for r in noise_rows if r["knob"] == knob and r["scale"] <= 2.0]
        for key in ("MKPE", "MKPE.T"):
            axes[0].plot([r["scale"] for r in rows], [r[key] for r in rows], style, label=f"{key}, {knob} x k")
    for key in ("MKPE", "MKPE.T"):
        axes[1].plot([r["shift_s"] for r in shift_rows], [r[key] for r in shift_rows], "o-", label=key)
    axes[0].set_xlabel("k (x simulated white noise / bias instability)")
    axes[1].set_xlabel("IMU window shift (s)")
    for a in axes:
        a.set_ylabel("mm")
        a.grid(alpha=0.3)
        a.legend()
    axes[0].set_title("AVI-HT-UME vs IMU noise")
    axes[1].set_title("AVI-HT-UME vs vision-IMU misalignment")
    fig.tight_layout()
    fig.savefig(EVAL_DIR / "sensitivity.png", dpi=110)
    plt.close(fig)

    attention = pred["fused"]["imu_attention"]
    results = {
        "test_frames": len(test), "heavy_frames": int(heavy.sum()), "heavy_occlusion_threshold": HEAVY_OCCLUSION,
        "table": table_all, "table_heavy": table_heavy, "table_one_view": table_one_view,
        "glove_lost": glove_lost,
        "gains_pct": {m: gain(table_all, m) for m in ("MKPE", "F.MKPE", "MKPE.T", "F.MKPE.T")},
        "gains_heavy_pct": {m: gain(table_heavy, m) for m in ("MKPE", "F.MKPE", "MKPE.T", "F.MKPE.T")},
        "ekf_tuning_on_val": tuning, "ekf_chosen": best,
        # The vision model's angle variance per finger DoF on validation, rad^2: the daemon's
        # `ekf.vision_var` default (src/daemon/config.rs) after a retrain.
        "ekf_vision_var": [float(v) for v in vision_var],
        "one_group_mkpe_t": group_tables, "finger_gap": finger_gap.tolist(), "activity_gap": activity_gap.tolist(),
        "activities": [names[a] for a in activity_ids], "shift": shift_rows, "noise": noise_rows,
        "per_dof_mean_abs_deg": {row_keys[k]: deg[k].mean(0).tolist() for k in deg},
        "mean_imu_attention": attention.mean(0).tolist(), "frames_per_s_onnx": fps,
        "wall_s": time.time() - t_start,
    }
    md = [
        "# Evaluation on the test split",
        "",
        "Generated by `models/evaluate` (ONNX Runtime, the committed models; test split = subject 5, "
        f"unseen in training; {len(test)} frames, {int(heavy.sum())} heavily occluded). Errors in mm, P.A in 0-100."
        + (" Every crop re-rendered with a turned camera (`--turn-crops`, data.turn_crops)." if args.turn_crops else ""),
        "",
        "## Table 1, all test frames", "", fmt_table(table_all, cols), "",
        f"## Table 1, heavily occluded frames (occlusion ratio >= {HEAVY_OCCLUSION})", "", fmt_table(table_heavy, cols), "",
        "## AVI-HT-UME vs vision-only (reduction, %)", "",
        "| metric | all frames | heavily occluded |", "|---|---|---|",
    ]
    for m in ("MKPE", "F.MKPE", "MKPE.T", "F.MKPE.T"):
        md.append(f"| {m} | {results['gains_pct'][m]:.1f} | {results['gains_heavy_pct'][m]:.1f} |")
    if CONTROL_ROW in table_all:
        results["gains_vs_control_pct"] = {m: 100.0 * (table_all[CONTROL_ROW][m] - table_all[ROWS[3]][m]) / table_all[CONTROL_ROW][m]
                                           for m in ("MKPE", "F.MKPE", "MKPE.T", "F.MKPE.T")}
        results["gains_vs_control_heavy_pct"] = {
            m: 100.0 * (table_heavy[CONTROL_ROW][m] - table_heavy[ROWS[3]][m]) / table_heavy[CONTROL_ROW][m]
            for m in ("MKPE", "F.MKPE", "MKPE.T", "F.MKPE.T")}
        md += ["", "Against the control (the vision-only model trained on for as many epochs as the fused model got "
               "on top of it, so both have the same total training):", "",
               "| metric | all frames | heavily occluded |", "|---|---|---|"]
        for m in ("MKPE", "F.MKPE", "MKPE.T", "F.MKPE.T"):
            md.append(f"| {m} | {results['gains_vs_control_pct'][m]:.1f} | {results['gains_vs_control_heavy_pct'][m]:.1f} |")
    results["targets"] = {ROWS[0]: issue_targets(table_all, table_heavy, ROWS[0])}
    if CONTROL_ROW in table_all:
        results["targets"][CONTROL_ROW] = issue_targets(table_all, table_heavy, CONTROL_ROW)
    md += ["", "## Issue 3's targets", "",
           "Judged against the control where there is one: it and AVI-HT-UME have the same total training, so only "
           "the glove differs. The vision-only row is the checkpoint the fused model started from; against it, the fused "
           "stage's extra training counts as fusion gain.", ""]
    md += targets_markdown(results["targets"])
    md += ["", "## One camera", "", "Every frame with the other camera's view dropped (black crop, `crop_valid` 0, the "
           "placeholder intrinsics), as the tracker sends a view it could not crop; the wrist then comes from one view's "
           "crop scale. Wrist = wrist position error (mm).", "",
           fmt_table(table_one_view, ["MKPE", "MKPE.T", "P.A", "wrist p50", "wrist > 50 mm %"])]
    md += ["", "## The glove lost: where the fused model's gain comes from", "",
           "AVI-HT-UME again with every IMU missing (`imu_valid` 0 and the features zero, as the tracker reports a lost "
           "glove; it is trained so on 3% of its frames). Its wrist position reads no IMU input (`nets.wrist_position`), "
           "so it is the same with the glove and without; the composite row gives the vision-only model that position "
           "(its own rotation and fingers kept), the part of the gain the glove cannot give. Errors all frames / heavily "
           "occluded; wrist = the wrist's position (mm) and rotation (deg) errors.", "",
           "| method | MKPE | F.MKPE | MKPE.T | wrist mm | wrist deg |", "|---|---|---|---|---|---|"]
    md += [f"| {name} | " + " | ".join(f"{r['all'][m]:.2f} / {r['heavy'][m]:.2f}" for m in GLOVE_LOST_COLUMNS) + " |"
           for name, r in glove_lost["rows"].items()]
    md += ["", "Reductions (%), all frames / heavily occluded:", "", "| step | MKPE | F.MKPE | MKPE.T |", "|---|---|---|---|"]
    md += [f"| {step} | " + " | ".join(f"{g['all'][m]:.1f} / {g['heavy'][m]:.1f}" for m in ("MKPE", "F.MKPE", "MKPE.T"))
           + " |" for step, g in glove_lost["reductions"].items()]
    md += ["", f"EKF settings chosen on the validation split: process variance {best['process_var']} rad^2/s, "
           f"gravity variance {best['gravity_var']} (on MKPE.T), wrist tilt share {best['wrist_tilt_share']} (on MKPE; "
           "the vision wrist's tilt turned that share of the way towards the glove's with the headset's gravity); "
           "vision variance per DoF measured on validation.", "",
           "## Plots", "", "- `per_dof_error.png`, `angle_error_cdf.png` (paper Fig. 4)",
           "- `imu_contribution.png` (paper Fig. 5): the fused model trained once with random per-sensor dropout, "
           "evaluated with the hand back + one finger group at a time",
           "- `sensitivity.png` (paper Fig. 6): noise by regenerating the test split (6 activities) with the IMU "
           "white noise or its bias instability (turn-on bias + bias random walk) scaled by k, the other at x1; "
           "shift by taking the IMU window of the frame k x 0.1 s later", "",
           "## Sensitivity", "", "| IMU white noise | bias instability | MKPE | MKPE.T |", "|---|---|---|---|"]
    md += [f"| x{r['noise_scale']:g} | x{r['bias_scale']:g} | {r['MKPE']:.2f} | {r['MKPE.T']:.2f} |" for r in noise_rows]
    md += ["", "| shift (s) | MKPE | MKPE.T |", "|---|---|---|"]
    md += [f"| {r['shift_s']:+.1f} | {r['MKPE']:.2f} | {r['MKPE.T']:.2f} |" for r in shift_rows]
    md += ["", f"ONNX Runtime evaluation speed (2 threads, batch 1): " +
           ", ".join(f"{k} {v:.0f} frames/s" for k, v in fps.items()) + f"; whole evaluation {results['wall_s']:.0f} s.", ""]
    (EVAL_DIR / "results.md").write_text("\n".join(md))
    (EVAL_DIR / "results.json").write_text(json.dumps(results, indent=2) + "\n")
    print("\n".join(md))
    # The cards quote the committed models on the shards as they are, not on turned crops.
    if args.models == MODELS_DIR and args.max_shards is None and not args.turn_crops:
        from .cards import write_cards
        write_cards(args.runs, results)


if __name__ == "__main__":
    main()
