"""Differentiable forward kinematics of our hand model (the same maths as core/src/hand/kinematics.rs).

Joint j rotates by theta_j about its rest axis a_j through its rest point p_j (both in the rest
wrist frame); a joint's wrist_from_joint transform is the product of these local transforms from
the root down. A skinning frame is the transform of the deepest joint that drives it, and each
landmark is the weighted sum of its frames applied to its rest position. Everything here is for the
canonical LEFT hand; right hands are handled by the caller through the mirror (model-contract.md).
"""

import json
from pathlib import Path

import torch

from .constants import DOF_NAMES, FINGERTIPS, NONE, NUM_DOFS, NUM_FRAMES, NUM_LANDMARKS, WRIST_LANDMARK  # noqa: F401

# Landmarks of each finger (thumb..pinky), for per-finger errors.
FINGER_LANDMARKS = [
    [6, 7, 0],
    [8, 9, 10, 1],
    [11, 12, 13, 2],
    [14, 15, 16, 3],
    [17, 18, 19, 4],
]

REPO = Path(__file__).resolve().parents[2]
DEFAULT_HAND_MODEL = REPO / "calib" / "hand_model_default_left.json"


def axis_angle_matrix(axis: torch.Tensor, angle: torch.Tensor) -> torch.Tensor:
    """Rodrigues: axis [3] (unit), angle [...] -> rotation [..., 3, 3]."""
    x, y, z = axis
    k = torch.tensor([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]], dtype=angle.dtype, device=angle.device)
    eye = torch.eye(3, dtype=angle.dtype, device=angle.device)
    s = torch.sin(angle)[..., None, None]
    c = torch.cos(angle)[..., None, None]
    return eye + s * k + (1.0 - c) * (k @ k)


class HandKinematics(torch.nn.Module):
    """FK of one hand-model file; `forward(angles [B,22], scale [B]) -> landmarks [B,21,3]` in the
    wrist frame (mm), plus `frames(...)` for the skinning frames."""

    def __init__(self, path: Path = DEFAULT_HAND_MODEL):
        super().__init__()
        # Buffers are not persistent: the hand model always comes from its file, in float64.
        model = json.loads(Path(path).read_text())
        self.parent = [int(p) for p in model["joint_parent"]]
        self.frame_index = [int(f) for f in model["joint_frame_index"]]
        self.order = self._topological_order()
        depth = [self._depth(j) for j in range(NUM_DOFS)]
        # For each skinning frame, the deepest joint driving it (None: identity, e.g. the root).
        self.frame_joint = [None] * NUM_FRAMES
        for j in range(NUM_DOFS):
            f = self.frame_index[j]
            if f == NONE:
                continue
            current = self.frame_joint[f]
            if current is None or depth[j] > depth[current]:
                self.frame_joint[f] = j
        self.register_buffer("axes", torch.tensor(model["joint_rotation_axes"], dtype=torch.float64), persistent=False)
        self.register_buffer("points", torch.tensor(model["joint_rest_positions"], dtype=torch.float64), persistent=False)
        self.register_buffer("landmark_rest", torch.tensor(model["landmark_rest_positions"], dtype=torch.float64), persistent=False)
        self.register_buffer("weights", torch.tensor(model["landmark_rest_bone_weights"], dtype=torch.float64), persistent=False)
        self.bone_indices = [[int(b) for b in row] for row in model["landmark_rest_bone_indices"]]
        self.register_buffer("limits", torch.tensor(model["joint_limits"], dtype=torch.float64), persistent=False)
        self.base_scale = float(model["hand_scale"])
        # Skew matrices of the axes, for a batched Rodrigues formula.
        skews = []
        for x, y, z in model["joint_rotation_axes"]:
            skews.append([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
        self.register_buffer("skews", torch.tensor(skews, dtype=torch.float64), persistent=False)

    def _topological_order(self):
        order, placed = [], set()
        while len(order) < NUM_DOFS:
            before = len(order)
            for j in range(NUM_DOFS):
                p = self.parent[j]
                if j not in placed and (p == NONE or p in placed):
                    order.append(j)
                    placed.add(j)
            if len(order) == before:
                raise ValueError("hand model joint_parent has a cycle")
        return order

    def _depth(self, j):
        d = 0
        while self.parent[j] != NONE:
            j = self.parent[j]
            d += 1
        return d

    def neutral_pose(self) -> torch.Tensor:
        pose = self.limits.mean(dim=1).clone()
        pose[20:] = 0.0
        return pose

    def joint_transforms(self, angles: torch.Tensor, scale: torch.Tensor):
        """wrist_from_joint (R [B,22,3,3], t [B,22,3]) for angles [B,22], scale [B]."""
        b = angles.shape[0]
        eye = torch.eye(3, dtype=angles.dtype, device=angles.device)
        s = torch.sin(angles)[..., None, None]
        c = torch.cos(angles)[..., None, None]
        k = self.skews.to(angles.dtype)
        local_r = eye + s * k + (1.0 - c) * (k @ k)  # [B,22,3,3]
        points = self.points.to(angles.dtype)[None] * (scale * self.base_scale)[:, None, None]  # [B,22,3]
        local_t = points - (local_r @ points[..., None])[..., 0]
        rs = [None] * NUM_DOFS
        ts = [None] * NUM_DOFS
        for j in self.order:
            p = self.parent[j]
            if p == NONE:
                rs[j], ts[j] = local_r[:, j], local_t[:, j]
            else:
                rs[j] = rs[p] @ local_r[:, j]
                ts[j] = (rs[p] @ local_t[:, j, :, None])[..., 0] + ts[p]
        return torch.stack(rs, 1), torch.stack(ts, 1), b

    def frames(self, angles: torch.Tensor, scale: torch.Tensor):
        """Skinning frames wrist_from_frame (R [B,17,3,3], t [B,17,3]) of the canonical hand."""
        r, t, b = self.joint_transforms(angles, scale)
        eye = torch.eye(3, dtype=angles.dtype, device=angles.device).expand(b, 3, 3)
        zero = torch.zeros(b, 3, dtype=angles.dtype, device=angles.device)
        fr = [r[:, j] if j is not None else eye for j in self.frame_joint]
        ft = [t[:, j] if j is not None else zero for j in self.frame_joint]
        return torch.stack(fr, 1), torch.stack(ft, 1)

    def forward(self, angles: torch.Tensor, scale: torch.Tensor) -> torch.Tensor:
        fr, ft = self.frames(angles, scale)
        rest = self.landmark_rest.to(angles.dtype)[None] * (scale * self.base_scale)[:, None, None]  # [B,21,3]
        out = torch.zeros_like(rest)
        for l in range(NUM_LANDMARKS):
            for k in range(3):
                w = float(self.weights[l, k])
                if w <= 0.0:
                    continue
                f = self.bone_indices[l][k]
                out[:, l] = out[:, l] + w * ((fr[:, f] @ rest[:, l, :, None])[..., 0] + ft[:, f])
        return out


def transform_points(rotation: torch.Tensor, translation: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
    """frame_from_x applied to points_in_x [B,N,3] with rotation [B,3,3], translation [B,3]."""
    return points @ rotation.transpose(-1, -2) + translation[:, None, :]
