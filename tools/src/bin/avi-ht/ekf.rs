//! `avi-ht ekf`: Run the EKF fusion baseline over a split's shards, given the vision model's predictions.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result, bail};

use crate::args::{load_glove, parse_split};
use avi_htd::fusion::ekf::{EkfSettings, STATE};

#[derive(clap::Args)]
pub struct EkfArgs {
    /// Dataset directory (with manifest.json).
    #[arg(long, default_value = "out/dataset")]
    pub data: PathBuf,
    #[arg(long, default_value = "test")]
    pub split: String,
    /// Directory with one .npz of vision predictions (joint_angles, rig_from_wrist) per shard.
    #[arg(long)]
    pub predictions: PathBuf,
    #[arg(short, long)]
    pub output: PathBuf,
    /// Random-walk variance of each angle, rad^2/s.
    #[arg(long, default_value_t = EkfSettings::default().process_var_per_s)]
    pub process_var: f64,
    /// Variance of a gravity-direction component.
    #[arg(long, default_value_t = EkfSettings::default().gravity_var)]
    pub gravity_var: f64,
    /// Variance of the vision angles, rad^2: one value, or 20 comma-separated (per finger DoF).
    #[arg(long, value_delimiter = ',', default_value = "0.01")]
    pub vision_var: Vec<f64>,
    /// With the shards' headset gravity, turn the vision wrist's tilt this share of the way
    /// towards the glove's (0 to 1; 0: the wrist is vision's).
    #[arg(long, default_value_t = 0.0)]
    pub wrist_tilt_share: f64,
    /// Only the first N shards of the split (quick checks).
    #[arg(long)]
    pub max_shards: Option<usize>,
}

pub fn run(args: EkfArgs) -> Result<()> {
    let EkfArgs {
        data,
        split,
        predictions,
        output,
        process_var,
        gravity_var,
        vision_var,
        wrist_tilt_share,
        max_shards,
    } = args;
    parse_split(&split)?;
    let vision_var: [f64; STATE] = match vision_var.len() {
        1 => [vision_var[0]; STATE],
        STATE => std::array::from_fn(|i| vision_var[i]),
        n => bail!("--vision-var takes 1 or {STATE} values, got {n}"),
    };
    for (name, v) in [("--process-var", process_var), ("--gravity-var", gravity_var)]
        .into_iter()
        .chain(vision_var.iter().map(|&v| ("--vision-var", v)))
    {
        if !(v.is_finite() && v > 0.0) {
            bail!("{name} must be a positive number, got {v}");
        }
    }
    let manifest_path = data.join("manifest.json");
    let manifest: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(&manifest_path).with_context(|| format!("cannot read {}", manifest_path.display()))?,
    )
    .with_context(|| format!("{} is not JSON", manifest_path.display()))?;
    let shards = manifest["shards"].as_array().context("manifest.json has no `shards` list")?;
    std::fs::create_dir_all(&output).with_context(|| format!("cannot create {}", output.display()))?;
    if !(0.0..=1.0).contains(&wrist_tilt_share) {
        bail!("--wrist-tilt-share must be between 0 and 1, got {wrist_tilt_share}");
    }
    let settings =
        EkfSettings { process_var_per_s: process_var, gravity_var, wrist_tilt_share, ..EkfSettings::default() };
    let model = avi_ht_core::hand::default_left_hand();
    let glove = load_glove(None)?;
    let started = Instant::now();
    let mut frames = 0;
    for shard in shards.iter().filter(|s| s["split"] == split.as_str()).take(max_shards.unwrap_or(usize::MAX)) {
        let file = shard["file"].as_str().context("manifest shard without `file`")?;
        let result = avi_ht_tools::ekf_offline::fuse_shard(
            &data.join(file),
            &predictions.join(file),
            &output.join(file),
            &model,
            &glove,
            settings,
            &vision_var,
        )?;
        frames += result.frames;
    }
    println!("fused {frames} frames in {:.2} s -> {}", started.elapsed().as_secs_f64(), output.display());
    Ok(())
}
