//! `avi-ht eval`: accuracy through the real daemon path. The test split's sessions (the same
//! seeds as `avi-ht dataset`'s test shards) are simulated into recordings, each is replayed
//! through the daemon in every fusion mode (fast, lossless pace), and the poses a subscriber
//! receives over iceoryx2 are scored against the recording's ground truth with the paper's
//! Table 1 metrics. The frames of the training shards (every 6th, 10 Hz) are scored apart, so
//! the table compares one to one with `models/evaluate`.

pub mod away;
pub mod daemon_run;
pub mod frames;
pub mod glove_rate;
pub mod metrics;
pub mod report;
pub mod truth;
pub mod truth_crops;
pub mod two_hands;

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::dataset::{WARMUP_S, shard_frames};
use avi_ht_core::camera::CameraRig;
use avi_ht_core::glove::GloveCalibration;
use avi_ht_core::hand::NUM_DOFS;
use avi_ht_core::recording::Recording;
use avi_ht_sim::activities::activity_names;
use avi_ht_sim::export::hand_away_metadata;
use avi_ht_sim::session::{SessionConfig, SimSession};
use avi_htd::daemon::ReplayExtras;
use daemon_run::{DaemonRun, DaemonRunError, replay_through_daemon};
use metrics::{FrameErrors, TableRow, table_row};
use truth::{SessionTruth, TruthError};

/// Frames at least this occluded (mean over cameras of the share of hidden landmarks) are
/// "heavily occluded", as in `models/avi_ht/evaluate.py`.
pub const HEAVY_OCCLUSION: f64 = 0.6;

/// The fusion modes and their Table 1 row names (`models/eval/results.json`'s keys).
pub const MODES: [(&str, &str); 4] = [
    ("vision", "UMETrack (vision only)"),
    ("ekf", "UMETrack + EKF"),
    ("imu", "IMU-Tracker (IMU only)"),
    ("avi-ht", "AVI-HT-UME (ours)"),
];

pub fn row_name(mode: &str) -> &'static str {
    MODES.iter().find(|(m, _)| *m == mode).map_or("?", |(_, r)| r)
}

#[derive(Debug, Clone)]
pub struct EvalConfig {
    /// Test subjects (the dataset's default test split: subject 5).
    pub subjects: Vec<u32>,
    /// Activity indices; all when empty.
    pub activities: Vec<usize>,
    pub seconds: f64,
    pub modes: Vec<String>,
    /// Folder with the three .onnx models.
    pub models: PathBuf,
    /// Where the simulated recordings are kept (and reused when their seed and length match).
    pub recordings: PathBuf,
    /// The training shards' stride (every 6th frame): those frames are scored apart.
    pub shard_stride: u32,
    /// Daemon config settings (`section.key`, TOML value) on top of the defaults, to see what a
    /// setting does.
    pub overrides: Vec<(String, String)>,
    /// Crop every frame around the recording's true pose of the frame before it, as the
    /// training shards are (`truth_crops`), instead of around the tracked pose.
    pub crops_from_truth: bool,
    /// Send the hand out of every view over these intervals of every session (s; `avi-ht sim
    /// --hand-away`); the report then has `ModeResult::hand_away`.
    pub hand_away: Vec<(f64, f64)>,
    /// Hand-like distractors in every session's scene (`avi-ht sim --distractors`): what the
    /// detector and the confidence do with things that look like a hand.
    pub distractors: u32,
    /// Withhold this camera's frames for the whole replay (rig index): the one-camera wrist.
    pub camera_missing: Option<usize>,
    /// Write every scored frame of every mode here as CSV (`frames::HEADER`), for looking into
    /// where and how a mode loses the hand. A failed write does not lose the run: it is returned
    /// in `EvalReport::frames_csv_error`.
    pub frames_csv: Option<PathBuf>,
    /// Also replay each session in avi-ht mode with glove-rate poses (`publish.glove_rate_poses`)
    /// and score them at their instants (`glove_rate`); the report then has `glove_rate`.
    pub glove_rate: bool,
}

