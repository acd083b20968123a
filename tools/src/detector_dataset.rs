//! Training shards for the hand detector (`avi-ht detector-dataset`): per session one `.npz`
//! of both cameras' downsampled full frames (`avi_ht_core::detection`, the daemon's own
//! downsampling) with what each view shows of each hand. Sessions are the pose shards' subjects
//! and activities with one hand (either), and the bimanual activities with both, each with time
//! away from every view, some starting with no hand, and hand-like distractors, so that "no hand
//! here" and "which hand" are learned. Layout: `docs/detector.md`.

use std::path::Path;

use glam::DVec2;
use rayon::prelude::*;
use serde::Serialize;

use crate::dataset::{DatasetError, Split, split_of};
use crate::npz::NpzWriter;
use avi_ht_core::camera::CameraRig;
use avi_ht_core::detection::{
    DETECTOR_HEIGHT, DETECTOR_KEYPOINTS, DETECTOR_PIXELS, DETECTOR_WIDTH, downsample_for_detector, label_view,
};
use avi_ht_core::glove::GloveCalibration;
use avi_ht_core::hand::{HandSide, NUM_LANDMARKS};
use avi_ht_core::rng::Rng;
use avi_ht_sim::activities::{activity_names, bimanual_activity_names};
use avi_ht_sim::bimanual::{BimanualConfig, BimanualSession};
use avi_ht_sim::session::{FrameTruth, SessionConfig, SimSession};

pub const DETECTOR_DATASET_FORMAT: &str = "avi-ht-detector-shards/2";

#[derive(Debug, Clone)]
pub struct DetectorDatasetConfig {
    pub subjects: u32,
    pub val_subjects: Vec<u32>,
    pub test_subjects: Vec<u32>,
    pub seconds_per_session: f64,
    /// Keep every Nth camera frame.
    pub frame_stride: u32,
}

impl Default for DetectorDatasetConfig {
    /// About 22k stereo frames: 6 subjects x 18 activities x 20 s at 10 Hz.
    fn default() -> Self {
        DetectorDatasetConfig {
            subjects: 6,
            val_subjects: vec![4],
            test_subjects: vec![5],
            seconds_per_session: 20.0,
            frame_stride: 6,
        }
    }
}

/// What a session varies for the detector, drawn from its seed: the hand, its time away, the
/// distractors.
pub fn detector_session(activity: usize, subject: u32, seconds: f64) -> SessionConfig {
    // Session number 7: not a pose shard's session, so these are other takes of the activity.
    let mut config = SessionConfig::new(activity, subject, 7, seconds);
    let mut rng = Rng::new(config.seed).fork("detector-session");
    config.side = if rng.uniform() < 0.5 { HandSide::Left } else { HandSide::Right };
    config.hand_away = away_times(&mut rng, seconds);
    config.distractors = if rng.uniform() < 0.4 { 0 } else { 1 + (rng.uniform() * 4.0) as u32 };
    config
}

/// A hand's time away from every view: in 30% of sessions from the start, and once later on.
fn away_times(rng: &mut Rng, seconds: f64) -> Vec<(f64, f64)> {
    let mut away = Vec::new();
    if rng.uniform() < 0.3 {
        away.push((0.0, rng.range(1.5, 4.0)));
    }
    let start = rng.range(0.45, 0.65) * seconds;
    away.push((start, start + rng.range(2.5, 0.3 * seconds)));
    away
}

/// A two-hand session of bimanual activity `activity` for the detector: each hand away at its
/// own times (so some frames show one hand, some both, some none), distractors on the table.
pub fn bimanual_detector_session(activity: usize, subject: u32, seconds: f64) -> BimanualConfig {
    let mut config = BimanualConfig::new(activity, subject, 7, seconds);
    let mut rng = Rng::new(config.hand(HandSide::Right).seed).fork("detector-session");
    for side in HandSide::BOTH {
        config.hand_mut(side).hand_away = away_times(&mut rng, seconds);
    }
    config.hand_mut(HandSide::Right).distractors =
        if rng.uniform() < 0.4 { 0 } else { 1 + (rng.uniform() * 4.0) as u32 };
    config
}

#[derive(Debug, Clone, Serialize)]
pub struct DetectorShardSummary {
    pub file: String,
    pub split: Split,
    pub activity: String,
    pub subject: u32,
    /// "left", "right" or "both".
    pub side: String,
    pub distractors: u32,
    pub frames: usize,
    /// Views (of 2 per frame) that show a hand, and of those the ones that show both.
    pub views_with_hand: usize,
    pub views_with_two_hands: usize,
}

const SIDES: usize = 2;
const K: usize = DETECTOR_KEYPOINTS.len();

