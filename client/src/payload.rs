//! The pose message: one per camera frame and hand, `docs/ipc.md`. `#[repr(C)]` with fixed-size
//! fields only, so C (`include/avi_ht_pose.h`) and Python (`ctypes`) read the same bytes; every
//! field sits at its natural alignment and there is no implicit padding.

use iceoryx2::prelude::ZeroCopySend;

/// Bumped whenever a field changes; subscribers check it before reading anything else.
/// Version 2 added the pose's source, its vision time and OpenXR's 26 joints.
pub const LAYOUT_VERSION: u32 = 2;
pub const NUM_DOFS: usize = 22;
pub const NUM_LANDMARKS: usize = 21;
pub const NUM_SENSORS: usize = 12;
/// OpenXR's `XR_HAND_JOINT_COUNT_EXT`.
pub const NUM_XR_JOINTS: usize = 26;

#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("AviHtHandPose")]
pub struct HandPose {
    /// Published poses of this hand since the daemon started, from 0, no gaps unless frames were
    /// dropped (then `dropped_frames` says how many).
    pub sequence: u64,
    /// Host CLOCK_MONOTONIC (ns) at the middle of the camera exposure the pose describes.
    pub capture_time_ns: u64,
    /// Host CLOCK_MONOTONIC (ns) when the frame entered the daemon.
    pub receive_time_ns: u64,
    /// Host CLOCK_MONOTONIC (ns) just before the pose was published.
    pub publish_time_ns: u64,
    /// [`LAYOUT_VERSION`].
    pub layout_version: u32,
    /// [`status`] bits.
    pub status: u32,
    /// 0 left, 1 right.
    pub hand_side: u8,
    /// [`FusionMode`] that produced this pose (it differs from the configured one when degraded).
    pub fusion_mode: u8,
    /// Bit i: glove sensor i delivered data over the whole IMU window.
    pub imu_valid_mask: u16,
    /// Probability that a hand is in view, from the model; 0 in IMU-only mode.
    pub hand_present: f32,
    /// Rotation of rig_from_wrist, unit quaternion x, y, z, w (the rig is the headset frame).
    pub wrist_rotation_xyzw: [f32; 4],
    /// Translation of rig_from_wrist, mm.
    pub wrist_position_mm: [f32; 3],
    /// The 22 DoFs of the hand model (`docs/hand-model.md` order), radians.
    pub joint_angles_rad: [f32; NUM_DOFS],
    /// The 21 landmarks in the rig frame, mm.
    pub landmarks_mm: [[f32; 3]; NUM_LANDMARKS],
    /// Per-landmark uncertainty (standard deviation), mm.
    pub landmark_sigma_mm: [f32; NUM_LANDMARKS],
    /// Per-sensor importance from the model's cross-sensor attention; zeros without IMU.
    pub imu_importance: [f32; NUM_SENSORS],
    /// Camera frames not used (stale, or not trackable) since the previous published pose; a
    /// dropped stereo pair counts 2.
    pub dropped_frames: u32,
    /// Bit 0 left camera, bit 1 right camera: the view was used for this pose.
    pub cameras_used_mask: u32,
    /// [`PoseSource`]: what produced this pose.
    pub pose_source: u8,
    /// Zero; keeps the next field at its alignment without implicit padding.
    pub reserved: [u8; 3],
    /// Host CLOCK_MONOTONIC (ns) at the middle of the exposure the wrist position was last
    /// measured in: `capture_time_ns` when `WRIST_VALID`, older while the wrist is held, 0 before
    /// vision ever saw the hand.
    pub vision_capture_time_ns: u64,
    /// OpenXR's 26 hand joints (`XrHandJointEXT` order) in the rig frame, mm: the hand model's
    /// forward kinematics of this pose (`docs/openxr.md`).
    pub xr_joint_position_mm: [[f32; 3]; NUM_XR_JOINTS],
    /// Their orientations, unit quaternions x, y, z, w: +Z along the bone away from the tip, +Y
    /// out of the back of the hand, +X by the right-hand rule.
    pub xr_joint_rotation_xyzw: [[f32; 4]; NUM_XR_JOINTS],
    /// Their radii (skin to the joint's centre), mm, for this subject's hand size.
    pub xr_joint_radius_mm: [f32; NUM_XR_JOINTS],
}

