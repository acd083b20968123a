//! The per-frame tracker: IMU window, crops from the previous pose (or re-acquisition), the
//! model of the fusion mode that the available sensors allow, and the published pose.
//!
//! Mode fall-back (the published `fusion_mode` and `DEGRADED` bit say which ran):
//! AVI-HT or EKF without the glove -> vision; no camera with the glove -> IMU-only (fingers
//! only, the wrist is held); no camera and no glove -> nothing to track.

mod acquire;
pub mod decisions;
pub mod detection;
pub mod glove_rate;
pub mod kinematics;
pub mod modes;
pub mod wrist_rotation;

pub use acquire::{AcquisitionGrid, Prior};
pub use modes::{ModelKind, Models};

use glam::{DAffine3, DMat3, DQuat, DVec3};

use avi_ht_client::{FusionMode, HandPose, PoseSource, status};

use crate::frame::CameraFrame;
use crate::fusion::ekf::{EkfFrame, EkfSettings, FingerEkf, STATE};
use crate::inference::detector::DetectorModel;
use crate::inference::{ContractModel, InferenceError, ModelInputs, ModelOutputs, OutputFault};
use avi_ht_core::camera::CameraRig;
use avi_ht_core::clock::monotonic_ns;
use avi_ht_core::crop::{CROP_PIXELS, crop_view, hand_points};
use avi_ht_core::detection::downsample_for_detector;
use avi_ht_core::features::{ImuFeatureBuilder, ImuWindow, WindowError, model_gravity};
use avi_ht_core::glove::{GloveCalibration, HAND_BACK, NUM_SENSORS};
use avi_ht_core::hand::{HandModel, HandSide, NUM_DOFS, XrSkeletonError};
use detection::ViewDetection;
use kinematics::PoseKinematics;
use wrist_rotation::WristRotationFilter;

pub use avi_ht_core::contract::VIEWS;

pub use avi_ht_core::contract::PLACEHOLDER_INTRINSICS;

#[derive(Debug, Clone, PartialEq)]
pub struct TrackerSettings {
    pub mode: FusionMode,
    /// hand_present at or above this counts as tracking.
    pub presence_threshold: f32,
    /// Frames in a row without a hand before the pose is dropped and re-acquisition starts.
    pub lost_after_frames: u32,
    /// Added to the frame time before choosing the nearest IMU sample, ns.
    pub imu_offset_ns: i64,
    pub ekf: EkfSettings,
    /// Variance of the vision model's finger angles for the EKF, rad^2, per finger DoF.
    pub ekf_vision_var: [f64; STATE],
    pub acquisition: AcquisitionGrid,
    /// Mark the wrist valid when only one camera saw the hand.
    pub single_view_wrist: bool,
    /// Rate the models' recurrent state steps at (what they were trained at), Hz.
    pub state_rate_hz: f64,
    /// A wrist farther than this from the rig origin is not a hand the headset's wearer holds
    /// (tracking something else): counted as lost, mm. 0: no limit.
    pub max_wrist_distance_mm: f64,
    /// A wrist nearer than this to the rig origin is a model that lost the hand (one slid its
    /// wrist along the viewing ray towards the cameras): counted as lost, and ranked below every
    /// candidate in reach during re-acquisition, mm. 0: no limit.
    pub min_wrist_distance_mm: f64,
    /// How the hand detector is used, when one is loaded (`Tracker::with_detector`).
    pub detection: DetectionSettings,
    /// In the AVI-HT mode with the glove: the share of the way (0..1) the wrist's rotation,
    /// carried from the last frame by the hand-back gyro, moves to the pose model's on each
    /// frame (`wrist_rotation`; 1: the model's alone).
    pub wrist_rotation_gain: f64,
}

/// `TrackerSettings::wrist_rotation_gain`'s default (BENCHMARKS.md, issue 24).
pub const WRIST_ROTATION_GAIN: f64 = 0.08;

/// How the tracker uses the hand detector (`docs/detector.md`, `docs/daemon.md`).
#[derive(Debug, Clone, PartialEq)]
pub struct DetectionSettings {
    /// A view shows a hand to acquire at this presence or above; None: the threshold the model
    /// was trained with (its metadata: at most 0.5% of no-hand views pass it), else 0.5.
    pub presence_threshold: Option<f32>,
    /// A view still shows the tracked hand at this presence or above (lower than the above: a
    /// track is already evidence, and a missed view would clear `HAND_PRESENT`).
    pub keep_threshold: f32,
    /// Both views at this presence or above whose keypoints triangulate (every keypoint's rays
    /// within `max_ray_gap_mm`) are a hand to acquire even below `presence_threshold`: two views
    /// that agree in 3D are evidence one view is not (Mercury's summed confidence). None: off.
    /// Effective only at or above `keep_threshold` (views below it are not kept).
    pub stereo_presence_threshold: Option<f32>,
    /// While tracking, the detector checks the track every this many frames (1: every frame);
    /// with no track it runs on every frame.
    pub check_every_frames: u32,
    /// A track whose keypoints project farther than this from the detector's (camera pixels,
    /// mean over keypoints and views) is on the wrong thing: dropped, re-acquired next frame.
    pub max_disagreement_px: f64,
    /// With both views seeing the hand: a track whose keypoints are farther than this from the
    /// triangulated ones (mean, mm) is at the wrong depth: dropped, re-acquired next frame.
    pub max_disagreement_mm: f64,
    /// ... on this many frames in a row (the triangulated depth is noisy).
    pub depth_after_frames: u32,
    /// A keypoint's two rays must pass within this to be triangulated, mm.
    pub max_ray_gap_mm: f64,
    /// The confidence falls with the pose model's own landmark sigma: to a half at this mean
    /// sigma, mm (`decisions::sigma_factor`; chosen on validation).
    pub confidence_sigma_mm: f32,
    /// With one view, the tracked wrist's depth moves this share of the way to the detector's
    /// one-view depth on every frame (`decisions::pull_depth`; 0: off; chosen on validation).
    pub one_view_depth_gain: f64,
    /// A pose to crop from whose keypoints project this far or more from this frame's detection
    /// (camera pixels, mean) is moved sideways onto it before cropping
    /// (`Tracker::recentre_on_detection`); 0: off.
    pub recentre_px: f64,
    /// ... and only while the tracked wrist moves at least this fast (mm/s, over its last two
    /// tracked frames; unknown counts as fast); 0: at any speed.
    pub recentre_min_speed_mm_s: f64,
}

