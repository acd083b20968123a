//! `avi-ht eval`: Accuracy through the daemon: the test split's sessions replayed through the daemon in each fusion mode, the published poses scored with the paper's Table 1.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use avi_ht_tools::progress::Progress;

use crate::args::{load_glove, load_rig, parse_activity, parse_interval};

#[derive(clap::Args)]
pub struct EvalArgs {
    /// Test subjects (comma separated; the dataset's test split is subject 5).
    #[arg(long, value_delimiter = ',', default_value = "5")]
    pub subjects: Vec<u32>,
    /// Only these activities (names or indices, comma separated; default all 18).
    #[arg(long, value_delimiter = ',')]
    pub activities: Vec<String>,
    /// Seconds per session (the dataset's is 30).
    #[arg(long, default_value_t = 30.0)]
    pub seconds: f64,
    /// Fusion modes to evaluate (comma separated).
    #[arg(long, value_delimiter = ',', default_value = "vision,ekf,imu,avi-ht")]
    pub modes: Vec<String>,
    /// Folder with the models.
    #[arg(long, default_value = "models")]
    pub models: PathBuf,
    /// Where the simulated recordings are kept and reused.
    #[arg(long, default_value = "out/eval/recordings")]
    pub recordings: PathBuf,
    /// A daemon setting for the run, section.key=value (docs/daemon.md; repeatable), e.g.
    /// --set inference.state_rate_hz=60.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Crop every frame around the recording's true pose of the frame before it, as the
    /// training shards are (and as `models/evaluate` scores), instead of around the tracked pose.
    #[arg(long)]
    pub crops_from_truth: bool,
    /// Send the hand out of every camera's view from A to B seconds in every session (`avi-ht
    /// sim --hand-away`; repeatable): the report adds what the poses said meanwhile and how many
    /// frames the hand took to be tracked again.
    #[arg(long = "hand-away", value_name = "A-B")]
    pub hand_away: Vec<String>,
    /// Put N hand-like distractors (at most 4) in every session's scene (`avi-ht sim
    /// --distractors`): what the detector and the confidence do with things that look like a hand.
    #[arg(long, value_name = "N", default_value_t = 0)]
    pub distractors: u32,
    /// Withhold camera N's frames (0 left, 1 right) for every replay: the one-camera figures.
    #[arg(long, value_name = "N")]
    pub camera_missing: Option<usize>,
    /// `models/evaluate`'s results, for the side-by-side table (skipped if missing).
    #[arg(long, default_value = "models/eval/results.json")]
    pub python_results: PathBuf,
    /// Also write every scored frame of every mode as CSV, into OUTPUT/frames.csv
    /// (columns: docs/daemon.md, "Per-frame table").
    #[arg(long)]
    pub frames_csv: bool,
    /// Also replay each session in avi-ht mode with glove-rate poses (`publish.glove_rate_poses`)
    /// and score them at their instants against the last camera-frame pose held.
    #[arg(long)]
    pub glove_rate: bool,
    /// Two hands (docs/daemon.md, "Two hands"): each bimanual session (--activities names them;
    /// default all 6) replayed with `hand = "both"` and its two paired one-hand sessions with
    /// their hand, every hand scored against its own truth, in avi-ht mode. Writes
    /// OUTPUT/two_hands.md and two_hands.json.
    #[arg(long)]
    pub two_hands: bool,
    #[arg(short, long, default_value = "out/eval-daemon")]
    pub output: PathBuf,
}