/// What produced a pose ([`HandPose::pose_source`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum PoseSource {
    /// A camera frame (with the glove's window up to its capture time).
    CameraFrame = 0,
    /// The glove alone, between camera frames: the last camera-frame pose carried forward by the
    /// glove's angular rates (`publish.glove_rate_poses`, off by default).
    Glove = 1,
}

impl PoseSource {
    pub fn from_u8(v: u8) -> Option<PoseSource> {
        [PoseSource::CameraFrame, PoseSource::Glove].into_iter().find(|s| *s as u8 == v)
    }
}

/// Status bits of [`HandPose::status`].
pub mod status {
    /// The wrist pose comes from vision this frame (else it is the last one held).
    pub const WRIST_VALID: u32 = 1 << 0;
    /// The joint angles are estimated this frame.
    pub const FINGERS_VALID: u32 = 1 << 1;
    /// The model sees a hand (hand_present above the configured threshold).
    pub const HAND_PRESENT: u32 = 1 << 2;
    /// No glove data: the glove is unplugged, silent, or its window could not be built.
    pub const GLOVE_MISSING: u32 = 1 << 3;
    pub const LEFT_CAMERA_MISSING: u32 = 1 << 4;
    pub const RIGHT_CAMERA_MISSING: u32 = 1 << 5;
    /// Running a fallback mode instead of the configured one.
    pub const DEGRADED: u32 = 1 << 6;
    /// No tracked pose to crop from: crops came from the re-acquisition search.
    pub const REACQUIRING: u32 = 1 << 7;
    /// Missing IMU samples inside the window were bridged by repeating the previous one.
    pub const IMU_GAP_BRIDGED: u32 = 1 << 8;
    /// A glove sensor reported a fault or is missing in the window (see imu_valid_mask).
    pub const IMU_SENSOR_MISSING: u32 = 1 << 9;
    /// The glove clock mapping is not settled yet (first second after (re)connect).
    pub const CLOCK_SETTLING: u32 = 1 << 10;
    /// The model takes the headset's gravity and there was none this frame (no head tracker,
    /// or it lost tracking): the wrist's tilt rests on vision alone.
    pub const HEAD_GRAVITY_MISSING: u32 = 1 << 11;

    /// Every bit with the name `docs/ipc.md` and the C header give it, in bit order.
    pub const NAMES: [(u32, &str); 12] = [
        (WRIST_VALID, "WRIST_VALID"),
        (FINGERS_VALID, "FINGERS_VALID"),
        (HAND_PRESENT, "HAND_PRESENT"),
        (GLOVE_MISSING, "GLOVE_MISSING"),
        (LEFT_CAMERA_MISSING, "LEFT_CAMERA_MISSING"),
        (RIGHT_CAMERA_MISSING, "RIGHT_CAMERA_MISSING"),
        (DEGRADED, "DEGRADED"),
        (REACQUIRING, "REACQUIRING"),
        (IMU_GAP_BRIDGED, "IMU_GAP_BRIDGED"),
        (IMU_SENSOR_MISSING, "IMU_SENSOR_MISSING"),
        (CLOCK_SETTLING, "CLOCK_SETTLING"),
        (HEAD_GRAVITY_MISSING, "HEAD_GRAVITY_MISSING"),
    ];
}

/// What produced a pose ([`HandPose::fusion_mode`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum FusionMode {
    /// The fused vision + IMU model (the default).
    AviHt = 0,
    /// The vision-only model.
    Vision = 1,
    /// The IMU-only model: finger angles only, the wrist is held.
    Imu = 2,
    /// The vision-only model followed by the EKF with the glove's gravity vectors.
    Ekf = 3,
}

impl FusionMode {
    pub const ALL: [FusionMode; 4] = [FusionMode::AviHt, FusionMode::Vision, FusionMode::Imu, FusionMode::Ekf];

