"""Training shards (docs/dataset.md) in memory, clip sampling and the paper's augmentations."""

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from .constants import CROP_SIZE, PLACEHOLDER_INTRINSICS
from .constants import NUM_SENSORS as IMU_SENSORS

# Sensor groups for dropout and the per-finger ablation: the hand back (0) is shared, since every
# wrist-relative gyro feature is relative to it.
SENSOR_GROUPS = {
    "thumb": [1, 2, 3],
    "index": [4, 5],
    "middle": [6, 7],
    "ring": [8, 9],
    "pinky": [10, 11],
}
FINGER_NAMES = list(SENSOR_GROUPS)

ARRAYS = [
    "crops", "crop_intrinsics", "rig_from_crop", "crop_valid", "imu_window", "imu_valid",
    "joint_angles", "rig_from_wrist", "landmarks_rig", "visibility", "occlusion_ratio",
    "activity", "subject", "session", "hand_side", "hand_scale", "frame_index",
]
# Arrays that shards from before their introduction lack; load_split fills them with zeros (for
# gravity_in_rig: "unknown", what a model gets without a head tracker).
OPTIONAL_ARRAYS = {"gravity_in_rig": (3,)}


@dataclass
class Split:
    """All frames of one split, concatenated, with the shard each frame came from."""

    arrays: dict
    shard_of_frame: np.ndarray
    shard_starts: list
    shard_names: list
    # Activity names by the shards' `activity` id: the one-hand activities by index, the
    # bimanual ones from `bimanual_id_base` (docs/dataset.md).
    activities: dict
    # Optional arrays some shard did not have (zeros stand in for them).
    lacking: list

    def __len__(self):
        return len(self.shard_of_frame)

    def clip_starts(self, clip_len: int) -> np.ndarray:
        """Start indices of non-overlapping clips of consecutive frames inside one shard."""
        starts = []
        for begin, end in zip(self.shard_starts, self.shard_starts[1:] + [len(self)]):
            starts.extend(range(begin, end - clip_len + 1, clip_len))
        return np.asarray(starts, dtype=np.int64)


def load_split(dataset_dir: Path, split: str, max_shards: int | None = None) -> Split:
    dataset_dir = Path(dataset_dir)
    manifest = json.loads((dataset_dir / "manifest.json").read_text())
    shards = [s for s in manifest["shards"] if s["split"] == split]
    if max_shards is not None:
        shards = shards[:max_shards]
    if not shards:
        raise ValueError(f"{dataset_dir}: no shards in split '{split}'")
    parts = {k: [] for k in ARRAYS + list(OPTIONAL_ARRAYS)}
    lacking = set()
    owner, starts, names, total = [], [], [], 0
    for i, shard in enumerate(shards):
        path = dataset_dir / shard["file"]
        with np.load(path) as npz:
            missing = [k for k in ARRAYS if k not in npz]
            if missing:
                raise ValueError(f"{path}: missing arrays {missing} (docs/dataset.md)")
            n = len(npz["frame_index"])
            for k in ARRAYS:
                parts[k].append(npz[k])
            for k, tail in OPTIONAL_ARRAYS.items():
                if k not in npz:
                    lacking.add(k)
                parts[k].append(npz[k] if k in npz else np.zeros((n,) + tail, np.float32))
        owner.append(np.full(n, i, dtype=np.int32))
        starts.append(total)
        names.append(shard["file"])
        total += n
    arrays = {k: np.concatenate(v) for k, v in parts.items()}
    return Split(arrays, np.concatenate(owner), starts, names, activity_names(manifest), sorted(lacking))