/// One stereo frame's shard row: indices are [view][side] (side 0 left, 1 right).
struct FrameRecord {
    images: Vec<u8>,
    present: [u8; 2 * SIDES],
    cells: [u16; 2 * SIDES * 2],
    keypoints: [f32; 2 * SIDES * K * 2],
    landmarks_in_image: [u8; 2 * SIDES],
}

/// The shard row of a rendered frame: its images, and each hand in `hands` labelled on its side.
fn frame_record(rig: &CameraRig, images: &[Vec<u8>], hands: &[(HandSide, &FrameTruth)]) -> FrameRecord {
    let mut record = FrameRecord {
        images: vec![0; 2 * DETECTOR_PIXELS],
        present: [0; 2 * SIDES],
        cells: [0; 2 * SIDES * 2],
        keypoints: [0.0; 2 * SIDES * K * 2],
        landmarks_in_image: [0; 2 * SIDES],
    };
    let mut input = [0.0f32; DETECTOR_PIXELS];
    for (v, camera) in rig.cameras.iter().enumerate().take(2) {
        if downsample_for_detector(&images[v], camera.width as usize, camera.height as usize, &mut input).is_ok() {
            for (d, s) in record.images[v * DETECTOR_PIXELS..(v + 1) * DETECTOR_PIXELS].iter_mut().zip(&input) {
                *d = (s * 255.0).round() as u8;
            }
        }
        for &(side, truth) in hands {
            let at = v * SIDES + side.index();
            let view = &truth.views[v];
            let pixels: [Option<DVec2>; NUM_LANDMARKS] = view.landmarks_in_camera.map(|p| camera.project(p));
            let in_image = pixels.map(|p| p.is_some_and(|p| camera.in_image(p, 0.0)));
            record.landmarks_in_image[at] = in_image.iter().filter(|&&i| i).count() as u8;
            if let Some(label) = label_view(&pixels, &in_image) {
                record.present[at] = 1;
                record.cells[2 * at] = label.cell.0 as u16;
                record.cells[2 * at + 1] = label.cell.1 as u16;
                for (k, p) in label.keypoints.iter().enumerate() {
                    let i = (at * K + k) * 2;
                    record.keypoints[i] = p.x as f32;
                    record.keypoints[i + 1] = p.y as f32;
                }
            }
        }
    }
    record
}

/// What a shard is of: its name's parts and its sessions' settings.
struct ShardOf<'a> {
    activity: &'a str,
    activity_id: u32,
    subject: u32,
    side: &'a str,
    distractors: u32,
    split: Split,
}

/// Writes one shard of `records` (frames `indices`) into `dir`.
fn write_shard(
    of: ShardOf,
    records: &[FrameRecord],
    indices: &[u32],
    dir: &Path,
) -> Result<DetectorShardSummary, DatasetError> {
    let n = records.len();
    let file = format!("{}_s{:02}_{}.npz", of.activity, of.subject, of.side);
    let mut npz = NpzWriter::create(&dir.join(&file))?;
    npz.add(
        "images",
        &[n, 2, DETECTOR_HEIGHT, DETECTOR_WIDTH],
        &records.iter().flat_map(|r| r.images.iter().copied()).collect::<Vec<u8>>(),
    )?;
    npz.add("present", &[n, 2, SIDES], &records.iter().flat_map(|r| r.present).collect::<Vec<u8>>())?;
    npz.add("cell", &[n, 2, SIDES, 2], &records.iter().flat_map(|r| r.cells).collect::<Vec<u16>>())?;
    npz.add("keypoints", &[n, 2, SIDES, K, 2], &records.iter().flat_map(|r| r.keypoints).collect::<Vec<f32>>())?;
    npz.add(
        "landmarks_in_image",
        &[n, 2, SIDES],
        &records.iter().flat_map(|r| r.landmarks_in_image).collect::<Vec<u8>>(),
    )?;
    npz.add("two_hands", &[n], &vec![u8::from(of.side == "both"); n])?;
    npz.add("frame_index", &[n], indices)?;
    npz.add("subject", &[n], &vec![of.subject as u16; n])?;
    npz.add("activity", &[n], &vec![of.activity_id as u16; n])?;
    npz.add("distractors", &[n], &vec![of.distractors as u8; n])?;
    npz.finish()?;
    let views = |r: &FrameRecord, at_least: u8| {
        (0..2).filter(|v| r.present[v * SIDES] + r.present[v * SIDES + 1] >= at_least).count()
    };
    Ok(DetectorShardSummary {
        file,
        split: of.split,
        activity: of.activity.to_string(),
        subject: of.subject,
        side: of.side.to_string(),
        distractors: of.distractors,
        frames: n,
        views_with_hand: records.iter().map(|r| views(r, 1)).sum(),
        views_with_two_hands: records.iter().map(|r| views(r, 2)).sum(),
    })
}

