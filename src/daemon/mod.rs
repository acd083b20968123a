//! `avi-htd`: wiring of sources, rings, the fusion thread and the publisher (`docs/daemon.md`).
//!
//! Threads: one per source (the replay, or the glove and each camera), each pushing into its own
//! pre-allocated ring; the fusion thread (the caller's) drains them, tracks and publishes.

pub mod config;
pub mod fusion;
pub mod glove_poses;
pub mod live;
pub mod preview;
pub mod publish;
pub mod same_hand;
pub mod systemd;
pub mod timings;

use avi_ht_core::json::JsonFile;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use avi_ht_client::Hand;

pub use config::{Config, ConfigError, ReplayPace, SourceKind};
use fusion::{BeforeTrack, FusionLoop, FusionSettings, FusionStats};
use publish::PosePublisher;

use crate::frame::CameraFrame;
use crate::fusion::ekf::{EkfSettings, STATE};
use crate::inference::detector::DetectorModel;
use crate::inference::{ContractModel, InferenceError, InferenceSettings, load_runtime};
use crate::sources::replay::{Pace, ReplayFaults, ReplayStats, TruthPose, recorded_calibration, replay};
use crate::sources::{CameraIngest, GloveIngest};
use crate::tracker::{DetectionSettings, ModelKind, Models, Tracker, TrackerCalibration, TrackerSettings};
use avi_ht_core::camera::CameraRig;
use avi_ht_core::clock::{Clock, HostClock};
use avi_ht_core::contract::VIEWS;
use avi_ht_core::features::ReceivedHeadPose;
use avi_ht_core::features::{ImuFeatureBuilder, ImuSample};
use avi_ht_core::glove::GloveCalibration;
use avi_ht_core::hand::{HandModel, HandSide};
use avi_ht_core::recording::{Recording, topics};
use avi_ht_core::ring::{Consumer, Producer, ring};

/// IMU samples in flight (2.5 s at 200 Hz): the glove never waits on the fusion thread.
const IMU_RING: usize = 512;
/// Head-tracker poses in flight (320 ms at 200 Hz).
const HEAD_POSE_RING: usize = 64;

