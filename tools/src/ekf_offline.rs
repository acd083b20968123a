//! The EKF baseline over dataset shards: reads a split's shards and the vision model's predictions
//! for them (written by `models/`' evaluation), writes the fused angles. Used to fill the
//! "UMETrack + EKF" row of the evaluation tables with the same code the daemon runs.

use std::path::{Path, PathBuf};

use glam::{DMat3, DVec3};

use crate::npz::{NpyArray, NpzError, NpzReader, NpzWriter};
use avi_ht_core::features::{FEATURES, WINDOW_LEN};
use avi_ht_core::glove::{GloveCalibration, NUM_SENSORS};
use avi_ht_core::hand::{HandModel, HandSide, NUM_DOFS};
use avi_htd::fusion::ekf::{EkfFrame, EkfSettings, FingerEkf, STATE};
use avi_htd::fusion::tilt::canonical;

#[derive(Debug, thiserror::Error)]
pub enum OfflineEkfError {
    #[error(transparent)]
    Npz(#[from] NpzError),
    #[error("cannot read {path}: {source}")]
    Io { path: String, source: std::io::Error },
    #[error("{path}: {problem}")]
    Invalid { path: String, problem: String },
}

/// Per shard: what was fused.
#[derive(Debug, Clone)]
pub struct ShardResult {
    pub shard: PathBuf,
    pub output: PathBuf,
    pub frames: usize,
}

fn expect_shape(a: &NpyArray, path: &Path, name: &str, tail: &[usize]) -> Result<usize, OfflineEkfError> {
    let ok = a.shape.len() == tail.len() + 1 && a.shape[1..] == *tail;
    if !ok {
        return Err(OfflineEkfError::Invalid {
            path: path.display().to_string(),
            problem: format!("array `{name}` has shape {:?}, expected [N, {tail:?}]", a.shape),
        });
    }
    Ok(a.shape[0])
}

/// Runs the EKF over one shard; `predictions` holds the vision model's `joint_angles` [N,22] and
/// `rig_from_wrist` [N,4,4] for the shard's frames in order. Writes `joint_angles` and
/// `rig_from_wrist` (vision's, its tilt turned with `settings.wrist_tilt_share` where the shard
/// has the headset's gravity) to `output`.
pub fn fuse_shard(
    shard: &Path,
    predictions: &Path,
    output: &Path,
    model: &HandModel,
    glove: &GloveCalibration,
    settings: EkfSettings,
    vision_var: &[f64; STATE],
) -> Result<ShardResult, OfflineEkfError> {
    let mut data = NpzReader::open(shard)?;
    let window = data.read("imu_window")?;
    let valid = data.read("imu_valid")?;
    let exposure = data.read("exposure_ns")?;
    // Shards from before the head tracker have no headset gravity: zeros (unknown).
    let gravity = if data.has("gravity_in_rig") { Some(data.read("gravity_in_rig")?) } else { None };
    let side = if data.has("hand_side") { Some(data.read("hand_side")?) } else { None };
    let mut pred = NpzReader::open(predictions)?;
    let angles = pred.read("joint_angles")?;
    let wrist = pred.read("rig_from_wrist")?;
    let n = expect_shape(&window, shard, "imu_window", &[WINDOW_LEN, FEATURES, 3])?;
    expect_shape(&valid, shard, "imu_valid", &[NUM_SENSORS])?;
    let m = expect_shape(&angles, predictions, "joint_angles", &[NUM_DOFS])?;
    expect_shape(&wrist, predictions, "rig_from_wrist", &[4, 4])?;
    if m != n || exposure.data.len() != n {
        return Err(OfflineEkfError::Invalid {
            path: predictions.display().to_string(),
            problem: format!("{m} predictions for the {n} frames of {}", shard.display()),
        });
    }
    let mut ekf = FingerEkf::new(model, glove, settings);
    let mut fused = Vec::with_capacity(n * NUM_DOFS);
    let mut wrist_out: Vec<f32> = Vec::with_capacity(n * 16);
    let per_window = WINDOW_LEN * FEATURES * 3;
    let mut last_time: Option<f64> = None;
    for k in 0..n {
        let time_s = exposure.data[k] * 1e-9;
        if last_time.is_some_and(|t| !(0.0..=1.0).contains(&(time_s - t))) {
            ekf.reset(); // a time jump: the old state says nothing about now
        }
        last_time = Some(time_s);
        let vision: [f64; NUM_DOFS] = std::array::from_fn(|j| angles.data[k * NUM_DOFS + j]);
        let w = &window.data[k * per_window..(k + 1) * per_window];
        let imu_window: [[[f32; 3]; FEATURES]; WINDOW_LEN] = std::array::from_fn(|t| {
            std::array::from_fn(|f| std::array::from_fn(|a| w[(t * FEATURES + f) * 3 + a] as f32))
        });
        let imu_valid: [bool; NUM_SENSORS] = std::array::from_fn(|i| valid.data[k * NUM_SENSORS + i] > 0.5);
        let out = ekf.step(&EkfFrame {
            time_s,
            vision_angles: &vision,
            vision_var,
            imu_window: &imu_window,
            imu_valid: &imu_valid,
        });
        fused.extend(out.iter().map(|&a| a as f32));
        // The wrist: vision's, its tilt turned towards the glove's where the headset's gravity is known.
        let g = gravity.as_ref().map_or(DVec3::ZERO, |g| DVec3::from_slice(&g.data[3 * k..3 * k + 3]));
        let right = side.as_ref().is_some_and(|s| s.data.get(k).is_some_and(|&v| v > 0.5));
        let hand = if right { HandSide::Right } else { HandSide::Left };
        let m = &wrist.data[16 * k..16 * (k + 1)];
        let rig_from_wrist =
            DMat3::from_cols(DVec3::new(m[0], m[4], m[8]), DVec3::new(m[1], m[5], m[9]), DVec3::new(m[2], m[6], m[10]));
        let r = canonical(ekf.wrist_rotation(canonical(rig_from_wrist, hand), g, &imu_window, &imu_valid), hand);
        let mut out_m: Vec<f32> = m.iter().map(|&v| v as f32).collect();
        for row in 0..3 {
            for col in 0..3 {
                out_m[4 * row + col] = r.col(col)[row] as f32;
            }
        }
        wrist_out.extend(out_m);
    }
    let mut writer = NpzWriter::create(output)?;
    writer.add("joint_angles", &[n, NUM_DOFS], &fused)?;
    writer.add("rig_from_wrist", &[n, 4, 4], &wrist_out)?;
    writer.finish()?;
    Ok(ShardResult { shard: shard.to_path_buf(), output: output.to_path_buf(), frames: n })
}
