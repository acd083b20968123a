"""The hand at a requested time, as the Rust client's `predict` module does it (docs/openxr.md,
"Prediction"): OpenXR joints carried from the newest pose to an instant with the velocities of
the last two, at most a horizon ahead, optionally smoothed by a One Euro filter (Casiez et al.,
CHI 2012)."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .openxr import (
    LINEAR_VELOCITY_VALID,
    ORIENTATION_TRACKED,
    POSITION_TRACKED,
    JointVelocity,
    joint_locations,
    joint_velocities,
)
from .pose import NUM_XR_JOINTS, HandPose, Status

DEFAULT_HORIZON_NS = 50_000_000
# Velocities from the newest pose and the newest one at least this much older (a camera frame's
# period), so that a frame's correction within one 5-ms glove sample is not a jump.
VELOCITY_BASELINE_NS = 16_000_000
_KEPT = 8


class OneEuro(NamedTuple):
    """Cutoff at rest (Hz), its rise with speed (per m/s), the speed's own cutoff (Hz)."""

    min_cutoff_hz: float = 1.0
    beta: float = 20.0
    derivative_cutoff_hz: float = 1.0


class Prediction(NamedTuple):
    is_active: bool
    positions: np.ndarray  # (26, 3) m
    orientations: np.ndarray  # (26, 4) x y z w
    radii: np.ndarray  # (26,) m
    flags: np.ndarray  # (26,) uint64
    velocities: list[JointVelocity]
    beyond_horizon: bool
    from_ns: int


def _alpha(cutoff_hz: float, dt_s: float) -> float:
    tau = 1.0 / (2.0 * math.pi * cutoff_hz)
    return 1.0 / (1.0 + tau / dt_s)


def _turned(q, w, dt):
    r = [v * dt for v in w]
    angle = math.sqrt(sum(v * v for v in r))
    if angle < 1e-12:
        return tuple(q)
    s, c = math.sin(angle / 2) / angle, math.cos(angle / 2)
    dx, dy, dz, dw = r[0] * s, r[1] * s, r[2] * s, c
    x, y, z, w0 = q
    out = (
        dw * x + dx * w0 + dy * z - dz * y,
        dw * y - dx * z + dy * w0 + dz * x,
        dw * z + dx * y - dy * x + dz * w0,
        dw * w0 - dx * x - dy * y - dz * z,
    )
    n = math.sqrt(sum(v * v for v in out))
    return tuple(v / n for v in out)


class Predictor:
    """Feed it every pose read (`push`), ask it for an instant (`predict(at_ns)`)."""

    def __init__(self, horizon_ns: int = DEFAULT_HORIZON_NS, one_euro: OneEuro | None = None):
        self.horizon_ns = horizon_ns
        self.filter = one_euro
        self._newest: HandPose | None = None
        self._before: list[HandPose] = []  # newest first, at most _KEPT
        self._smoothed = None  # (time_ns, positions (26, 3) m, speeds (26,))

    def push(self, pose: HandPose) -> None:
        if self._newest is not None and pose.capture_time_ns <= self._newest.capture_time_ns:
            return
        if self._newest is not None:
            self._before = [self._newest, *self._before][:_KEPT]
        self._newest = HandPose.from_buffer_copy(pose)
        if self.filter is not None:
            self._smooth(pose)

    def _smooth(self, pose: HandPose) -> None:
        raw = np.ctypeslib.as_array(pose.xr_joint_position_mm).astype(np.float64) * 1e-3
        prev = self._smoothed
        if prev is None or pose.capture_time_ns <= prev[0] or not pose.has(Status.HAND_PRESENT):
            self._smoothed = (pose.capture_time_ns, raw, np.zeros(NUM_XR_JOINTS))
            return
        t0, position, speed = prev
        dt = (pose.capture_time_ns - t0) * 1e-9
        d = np.linalg.norm(raw - position, axis=1) / dt
        speed = speed + _alpha(self.filter.derivative_cutoff_hz, dt) * (d - speed)
        a = np.array([_alpha(self.filter.min_cutoff_hz + self.filter.beta * s, dt) for s in speed])
        position = position + a[:, None] * (raw - position)
        self._smoothed = (pose.capture_time_ns, position, speed)

    def predict(self, at_ns: int) -> Prediction | None:
        newest = self._newest
        if newest is None:
            return None
        active, joints = joint_locations(newest)
        base = next((b for b in self._before if newest.capture_time_ns - b.capture_time_ns >= VELOCITY_BASELINE_NS),
                    self._before[-1] if self._before else None)
        velocities = (joint_velocities(base, newest) if base is not None
                      else [JointVelocity(0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))] * NUM_XR_JOINTS)
        positions = np.array([j.position for j in joints], dtype=np.float64)
        if self._smoothed is not None and self._smoothed[0] == newest.capture_time_ns:
            positions = self._smoothed[1].copy()
        ahead = max(0, at_ns - newest.capture_time_ns)
        beyond = ahead > self.horizon_ns
        dt = min(ahead, self.horizon_ns) * 1e-9
        orientations, flags = [], []
        for j, (joint, v) in enumerate(zip(joints, velocities)):
            q = joint.orientation
            if v.velocity_flags & LINEAR_VELOCITY_VALID:
                positions[j] += np.array(v.linear_velocity) * dt
                q = _turned(q, v.angular_velocity, dt)
            orientations.append(q)
            f = joint.location_flags
            if beyond:
                f &= ~(ORIENTATION_TRACKED | POSITION_TRACKED)
            flags.append(f)
        return Prediction(
            active,
            positions.astype(np.float32),
            np.array(orientations, dtype=np.float32),
            np.array([j.radius for j in joints], dtype=np.float32),
            np.array(flags, dtype=np.uint64),
            velocities,
            beyond,
            newest.capture_time_ns,
        )
