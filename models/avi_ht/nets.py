"""AVI-HT-UME and its baselines, with the model contract's inputs and outputs (docs/model-contract.md).

All three models take the same inputs and return the same outputs, so one export and one tracker code
path serve them. Sizes are chosen for the 2-core CPU budget (`Widths`); the structure is the paper's.
"""

import json
import math
from dataclasses import dataclass, asdict
from pathlib import Path

import torch
from torch import nn
import torch.nn.functional as F

from .constants import NUM_SENSORS
from .hand import REPO, HandKinematics
WINDOW = 14
FEATURES = 23
CROP = 96
MAP = 6  # spatial size of the encoder's feature map


@dataclass
class Widths:
    # The committed models' sizes (profile "cpu"); "cpu-small" in train.py is the faster variant.
    stem: int = 16
    stages: tuple = (24, 48, 64)
    ftl_vectors: int = 16  # the FTL treats the last feature map as this many 3-vectors per cell
    fused: int = 64
    state: int = 32  # ConvGRU state channels (state_in is [1, state, 6, 6])
    token: int = 96  # d, the shared token width
    imu_lift: int = 32
    imu_heads: int = 4
    head_hidden: int = 192
    attention_heads: int = 4
    alpha: float = 0.5  # kinematic prior: M_ij = -alpha * hop distance
    # Fused model only: correct the wrist's tilt with the headset's gravity (`gravity_in_rig`,
    # contract version 2) and the hand-back IMU's gravity (TiltCorrection). Off in the committed models.
    head_gravity: bool = False
    # Fused model only: the per-view wrist pixel and depth also read the fused pose features (IMU
    # tokens and the recurrent state, through the head), as a zero-initialised residual; without it
    # the wrist position comes from the image features alone (WristFromFusion).
    wrist_from_fusion: bool = False
    # Fused model only: the finger angles are the IMU-only model's (its query through the fused
    # model's attention, which starts as the IMU-only model's, and its head's layers) plus a
    # correction from the fused pose head, which starts at zero (FingerBase). On in the committed model.
    imu_finger_base: bool = False

    def to_dict(self):
        return asdict(self)


# ------------------------------------------------------------------ sensor graph (kinematic prior)

# Bones of the skeleton graph the sensor sites sit on; edges are joints.
BONES = ["palm", "thumb_meta", "thumb_prox", "thumb_dist"] + [
    f"{f}_{s}" for f in ("index", "middle", "ring", "pinky") for s in ("prox", "inter", "dist")
]
BONE_EDGES = [("palm", "thumb_meta"), ("thumb_meta", "thumb_prox"), ("thumb_prox", "thumb_dist")] + [
    e for f in ("index", "middle", "ring", "pinky")
    for e in (("palm", f"{f}_prox"), (f"{f}_prox", f"{f}_inter"), (f"{f}_inter", f"{f}_dist"))
]
# Which bone each of the 12 sensors (wire order, core/src/glove.rs SENSOR_NAMES) is mounted on.
SENSOR_BONES = ["palm", "thumb_meta", "thumb_prox", "thumb_dist"] + [
    f"{f}_{s}" for f in ("index", "middle", "ring", "pinky") for s in ("prox", "dist")
]


def sensor_hop_distances() -> torch.Tensor:
    """[12,12] shortest-path hop counts between sensor mounting bones."""
    index = {b: i for i, b in enumerate(BONES)}
    n = len(BONES)
    dist = [[0 if i == j else math.inf for j in range(n)] for i in range(n)]
    for a, b in BONE_EDGES:
        dist[index[a]][index[b]] = dist[index[b]][index[a]] = 1
    for k in range(n):
        for i in range(n):
            for j in range(n):
                dist[i][j] = min(dist[i][j], dist[i][k] + dist[k][j])
    s = [index[b] for b in SENSOR_BONES]
    return torch.tensor([[dist[i][j] for j in s] for i in s], dtype=torch.float32)


