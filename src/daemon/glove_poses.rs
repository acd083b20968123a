//! Glove-rate poses (`publish.glove_rate_poses`, `docs/daemon.md`): between camera frames the
//! fusion loop publishes a pose for every glove sample, the last camera-frame pose carried
//! forward by the glove (`tracker::glove_rate`). A camera frame's own pose is carried forward to
//! the newest sample too, so every published pose describes a later instant than the one before
//! it (`capture_time_ns`), and `vision_capture_time_ns` says how old its vision part is.
//!
//! Live, the glove's samples that arrive while a camera frame is being tracked are carried and
//! published at once (`step_sample`, from `FusionLoop`'s track-while-publishing path), so the
//! newest pose is never a whole inference old; the frame's pose then comes out carried to the
//! newest of them.

use glam::{DAffine3, DMat3, DQuat, DVec3};

use avi_ht_client::{FusionMode, HandPose, PoseSource, status};
use avi_ht_core::features::{GyroSample, ImuFeatureBuilder, ImuSample};

use crate::tracker::Tracker;
use crate::tracker::glove_rate::{GlovePropagator, GloveState};
use crate::tracker::kinematics::PoseKinematics;

pub struct GlovePoses {
    propagator: GlovePropagator,
    /// The tracker's kinematics, a copy: glove poses are written while the tracker may be busy
    /// on another thread.
    kinematics: PoseKinematics,
    state: Option<GloveState>,
    /// The last camera-frame pose: what a glove pose copies besides the kinematics (status,
    /// mode, confidence, sigmas).
    template: HandPose,
    /// The glove pose being published (its own buffer: the lane's pose may be the tracker's
    /// output in flight).
    out: HandPose,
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
            kinematics: tracker.kinematics().clone(),
            state: None,
            template: HandPose::empty(),
            out: HandPose::empty(),
            published_up_to_ns: 0,
            published: 0,
        }
    }

    /// A camera frame's pose was tracked into `pose`: it becomes the state the glove carries
    /// (a hand with fingers from vision) or ends it (no hand; IMU-only poses are the loop's own).
    /// The pose is then carried forward to the newest sample before `limit_ns`, or to the
    /// newest glove pose already published if that is later (published while the frame was
    /// tracked), and rewritten, so it describes no earlier instant than the poses already out.
    pub fn on_camera_pose(&mut self, imu: &ImuFeatureBuilder, limit_ns: u64, pose: &mut HandPose) {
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
        let mut state = GloveState {
            angles: std::array::from_fn(|d| f64::from(pose.joint_angles_rad[d])),
            rig_from_wrist,
            time_ns: capture,
            vision_time_ns: capture,
            // The position is held: extrapolating with the camera frames' wrist velocity made
            // the validation MKPE worse (BENCHMARKS.md, "Glove-rate poses"): the tracked wrist
            // is noisy by millimetres from frame to frame.
            wrist_velocity_mm_s: DVec3::ZERO,
        };
        self.template = *pose;
        for sample in imu.samples_between(capture, limit_ns.max(self.published_up_to_ns)) {
            self.propagator.step(&mut state, &sample);
        }
        self.state = Some(state);
        if state.time_ns > capture {
            self.kinematics.write(&state.angles, state.rig_from_wrist, pose);
        }
        pose.capture_time_ns = state.time_ns.max(self.published_up_to_ns);
        pose.vision_capture_time_ns = capture;
        self.published_up_to_ns = pose.capture_time_ns;
    }

    /// The next glove pose, if a sample after the last published instant and before
    /// `limit_ns` (the waiting camera frame's exposure) has come: the state carried to it.
    pub fn next(&mut self, imu: &ImuFeatureBuilder, limit_ns: u64) -> Option<&mut HandPose> {
        let state = self.state?;
        let sample = imu.samples_between(self.published_up_to_ns.max(state.time_ns), limit_ns).next()?;
        Some(self.carry(state, &sample))
    }

    /// The glove pose of a sample not yet in the feature builder (one that came while a frame
    /// was tracked), if it is later than every published pose and a hand is being carried.
    pub fn step_sample(&mut self, sample: &ImuSample) -> Option<&mut HandPose> {
        let state = self.state?;
        if sample.host_time_ns <= self.published_up_to_ns.max(state.time_ns) {
            return None;
        }
        let gyro = GyroSample { host_time_ns: sample.host_time_ns, gyro: &sample.gyro, valid_mask: sample.valid_mask };
        Some(self.carry(state, &gyro))
    }

    fn carry(&mut self, mut state: GloveState, sample: &GyroSample) -> &mut HandPose {
        self.propagator.step(&mut state, sample);
        self.state = Some(state);
        let out = &mut self.out;
        *out = self.template;
        self.kinematics.write(&state.angles, state.rig_from_wrist, out);
        out.pose_source = PoseSource::Glove as u8;
        out.capture_time_ns = state.time_ns;
        out.receive_time_ns = state.time_ns;
        out.vision_capture_time_ns = state.vision_time_ns;
        out.dropped_frames = 0;
        self.published_up_to_ns = state.time_ns;
        self.published += 1;
        out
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
