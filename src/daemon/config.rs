//! The daemon's TOML config (`docs/daemon.md`). Parsed strictly: an unknown key, a wrong type
//! or a value out of range is an error that names the key and the value. Relative paths are
//! relative to the config file's folder.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Deserializer, Serialize, Serializer};

use avi_ht_client::{FusionMode, Hand};

#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// "left", "right" or "both".
    #[serde(with = "hand_name")]
    pub hand: Hands,
    /// "avi-ht" (default), "vision", "imu" or "ekf".
    #[serde(default = "default_mode", with = "mode_name")]
    pub mode: FusionMode,
    #[serde(default)]
    pub source: SourceConfig,
    #[serde(default)]
    pub calibration: CalibrationConfig,
    #[serde(default)]
    pub glove: GloveConfig,
    #[serde(default)]
    pub cameras: CamerasConfig,
    #[serde(default)]
    pub timing: TimingConfig,
    #[serde(default)]
    pub inference: InferenceConfig,
    #[serde(default)]
    pub tracking: TrackingConfig,
    #[serde(default)]
    pub detector: DetectorConfig,
    #[serde(default)]
    pub ekf: EkfConfig,
    #[serde(default)]
    pub publish: PublishConfig,
    #[serde(default)]
    pub record: RecordConfig,
    /// Folder the config was read from (relative paths resolve against it).
    #[serde(skip)]
    pub base_dir: PathBuf,
}

fn default_mode() -> FusionMode {
    FusionMode::AviHt
}

/// Where sensor data comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SourceKind {
    /// The USB glove and the V4L2 cameras.
    Devices,
    /// A recording.
    Replay,
}

impl SourceKind {
    pub const ALL: [SourceKind; 2] = [SourceKind::Devices, SourceKind::Replay];

    pub fn name(self) -> &'static str {
        match self {
            SourceKind::Devices => "devices",
            SourceKind::Replay => "replay",
        }
    }
}

/// How a replay is paced.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReplayPace {
    /// The recorded timing: what a headset sees.
    Realtime,
    /// As fast as the fusion thread takes it; lossless (evaluation, tests).
    Fast,
}

impl ReplayPace {
    pub const ALL: [ReplayPace; 2] = [ReplayPace::Realtime, ReplayPace::Fast];

    pub fn name(self) -> &'static str {
        match self {
            ReplayPace::Realtime => "realtime",
            ReplayPace::Fast => "fast",
        }
    }
}

/// Serde for a named choice, by its name: a bad name is an error in the config's own form,
/// naming the key, the value and the allowed values.
macro_rules! by_name {
    ($ty:ty, $key:literal, $all:expr, $name:expr) => {
        impl<'de> Deserialize<'de> for $ty {
            fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
                by_name_of(d, $key, &$all, $name)
            }
        }

        impl Serialize for $ty {
            fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                s.serialize_str($name(*self))
            }
        }
    };
}

fn allowed<T: Copy>(all: &[T], name: impl Fn(T) -> &'static str) -> String {
    all.iter().map(|v| format!("\"{}\"", name(*v))).collect::<Vec<_>>().join(", ")
}

by_name!(SourceKind, "source.kind", SourceKind::ALL, SourceKind::name);
by_name!(ReplayPace, "source.pace", ReplayPace::ALL, ReplayPace::name);

/// Reads a choice by its name. (`FusionMode` and `Hand` are the client's, which carries no
/// serde: they use it through `#[serde(with)]`.)
fn by_name_of<'de, D: Deserializer<'de>, T: Copy>(
    d: D,
    key: &str,
    all: &[T],
    name: impl Fn(T) -> &'static str + Copy,
) -> Result<T, D::Error> {
    let given = String::deserialize(d)?;
    all.iter()
        .copied()
        .find(|v| name(*v) == given)
        .ok_or_else(|| serde::de::Error::custom(format!("`{key}` = {given:?}: must be one of {}", allowed(all, name))))
}

mod mode_name {
    use super::*;

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<FusionMode, D::Error> {
        by_name_of(d, "mode", &FusionMode::ALL, FusionMode::name)
    }

    pub fn serialize<S: Serializer>(mode: &FusionMode, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(mode.name())
    }
}

/// The hands a daemon tracks: one, or both from the same cameras (`docs/daemon.md`, "Two hands").
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Hands {
    One(Hand),
    Both,
}

impl Hands {
    pub const ALL: [Hands; 3] = [Hands::One(Hand::Left), Hands::One(Hand::Right), Hands::Both];

    pub fn name(self) -> &'static str {
        match self {
            Hands::One(hand) => hand.name(),
            Hands::Both => "both",
        }
    }

    /// The hands tracked, left first.
    pub fn list(self) -> &'static [Hand] {
        match self {
            Hands::One(Hand::Left) => &[Hand::Left],
            Hands::One(Hand::Right) => &[Hand::Right],
            Hands::Both => &[Hand::Left, Hand::Right],
        }
    }
}

