//! `avi-ht sim`: Simulate a capture session (glove HID reports, camera frames, ground truth) into an MCAP file.

use avi_ht_core::json::JsonFile;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result, bail};

use crate::args::{Side, load_glove, load_rig, parse_activity, parse_dropout, parse_interval};
use avi_ht_core::glove::GloveCalibration;
use avi_ht_core::hand::{HandModel, HandSide};
use avi_ht_sim::activities::activity_names;
use avi_ht_sim::session::{SessionConfig, SimSession};

#[derive(clap::Args)]
pub struct SimArgs {
    /// Activity name (see --list) or index.
    #[arg(long, default_value = "cutting_with_knife")]
    pub activity: String,
    #[arg(long, default_value_t = 0)]
    pub subject: u32,
    #[arg(long, default_value_t = 0)]
    pub session: u32,
    /// Seconds of capture.
    #[arg(long, default_value_t = 10.0)]
    pub duration: f64,
    #[arg(long, value_enum, default_value_t = Side::Right)]
    pub hand: Side,
    /// Override the seed derived from activity, subject and session.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Make sensor N stop answering from A to B seconds: N@A-B (repeatable).
    #[arg(long = "drop-sensor", value_name = "N@A-B")]
    pub drop_sensor: Vec<String>,
    /// The headset's tracking is lost from A to B seconds: its poses say "not tracking" (repeatable).
    #[arg(long = "head-tracking-lost", value_name = "A-B")]
    pub head_tracking_lost: Vec<String>,
    /// The hand leaves every camera's view from A to B seconds, reaching out to the side and
    /// back (it takes 0.6 s to go and 0.6 s to return; repeatable). From 0 (`0-3`): the
    /// session starts with no hand in view.
    #[arg(long = "hand-away", value_name = "A-B")]
    pub hand_away: Vec<String>,
    /// Hand-like objects that are not the hand on the work surface (0-6; docs/simulator.md).
    #[arg(long, default_value_t = 0)]
    pub distractors: u32,
    /// Share of glove reports lost on the wire.
    #[arg(long)]
    pub report_loss: Option<f64>,
    /// The hand holds perfectly still (a recording for `avi-ht gyro-bias`).
    #[arg(long)]
    pub still: bool,
    /// Camera rig calibration (default: the built-in rig, as in calib/camera_rig_default.json).
    #[arg(long)]
    pub rig: Option<PathBuf>,
    /// Glove calibration (default: the built-in glove, as in calib/glove_default.json, fitted
    /// to the hand model).
    #[arg(long)]
    pub glove: Option<PathBuf>,
    /// The subject's own hand model, UmeTrack-style JSON (default: ours, scaled per subject).
    #[arg(long)]
    pub hand_model: Option<PathBuf>,
    #[arg(short, long, default_value = "session.mcap")]
    pub output: PathBuf,
    /// List the activities and exit.
    #[arg(long)]
    pub list: bool,
}

pub fn run(args: SimArgs) -> Result<()> {
    if args.list {
        for (i, n) in activity_names().iter().enumerate() {
            println!("{i:>2} {n}");
        }
        return Ok(());
    }
    let SimArgs {
        activity,
        subject,
        session,
        duration,
        hand,
        seed,
        drop_sensor,
        head_tracking_lost,
        hand_away,
        distractors,
        report_loss,
        still,
        rig,
        glove,
        hand_model,
        output,
        list: _,
    } = args;
    let mut config = SessionConfig::new(parse_activity(&activity)?, subject, session, duration);
    config.side = match hand {
        Side::Left => HandSide::Left,
        Side::Right => HandSide::Right,
    };
    if let Some(s) = seed {
        config.seed = s;
    }
    if let Some(loss) = report_loss {
        if !(0.0..=1.0).contains(&loss) {
            bail!("--report-loss {loss} must be between 0 and 1");
        }
        config.clock.report_loss = loss;
    }
    config.still = still;
    config.sensor_dropouts = drop_sensor.iter().map(|s| parse_dropout(s)).collect::<Result<_>>()?;
    config.head_tracking_lost =
        head_tracking_lost.iter().map(|s| parse_interval(s, "--head-tracking-lost", s)).collect::<Result<_>>()?;
    config.hand_away = hand_away.iter().map(|s| parse_interval(s, "--hand-away", s)).collect::<Result<_>>()?;
    config.distractors = distractors;
    if let Some(path) = &hand_model {
        config.hand_model =
            Some(HandModel::load(path).with_context(|| format!("loading hand model {}", path.display()))?);
    }
    let glove = match (glove, &config.hand_model) {
        (Some(path), _) => load_glove(Some(path))?,
        (None, Some(model)) => GloveCalibration::default_for(model),
        (None, None) => load_glove(None)?,
    };
    let sim = SimSession::new(config, &load_rig(rig)?, &glove)?;
    let started = Instant::now();
    let summary =
        avi_ht_sim::export::write_recording(&sim, &output).with_context(|| format!("writing {}", output.display()))?;
    let wall = started.elapsed().as_secs_f64();
    println!(
        "wrote {}: {} s of {} (subject {}, hand scale {:.3}), {} glove reports, {} stereo frames, mean occlusion {:.2}; {:.1} s wall ({:.1} frames/s)",
        output.display(),
        duration,
        sim.activity.name,
        sim.subject.id,
        sim.model.hand_scale,
        summary.glove_reports,
        summary.frames,
        summary.mean_occlusion_ratio,
        wall,
        summary.frames as f64 / wall
    );
    Ok(())
}
