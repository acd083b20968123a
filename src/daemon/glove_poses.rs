//! Glove-rate poses (`publish.glove_rate_poses`, `docs/daemon.md`): between camera frames the
//! fusion loop publishes a pose for every glove sample, the last camera-frame pose carried
//! forward by the glove (`tracker::glove_rate`). A camera frame's own pose is carried forward to
//! the newest sample too, so every published pose describes a later instant than the one before
//! it (`capture_time_ns`), and `vision_capture_time_ns` says how old its vision part is.

use glam::{DAffine3, DMat3, DQuat, DVec3};

use avi_ht_client::{FusionMode, HandPose, PoseSource, status};
use avi_ht_core::features::ImuFeatureBuilder;

use crate::tracker::Tracker;
use crate::tracker::glove_rate::{GlovePropagator, GloveState};

pub struct GlovePoses {
    propagator: GlovePropagator,
    state: Option<GloveState>,
    /// The last camera-frame pose: what a glove pose copies besides the kinematics (status,
    /// mode, confidence, sigmas).
    template: HandPose,
    /// The newest instant a published pose described.
    published_up_to_ns: u64,
    /// Glove poses published.
    pub published: u64,
}

impl GlovePoses {
    pub fn new(tracker: &Tracker) -> Self {
        let c = tracker.calibration();
        GlovePoses {
            propagator: GlovePropagator::new(&c.hand, &c.glove, c.side),
            state: None,
            template: HandPose::empty(),
            published_up_to_ns: 0,
            published: 0,
        }
    }

    /// A camera frame's pose was tracked into `pose`: it becomes the state the glove carries
    /// (a hand with fingers from vision) or ends it (no hand; IMU-only poses are the loop's own).
    /// The pose is then carried forward to the newest sample before `limit_ns` and rewritten, so
    /// it describes no earlier instant than the poses already published.
    pub fn on_camera_pose(&mut self, tracker: &Tracker, imu: &ImuFeatureBuilder, limit_ns: u64, pose: &mut HandPose) {
        let tracked =
            pose.has(status::HAND_PRESENT | status::FINGERS_VALID) && pose.mode().is_some_and(|m| m != FusionMode::Imu);
        let capture = pose.capture_time_ns;
        if !tracked {
            self.state = None;
            pose.capture_time_ns = capture.max(self.published_up_to_ns);
            self.published_up_to_ns = pose.capture_time_ns;
            return;
        }
        let rig_from_wrist = wrist_of(pose);
        self.state = Some(GloveState {
            angles: std::array::from_fn(|d| f64::from(pose.joint_angles_rad[d])),
            rig_from_wrist,
            time_ns: capture,
            vision_time_ns: capture,
            // The position is held: extrapolating with the camera frames' wrist velocity made
            // the validation MKPE worse (BENCHMARKS.md, "Glove-rate poses"): the tracked wrist
            // is noisy by millimetres from frame to frame.
            wrist_velocity_mm_s: DVec3::ZERO,
        });
        self.template = *pose;
        let mut state = self.state.expect("set above");
        for sample in imu.samples_between(capture, limit_ns) {
            self.propagator.step(&mut state, &sample);
        }
        self.state = Some(state);
        if state.time_ns > capture {
            tracker.write_kinematics(&state.angles, state.rig_from_wrist, pose);
        }
        pose.capture_time_ns = state.time_ns.max(self.published_up_to_ns);
        pose.vision_capture_time_ns = capture;
        self.published_up_to_ns = pose.capture_time_ns;
    }

    /// The next glove pose, if a sample after the last published instant and before
    /// `limit_ns` (the waiting camera frame's exposure) has come: the state carried to it.
    pub fn next(&mut self, tracker: &Tracker, imu: &ImuFeatureBuilder, limit_ns: u64, out: &mut HandPose) -> bool {
        let Some(mut state) = self.state else { return false };
        let Some(sample) = imu.samples_between(self.published_up_to_ns.max(state.time_ns), limit_ns).next() else {
            return false;
        };
        self.propagator.step(&mut state, &sample);
        self.state = Some(state);
        *out = self.template;
        tracker.write_kinematics(&state.angles, state.rig_from_wrist, out);
        out.pose_source = PoseSource::Glove as u8;
        out.capture_time_ns = state.time_ns;
        out.receive_time_ns = state.time_ns;
        out.vision_capture_time_ns = state.vision_time_ns;
        out.dropped_frames = 0;
        self.published_up_to_ns = state.time_ns;
        self.published += 1;
        true
    }
}

/// rig_from_wrist of a published pose.
fn wrist_of(pose: &HandPose) -> DAffine3 {
    let [x, y, z, w] = pose.wrist_rotation_xyzw.map(f64::from);
    DAffine3 {
        matrix3: DMat3::from_quat(DQuat::from_xyzw(x, y, z, w).normalize()),
        translation: DVec3::from_array(pose.wrist_position_mm.map(f64::from)),
    }
}