def kinematic_prior(alpha: float) -> torch.Tensor:
    """[13,13] additive attention bias over [vision, 12 sensors]: -alpha * hops between sensors; the
    vision token is not a mounting site, so its row and column carry no prior."""
    m = torch.zeros(1 + NUM_SENSORS, 1 + NUM_SENSORS)
    m[1:, 1:] = -alpha * sensor_hop_distances()
    return m


# ------------------------------------------------------------------------------- building blocks

class BasicBlock(nn.Module):
    def __init__(self, cin, cout, stride):
        super().__init__()
        self.conv1 = nn.Conv2d(cin, cout, 3, stride, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(cout)
        self.conv2 = nn.Conv2d(cout, cout, 3, 1, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(cout)
        self.skip = nn.Sequential(nn.Conv2d(cin, cout, 1, stride, bias=False), nn.BatchNorm2d(cout))

    def forward(self, x):
        y = F.relu(self.bn1(self.conv1(x)))
        return F.relu(self.bn2(self.conv2(y)) + self.skip(x))


class ConvGRU(nn.Module):
    def __init__(self, cin, cstate):
        super().__init__()
        self.gates = nn.Conv2d(cin + cstate, 2 * cstate, 3, 1, 1)
        self.candidate = nn.Conv2d(cin + cstate, cstate, 3, 1, 1)

    def forward(self, x, h):
        z, r = torch.sigmoid(self.gates(torch.cat([x, h], 1))).chunk(2, 1)
        n = torch.tanh(self.candidate(torch.cat([x, r * h], 1)))
        return (1 - z) * h + z * n


class Attention(nn.Module):
    """Multi-head attention with an additive bias; also returns the head-averaged probabilities."""

    def __init__(self, d, heads):
        super().__init__()
        self.heads = heads
        self.qkv = nn.Linear(d, 3 * d)
        self.out = nn.Linear(d, d)

    def forward(self, x, bias=None, last_query_only=False):
        b, n, d = x.shape
        h = self.heads
        q, k, v = self.qkv(x).reshape(b, n, 3, h, d // h).permute(2, 0, 3, 1, 4)
        if last_query_only:
            q = q[:, :, -1:]
            n = 1
        logits = q @ k.transpose(-1, -2) * (1.0 / math.sqrt(d // h))
        if bias is not None:  # None: no mask, and no node for it in the exported graph
            logits = logits + bias[:, None]
        p = torch.softmax(logits, -1)
        y = (p @ v).transpose(1, 2).reshape(b, n, d)
        return self.out(y), p.mean(1)


class Block(nn.Module):
    """Pre-norm transformer block. With last_query_only it returns only the last token's output
    (attending over all tokens): exactly what the full block gives for that token, at a fraction of
    the cost, for a last block whose other outputs nobody reads."""

    def __init__(self, d, heads, ff):
        super().__init__()
        self.norm1 = nn.LayerNorm(d)
        self.attn = Attention(d, heads)
        self.norm2 = nn.LayerNorm(d)
        self.ff = nn.Sequential(nn.Linear(d, ff), nn.GELU(), nn.Linear(ff, d))

    def forward(self, x, bias=None, last_query_only=False):
        y, p = self.attn(self.norm1(x), bias, last_query_only)
        x = (x[:, -1:] if last_query_only else x) + y
        return x + self.ff(self.norm2(x)), p


def sinusoidal(n, d):
    pos = torch.arange(n, dtype=torch.float32)[:, None]
    i = torch.arange(0, d, 2, dtype=torch.float32)
    angle = pos / torch.pow(10000.0, i / d)
    pe = torch.zeros(n, d)
    pe[:, 0::2] = torch.sin(angle)
    pe[:, 1::2] = torch.cos(angle)
    return pe


# ------------------------------------------------------------------------------------- encoders

def side_sign(rig_from_crop, crop_valid):
    """+1 for a left hand, -1 for a right hand: the crops of a right hand are mirrored, so their
    rig_from_crop rotation has determinant -1 (model-contract.md). Uses the first valid view."""
    r = rig_from_crop[:, :, :3, :3]
    det = (r[..., 0] * torch.cross(r[..., 1], r[..., 2], dim=-1)).sum(-1)  # [B,2] (columns)
    det = torch.where(crop_valid[:, 0] > 0.5, det[:, 0], det[:, 1])
    return torch.where(det < 0, -torch.ones_like(det), torch.ones_like(det))


def mirror_rows(m, s):
    """diag(s,1,..) @ m: the first row of each matrix of m [B,...,rows,k] times s [B] (one Mul)."""
    rows = m.shape[-2]
    first_row = torch.zeros(rows, 1, device=m.device)
    first_row[0, 0] = 1.0
    # 1 + (s - 1) on the first row, 1 elsewhere.
    factor = 1.0 + first_row * (s - 1.0).reshape([m.shape[0]] + [1] * (m.dim() - 1))
    return m * factor


class VisionEncoder(nn.Module):
    """ResNet-style encoder shared by both crops, feature transform layer into the canonical rig frame,
    view fusion and a ConvGRU whose state is an explicit input and output."""

    def __init__(self, w: Widths):
        super().__init__()
        self.w = w
        layers = [nn.Conv2d(1, w.stem, 5, 2, 2, bias=False), nn.BatchNorm2d(w.stem), nn.ReLU()]
        cin = w.stem
        for c in w.stages:
            layers.append(BasicBlock(cin, c, 2))
            cin = c
        self.backbone = nn.Sequential(*layers)  # 96 -> 48 -> 24 -> 12 -> 6
        self.to_vectors = nn.Conv2d(cin, 3 * w.ftl_vectors, 1)
        geometry = 7  # cell ray (3), camera centre (3), log focal length (1)
        self.view_fuse = nn.Sequential(
            nn.Conv2d(3 * w.ftl_vectors + geometry, w.fused, 1), nn.ReLU(), nn.Conv2d(w.fused, w.fused, 1)
        )
        # Per view: the wrist's pixel in the crop and a log depth factor, for stereo triangulation.
        self.wrist_view = nn.Linear(w.fused * MAP * MAP, 3)
        nn.init.zeros_(self.wrist_view.weight)
        nn.init.zeros_(self.wrist_view.bias)
        self.gru = ConvGRU(w.fused, w.state)
        self.token = nn.Linear(w.state * MAP * MAP + w.fused, w.token)
        cell = (torch.arange(MAP, dtype=torch.float32) + 0.5) * (CROP / MAP) - 0.5
        gy, gx = torch.meshgrid(cell, cell, indexing="ij")
        self.register_buffer("cell_uv", torch.stack([gx, gy], 0))  # [2,6,6] crop pixel of each cell

    def forward(self, crops, crop_intrinsics, canon_from_crop, crop_valid, state_in):
        b = crops.shape[0]
        w = self.w
        # channels-last is ~1.4-4x faster for these small convolutions on CPU (oneDNN).
        x = self.backbone(crops.reshape(b * 2, 1, CROP, CROP).contiguous(memory_format=torch.channels_last))
        vec = self.to_vectors(x).reshape(b, 2, w.ftl_vectors, 3, MAP * MAP)
        rot = canon_from_crop[:, :, :3, :3]  # [B,2,3,3]
        # Feature transform layer: each cell's 3-vectors, expressed in the crop camera, rotated into
        # the canonical rig frame, so both views speak about the same 3D directions.
        vec = (rot[:, :, None] @ vec).reshape(b, 2, 3 * w.ftl_vectors, MAP, MAP)
        f = crop_intrinsics[:, :, 0]
        c = crop_intrinsics[:, :, 1:3]
        uv = self.cell_uv[None, None]  # [1,1,2,6,6]
        ray_crop = torch.cat([(uv - c[..., None, None]) / f[..., None, None, None],
                              torch.ones(b, 2, 1, MAP, MAP, device=crops.device)], 2)
        ray = (rot @ ray_crop.reshape(b, 2, 3, MAP * MAP)).reshape(b, 2, 3, MAP, MAP)
        ray = ray / ray.norm(dim=2, keepdim=True)
        centre = (canon_from_crop[:, :, :3, 3] / 1000.0)[..., None, None].expand(b, 2, 3, MAP, MAP)
        logf = torch.log(f / 150.0)[..., None, None, None].expand(b, 2, 1, MAP, MAP)
        per_view = torch.cat([vec, ray, centre, logf], 2).reshape(b * 2, -1, MAP, MAP)
        per_view = self.view_fuse(per_view).reshape(b, 2, w.fused, MAP, MAP)
        valid = crop_valid[:, :, None, None, None]
        fused = (per_view * valid).sum(1) / valid.sum(1).clamp_min(1.0)
        state_out = self.gru(fused, state_in)
        token = self.token(torch.cat([state_out.flatten(1), fused.mean((2, 3))], 1))
        wrist_view = self.wrist_view(per_view.flatten(2))  # [B,2,3]
        return F.gelu(token), state_out, wrist_view


class ImuEncoder(nn.Module):
    """Per-feature linear lift of the 3-vectors, sinusoidal time encoding, a 2-layer transformer over the
    14 timesteps of each feature, its last timestep, a 2-layer MLP; then gravity and gyro features
    aggregated per sensor into 12 sensor tokens."""

    def __init__(self, w: Widths):
        super().__init__()
        d = w.imu_lift
        self.lift_w = nn.Parameter(torch.randn(FEATURES, 3, d) / math.sqrt(3))
        self.lift_b = nn.Parameter(torch.zeros(FEATURES, d))
        self.register_buffer("time_code", sinusoidal(WINDOW, d))
        self.layers = nn.ModuleList([Block(d, w.imu_heads, 2 * d) for _ in range(2)])
        self.mlp = nn.Sequential(nn.Linear(d, 2 * d), nn.GELU(), nn.Linear(2 * d, d))
        self.sensor = nn.Linear(2 * d, w.token)

    def forward(self, imu_window):
        b = imu_window.shape[0]
        # [B,14,23,3] -> [B,23,14,3] @ [23,3,d] -> [B,23,14,d] (a MatMul: ONNX Runtime's Einsum is slow)
        x = imu_window.transpose(1, 2) @ self.lift_w + self.lift_b[None, :, None, :]
        x = (x + self.time_code[None, None]).reshape(b * FEATURES, WINDOW, -1)
        x, _ = self.layers[0](x)
        x, _ = self.layers[1](x, last_query_only=True)  # only the last timestep is used
        feat = self.mlp(x[:, -1]).reshape(b, FEATURES, -1)  # F_imu [B,23,d]
        gravity = feat[:, :NUM_SENSORS]
        gyro = torch.cat([torch.zeros_like(feat[:, :1]), feat[:, NUM_SENSORS:]], 1)  # hand back: none
        return F.gelu(self.sensor(torch.cat([gravity, gyro], -1)))  # [B,12,d]


class CrossSensorFusion(nn.Module):
    """Level 1: attention over [vision, 12 sensors] with the kinematic prior; level 2: self-attention
    over [vision, mean sensor]; mean pool."""

    def __init__(self, w: Widths):
        super().__init__()
        self.level1 = Block(w.token, w.attention_heads, 2 * w.token)
        self.level2 = Block(w.token, w.attention_heads, 2 * w.token)
        self.register_buffer("prior", kinematic_prior(w.alpha))
        self.register_buffer("no_bias", torch.zeros(1, 2, 2))

    def forward(self, vision_token, sensor_tokens, imu_valid):
        b = vision_token.shape[0]
        z = torch.cat([vision_token[:, None], sensor_tokens], 1)
        key_ok = torch.cat([torch.ones(b, 1, device=z.device), imu_valid], 1)
        bias = self.prior[None] + (key_ok[:, None, :] - 1.0) * 1e4  # missing sensors get no attention
        z, p = self.level1(z, bias)
        imu_attention = p[:, 0, 1:]
        count = imu_valid.sum(1, keepdim=True)
        mean_sensor = (z[:, 1:] * imu_valid[..., None]).sum(1) / count.clamp_min(1.0)
        pair_ok = torch.cat([torch.ones(b, 1, device=z.device), (count > 0).float()], 1)
        pair_bias = self.no_bias + (pair_ok[:, None, :] - 1.0) * 1e4
        pair, _ = self.level2(torch.stack([z[:, 0], mean_sensor], 1), pair_bias)
        pooled = (pair * pair_ok[..., None]).sum(1) / pair_ok.sum(1, keepdim=True)
        return pooled, imu_attention


# ------------------------------------------------------------------------------- tilt correction

DEFAULT_GLOVE = REPO / "calib" / "glove_default.json"


def quaternion_matrix(wxyz) -> torch.Tensor:
    w, x, y, z = (float(v) for v in wxyz)
    return torch.tensor([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def skew(v):
    """[...,3] -> [...,3,3] with skew(v) @ u = v x u."""
    x, y, z = v.unbind(-1)
    zero = torch.zeros_like(x)
    return torch.stack([zero, -z, y, z, zero, -x, -y, x, zero], -1).reshape(v.shape[:-1] + (3, 3))


class TiltCorrection(nn.Module):
    """Turns the predicted wrist rotation so that the gravity it implies in the wrist frame moves a
    learned share of the way towards the gravity the hand-back IMU measures. Gravity in the rig comes
    from the headset (`gravity_in_rig`); the two gravity vectors fix the wrist's tilt (2 of its 3
    rotations), never its heading, so vision keeps the rest. The share is predicted per frame from the
    pose features (trust the IMU more when the hand is occluded) and is 0 when either gravity is
    missing, which leaves the vision rotation exactly as it was."""

    def __init__(self, w: Widths, glove_path=DEFAULT_GLOVE):
        super().__init__()
        site = json.loads(Path(glove_path).read_text())["sites"][0]
        if site["name"] != "hand_back":
            raise ValueError(f"{glove_path}: the first site is {site['name']!r}, expected hand_back")
        # rest_wrist_from_sensor of the hand back (canonical left hand; its frame moves with the wrist).
        self.register_buffer("wrist_from_back", quaternion_matrix(site["rotation_wxyz"]))
        self.trust = nn.Linear(w.head_hidden, 1)
        nn.init.zeros_(self.trust.weight)
        nn.init.zeros_(self.trust.bias)  # halfway at the start

    def forward(self, canon_from_wrist, h, gravity_canon, imu_window, imu_valid):
        g_rig = gravity_canon
        known = (g_rig.norm(dim=-1) > 0.5).float() * imu_valid[:, 0]
        share = torch.sigmoid(self.trust(h))[:, 0] * known  # [B]
        g_pred = (canon_from_wrist.transpose(1, 2) @ g_rig[..., None])[..., 0]  # gravity in the wrist, as vision has it
        g_meas = (self.wrist_from_back @ imu_window[:, -1, 0, :, None])[..., 0]  # ... as the glove has it
        g_pred = F.normalize(g_pred, dim=-1)
        target = F.normalize(g_pred + share[:, None] * (F.normalize(g_meas, dim=-1) - g_pred), dim=-1)
        # The smallest rotation q with q g_pred = target: I + [v]x + [v]x^2 / (1 + c).
        v = torch.cross(g_pred, target, dim=-1)
        c = (g_pred * target).sum(-1)
        k = skew(v)
        q = torch.eye(3, device=v.device) + k + (k @ k) / (1.0 + c).clamp_min(1e-3)[:, None, None]
        # canon_from_wrist' = canon_from_wrist q^T, so that its gravity in the wrist is q g_pred.
        return canon_from_wrist @ q.transpose(1, 2), share


# ----------------------------------------------------------------------------------------- heads

class FingerBase(nn.Module):
    """The IMU-only model's finger path inside the fused model. Its learned query goes through the
    fused model's cross-sensor attention beside the vision token (the attention starts as the
    IMU-only model's), as the IMU-only model's query does, and its head's layers give the 20 angles.
    Started from the IMU-only weights (train.make_model), with the fused head adding a correction
    that starts at zero, the fused model's fingers begin where the IMU-only model ended instead of
    being learned again by a head that was trained on vision alone."""

    def __init__(self, w: Widths, neutral):
        super().__init__()
        self.query = nn.Parameter(torch.zeros(w.token))
        self.mlp = nn.Sequential(nn.Linear(w.token, w.head_hidden), nn.GELU(),
                                 nn.Linear(w.head_hidden, w.head_hidden), nn.GELU())
        self.angles = nn.Linear(w.head_hidden, 20)
        self.register_buffer("neutral", neutral[:20].clone().float())

    # Where each tensor comes from in an IMU-only checkpoint (train.make_model); the attention is the
    # fused model's own `fusion.*`, which loads from it by name.
    FROM_IMU_ONLY = {"query": "query", "mlp.": "head.mlp.", "angles.": "head.angles."}

    def forward(self, g):
        """g: the query's pooled output of the attention [B, token] -> angles [B, 20]."""
        return self.neutral[None] + self.angles(self.mlp(g))


def rotation_from_6d(x):
    a, b = x[..., :3], x[..., 3:]
    e1 = F.normalize(a, dim=-1)
    e2 = F.normalize(b - (e1 * b).sum(-1, keepdim=True) * e1, dim=-1)
    e3 = torch.cross(e1, e2, dim=-1)
    return torch.stack([e1, e2, e3], -1)  # columns


class PoseHead(nn.Module):
    """Joint angles, wrist pose in the canonical rig frame, per-landmark sigma, hand presence."""

    def __init__(self, w: Widths, neutral, with_wrist=True):
        super().__init__()
        self.with_wrist = with_wrist
        self.mlp = nn.Sequential(nn.Linear(w.token, w.head_hidden), nn.GELU(),
                                 nn.Linear(w.head_hidden, w.head_hidden), nn.GELU())
        self.angles = nn.Linear(w.head_hidden, 20)
        self.sigma = nn.Linear(w.head_hidden, 21)
        self.present = nn.Linear(w.head_hidden, 1)
        if with_wrist:
            self.rotation = nn.Linear(w.head_hidden, 6)
            with torch.no_grad():
                self.rotation.bias.copy_(torch.tensor([1.0, 0, 0, 0, 1.0, 0]))
        nn.init.zeros_(self.angles.weight)
        nn.init.zeros_(self.angles.bias)
        self.register_buffer("neutral", neutral[:20].clone().float())

    def forward(self, g):
        h = self.mlp(g)
        b = g.shape[0]
        angles = torch.cat([self.neutral[None] + self.angles(h), torch.zeros(b, 2, device=g.device)], 1)
        sigma = F.softplus(self.sigma(h) + 2.0) * 4.0 + 0.5
        present = torch.sigmoid(self.present(h))
        out = {"joint_angles": angles, "landmark_sigma": sigma, "hand_present": present, "features": h}
        if self.with_wrist:
            out["rotation6d"] = self.rotation(h)
        return out


def wrist_position(wrist_view, crop_intrinsics, canon_from_crop, crop_valid):
    """Wrist position in the canonical rig frame from the two views: each view gives the wrist's crop
    pixel (a ray from its camera) and a depth from the crop's scale; with both views the rays are
    triangulated (midpoint of their closest approach), with one the view's depth is used.
    Returns the position [B,3] and the per-view wrist pixels [B,2,2]."""
    f = crop_intrinsics[:, :, 0]
    c = crop_intrinsics[:, :, 1:3]
    uv = c + 48.0 * wrist_view[..., :2]
    ray_crop = torch.cat([(uv - c) / f[..., None], torch.ones_like(f[..., None])], -1)
    ray = (canon_from_crop[:, :, :3, :3] @ ray_crop[..., None])[..., 0]
    ray = F.normalize(ray, dim=-1)
    centre = canon_from_crop[:, :, :3, 3]
    depth = 2.0 * f * torch.exp(wrist_view[..., 2])  # the crop is sized to the hand (~2 mm/px)
    mono = centre + depth[..., None] * ray  # [B,2,3]
    # Closest points of c0 + s r0 and c1 + t r1.
    r0, r1 = ray[:, 0], ray[:, 1]
    d = centre[:, 1] - centre[:, 0]
    b_ = (r0 * r1).sum(-1)
    denom = (1.0 - b_ * b_).clamp_min(1e-4)
    s_ = ((r0 * d).sum(-1) - b_ * (r1 * d).sum(-1)) / denom
    t_ = (b_ * (r0 * d).sum(-1) - (r1 * d).sum(-1)) / denom
    stereo = 0.5 * (centre[:, 0] + s_[:, None] * r0 + centre[:, 1] + t_[:, None] * r1)
    both = (crop_valid[:, 0] > 0.5) & (crop_valid[:, 1] > 0.5)
    only0 = crop_valid[:, 0] > 0.5
    single = torch.where(only0[:, None], mono[:, 0], mono[:, 1])
    return torch.where(both[:, None], stereo, single), uv


class TrackerModel(nn.Module):
    """One class for the three models: kind = 'vision' (UMETrack row), 'fused' (AVI-HT-UME) or 'imu'
    (IMU-Tracker row). forward() takes the contract's inputs and returns its outputs (plus extras used by
    the losses)."""

    def __init__(self, kind: str, w: Widths = Widths()):
        super().__init__()
        if kind not in ("vision", "fused", "imu"):
            raise ValueError(f"unknown model kind {kind!r}")
        self.kind = kind
        self.w = w
        self.fk = HandKinematics()
        neutral = self.fk.neutral_pose()
        if kind in ("vision", "fused"):
            self.vision = VisionEncoder(w)
        if kind in ("fused", "imu"):
            self.imu = ImuEncoder(w)
            self.fusion = CrossSensorFusion(w)
        if kind == "imu":
            self.query = nn.Parameter(torch.zeros(w.token))
        self.head = PoseHead(w, neutral, with_wrist=kind != "imu")
        if w.head_gravity and kind != "fused":
            raise ValueError("head_gravity is a fused-model option (it needs vision and the hand-back IMU)")
        self.tilt = TiltCorrection(w) if w.head_gravity else None
        if w.wrist_from_fusion and kind != "fused":
            raise ValueError("wrist_from_fusion is a fused-model option")
        if w.wrist_from_fusion:
            # Per view: a correction to the wrist pixel (2) and log depth (1). Zero at the start, so
            # the fused model begins with the vision model's wrist.
            self.wrist_refine = nn.Linear(w.head_hidden, 6)
            nn.init.zeros_(self.wrist_refine.weight)
            nn.init.zeros_(self.wrist_refine.bias)
        else:
            self.wrist_refine = None
        if w.imu_finger_base and kind != "fused":
            raise ValueError("imu_finger_base is a fused-model option")
        self.finger_base = FingerBase(w, neutral) if w.imu_finger_base else None

    def state_shape(self):
        return (1, self.w.state, MAP, MAP)

    def forward(self, crops, crop_intrinsics, rig_from_crop, crop_valid, imu_window, imu_valid, state_in,
                gravity_in_rig=None):
        """gravity_in_rig [B,3]: the headset's gravity as the tracker gives it (model-contract.md: already
        mirrored for right hands, zeros when unknown); read only with head_gravity."""
        b = crops.shape[0]
        dev = crops.device
        s = side_sign(rig_from_crop, crop_valid)
        canon_from_crop = mirror_rows(rig_from_crop, s)
        if self.kind == "imu":
            query = self.query[None].expand(b, -1)
            g, imu_attention = self.fusion(query, self.imu(imu_window), imu_valid)
            state_out = state_in * 0.0
        else:
            vision_token, state_out, wrist_view = self.vision(crops, crop_intrinsics, canon_from_crop, crop_valid, state_in)
            if self.kind == "fused":
                sensor_tokens = self.imu(imu_window)
                if self.finger_base is not None:
                    # One pass for both first tokens, batched: in ONNX Runtime about the cost of one.
                    first = torch.cat([vision_token, self.finger_base.query[None].expand(b, -1)], 0)
                    g2, att2 = self.fusion(first, sensor_tokens.repeat(2, 1, 1), imu_valid.repeat(2, 1))
                    g, g_finger, imu_attention = g2[:b], g2[b:], att2[:b]
                else:
                    g, imu_attention = self.fusion(vision_token, sensor_tokens, imu_valid)
            else:
                g, imu_attention = vision_token, torch.zeros(b, NUM_SENSORS, device=dev)
        out = self.head(g)
        if self.finger_base is not None:
            # The head's angles are then a correction to the IMU-only path's (its neutral pose taken out).
            correction = out["joint_angles"][:, :20] - self.head.neutral[None]
            base = self.finger_base(g_finger)
            out["joint_angles"] = torch.cat([base + correction, out["joint_angles"][:, 20:]], 1)
        eye = torch.eye(4, device=dev).expand(b, 4, 4)
        if self.kind == "imu":
            rig_from_wrist = eye
            # Without cameras, "a hand is there" means the glove delivers.
            out["hand_present"] = (imu_valid.sum(1, keepdim=True) > 0).float()
        else:
            if self.wrist_refine is not None:
                wrist_view = wrist_view + self.wrist_refine(out["features"]).reshape(b, 2, 3)
            t, wrist_uv = wrist_position(wrist_view, crop_intrinsics, canon_from_crop, crop_valid)
            r = rotation_from_6d(out["rotation6d"])
            if self.tilt is not None:
                if gravity_in_rig is None:
                    gravity_in_rig = torch.zeros(b, 3, device=dev)
                r, out["tilt_share"] = self.tilt(r, out["features"], gravity_in_rig, imu_window, imu_valid)
            # Back from the canonical (mirrored for right hands) frame: rig_from_wrist = M canon_from_wrist M.
            r = mirror_rows(mirror_rows(r.transpose(1, 2), s).transpose(1, 2), s)
            t = mirror_rows(t[..., None], s)[..., 0]
            top = torch.cat([r, t[..., None]], 2)
            rig_from_wrist = torch.cat([top, eye[:, 3:4]], 1)
        result = {
            "joint_angles": out["joint_angles"],
            "rig_from_wrist": rig_from_wrist,
            "landmark_sigma": out["landmark_sigma"],
            "imu_attention": imu_attention,
            "state_out": state_out,
            "hand_present": out["hand_present"],
        }
        if self.kind != "imu":
            result["wrist_uv"] = wrist_uv  # for the 2D wrist loss; not a contract output
        return result


INPUT_NAMES = ["crops", "crop_intrinsics", "rig_from_crop", "crop_valid", "imu_window", "imu_valid", "state_in",
               "gravity_in_rig"]
OUTPUT_NAMES = ["joint_angles", "rig_from_wrist", "landmark_sigma", "imu_attention", "state_out", "hand_present"]