mod hand_name {
    use super::*;

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Hands, D::Error> {
        by_name_of(d, "hand", &Hands::ALL, Hands::name)
    }

    pub fn serialize<S: Serializer>(hands: &Hands, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(hands.name())
    }
}

#[derive(Debug, thiserror::Error)]
#[error("unknown {what} `{given}`, expected one of {allowed}")]
pub struct UnknownName {
    pub what: &'static str,
    pub given: String,
    pub allowed: String,
}

impl std::str::FromStr for ReplayPace {
    type Err = UnknownName;

    /// For command-line overrides: the config's names.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        ReplayPace::ALL.into_iter().find(|p| p.name() == s).ok_or_else(|| UnknownName {
            what: "pace",
            given: s.into(),
            allowed: allowed(&ReplayPace::ALL, ReplayPace::name),
        })
    }
}

/// A fusion mode by its config name, for command-line overrides.
/// For command-line overrides: the config's `hand` names ("left", "right", "both").
pub fn parse_hands(name: &str) -> Result<Hands, UnknownName> {
    Hands::ALL.into_iter().find(|h| h.name() == name).ok_or_else(|| UnknownName {
        what: "hand",
        given: name.into(),
        allowed: allowed(&Hands::ALL, Hands::name),
    })
}

pub fn parse_mode(name: &str) -> Result<FusionMode, UnknownName> {
    FusionMode::from_name(name).ok_or_else(|| UnknownName {
        what: "fusion mode",
        given: name.into(),
        allowed: allowed(&FusionMode::ALL, FusionMode::name),
    })
}

#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(default)]
#[serde(deny_unknown_fields)]
pub struct SourceConfig {
    /// "devices" (USB glove + V4L2 cameras) or "replay".
    pub kind: SourceKind,
    /// Replay: the MCAP recording.
    pub recording: Option<PathBuf>,
    /// Replay: "realtime" or "fast".
    pub pace: ReplayPace,
    /// Replay: play the recording this many times over, back to back (a long soak run).
    pub loops: u32,
}

impl Default for SourceConfig {
    fn default() -> Self {
        SourceConfig { kind: SourceKind::Devices, recording: None, pace: ReplayPace::Realtime, loops: 1 }
    }
}

#[derive(Debug, Clone, PartialEq, Deserialize, Serialize, Default)]
#[serde(default)]
#[serde(deny_unknown_fields)]
pub struct CalibrationConfig {
    /// Camera rig file; replay uses the recording's calibration when this is not set.
    pub camera_rig: Option<PathBuf>,
    pub glove: Option<PathBuf>,
    pub hand_model: Option<PathBuf>,
}

#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(default)]
#[serde(deny_unknown_fields)]
pub struct GloveConfig {
    /// Only open the glove with this serial number (empty: the first AVI-HT glove).
    pub serial: String,
    pub sample_rate_hz: u16,
    pub accel_range_g: u16,
    pub gyro_range_dps: u16,
    /// The part of the delivery latency that is never jitter, us (docs/timing.md).
    pub fixed_latency_us: u32,
    /// No sample for this long counts as glove missing, ms.
    pub timeout_ms: u32,
}