impl Default for EvalConfig {
    fn default() -> Self {
        EvalConfig {
            subjects: vec![5],
            activities: Vec::new(),
            seconds: 30.0,
            modes: MODES.iter().map(|(m, _)| m.to_string()).collect(),
            models: PathBuf::from("models"),
            recordings: PathBuf::from("out/eval/recordings"),
            shard_stride: 6,
            overrides: Vec::new(),
            crops_from_truth: false,
            hand_away: Vec::new(),
            distractors: 0,
            camera_missing: None,
            frames_csv: None,
            glove_rate: false,
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    #[error("unknown fusion mode {0:?} (expected vision, ekf, imu or avi-ht)")]
    UnknownMode(String),
    #[error(transparent)]
    Session(#[from] avi_ht_sim::session::SessionError),
    #[error("{path}: {source}")]
    Recording { path: String, source: avi_ht_core::recording::RecordingError },
    #[error(transparent)]
    Truth(#[from] TruthError),
    #[error("{path} in {mode} mode: {source}")]
    Daemon { path: String, mode: String, source: Box<DaemonRunError> },
    #[error("{0}: {1}")]
    Io(String, std::io::Error),
}

/// One scored frame.
#[derive(Debug, Clone, Copy)]
struct Scored {
    errors: FrameErrors,
    /// Distance of the published wrist from the true one, mm (None without a wrist).
    wrist_error_mm: Option<f64>,
    /// Published minus true joint angles, rad.
    angle_error_rad: [f32; NUM_DOFS],
    /// The pose said a hand is in the crops (`status::HAND_PRESENT`).
    hand_reported: bool,
    /// The pose's confidence (`hand_present`).
    confidence: f32,
    heavy: bool,
    shard_frame: bool,
    /// Some landmark was in some camera's view.
    in_view: bool,
    /// The wrist landmark was in some camera's view.
    wrist_in_view: bool,
    /// What the per-frame table (`frames.rs`) shows of the frame and its pose.
    detail: frames::FrameDetail,
}

/// What one mode did over all sessions.
#[derive(Debug, Clone, Serialize)]
pub struct ModeResult {
    pub mode: String,
    pub row: String,
    /// Frames scored (after the warm-up), and those of them that got no pose.
    pub frames: usize,
    pub frames_without_pose: usize,
    pub poses: u64,
    /// Poses a subscriber missed (should be 0 at the lossless pace).
    pub sequence_gaps: u64,
    /// Poses per mode that produced them (a degraded frame falls back).
    pub poses_by_fusion_mode: BTreeMap<String, u64>,
    /// Poses whose wrist came from vision this frame.
    pub wrist_valid_poses: u64,
    /// Wrist position error over all scored frames (None without a wrist): the Table 1 means
    /// hide whether a mode is a little off everywhere or far off on a few stretches.
    pub wrist_error: Option<WristErrors>,
    /// Angle between the published and the true wrist rotation over all scored frames, degrees,
    /// p50 / p90 / p99 (None without a wrist): through the loop the largest part of the
    /// landmark error (`BENCHMARKS.md`, issue 24).
    pub wrist_rotation_error_deg: Option<[f64; 3]>,
    /// Of the frames with the wrist more than `LOST_MM` off, the share whose pose still said a
    /// hand is present: those never start a re-acquisition (None without a wrist or without lost
    /// frames).
    pub lost_frames_reported_as_hand: Option<f64>,
    /// How well the published confidence (`hand_present`) tells tracked frames (the hand in
    /// view, the wrist within `LOST_MM`) from the rest (lost, or no hand in view): the area
    /// under the ROC curve (1: perfect, 0.5: chance; None without a wrist or one class).
    pub confidence_auc: Option<f64>,
    /// The same over the frames with the hand in view only (lost against tracked).
    pub confidence_auc_in_view: Option<f64>,
    /// Camera frames the daemon tracked per second of wall time (model loading included).
    pub frames_per_s: f64,
    pub wall_s: f64,
    /// Table 1: the shard frames (10 Hz, what `models/evaluate` scores), all 60-Hz frames, and
    /// the heavily occluded frames of each.
    pub shard_frames: TableRow,
    pub all_frames: TableRow,
    pub heavy_shard_frames: TableRow,
    pub heavy_all_frames: TableRow,
    /// Joint-angle errors per DoF over the shard frames (paper Fig. 4's quantity).
    pub angle_errors: AngleErrors,
    /// Each session's own figures, in the order run: whether a mode loses the hand on a few
    /// sessions or a little on all of them.
    pub per_session: Vec<SessionResult>,
    /// With the hand sent out of view (`EvalConfig::hand_away`): what the pose said meanwhile
    /// and how fast the hand was tracked again (None without a wrist or without such frames).
    pub hand_away: Option<away::AwayResult>,
}

/// One session of one mode, all scored frames.
#[derive(Debug, Clone, Serialize)]
pub struct SessionResult {
    pub session: String,
    pub frames: usize,
    pub mkpe: Option<f64>,
    pub mkpe_t: f64,
    /// Share of its frames with the wrist more than `LOST_MM` off (None without a wrist).
    pub wrist_lost_share: Option<f64>,
}

/// Per-DoF joint-angle errors (`docs/hand-model.md` order).
#[derive(Debug, Clone, Serialize)]
pub struct AngleErrors {
    pub mean_abs_deg: Vec<f64>,
    /// Mean squared error, rad^2: for the vision mode, the EKF's `ekf.vision_var` (the 20
    /// finger DoFs), as `models/evaluate` measures it on validation.
    pub mean_square_rad2: Vec<f64>,
}

fn angle_errors<'a>(frames: impl Iterator<Item = &'a [f32; NUM_DOFS]>) -> AngleErrors {
    let (mut abs, mut sq, mut n) = ([0.0f64; NUM_DOFS], [0.0f64; NUM_DOFS], 0usize);
    for e in frames {
        for d in 0..NUM_DOFS {
            abs[d] += (e[d] as f64).abs();
            sq[d] += (e[d] as f64).powi(2);
        }
        n += 1;
    }
    let n = n.max(1) as f64;
    AngleErrors {
        mean_abs_deg: abs.iter().map(|v| (v / n).to_degrees()).collect(),
        mean_square_rad2: sq.iter().map(|v| v / n).collect(),
    }
}

/// Percentiles of the wrist position error, mm, and the share of frames off by more than
/// `LOST_MM` (the tracker follows something that is not the hand).
#[derive(Debug, Clone, Copy, Serialize)]
pub struct WristErrors {
    pub p50_mm: f64,
    pub p90_mm: f64,
    pub p99_mm: f64,
    pub share_over_lost_mm: f64,
}

/// A wrist this far from the truth is tracking something else, mm.
pub const LOST_MM: f64 = 50.0;

fn wrist_errors(mut e: Vec<f64>) -> Option<WristErrors> {
    if e.is_empty() {
        return None;
    }
    e.sort_by(f64::total_cmp);
    let at = |q: f64| e[((e.len() - 1) as f64 * q).round() as usize];
    Some(WristErrors {
        p50_mm: at(0.5),
        p90_mm: at(0.9),
        p99_mm: at(0.99),
        share_over_lost_mm: e.iter().filter(|&&v| v > LOST_MM).count() as f64 / e.len() as f64,
    })
}

/// p50, p90 and p99 of `v` (None when empty; NaNs sort last).
fn quantiles(mut v: Vec<f64>) -> Option<[f64; 3]> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
    Some([at(0.5), at(0.9), at(0.99)])
}

#[derive(Default)]
struct ModeTotals {
    scored: Vec<Scored>,
    frames: usize,
    poses: u64,
    gaps: u64,
    by_mode: BTreeMap<String, u64>,
    wrist_valid: u64,
    daemon_frames: u64,
    wall_s: f64,
    /// Each session's name and its range in `scored`.
    sessions: Vec<(String, std::ops::Range<usize>)>,
}

impl ModeTotals {
    /// Scores one run's poses against the session's truth; returns how many frames it scored.
    fn add(
        &mut self,
        session: &str,
        daemon: &DaemonRun,
        truth: &SessionTruth,
        scored_frames: &HashMap<u32, bool>,
        mode: &str,
    ) -> usize {
        let with_wrist = mode != "imu";
        let shift = daemon.report.replay.as_ref().map_or(0, |r| r.shift_ns);
        let before = self.scored.len();
        for pose in &daemon.poses {
            *self.by_mode.entry(pose.mode().map_or("unknown", |m| m.name()).to_string()).or_default() += 1;
            self.wrist_valid += u64::from(pose.has(avi_ht_client::status::WRIST_VALID));
            // The replay shifted every recorded time by `shift`: undo it to find the frame.
            let recorded = (pose.capture_time_ns as i64 - shift) as u64;
            let Some(frame) = truth.by_exposure_ns.get(&recorded) else { continue };
            let Some(&shard_frame) = scored_frames.get(&frame.frame_index) else { continue };
            let wrist = glam::DVec3::from_array(pose.wrist_position_mm.map(f64::from));
            self.scored.push(Scored {
                errors: truth.errors(frame, &pose.joint_angles_rad, &pose.landmarks_mm, with_wrist),
                wrist_error_mm: with_wrist.then(|| (wrist - frame.rig_from_wrist.translation).length()),
                angle_error_rad: std::array::from_fn(|d| pose.joint_angles_rad[d] - frame.angles[d] as f32),
                hand_reported: pose.has(avi_ht_client::status::HAND_PRESENT),
                confidence: pose.hand_present,
                heavy: frame.occlusion_ratio >= HEAVY_OCCLUSION,
                shard_frame,
                in_view: frame.in_view,
                wrist_in_view: frame.wrist_in_view,
                detail: frames::FrameDetail::new(frame, pose),
            });
        }
        self.frames += scored_frames.len();
        self.poses += daemon.poses.len() as u64;
        self.gaps += daemon.sequence_gaps;
        self.daemon_frames += daemon.report.fusion.frames;
        self.wall_s += daemon.wall_s;
        self.sessions.push((session.to_string(), before..self.scored.len()));
        self.scored.len() - before
    }

    fn session_result(&self, session: &str, range: std::ops::Range<usize>) -> SessionResult {
        let scored = &self.scored[range];
        let row = table_row(&scored.iter().map(|s| &s.errors).collect::<Vec<_>>());
        SessionResult {
            session: session.to_string(),
            frames: scored.len(),
            mkpe: row.mkpe,
            mkpe_t: row.mkpe_t,
            wrist_lost_share: wrist_errors(scored.iter().filter_map(|s| s.wrist_error_mm).collect())
                .map(|w| w.share_over_lost_mm),
        }
    }

    /// Every scored frame of this mode, session by session, for the per-frame table.
    fn frames_of<'a>(&'a self, mode: &'a str) -> frames::ModeFrames<'a> {
        let rows = self
            .sessions
            .iter()
            .flat_map(|(name, range)| {
                self.scored[range.clone()].iter().map(move |s| frames::FrameRow {
                    session: name,
                    shard_frame: s.shard_frame,
                    mkpe_mm: s.errors.full.map(|e| mean(&e)),
                    mkpe_t_mm: mean(&s.errors.aligned),
                    wrist_error_mm: s.wrist_error_mm,
                    detail: &s.detail,
                })
            })
            .collect();
        frames::ModeFrames { mode, rows }
    }

    fn result(&self, mode: &str) -> ModeResult {
        let pick = |f: &dyn Fn(&Scored) -> bool| -> TableRow {
            let frames: Vec<&FrameErrors> = self.scored.iter().filter(|s| f(s)).map(|s| &s.errors).collect();
            table_row(&frames)
        };
        ModeResult {
            mode: mode.to_string(),
            row: row_name(mode).to_string(),
            frames: self.frames,
            frames_without_pose: self.frames - self.scored.len(),
            poses: self.poses,
            sequence_gaps: self.gaps,
            poses_by_fusion_mode: self.by_mode.clone(),
            wrist_valid_poses: self.wrist_valid,
            wrist_error: wrist_errors(self.scored.iter().filter_map(|s| s.wrist_error_mm).collect()),
            wrist_rotation_error_deg: quantiles(
                self.scored
                    .iter()
                    .filter(|s| s.wrist_error_mm.is_some())
                    .map(|s| f64::from(s.detail.wrist_rotation_error_deg))
                    .collect(),
            ),
            lost_frames_reported_as_hand: {
                let lost = || self.scored.iter().filter(|s| s.wrist_error_mm.is_some_and(|e| e > LOST_MM));
                let n = lost().count();
                (n > 0).then(|| lost().filter(|s| s.hand_reported).count() as f64 / n as f64)
            },
            confidence_auc: self.confidence_auc(false),
            confidence_auc_in_view: self.confidence_auc(true),
            frames_per_s: self.daemon_frames as f64 / self.wall_s.max(1e-9),
            wall_s: self.wall_s,
            shard_frames: pick(&|s| s.shard_frame),
            all_frames: pick(&|_| true),
            heavy_shard_frames: pick(&|s| s.shard_frame && s.heavy),
            heavy_all_frames: pick(&|s| s.heavy),
            angle_errors: angle_errors(self.scored.iter().filter(|s| s.shard_frame).map(|s| &s.angle_error_rad)),
            per_session: self.sessions.iter().map(|(name, range)| self.session_result(name, range.clone())).collect(),
            hand_away: self.away_result(),
        }
    }

    /// `ModeResult::confidence_auc` (`in_view_only`: `confidence_auc_in_view`).
    fn confidence_auc(&self, in_view_only: bool) -> Option<f64> {
        let (mut tracked, mut other) = (Vec::new(), Vec::new());
        for s in &self.scored {
            let Some(e) = s.wrist_error_mm else { continue };
            if in_view_only && !s.in_view {
                continue;
            }
            if s.in_view && e <= LOST_MM { tracked.push(s.confidence as f64) } else { other.push(s.confidence as f64) }
        }
        metrics::roc_auc(&tracked, &other)
    }

    /// Frames with the hand in no view and its returns (only for a mode with a wrist).
    fn away_result(&self) -> Option<away::AwayResult> {
        let mut totals = away::AwayTotals::default();
        for (_, range) in &self.sessions {
            let frames: Vec<away::FrameView> = self.scored[range.clone()]
                .iter()
                .filter_map(|s| {
                    let wrist_error_mm = s.wrist_error_mm?;
                    Some(away::FrameView {
                        in_view: s.in_view,
                        wrist_in_view: s.wrist_in_view,
                        hand_reported: s.hand_reported,
                        wrist_error_mm,
                    })
                })
                .collect();
            totals.add_session(&frames);
        }
        totals.result()
    }
}

/// The whole evaluation.
#[derive(Debug, Clone, Serialize)]
pub struct EvalReport {
    /// The simulated subjects (`avi-ht dataset`'s splits are whole subjects).
    pub subjects: Vec<u32>,
    pub sessions: Vec<String>,
    /// Daemon settings changed for the run.
    pub overrides: Vec<(String, String)>,
    /// Crops were planned from the recorded truth (`--crops-from-truth`), not the tracked pose.
    pub crops_from_truth: bool,
    /// The intervals of every session with the hand out of view (`--hand-away`), s.
    pub hand_away_s: Vec<(f64, f64)>,
    /// Distractors in every session (`--distractors`).
    pub distractors: u32,
    /// The camera withheld from every replay (`--camera-missing`).
    pub camera_missing: Option<usize>,
    pub seconds_per_session: f64,
    pub warmup_s: f64,
    pub heavy_occlusion: f64,
    pub modes: Vec<ModeResult>,
    pub wall_s: f64,
    /// Why `EvalConfig::frames_csv` could not be written (the path and the error), if it could
    /// not. The report itself is complete, so the caller can still save it before failing.
    #[serde(skip)]
    pub frames_csv_error: Option<String>,
    /// With `EvalConfig::glove_rate`: the glove-rate poses against the held camera poses.
    pub glove_rate: Option<glove_rate::GloveRateResult>,
}

/// A recording simulated earlier with this seed, length and motion settings is reused, unless it
/// predates a channel the simulator now writes (the head tracker's `/headset/pose`). One without
/// the motion settings in its metadata predates them (lockstep fingers) and is simulated again.
fn cached(path: &Path, config: &SessionConfig) -> bool {
    let Ok(recording) = Recording::open(path) else { return false };
    let Ok(meta) = recording.session_metadata() else { return false };
    let has_head_poses = recording
        .summary()
        .ok()
        .flatten()
        .is_some_and(|s| s.channels.values().any(|c| c.topic == avi_ht_core::recording::topics::HEAD_POSE));
    has_head_poses
        && meta.get("seed") == Some(&config.seed.to_string())
        && meta.get("duration_s") == Some(&config.duration_s.to_string())
        && meta.get("finger_lift_rad") == Some(&config.finger_lift_rad.to_string())
        && meta.get("distal_flex_rad") == Some(&config.distal_flex_rad.to_string())
        // Recordings from before the key existed have no hand away.
        && meta.get("hand_away_s").map_or("", String::as_str) == hand_away_metadata(&config.hand_away)
        && meta.get("distractors").map_or("0", String::as_str) == config.distractors.to_string()
}

/// The session's recording in `path`: reused when it was simulated with this seed and length,
/// else simulated now.
fn session_recording(path: &Path, sim: &SimSession, progress: &mut impl FnMut(&str)) -> Result<PathBuf, EvalError> {
    if !cached(path, &sim.config) {
        progress(&format!("simulating {}", path.display()));
        avi_ht_sim::export::write_recording(sim, path)
            .map_err(|source| EvalError::Recording { path: path.display().to_string(), source })?;
    }
    std::fs::canonicalize(path).map_err(|e| EvalError::Io(path.display().to_string(), e))
}

/// The frames scored, by index: those after the warm-up; true for the shard frames (the ones
/// `avi-ht dataset` keeps).
fn scored_frames(sim: &SimSession, shard_stride: u32) -> HashMap<u32, bool> {
    let timings = sim.frame_timings();
    let mut frames: HashMap<u32, bool> =
        timings.iter().filter(|t| t.exposure_s >= WARMUP_S).map(|t| (t.index, false)).collect();
    for i in shard_frames(&timings, shard_stride) {
        frames.insert(timings[i].index, true);
    }
    frames
}

impl EvalConfig {
    /// How many sessions `evaluate` runs (each in every mode).
    pub fn sessions(&self) -> usize {
        let activities = if self.activities.is_empty() { activity_names().len() } else { self.activities.len() };
        self.subjects.len() * activities
    }
}

/// Runs the evaluation; `progress` gets a line per step, `session_done` each session's name
/// once all its runs are done.
pub fn evaluate(
    config: &EvalConfig,
    rig: &CameraRig,
    glove: &GloveCalibration,
    mut progress: impl FnMut(&str),
    mut session_done: impl FnMut(&str),
) -> Result<EvalReport, EvalError> {
    for m in &config.modes {
        if !MODES.iter().any(|(name, _)| name == m) {
            return Err(EvalError::UnknownMode(m.clone()));
        }
    }
    let started = std::time::Instant::now();
    let io = |p: &Path| {
        let p = p.display().to_string();
        move |e| EvalError::Io(p, e)
    };
    std::fs::create_dir_all(&config.recordings).map_err(io(&config.recordings))?;
    let models = std::fs::canonicalize(&config.models).map_err(io(&config.models))?;
    let names = activity_names();
    let activities: Vec<usize> =
        if config.activities.is_empty() { (0..names.len()).collect() } else { config.activities.clone() };
    let mut totals: HashMap<String, ModeTotals> = HashMap::new();
    let mut sessions = Vec::new();
    let mut run = 0u32;
    let mut glove_totals = glove_rate::GloveRateTotals::default();
    for &subject in &config.subjects {
        for &activity in &activities {
            let mut session = SessionConfig::new(activity, subject, 0, config.seconds);
            session.hand_away = config.hand_away.clone();
            session.distractors = config.distractors;
            let sim = SimSession::new(session, rig, glove)?;
            let name = format!("{}_s{subject:02}_n00", sim.activity.name);
            // Sessions with the hand sent away or distractors are recordings of their own (the
            // cache keeps every kind).
            let mut file = name.clone();
            if !config.hand_away.is_empty() {
                file += &format!("_away_{}", hand_away_metadata(&config.hand_away));
            }
            if config.distractors > 0 {
                file += &format!("_distractors_{}", config.distractors);
            }
            let file = format!("{file}.mcap");
            let path = session_recording(&config.recordings.join(file), &sim, &mut progress)?;
            let recording = Recording::open(&path)
                .map_err(|source| EvalError::Recording { path: path.display().to_string(), source })?;
            let truth = SessionTruth::load(&recording)?;
            let scored_frames = scored_frames(&sim, config.shard_stride);
            for mode in &config.modes {
                run += 1;
                let prefix = format!("eval{}x{run}", std::process::id());
                let mut extras =
                    if config.crops_from_truth { truth_crops::truth_crops() } else { ReplayExtras::default() };
                extras.faults.cameras_missing = config.camera_missing.into_iter().collect();
                let daemon = replay_through_daemon(&path, &models, mode, &prefix, &config.overrides, extras).map_err(
                    |source| EvalError::Daemon {
                        path: path.display().to_string(),
                        mode: mode.clone(),
                        source: Box::new(source),
                    },
                )?;
                let scored = totals.entry(mode.clone()).or_default().add(&name, &daemon, &truth, &scored_frames, mode);
                progress(&format!(
                    "{name} {mode:<6} {} poses, {scored} of {} frames scored, {:.0} frames/s",
                    daemon.poses.len(),
                    scored_frames.len(),
                    daemon.report.fusion.frames as f64 / daemon.wall_s.max(1e-9)
                ));
                if config.glove_rate && mode == "avi-ht" {
                    run += 1;
                    let prefix = format!("eval{}x{run}", std::process::id());
                    let mut overrides = config.overrides.clone();
                    overrides.push(("publish.glove_rate_poses".into(), "true".into()));
                    let mut extras =
                        if config.crops_from_truth { truth_crops::truth_crops() } else { ReplayExtras::default() };
                    extras.faults.cameras_missing = config.camera_missing.into_iter().collect();
                    let glove =
                        replay_through_daemon(&path, &models, mode, &prefix, &overrides, extras).map_err(|source| {
                            EvalError::Daemon {
                                path: path.display().to_string(),
                                mode: format!("{mode} with glove-rate poses"),
                                source: Box::new(source),
                            }
                        })?;
                    let shift = |d: &DaemonRun| d.report.replay.as_ref().map_or(0, |r| r.shift_ns);
                    let warmup_ns = (WARMUP_S * 1e9) as u64;
                    glove_totals.add(&truth, (&glove.poses, shift(&glove)), (&daemon.poses, shift(&daemon)), warmup_ns);
                    progress(&format!("{name} avi-ht with glove-rate poses: {} poses", glove.poses.len()));
                }
            }
            session_done(&name);
            sessions.push(name);
        }
    }
    // Minutes of replay are behind us: a failed CSV write is reported, not returned as an error
    // that would drop the report with it.
    let frames_csv_error = config.frames_csv.as_ref().and_then(|path| {
        let runs: Vec<frames::ModeFrames> =
            config.modes.iter().filter_map(|m| totals.get(m).map(|t| t.frames_of(m))).collect();
        frames::write_csv(path, &runs).err().map(|e| format!("writing {}: {e}", path.display()))
    });
    let modes = config.modes.iter().map(|m| totals.get(m).map(|t| t.result(m))).collect::<Option<Vec<_>>>();
    Ok(EvalReport {
        subjects: config.subjects.clone(),
        sessions,
        overrides: config.overrides.clone(),
        crops_from_truth: config.crops_from_truth,
        hand_away_s: config.hand_away.clone(),
        distractors: config.distractors,
        camera_missing: config.camera_missing,
        seconds_per_session: config.seconds,
        warmup_s: WARMUP_S,
        heavy_occlusion: HEAVY_OCCLUSION,
        modes: modes.unwrap_or_default(),
        wall_s: started.elapsed().as_secs_f64(),
        frames_csv_error,
        glove_rate: glove_totals.result(),
    })
}

fn mean(v: &[f32]) -> f64 {
    v.iter().map(|&x| f64::from(x)).sum::<f64>() / v.len().max(1) as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_recording_is_reused_only_with_the_same_motion_settings() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().to_path_buf();
        let path = dir.join("s.mcap");
        let mut config = SessionConfig::new(3, 5, 0, 1.0);
        let sim = SimSession::new(
            config.clone(),
            &CameraRig::default_rig(),
            &GloveCalibration::default_for(&avi_ht_core::hand::default_left_hand()),
        )
        .unwrap();
        avi_ht_sim::export::write_recording(&sim, &path).unwrap();
        assert!(cached(&path, &config));
        config.distal_flex_rad += 0.25;
        assert!(!cached(&path, &config), "another distal flexion is another recording");
        config.distal_flex_rad -= 0.25;
        config.finger_lift_rad += 0.25;
        assert!(!cached(&path, &config), "another finger lift-off is another recording");
        config.finger_lift_rad -= 0.25;
        assert!(cached(&path, &config));
        config.hand_away = vec![(0.2, 0.9)];
        assert!(!cached(&path, &config), "the hand sent away is another recording");
        config.hand_away.clear();
        config.distractors = 2;
        assert!(!cached(&path, &config), "distractors are another recording");
        config.distractors = 0;
        assert!(cached(&path, &config));
    }

    #[test]
    fn the_rotation_error_quantiles_are_over_the_frames_with_a_wrist() {
        let mut totals = ModeTotals::default();
        for k in 0..100 {
            let mut s = scored(10.0, 5.0);
            s.detail.wrist_rotation_error_deg = k as f32;
            totals.scored.push(s);
        }
        let mut no_wrist = scored(10.0, 5.0);
        no_wrist.wrist_error_mm = None;
        no_wrist.detail.wrist_rotation_error_deg = 1000.0;
        totals.scored.push(no_wrist);
        totals.sessions.push(("s".into(), 0..101));
        let [p50, p90, p99] = totals.result("avi-ht").wrist_rotation_error_deg.unwrap();
        assert_eq!((p50.round(), p90.round(), p99.round()), (50.0, 89.0, 98.0));
        assert_eq!(quantiles(Vec::new()), None);
    }

    fn scored(landmark_error_mm: f32, wrist_error_mm: f64) -> Scored {
        let errors = [landmark_error_mm; avi_ht_core::hand::NUM_LANDMARKS];
        Scored {
            errors: FrameErrors { full: Some(errors), aligned: [1.0; avi_ht_core::hand::NUM_LANDMARKS] },
            wrist_error_mm: Some(wrist_error_mm),
            angle_error_rad: [0.0; NUM_DOFS],
            hand_reported: true,
            confidence: 1.0,
            heavy: false,
            shard_frame: true,
            in_view: true,
            wrist_in_view: true,
            detail: frames::FrameDetail::default(),
        }
    }

    #[test]
    fn each_session_is_scored_on_its_own_frames() {
        // A session tracked well and one where the wrist is lost on half its frames.
        let mut totals = ModeTotals {
            scored: vec![scored(10.0, 5.0), scored(10.0, 5.0), scored(10.0, 5.0)],
            sessions: vec![("good".into(), 0..3)],
            ..Default::default()
        };
        totals.scored.extend([scored(100.0, 120.0), scored(20.0, 10.0)]);
        totals.sessions.push(("lost".into(), 3..5));
        let result = totals.result("avi-ht");
        let [good, lost] = &result.per_session[..] else { panic!("{:?}", result.per_session) };
        assert_eq!((good.session.as_str(), good.frames), ("good", 3));
        assert!((good.mkpe.unwrap() - 10.0).abs() < 1e-6);
        assert_eq!(good.wrist_lost_share, Some(0.0));
        assert_eq!((lost.session.as_str(), lost.frames), ("lost", 2));
        assert!((lost.mkpe.unwrap() - 60.0).abs() < 1e-6);
        assert_eq!(lost.wrist_lost_share, Some(0.5));
        assert!((result.all_frames.mkpe.unwrap() - 150.0 / 5.0).abs() < 1e-6, "the whole run is all five frames");
        assert_eq!(result.lost_frames_reported_as_hand, Some(1.0), "the one lost frame said a hand is there");
        totals.scored[3].hand_reported = false;
        assert_eq!(totals.result("avi-ht").lost_frames_reported_as_hand, Some(0.0));
        totals.scored[3].wrist_error_mm = Some(10.0);
        assert_eq!(totals.result("avi-ht").lost_frames_reported_as_hand, None, "no lost frame");
    }
}
