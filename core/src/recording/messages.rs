//! Message payloads of the recording channels.

use glam::{DAffine3, DQuat, DVec3};
use serde::{Deserialize, Serialize};

use crate::camera::CameraRig;
use crate::glove::GloveCalibration;
use crate::hand::{HandModel, HandSide, NUM_DOFS, NUM_LANDMARKS};

/// Header of a camera frame message (`avi-ht.gray-image.v1`), followed by `height * stride`
/// bytes of 8-bit pixels, row-major, top row first. All fields little-endian.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ImageHeader {
    pub width: u32,
    pub height: u32,
    pub stride: u32,
    pub sequence: u32,
    /// Host CLOCK_MONOTONIC at the middle of the exposure, ns.
    pub exposure_mid_ns: u64,
    pub exposure_us: u32,
    /// Analogue gain times 100.
    pub gain_centi: u16,
    /// Bit 0: the timestamp came from a monotonic driver timestamp.
    pub flags: u16,
}

pub const IMAGE_MAGIC: [u8; 4] = *b"AVIG";
pub const IMAGE_HEADER_VERSION: u16 = 1;
pub const IMAGE_HEADER_LEN: usize = 40;

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ImageError {
    #[error("image message is {0} bytes, shorter than its {IMAGE_HEADER_LEN}-byte header")]
    Short(usize),
    #[error("image message does not start with the magic AVIG")]
    BadMagic,
    #[error("image header version {0} (this build reads {IMAGE_HEADER_VERSION})")]
    Version(u16),
    #[error("image header says {width}x{height} stride {stride}, message has {payload} pixel bytes")]
    Size { width: u32, height: u32, stride: u32, payload: usize },
}

impl ImageHeader {
    pub fn encode(&self, pixels: &[u8]) -> Vec<u8> {
        let mut out = Vec::with_capacity(IMAGE_HEADER_LEN + pixels.len());
        out.extend_from_slice(&IMAGE_MAGIC);
        out.extend_from_slice(&IMAGE_HEADER_VERSION.to_le_bytes());
        out.extend_from_slice(&(IMAGE_HEADER_LEN as u16).to_le_bytes());
        out.extend_from_slice(&self.width.to_le_bytes());
        out.extend_from_slice(&self.height.to_le_bytes());
        out.extend_from_slice(&self.stride.to_le_bytes());
        out.extend_from_slice(&self.sequence.to_le_bytes());
        out.extend_from_slice(&self.exposure_mid_ns.to_le_bytes());
        out.extend_from_slice(&self.exposure_us.to_le_bytes());
        out.extend_from_slice(&self.gain_centi.to_le_bytes());
        out.extend_from_slice(&self.flags.to_le_bytes());
        out.extend_from_slice(pixels);
        out
    }

    /// Parses a frame message; returns the header and the pixel bytes.
    pub fn decode(bytes: &[u8]) -> Result<(ImageHeader, &[u8]), ImageError> {
        if bytes.len() < IMAGE_HEADER_LEN {
            return Err(ImageError::Short(bytes.len()));
        }
        if bytes[..4] != IMAGE_MAGIC {
            return Err(ImageError::BadMagic);
        }
        let u16_at = |i: usize| u16::from_le_bytes([bytes[i], bytes[i + 1]]);
        let u32_at = |i: usize| u32::from_le_bytes([bytes[i], bytes[i + 1], bytes[i + 2], bytes[i + 3]]);
        let version = u16_at(4);
        if version != IMAGE_HEADER_VERSION {
            return Err(ImageError::Version(version));
        }
        let header_len = (u16_at(6) as usize).max(IMAGE_HEADER_LEN);
        let h = ImageHeader {
            width: u32_at(8),
            height: u32_at(12),
            stride: u32_at(16),
            sequence: u32_at(20),
            exposure_mid_ns: u32_at(24) as u64 | (u32_at(28) as u64) << 32,
            exposure_us: u32_at(32),
            gain_centi: u16_at(36),
            flags: u16_at(38),
        };
        let payload = bytes.len().saturating_sub(header_len);
        let needed = h.height as u64 * h.stride as u64;
        if h.stride < h.width || needed != payload as u64 || header_len > bytes.len() {
            return Err(ImageError::Size { width: h.width, height: h.height, stride: h.stride, payload });
        }
        Ok((h, &bytes[header_len..]))
    }
}