/// `DetectionSettings::recentre_px`'s default (BENCHMARKS.md, issue 24).
pub const RECENTRE_PX: f64 = 10.0;

/// `DetectionSettings::recentre_min_speed_mm_s`'s default (BENCHMARKS.md, issue 24).
pub const RECENTRE_MIN_SPEED_MM_S: f64 = 300.0;

/// `DetectionSettings::one_view_depth_gain`'s default: a light pull, since the committed camera
/// models are trained with one view dropped and keep their own one-view depth (BENCHMARKS.md, issue 24, "the
/// committed models fine-tuned on the loop recipe"; 1.0 suited the models trained on two views only).
pub const ONE_VIEW_DEPTH_GAIN: f64 = 0.1;

impl Default for DetectionSettings {
    fn default() -> Self {
        DetectionSettings {
            presence_threshold: None,
            keep_threshold: 0.5,
            stereo_presence_threshold: None,
            check_every_frames: 1,
            max_disagreement_px: 40.0,
            max_disagreement_mm: 60.0,
            depth_after_frames: 3,
            max_ray_gap_mm: 40.0,
            confidence_sigma_mm: 10.0,
            one_view_depth_gain: ONE_VIEW_DEPTH_GAIN,
            recentre_px: RECENTRE_PX,
            recentre_min_speed_mm_s: RECENTRE_MIN_SPEED_MM_S,
        }
    }
}

impl Default for TrackerSettings {
    fn default() -> Self {
        TrackerSettings {
            mode: FusionMode::AviHt,
            presence_threshold: 0.5,
            lost_after_frames: 3,
            imu_offset_ns: 0,
            ekf: EkfSettings { process_var_per_s: 50.0, gravity_var: 0.003, initial_var: 0.25, wrist_tilt_share: 0.0 },
            ekf_vision_var: [0.004; STATE],
            acquisition: AcquisitionGrid::default(),
            single_view_wrist: false,
            state_rate_hz: 10.0,
            max_wrist_distance_mm: 900.0,
            min_wrist_distance_mm: 0.0,
            detection: DetectionSettings::default(),
            wrist_rotation_gain: WRIST_ROTATION_GAIN,
        }
    }
}

/// What the tracker is told about the hardware.
#[derive(Debug, Clone)]
pub struct TrackerCalibration {
    pub rig: CameraRig,
    pub glove: GloveCalibration,
    pub hand: HandModel,
    pub side: HandSide,
}

#[derive(Debug, thiserror::Error)]
pub enum TrackerError {
    #[error("fusion mode `{mode}` needs the {which} model, which is not configured or failed to load")]
    ModelNeeded { mode: &'static str, which: &'static str },
    #[error("the camera rig has {0} cameras; the tracker needs at least 1 and uses the first 2")]
    Cameras(usize),
    #[error(transparent)]
    HandModel(#[from] XrSkeletonError),
}

/// One frame to track: up to two views (missing cameras are None), its times, and the
/// headset's gravity direction in the rig and its rotation in the world at capture (None: no
/// head tracker, or it lost tracking; `features::HeadPoseTrack`).
#[derive(Clone, Copy)]
pub struct FrameInput<'a> {
    pub views: [Option<&'a CameraFrame>; VIEWS],
    pub capture_ns: u64,
    pub receive_ns: u64,
    pub gravity_in_rig: Option<DVec3>,
    pub world_from_rig: Option<DMat3>,
    /// The hand detector's output on these views, when the loop already ran it on this frame
    /// (`Tracker::detect`): decoded for this hand's side instead of running the detector again
    /// (one run per frame for both hands).
    pub detections: Option<FrameDetections<'a>>,
}

/// One run of the hand detector on a frame's views: its output grid ([view][channel][row]
/// [column], `docs/detector.md`) and which views it saw (an image it could not take is zeros).
#[derive(Clone, Copy)]
pub struct FrameDetections<'a> {
    pub grid: &'a [f32],
    pub views: [bool; VIEWS],
}