impl Default for GloveConfig {
    fn default() -> Self {
        GloveConfig {
            serial: String::new(),
            sample_rate_hz: 200,
            accel_range_g: 16,
            gyro_range_dps: 2000,
            fixed_latency_us: 930,
            timeout_ms: 100,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(default)]
#[serde(deny_unknown_fields)]
pub struct CamerasConfig {
    /// V4L2 device per rig camera, in rig order.
    pub devices: Vec<String>,
    /// Two frames whose exposures are closer than this are one stereo pair, us.
    pub pair_tolerance_us: u32,
    /// Mid-exposure to arrival when the driver gives no usable timestamp, us.
    pub readout_delay_us: u32,
    /// A camera without a frame for this long is missing, ms.
    pub timeout_ms: u32,
    /// Ring slots per camera (frames in flight before the newest is dropped).
    pub ring_frames: usize,
}

impl Default for CamerasConfig {
    fn default() -> Self {
        CamerasConfig {
            devices: vec!["/dev/video0".into(), "/dev/video1".into()],
            pair_tolerance_us: 2000,
            readout_delay_us: 7000,
            timeout_ms: 100,
            ring_frames: 4,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Deserialize, Serialize, Default)]
#[serde(default)]
#[serde(deny_unknown_fields)]
pub struct TimingConfig {
    /// Added to each frame's time before choosing its IMU sample, us (calibrated camera-IMU offset).
    pub imu_offset_us: i64,
}

#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(default)]
#[serde(deny_unknown_fields)]
pub struct InferenceConfig {
    /// libonnxruntime.so.1.31.1; empty: next to the executable, ../lib, or target/onnxruntime.
    pub onnxruntime: Option<PathBuf>,
    pub fused_model: Option<PathBuf>,
    pub vision_model: Option<PathBuf>,
    pub imu_model: Option<PathBuf>,
    /// The hand detector (docs/detector.md); re-acquires the hand and checks the track. Without
    /// it (or if it fails to load) the tracker searches a grid of priors, as before it existed.
    pub detector_model: Option<PathBuf>,
    pub intra_threads: usize,
    pub spinning: bool,
    /// With `hand = "both"`: the two hands' trackers run at once on two threads (else one after
    /// the other on the fusion thread).
    pub hands_in_parallel: bool,
    /// The rate the models' recurrent state was trained at (Hz): the state is carried from the
    /// frame camera_rate / state_rate_hz frames back (the committed models: 10-Hz clips).
    pub state_rate_hz: f64,
}

impl Default for InferenceConfig {
    fn default() -> Self {
        InferenceConfig {
            onnxruntime: None,
            fused_model: Some("models/avi_ht_ume.onnx".into()),
            vision_model: Some("models/umetrack_vision.onnx".into()),
            imu_model: Some("models/imu_tracker.onnx".into()),
            detector_model: Some("models/hand_detector.onnx".into()),
            intra_threads: 1,
            spinning: false,
            hands_in_parallel: true,
            state_rate_hz: 10.0,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(default)]
#[serde(deny_unknown_fields)]
pub struct TrackingConfig {
    pub presence_threshold: f32,
    pub lost_after_frames: u32,
    /// Publish the wrist as valid when only one camera sees the hand (the committed models are
    /// not trained for it: off by default).
    pub single_view_wrist: bool,
    /// A wrist farther from the headset than this is not tracked (mm; 0: no limit). 900 mm is
    /// beyond an outstretched arm from the eyes; chosen on the validation subject (`BENCHMARKS.md`).
    pub max_wrist_distance_mm: f64,
    /// A wrist nearer to the headset than this is not tracked (mm; 0: no limit). A safety net:
    /// one trained fused model that lost the hand slid its wrist along the viewing ray towards
    /// the cameras, while no wrist of the simulated sessions comes nearer than 328 mm
    /// (`BENCHMARKS.md`, "Lost tracks come towards the cameras").
    pub min_wrist_distance_mm: f64,
    /// In the AVI-HT mode with the glove: the share of the way the wrist's rotation, carried
    /// from the last frame by the hand-back gyro, moves to the pose model's on each frame
    /// (0..=1; 1: the model's alone). Chosen on the validation subject (`BENCHMARKS.md`).
    pub wrist_rotation_gain: f64,
}

impl Default for TrackingConfig {
    fn default() -> Self {
        TrackingConfig {
            presence_threshold: 0.5,
            lost_after_frames: 3,
            single_view_wrist: false,
            max_wrist_distance_mm: 900.0,
            min_wrist_distance_mm: 200.0,
            wrist_rotation_gain: crate::tracker::WRIST_ROTATION_GAIN,
        }
    }
}

/// How the tracker uses the hand detector (`tracker::DetectionSettings`, docs/detector.md).
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(default)]
#[serde(deny_unknown_fields)]
pub struct DetectorConfig {
    /// A view shows a hand to acquire at this presence or above; 0: the threshold the model was
    /// trained with (its ONNX metadata).
    pub presence_threshold: f32,
    /// A view still shows the tracked hand at this presence or above.
    pub keep_threshold: f32,
    /// Both views at this presence or above, triangulating, are a hand to acquire (0: off).
    pub stereo_presence_threshold: f32,
    /// While tracking, check the track every this many frames (1: every frame).
    pub check_every_frames: u32,
    /// A track farther than this from the detection (camera pixels) is on the wrong thing.
    pub max_disagreement_px: f64,
    /// With both views: a track farther than this from the triangulated detection (mm) is at
    /// the wrong depth.
    pub max_disagreement_mm: f64,
    /// ... on this many frames in a row.
    pub depth_after_frames: u32,
    /// A keypoint's two rays must pass within this to be triangulated, mm.
    pub max_ray_gap_mm: f64,
    /// The published confidence halves at this mean landmark sigma of the pose model, mm.
    pub confidence_sigma_mm: f32,
    /// With one view, the wrist's depth moves this share of the way to the detector's per frame.
    pub one_view_depth_gain: f64,
    /// A pose whose keypoints project this far (px, mean) from this frame's detection is moved
    /// sideways onto it before cropping; 0: off.
    pub recentre_px: f64,
    /// ... only while the tracked wrist moves at least this fast, mm/s; 0: at any speed.
    pub recentre_min_speed_mm_s: f64,
}

impl Default for DetectorConfig {
    fn default() -> Self {
        let d = crate::tracker::DetectionSettings::default();
        DetectorConfig {
            presence_threshold: 0.0,
            keep_threshold: d.keep_threshold,
            stereo_presence_threshold: d.stereo_presence_threshold.unwrap_or(0.0),
            check_every_frames: d.check_every_frames,
            max_disagreement_px: d.max_disagreement_px,
            max_disagreement_mm: d.max_disagreement_mm,
            depth_after_frames: d.depth_after_frames,
            max_ray_gap_mm: d.max_ray_gap_mm,
            confidence_sigma_mm: d.confidence_sigma_mm,
            one_view_depth_gain: d.one_view_depth_gain,
            recentre_px: d.recentre_px,
            recentre_min_speed_mm_s: d.recentre_min_speed_mm_s,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(default)]
#[serde(deny_unknown_fields)]
pub struct EkfConfig {
    pub process_var_per_s: f64,
    pub gravity_var: f64,
    /// Variance of the vision model's finger angles, rad^2: one value, or one per finger DoF (20).
    pub vision_var: Vec<f64>,
    /// Share of the way the wrist's tilt is turned towards the glove's with the headset's gravity.
    pub wrist_tilt_share: f64,
}

impl Default for EkfConfig {
    fn default() -> Self {
        // Per finger DoF, the variance of `models/umetrack_vision.onnx`'s angles on the validation
        // subject, truth crops (`models/evaluate` writes it as `ekf_vision_var` in
        // models/eval/results.json; `avi-ht eval --subjects 4 --modes vision --crops-from-truth`
        // prints the same through the daemon); the process
        // noise and tilt share are the best of the settings models/evaluate tried on validation
        // (BENCHMARKS.md). Measured for the committed vision model (`models/umetrack_vision.md`;
        // distal flexion: its PIP variances are about 10x its MCP flexions', the DIPs' 5x);
        // measure again after retraining it.
        let vision_var = vec![
            0.00161618,
            0.00170599,
            0.00395419,
            0.0908558,
            0.000375627,
            0.0060387,
            0.0767865,
            0.039078,
            0.000265531,
            0.00633906,
            0.0886998,
            0.0446369,
            0.000371744,
            0.00732645,
            0.0877106,
            0.0436774,
            0.000640038,
            0.0078698,
            0.0835796,
            0.0415652,
        ];
        EkfConfig { process_var_per_s: 0.5, gravity_var: 0.003, vision_var, wrist_tilt_share: 0.5 }
    }
}

#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(default)]
#[serde(deny_unknown_fields)]
pub struct PublishConfig {
    /// Services are `avi-ht/<prefix>/<hand>/pose`.
    pub service_prefix: String,
    /// Also publish a pose for every glove sample (200 Hz) between camera frames: the last
    /// frame's pose carried forward by the glove (`docs/daemon.md`, "Glove-rate poses").
    pub glove_rate_poses: bool,
    /// With glove-rate poses, live: go on publishing them while a camera frame is tracked (the
    /// trackers on threads of their own); off, they wait for the frame's pose.
    pub glove_poses_while_tracking: bool,
    /// Publish the frames the tracker used, at most this many a second per camera, for a live
    /// view (`avi-ht viewer`; `docs/foxglove.md`, "Live view"); 0: off.
    pub camera_preview_hz: f64,
}

impl Default for PublishConfig {
    fn default() -> Self {
        PublishConfig {
            service_prefix: avi_ht_client::DEFAULT_PREFIX.into(),
            glove_rate_poses: false,
            glove_poses_while_tracking: true,
            camera_preview_hz: 0.0,
        }
    }
}

/// `avi-htd --record` (`docs/recording.md`, "Live recordings").
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(default)]
#[serde(deny_unknown_fields)]
pub struct RecordConfig {
    /// Record the live devices' data and the published poses into this MCAP file (relative
    /// paths against the config's folder); none: no recording.
    pub path: Option<PathBuf>,
    /// Stop recording (not tracking) after this many MiB of messages.
    pub max_mib: u64,
}

impl Default for RecordConfig {
    fn default() -> Self {
        RecordConfig { path: None, max_mib: 4096 }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("cannot read config {path}: {source}")]
    Io { path: String, source: std::io::Error },
    #[error("config {path}: {message}")]
    Parse { path: String, message: String },
    #[error("config {path}: `{key}` = {value}: {problem}")]
    Invalid { path: String, key: &'static str, value: String, problem: String },
}

impl Config {
    pub fn load(path: &Path) -> Result<Config, ConfigError> {
        let text = std::fs::read_to_string(path)
            .map_err(|source| ConfigError::Io { path: path.display().to_string(), source })?;
        let base = path.parent().map(Path::to_path_buf).unwrap_or_default();
        Config::from_toml(&text, &path.display().to_string(), &base)
    }

    pub fn from_toml(text: &str, name: &str, base_dir: &Path) -> Result<Config, ConfigError> {
        let mut config: Config =
            toml::from_str(text).map_err(|e| ConfigError::Parse { path: name.into(), message: e.to_string() })?;
        config.base_dir = base_dir.to_path_buf();
        config.validate(name)?;
        Ok(config)
    }

    /// Validates again after command-line overrides.
    pub fn revalidate(&self, name: &str) -> Result<(), ConfigError> {
        self.validate(name)
    }

    fn validate(&self, name: &str) -> Result<(), ConfigError> {
        let bad = |key: &'static str, value: String, problem: &str| ConfigError::Invalid {
            path: name.into(),
            key,
            value,
            problem: problem.into(),
        };
        let s = &self.source;
        if s.kind == SourceKind::Replay && s.recording.is_none() {
            return Err(bad("source.recording", "(missing)".into(), "a replay needs a recording"));
        }
        if !(1..=10_000).contains(&s.loops) {
            return Err(bad("source.loops", s.loops.to_string(), "must be 1..=10000"));
        }
        if let Some(path) = &self.record.path {
            if s.kind == SourceKind::Replay {
                return Err(bad(
                    "record.path",
                    format!("{path:?}"),
                    "records live devices; a replay's inputs are its recording already",
                ));
            }
        }
        if !(1..=1 << 20).contains(&self.record.max_mib) {
            return Err(bad("record.max_mib", self.record.max_mib.to_string(), "must be 1..=1048576"));
        }
        let g = &self.glove;
        if self.hand == Hands::Both && !g.serial.is_empty() {
            // Both hands' connectors would look for this one glove (docs/daemon.md, "Two hands").
            return Err(bad(
                "glove.serial",
                format!("{:?}", g.serial),
                "names one glove; with hand = \"both\" leave it empty (each hand finds its glove by its side)",
            ));
        }
        if !avi_ht_drivers::glove::protocol::SUPPORTED_RATES_HZ.contains(&g.sample_rate_hz) {
            return Err(bad("glove.sample_rate_hz", g.sample_rate_hz.to_string(), "the glove supports 100 or 200"));
        }
        if !avi_ht_drivers::glove::protocol::SUPPORTED_ACCEL_RANGES_G.contains(&g.accel_range_g) {
            return Err(bad("glove.accel_range_g", g.accel_range_g.to_string(), "must be 2, 4, 8 or 16"));
        }
        if !avi_ht_drivers::glove::protocol::SUPPORTED_GYRO_RANGES_DPS.contains(&g.gyro_range_dps) {
            return Err(bad("glove.gyro_range_dps", g.gyro_range_dps.to_string(), "must be 250, 500, 1000 or 2000"));
        }
        if g.fixed_latency_us > 20_000 {
            return Err(bad("glove.fixed_latency_us", g.fixed_latency_us.to_string(), "must be at most 20000"));
        }
        if !(10..=5000).contains(&g.timeout_ms) {
            return Err(bad("glove.timeout_ms", g.timeout_ms.to_string(), "must be 10..=5000"));
        }
        let c = &self.cameras;
        if !(100..=8000).contains(&c.pair_tolerance_us) {
            return Err(bad(
                "cameras.pair_tolerance_us",
                c.pair_tolerance_us.to_string(),
                "must be 100..=8000 (half a frame at 60 Hz)",
            ));
        }
        if c.readout_delay_us > 100_000 {
            return Err(bad("cameras.readout_delay_us", c.readout_delay_us.to_string(), "must be at most 100000"));
        }
        if !(20..=5000).contains(&c.timeout_ms) {
            return Err(bad("cameras.timeout_ms", c.timeout_ms.to_string(), "must be 20..=5000"));
        }
        if !(2..=64).contains(&c.ring_frames) {
            return Err(bad("cameras.ring_frames", c.ring_frames.to_string(), "must be 2..=64"));
        }
        if self.timing.imu_offset_us.unsigned_abs() > 500_000 {
            return Err(bad(
                "timing.imu_offset_us",
                self.timing.imu_offset_us.to_string(),
                "must be within +-500000 (the IMU history is 0.64 s)",
            ));
        }
        let i = &self.inference;
        if !(1..=16).contains(&i.intra_threads) {
            return Err(bad("inference.intra_threads", i.intra_threads.to_string(), "must be 1..=16"));
        }
        // The state ring holds frame_rate / state_rate states per model: at least 1 Hz keeps it
        // to at most 240 (the rig's highest frame rate) whatever the rig.
        if !(i.state_rate_hz.is_finite() && (1.0..=1000.0).contains(&i.state_rate_hz)) {
            return Err(bad("inference.state_rate_hz", i.state_rate_hz.to_string(), "must be in [1, 1000]"));
        }
        // 0 is off; above the cameras' highest rate every frame goes, so more says nothing.
        let preview = self.publish.camera_preview_hz;
        if !(preview.is_finite() && (preview == 0.0 || (0.1..=240.0).contains(&preview))) {
            return Err(bad("publish.camera_preview_hz", preview.to_string(), "must be 0 (off) or in [0.1, 240]"));
        }
        let t = &self.tracking;
        if !(t.presence_threshold > 0.0 && t.presence_threshold < 1.0) {
            return Err(bad("tracking.presence_threshold", t.presence_threshold.to_string(), "must be in (0, 1)"));
        }
        if !(1..=600).contains(&t.lost_after_frames) {
            return Err(bad("tracking.lost_after_frames", t.lost_after_frames.to_string(), "must be 1..=600"));
        }
        let reach = t.max_wrist_distance_mm;
        if !(reach.is_finite() && (0.0..=10_000.0).contains(&reach)) {
            return Err(bad("tracking.max_wrist_distance_mm", reach.to_string(), "must be 0 (off) or up to 10000 mm"));
        }
        let near = t.min_wrist_distance_mm;
        if !(near.is_finite() && near >= 0.0 && (reach == 0.0 || near < reach)) {
            return Err(bad(
                "tracking.min_wrist_distance_mm",
                near.to_string(),
                "must be 0 (off) or positive and below tracking.max_wrist_distance_mm",
            ));
        }
        let g = t.wrist_rotation_gain;
        if !(g.is_finite() && g > 0.0 && g <= 1.0) {
            return Err(bad(
                "tracking.wrist_rotation_gain",
                g.to_string(),
                "must be in (0, 1] (1: the pose model's rotation alone)",
            ));
        }
        let d = &self.detector;
        if !(d.presence_threshold >= 0.0 && d.presence_threshold < 1.0) {
            return Err(bad(
                "detector.presence_threshold",
                d.presence_threshold.to_string(),
                "must be 0 (the model's own) or in (0, 1)",
            ));
        }
        if !(d.keep_threshold > 0.0 && d.keep_threshold < 1.0) {
            return Err(bad("detector.keep_threshold", d.keep_threshold.to_string(), "must be in (0, 1)"));
        }
        if !(d.stereo_presence_threshold >= 0.0 && d.stereo_presence_threshold < 1.0) {
            return Err(bad(
                "detector.stereo_presence_threshold",
                d.stereo_presence_threshold.to_string(),
                "must be 0 (off) or in (0, 1)",
            ));
        }
        if !(1..=600).contains(&d.check_every_frames) {
            return Err(bad("detector.check_every_frames", d.check_every_frames.to_string(), "must be 1..=600"));
        }
        if !(d.max_disagreement_px.is_finite() && d.max_disagreement_px > 0.0 && d.max_disagreement_px <= 1000.0) {
            return Err(bad("detector.max_disagreement_px", d.max_disagreement_px.to_string(), "must be in (0, 1000]"));
        }
        if !(d.max_disagreement_mm.is_finite() && d.max_disagreement_mm > 0.0 && d.max_disagreement_mm <= 10_000.0) {
            return Err(bad(
                "detector.max_disagreement_mm",
                d.max_disagreement_mm.to_string(),
                "must be in (0, 10000]",
            ));
        }
        if !(d.confidence_sigma_mm.is_finite() && d.confidence_sigma_mm > 0.0 && d.confidence_sigma_mm <= 1000.0) {
            return Err(bad("detector.confidence_sigma_mm", d.confidence_sigma_mm.to_string(), "must be in (0, 1000]"));
        }
        if !(d.recentre_px.is_finite() && (0.0..=1000.0).contains(&d.recentre_px)) {
            return Err(bad("detector.recentre_px", d.recentre_px.to_string(), "must be 0 (off) or up to 1000 px"));
        }
        let speed = d.recentre_min_speed_mm_s;
        if !(speed.is_finite() && (0.0..=100_000.0).contains(&speed)) {
            return Err(bad(
                "detector.recentre_min_speed_mm_s",
                speed.to_string(),
                "must be 0 (any speed) or up to 100000 mm/s",
            ));
        }
        if !(d.one_view_depth_gain.is_finite() && (0.0..=1.0).contains(&d.one_view_depth_gain)) {
            return Err(bad("detector.one_view_depth_gain", d.one_view_depth_gain.to_string(), "must be in [0, 1]"));
        }
        if !(1..=600).contains(&d.depth_after_frames) {
            return Err(bad("detector.depth_after_frames", d.depth_after_frames.to_string(), "must be 1..=600"));
        }
        if !(d.max_ray_gap_mm.is_finite() && d.max_ray_gap_mm > 0.0 && d.max_ray_gap_mm <= 1000.0) {
            return Err(bad("detector.max_ray_gap_mm", d.max_ray_gap_mm.to_string(), "must be in (0, 1000]"));
        }
        let e = &self.ekf;
        if !(e.process_var_per_s > 0.0 && e.process_var_per_s.is_finite()) {
            return Err(bad("ekf.process_var_per_s", e.process_var_per_s.to_string(), "must be positive"));
        }
        if !(e.gravity_var > 0.0 && e.gravity_var.is_finite()) {
            return Err(bad("ekf.gravity_var", e.gravity_var.to_string(), "must be positive"));
        }
        if !(e.vision_var.len() == 1 || e.vision_var.len() == 20) || e.vision_var.iter().any(|v| !(*v > 0.0)) {
            return Err(bad("ekf.vision_var", format!("{:?}", e.vision_var), "must be 1 or 20 positive values"));
        }
        if !(0.0..=1.0).contains(&e.wrist_tilt_share) {
            return Err(bad("ekf.wrist_tilt_share", e.wrist_tilt_share.to_string(), "must be between 0 and 1"));
        }
        let p = &self.publish.service_prefix;
        if p.is_empty() || !p.chars().all(|ch| ch.is_ascii_alphanumeric() || ch == '-' || ch == '_') {
            return Err(bad(
                "publish.service_prefix",
                format!("{p:?}"),
                "must be non-empty letters, digits, '-' or '_'",
            ));
        }
        Ok(())
    }

    pub fn resolve(&self, p: &Path) -> PathBuf {
        if p.is_absolute() { p.to_path_buf() } else { self.base_dir.join(p) }
    }

    pub fn fusion_mode(&self) -> FusionMode {
        self.mode
    }

    /// The hands this daemon tracks, left first.
    pub fn hands(&self) -> &'static [Hand] {
        self.hand.list()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Config, ConfigError> {
        Config::from_toml(text, "t.toml", Path::new("/etc/avi-ht"))
    }

    #[test]
    fn defaults_fill_everything_but_the_hand() {
        let c = parse("hand = \"left\"").unwrap();
        assert_eq!(c.fusion_mode(), FusionMode::AviHt);
        assert_eq!(c.source.kind, SourceKind::Devices);
        assert_eq!(c.glove.sample_rate_hz, 200);
        assert_eq!(c.resolve(Path::new("models/x.onnx")), Path::new("/etc/avi-ht/models/x.onnx"));
        assert_eq!(c.resolve(Path::new("/abs/x.onnx")), Path::new("/abs/x.onnx"));
        let e = parse("mode = \"vision\"").unwrap_err().to_string();
        assert!(e.contains("t.toml") && e.contains("hand"), "{e}");
    }

    #[test]
    fn every_bad_value_is_named_with_its_key_and_value() {
        for (text, key, value) in [
            ("hand = \"left\"\n[source]\nkind = \"replay\"", "`source.recording`", "(missing)"),
            ("hand = \"left\"\n[glove]\nsample_rate_hz = 150", "`glove.sample_rate_hz`", "150"),
            ("hand = \"left\"\n[glove]\naccel_range_g = 3", "`glove.accel_range_g`", "3"),
            ("hand = \"left\"\n[glove]\ngyro_range_dps = 4000", "`glove.gyro_range_dps`", "4000"),
            ("hand = \"left\"\n[glove]\ntimeout_ms = 1", "`glove.timeout_ms`", "1"),
            ("hand = \"left\"\n[cameras]\npair_tolerance_us = 9000", "`cameras.pair_tolerance_us`", "9000"),
            ("hand = \"left\"\n[cameras]\nring_frames = 1", "`cameras.ring_frames`", "1"),
            ("hand = \"left\"\n[timing]\nimu_offset_us = 600000", "`timing.imu_offset_us`", "600000"),
            ("hand = \"left\"\n[inference]\nintra_threads = 0", "`inference.intra_threads`", "0"),
            ("hand = \"left\"\n[inference]\nstate_rate_hz = 0.0", "`inference.state_rate_hz`", "0"),
            ("hand = \"left\"\n[inference]\nstate_rate_hz = 0.00001", "`inference.state_rate_hz`", "0.00001"),
            (
                "hand = \"left\"\n[timing]\nimu_offset_us = -9223372036854775808",
                "`timing.imu_offset_us`",
                "-9223372036854775808",
            ),
            ("hand = \"left\"\n[tracking]\npresence_threshold = 1.5", "`tracking.presence_threshold`", "1.5"),
            ("hand = \"left\"\n[tracking]\nmax_wrist_distance_mm = -1.0", "`tracking.max_wrist_distance_mm`", "-1"),
            ("hand = \"left\"\n[tracking]\nmax_wrist_distance_mm = inf", "`tracking.max_wrist_distance_mm`", "inf"),
            ("hand = \"left\"\n[tracking]\nmin_wrist_distance_mm = -5.0", "`tracking.min_wrist_distance_mm`", "-5"),
            ("hand = \"left\"\n[tracking]\nmin_wrist_distance_mm = 950.0", "`tracking.min_wrist_distance_mm`", "950"),
            ("hand = \"left\"\n[record]\nmax_mib = 0", "`record.max_mib`", "0"),
            ("hand = \"left\"\n[publish]\ncamera_preview_hz = -1.0", "`publish.camera_preview_hz`", "-1"),
            ("hand = \"left\"\n[publish]\ncamera_preview_hz = 0.001", "`publish.camera_preview_hz`", "0.001"),
            ("hand = \"left\"\n[publish]\ncamera_preview_hz = nan", "`publish.camera_preview_hz`", "NaN"),
            ("hand = \"both\"\n[glove]\nserial = \"AVI-0042\"", "`glove.serial`", "\"AVI-0042\""),
            (
                "hand = \"left\"\n[source]\nkind = \"replay\"\nrecording = \"r.mcap\"\n[record]\npath = \"out.mcap\"",
                "`record.path`",
                "\"out.mcap\"",
            ),
            ("hand = \"left\"\n[tracking]\nwrist_rotation_gain = 0.0", "`tracking.wrist_rotation_gain`", "0"),
            ("hand = \"left\"\n[tracking]\nwrist_rotation_gain = 1.5", "`tracking.wrist_rotation_gain`", "1.5"),
            ("hand = \"left\"\n[detector]\nrecentre_px = -1.0", "`detector.recentre_px`", "-1"),
            ("hand = \"left\"\n[detector]\nrecentre_min_speed_mm_s = nan", "`detector.recentre_min_speed_mm_s`", "NaN"),
            ("hand = \"left\"\n[ekf]\nvision_var = [0.1, 0.2]", "`ekf.vision_var`", "[0.1, 0.2]"),
            ("hand = \"left\"\n[ekf]\ngravity_var = -1.0", "`ekf.gravity_var`", "-1"),
            ("hand = \"left\"\n[ekf]\nwrist_tilt_share = 1.5", "`ekf.wrist_tilt_share`", "1.5"),
            ("hand = \"left\"\n[publish]\nservice_prefix = \"a/b\"", "`publish.service_prefix`", "\"a/b\""),
        ] {
            let e = parse(text).unwrap_err().to_string();
            assert!(e.starts_with("config t.toml: "), "{e}");
            assert!(e.contains(&format!("{key} = {value}:")), "{text:?} gave {e}");
        }
    }

    #[test]
    fn a_bad_choice_is_a_parse_error_naming_the_key_and_the_allowed_values() {
        for (text, key, value, allowed) in [
            ("hand = \"middle\"", "hand", "\"middle\"", "\"left\", \"right\""),
            ("hand = \"left\"\nmode = \"fast\"", "mode", "\"fast\"", "\"avi-ht\", \"vision\", \"imu\", \"ekf\""),
            ("hand = \"left\"\n[source]\nkind = \"usb\"", "source.kind", "\"usb\"", "\"devices\", \"replay\""),
            ("hand = \"left\"\n[source]\npace = \"slow\"", "source.pace", "\"slow\"", "\"realtime\", \"fast\""),
        ] {
            let e = parse(text).unwrap_err().to_string();
            assert!(e.starts_with("config t.toml: "), "{e}");
            assert!(e.contains(&format!("`{key}` = {value}: must be one of {allowed}")), "{text:?} gave {e}");
        }
    }

    #[test]
    fn choices_round_trip_through_their_names() {
        let c = parse(
            "hand = \"right\"\nmode = \"ekf\"\n[source]\nkind = \"replay\"\nrecording = \"r.mcap\"\npace = \"fast\"",
        )
        .unwrap();
        assert_eq!(
            (c.hand, c.mode, c.source.kind, c.source.pace),
            (Hands::One(Hand::Right), FusionMode::Ekf, SourceKind::Replay, ReplayPace::Fast)
        );
        let text = toml::to_string(&c).unwrap();
        assert!(
            text.contains("hand = \"right\"") && text.contains("mode = \"ekf\"") && text.contains("pace = \"fast\""),
            "{text}"
        );
        assert_eq!(Config::from_toml(&text, "again", Path::new("/etc/avi-ht")).unwrap().mode, FusionMode::Ekf);
    }

    #[test]
    fn unknown_keys_and_wrong_types_are_named_by_the_parser() {
        let e = parse("hand = \"left\"\n[glove]\nsample_rate = 200").unwrap_err().to_string();
        assert!(e.contains("sample_rate") && e.contains("unknown field"), "{e}");
        let e = parse("hand = \"left\"\n[glove]\ntimeout_ms = \"100\"").unwrap_err().to_string();
        assert!(e.contains("timeout_ms") || e.contains("invalid type"), "{e}");
        let e = parse("hand = \"left\"\n[gloves]\n").unwrap_err().to_string();
        assert!(e.contains("gloves"), "{e}");
        // Evaluation and fault injection are not daemon settings (`daemon::ReplayExtras`).
        for key in ["crops_from_ground_truth = true", "glove_unplugged_s = [[1.0, 2.0]]", "cameras_missing = [1]"] {
            let e = parse(&format!("hand = \"left\"\n[source]\n{key}")).unwrap_err().to_string();
            assert!(e.contains("unknown field"), "{key}: {e}");
        }
    }
}