/// One head-tracker pose (`avi-ht.head-pose.v1`, 48 bytes, little-endian): what the
/// headset's own tracking runtime reports, `world_from_rig` in its gravity-aligned world
/// (+y up, heading arbitrary). The tracker uses the rotation for the headset's gravity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeadPoseMessage {
    /// Host CLOCK_MONOTONIC instant the pose is for, ns.
    pub time_ns: u64,
    /// Bit 0: the runtime is tracking (the pose is valid).
    pub flags: u16,
    /// world_from_rig rotation, unit quaternion [w, x, y, z].
    pub rotation_wxyz: [f32; 4],
    pub translation_mm: [f32; 3],
}

pub const HEAD_POSE_MAGIC: [u8; 4] = *b"AVIH";
pub const HEAD_POSE_VERSION: u16 = 1;
pub const HEAD_POSE_LEN: usize = 48;
/// `HeadPoseMessage::flags` bit: the runtime is tracking.
pub const HEAD_POSE_TRACKING: u16 = 1;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum HeadPoseError {
    #[error("head pose message is {0} bytes, expected {HEAD_POSE_LEN}")]
    Length(usize),
    #[error("head pose message does not start with the magic AVIH")]
    BadMagic,
    #[error("head pose version {0} (this build reads {HEAD_POSE_VERSION})")]
    Version(u16),
    #[error("head pose rotation {0:?} is not a unit quaternion")]
    NotUnit([f32; 4]),
    #[error("head pose has a non-finite translation {0:?}")]
    NonFinite([f32; 3]),
}

impl HeadPoseMessage {
    pub fn is_tracking(&self) -> bool {
        self.flags & HEAD_POSE_TRACKING != 0
    }

    pub fn encode(&self) -> [u8; HEAD_POSE_LEN] {
        let mut out = [0u8; HEAD_POSE_LEN];
        out[..4].copy_from_slice(&HEAD_POSE_MAGIC);
        out[4..6].copy_from_slice(&HEAD_POSE_VERSION.to_le_bytes());
        out[6..8].copy_from_slice(&self.flags.to_le_bytes());
        out[8..16].copy_from_slice(&self.time_ns.to_le_bytes());
        for (i, v) in self.rotation_wxyz.iter().chain(&self.translation_mm).enumerate() {
            out[16 + 4 * i..20 + 4 * i].copy_from_slice(&v.to_le_bytes());
        }
        out
    }

    pub fn decode(bytes: &[u8]) -> Result<Self, HeadPoseError> {
        if bytes.len() != HEAD_POSE_LEN {
            return Err(HeadPoseError::Length(bytes.len()));
        }
        if bytes[..4] != HEAD_POSE_MAGIC {
            return Err(HeadPoseError::BadMagic);
        }
        let version = u16::from_le_bytes([bytes[4], bytes[5]]);
        if version != HEAD_POSE_VERSION {
            return Err(HeadPoseError::Version(version));
        }
        let f32_at = |i: usize| f32::from_le_bytes([bytes[i], bytes[i + 1], bytes[i + 2], bytes[i + 3]]);
        let rotation_wxyz = [f32_at(16), f32_at(20), f32_at(24), f32_at(28)];
        let translation_mm = [f32_at(32), f32_at(36), f32_at(40)];
        let norm = rotation_wxyz.iter().map(|v| v * v).sum::<f32>().sqrt();
        if !norm.is_finite() || (norm - 1.0).abs() >= 1e-3 {
            return Err(HeadPoseError::NotUnit(rotation_wxyz));
        }
        if !translation_mm.iter().all(|v| v.is_finite()) {
            return Err(HeadPoseError::NonFinite(translation_mm));
        }
        let mut time = [0u8; 8];
        time.copy_from_slice(&bytes[8..16]);
        Ok(HeadPoseMessage {
            time_ns: u64::from_le_bytes(time),
            flags: u16::from_le_bytes([bytes[6], bytes[7]]),
            rotation_wxyz,
            translation_mm,
        })
    }