/// Why a frame produced no pose at all.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TrackError {
    #[error("no camera view and no glove data: nothing to track")]
    NothingToTrack,
    #[error("no model available for the sensors that work (mode {0})")]
    NoModel(&'static str),
    #[error(transparent)]
    Inference(#[from] InferenceErrorText),
}

/// An inference error as text (the ort error is not Clone).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct InferenceErrorText(pub String);

impl From<InferenceError> for TrackError {
    fn from(e: InferenceError) -> Self {
        TrackError::Inference(InferenceErrorText(e.to_string()))
    }
}

pub struct Tracker {
    calibration: TrackerCalibration,
    settings: TrackerSettings,
    models: Models,
    ekf: FingerEkf,
    last_ekf_time_ns: Option<u64>,
    inputs: ModelInputs,
    outputs: ModelOutputs,
    window: ImuWindow,
    crop: [u8; CROP_PIXELS],
    prior: Option<Prior>,
    loss: decisions::LossCounter,
    /// Last wrist pose from vision, held in IMU-only mode, and the capture time of its frame.
    held_wrist: DAffine3,
    held_wrist_capture_ns: u64,
    /// How fast the tracked wrist moved over its last two tracked frames, mm/s (infinite:
    /// unknown), for `detection.recentre_min_speed_mm_s`.
    wrist_speed_mm_s: f64,
    /// The hand model's kinematics for this side (landmarks and OpenXR joints of every pose).
    kinematics: PoseKinematics,
    candidates: Vec<Prior>,
    /// The hand detector, if loaded; then it, not the grid of priors, re-acquires the hand.
    detector: Option<DetectorModel>,
    /// Its threshold (settings, else the model's own).
    detector_threshold: f32,
    /// Its views of the tracked side on the last frame it ran, at or above the keep threshold
    /// (None: not seen in that view).
    found: [Option<ViewDetection>; VIEWS],
    /// The detector's keypoints in the wrist frame of the neutral hand.
    detector_model_points: [DVec3; avi_ht_core::detection::DETECTOR_KEYPOINTS.len()],
    frames_since_check: u32,
    /// The highest presence of the tracked side in any view on the detector's last run.
    best_presence: f32,
    /// Frames in a row the track's depth disagreed with the triangulated detection.
    depth_off: decisions::InARow,
    /// The wrist's rotation carried by the glove between frames (AVI-HT mode).
    wrist_rotation: WristRotationFilter,
    /// Statistics for the daemon's status log.
    pub acquisitions: u64,
    /// Frames the detector's output was read on, and tracks it found on the wrong thing.
    pub detections: u64,
    pub wrong_tracks: u64,
    /// Frames cropped around a pose moved onto the detection (`recentre_on_detection`).
    pub recentred: u64,
    /// Of `detections`, those taken from another hand's run on the frame (`FrameInput::detections`).
    pub shared_detections: u64,
    /// Camera frames on which the detector found no hand to acquire: no crop, no pose model.
    pub no_hand_frames: u64,
    pub inferences: u64,
    /// Frames whose model output had a NaN or infinity, or a value outside the contract's
    /// ranges (published as not tracked).
    pub non_finite_outputs: u64,
    pub out_of_range_outputs: u64,
    /// Where the last `track` call spent its time.
    pub last_stages: StageTimes,
}

/// Time spent in the stages of one `track` call, ns (sums over a re-acquisition's candidates).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StageTimes {
    pub imu_window_ns: u64,
    pub crop_ns: u64,
    pub inference_ns: u64,
    /// Downsampling and running the hand detector.
    pub detector_ns: u64,
}

fn affine_from_row_major(m: &[f32; 16]) -> DAffine3 {
    let c = |i: usize| m[i] as f64;
    let rotation =
        DMat3::from_cols(DVec3::new(c(0), c(4), c(8)), DVec3::new(c(1), c(5), c(9)), DVec3::new(c(2), c(6), c(10)));
    DAffine3 { matrix3: rotation, translation: DVec3::new(c(3), c(7), c(11)) }
}

/// Frames between the frame a recurrent state comes from and the frame it goes into, so that
/// the state steps at `state_rate_hz` with frames at `frame_rate_hz` (at least 1).
pub fn state_stride(frame_rate_hz: f64, state_rate_hz: f64) -> usize {
    let ratio = frame_rate_hz / state_rate_hz;
    if ratio.is_finite() { ratio.round().clamp(1.0, MAX_STATE_STRIDE as f64) as usize } else { 1 }
}

/// The most frames a recurrent state may span (one state kept per frame in between): 240, a
/// second at the rig's highest frame rate. Bounds the memory whatever the settings say.
pub const MAX_STATE_STRIDE: usize = 240;

impl Tracker {
    pub fn new(
        calibration: TrackerCalibration,
        models: Models,
        settings: TrackerSettings,
    ) -> Result<Self, TrackerError> {
        let mode = settings.mode;
        let kind = ModelKind::for_mode(mode);
        if !models.has(kind) {
            return Err(TrackerError::ModelNeeded { mode: mode.name(), which: kind.name() });
        }
        if calibration.rig.cameras.is_empty() {
            return Err(TrackerError::Cameras(0));
        }
        let ekf = FingerEkf::new(&calibration.hand, &calibration.glove, settings.ekf);
        let mut models = models;
        let stride = state_stride(calibration.rig.frame_rate_hz, settings.state_rate_hz);
        for m in models.iter_mut() {
            m.set_state_stride(stride);
        }
        let candidates = settings.acquisition.candidates(calibration.side, calibration.hand.neutral_pose());
        let detector_model_points =
            detection::keypoints_in_wrist(&calibration.hand, &calibration.hand.neutral_pose(), calibration.side);
        let kinematics = PoseKinematics::new(&calibration.hand, calibration.side)?;
        Ok(Tracker {
            kinematics,
            held_wrist_capture_ns: 0,
            wrist_speed_mm_s: f64::INFINITY,
            detector: None,
            detector_threshold: 0.5,
            found: [None; VIEWS],
            detector_model_points,
            frames_since_check: 0,
            best_presence: 0.0,
            depth_off: decisions::InARow::new(settings.detection.depth_after_frames),
            wrist_rotation: WristRotationFilter::default(),
            detections: 0,
            shared_detections: 0,
            wrong_tracks: 0,
            recentred: 0,
            no_hand_frames: 0,
            ekf,
            last_ekf_time_ns: None,
            inputs: ModelInputs::default(),
            outputs: ModelOutputs::default(),
            window: ImuWindow::default(),
            crop: [0; CROP_PIXELS],
            prior: None,
            loss: decisions::LossCounter::new(settings.lost_after_frames),
            held_wrist: DAffine3::IDENTITY,
            candidates,
            acquisitions: 0,
            inferences: 0,
            non_finite_outputs: 0,
            out_of_range_outputs: 0,
            last_stages: StageTimes::default(),
            calibration,
            settings,
            models,
        })
    }

    /// Re-acquire with `detector` (instead of the grid of priors) and check the track with it.
    pub fn with_detector(mut self, detector: DetectorModel) -> Self {
        self.detector_threshold =
            self.settings.detection.presence_threshold.or(detector.trained_threshold).unwrap_or(0.5);
        self.detector = Some(detector);
        self
    }

    pub fn has_detector(&self) -> bool {
        self.detector.is_some()
    }

    /// The presence threshold the detector runs with.
    pub fn detector_threshold(&self) -> f32 {
        self.detector_threshold
    }