/// Simulates one session and writes its detector shard.
pub fn export_detector_session(
    config: SessionConfig,
    rig: &CameraRig,
    glove: &GloveCalibration,
    frame_stride: u32,
    split: Split,
    dir: &Path,
) -> Result<DetectorShardSummary, DatasetError> {
    let session = SimSession::new(config, rig, glove)?;
    let c = &session.config;
    let stride = frame_stride.max(1);
    let chosen: Vec<_> = session.frame_timings().into_iter().filter(|t| t.index.is_multiple_of(stride)).collect();
    let records: Vec<FrameRecord> = chosen
        .par_iter()
        .map(|t| {
            let frame = session.render_frame(t);
            frame_record(rig, &frame.images, &[(c.side, &frame.truth)])
        })
        .collect();
    let indices: Vec<u32> = chosen.iter().map(|t| t.index).collect();
    let of = ShardOf {
        activity: session.activity.name,
        activity_id: c.activity as u32,
        subject: c.subject,
        side: c.side.name(),
        distractors: c.distractors,
        split,
    };
    write_shard(of, &records, &indices, dir)
}

/// Simulates one two-hand session and writes its detector shard (both hands labelled).
pub fn export_bimanual_detector_session(
    config: BimanualConfig,
    rig: &CameraRig,
    glove: &GloveCalibration,
    frame_stride: u32,
    split: Split,
    dir: &Path,
) -> Result<DetectorShardSummary, DatasetError> {
    let session = BimanualSession::new(config, rig, glove)?;
    let stride = frame_stride.max(1);
    let chosen: Vec<_> = session.frame_timings().into_iter().filter(|t| t.index.is_multiple_of(stride)).collect();
    let sides = session.config.present_sides();
    let records: Vec<FrameRecord> = chosen
        .par_iter()
        .map(|t| {
            let frame = session.render_frame(t);
            let hands: Vec<(HandSide, &FrameTruth)> = sides.iter().copied().zip(&frame.hands).collect();
            frame_record(rig, &frame.images, &hands)
        })
        .collect();
    let indices: Vec<u32> = chosen.iter().map(|t| t.index).collect();
    let head = &session.head().config;
    let of = ShardOf {
        activity: session.activity.name,
        activity_id: avi_ht_sim::activities::BIMANUAL_ID_BASE + session.config.activity as u32,
        subject: head.subject,
        side: "both",
        distractors: head.distractors,
        split,
    };
    write_shard(of, &records, &indices, dir)
}

#[derive(Debug, Clone, Serialize)]
pub struct DetectorDatasetManifest {
    pub format: String,
    pub val_subjects: Vec<u32>,
    pub test_subjects: Vec<u32>,
    pub seconds_per_session: f64,
    pub frame_stride: u32,
    pub frames: usize,
    pub wall_s: f64,
    pub shards: Vec<DetectorShardSummary>,
}

/// Every detector shard into `dir`, and `manifest.json`.
pub fn generate_detector_dataset(
    config: &DetectorDatasetConfig,
    rig: &CameraRig,
    glove: &GloveCalibration,
    dir: &Path,
    mut progress: impl FnMut(&DetectorShardSummary),
) -> Result<DetectorDatasetManifest, DatasetError> {
    let io = |source| DatasetError::Io { path: dir.display().to_string(), source };
    std::fs::create_dir_all(dir).map_err(io)?;
    let started = std::time::Instant::now();
    let mut shards = Vec::new();
    for subject in 0..config.subjects {
        let split = split_of(subject, &config.val_subjects, &config.test_subjects);
        for activity in 0..activity_names().len() {
            let session = detector_session(activity, subject, config.seconds_per_session);
            let summary = export_detector_session(session, rig, glove, config.frame_stride, split, dir)?;
            progress(&summary);
            shards.push(summary);
        }
        for activity in 0..bimanual_activity_names().len() {
            let session = bimanual_detector_session(activity, subject, config.seconds_per_session);
            let summary = export_bimanual_detector_session(session, rig, glove, config.frame_stride, split, dir)?;
            progress(&summary);
            shards.push(summary);
        }
    }
    let manifest = DetectorDatasetManifest {
        format: DETECTOR_DATASET_FORMAT.to_string(),
        val_subjects: config.val_subjects.clone(),
        test_subjects: config.test_subjects.clone(),
        seconds_per_session: config.seconds_per_session,
        frame_stride: config.frame_stride,
        frames: shards.iter().map(|s| s.frames).sum(),
        wall_s: started.elapsed().as_secs_f64(),
        shards,
    };
    let path = dir.join("manifest.json");
    std::fs::write(&path, serde_json::to_string_pretty(&manifest).unwrap_or_default())
        .map_err(|source| DatasetError::Io { path: path.display().to_string(), source })?;
    Ok(manifest)
}
