//! Training shards (`avi-ht dataset`): per session one `.npz` with crops made by the tracker's
//! crop code, IMU windows made by the tracker's feature code, and ground truth. Layout and
//! split rules: `docs/dataset.md`.

use std::path::{Path, PathBuf};

use rayon::prelude::*;
use serde::Serialize;

use crate::npz::{NpzError, NpzWriter};
use avi_ht_core::camera::CameraRig;
use avi_ht_core::crop::{CROP_PIXELS, affine_to_row_major, crop_view, hand_points};
use avi_ht_core::features::{
    FEATURES, HeadPoseTrack, ImuFeatureBuilder, ImuScales, ImuStream, ImuWindow, ReceivedHeadPose, WINDOW_LEN,
    model_gravity,
};
use avi_ht_core::glove::{GloveCalibration, NUM_SENSORS};
use avi_ht_core::hand::{HandSide, NUM_DOFS, NUM_LANDMARKS};
use avi_ht_sim::activities::{activity_names, bimanual_activity_names};
use avi_ht_sim::bimanual::{BimanualConfig, BimanualSession};
use avi_ht_sim::head_tracker::TimedHeadPose;
use avi_ht_sim::session::{FrameTiming, SessionConfig, SessionError, SimSession};

/// Fixed part of the simulated glove's delivery latency: the 0.35-ms ready delay, 0.08 ms on
/// the host, and the mean (0.5 ms) of the wait for the next USB frame, whose phase against the
/// glove's sampling is constant within a session but unknown.
pub const SIM_GLOVE_FIXED_LATENCY_NS: i64 = 930_000;
/// Frames before this session time (s) are left out of shards and evaluations: the IMU filters
/// are still settling.
pub const WARMUP_S: f64 = 1.0;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Split {
    Train,
    Val,
    Test,
}

/// Split by subject: whole subjects (and so all their sessions) go to one split.
pub fn split_of(subject: u32, val_subjects: &[u32], test_subjects: &[u32]) -> Split {
    if test_subjects.contains(&subject) {
        Split::Test
    } else if val_subjects.contains(&subject) {
        Split::Val
    } else {
        Split::Train
    }
}