def load_splits(dataset_dirs, split: str, max_shards: int | None = None) -> Split:
    """One split of several datasets as one (e.g. one-hand shards beside bimanual ones,
    `avi-ht dataset --bimanual --no-one-hand`): their frames in the order given; a dataset without
    that split adds nothing, but one of them must have it. `max_shards` applies to each."""
    dirs = [Path(d) for d in ([dataset_dirs] if isinstance(dataset_dirs, (str, Path)) else dataset_dirs)]
    parts = []
    for d in dirs:
        try:
            parts.append(load_split(d, split, max_shards))
        except ValueError as e:
            if len(dirs) == 1 or "no shards in split" not in str(e):
                raise
    if not parts:
        raise ValueError(f"{', '.join(str(d) for d in dirs)}: no shards in split '{split}'")
    if len(parts) == 1:
        return parts[0]
    keys = parts[0].arrays.keys()
    arrays = {k: np.concatenate([q.arrays[k] for q in parts]) for k in keys}
    owner, starts, names, offset, shards = [], [], [], 0, 0
    for q in parts:
        owner.append(q.shard_of_frame + shards)
        starts.extend(b + offset for b in q.shard_starts)
        names.extend(q.shard_names)
        offset += len(q)
        shards += len(q.shard_names)
    activities = {}
    for q in parts:
        activities.update(q.activities)
    lacking = sorted(set().union(*(q.lacking for q in parts)))
    return Split(arrays, np.concatenate(owner), starts, names, activities, lacking)


def activity_names(manifest: dict) -> dict:
    """Activity names by the shards' `activity` id (`docs/dataset.md`; manifests from before the
    bimanual shards list the one-hand activities only)."""
    names = dict(enumerate(manifest["activities"]))
    base = manifest.get("bimanual_id_base", 100)
    names.update({base + i: name for i, name in enumerate(manifest.get("bimanual_activities", []))})
    return names


def batch_tensors(split: Split, idx: np.ndarray, device) -> dict:
    """The model inputs and labels of frames `idx` as float32 tensors (crops scaled to [0, 1])."""
    a = split.arrays
    t = lambda x: torch.from_numpy(np.ascontiguousarray(x)).to(device)
    return {
        "crops": t(a["crops"][idx]).float().div_(255.0),
        "crop_intrinsics": t(a["crop_intrinsics"][idx]),
        "rig_from_crop": t(a["rig_from_crop"][idx]),
        "crop_valid": t(a["crop_valid"][idx]).float(),
        "imu_window": t(a["imu_window"][idx]),
        "imu_valid": t(a["imu_valid"][idx]).float(),
        "gravity_in_rig": t(a["gravity_in_rig"][idx]),
        "joint_angles": t(a["joint_angles"][idx]),
        "rig_from_wrist": t(a["rig_from_wrist"][idx]),
        "landmarks_rig": t(a["landmarks_rig"][idx]),
        "hand_scale": t(a["hand_scale"][idx]),
        "hand_side": t(a["hand_side"][idx]).float(),
    }


# ---------------------------------------------------------------- augmentations (training only)

