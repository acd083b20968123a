//! `avi-ht detector-dataset`: training shards for the hand detector (docs/detector.md).

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Result, bail};

use crate::args::{held_out_subjects, load_glove, load_rig};

#[derive(clap::Args)]
pub struct DetectorDatasetArgs {
    #[arg(short, long, default_value = "out/detector-dataset")]
    pub output: PathBuf,
    #[arg(long, default_value_t = 6)]
    pub subjects: u32,
    /// Subjects held out for validation (comma separated; default: the last but one, 4 of 6).
    #[arg(long, value_delimiter = ',')]
    pub val_subjects: Option<Vec<u32>>,
    /// Subjects held out for testing (comma separated; default: the last, 5 of 6).
    #[arg(long, value_delimiter = ',')]
    pub test_subjects: Option<Vec<u32>>,
    /// Seconds per session (at least 10: each has time with the hand away).
    #[arg(long, default_value_t = 20.0)]
    pub seconds: f64,
    /// Keep every Nth camera frame.
    #[arg(long, default_value_t = 6)]
    pub stride: u32,
}

pub fn run(args: DetectorDatasetArgs) -> Result<()> {
    if !(10.0..=600.0).contains(&args.seconds) {
        bail!("--seconds must be between 10 and 600, got {}", args.seconds);
    }
    let (val_subjects, test_subjects) = held_out_subjects(args.subjects, args.val_subjects, args.test_subjects)?;
    let config = avi_ht_tools::detector_dataset::DetectorDatasetConfig {
        subjects: args.subjects,
        val_subjects,
        test_subjects,
        seconds_per_session: args.seconds,
        frame_stride: args.stride,
    };
    let started = Instant::now();
    let total = config.subjects as usize
        * (avi_ht_sim::activities::activity_names().len() + avi_ht_sim::activities::bimanual_activity_names().len());
    let mut done = 0;
    let bar = avi_ht_tools::progress::Progress::new("detector-dataset", total as u64, "sessions");
    let manifest = avi_ht_tools::detector_dataset::generate_detector_dataset(
        &config,
        &load_rig(None)?,
        &load_glove(None)?,
        &args.output,
        |s| {
            done += 1;
            let elapsed = started.elapsed().as_secs_f64();
            bar.println(
                &format!(
                    "{done:>3}/{total} {elapsed:>6.1} s (about {:.0} s left)  {:<5} {:<44} {:>4} frames, {:>4} views with a hand ({} with two), {} distractors",
                    elapsed / done as f64 * (total - done) as f64,
                    format!("{:?}", s.split).to_lowercase(),
                    s.file,
                    s.frames,
                    s.views_with_hand,
                    s.views_with_two_hands,
                    s.distractors
                ),
                false,
            );
            bar.step(s.file.clone());
        },
    )?;
    bar.finish();
    println!(
        "wrote {} shards, {} frames to {} in {:.1} s",
        manifest.shards.len(),
        manifest.frames,
        args.output.display(),
        manifest.wall_s
    );
    Ok(())
}
