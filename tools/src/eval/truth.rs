//! Ground truth of a recording (`/ground_truth`, `/calibration`) and the errors of a published
//! pose against it.

use std::collections::HashMap;

use glam::{DAffine3, DVec3};

use super::metrics::FrameErrors;
use avi_ht_core::hand::{HandModel, HandSide, NUM_DOFS, NUM_LANDMARKS, WRIST_LANDMARK};
use avi_ht_core::recording::{GroundTruthMessage, HandTruth, Recording, RecordingError, topics};
use avi_htd::sources::replay::recorded_calibration;

/// What a frame's pose is scored against.
#[derive(Debug, Clone)]
pub struct TruthFrame {
    pub frame_index: u32,
    pub angles: [f64; NUM_DOFS],
    pub rig_from_wrist: DAffine3,
    pub landmarks_in_rig: [DVec3; NUM_LANDMARKS],
    pub occlusion_ratio: f64,
    /// Some landmark is inside some camera's view (visible or occluded): false while the hand
    /// is away (`avi-ht sim --hand-away`).
    pub in_view: bool,
    /// The wrist landmark is inside some camera's view (visible or occluded).
    pub wrist_in_view: bool,
}

impl TruthFrame {
    fn from_message(m: &GroundTruthMessage, hand: &HandTruth) -> Self {
        let rig_from_world = DAffine3::from(m.world_from_rig).inverse();
        TruthFrame {
            frame_index: m.frame_index,
            angles: hand.joint_angles_rad,
            rig_from_wrist: hand.rig_from_wrist.into(),
            landmarks_in_rig: hand.landmarks_world_mm.map(|p| rig_from_world.transform_point3(DVec3::from_array(p))),
            occlusion_ratio: hand.occlusion_ratio,
            // 1: out of view (docs/recording.md, ground truth).
            in_view: hand.cameras.iter().any(|c| c.visibility.iter().any(|&v| v != 1)),
            wrist_in_view: hand.cameras.iter().any(|c| c.visibility[WRIST_LANDMARK] != 1),
        }
    }
}

/// A recording's ground truth, by recorded mid-exposure time, and the hand it shows.
pub struct SessionTruth {
    pub by_exposure_ns: HashMap<u64, TruthFrame>,
    /// The exposures in order (for the truth between frames, `at`).
    pub exposures: Vec<u64>,
    pub hand: HandModel,
    pub side: HandSide,
}

#[derive(Debug, thiserror::Error)]
pub enum TruthError {
    #[error(transparent)]
    Recording(#[from] RecordingError),
    #[error("{0}: no /calibration message (not a simulated recording?)")]
    NoCalibration(String),
    #[error("{0}: no /ground_truth messages of the {1} hand (only simulated recordings can be evaluated)")]
    NoGroundTruth(String, &'static str),
}

impl SessionTruth {
    /// The truth of the recording's (first) hand, the one its calibration names.
    pub fn load(recording: &Recording) -> Result<Self, TruthError> {
        SessionTruth::load_hand(recording, None)
    }

    /// The truth of the hand on `side` (None: the first hand); a two-hand recording has both.
    pub fn load_hand(recording: &Recording, side: Option<HandSide>) -> Result<Self, TruthError> {
        let path = recording.path().to_string();
        let calibration = recorded_calibration(recording)?.ok_or_else(|| TruthError::NoCalibration(path.clone()))?;
        let side = side.unwrap_or(calibration.hand_side);
        let mut by_exposure_ns = HashMap::new();
        for message in recording.messages()? {
            let message = message?;
            if message.channel.topic == topics::GROUND_TRUTH {
                let m: GroundTruthMessage = serde_json::from_slice(&message.data).map_err(RecordingError::Json)?;
                if let Some(hand) = m.hand_of(side) {
                    by_exposure_ns.insert(m.exposure_mid_ns, TruthFrame::from_message(&m, hand));
                }
            }
        }
        if by_exposure_ns.is_empty() {
            return Err(TruthError::NoGroundTruth(path, side.name()));
        }
        let mut exposures: Vec<u64> = by_exposure_ns.keys().copied().collect();
        exposures.sort_unstable();
        Ok(SessionTruth { by_exposure_ns, exposures, hand: calibration.hand_model, side })
    }

    /// The truth at any recorded instant between two exposures: angles, wrist and landmarks
    /// interpolated between them (the wrist's rotation by slerp), with the mean speed of the 20
    /// finger DoFs between them (rad/s). None outside the recorded frames.
    pub fn at(&self, t_ns: u64) -> Option<(TruthFrame, f64)> {
        // t0 <= t < t1: an instant on an exposure is that frame, its speed towards the next.
        let after = self.exposures.partition_point(|&e| e <= t_ns);
        let (&t0, &t1) = (self.exposures.get(after.checked_sub(1)?)?, self.exposures.get(after)?);
        let (a, b) = (&self.by_exposure_ns[&t0], &self.by_exposure_ns[&t1]);
        let u = (t_ns - t0) as f64 / (t1 - t0) as f64;
        let span_s = (t1 - t0) as f64 * 1e-9;
        let speed = (0..20).map(|d| (b.angles[d] - a.angles[d]).abs()).sum::<f64>() / 20.0 / span_s;
        let (ra, rb) =
            (glam::DQuat::from_mat3(&a.rig_from_wrist.matrix3), glam::DQuat::from_mat3(&b.rig_from_wrist.matrix3));
        let near = if u < 0.5 { a } else { b };
        let frame = TruthFrame {
            frame_index: near.frame_index,
            angles: std::array::from_fn(|d| a.angles[d] + (b.angles[d] - a.angles[d]) * u),
            rig_from_wrist: DAffine3 {
                matrix3: glam::DMat3::from_quat(ra.slerp(rb, u)),
                translation: a.rig_from_wrist.translation.lerp(b.rig_from_wrist.translation, u),
            },
            landmarks_in_rig: std::array::from_fn(|l| a.landmarks_in_rig[l].lerp(b.landmarks_in_rig[l], u)),
            occlusion_ratio: near.occlusion_ratio,
            in_view: a.in_view && b.in_view,
            wrist_in_view: a.wrist_in_view && b.wrist_in_view,
        };
        Some((frame, speed))
    }

    /// Errors of a pose: its published landmarks, and the landmarks of its joint angles on the
    /// true wrist (the `.T` metrics). `with_wrist` is false for a mode that has no wrist.
    pub fn errors(
        &self,
        truth: &TruthFrame,
        angles: &[f32; NUM_DOFS],
        landmarks_mm: &[[f32; 3]; NUM_LANDMARKS],
        with_wrist: bool,
    ) -> FrameErrors {
        let angles: [f64; NUM_DOFS] = angles.map(f64::from);
        let aligned_landmarks = self.hand.landmarks(&angles, truth.rig_from_wrist, self.side);
        let aligned = std::array::from_fn(|l| (aligned_landmarks[l] - truth.landmarks_in_rig[l]).length() as f32);
        let full = with_wrist.then(|| {
            std::array::from_fn(|l| {
                (DVec3::from_array(landmarks_mm[l].map(f64::from)) - truth.landmarks_in_rig[l]).length() as f32
            })
        });
        FrameErrors { full, aligned }
    }
}