def fast_motion(batch: dict, gen: torch.Generator, max_angle_deg=6.0, max_roll_deg=8.0, max_zoom=0.12,
                p_wide=0.0, wide_angle_deg=16.0, wide_roll_deg=20.0, wide_zoom=0.4, fill_background=False,
                p_turn=1.0):
    """Fast-motion augmentation: the crop camera is aimed off the hand (as when the hand moved fast
    since the previous frame's pose was used to place it). The crop camera is turned by a random
    small rotation and its focal length scaled; the crop is re-rendered from the original by the
    exact pinhole homography and `rig_from_crop`/`crop_intrinsics` are updated to match, so labels
    stay correct.

    A share `p_wide` of the views gets a much larger error (the "tracker" recipe, train.py): the
    tracker plans each crop from its own previous answer, and when that answer is off the next crop
    is off too (the daemon measured the wrist > 50 mm off on 8-14% of test frames with models trained
    on the small range only). Those views teach the model to answer from a badly placed crop and to
    say how much of the hand it still sees (`hand_in_view`). Pixels from outside the original crop
    are black, or with fill_background its background level (its 20th percentile), so that "a dark
    border" is not a cue the live tracker never shows.

    Only a share `p_turn` of the views is turned; the others keep their pixels as rendered, since
    re-rendering blurs a crop (bilinear) and no live crop is resampled twice."""
    if p_turn <= 0.0:
        return
    crops = batch["crops"]
    b, v, h, w = crops.shape
    dev = crops.device
    n = b * v
    # Drawn only when used, so that p_wide = 0 keeps the random stream of the committed models' runs.
    wide = torch.rand(n, generator=gen) < p_wide if p_wide > 0 else torch.zeros(n, dtype=torch.bool)
    unit = lambda: torch.rand(n, generator=gen) * 2.0 - 1.0
    pick = lambda small, large: torch.where(wide, torch.full((n,), large), torch.full((n,), small))
    ax = torch.deg2rad(unit() * pick(max_angle_deg, wide_angle_deg)).to(dev)
    ay = torch.deg2rad(unit() * pick(max_angle_deg, wide_angle_deg)).to(dev)
    az = torch.deg2rad(unit() * pick(max_roll_deg, wide_roll_deg)).to(dev)
    zoom = torch.exp(unit() * pick(max_zoom, wide_zoom)).to(dev)
    r = euler_xyz(ax, ay, az)  # old_crop_from_new_crop
    intr = batch["crop_intrinsics"].reshape(n, 3)
    f_old, cx, cy = intr[:, 0], intr[:, 1], intr[:, 2]
    f_new = f_old * zoom
    u = torch.arange(w, device=dev, dtype=torch.float32)
    vv = torch.arange(h, device=dev, dtype=torch.float32)
    gy, gx = torch.meshgrid(vv, u, indexing="ij")
    rays = torch.stack([
        (gx[None] - cx[:, None, None]) / f_new[:, None, None],
        (gy[None] - cy[:, None, None]) / f_new[:, None, None],
        torch.ones(n, h, w, device=dev),
    ], -1)  # [n,h,w,3] in the new crop frame
    old = torch.einsum("nij,nhwj->nhwi", r, rays)
    z = old[..., 2].clamp_min(1e-3)
    px = cx[:, None, None] + f_old[:, None, None] * old[..., 0] / z
    py = cy[:, None, None] + f_old[:, None, None] * old[..., 1] / z
    grid = torch.stack([px / (w - 1) * 2 - 1, py / (h - 1) * 2 - 1], -1)
    flat = crops.reshape(n, 1, h, w)
    background = (torch.quantile(flat.reshape(n, -1), 0.2, dim=1)[:, None, None, None] if fill_background
                  else torch.zeros(n, 1, 1, 1, device=dev))
    warped = torch.nn.functional.grid_sample(
        flat - background, grid, mode="bilinear", padding_mode="zeros", align_corners=True
    ) + background
    valid = batch["crop_valid"].reshape(n) > 0.5
    if p_turn < 1.0:  # drawn only then, as p_wide
        valid = valid & (torch.rand(n, generator=gen) < p_turn).to(dev)
    out = torch.where(valid[:, None, None, None], warped, flat)
    batch["crops"] = out.reshape(b, v, h, w)
    rig_from_crop = batch["rig_from_crop"].reshape(n, 4, 4).clone()
    new_rot = rig_from_crop[:, :3, :3] @ r
    rig_from_crop[:, :3, :3] = torch.where(valid[:, None, None], new_rot, rig_from_crop[:, :3, :3])
    batch["rig_from_crop"] = rig_from_crop.reshape(b, v, 4, 4)
    new_intr = intr.clone()
    new_intr[:, 0] = torch.where(valid, f_new, f_old)
    batch["crop_intrinsics"] = new_intr.reshape(b, v, 3)