    /// world_from_rig as a transform (f64, mm).
    pub fn world_from_rig(&self) -> DAffine3 {
        let [w, x, y, z] = self.rotation_wxyz.map(f64::from);
        DAffine3::from_rotation_translation(
            DQuat::from_xyzw(x, y, z, w).normalize(),
            DVec3::from_array(self.translation_mm.map(f64::from)),
        )
    }

    pub fn from_world_from_rig(time_ns: u64, world_from_rig: DAffine3, tracking: bool) -> Self {
        let q = DQuat::from_mat3(&world_from_rig.matrix3).normalize();
        HeadPoseMessage {
            time_ns,
            flags: if tracking { HEAD_POSE_TRACKING } else { 0 },
            rotation_wxyz: [q.w, q.x, q.y, q.z].map(|v| v as f32),
            translation_mm: world_from_rig.translation.as_vec3().to_array(),
        }
    }
}

/// A rigid transform as stored in JSON: rotation quaternion [w, x, y, z] and translation (mm).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    pub rotation_wxyz: [f64; 4],
    pub translation_mm: [f64; 3],
}

impl From<DAffine3> for Pose {
    fn from(a: DAffine3) -> Self {
        let q = DQuat::from_mat3(&a.matrix3).normalize();
        Pose { rotation_wxyz: [q.w, q.x, q.y, q.z], translation_mm: a.translation.to_array() }
    }
}

impl From<Pose> for DAffine3 {
    fn from(p: Pose) -> Self {
        let [w, x, y, z] = p.rotation_wxyz;
        DAffine3::from_rotation_translation(
            DQuat::from_xyzw(x, y, z, w).normalize(),
            DVec3::from_array(p.translation_mm),
        )
    }
}

/// `/calibration`: everything a tracker is told about the rig, once per recording.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CalibrationMessage {
    pub camera_rig: CameraRig,
    pub glove: GloveCalibration,
    pub hand_side: HandSide,
    /// The subject's hand model (UmeTrack-style fields), scale included; a second hand has the
    /// same model, mirrored.
    pub hand_model: HandModel,
    /// The second hand of a two-hand recording; absent in one-hand recordings.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub other_hand_side: Option<HandSide>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CameraTruth {
    pub camera: String,
    pub landmarks_camera_mm: [[f64; 3]; NUM_LANDMARKS],
    /// 0 visible, 1 out of view, 2 occluded by the object, 3 occluded by the hand.
    pub visibility: [u8; NUM_LANDMARKS],
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HeldObjectTruth {
    pub name: String,
    pub world_from_object: Pose,
}

/// `/ground_truth`: one message per camera frame, logged at the frame's exposure time. The
/// hand's fields sit at the top level (`hand`, flattened), as in one-hand recordings; a two-hand
/// recording adds the second hand as `other_hand` (`docs/recording.md`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GroundTruthMessage {
    pub frame_index: u32,
    pub exposure_mid_ns: u64,
    pub activity: String,
    pub activity_id: u32,
    pub subject: u32,
    pub session: u32,
    pub world_from_rig: Pose,
    #[serde(flatten)]
    pub hand: HandTruth,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub other_hand: Option<HandTruth>,
}

/// One hand's ground truth in a frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HandTruth {
    pub hand_side: HandSide,
    pub phase: String,
    pub joint_angles_rad: [f64; NUM_DOFS],
    pub world_from_wrist: Pose,
    pub rig_from_wrist: Pose,
    pub landmarks_world_mm: [[f64; 3]; NUM_LANDMARKS],
    pub cameras: Vec<CameraTruth>,
    /// Mean over cameras of the share of the 21 landmarks occluded by an object or a hand.
    pub occlusion_ratio: f64,
    pub held_object: Option<HeldObjectTruth>,
}

impl GroundTruthMessage {
    /// The hands in the frame: the top-level one, then the other one if any.
    pub fn hands(&self) -> impl Iterator<Item = &HandTruth> {
        std::iter::once(&self.hand).chain(self.other_hand.as_ref())
    }

    /// The hand of `side`, if the frame has it.
    pub fn hand_of(&self, side: HandSide) -> Option<&HandTruth> {
        self.hands().find(|h| h.hand_side == side)
    }
}
