//! `avi-ht gyro-bias`: Estimate the glove's gyro biases from a recording of the glove lying still (10 s is plenty) and write the glove calibration with them.

use avi_ht_core::json::JsonFile;
use std::path::PathBuf;

use anyhow::{Context, Result};

use crate::args::load_glove;
use avi_ht_core::recording::Recording;

#[derive(clap::Args)]
pub struct GyroBiasArgs {
    pub recording: PathBuf,
    /// Glove calibration to update (default: the recording's, else the built-in one).
    #[arg(long)]
    pub glove: Option<PathBuf>,
    /// Where to write the updated glove calibration (may be the --glove file).
    #[arg(short, long)]
    pub output: PathBuf,
}

pub fn run(args: GyroBiasArgs) -> Result<()> {
    let GyroBiasArgs { recording, glove, output } = args;
    let rec = Recording::open(&recording)?;
    let mut calibration = match glove {
        Some(p) => load_glove(Some(p))?,
        None => match avi_htd::sources::replay::recorded_calibration(&rec)? {
            Some(c) => c.glove,
            None => load_glove(None)?,
        },
    };
    let estimate = avi_ht_tools::calibrate::estimate_gyro_bias(&rec, &calibration)?;
    println!(
        "{}: {:.1} s of {:.1} s still, {} samples per sensor",
        recording.display(),
        estimate.still_s,
        estimate.total_s,
        estimate.samples
    );
    println!("sensor              bias x/y/z (deg/s)          +- (deg/s)");
    for (i, (b, se)) in estimate.bias_radps.iter().zip(&estimate.standard_error_radps).enumerate() {
        let d = b.map(f64::to_degrees);
        println!(
            "{i:>2} {:<16} {:>8.3} {:>8.3} {:>8.3}   {:.4}",
            avi_ht_core::glove::SENSOR_NAMES[i],
            d[0],
            d[1],
            d[2],
            se.to_degrees()
        );
    }
    calibration.gyro_bias_radps = estimate.bias_radps.to_vec();
    std::fs::write(&output, calibration.to_json_string()).with_context(|| format!("writing {}", output.display()))?;
    println!("wrote {}", output.display());
    Ok(())
}
