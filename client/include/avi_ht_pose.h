/* AVI-HT hand pose, as published by avi-htd over iceoryx2 (docs/ipc.md).
 *
 * Layout version 2. Must match `avi_ht_client::HandPose` (client/src/payload.rs) byte for byte;
 * client/tests/layout.rs compiles this header and checks every offset against the Rust type.
 * All times are host CLOCK_MONOTONIC nanoseconds; lengths mm; angles rad; frames per docs/calibration.md.
 */
#ifndef AVI_HT_POSE_H
#define AVI_HT_POSE_H

#include <stdint.h>

#define AVI_HT_LAYOUT_VERSION 2u
#define AVI_HT_NUM_DOFS 22
#define AVI_HT_NUM_LANDMARKS 21
#define AVI_HT_NUM_SENSORS 12
#define AVI_HT_NUM_XR_JOINTS 26 /* XR_HAND_JOINT_COUNT_EXT */
/* iceoryx2 type name of the payload; use it with IOX2_TYPE_NAME on the C++ side. */
#define AVI_HT_POSE_TYPE_NAME "AviHtHandPose"

/* status bits */
#define AVI_HT_WRIST_VALID (1u << 0)
#define AVI_HT_FINGERS_VALID (1u << 1)
#define AVI_HT_HAND_PRESENT (1u << 2)
#define AVI_HT_GLOVE_MISSING (1u << 3)
#define AVI_HT_LEFT_CAMERA_MISSING (1u << 4)
#define AVI_HT_RIGHT_CAMERA_MISSING (1u << 5)
#define AVI_HT_DEGRADED (1u << 6)
#define AVI_HT_REACQUIRING (1u << 7)
#define AVI_HT_IMU_GAP_BRIDGED (1u << 8)
#define AVI_HT_IMU_SENSOR_MISSING (1u << 9)
#define AVI_HT_CLOCK_SETTLING (1u << 10)
#define AVI_HT_HEAD_GRAVITY_MISSING (1u << 11)

/* pose_source values */
#define AVI_HT_SOURCE_CAMERA_FRAME 0
#define AVI_HT_SOURCE_GLOVE 1 /* the glove between camera frames (publish.glove_rate_poses) */

/* fusion_mode values */
#define AVI_HT_MODE_AVI_HT 0
#define AVI_HT_MODE_VISION 1
#define AVI_HT_MODE_IMU 2
#define AVI_HT_MODE_EKF 3

/* landmarks_mm / landmark_sigma_mm indices (docs/hand-model.md) */
#define AVI_HT_LANDMARK_THUMB_TIP 0
#define AVI_HT_LANDMARK_INDEX_TIP 1
#define AVI_HT_LANDMARK_MIDDLE_TIP 2
#define AVI_HT_LANDMARK_RING_TIP 3
#define AVI_HT_LANDMARK_PINKY_TIP 4
#define AVI_HT_LANDMARK_WRIST 5
#define AVI_HT_LANDMARK_THUMB_INTERMEDIATE 6
#define AVI_HT_LANDMARK_THUMB_DISTAL 7
#define AVI_HT_LANDMARK_INDEX_PROXIMAL 8
#define AVI_HT_LANDMARK_INDEX_INTERMEDIATE 9
#define AVI_HT_LANDMARK_INDEX_DISTAL 10
#define AVI_HT_LANDMARK_MIDDLE_PROXIMAL 11
#define AVI_HT_LANDMARK_MIDDLE_INTERMEDIATE 12
#define AVI_HT_LANDMARK_MIDDLE_DISTAL 13
#define AVI_HT_LANDMARK_RING_PROXIMAL 14
#define AVI_HT_LANDMARK_RING_INTERMEDIATE 15
#define AVI_HT_LANDMARK_RING_DISTAL 16
#define AVI_HT_LANDMARK_PINKY_PROXIMAL 17
#define AVI_HT_LANDMARK_PINKY_INTERMEDIATE 18
#define AVI_HT_LANDMARK_PINKY_DISTAL 19
#define AVI_HT_LANDMARK_PALM_CENTER 20