def turn_crops(split, seed=0, chunk=256):
    """For evaluation (`split_errors --turn-crops`, `evaluate --turn-crops`): every valid view of a
    split re-rendered as by the training's fast-motion augmentation (a crop camera
    turned by up to 6 deg, rolled by up to 8, zoomed by up to 12%; seeded), its camera and
    intrinsics updated so that the labels stay exact. The shards' crops are planned from the
    previous frame's true pose, so where they sit says where the hand is; after the turn it says
    so only up to the turn, while the pixels still show the hand exactly."""
    a = split.arrays
    gen = torch.Generator().manual_seed(seed)
    crops, intrinsics, cameras = a["crops"].copy(), a["crop_intrinsics"].copy(), a["rig_from_crop"].copy()
    for i in range(0, len(split), chunk):
        sl = slice(i, i + chunk)
        batch = {"crops": torch.from_numpy(crops[sl].astype(np.float32) / 255.0),
                 "crop_intrinsics": torch.from_numpy(intrinsics[sl]), "rig_from_crop": torch.from_numpy(cameras[sl]),
                 "crop_valid": torch.from_numpy(a["crop_valid"][sl].astype(np.float32))}
        fast_motion(batch, gen)
        crops[sl] = np.round(batch["crops"].numpy() * 255.0).clip(0, 255).astype(np.uint8)
        intrinsics[sl], cameras[sl] = batch["crop_intrinsics"].numpy(), batch["rig_from_crop"].numpy()
    a["crops"], a["crop_intrinsics"], a["rig_from_crop"] = crops, intrinsics, cameras


def view_dropout(batch: dict, gen: torch.Generator, p_drop=0.1):
    """One of two valid views lost (a camera that stopped, or a hand at the edge of one camera's
    field): its crop is black and crop_valid 0, with the contract's placeholder intrinsics. Teaches
    the one-view wrist (depth from the crop's scale), which full stereo frames never train."""
    valid = batch["crop_valid"]
    b = valid.shape[0]
    both = (valid > 0.5).all(1)
    drop = (torch.rand(b, generator=gen) < p_drop).to(valid.device) & both
    which = torch.randint(0, 2, (b,), generator=gen).to(valid.device)
    lost = torch.zeros_like(valid, dtype=torch.bool)
    lost[torch.arange(b), which] = drop
    batch["crop_valid"] = torch.where(lost, torch.zeros_like(valid), valid)
    batch["crops"] = torch.where(lost[:, :, None, None], torch.zeros_like(batch["crops"]), batch["crops"])
    placeholder = torch.tensor(PLACEHOLDER_INTRINSICS, device=valid.device)
    batch["crop_intrinsics"] = torch.where(lost[:, :, None], placeholder, batch["crop_intrinsics"])


def crop_pixels(batch: dict, points_rig: torch.Tensor, min_depth: float):
    """Pixels [B,2,N,2] and depths [B,2,N] of rig points [B,N,3] in each view's crop camera (depth
    clamped to min_depth mm for the division)."""
    r = batch["rig_from_crop"][:, :, :3, :3]
    t = batch["rig_from_crop"][:, :, :3, 3]
    # crop_from_rig = inverse of a (possibly reflecting) orthogonal map: R^T (p - t).
    p = torch.einsum("bvji,bvnj->bvni", r, points_rig[:, None] - t[:, :, None])
    f = batch["crop_intrinsics"][:, :, 0, None, None]
    c = batch["crop_intrinsics"][:, :, None, 1:3]
    z = p[..., 2]
    return c + f * p[..., :2] / z.clamp_min(min_depth)[..., None], z


def hand_in_view(batch: dict) -> torch.Tensor:
    """[B] the share of the 21 landmarks that fall inside a valid crop, averaged over the valid
    views: the target of hand_present (1: the whole hand is in the crops; 0: none of it, or no
    view). A graded target lets the tracker's re-acquisition rank candidate crops by it."""
    uv, z = crop_pixels(batch, batch["landmarks_rig"], min_depth=1.0)
    inside = (z > 0) & (uv >= -0.5).all(-1) & (uv <= CROP_SIZE - 0.5).all(-1)
    share = inside.float().mean(-1)  # [B,2]
    valid = (batch["crop_valid"] > 0.5).float()
    return (share * valid).sum(1) / valid.sum(1).clamp_min(1.0)