    pub fn settings(&self) -> &TrackerSettings {
        &self.settings
    }

    /// Frames in a row whose track the triangulated detection put at another depth.
    fn depth_off_reset(&mut self) {
        self.depth_off = decisions::InARow::new(self.settings.detection.depth_after_frames);
    }

    /// The pose crops are made from, if tracking.
    pub fn prior(&self) -> Option<&Prior> {
        self.prior.as_ref()
    }

    /// Crop the next frame around `prior` (evaluation with crops from the ground truth).
    pub fn set_prior(&mut self, prior: Prior) {
        self.prior = Some(prior);
        self.loss.reset();
        self.depth_off_reset();
        self.wrist_rotation.reset();
    }

    /// Forget the tracked pose and every model's recurrent state (start, loss, a long gap).
    pub fn reset(&mut self) {
        self.prior = None;
        self.loss.reset();
        self.depth_off_reset();
        self.wrist_rotation.reset();
        for m in self.models.iter_mut() {
            m.reset_state();
        }
        self.ekf.reset();
        self.last_ekf_time_ns = None;
    }

    /// The mode that runs with these sensors, if any.
    fn choose_mode(&self, have_view: bool, glove_ok: bool) -> Option<FusionMode> {
        modes::choose_mode(self.settings.mode, |k| self.models.has(k), have_view, glove_ok)
    }

    /// Tracks one frame into `out` (every field written). `glove_connected`: the glove driver
    /// has a device (its data may still be too short for a window).
    pub fn track(
        &mut self,
        frame: &FrameInput,
        imu: &ImuFeatureBuilder,
        glove_connected: bool,
        out: &mut HandPose,
    ) -> Result<(), TrackError> {
        let _span = tracing::trace_span!("track").entered();
        self.last_stages = StageTimes::default();
        *out = HandPose::empty();
        out.capture_time_ns = frame.capture_ns;
        out.receive_time_ns = frame.receive_ns;
        out.hand_side = match self.calibration.side {
            HandSide::Left => 0,
            HandSide::Right => 1,
        };
        let window = {
            let _s = tracing::trace_span!("imu_window").entered();
            let t0 = monotonic_ns();
            let w = imu.window(frame.capture_ns, self.settings.imu_offset_ns, &mut self.window);
            self.last_stages.imu_window_ns = monotonic_ns() - t0;
            w
        };
        let glove_ok = glove_connected && window.is_ok() && self.window.sensor_valid[HAND_BACK] > 0.5;
        if !glove_ok {
            out.status |= status::GLOVE_MISSING;
        }
        if let (Ok(()), true) = (window, glove_ok) {
            out.imu_valid_mask =
                (0..NUM_SENSORS).filter(|&i| self.window.sensor_valid[i] > 0.5).fold(0, |m, i| m | 1 << i);
            if self.window.bridged > 0 {
                out.status |= status::IMU_GAP_BRIDGED;
            }
            if out.imu_valid_mask != (1 << NUM_SENSORS) - 1 {
                out.status |= status::IMU_SENSOR_MISSING;
            }
        }
        if matches!(window, Err(WindowError::NotEnoughHistory { .. })) && glove_connected {
            out.status |= status::CLOCK_SETTLING;
        }
        for (v, view) in frame.views.iter().enumerate() {
            if view.is_none() {
                out.status |= if v == 0 { status::LEFT_CAMERA_MISSING } else { status::RIGHT_CAMERA_MISSING };
            }
        }
        let have_view = frame.views.iter().any(Option::is_some);
        if !have_view && !glove_ok {
            return Err(TrackError::NothingToTrack);
        }
        let Some(mode) = self.choose_mode(have_view, glove_ok) else {
            return Err(TrackError::NoModel(self.settings.mode.name()));
        };
        out.fusion_mode = mode as u8;
        if mode != self.settings.mode {
            out.status |= status::DEGRADED;
        }
        self.fill_imu_inputs(glove_ok);
        self.inputs.gravity_in_rig = model_gravity(frame.gravity_in_rig, self.calibration.side);
        if frame.gravity_in_rig.is_none() && self.model_for(mode).is_some_and(ContractModel::takes_gravity) {
            out.status |= status::HEAD_GRAVITY_MISSING;
        }
        match mode {
            FusionMode::Imu => self.track_imu(out)?,
            _ => self.track_vision(mode, frame, imu, out)?,
        }
        Ok(())
    }

    fn fill_imu_inputs(&mut self, glove_ok: bool) {
        if glove_ok {
            for (dst, src) in self.inputs.imu_window.iter_mut().zip(self.window.features.iter().flatten().flatten()) {
                *dst = *src;
            }
            self.inputs.imu_valid = self.window.sensor_valid;
        } else {
            self.inputs.imu_window.fill(0.0);
            self.inputs.imu_valid.fill(0.0);
        }
    }

    /// Crops every view from `prior` into the inputs; returns the mask of views cropped.
    fn fill_crops(&mut self, frame: &FrameInput, prior: &Prior) -> u32 {
        let _s = tracing::trace_span!("crop").entered();
        let t0 = monotonic_ns();
        let used = self.crop_views(frame, prior);
        self.last_stages.crop_ns += monotonic_ns() - t0;
        used
    }

