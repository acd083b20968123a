"""Named indices into a pose's arrays (docs/hand-model.md, docs/openxr.md), the same names as the
Rust client's `landmark`, `dof` and `xr_joint` modules and the C header's AVI_HT_LANDMARK_*,
AVI_HT_DOF_* and AVI_HT_XR_*: `pose.landmarks_mm[Landmark.INDEX_TIP]`."""

from __future__ import annotations

import enum

LANDMARK_NAMES = (
    "THUMB_TIP", "INDEX_TIP", "MIDDLE_TIP", "RING_TIP", "PINKY_TIP", "WRIST", "THUMB_INTERMEDIATE",
    "THUMB_DISTAL", "INDEX_PROXIMAL", "INDEX_INTERMEDIATE", "INDEX_DISTAL", "MIDDLE_PROXIMAL",
    "MIDDLE_INTERMEDIATE", "MIDDLE_DISTAL", "RING_PROXIMAL", "RING_INTERMEDIATE", "RING_DISTAL",
    "PINKY_PROXIMAL", "PINKY_INTERMEDIATE", "PINKY_DISTAL", "PALM_CENTER",
)
DOF_NAMES = (
    "THUMB_CMC_FE", "THUMB_CMC_AA", "THUMB_MCP_FE", "THUMB_IP_FE", "INDEX_MCP_AA", "INDEX_MCP_FE",
    "INDEX_PIP_FE", "INDEX_DIP_FE", "MIDDLE_MCP_AA", "MIDDLE_MCP_FE", "MIDDLE_PIP_FE", "MIDDLE_DIP_FE",
    "RING_MCP_AA", "RING_MCP_FE", "RING_PIP_FE", "RING_DIP_FE", "PINKY_MCP_AA", "PINKY_MCP_FE",
    "PINKY_PIP_FE", "PINKY_DIP_FE", "WRIST_Y", "WRIST_Z",
)
XR_JOINT_NAMES = (
    "PALM", "WRIST", "THUMB_METACARPAL", "THUMB_PROXIMAL", "THUMB_DISTAL", "THUMB_TIP",
    "INDEX_METACARPAL", "INDEX_PROXIMAL", "INDEX_INTERMEDIATE", "INDEX_DISTAL", "INDEX_TIP",
    "MIDDLE_METACARPAL", "MIDDLE_PROXIMAL", "MIDDLE_INTERMEDIATE", "MIDDLE_DISTAL", "MIDDLE_TIP",
    "RING_METACARPAL", "RING_PROXIMAL", "RING_INTERMEDIATE", "RING_DISTAL", "RING_TIP",
    "LITTLE_METACARPAL", "LITTLE_PROXIMAL", "LITTLE_INTERMEDIATE", "LITTLE_DISTAL", "LITTLE_TIP",
)

# IntEnums, so a member is the index itself (`landmarks_mm[Landmark.WRIST]`).
Landmark = enum.IntEnum("Landmark", [(n, i) for i, n in enumerate(LANDMARK_NAMES)])
Dof = enum.IntEnum("Dof", [(n, i) for i, n in enumerate(DOF_NAMES)])
XrJoint = enum.IntEnum("XrJoint", [(n, i) for i, n in enumerate(XR_JOINT_NAMES)])