def photometric(batch: dict, gen: torch.Generator, noise_sigma=10.0 / 255.0, gamma_range=(0.5, 1.7), p_apply=1.0):
    """Gamma jitter (per frame, 0.5-1.7) and per-frame Gaussian image noise (sigma 10 of 255), on a
    share `p_apply` of the frames (the others keep their pixels)."""
    if p_apply <= 0.0:
        return
    crops = batch["crops"]
    b = crops.shape[0]
    dev = crops.device
    lo, hi = math.log(gamma_range[0]), math.log(gamma_range[1])
    gamma = torch.exp(torch.rand(b, generator=gen) * (hi - lo) + lo).to(dev)
    noisy = crops.clamp_min(1e-6) ** gamma[:, None, None, None]
    noisy = noisy + torch.randn(crops.shape, generator=gen).to(dev) * noise_sigma
    valid = batch["crop_valid"][:, :, None, None] > 0.5
    if p_apply < 1.0:  # drawn only then: p_apply = 1 keeps the committed models' random stream
        valid = valid & (torch.rand(b, generator=gen) < p_apply).to(dev)[:, None, None, None]
    batch["crops"] = torch.where(valid, noisy.clamp(0.0, 1.0), crops)


def sensor_dropout(batch: dict, gen: torch.Generator, p_sensor=0.08, p_one_group=0.15, p_all=0.03):
    """Random per-sensor dropout, as the tracker sees a failed IMU: the sensor's features are zero
    and imu_valid is 0; without the hand back every wrist-relative rate is zero too
    (imu-features.md). Some frames keep only the hand back and one finger group (the per-finger
    ablation), some lose the whole glove."""
    valid = batch["imu_valid"].clone()
    b = valid.shape[0]
    dev = valid.device
    keep = (torch.rand(b, IMU_SENSORS, generator=gen) >= p_sensor).float()
    mode = torch.rand(b, generator=gen)
    group_ids = torch.randint(0, len(FINGER_NAMES), (b,), generator=gen)
    groups = torch.zeros(len(FINGER_NAMES), IMU_SENSORS)
    for g, name in enumerate(FINGER_NAMES):
        groups[g, 0] = 1.0
        groups[g, SENSOR_GROUPS[name]] = 1.0
    keep = torch.where((mode < p_all)[:, None], torch.zeros_like(keep), keep)
    one_group = (mode >= p_all) & (mode < p_all + p_one_group)
    keep = torch.where(one_group[:, None], groups[group_ids], keep).to(dev)
    apply_sensor_mask(batch, valid * keep)


def head_gravity_dropout(batch: dict, gen: torch.Generator, p_drop=0.1):
    """The headset's gravity unknown (no head tracker, or it lost tracking): zeros, as the tracker
    sends it. The model must then fall back on vision's tilt."""
    g = batch["gravity_in_rig"]
    drop = (torch.rand(g.shape[0], generator=gen) < p_drop).to(g.device)
    batch["gravity_in_rig"] = torch.where(drop[:, None], torch.zeros_like(g), g)


def apply_sensor_mask(batch: dict, valid: torch.Tensor):
    """Zero the features of sensors with valid 0, the way the feature builder reports a fault."""
    window = batch["imu_window"].clone()
    gravity_ok = valid  # [B,12]
    gyro_ok = valid[:, 1:] * valid[:, :1]  # wrist-relative: needs the hand back as well
    window[:, :, :12, :] *= gravity_ok[:, None, :, None]
    window[:, :, 12:, :] *= gyro_ok[:, None, :, None]
    batch["imu_window"] = window
    batch["imu_valid"] = valid


def euler_xyz(ax, ay, az):
    cx, sx = torch.cos(ax), torch.sin(ax)
    cy, sy = torch.cos(ay), torch.sin(ay)
    cz, sz = torch.cos(az), torch.sin(az)
    one, zero = torch.ones_like(ax), torch.zeros_like(ax)
    rx = torch.stack([one, zero, zero, zero, cx, -sx, zero, sx, cx], -1).reshape(-1, 3, 3)
    ry = torch.stack([cy, zero, sy, zero, one, zero, -sy, zero, cy], -1).reshape(-1, 3, 3)
    rz = torch.stack([cz, -sz, zero, sz, cz, zero, zero, zero, one], -1).reshape(-1, 3, 3)
    return rz @ ry @ rx
