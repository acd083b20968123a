"""Landmarks from model outputs, the training losses and the paper's metrics."""

import numpy as np
import torch

from .data import crop_pixels
from .hand import FINGERTIPS


def mirror_x(points: torch.Tensor, hand_side: torch.Tensor) -> torch.Tensor:
    """Canonical (left) wrist-frame points -> this hand's wrist frame (x negated for right hands)."""
    sign = 1.0 - 2.0 * hand_side  # 0 left -> +1, 1 right -> -1
    scale = torch.stack([sign, torch.ones_like(sign), torch.ones_like(sign)], -1)
    return points * scale[:, None, :]


def landmarks_in_rig(fk, angles, rig_from_wrist, hand_side, hand_scale):
    """The 21 landmarks in the rig (mm) for joint angles [B,22] and wrist pose [B,4,4]."""
    in_wrist = mirror_x(fk(angles, hand_scale), hand_side)
    r = rig_from_wrist[:, :3, :3]
    t = rig_from_wrist[:, :3, 3]
    return in_wrist @ r.transpose(1, 2) + t[:, None, :]


def training_loss(fk, out, batch, use_wrist=True, angle_weight=10.0, aligned_weight=0.1):
    """Landmark NLL (Laplace-style, with the predicted sigma) + joint-angle L1 (the paper's pair), plus a
    wrist-aligned landmark term so articulation is learned from the start, when the wrist error still
    dominates the NLL."""
    gt = batch["landmarks_rig"]
    side, scale = batch["hand_side"], batch["hand_scale"]
    aligned = landmarks_in_rig(fk, out["joint_angles"], batch["rig_from_wrist"], side, scale)
    aligned_err = (aligned - gt).norm(dim=-1)
    sigma = out["landmark_sigma"]
    if use_wrist:
        pred = landmarks_in_rig(fk, out["joint_angles"], out["rig_from_wrist"], side, scale)
        err = (pred - gt).norm(dim=-1)
    else:
        err = aligned_err
    nll = (err / sigma + torch.log(sigma)).mean()
    angle = (out["joint_angles"][:, :20] - batch["joint_angles"][:, :20]).abs().mean()
    loss = nll + angle_weight * angle + aligned_weight * aligned_err.mean()
    if "wrist_uv" in out:
        loss = loss + 0.05 * wrist_pixel_error(out["wrist_uv"], batch).mean()
    with torch.no_grad():
        stats = {"nll": float(nll), "angle_deg": float(angle) * 57.2958, "mkpe": float(err.mean()),
                 "mkpe_t": float(aligned_err.mean())}
    return loss, stats


def wrist_pixel_error(wrist_uv, batch):
    """|predicted - true| wrist pixel in each valid crop, [B,2] (px)."""
    uv, _ = crop_pixels(batch, batch["rig_from_wrist"][:, None, :3, 3], min_depth=10.0)
    uv = uv[:, :, 0]  # [B,2,2]
    return (wrist_uv - uv).abs().sum(-1).clamp_max(200.0) * batch["crop_valid"]


def pck_auc(per_frame_errors: np.ndarray, max_mm=50.0, steps=101) -> float:
    """Area under the PCK curve of per-frame mean errors, thresholds 0..max_mm, as 0..100."""
    if len(per_frame_errors) == 0:
        return float("nan")
    thresholds = np.linspace(0.0, max_mm, steps)
    pck = np.array([(per_frame_errors <= t).mean() for t in thresholds])
    return float(np.trapezoid(pck, thresholds) / max_mm * 100.0)


def table_row(err_full: np.ndarray | None, err_aligned: np.ndarray) -> dict:
    """Table 1 metrics from per-landmark errors [N,21] (mm). err_full is None without a wrist."""
    row = {}
    if err_full is not None:
        row["MKPE"] = float(err_full.mean())
        row["F.MKPE"] = float(err_full[:, FINGERTIPS].mean())
    row["MKPE.T"] = float(err_aligned.mean())
    row["F.MKPE.T"] = float(err_aligned[:, FINGERTIPS].mean())
    if err_full is not None:
        row["P.A"] = pck_auc(err_full.mean(1))
    row["P.A.T"] = pck_auc(err_aligned.mean(1))
    return row
