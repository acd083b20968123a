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

/// The validation and test subjects of a run of `subjects` subjects. Unless given: the last but
/// one and the last (4 and 5 of the default 6), or none with fewer than 3 subjects (all train).
/// Given ones must be subjects of the run and in one split each.
pub fn held_out_subjects(subjects: u32, val: Option<Vec<u32>>, test: Option<Vec<u32>>) -> Result<(Vec<u32>, Vec<u32>)> {
    let default = |from_end: u32| if subjects >= 3 { vec![subjects - from_end] } else { Vec::new() };
    let val = val.unwrap_or_else(|| default(2));
    let test = test.unwrap_or_else(|| default(1));
    for (flag, list) in [("--val-subjects", &val), ("--test-subjects", &test)] {
        if let Some(s) = list.iter().find(|&&s| s >= subjects) {
            bail!("{flag} {s}: the run has subjects 0 to {} (--subjects {subjects})", subjects.saturating_sub(1));
        }
    }
    if let Some(s) = val.iter().find(|s| test.contains(s)) {
        bail!("subject {s} is in both --val-subjects and --test-subjects");
    }
    Ok((val, test))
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn held_out_subjects_default_to_the_last_two_and_must_exist() {
        assert_eq!(held_out_subjects(6, None, None).unwrap(), (vec![4], vec![5]));
        assert_eq!(held_out_subjects(1, None, None).unwrap(), (vec![], vec![]), "one subject: all train");
        assert_eq!(held_out_subjects(3, None, None).unwrap(), (vec![1], vec![2]));
        let e = held_out_subjects(1, Some(vec![4]), None).unwrap_err().to_string();
        assert!(e.contains("--val-subjects 4: the run has subjects 0 to 0"), "{e}");
        let e = held_out_subjects(6, Some(vec![2]), Some(vec![2])).unwrap_err().to_string();
        assert!(e.contains("subject 2 is in both"), "{e}");
    }
}

/// `--set section.key=value` arguments (daemon settings, `docs/daemon.md`) as (key, TOML value).
pub fn parse_overrides(set: &[String]) -> Result<Vec<(String, String)>> {
    set.iter()
        .map(|kv| match kv.split_once('=') {
            Some((k, v)) => Ok((k.trim().to_string(), v.trim().to_string())),
            None => bail!("--set {kv:?}: expected section.key=value"),
        })
        .collect()
}