#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    #[error(transparent)]
    Session(#[from] SessionError),
    #[error(transparent)]
    Bimanual(#[from] avi_ht_sim::bimanual::BimanualError),
    #[error(transparent)]
    Npz(#[from] NpzError),
    #[error("cannot write {path}: {source}")]
    Io { path: String, source: std::io::Error },
}

#[derive(Debug, Clone, Serialize)]
pub struct ShardSummary {
    pub file: String,
    pub split: Split,
    pub activity: String,
    pub subject: u32,
    pub session: u32,
    pub frames: usize,
    pub frames_without_imu_window: usize,
    pub views_without_crop: usize,
    pub mean_occlusion_ratio: f64,
}

struct FrameRecord {
    crops: Vec<u8>,
    intrinsics: [f32; 6],
    rig_from_crop: [f32; 32],
    crop_valid: [u8; 2],
    truth: avi_ht_sim::session::FrameTruth,
}

/// Both crops of `hand` in the frame's `images`, made from the hand's pose at the previous frame
/// (what a tracker has), with the hand's truth of the frame. `head` is the session whose head
/// the images were rendered from: the hand's own, or in a two-hand scene the one
/// `BimanualSession::head` names (each hand's session has a head motion of its own, and only
/// that one is the cameras').
fn frame_record(
    hand: &SimSession,
    head: &SimSession,
    images: &[Vec<u8>],
    truth: avi_ht_sim::session::FrameTruth,
    previous: &FrameTiming,
) -> FrameRecord {
    let prior = hand.motion.state_at(previous.exposure_s);
    let world_from_rig = head.motion.state_at(previous.exposure_s).world_from_rig;
    let rig_from_wrist = world_from_rig.inverse() * prior.world_from_wrist;
    let points_in_rig = hand_points(&hand.model, &prior.angles, rig_from_wrist, hand.config.side);
    let mut record = FrameRecord {
        crops: vec![0; 2 * CROP_PIXELS],
        intrinsics: [0.0; 6],
        rig_from_crop: [0.0; 32],
        crop_valid: [0; 2],
        truth,
    };
    for (v, camera) in hand.cameras.rig.cameras.iter().enumerate().take(2) {
        let pixels: &mut [u8; CROP_PIXELS] =
            (&mut record.crops[v * CROP_PIXELS..(v + 1) * CROP_PIXELS]).try_into().expect("one crop");
        let Some(view) = crop_view(camera, &images[v], &points_in_rig, hand.config.side, pixels) else {
            continue;
        };
        record.intrinsics[3 * v..3 * v + 3].copy_from_slice(&view.intrinsics);
        record.rig_from_crop[16 * v..16 * (v + 1)].copy_from_slice(&view.rig_from_crop);
        record.crop_valid[v] = 1;
    }
    record
}

/// The frames of a session that go into its shard (positions in `timings`): every
/// `frame_stride`-th camera frame after the warm-up, never the first (its crops need a previous
/// frame).
pub fn shard_frames(timings: &[FrameTiming], frame_stride: u32) -> Vec<usize> {
    let stride = frame_stride.max(1);
    (1..timings.len())
        .filter(|&i| timings[i].index.is_multiple_of(stride) && timings[i].exposure_s >= WARMUP_S)
        .collect()
}

/// One hand's IMU windows and headset gravity at the `chosen` frames: causal, in host-time
/// order, exactly as a tracker would build them from its glove's reports and the head poses
/// that had arrived with each frame.
fn imu_inputs(
    hand: &SimSession,
    timings: &[FrameTiming],
    chosen: &[usize],
    head_poses: &[TimedHeadPose],
) -> (Vec<Option<ImuWindow>>, Vec<f32>) {
    let side = hand.config.side;
    let (reports, _) = hand.glove_reports();
    let mut stream = ImuStream::new(ImuScales::new(&hand.device_info(), &hand.glove), SIM_GLOVE_FIXED_LATENCY_NS);
    let mut builder = ImuFeatureBuilder::new(&hand.glove, side);
    let mut windows: Vec<Option<ImuWindow>> = Vec::with_capacity(chosen.len());
    let mut head = HeadPoseTrack::default();
    let mut gravity: Vec<f32> = Vec::with_capacity(3 * chosen.len());
    let (mut next, mut next_pose) = (0, 0);
    for &i in chosen {
        let t = &timings[i];
        while next < reports.len() && reports[next].host_receive_ns <= t.arrival_ns {
            if let Some(sample) = stream.push_report(&reports[next].bytes, reports[next].host_receive_ns) {
                builder.push(&sample);
            }
            next += 1;
        }
        while next_pose < head_poses.len() && head_poses[next_pose].arrival_ns <= t.arrival_ns {
            let p = &head_poses[next_pose];
            head.push(ReceivedHeadPose { receive_ns: p.arrival_ns, pose: p.pose });
            next_pose += 1;
        }
        let mut w = ImuWindow::default();
        windows.push(builder.window(t.exposure_ns, 0, &mut w).ok().map(|_| w));
        gravity.extend(model_gravity(head.gravity_in_rig(t.exposure_ns, t.arrival_ns), side));
    }
    (windows, gravity)
}

/// Simulates one session and writes its shard. Returns its summary.
pub fn export_session(
    config: SessionConfig,
    rig: &CameraRig,
    glove: &GloveCalibration,
    frame_stride: u32,
    split: Split,
    dir: &Path,
) -> Result<ShardSummary, DatasetError> {
    let session = SimSession::new(config, rig, glove)?;
    let timings = session.frame_timings();
    let chosen = shard_frames(&timings, frame_stride);
    let (windows, gravity) = imu_inputs(&session, &timings, &chosen, &session.head_poses());
    let records: Vec<FrameRecord> = chosen
        .par_iter()
        .map(|&i| {
            let frame = session.render_frame(&timings[i]);
            frame_record(&session, &session, &frame.images, frame.truth, &timings[i - 1])
        })
        .collect();
    let c = &session.config;
    let file = format!("{}_s{:02}_n{:02}.npz", session.activity.name, c.subject, c.session);
    write_shard(&session, session.activity.name, file, &records, &windows, &gravity, split, dir)
}

/// Simulates one bimanual session (both hands in the scene) and writes a shard per hand: each
/// hand's crops (the other hand may be in them), its own glove's IMU windows and its truth.
/// Returns the left hand's summary, then the right's.
pub fn export_bimanual_session(
    config: BimanualConfig,
    rig: &CameraRig,
    glove: &GloveCalibration,
    frame_stride: u32,
    split: Split,
    dir: &Path,
) -> Result<[ShardSummary; 2], DatasetError> {
    let session = BimanualSession::new(config, rig, glove)?;
    let timings = session.frame_timings();
    let chosen = shard_frames(&timings, frame_stride);
    let head_poses = session.head_poses();
    let sides = session.config.present_sides();
    let of_side = |side: HandSide| sides.iter().position(|s| *s == side).expect("both hands are in the scene");
    // One render per frame for both hands' crops.
    let (left, right): (Vec<FrameRecord>, Vec<FrameRecord>) = chosen
        .par_iter()
        .map(|&i| {
            let frame = session.render_frame(&timings[i]);
            let [left, right] = HandSide::BOTH.map(|side| {
                let truth = frame.hands[of_side(side)].clone();
                frame_record(session.hand(side), session.head(), &frame.images, truth, &timings[i - 1])
            });
            (left, right)
        })
        .unzip();
    let name = session.activity.name;
    let write = |side: HandSide, records: &[FrameRecord]| {
        let hand = session.hand(side);
        let (windows, gravity) = imu_inputs(hand, &timings, &chosen, &head_poses);
        let c = &hand.config;
        let file = format!("{name}_{}_s{:02}_n{:02}.npz", side.name(), c.subject, c.session);
        write_shard(hand, name, file, records, &windows, &gravity, split, dir)
    };
    Ok([write(HandSide::Left, &left)?, write(HandSide::Right, &right)?])
}

/// Writes one hand's shard (`docs/dataset.md`). Returns its summary.
#[allow(clippy::too_many_arguments)]
fn write_shard(
    hand: &SimSession,
    activity_name: &str,
    file: String,
    records: &[FrameRecord],
    windows: &[Option<ImuWindow>],
    gravity: &[f32],
    split: Split,
    dir: &Path,
) -> Result<ShardSummary, DatasetError> {
    let c = &hand.config;
    let n = records.len();
    let path: PathBuf = dir.join(&file);
    let mut npz = NpzWriter::create(&path)?;
    let flat = |f: &dyn Fn(&FrameRecord) -> Vec<f32>| records.iter().flat_map(f).collect::<Vec<f32>>();
    npz.add("crops", &[n, 2, 96, 96], &records.iter().flat_map(|r| r.crops.iter().copied()).collect::<Vec<u8>>())?;
    npz.add("crop_intrinsics", &[n, 2, 3], &flat(&|r| r.intrinsics.to_vec()))?;
    npz.add("rig_from_crop", &[n, 2, 4, 4], &flat(&|r| r.rig_from_crop.to_vec()))?;
    npz.add("crop_valid", &[n, 2], &records.iter().flat_map(|r| r.crop_valid).collect::<Vec<u8>>())?;
    let imu: Vec<f32> = windows
        .iter()
        .flat_map(|w| match w {
            Some(w) => w.features.iter().flatten().flatten().copied().collect::<Vec<f32>>(),
            None => vec![0.0; WINDOW_LEN * FEATURES * 3],
        })
        .collect();
    npz.add("imu_window", &[n, WINDOW_LEN, FEATURES, 3], &imu)?;
    let imu_valid: Vec<u8> = windows
        .iter()
        .flat_map(|w| match w {
            Some(w) => w.sensor_valid.map(|v| v as u8),
            None => [0; NUM_SENSORS],
        })
        .collect();
    npz.add("imu_valid", &[n, NUM_SENSORS], &imu_valid)?;
    npz.add("gravity_in_rig", &[n, 3], gravity)?;
    npz.add("joint_angles", &[n, NUM_DOFS], &flat(&|r| r.truth.angles.map(|a| a as f32).to_vec()))?;
    npz.add("rig_from_wrist", &[n, 4, 4], &flat(&|r| affine_to_row_major(r.truth.rig_from_wrist()).to_vec()))?;
    let rig_from_world = |r: &FrameRecord| r.truth.world_from_rig.inverse();
    npz.add(
        "landmarks_rig",
        &[n, NUM_LANDMARKS, 3],
        &flat(&|r| {
            r.truth
                .landmarks_in_world
                .iter()
                .flat_map(|p| rig_from_world(r).transform_point3(*p).as_vec3().to_array())
                .collect()
        }),
    )?;
    npz.add(
        "landmarks_camera",
        &[n, 2, NUM_LANDMARKS, 3],
        &flat(&|r| {
            r.truth
                .views
                .iter()
                .take(2)
                .flat_map(|v| v.landmarks_in_camera.iter().flat_map(|p| p.as_vec3().to_array()))
                .collect()
        }),
    )?;
    npz.add(
        "visibility",
        &[n, 2, NUM_LANDMARKS],
        &records
            .iter()
            .flat_map(|r| r.truth.views.iter().take(2).flat_map(|v| v.visibility.map(|x| x as u8)))
            .collect::<Vec<u8>>(),
    )?;
    npz.add("occlusion_ratio", &[n], &records.iter().map(|r| r.truth.occlusion_ratio() as f32).collect::<Vec<f32>>())?;
    npz.add("world_from_rig", &[n, 4, 4], &flat(&|r| affine_to_row_major(r.truth.world_from_rig).to_vec()))?;
    npz.add("exposure_ns", &[n], &records.iter().map(|r| r.truth.timing.exposure_ns).collect::<Vec<u64>>())?;
    npz.add("frame_index", &[n], &records.iter().map(|r| r.truth.timing.index).collect::<Vec<u32>>())?;
    npz.add("activity", &[n], &vec![c.activity as u16; n])?;
    npz.add("subject", &[n], &vec![c.subject as u16; n])?;
    npz.add("session", &[n], &vec![c.session as u16; n])?;
    npz.add("hand_side", &[n], &vec![u8::from(c.side == HandSide::Right); n])?;
    npz.add("hand_scale", &[n], &vec![hand.model.hand_scale as f32; n])?;
    npz.finish()?;

    Ok(ShardSummary {
        file,
        split,
        activity: activity_name.to_string(),
        subject: c.subject,
        session: c.session,
        frames: n,
        frames_without_imu_window: windows.iter().filter(|w| w.is_none()).count(),
        views_without_crop: records.iter().map(|r| r.crop_valid.iter().filter(|v| **v == 0).count()).sum(),
        mean_occlusion_ratio: records.iter().map(|r| r.truth.occlusion_ratio()).sum::<f64>() / n.max(1) as f64,
    })
}

#[derive(Debug, Clone, Serialize)]
pub struct DatasetManifest {
    pub format: String,
    pub activities: Vec<&'static str>,
    pub subjects: Vec<u32>,
    pub val_subjects: Vec<u32>,
    pub test_subjects: Vec<u32>,
    pub sessions_per_activity: u32,
    pub seconds_per_session: f64,
    pub frame_stride: u32,
    pub imu_noise_scale: f64,
    pub imu_bias_scale: f64,
    pub finger_lift_rad: f64,
    pub distal_flex_rad: f64,
    /// Whether the bimanual activities are in it (a shard per hand of each session).
    pub bimanual: bool,
    /// Whether the one-hand activities are in it.
    pub one_hand: bool,
    /// The bimanual activities' names: a shard's `activity` id `bimanual_id_base + i` is the
    /// i-th (`docs/dataset.md`).
    pub bimanual_activities: Vec<&'static str>,
    pub bimanual_id_base: u32,
    pub frames: usize,
    pub bytes: u64,
    pub wall_s: f64,
    pub frames_per_s: f64,
    pub shards: Vec<ShardSummary>,
}

pub const DATASET_FORMAT: &str = "avi-ht-shards/1";

#[derive(Debug, Clone)]
pub struct DatasetConfig {
    pub subjects: u32,
    pub val_subjects: Vec<u32>,
    pub test_subjects: Vec<u32>,
    pub sessions_per_activity: u32,
    pub seconds_per_session: f64,
    pub frame_stride: u32,
    /// Activity indices; all when empty.
    pub activities: Vec<usize>,
    /// Only subjects of these splits; all when empty (e.g. regenerate just the test split).
    pub splits: Vec<Split>,
    /// Factor on the simulated IMU white-noise densities (1 = the default glove).
    pub imu_noise_scale: f64,
    /// Factor on the simulated IMU turn-on biases and bias random walks (1 = the default glove).
    pub imu_bias_scale: f64,
    /// The sessions' finger lift-off (`SessionConfig::finger_lift_rad`).
    pub finger_lift_rad: f64,
    /// The sessions' distal flexion independent of the MCP (`SessionConfig::distal_flex_rad`).
    pub distal_flex_rad: f64,
    /// Also every bimanual activity, both hands in the scene, a shard per hand.
    pub bimanual: bool,
    /// The one-hand activities' sessions (off: the bimanual ones only, a dataset to train on
    /// beside a one-hand one).
    pub one_hand: bool,
}

impl Default for DatasetConfig {
    /// About 31k frames: 6 subjects x 18 activities x 29 s at 10 Hz.
    fn default() -> Self {
        DatasetConfig {
            subjects: 6,
            val_subjects: vec![4],
            test_subjects: vec![5],
            sessions_per_activity: 1,
            seconds_per_session: 30.0,
            frame_stride: 6,
            activities: Vec::new(),
            splits: Vec::new(),
            imu_noise_scale: 1.0,
            imu_bias_scale: 1.0,
            finger_lift_rad: avi_ht_sim::session::DEFAULT_FINGER_LIFT_RAD,
            distal_flex_rad: avi_ht_sim::session::DEFAULT_DISTAL_FLEX_RAD,
            bimanual: false,
            one_hand: true,
        }
    }
}

impl DatasetConfig {
    /// How many shards `generate` writes: one per one-hand session, two per bimanual one.
    pub fn shards(&self) -> usize {
        let activities = match (self.one_hand, self.activities.is_empty()) {
            (false, _) => 0,
            (true, true) => activity_names().len(),
            (true, false) => self.activities.len(),
        };
        let bimanual = if self.bimanual { 2 * bimanual_activity_names().len() } else { 0 };
        let subjects = (0..self.subjects)
            .filter(|&s| {
                let split = split_of(s, &self.val_subjects, &self.test_subjects);
                self.splits.is_empty() || self.splits.contains(&split)
            })
            .count();
        subjects * (activities + bimanual) * self.sessions_per_activity as usize
    }

    /// One hand's session settings as the config asks for them.
    fn session(&self, activity: usize, subject: u32, session: u32) -> SessionConfig {
        let mut c = SessionConfig::new(activity, subject, session, self.seconds_per_session);
        self.apply(&mut c);
        c
    }

    fn apply(&self, c: &mut SessionConfig) {
        c.imu = c.imu.with_noise_scale(self.imu_noise_scale).with_bias_scale(self.imu_bias_scale);
        c.finger_lift_rad = self.finger_lift_rad;
        c.distal_flex_rad = self.distal_flex_rad;
    }
}

/// Generates every shard into `dir` and writes `manifest.json`.
pub fn generate(
    config: &DatasetConfig,
    rig: &CameraRig,
    glove: &GloveCalibration,
    dir: &Path,
    mut progress: impl FnMut(&ShardSummary),
) -> Result<DatasetManifest, DatasetError> {
    let io = |source| DatasetError::Io { path: dir.display().to_string(), source };
    std::fs::create_dir_all(dir).map_err(io)?;
    let names = activity_names();
    let activities: Vec<usize> =
        if config.activities.is_empty() { (0..names.len()).collect() } else { config.activities.clone() };
    let started = std::time::Instant::now();
    let mut shards = Vec::new();
    for subject in 0..config.subjects {
        let split = split_of(subject, &config.val_subjects, &config.test_subjects);
        if !config.splits.is_empty() && !config.splits.contains(&split) {
            continue;
        }
        for &activity in activities.iter().filter(|_| config.one_hand) {
            for session in 0..config.sessions_per_activity {
                let session_config = config.session(activity, subject, session);
                let summary = export_session(session_config, rig, glove, config.frame_stride, split, dir)?;
                progress(&summary);
                shards.push(summary);
            }
        }
        let bimanual = if config.bimanual { bimanual_activity_names().len() } else { 0 };
        for activity in 0..bimanual {
            for session in 0..config.sessions_per_activity {
                let mut both = BimanualConfig::new(activity, subject, session, config.seconds_per_session);
                both.hands.iter_mut().for_each(|c| config.apply(c));
                for summary in export_bimanual_session(both, rig, glove, config.frame_stride, split, dir)? {
                    progress(&summary);
                    shards.push(summary);
                }
            }
        }
    }
    let wall_s = started.elapsed().as_secs_f64();
    let frames = shards.iter().map(|s| s.frames).sum();
    let bytes = shards.iter().filter_map(|s| std::fs::metadata(dir.join(&s.file)).ok()).map(|m| m.len()).sum();
    let manifest = DatasetManifest {
        format: DATASET_FORMAT.to_string(),
        activities: names,
        subjects: (0..config.subjects).collect(),
        val_subjects: config.val_subjects.clone(),
        test_subjects: config.test_subjects.clone(),
        sessions_per_activity: config.sessions_per_activity,
        seconds_per_session: config.seconds_per_session,
        frame_stride: config.frame_stride,
        imu_noise_scale: config.imu_noise_scale,
        imu_bias_scale: config.imu_bias_scale,
        finger_lift_rad: config.finger_lift_rad,
        distal_flex_rad: config.distal_flex_rad,
        bimanual: config.bimanual,
        one_hand: config.one_hand,
        bimanual_activities: bimanual_activity_names(),
        bimanual_id_base: avi_ht_sim::activities::BIMANUAL_ID_BASE,
        frames,
        bytes,
        wall_s,
        frames_per_s: frames as f64 / wall_s.max(1e-9),
        shards,
    };
    let json = serde_json::to_string_pretty(&manifest).unwrap_or_default();
    let manifest_path = dir.join("manifest.json");
    std::fs::write(&manifest_path, json)
        .map_err(|source| DatasetError::Io { path: manifest_path.display().to_string(), source })?;
    Ok(manifest)
}
