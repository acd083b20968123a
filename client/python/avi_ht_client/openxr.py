"""A pose as OpenXR hand joints (XR_EXT_hand_tracking), as the Rust client's `openxr` module
does it (docs/openxr.md): 26 joint locations in metres with radii and location flags, and their
velocities from two poses. The joints themselves come from the daemon (the hand model's forward
kinematics, in the pose's xr_joint_* fields); here they change units and get their flags. The
space is the rig (headset) frame, which has OpenXR's axes (x right, y up, z back)."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .names import XrJoint
from .pose import NUM_XR_JOINTS, HandPose, Status

# XrSpaceLocationFlags / XrSpaceVelocityFlags bits
ORIENTATION_VALID = 0x1
POSITION_VALID = 0x2
ORIENTATION_TRACKED = 0x4
POSITION_TRACKED = 0x8
LINEAR_VELOCITY_VALID = 0x1
ANGULAR_VELOCITY_VALID = 0x2

# Velocities only between poses at most this far apart (6 camera frames at 60 Hz).
MAX_VELOCITY_SPAN_NS = 100_000_000

# Joints that move with the wrist alone: tracked when the wrist was measured this frame.
WRIST_RIGID = frozenset(
    {XrJoint.PALM, XrJoint.WRIST, XrJoint.INDEX_METACARPAL, XrJoint.MIDDLE_METACARPAL,
     XrJoint.RING_METACARPAL, XrJoint.LITTLE_METACARPAL}
)


class JointLocation(NamedTuple):
    """XrHandJointLocationEXT: flags, orientation (x, y, z, w), position (m), radius (m)."""

    location_flags: int
    orientation: tuple[float, float, float, float]
    position: tuple[float, float, float]
    radius: float


class JointVelocity(NamedTuple):
    """XrHandJointVelocityEXT: flags, linear (m/s) and angular (rad/s) velocity, rig frame."""

    velocity_flags: int
    linear_velocity: tuple[float, float, float]
    angular_velocity: tuple[float, float, float]


def joint_locations(pose: HandPose) -> tuple[bool, list[JointLocation]]:
    """(is_active, the 26 joints). is_active is HAND_PRESENT; when it is False every joint's
    flags are 0, as OpenXR asks: hide the hand."""
    active = pose.has(Status.HAND_PRESENT)
    wrist = pose.has(Status.WRIST_VALID)
    fingers = wrist and pose.has(Status.FINGERS_VALID)
    joints = []
    for j in range(NUM_XR_JOINTS):
        tracked = wrist if j in WRIST_RIGID else fingers
        flags = 0
        if active:
            flags = ORIENTATION_VALID | POSITION_VALID
            if tracked:
                flags |= ORIENTATION_TRACKED | POSITION_TRACKED
        joints.append(
            JointLocation(
                flags,
                tuple(pose.xr_joint_rotation_xyzw[j]),
                tuple(v * 1e-3 for v in pose.xr_joint_position_mm[j]),
                pose.xr_joint_radius_mm[j] * 1e-3,
            )
        )
    return active, joints


class OpenXrJoints(NamedTuple):
    """The 26 joints as arrays (OpenXR order, index with XrJoint), rig frame."""

    is_active: bool
    positions: np.ndarray  # (26, 3) float32, m
    orientations: np.ndarray  # (26, 4) float32, x y z w
    radii: np.ndarray  # (26,) float32, m
    flags: np.ndarray  # (26,) uint64, XrSpaceLocationFlags


def openxr_joints(pose: HandPose) -> OpenXrJoints:
    """joint_locations() as numpy arrays (copies, in metres)."""
    active, joints = joint_locations(pose)
    return OpenXrJoints(
        active,
        np.ctypeslib.as_array(pose.xr_joint_position_mm).astype(np.float32) * np.float32(1e-3),
        np.ctypeslib.as_array(pose.xr_joint_rotation_xyzw).astype(np.float32),
        np.ctypeslib.as_array(pose.xr_joint_radius_mm).astype(np.float32) * np.float32(1e-3),
        np.array([j.location_flags for j in joints], dtype=np.uint64),
    )


def joint_velocities(earlier: HandPose, later: HandPose) -> list[JointVelocity]:
    """Each joint's velocity between two poses of one hand (earlier captured first): the
    difference over the capture times. Flags 0 unless both have a hand and lie within
    MAX_VELOCITY_SPAN_NS."""
    span_ns = later.capture_time_ns - earlier.capture_time_ns
    usable = (
        earlier.has(Status.HAND_PRESENT)
        and later.has(Status.HAND_PRESENT)
        and earlier.hand_side == later.hand_side
        and 0 < span_ns <= MAX_VELOCITY_SPAN_NS
    )
    if not usable:
        return [JointVelocity(0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)) for _ in range(NUM_XR_JOINTS)]
    dt = span_ns * 1e-9
    out = []
    for j in range(NUM_XR_JOINTS):
        p0, p1 = earlier.xr_joint_position_mm[j], later.xr_joint_position_mm[j]
        linear = tuple((p1[k] - p0[k]) * 1e-3 / dt for k in range(3))
        rotation = _rotation_vector(tuple(earlier.xr_joint_rotation_xyzw[j]), tuple(later.xr_joint_rotation_xyzw[j]))
        out.append(
            JointVelocity(LINEAR_VELOCITY_VALID | ANGULAR_VELOCITY_VALID, linear, tuple(r / dt for r in rotation))
        )
    return out


def _rotation_vector(q_from, q_to) -> tuple[float, float, float]:
    """Axis times angle (rad, the shorter way) with q_to = exp(v) * q_from; quaternions x, y, z, w."""
    ax, ay, az, aw = -q_from[0], -q_from[1], -q_from[2], q_from[3]
    bx, by, bz, bw = q_to
    d = [
        bw * ax + bx * aw + by * az - bz * ay,
        bw * ay - bx * az + by * aw + bz * ax,
        bw * az + bx * ay - by * ax + bz * aw,
        bw * aw - bx * ax - by * ay - bz * az,
    ]
    if d[3] < 0:
        d = [-v for v in d]
    s = math.sqrt(d[0] ** 2 + d[1] ** 2 + d[2] ** 2)
    if s < 1e-12:
        return (2 * d[0], 2 * d[1], 2 * d[2])
    angle = 2 * math.atan2(s, d[3])
    return (d[0] / s * angle, d[1] / s * angle, d[2] / s * angle)
