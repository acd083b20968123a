/* AVI-HT hand pose, as published by avi-htd over iceoryx2 (docs/ipc.md).
 *
 * Layout version 1. Must match `avi_ht_client::HandPose` (client/src/payload.rs) byte for byte;
 * client/tests/layout.rs compiles this header and checks every offset against the Rust type.
 * All times are host CLOCK_MONOTONIC nanoseconds; lengths mm; angles rad; frames per docs/calibration.md.
 */
#ifndef AVI_HT_POSE_H
#define AVI_HT_POSE_H

#include <stdint.h>

#define AVI_HT_LAYOUT_VERSION 1u
#define AVI_HT_NUM_DOFS 22
#define AVI_HT_NUM_LANDMARKS 21
#define AVI_HT_NUM_SENSORS 12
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

/* fusion_mode values */
#define AVI_HT_MODE_AVI_HT 0
#define AVI_HT_MODE_VISION 1
#define AVI_HT_MODE_IMU 2
#define AVI_HT_MODE_EKF 3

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
    uint32_t reserved;          /* zero */
} AviHtHandPose;

#endif
