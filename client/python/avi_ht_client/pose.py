"""The pose message, a ctypes mirror of the Rust `avi_ht_client::HandPose` (docs/ipc.md, layout
version 2). iceoryx2 refuses a subscriber whose type name, size or alignment differ, and
tests/python/test_ipc.py checks every field's offset against docs/ipc.md."""

from __future__ import annotations

import ctypes

import numpy as np

LAYOUT_VERSION = 2
NUM_DOFS = 22
NUM_LANDMARKS = 21
NUM_SENSORS = 12
NUM_XR_JOINTS = 26


class Status:
    """Bits of HandPose.status (docs/ipc.md)."""

    WRIST_VALID = 1 << 0
    FINGERS_VALID = 1 << 1
    HAND_PRESENT = 1 << 2
    GLOVE_MISSING = 1 << 3
    LEFT_CAMERA_MISSING = 1 << 4
    RIGHT_CAMERA_MISSING = 1 << 5
    DEGRADED = 1 << 6
    REACQUIRING = 1 << 7
    IMU_GAP_BRIDGED = 1 << 8
    IMU_SENSOR_MISSING = 1 << 9
    CLOCK_SETTLING = 1 << 10
    HEAD_GRAVITY_MISSING = 1 << 11

    NAMES = {
        WRIST_VALID: "wrist",
        FINGERS_VALID: "fingers",
        HAND_PRESENT: "hand",
        GLOVE_MISSING: "no-glove",
        LEFT_CAMERA_MISSING: "no-left-cam",
        RIGHT_CAMERA_MISSING: "no-right-cam",
        DEGRADED: "degraded",
        REACQUIRING: "acquiring",
        IMU_GAP_BRIDGED: "imu-gap",
        IMU_SENSOR_MISSING: "imu-sensor-missing",
        CLOCK_SETTLING: "clock-settling",
        HEAD_GRAVITY_MISSING: "no-head-gravity",
    }


FUSION_MODES = ("avi-ht", "vision", "imu", "ekf")
# HandPose.pose_source values; 1: the glove between camera frames (publish.glove_rate_poses).
POSE_SOURCES = ("camera-frame", "glove")
HANDS = ("left", "right")


class HandPose(ctypes.Structure):
    """One pose, docs/ipc.md. Host CLOCK_MONOTONIC ns, mm, rad; the rig is the headset frame."""

    _fields_ = [
        ("sequence", ctypes.c_uint64),
        ("capture_time_ns", ctypes.c_uint64),
        ("receive_time_ns", ctypes.c_uint64),
        ("publish_time_ns", ctypes.c_uint64),
        ("layout_version", ctypes.c_uint32),
        ("status", ctypes.c_uint32),
        ("hand_side", ctypes.c_uint8),
        ("fusion_mode", ctypes.c_uint8),
        ("imu_valid_mask", ctypes.c_uint16),
        ("hand_present", ctypes.c_float),
        ("wrist_rotation_xyzw", ctypes.c_float * 4),
        ("wrist_position_mm", ctypes.c_float * 3),
        ("joint_angles_rad", ctypes.c_float * NUM_DOFS),
        ("landmarks_mm", (ctypes.c_float * 3) * NUM_LANDMARKS),
        ("landmark_sigma_mm", ctypes.c_float * NUM_LANDMARKS),
        ("imu_importance", ctypes.c_float * NUM_SENSORS),
        ("dropped_frames", ctypes.c_uint32),
        ("cameras_used_mask", ctypes.c_uint32),
        ("pose_source", ctypes.c_uint8),
        ("reserved", ctypes.c_uint8 * 3),
        ("vision_capture_time_ns", ctypes.c_uint64),
        ("xr_joint_position_mm", (ctypes.c_float * 3) * NUM_XR_JOINTS),
        ("xr_joint_rotation_xyzw", (ctypes.c_float * 4) * NUM_XR_JOINTS),
        ("xr_joint_radius_mm", ctypes.c_float * NUM_XR_JOINTS),
    ]

    @staticmethod
    def type_name() -> str:
        # The Rust type's #[type_name]; iceoryx2 matches publishers and subscribers by it.
        return "AviHtHandPose"

    # numpy views of the arrays (no copy: they share this pose's memory, so they change with it).
    def landmarks(self) -> np.ndarray:
        """The 21 landmarks, (21, 3) float32, mm, rig frame (index with Landmark)."""
        return np.ctypeslib.as_array(self.landmarks_mm)

    def angles(self) -> np.ndarray:
        """The 22 joint angles, (22,) float32, rad (index with Dof)."""
        return np.ctypeslib.as_array(self.joint_angles_rad)

    def sigmas(self) -> np.ndarray:
        """Per-landmark uncertainty, (21,) float32, mm."""
        return np.ctypeslib.as_array(self.landmark_sigma_mm)

    def has(self, bits: int) -> bool:
        return self.status & bits == bits

    def status_names(self) -> list[str]:
        return [name for bit, name in Status.NAMES.items() if self.status & bit]

    def mode_name(self) -> str:
        return FUSION_MODES[self.fusion_mode] if self.fusion_mode < len(FUSION_MODES) else "?"

    def source_name(self) -> str:
        return POSE_SOURCES[self.pose_source] if self.pose_source < len(POSE_SOURCES) else "?"
