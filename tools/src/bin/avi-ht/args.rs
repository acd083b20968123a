//! What several subcommands share: argument parsing and the default calibration.

use avi_ht_core::json::JsonFile;
use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::ValueEnum;

use avi_ht_core::camera::CameraRig;
use avi_ht_core::glove::GloveCalibration;
use avi_ht_sim::activities::activity_names;

#[derive(Clone, Copy, ValueEnum)]
pub enum Side {
    Left,
    Right,
}

pub fn parse_activity(name: &str) -> Result<usize> {
    let names = activity_names();
    if let Ok(i) = name.parse::<usize>()
        && i < names.len()
    {
        return Ok(i);
    }
    names
        .iter()
        .position(|n| *n == name)
        .with_context(|| format!("unknown activity `{name}`; known: {}", names.join(", ")))
}

pub fn parse_dropout(spec: &str) -> Result<(usize, f64, f64)> {
    let bad = || format!("--drop-sensor `{spec}` must look like N@A-B, e.g. 5@2.0-4.5");
    let (sensor, range) = spec.split_once('@').with_context(bad)?;
    let sensor = sensor.parse().with_context(bad)?;
    let (a, b) = parse_interval(range, "--drop-sensor", spec)?;
    Ok((sensor, a, b))
}

/// "A-B" seconds, A before B; `flag` and `spec` name the argument in errors.
pub fn parse_interval(range: &str, flag: &str, spec: &str) -> Result<(f64, f64)> {
    let bad = || format!("{flag} `{spec}`: the interval must look like A-B in seconds, e.g. 2.0-4.5");
    let (a, b) = range.split_once('-').with_context(bad)?;
    let (a, b) = (a.parse::<f64>().with_context(bad)?, b.parse::<f64>().with_context(bad)?);
    if !(a < b) {
        bail!("{flag} `{spec}`: start must be before end");
    }
    Ok((a, b))
}

/// Calibration file given on the command line, else the committed default, else built in.
pub fn load_rig(path: Option<PathBuf>) -> Result<CameraRig> {
    match path {
        Some(p) => CameraRig::load(&p).with_context(|| format!("loading camera rig {}", p.display())),
        None => Ok(CameraRig::default_rig()),
    }
}

pub fn load_glove(path: Option<PathBuf>) -> Result<GloveCalibration> {
    match path {
        Some(p) => GloveCalibration::load(&p).with_context(|| format!("loading glove calibration {}", p.display())),
        None => Ok(GloveCalibration::default_for(&avi_ht_core::hand::default_left_hand())),
    }
}

pub fn parse_split(name: &str) -> Result<avi_ht_tools::dataset::Split> {
    use avi_ht_tools::dataset::Split;
    match name {
        "train" => Ok(Split::Train),
        "val" => Ok(Split::Val),
        "test" => Ok(Split::Test),
        other => bail!("unknown split '{other}' in --splits (expected train, val or test)"),
    }
}