    pub fn from_u8(v: u8) -> Option<FusionMode> {
        FusionMode::ALL.into_iter().find(|m| *m as u8 == v)
    }

    /// The name used in the config file and logs.
    pub fn name(self) -> &'static str {
        match self {
            FusionMode::AviHt => "avi-ht",
            FusionMode::Vision => "vision",
            FusionMode::Imu => "imu",
            FusionMode::Ekf => "ekf",
        }
    }

    pub fn from_name(name: &str) -> Option<FusionMode> {
        FusionMode::ALL.into_iter().find(|m| m.name() == name)
    }
}

/// Which hand a service carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Hand {
    Left,
    Right,
}

impl Hand {
    pub fn name(self) -> &'static str {
        match self {
            Hand::Left => "left",
            Hand::Right => "right",
        }
    }

    pub fn index(self) -> u8 {
        match self {
            Hand::Left => 0,
            Hand::Right => 1,
        }
    }
}

impl HandPose {
    /// All zeros with the current layout version.
    pub const fn empty() -> HandPose {
        HandPose {
            sequence: 0,
            capture_time_ns: 0,
            receive_time_ns: 0,
            publish_time_ns: 0,
            layout_version: LAYOUT_VERSION,
            status: 0,
            hand_side: 0,
            fusion_mode: 0,
            imu_valid_mask: 0,
            hand_present: 0.0,
            wrist_rotation_xyzw: [0.0, 0.0, 0.0, 1.0],
            wrist_position_mm: [0.0; 3],
            joint_angles_rad: [0.0; NUM_DOFS],
            landmarks_mm: [[0.0; 3]; NUM_LANDMARKS],
            landmark_sigma_mm: [0.0; NUM_LANDMARKS],
            imu_importance: [0.0; NUM_SENSORS],
            dropped_frames: 0,
            cameras_used_mask: 0,
            pose_source: PoseSource::CameraFrame as u8,
            reserved: [0; 3],
            vision_capture_time_ns: 0,
            xr_joint_position_mm: [[0.0; 3]; NUM_XR_JOINTS],
            xr_joint_rotation_xyzw: [[0.0, 0.0, 0.0, 1.0]; NUM_XR_JOINTS],
            xr_joint_radius_mm: [0.0; NUM_XR_JOINTS],
        }
    }

    pub fn has(&self, bits: u32) -> bool {
        self.status & bits == bits
    }

    pub fn mode(&self) -> Option<FusionMode> {
        FusionMode::from_u8(self.fusion_mode)
    }

    pub fn source(&self) -> Option<PoseSource> {
        PoseSource::from_u8(self.pose_source)
    }

    /// The pose's bytes as they lie in shared memory (`docs/ipc.md`: this machine's byte order,
    /// little-endian on every supported headset): what a recording's pose channel holds
    /// (`docs/recording.md`).
    pub fn as_bytes(&self) -> &[u8] {
        // SAFETY: `repr(C)` of plain numbers and arrays of them with no padding (`docs/ipc.md`;
        // the size is asserted below and every offset in `client/tests/layout.rs`), so every one
        // of its bytes is initialised, and they live as long as `self`.
        unsafe { std::slice::from_raw_parts((self as *const HandPose).cast::<u8>(), std::mem::size_of::<HandPose>()) }
    }

    /// A pose from the bytes `as_bytes` gave; None unless they are exactly one pose of this
    /// layout version.
    pub fn from_bytes(bytes: &[u8]) -> Option<HandPose> {
        if bytes.len() != std::mem::size_of::<HandPose>() {
            return None;
        }
        // SAFETY: the length is a whole pose, every bit pattern is a valid value of each of its
        // plain-number fields, and `read_unaligned` needs no alignment of `bytes`.
        let pose = unsafe { std::ptr::read_unaligned(bytes.as_ptr().cast::<HandPose>()) };
        (pose.layout_version == LAYOUT_VERSION).then_some(pose)
    }
}

// `as_bytes` relies on the documented size having no padding in it.
const _: () = assert!(std::mem::size_of::<HandPose>() == 1400);

impl Default for HandPose {
    fn default() -> Self {
        HandPose::empty()
    }
}