#[derive(Debug, thiserror::Error)]
pub enum DaemonError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error(transparent)]
    Recording(#[from] avi_ht_core::recording::RecordingError),
    #[error("calibration: {0}")]
    Calibration(String),
    #[error(transparent)]
    Inference(#[from] InferenceError),
    #[error(transparent)]
    Tracker(#[from] crate::tracker::TrackerError),
    #[error(transparent)]
    Publish(#[from] avi_ht_client::ServiceError),
    #[error("source: {0}")]
    Source(String),
    #[error(transparent)]
    Record(#[from] crate::record::RecordError),
    #[error(transparent)]
    ReplayFaults(#[from] crate::sources::replay::ReplayFaultError),
    #[error("the {which} model does not load (a start would run without its mode): {source}")]
    CheckModel { which: &'static str, source: InferenceError },
    /// The recording ended in an error after the replay began (cut off, a corrupt chunk): what
    /// came before was tracked and published, and `report` counts it.
    #[error("the replay stopped early: {source}")]
    ReplayCut { source: avi_ht_core::recording::RecordingError, report: Box<RunReport> },
}

/// What a run did (printed at exit, written by `--report`).
#[derive(Debug, Clone, serde::Serialize)]
pub struct RunReport {
    pub service: String,
    pub mode: String,
    pub fusion: FusionStats,
    pub replay: Option<ReplayReport>,
    pub glove_connects: u64,
    pub glove_malformed_reports: u64,
    pub glove_missing_samples: u64,
    pub glove_dropped_samples: u64,
    /// The rate the glove claims, the one its samples showed (0: not yet measured), and the
    /// connections on which they disagreed by more than 25%.
    pub glove_claimed_rate_hz: u64,
    pub glove_measured_rate_hz: f64,
    pub glove_rate_mismatches: u64,
    pub camera_frames: Vec<u64>,
    pub camera_dropped_frames: Vec<u64>,
    pub camera_malformed_frames: Vec<u64>,
    /// Camera previews sent (`publish.camera_preview_hz`) and those that could not be.
    pub camera_previews: u64,
    pub camera_preview_errors: u64,
    /// Per-stage latencies of the fusion thread (microseconds).
    pub timings: timings::StageSummaries,
    /// What `--record` wrote (None: not recording).
    pub record: Option<crate::record::RecordSummary>,
    /// With `hand = "both"`: the second hand's service, counts and glove (the fields above are
    /// the first hand's, the left one; the frame counts are the same in both).
    pub other_hand: Option<HandRunReport>,
}

/// One hand's part of a run report.
#[derive(Debug, Clone, serde::Serialize)]
pub struct HandRunReport {
    pub service: String,
    pub fusion: FusionStats,
    pub glove_connects: u64,
    pub glove_malformed_reports: u64,
    pub glove_missing_samples: u64,
    pub glove_dropped_samples: u64,
    pub glove_claimed_rate_hz: u64,
    pub glove_measured_rate_hz: f64,
    pub glove_rate_mismatches: u64,
}

impl HandRunReport {
    fn of(lane: &fusion::HandLane, glove: &GloveIngest) -> Self {
        use std::sync::atomic::Ordering::Relaxed;
        let (malformed, missing) = glove.parser_counts();
        HandRunReport {
            service: lane.publisher().service_name().to_string(),
            fusion: lane.stats().clone(),
            glove_connects: glove.status.connects.load(Relaxed),
            glove_malformed_reports: malformed,
            glove_missing_samples: missing,
            glove_dropped_samples: glove.status.dropped_samples.load(Relaxed),
            glove_claimed_rate_hz: glove.status.claimed_rate_hz.load(Relaxed),
            glove_measured_rate_hz: glove.status.measured_rate_mhz.load(Relaxed) as f64 / 1000.0,
            glove_rate_mismatches: glove.status.rate_mismatches.load(Relaxed),
        }
    }
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct ReplayReport {
    pub glove_reports: u64,
    pub camera_frames: u64,
    pub withheld_reports: u64,
    pub withheld_frames: u64,
    /// Head-tracker poses replayed (0 for a recording without `/headset/pose`), and those that
    /// did not decode or found the ring full.
    pub head_poses: u64,
    pub malformed_head_poses: u64,
    pub dropped_head_poses: u64,
    pub duration_s: f64,
    /// Replay clock minus recorded host time (last pass): a pose's `capture_time_ns` minus this
    /// is the recorded exposure time of its frame (how `avi-ht eval` finds the ground truth).
    pub shift_ns: i64,
    /// Messages whose log time jumped by more than a second either way (replayed without the gap).
    pub time_jumps: u64,
    /// Why the replay stopped before the recording's end (a cut-off file, a corrupt chunk), if it did.
    pub error: Option<String>,
}

impl From<&ReplayStats> for ReplayReport {
    fn from(s: &ReplayStats) -> Self {
        ReplayReport {
            glove_reports: s.glove_reports,
            camera_frames: s.camera_frames,
            withheld_reports: s.withheld_reports,
            withheld_frames: s.withheld_frames,
            head_poses: s.head_poses,
            malformed_head_poses: s.malformed_head_poses,
            dropped_head_poses: s.dropped_head_poses,
            duration_s: s.duration_s,
            shift_ns: s.shift_ns,
            time_jumps: s.time_jumps,
            error: None,
        }
    }
}

/// The side a glove of `hand` says in its device information.
#[cfg(feature = "devices")]
pub(crate) fn glove_side_of(hand: Hand) -> avi_ht_drivers::glove::GloveSide {
    match hand {
        Hand::Right => avi_ht_drivers::glove::GloveSide::Right,
        Hand::Left => avi_ht_drivers::glove::GloveSide::Left,
    }
}

pub(crate) fn side_of(hand: Hand) -> HandSide {
    match hand {
        Hand::Right => HandSide::Right,
        Hand::Left => HandSide::Left,
    }
}

/// The calibration: files named in the config win; a replay falls back to its recording's.
fn load_calibration(config: &Config, recording: Option<&Recording>) -> Result<TrackerCalibration, DaemonError> {
    let recorded = match recording {
        Some(r) => recorded_calibration(r)?,
        None => None,
    };
    let c = &config.calibration;
    let cal = |e: &dyn std::fmt::Display| DaemonError::Calibration(e.to_string());
    let missing = |what: &str| {
        DaemonError::Calibration(format!(
            "no {what}: set calibration.{what} in the config (a replay takes it from its recording)"
        ))
    };
    let rig = match (&c.camera_rig, &recorded) {
        (Some(p), _) => CameraRig::load(&config.resolve(p)).map_err(|e| cal(&e))?,
        (None, Some(r)) => r.camera_rig.clone(),
        (None, None) => return Err(missing("camera_rig")),
    };
    let glove = match (&c.glove, &recorded) {
        (Some(p), _) => GloveCalibration::load(&config.resolve(p)).map_err(|e| cal(&e))?,
        (None, Some(r)) => r.glove.clone(),
        (None, None) => return Err(missing("glove")),
    };
    let hand = match (&c.hand_model, &recorded) {
        (Some(p), _) => HandModel::load(&config.resolve(p)).map_err(|e| cal(&e))?,
        (None, Some(r)) => r.hand_model.clone(),
        (None, None) => return Err(missing("hand_model")),
    };
    // A replay tracks hands its recording has: a two-hand recording has both.
    if let Some(r) = &recorded {
        let recorded: Vec<HandSide> = std::iter::once(r.hand_side).chain(r.other_hand_side).collect();
        if let Some(&missing) = config.hands().iter().find(|&&h| !recorded.contains(&side_of(h))) {
            let has = recorded.iter().map(|s| s.name()).collect::<Vec<_>>().join(" and ");
            return Err(DaemonError::Calibration(format!(
                "the recording is of the {has} hand but the config says hand = {:?} (it has no {} hand)",
                config.hand.name(),
                missing.name()
            )));
        }
    }
    // The first configured hand's; each hand's tracker takes its own side (`Pipeline::build`).
    Ok(TrackerCalibration { rig, glove, hand, side: side_of(config.hands()[0]) })
}

/// The camera rig the daemon tracks with under `config`: the config's file, or a replay's
/// recorded one (what `avi-ht viewer` names and places the cameras by).
pub fn configured_rig(config: &Config) -> Result<CameraRig, DaemonError> {
    let recording = match (config.source.kind, &config.source.recording, &config.calibration.camera_rig) {
        (SourceKind::Replay, Some(p), None) => Some(Recording::open(&config.resolve(p))?),
        _ => None,
    };
    Ok(load_calibration(config, recording.as_ref())?.rig)
}

/// The calibration for live devices: the files named in the config.
#[cfg(feature = "devices")]
pub(crate) fn load_device_calibration(config: &Config) -> Result<TrackerCalibration, DaemonError> {
    load_calibration(config, None)
}

/// What a model that does not load means: at start, a fall-back that does not load is logged and
/// that fall-back is off; `--check` refuses it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Unloadable {
    Warn,
    Refuse,
}

/// Loads the models the configured mode and its fall-backs use. The configured mode's model
/// must load; a fall-back that fails is handled as `unloadable` says.
fn load_models(config: &Config, unloadable: Unloadable) -> Result<Models, DaemonError> {
    let i = &config.inference;
    let env = load_runtime(i.onnxruntime.as_ref().map(|p| config.resolve(p)).as_deref())?;
    let settings = InferenceSettings { intra_threads: i.intra_threads, spinning: i.spinning };
    let required = ModelKind::for_mode(config.fusion_mode());
    let load = |kind: ModelKind, path: &Option<PathBuf>| -> Result<Option<ContractModel>, DaemonError> {
        let Some(path) = path else { return Ok(None) };
        let path = config.resolve(path);
        let which = kind.name();
        match ContractModel::load(&env, &path, settings) {
            Ok(m) => {
                tracing::info!("{which} model {}", path.display());
                Ok(Some(m))
            }
            Err(e) if kind == required => Err(e.into()),
            Err(source) if unloadable == Unloadable::Refuse => Err(DaemonError::CheckModel { which, source }),
            Err(e) => {
                tracing::warn!("{which} model unavailable, its fall-back mode is off: {e}");
                Ok(None)
            }
        }
    };
    Ok(Models {
        fused: load(ModelKind::Fused, &i.fused_model)?,
        vision: load(ModelKind::Vision, &i.vision_model)?,
        imu: load(ModelKind::Imu, &i.imu_model)?,
    })
}

/// The hand detector the config names; one that does not load means re-acquiring from a grid of
/// priors (at start) or an error (`--check`).
fn load_detector(config: &Config, unloadable: Unloadable) -> Result<Option<DetectorModel>, DaemonError> {
    let i = &config.inference;
    let Some(path) = &i.detector_model else { return Ok(None) };
    let env = load_runtime(i.onnxruntime.as_ref().map(|p| config.resolve(p)).as_deref())?;
    let settings = InferenceSettings { intra_threads: i.intra_threads, spinning: i.spinning };
    let path = config.resolve(path);
    match DetectorModel::load(&env, &path, settings) {
        Ok(m) => {
            tracing::info!("hand detector {}", path.display());
            Ok(Some(m))
        }
        Err(source) if unloadable == Unloadable::Refuse => Err(DaemonError::CheckModel { which: "detector", source }),
        Err(e) => {
            tracing::warn!("hand detector unavailable, re-acquiring from a grid of priors instead: {e}");
            Ok(None)
        }
    }
}

fn tracker_settings(config: &Config) -> TrackerSettings {
    let e = &config.ekf;
    let vision_var: [f64; STATE] =
        std::array::from_fn(|k| if e.vision_var.len() == STATE { e.vision_var[k] } else { e.vision_var[0] });
    TrackerSettings {
        mode: config.fusion_mode(),
        presence_threshold: config.tracking.presence_threshold,
        lost_after_frames: config.tracking.lost_after_frames,
        imu_offset_ns: config.timing.imu_offset_us * 1000,
        ekf: EkfSettings {
            process_var_per_s: e.process_var_per_s,
            gravity_var: e.gravity_var,
            initial_var: 0.25,
            wrist_tilt_share: e.wrist_tilt_share,
        },
        ekf_vision_var: vision_var,
        single_view_wrist: config.tracking.single_view_wrist,
        state_rate_hz: config.inference.state_rate_hz,
        max_wrist_distance_mm: config.tracking.max_wrist_distance_mm,
        min_wrist_distance_mm: config.tracking.min_wrist_distance_mm,
        wrist_rotation_gain: config.tracking.wrist_rotation_gain,
        detection: DetectionSettings {
            presence_threshold: (config.detector.presence_threshold > 0.0)
                .then_some(config.detector.presence_threshold),
            keep_threshold: config.detector.keep_threshold,
            stereo_presence_threshold: (config.detector.stereo_presence_threshold > 0.0)
                .then_some(config.detector.stereo_presence_threshold),
            check_every_frames: config.detector.check_every_frames,
            max_disagreement_px: config.detector.max_disagreement_px,
            max_disagreement_mm: config.detector.max_disagreement_mm,
            depth_after_frames: config.detector.depth_after_frames,
            confidence_sigma_mm: config.detector.confidence_sigma_mm,
            one_view_depth_gain: config.detector.one_view_depth_gain,
            recentre_px: config.detector.recentre_px,
            recentre_min_speed_mm_s: config.detector.recentre_min_speed_mm_s,
            max_ray_gap_mm: config.detector.max_ray_gap_mm,
        },
        ..TrackerSettings::default()
    }
}

/// What `avi-htd --check` found: everything a start needs is there.
#[derive(Debug, Clone)]
pub struct CheckReport {
    /// Resident memory with the runtime and every model loaded, MiB (measured).
    pub loaded_mib: f64,
    /// The frame and IMU rings a start allocates, MiB (computed from the config and the rig).
    pub rings_mib: f64,
    /// What was checked, for the message.
    pub checked: Vec<String>,
}

/// Checks what a start needs, stricter than a start: the calibration (a replay's recording
/// opened and its embedded calibration validated), every model the config names (a fall-back
/// that does not load is an error here, a warning at start), the devices' nodes and their
/// permissions. Publishes nothing (a running daemon is not disturbed).
pub fn check(config: &Config) -> Result<CheckReport, DaemonError> {
    let mut checked = Vec::new();
    let calibration = match config.source.kind {
        SourceKind::Replay => {
            let path = config.source.recording.as_ref().map(|p| config.resolve(p)).unwrap_or_default();
            let recording = Recording::open(&path)?;
            checked.push(format!("recording {}", path.display()));
            load_calibration(config, Some(&recording))?
        }
        SourceKind::Devices => {
            let calibration = load_calibration(config, None)?;
            check_devices(config, &calibration, &mut checked)?;
            if let Some(path) = &config.record.path {
                let path = config.resolve(path);
                crate::record::check_path(&path)?;
                checked.push(format!("recording folder of {}", path.display()));
            }
            calibration
        }
    };
    // The tracker's own check of the hand model: every OpenXR joint has a frame (docs/openxr.md).
    avi_ht_core::hand::XrSkeleton::new(&calibration.hand, calibration.side)
        .map_err(crate::tracker::TrackerError::from)?;
    checked.push("calibration".into());
    let models = load_models(config, Unloadable::Refuse)?;
    // Tracker::new's check, without building a tracker: the configured mode's model is there.
    let required = ModelKind::for_mode(config.fusion_mode());
    if !models.has(required) {
        let mode = config.fusion_mode().name();
        return Err(crate::tracker::TrackerError::ModelNeeded { mode, which: required.name() }.into());
    }
    for kind in [ModelKind::Fused, ModelKind::Vision, ModelKind::Imu] {
        if models.has(kind) {
            checked.push(format!("{} model", kind.name()));
        }
    }
    let detector = load_detector(config, Unloadable::Refuse)?;
    if detector.is_some() {
        checked.push("detector".into());
    }
    let loaded_mib = resident_mib().unwrap_or(0.0);
    let frame_bytes: usize =
        calibration.rig.cameras.iter().take(VIEWS).map(|c| c.width as usize * c.height as usize).sum();
    let rings = frame_bytes * config.cameras.ring_frames
        + IMU_RING * std::mem::size_of::<ImuSample>()
        + HEAD_POSE_RING * std::mem::size_of::<ReceivedHeadPose>();
    drop((models, detector));
    Ok(CheckReport { loaded_mib, rings_mib: rings as f64 / (1 << 20) as f64, checked })
}

/// Each tracked camera of the rig with its V4L2 device from the config, in rig order; a rig
/// camera with no device named is an error.
pub(crate) fn camera_devices<'a>(
    config: &'a Config,
    calibration: &'a TrackerCalibration,
) -> Result<Vec<(&'a str, &'a avi_ht_core::camera::FisheyeCamera)>, DaemonError> {
    let mut out = Vec::new();
    for (i, camera) in calibration.rig.cameras.iter().take(VIEWS).enumerate() {
        let Some(device) = config.cameras.devices.get(i) else {
            return Err(DaemonError::Source(format!(
                "cameras.devices has {} entries, the rig has camera {:?} at index {i}",
                config.cameras.devices.len(),
                camera.name
            )));
        };
        out.push((device.as_str(), camera));
    }
    Ok(out)
}

/// The devices a start opens: each camera's node and the glove's, present and readable and
/// writable by this user.
fn check_devices(
    config: &Config,
    calibration: &TrackerCalibration,
    checked: &mut Vec<String>,
) -> Result<(), DaemonError> {
    let accessible = |path: &str, what: &str| -> Result<(), DaemonError> {
        let c =
            std::ffi::CString::new(path).map_err(|_| DaemonError::Source(format!("{what} {path:?}: not a path")))?;
        // SAFETY: access(2) reads the NUL-terminated path and nothing else.
        if unsafe { libc::access(c.as_ptr(), libc::F_OK) } != 0 {
            return Err(DaemonError::Source(format!("{what} {path} does not exist (plugged in? deploy/README.md)")));
        }
        if unsafe { libc::access(c.as_ptr(), libc::R_OK | libc::W_OK) } != 0 {
            return Err(DaemonError::Source(format!(
                "{what} {path} exists but this user cannot read and write it (the udev rule in deploy/: deploy/README.md)"
            )));
        }
        Ok(())
    };
    for (device, camera) in camera_devices(config, calibration)? {
        accessible(device, &format!("camera {:?}", camera.name))?;
        checked.push(format!("camera {device}"));
    }
    #[cfg(feature = "devices")]
    {
        use avi_ht_drivers::glove::hid::HidGloveConnector;
        // With both hands, one glove of each side (by its device information, as a start
        // finds them); with one, the configured or first glove.
        let two = config.hands().len() > 1;
        for &hand in config.hands() {
            let (mut glove, what) = if two {
                let side = glove_side_of(hand);
                (HidGloveConnector::for_side(&config.glove.serial, side), format!("{} glove", hand.name()))
            } else {
                (HidGloveConnector::new(&config.glove.serial), "glove".to_string())
            };
            let path = glove.locate().map_err(|e| DaemonError::Source(format!("{what}: {e}")))?;
            accessible(&path, &what)?;
            checked.push(format!("{what} {path}"));
        }
    }
    Ok(())
}

/// This process's resident memory (VmRSS), MiB.
fn resident_mib() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let kib: f64 =
        status.lines().find_map(|l| l.strip_prefix("VmRSS:"))?.trim().trim_end_matches("kB").trim().parse().ok()?;
    Some(kib / 1024.0)
}

/// What a replay can do beyond what a headset sees, for tests and evaluation (never set by
/// `avi-htd`): faults injected into the recorded streams, the recording's ground truth handed
/// to a hook on the fusion thread (`avi-ht eval --crops-from-truth`), another clock.
#[derive(Default)]
pub struct ReplayExtras {
    pub faults: ReplayFaults,
    /// Receives every recorded ground-truth pose, stamped on the replay's clock; the replay
    /// waits for room in it (lossless), so its consumer must keep up (`before_track`).
    pub ground_truth: Option<Producer<TruthPose>>,
    pub before_track: Option<BeforeTrack>,
    /// The replay's pacing and the fusion loop's waits run on this clock (default: the host's).
    pub clock: Option<Arc<dyn Clock>>,
}

/// Runs the daemon until `stop` or the end of a replay. `tick` runs every fusion-loop
/// iteration (the systemd watchdog).
pub fn run(config: &Config, stop: Arc<AtomicBool>, tick: impl FnMut()) -> Result<RunReport, DaemonError> {
    match config.source.kind {
        #[cfg(feature = "devices")]
        SourceKind::Devices => live::run_devices(config, stop, tick),
        #[cfg(not(feature = "devices"))]
        SourceKind::Devices => {
            Err(DaemonError::Source("this build has no device drivers (feature `devices`): replay only".into()))
        }
        SourceKind::Replay => run_replay(config, ReplayExtras::default(), stop, tick),
    }
}

/// Records the config's devices without tracking until `stop` (`avi-htd --record FILE
/// --no-tracking`): no model is loaded, nothing is published.
pub fn record(
    config: &Config,
    stop: Arc<AtomicBool>,
    tick: impl FnMut(),
) -> Result<live::RecordOnlyReport, DaemonError> {
    match config.source.kind {
        #[cfg(feature = "devices")]
        SourceKind::Devices => live::record_devices(config, stop, tick),
        #[cfg(not(feature = "devices"))]
        SourceKind::Devices => {
            Err(DaemonError::Source("this build has no device drivers (feature `devices`): nothing to record".into()))
        }
        SourceKind::Replay => Err(DaemonError::Source(
            "--no-tracking records live devices; the source is a replay (a recording already)".into(),
        )),
    }
}

/// Replays the config's recording through the daemon, with `extras`.
pub fn run_replay(
    config: &Config,
    extras: ReplayExtras,
    stop: Arc<AtomicBool>,
    tick: impl FnMut(),
) -> Result<RunReport, DaemonError> {
    let path = match (config.source.kind, &config.source.recording) {
        (SourceKind::Replay, Some(p)) => config.resolve(p),
        _ => return Err(DaemonError::Source("not a replay: set source.kind = \"replay\" and source.recording".into())),
    };
    let recording = Recording::open(&path)?;
    let calibration = load_calibration(config, Some(&recording))?;
    let ReplayExtras { faults, mut ground_truth, before_track, clock } = extras;
    faults.validate(calibration.rig.cameras.len().min(VIEWS))?;
    let clock = clock.unwrap_or_else(|| Arc::new(HostClock));
    let pace = match config.source.pace {
        ReplayPace::Fast => Pace::Fast,
        ReplayPace::Realtime => Pace::RealTime,
    };
    let lossless = pace == Pace::Fast;
    let loops = config.source.loops;
    let camera_topics: Vec<String> = calibration.rig.cameras.iter().map(|c| topics::camera_image(&c.name)).collect();
    let Pipeline { fusion, mut gloves, mut cameras, mut head_poses } = Pipeline::build(config, calibration, lossless)?;
    let mut fusion = fusion.with_clock(clock.clone());
    if let Some(hook) = before_track {
        fusion.set_before_track(hook);
    }
    let replay_stop = stop.clone();
    let source = std::thread::Builder::new()
        .name("avi-htd-replay".into())
        .spawn(move || {
            let stats = replay(
                &recording,
                pace,
                loops,
                &faults,
                &mut gloves,
                &mut cameras,
                &camera_topics,
                &mut head_poses,
                ground_truth.as_mut(),
                &replay_stop,
                clock.as_ref(),
            );
            (stats, gloves, cameras)
        })
        .map_err(|e| DaemonError::Source(format!("cannot start the replay thread: {e}")))?;
    let report_every = Duration::from_secs(5);
    let stats = fusion.run(&stop, tick, report_every, |s| {
        tracing::info!(frames = s.frames, published = s.published, dropped = s.stale_frames_dropped, "running");
    });
    // The replay ends on its own; when the fusion loop stopped first, stop the replay too.
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let ((replayed, ended), gloves, cameras) =
        source.join().map_err(|_| DaemonError::Source("the replay thread panicked".into()))?;
    let mut run_report = report(config, &fusion, stats, Some(ReplayReport::from(&replayed)), &gloves, &cameras);
    match ended {
        Ok(()) => Ok(run_report),
        Err(source) => {
            if let Some(r) = run_report.replay.as_mut() {
                r.error = Some(source.to_string());
            }
            Err(DaemonError::ReplayCut { source, report: Box::new(run_report) })
        }
    }
}

pub(crate) fn report(
    config: &Config,
    fusion: &FusionLoop,
    stats: FusionStats,
    replay: Option<ReplayReport>,
    gloves: &[GloveIngest],
    cameras: &[CameraIngest],
) -> RunReport {
    use std::sync::atomic::Ordering::Relaxed;
    let first = HandRunReport::of(&fusion.lanes()[0], &gloves[0]);
    let other_hand = match (fusion.lanes().get(1), gloves.get(1)) {
        (Some(lane), Some(glove)) => Some(HandRunReport::of(lane, glove)),
        _ => None,
    };
    RunReport {
        service: first.service,
        mode: config.mode.name().to_string(),
        fusion: stats,
        replay,
        glove_connects: first.glove_connects,
        glove_malformed_reports: first.glove_malformed_reports,
        glove_missing_samples: first.glove_missing_samples,
        glove_dropped_samples: first.glove_dropped_samples,
        glove_claimed_rate_hz: first.glove_claimed_rate_hz,
        glove_measured_rate_hz: first.glove_measured_rate_hz,
        glove_rate_mismatches: first.glove_rate_mismatches,
        camera_frames: cameras.iter().map(|c| c.status.frames.load(Relaxed)).collect(),
        camera_dropped_frames: cameras.iter().map(|c| c.status.dropped_frames.load(Relaxed)).collect(),
        camera_malformed_frames: cameras.iter().map(|c| c.status.malformed_frames.load(Relaxed)).collect(),
        camera_previews: fusion.preview_counts().0,
        camera_preview_errors: fusion.preview_counts().1,
        timings: fusion.timings().summaries(),
        record: None,
        other_hand,
    }
}

/// One ingest per rig camera (at most `VIEWS`) and the ring each fills.
pub(crate) fn camera_ingests(
    config: &Config,
    calibration: &TrackerCalibration,
    lossless: bool,
) -> (Vec<CameraIngest>, Vec<Consumer<CameraFrame>>) {
    let mut cameras = Vec::new();
    let mut consumers = Vec::new();
    for camera in calibration.rig.cameras.iter().take(VIEWS) {
        let (w, h) = (camera.width, camera.height);
        let (tx, rx) = ring(config.cameras.ring_frames, || CameraFrame::with_capacity(w, h));
        let mut ingest = CameraIngest::new(w, h, config.cameras.readout_delay_us as u64 * 1000, tx, lossless);
        ingest.set_exposure_us(calibration.rig.exposure_us);
        cameras.push(ingest);
        consumers.push(rx);
    }
    (cameras, consumers)
}

/// The parts every source shares: rings, ingests, trackers, publishers, fusion loop.
pub(crate) struct Pipeline {
    pub fusion: FusionLoop,
    /// One per tracked hand, in the fusion loop's lane order (left first).
    pub gloves: Vec<GloveIngest>,
    pub cameras: Vec<CameraIngest>,
    /// Where a head tracker's poses go (a source without one drops it).
    pub head_poses: Producer<ReceivedHeadPose>,
}

impl Pipeline {
    /// `calibration` is the rig, glove and hand model every hand shares; each hand's lane gets
    /// its own side, IMU ring, glove ingest, models, tracker and publisher.
    pub(crate) fn build(
        config: &Config,
        calibration: TrackerCalibration,
        lossless: bool,
    ) -> Result<Pipeline, DaemonError> {
        let mut lanes = Vec::new();
        let mut gloves = Vec::new();
        for &hand in config.hands() {
            let side = side_of(hand);
            let calibration = TrackerCalibration { side, ..calibration.clone() };
            // Each hand's own sessions: a model's recurrent state is its hand's.
            let models = load_models(config, Unloadable::Warn)?;
            let builder = ImuFeatureBuilder::new(&calibration.glove, side);
            let (imu_tx, imu_rx) = ring(IMU_RING, ImuSample::zeroed);
            let glove = GloveIngest::new(
                calibration.glove.clone(),
                side,
                config.glove.fixed_latency_us as i64 * 1000,
                imu_tx,
                lossless,
            );
            let publisher = PosePublisher::new(&config.publish.service_prefix, hand)?;
            tracing::info!("publishing on {}", publisher.service_name());
            let mut tracker = Tracker::new(calibration, models, tracker_settings(config))?;
            if let Some(detector) = load_detector(config, Unloadable::Warn)? {
                tracker = tracker.with_detector(detector);
            }
            let status = glove.status.clone();
            lanes.push(fusion::HandLane::new(
                imu_rx,
                builder,
                tracker,
                publisher,
                status,
                config.publish.glove_rate_poses,
            ));
            gloves.push(glove);
        }
        let (cameras, consumers) = camera_ingests(config, &calibration, lossless);
        let frame_rate = calibration.rig.frame_rate_hz.max(1.0);
        let settings = FusionSettings {
            lossless,
            pair_tolerance_ns: config.cameras.pair_tolerance_us as u64 * 1000,
            camera_timeout_ns: config.cameras.timeout_ms as u64 * 1_000_000,
            glove_timeout_ns: config.glove.timeout_ms as u64 * 1_000_000,
            imu_only_period_ns: (1e9 / frame_rate) as u64,
            glove_rate_poses: config.publish.glove_rate_poses,
            hands_in_parallel: config.inference.hands_in_parallel,
            glove_poses_while_tracking: config.publish.glove_poses_while_tracking,
        };
        let (head_tx, head_rx) = ring(HEAD_POSE_RING, ReceivedHeadPose::empty);
        let mut fusion = FusionLoop::with_lanes(lanes, consumers, head_rx, settings);
        if config.publish.camera_preview_hz > 0.0 {
            let sizes: Vec<(u32, u32)> =
                calibration.rig.cameras.iter().take(VIEWS).map(|c| (c.width, c.height)).collect();
            let preview =
                preview::CameraPreview::new(&config.publish.service_prefix, &sizes, config.publish.camera_preview_hz)?;
            tracing::info!(
                "camera preview on {} ({} Hz): `avi-ht viewer` shows it",
                avi_ht_client::preview_service_name(&config.publish.service_prefix, 0).replace("/0/", "/<index>/"),
                config.publish.camera_preview_hz
            );
            fusion.preview_cameras(preview);
        }
        Ok(Pipeline { fusion, gloves, cameras, head_poses: head_tx })
    }
}