    fn crop_views(&mut self, frame: &FrameInput, prior: &Prior) -> u32 {
        let c = &self.calibration;
        let points = hand_points(&c.hand, &prior.angles, prior.rig_from_wrist, c.side);
        let mut used = 0;
        for v in 0..VIEWS {
            let dst = &mut self.inputs.crops[v * CROP_PIXELS..(v + 1) * CROP_PIXELS];
            let cropped = match (frame.views[v], c.rig.cameras.get(v)) {
                (Some(image), Some(camera)) if image.width == camera.width && image.height == camera.height => {
                    crop_view(camera, &image.pixels, &points, c.side, &mut self.crop)
                }
                _ => None,
            };
            match cropped {
                Some(view) => {
                    for (d, s) in dst.iter_mut().zip(&self.crop) {
                        *d = *s as f32 * (1.0 / 255.0);
                    }
                    self.inputs.crop_intrinsics[3 * v..3 * v + 3].copy_from_slice(&view.intrinsics);
                    self.inputs.rig_from_crop[16 * v..16 * v + 16].copy_from_slice(&view.rig_from_crop);
                    self.inputs.crop_valid[v] = 1.0;
                    used |= 1 << v;
                }
                None => {
                    // A missing view still gets a valid pinhole and pose (the model takes logs and
                    // ratios of them before crop_valid masks the view out; zeros would make NaN).
                    dst.fill(0.0);
                    self.inputs.crop_intrinsics[3 * v..3 * v + 3].copy_from_slice(&PLACEHOLDER_INTRINSICS);
                    let rig_from_camera = c.rig.cameras.get(v).map_or(DAffine3::IDENTITY, |cam| cam.rig_from_camera());
                    self.inputs.rig_from_crop[16 * v..16 * v + 16]
                        .copy_from_slice(&avi_ht_core::crop::affine_to_row_major(rig_from_camera));
                    self.inputs.crop_valid[v] = 0.0;
                }
            }
        }
        used
    }

    /// The model that runs in `mode`.
    fn model_for(&self, mode: FusionMode) -> Option<&ContractModel> {
        self.models.for_mode(mode)
    }

    fn run_model(&mut self, mode: FusionMode) -> Result<(), TrackError> {
        let _s = tracing::trace_span!("inference").entered();
        let model = self.models.for_mode_mut(mode).ok_or(TrackError::NoModel(mode.name()))?;
        self.inferences += 1;
        let t0 = monotonic_ns();
        let result = model.run(&self.inputs, &mut self.outputs);
        self.last_stages.inference_ns += monotonic_ns() - t0;
        result?;
        Ok(())
    }

    fn model_state_reset(&mut self, mode: FusionMode) {
        if let Some(m) = self.models.for_mode_mut(mode) {
            m.reset_state();
        }
    }

    /// Whether the model's output is within the contract's ranges (`docs/model-contract.md`,
    /// "Checks the tracker makes on every output"); counts and, the first time, logs one that is not.
    fn outputs_usable(&mut self) -> bool {
        let Err(fault) = self.outputs.check(&self.calibration.hand.joint_limits) else { return true };
        let count = match fault {
            OutputFault::NonFinite => &mut self.non_finite_outputs,
            _ => &mut self.out_of_range_outputs,
        };
        if *count == 0 {
            tracing::warn!("model output not used: {fault} (further ones are counted, not logged)");
        }
        *count += 1;
        false
    }

    /// The model's answer as a prior for the next crop.
    fn output_prior(&self) -> Prior {
        let mut angles = [0.0; NUM_DOFS];
        for (a, o) in angles.iter_mut().zip(&self.outputs.joint_angles) {
            *a = *o as f64;
        }
        self.calibration.hand.clamp_to_limits(&mut angles);
        Prior { rig_from_wrist: orthonormalised(affine_from_row_major(&self.outputs.rig_from_wrist)), angles }
    }

    /// Re-acquisition: the candidate whose crops the model is most sure about, refined.
    fn acquire(&mut self, mode: FusionMode, frame: &FrameInput) -> Result<u32, TrackError> {
        let _s = tracing::trace_span!("acquire").entered();
        self.acquisitions += 1;
        let mut best: Option<(f32, Prior)> = None;
        for k in 0..self.candidates.len() {
            let candidate = self.candidates[k];
            if self.fill_crops(frame, &candidate) == 0 {
                continue;
            }
            self.model_state_reset(mode);
            self.run_model(mode)?;
            let answer = self.output_prior();
            // An answer out of reach is no hand, however sure the model is (it always is, when
            // it has lost the hand: BENCHMARKS.md); it still beats no candidate at all.
            let score = decisions::candidate_score(self.outputs.hand_present, self.within_reach(&answer));
            if best.as_ref().is_none_or(|(s, _)| score > *s) {
                best = Some((score, answer));
            }
        }
        let Some((_, mut prior)) = best else {
            self.fill_crops(frame, &self.candidates[0].clone());
            self.run_model(mode)?;
            return Ok(0);
        };
        let mut used = 0;
        for _ in 0..self.settings.acquisition.refine_iterations.max(1) {
            used = self.fill_crops(frame, &prior);
            self.model_state_reset(mode);
            self.run_model(mode)?;
            prior = self.output_prior();
        }
        Ok(used)
    }

    /// Whether the next `track` reads the detector (no track, or the track's check is due); it
    /// may also read it when the track leaves every view. With two hands the loop runs the
    /// detector once before the hands when either is due (`detect`).
    pub fn detector_due(&self) -> bool {
        let next_check = self.frames_since_check.saturating_add(1);
        self.detector.is_some()
            && (self.prior.is_none() || next_check >= self.settings.detection.check_every_frames.max(1))
    }

