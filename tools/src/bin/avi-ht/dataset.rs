//! `avi-ht dataset`: Generate training shards (.npz) with crops, IMU windows and ground truth.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Result, bail};

use crate::args::{held_out_subjects, load_glove, load_rig, parse_activity, parse_split};

#[derive(clap::Args)]
pub struct DatasetArgs {
    #[arg(short, long, default_value = "out/dataset")]
    pub output: PathBuf,
    #[arg(long, default_value_t = 6)]
    pub subjects: u32,
    /// Subjects held out for validation (comma separated; default: the last but one, 4 of 6).
    #[arg(long, value_delimiter = ',')]
    pub val_subjects: Option<Vec<u32>>,
    /// Subjects held out for testing (comma separated; default: the last, 5 of 6).
    #[arg(long, value_delimiter = ',')]
    pub test_subjects: Option<Vec<u32>>,
    #[arg(long, default_value_t = 1)]
    pub sessions: u32,
    /// Seconds per session.
    #[arg(long, default_value_t = 30.0)]
    pub seconds: f64,
    /// Keep every Nth camera frame (6: 10 Hz of the 60 Hz stream).
    #[arg(long, default_value_t = 6)]
    pub stride: u32,
    /// Only these activities (names or indices, comma separated).
    #[arg(long, value_delimiter = ',')]
    pub activities: Vec<String>,
    /// Only the subjects of these splits (train, val, test; comma separated).
    #[arg(long, value_delimiter = ',')]
    pub splits: Vec<String>,
    /// Factor on the simulated IMU white-noise densities (the noise sensitivity study).
    #[arg(long, default_value_t = 1.0)]
    pub imu_noise_scale: f64,
    /// Factor on the simulated IMU turn-on biases and bias random walks (the same study).
    #[arg(long, default_value_t = 1.0)]
    pub imu_bias_scale: f64,
    /// Fingers lift off a held object while it is manipulated, rad per unit squared noise
    /// (docs/simulator.md; 0 = none, the default and what the committed models are trained on).
    #[arg(long, default_value_t = avi_ht_sim::session::DEFAULT_FINGER_LIFT_RAD)]
    pub finger_lift: f64,
    /// Distal finger joints (PIP, DIP, the thumb's IP) flex independently of the MCP by this
    /// much, rad (docs/simulator.md; the default is what the committed models are trained on;
    /// 0 = lockstep).
    #[arg(long, default_value_t = avi_ht_sim::session::DEFAULT_DISTAL_FLEX_RAD)]
    pub distal_flex: f64,
    /// Also the bimanual activities (docs/simulator.md), both hands in the scene: a shard per
    /// hand, whose crops may hold the other hand (not in the committed models' data).
    #[arg(long)]
    pub bimanual: bool,
    /// With --bimanual: only the bimanual sessions (a dataset to train on beside a one-hand
    /// one: `avi_ht.train --data DIR DIR2`; or to score two-hand sessions alone).
    #[arg(long, requires = "bimanual")]
    pub no_one_hand: bool,
}

pub fn run(args: DatasetArgs) -> Result<()> {
    let DatasetArgs {
        output,
        subjects,
        val_subjects,
        test_subjects,
        sessions,
        seconds,
        stride,
        activities,
        splits,
        imu_noise_scale,
        imu_bias_scale,
        finger_lift,
        distal_flex,
        bimanual,
        no_one_hand,
    } = args;
    if !(0.0..=100.0).contains(&imu_noise_scale) {
        bail!("--imu-noise-scale must be between 0 and 100, got {imu_noise_scale}");
    }
    if !(0.0..=100.0).contains(&imu_bias_scale) {
        bail!("--imu-bias-scale must be between 0 and 100, got {imu_bias_scale}");
    }
    if !(0.0..=2.0).contains(&finger_lift) {
        bail!("--finger-lift must be between 0 and 2 rad, got {finger_lift}");
    }
    if !(0.0..=1.0).contains(&distal_flex) {
        bail!("--distal-flex must be between 0 and 1 rad, got {distal_flex}");
    }
    let (val_subjects, test_subjects) = held_out_subjects(subjects, val_subjects, test_subjects)?;
    let config = avi_ht_tools::dataset::DatasetConfig {
        subjects,
        val_subjects,
        test_subjects,
        sessions_per_activity: sessions,
        seconds_per_session: seconds,
        frame_stride: stride,
        activities: activities.iter().map(|a| parse_activity(a)).collect::<Result<_>>()?,
        splits: splits.iter().map(|s| parse_split(s)).collect::<Result<_>>()?,
        imu_noise_scale,
        imu_bias_scale,
        finger_lift_rad: finger_lift,
        distal_flex_rad: distal_flex,
        bimanual,
        one_hand: !no_one_hand,
    };
    let rig = load_rig(None)?;
    let glove = load_glove(None)?;
    let started = Instant::now();
    let bar = avi_ht_tools::progress::Progress::new("dataset", config.shards() as u64, "shards");
    let manifest = avi_ht_tools::dataset::generate(&config, &rig, &glove, &output, |s| {
        bar.println(
            &format!(
                "{:>7.1} s  {:<5} {:<40} {:>4} frames  occlusion {:.2}  (no IMU window {}, views without crop {})",
                started.elapsed().as_secs_f64(),
                format!("{:?}", s.split).to_lowercase(),
                s.file,
                s.frames,
                s.mean_occlusion_ratio,
                s.frames_without_imu_window,
                s.views_without_crop
            ),
            false,
        );
        bar.step(s.file.clone());
    })?;
    bar.finish();
    println!(
        "wrote {} shards, {} frames, {:.1} MB to {} in {:.1} s ({:.1} frames/s)",
        manifest.shards.len(),
        manifest.frames,
        manifest.bytes as f64 / 1e6,
        output.display(),
        manifest.wall_s,
        manifest.frames_per_s
    );
    Ok(())
}