/* joint_angles_rad indices (docs/hand-model.md) */
#define AVI_HT_DOF_THUMB_CMC_FE 0
#define AVI_HT_DOF_THUMB_CMC_AA 1
#define AVI_HT_DOF_THUMB_MCP_FE 2
#define AVI_HT_DOF_THUMB_IP_FE 3
#define AVI_HT_DOF_INDEX_MCP_AA 4
#define AVI_HT_DOF_INDEX_MCP_FE 5
#define AVI_HT_DOF_INDEX_PIP_FE 6
#define AVI_HT_DOF_INDEX_DIP_FE 7
#define AVI_HT_DOF_MIDDLE_MCP_AA 8
#define AVI_HT_DOF_MIDDLE_MCP_FE 9
#define AVI_HT_DOF_MIDDLE_PIP_FE 10
#define AVI_HT_DOF_MIDDLE_DIP_FE 11
#define AVI_HT_DOF_RING_MCP_AA 12
#define AVI_HT_DOF_RING_MCP_FE 13
#define AVI_HT_DOF_RING_PIP_FE 14
#define AVI_HT_DOF_RING_DIP_FE 15
#define AVI_HT_DOF_PINKY_MCP_AA 16
#define AVI_HT_DOF_PINKY_MCP_FE 17
#define AVI_HT_DOF_PINKY_PIP_FE 18
#define AVI_HT_DOF_PINKY_DIP_FE 19
#define AVI_HT_DOF_WRIST_Y 20
#define AVI_HT_DOF_WRIST_Z 21

/* xr_joint_* indices: the values of OpenXR's XrHandJointEXT */
#define AVI_HT_XR_PALM 0
#define AVI_HT_XR_WRIST 1
#define AVI_HT_XR_THUMB_METACARPAL 2
#define AVI_HT_XR_THUMB_PROXIMAL 3
#define AVI_HT_XR_THUMB_DISTAL 4
#define AVI_HT_XR_THUMB_TIP 5
#define AVI_HT_XR_INDEX_METACARPAL 6
#define AVI_HT_XR_INDEX_PROXIMAL 7
#define AVI_HT_XR_INDEX_INTERMEDIATE 8
#define AVI_HT_XR_INDEX_DISTAL 9
#define AVI_HT_XR_INDEX_TIP 10
#define AVI_HT_XR_MIDDLE_METACARPAL 11
#define AVI_HT_XR_MIDDLE_PROXIMAL 12
#define AVI_HT_XR_MIDDLE_INTERMEDIATE 13
#define AVI_HT_XR_MIDDLE_DISTAL 14
#define AVI_HT_XR_MIDDLE_TIP 15
#define AVI_HT_XR_RING_METACARPAL 16
#define AVI_HT_XR_RING_PROXIMAL 17
#define AVI_HT_XR_RING_INTERMEDIATE 18
#define AVI_HT_XR_RING_DISTAL 19
#define AVI_HT_XR_RING_TIP 20
#define AVI_HT_XR_LITTLE_METACARPAL 21
#define AVI_HT_XR_LITTLE_PROXIMAL 22
#define AVI_HT_XR_LITTLE_INTERMEDIATE 23
#define AVI_HT_XR_LITTLE_DISTAL 24
#define AVI_HT_XR_LITTLE_TIP 25

typedef struct AviHtHandPose {
    uint64_t sequence;
    uint64_t capture_time_ns;
    uint64_t receive_time_ns;
    uint64_t publish_time_ns;
    uint32_t layout_version;
    uint32_t status;
    uint8_t hand_side; /* 0 left, 1 right */
    uint8_t fusion_mode;
    uint16_t imu_valid_mask;
    float hand_present;
    float wrist_rotation_xyzw[4]; /* rig_from_wrist rotation */
    float wrist_position_mm[3];   /* rig_from_wrist translation */
    float joint_angles_rad[AVI_HT_NUM_DOFS];
    float landmarks_mm[AVI_HT_NUM_LANDMARKS][3];
    float landmark_sigma_mm[AVI_HT_NUM_LANDMARKS];
    float imu_importance[AVI_HT_NUM_SENSORS];
    uint32_t dropped_frames;
    uint32_t cameras_used_mask; /* bit 0 left, bit 1 right */
    uint8_t pose_source;        /* AVI_HT_SOURCE_* */
    uint8_t reserved[3];        /* zero */
    uint64_t vision_capture_time_ns; /* exposure the wrist was last measured in; 0: never */
    /* OpenXR's 26 hand joints (XrHandJointEXT order, AVI_HT_XR_*), rig frame, docs/openxr.md */
    float xr_joint_position_mm[AVI_HT_NUM_XR_JOINTS][3];
    float xr_joint_rotation_xyzw[AVI_HT_NUM_XR_JOINTS][4]; /* +Z along the bone away from the tip, +Y out of the back */
    float xr_joint_radius_mm[AVI_HT_NUM_XR_JOINTS];
} AviHtHandPose;

#endif