pub fn run(args: EvalArgs) -> Result<()> {
    let EvalArgs {
        subjects,
        activities,
        seconds,
        modes,
        models,
        recordings,
        set,
        crops_from_truth,
        hand_away,
        distractors,
        camera_missing,
        python_results,
        frames_csv,
        glove_rate,
        two_hands,
        output,
    } = args;
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
    if !(seconds > 2.0 && seconds <= 3600.0) {
        bail!("--seconds must be more than 2 (the first second is warm-up) and at most 3600, got {seconds}");
    }
    let overrides = crate::args::parse_overrides(&set)?;
    if two_hands {
        let names = avi_ht_sim::activities::bimanual_activity_names();
        let activities = activities
            .iter()
            .map(|a| {
                names.iter().position(|n| n == a).with_context(|| {
                    format!("--two-hands takes bimanual activities; `{a}` is not one of {}", names.join(", "))
                })
            })
            .collect::<Result<_>>()?;
        let config = avi_ht_tools::eval::two_hands::TwoHandConfig {
            subjects,
            activities,
            seconds,
            models,
            recordings,
            shard_stride: 6,
            overrides,
        };
        let all = avi_ht_sim::activities::bimanual_activity_names().len();
        let sessions = config.subjects.len() * if config.activities.is_empty() { all } else { config.activities.len() };
        let (rig, glove) = (load_rig(None)?, load_glove(None)?);
        let report = with_progress("eval --two-hands", sessions, |line, done| {
            avi_ht_tools::eval::two_hands::evaluate_two_hands(&config, &rig, &glove, line, done)
        })?;
        let command = format!("avi-ht {}", std::env::args().skip(1).collect::<Vec<_>>().join(" "));
        let md = format!("# Two hands through the daemon\n\n`{command}`\n\n{report}");
        std::fs::create_dir_all(&output).with_context(|| format!("creating {}", output.display()))?;
        std::fs::write(output.join("two_hands.md"), &md)?;
        std::fs::write(output.join("two_hands.json"), serde_json::to_string_pretty(&report)?)?;
        print!("{md}");
        println!("wrote {} and two_hands.json", output.join("two_hands.md").display());
        return Ok(());
    }
    let config = avi_ht_tools::eval::EvalConfig {
        subjects,
        activities: activities.iter().map(|a| parse_activity(a)).collect::<Result<_>>()?,
        seconds,
        modes,
        models,
        recordings,
        overrides,
        crops_from_truth,
        hand_away: hand_away.iter().map(|s| parse_interval(s, "--hand-away", s)).collect::<Result<_>>()?,
        distractors,
        camera_missing,
        frames_csv: frames_csv.then(|| output.join("frames.csv")),
        glove_rate,
        ..Default::default()
    };
    if frames_csv {
        std::fs::create_dir_all(&output).with_context(|| format!("creating {}", output.display()))?;
    }
    let (rig, glove) = (load_rig(None)?, load_glove(None)?);
    let report = with_progress("eval", config.sessions(), |line, done| {
        avi_ht_tools::eval::evaluate(&config, &rig, &glove, line, done)
    })?;
    // Python's tables score the dataset's test split, which the defaults are: compare only
    // on the same frames.
    let split = avi_ht_tools::eval::EvalConfig::default();
    let same_frames = (&config.subjects, &config.activities, config.seconds)
        == (&split.subjects, &split.activities, split.seconds)
        && config.hand_away.is_empty()
        && config.distractors == 0;
    let python = std::fs::read_to_string(&python_results).ok().and_then(|text| {
        let tables = serde_json::from_str::<serde_json::Value>(&text).ok().and_then(|v| {
            avi_ht_tools::eval::report::PythonTables::from_json(&python_results.display().to_string(), &v)
        });
        if tables.is_none() {
            eprintln!(
                "warning: {} has no models/evaluate tables (test_frames, table, table_heavy): not compared",
                python_results.display()
            );
        }
        tables.filter(|_| same_frames)
    });
    let command = format!("avi-ht {}", std::env::args().skip(1).collect::<Vec<_>>().join(" "));
    let md = avi_ht_tools::eval::report::markdown(&report, python.as_ref(), &command);
    std::fs::create_dir_all(&output).with_context(|| format!("creating {}", output.display()))?;
    std::fs::write(output.join("results.md"), &md)?;
    std::fs::write(output.join("results.json"), serde_json::to_string_pretty(&report)?)?;
    print!("{md}");
    println!("wrote {} and results.json", output.join("results.md").display());
    if let Some(e) = &report.frames_csv_error {
        bail!("--frames-csv: {e} (results.md and results.json were written)");
    }
    Ok(())
}

/// Runs `job` under a progress bar over `sessions`: the lines it reports are printed above the
/// bar (to stderr, with the time since the start), and the bar steps at each session it finishes.
fn with_progress<T>(
    what: &str,
    sessions: usize,
    job: impl FnOnce(&mut dyn FnMut(&str), &mut dyn FnMut(&str)) -> T,
) -> T {
    let started = Instant::now();
    let bar = Progress::new(what, sessions as u64, "sessions");
    let mut line = |line: &str| bar.println(&format!("{:>7.1} s  {line}", started.elapsed().as_secs_f64()), true);
    let mut done = |session: &str| bar.step(session.to_string());
    let out = job(&mut line, &mut done);
    bar.finish();
    out
}