    /// Runs the hand detector on the frame's views and returns its output, for every hand's
    /// tracker to decode (`FrameInput::detections`); `None` without a detector. Counts nothing:
    /// each tracker counts the detections it reads.
    pub fn detect(&mut self, frame: &FrameInput) -> Result<Option<FrameDetections<'_>>, TrackError> {
        let _s = tracing::trace_span!("detector").entered();
        let views = self.run_detector_model(frame)?;
        Ok(self.detector.as_ref().map(|d| FrameDetections { grid: d.last_output(), views }))
    }

    /// The detector model on the frame's views (an image it cannot take is zeros); returns which
    /// views it saw. No detector: no view.
    fn run_detector_model(&mut self, frame: &FrameInput) -> Result<[bool; VIEWS], TrackError> {
        let mut delivered = [false; VIEWS];
        let Some(detector) = self.detector.as_mut() else { return Ok(delivered) };
        for (v, delivered) in delivered.iter_mut().enumerate() {
            let input = detector.input_mut(v);
            *delivered = frame.views[v].is_some_and(|image| {
                downsample_for_detector(&image.pixels, image.width as usize, image.height as usize, input).is_ok()
            });
            if !*delivered {
                input.fill(0.0);
            }
        }
        detector.run()?;
        Ok(delivered)
    }

    /// Runs the hand detector on the frame's views (or takes its output from the frame, when
    /// the loop ran it for both hands) into `found` (the tracked side's views at or above the
    /// threshold) and `best_presence`.
    fn run_detector(&mut self, frame: &FrameInput) -> Result<(), TrackError> {
        let side = self.calibration.side;
        let threshold = self.settings.detection.keep_threshold.min(self.detector_threshold);
        if self.detector.is_none() {
            return Ok(());
        }
        let _s = tracing::trace_span!("detector").entered();
        let t0 = monotonic_ns();
        self.detections += 1;
        self.frames_since_check = 0;
        let views = match frame.detections {
            Some(shared) => {
                self.shared_detections += 1;
                shared.views
            }
            None => match self.run_detector_model(frame) {
                Ok(views) => views,
                Err(e) => {
                    self.last_stages.detector_ns += monotonic_ns() - t0;
                    return Err(e);
                }
            },
        };
        // The detector is there (checked above); its output is this frame's when not shared.
        let grid = match frame.detections {
            Some(shared) => shared.grid,
            None => self.detector.as_ref().map_or(&[][..], |d| d.last_output()),
        };
        let detections = FrameDetections { grid, views };
        self.best_presence = 0.0;
        for v in 0..VIEWS {
            self.found[v] = None;
            if !detections.views[v] {
                continue;
            }
            let d = detection::decode_view(detections.grid, v, side);
            // A NaN presence is no hand (it fails every comparison).
            if d.presence > self.best_presence {
                self.best_presence = d.presence;
            }
            if d.presence >= threshold && d.keypoints_px.iter().all(|p| p.is_finite()) {
                self.found[v] = Some(d);
            }
        }
        self.last_stages.detector_ns += monotonic_ns() - t0;
        Ok(())
    }

    /// Re-acquisition from the detector: a prior from its keypoints, cropped, run, and cropped
    /// again round the model's answer (two inferences). None: no usable detection.
    fn acquire_from_detections(&mut self, mode: FusionMode, frame: &FrameInput) -> Result<Option<u32>, TrackError> {
        let _s = tracing::trace_span!("acquire").entered();
        let neutral = self.calibration.hand.neutral_pose();
        let max_gap = self.settings.detection.max_ray_gap_mm;
        let sure = detection::views_to_acquire(
            &self.calibration.rig,
            &self.found,
            self.detector_threshold,
            self.settings.detection.stereo_presence_threshold,
            max_gap,
        );
        let Some(mut prior) = detection::prior_from_detections(
            &self.calibration.rig,
            &sure,
            &self.detector_model_points,
            neutral,
            max_gap,
        ) else {
            return Ok(None);
        };
        if !self.within_reach(&prior) {
            return Ok(None);
        }
        self.acquisitions += 1;
        let mut used = 0;
        for _ in 0..2 {
            used = self.fill_crops(frame, &prior);
            if used == 0 {
                return Ok(None);
            }
            self.model_state_reset(mode);
            self.run_model(mode)?;
            prior = self.output_prior();
        }
        Ok(Some(used))
    }

    /// A frame on which the detector finds no hand to acquire: no pose model runs; the last
    /// wrist is written with `HAND_PRESENT` off, so a subscriber hides it.
    fn publish_no_hand(&mut self, mode: FusionMode, out: &mut HandPose) {
        self.no_hand_frames += 1;
        self.outputs = ModelOutputs::default();
        let held = Prior { rig_from_wrist: self.held_wrist, angles: self.calibration.hand.neutral_pose() };
        self.write_pose(&held, mode, out);
        // Nothing published is the hand (the detector's presence is not the pose's).
        out.hand_present = 0.0;
        out.cameras_used_mask = 0;
    }

    fn track_vision(
        &mut self,
        mode: FusionMode,
        frame: &FrameInput,
        imu: &ImuFeatureBuilder,
        out: &mut HandPose,
    ) -> Result<(), TrackError> {
        let has_detector = self.detector.is_some();
        self.frames_since_check = self.frames_since_check.saturating_add(1);
        let check_due = self.frames_since_check >= self.settings.detection.check_every_frames.max(1);
        let mut detected = false;
        if has_detector && (self.prior.is_none() || check_due) {
            self.run_detector(frame)?;
            detected = true;
        }
        let used = match self.prior {
            Some(mut planned) => {
                if detected {
                    self.recentre_on_detection(&mut planned);
                }
                self.fill_crops(frame, &planned)
            }
            None => 0,
        };
        let used = if used == 0 {
            // No pose to crop from, or it left every view: search.
            out.status |= status::REACQUIRING;
            if has_detector {
                if !detected {
                    self.run_detector(frame)?;
                    detected = true;
                }
                self.wrist_rotation.reset();
                match self.acquire_from_detections(mode, frame)? {
                    Some(used) => used,
                    None => {
                        self.prior = None;
                        self.publish_no_hand(mode, out);
                        return Ok(());
                    }
                }
            } else {
                self.wrist_rotation.reset();
                self.acquire(mode, frame)?
            }
        } else {
            self.run_model(mode)?;
            used
        };
        out.cameras_used_mask = used;
        if !self.outputs_usable() {
            self.reset();
            let held = Prior { rig_from_wrist: self.held_wrist, angles: self.calibration.hand.neutral_pose() };
            self.outputs = ModelOutputs::default();
            self.write_pose(&held, mode, out);
            return Ok(());
        }
        // Tracking holds only while the prior still puts the hand in every camera that delivered;
        // a view lost to a stale prior means search again (a one-view wrist is not reliable).
        let available = frame.views.iter().enumerate().filter(|(_, v)| v.is_some()).fold(0, |m, (i, _)| m | 1 << i);
        let mut pose = self.output_prior();
        if mode == FusionMode::AviHt && self.inputs.imu_valid[HAND_BACK] > 0.5 {
            pose.rig_from_wrist.matrix3 = self.filter_wrist_rotation(frame, imu, &pose);
        }
        if detected {
            self.pull_one_view_depth(used, &mut pose);
        }
        let mut present = decisions::track_holds(
            used,
            available,
            self.outputs.hand_present,
            self.settings.presence_threshold,
            self.within_reach(&pose),
        );
        // The detector's word on this frame: no hand in any view, or a hand elsewhere than the
        // track, is no track (docs/detector.md, "How the tracker uses it").
        let mut confidence = self.outputs.hand_present;
        if detected {
            let d = &self.settings.detection;
            let keypoints = self.detector_model_points.map(|p| pose.rig_from_wrist.transform_point3(p));
            let px = detection::disagreement_px(&self.calibration.rig, &self.found, &keypoints);
            // Both views: the depth too (a track can slide along the viewing rays and still
            // project onto the detection).
            let mm = detection::triangulate(&self.calibration.rig, &self.found, d.max_ray_gap_mm)
                .map(|seen| detection::mean_distance(&seen, &keypoints));
            // The triangulated depth is noisy (tens of mm per frame): a depth disagreement counts
            // only after `depth_after_frames` frames in a row; the images' disagreement at once.
            let depth_off = self.depth_off.count(mm.is_some_and(|e| e > d.max_disagreement_mm));
            // The confidence from the images' disagreement alone: the per-frame depth noise spread
            // tracked frames' confidence over lost ones' (validation AUC 0.811 against 0.875).
            let ratio = decisions::disagreement_ratio(px, None, d.max_disagreement_px, d.max_disagreement_mm);
            let verdict_ratio = decisions::disagreement_ratio(
                px,
                mm.filter(|_| depth_off),
                d.max_disagreement_px,
                d.max_disagreement_mm,
            );
            let verdict = decisions::detector_verdict(self.found.iter().any(Option::is_some), verdict_ratio);
            let sigma = self.outputs.landmark_sigma.iter().sum::<f32>() / self.outputs.landmark_sigma.len() as f32;
            confidence = decisions::confidence(self.outputs.hand_present, self.best_presence, ratio)
                * decisions::sigma_factor(sigma, d.confidence_sigma_mm);
            match verdict {
                decisions::DetectorVerdict::Agrees => {}
                decisions::DetectorVerdict::NoHand => present = false,
                decisions::DetectorVerdict::Elsewhere => {
                    // On the wrong thing: drop it now, so the next frame re-acquires from the detector.
                    self.wrong_tracks += 1;
                    present = false;
                    self.reset();
                }
            }
        }
        if !present {
            // Not a track: the confidence says so, whatever the presences were.
            confidence *= 0.5;
        }
        if mode == FusionMode::Ekf {
            pose.angles = self.ekf_step(frame.capture_ns, &pose.angles);
            pose.rig_from_wrist.matrix3 = self.ekf_wrist(pose.rig_from_wrist.matrix3);
        }
        if present {
            self.prior = Some(pose);
            self.loss.hand_seen();
            let dt_ns = frame.capture_ns.saturating_sub(self.held_wrist_capture_ns);
            self.wrist_speed_mm_s =
                decisions::wrist_speed_mm_s(self.held_wrist.translation, pose.rig_from_wrist.translation, dt_ns);
            self.held_wrist = pose.rig_from_wrist;
            self.held_wrist_capture_ns = frame.capture_ns;
            out.status |= status::HAND_PRESENT | status::FINGERS_VALID;
            // One view gives the wrist's depth only from the crop's scale, which the current
            // models were not trained for (docs/daemon.md): do not call it valid unless told to.
            if used == 0b11 || self.settings.single_view_wrist {
                out.status |= status::WRIST_VALID;
            }
        } else if self.loss.hand_missed() {
            self.reset();
        }
        self.write_pose(&pose, mode, out);
        out.hand_present = confidence;
        Ok(())
    }

    /// The model's wrist rotation for this frame through the glove's complementary filter.
    fn filter_wrist_rotation(&mut self, frame: &FrameInput, imu: &ImuFeatureBuilder, pose: &Prior) -> DMat3 {
        let c = &self.calibration;
        // The hand-back sensor's axes in the wrist frame (its skinning frame may follow the
        // wrist DoFs, so from this frame's angles).
        let frames = c.hand.skinning_frames(&pose.angles, DAffine3::IDENTITY, c.side);
        let wrist_from_back = c.glove.world_from_sensors(&frames, c.hand.hand_scale, c.side)[HAND_BACK].matrix3;
        let time_ns = frame.capture_ns.saturating_add_signed(self.settings.imu_offset_ns);
        let since = self.wrist_rotation.carried_since_ns().unwrap_or(time_ns);
        self.wrist_rotation.update(
            pose.rig_from_wrist.matrix3,
            time_ns,
            frame.world_from_rig,
            imu.samples_between(since, time_ns),
            wrist_from_back,
            self.settings.wrist_rotation_gain,
        )
    }

    /// With this frame's detection `detection.recentre_px` or more off the pose to crop from,
    /// that pose's wrist moved sideways onto the detection (`detection::recentred_wrist`): a
    /// hand that moved on is cropped where it is now, not where the last answer left it.
    fn recentre_on_detection(&mut self, planned: &mut Prior) {
        let d = &self.settings.detection;
        // A still track needs no recentring, and a detector biased on a grip (a pen, a phone)
        // would move a right one: only a moving track is recentred.
        if d.recentre_px <= 0.0 || self.wrist_speed_mm_s < d.recentre_min_speed_mm_s {
            return;
        }
        let keypoints = self.detector_model_points.map(|p| planned.rig_from_wrist.transform_point3(p));
        let off = detection::disagreement_px(&self.calibration.rig, &self.found, &keypoints);
        if !off.is_some_and(|px| px >= d.recentre_px) {
            return;
        }
        if let Some(wrist) = detection::recentred_wrist(
            &self.calibration.rig,
            &self.found,
            planned.rig_from_wrist.translation,
            d.max_ray_gap_mm,
        ) {
            planned.rig_from_wrist.translation = wrist;
            self.recentred += 1;
        }
    }

    /// With one view used and the detector seeing the hand in it, the wrist's depth is pulled
    /// toward the detector's one-view depth (the pose models were trained on two views; their
    /// one-view depth drifts: docs/detector.md).
    fn pull_one_view_depth(&self, used: u32, pose: &mut Prior) {
        let gain = self.settings.detection.one_view_depth_gain;
        if gain <= 0.0 || used.count_ones() != 1 {
            return;
        }
        let view = used.trailing_zeros() as usize;
        let (Some(found), Some(camera)) =
            (self.found.get(view).copied().flatten(), self.calibration.rig.cameras.get(view))
        else {
            return;
        };
        let rotation = pose.rig_from_wrist.matrix3;
        if let Some(detected) =
            detection::wrist_from_one_view(&self.calibration.rig, view, &found, rotation, &self.detector_model_points)
        {
            let origin = camera.rig_from_camera().translation;
            pose.rig_from_wrist.translation =
                decisions::pull_depth(origin, pose.rig_from_wrist.translation, detected, gain);
        }
    }

    /// Whether the pose's wrist is where a hand of the headset's wearer can be (between the
    /// settings' nearest and farthest distance from the rig).
    fn within_reach(&self, pose: &Prior) -> bool {
        let reach = decisions::Reach {
            min_mm: self.settings.min_wrist_distance_mm,
            max_mm: self.settings.max_wrist_distance_mm,
        };
        reach.contains(&pose.rig_from_wrist)
    }

    fn ekf_step(&mut self, capture_ns: u64, vision: &[f64; NUM_DOFS]) -> [f64; NUM_DOFS] {
        if self.last_ekf_time_ns.is_some_and(|t| capture_ns < t || capture_ns - t > 1_000_000_000) {
            self.ekf.reset(); // a gap: the old state says nothing about now
        }
        self.last_ekf_time_ns = Some(capture_ns);
        let valid: [bool; NUM_SENSORS] = std::array::from_fn(|i| self.window.sensor_valid[i] > 0.5);
        self.ekf.step(&EkfFrame {
            time_s: capture_ns as f64 * 1e-9,
            vision_angles: vision,
            vision_var: &self.settings.ekf_vision_var,
            imu_window: &self.window.features,
            imu_valid: &valid,
        })
    }

    /// The EKF mode's wrist rotation: vision's, its tilt turned towards the glove's when the
    /// headset's gravity is known (`EkfSettings::wrist_tilt_share`).
    fn ekf_wrist(&self, rig_from_wrist: DMat3) -> DMat3 {
        use crate::fusion::tilt::canonical;
        let side = self.calibration.side;
        let valid: [bool; NUM_SENSORS] = std::array::from_fn(|i| self.window.sensor_valid[i] > 0.5);
        let gravity = DVec3::from_array(self.inputs.gravity_in_rig.map(f64::from));
        let canon_from_wrist = canonical(rig_from_wrist, side);
        canonical(self.ekf.wrist_rotation(canon_from_wrist, gravity, &self.window.features, &valid), side)
    }

    fn track_imu(&mut self, out: &mut HandPose) -> Result<(), TrackError> {
        // The IMU-only model ignores the crops; zero them so nothing stale reaches it.
        self.inputs.crops.fill(0.0);
        self.inputs.crop_valid.fill(0.0);
        self.run_model(FusionMode::Imu)?;
        if !self.outputs_usable() {
            self.outputs = ModelOutputs::default();
            let held = Prior { rig_from_wrist: self.held_wrist, angles: self.calibration.hand.neutral_pose() };
            self.write_pose(&held, FusionMode::Imu, out);
            return Ok(());
        }
        let mut pose = self.output_prior();
        pose.rig_from_wrist = self.held_wrist;
        if let Some(prior) = self.prior.as_mut() {
            prior.angles = pose.angles;
        }
        out.status |= status::FINGERS_VALID;
        self.write_pose(&pose, FusionMode::Imu, out);
        out.hand_present = 0.0;
        Ok(())
    }

    fn write_pose(&self, pose: &Prior, mode: FusionMode, out: &mut HandPose) {
        self.write_kinematics(&pose.angles, pose.rig_from_wrist, out);
        out.pose_source = PoseSource::CameraFrame as u8;
        out.vision_capture_time_ns = self.held_wrist_capture_ns;
        out.landmark_sigma_mm = self.outputs.landmark_sigma;
        out.imu_importance = if mode == FusionMode::AviHt { self.outputs.imu_attention } else { [0.0; NUM_SENSORS] };
        out.hand_present = self.outputs.hand_present;
    }

    /// The calibration the tracker was built with (the glove-rate poses use its hand and glove).
    pub fn calibration(&self) -> &TrackerCalibration {
        &self.calibration
    }

    /// Writes a hand's wrist, angles, landmarks and OpenXR joints (the hand model's forward
    /// kinematics) into `out`; the other fields are left as they are.
    pub fn write_kinematics(&self, angles: &[f64; NUM_DOFS], rig_from_wrist: DAffine3, out: &mut HandPose) {
        self.kinematics.write(angles, rig_from_wrist, out);
    }

    /// The hand model's kinematics the poses are written with.
    pub fn kinematics(&self) -> &PoseKinematics {
        &self.kinematics
    }
}

/// The nearest rotation (the model's 4x4 is orthonormal only to float precision).
fn orthonormalised(a: DAffine3) -> DAffine3 {
    let q = DQuat::from_mat3(&a.matrix3).normalize();
    DAffine3 { matrix3: DMat3::from_quat(q), translation: a.translation }
}
