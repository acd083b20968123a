//! `avi-ht sim`: Simulate a capture session (glove HID reports, camera frames, ground truth) into an MCAP file.

use avi_ht_core::json::JsonFile;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result, bail};

use crate::args::{load_glove, load_rig, parse_activity, parse_dropout, parse_interval};
use avi_ht_core::glove::GloveCalibration;
use avi_ht_core::hand::{HandModel, HandSide};
use avi_ht_sim::activities::{BIMANUAL_ID_BASE, activity_names, bimanual_activity_names, find_bimanual_activity};
use avi_ht_sim::bimanual::{BimanualConfig, BimanualSession, HandsPresent};
use avi_ht_sim::export::ExportSummary;
use avi_ht_sim::session::{SessionConfig, SimSession};

/// Which hands `avi-ht sim` puts in the scene.
#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum SimHand {
    Left,
    Right,
    /// Both hands, each with its glove: a bimanual activity.
    Both,
}

#[derive(clap::Args)]
pub struct SimArgs {
    /// Activity name (see --list) or index. `--hand both` takes a bimanual one; a bimanual
    /// one with `--hand left` or `right` puts that hand alone at its task (the same scene and
    /// motion as with both).
    #[arg(long, default_value = "cutting_with_knife")]
    pub activity: String,
    #[arg(long, default_value_t = 0)]
    pub subject: u32,
    #[arg(long, default_value_t = 0)]
    pub session: u32,
    /// Seconds of capture.
    #[arg(long, default_value_t = 10.0)]
    pub duration: f64,
    #[arg(long, value_enum, default_value_t = SimHand::Right)]
    pub hand: SimHand,
    /// Override the seed derived from activity, subject and session.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Make sensor N stop answering from A to B seconds: N@A-B (repeatable). With two hands,
    /// `left:N@A-B` or `right:N@A-B` names one glove; without, every glove.
    #[arg(long = "drop-sensor", value_name = "N@A-B")]
    pub drop_sensor: Vec<String>,
    /// The headset's tracking is lost from A to B seconds: its poses say "not tracking" (repeatable).
    #[arg(long = "head-tracking-lost", value_name = "A-B")]
    pub head_tracking_lost: Vec<String>,
    /// The hand leaves every camera's view from A to B seconds, reaching out to the side and
    /// back (it takes 0.6 s to go and 0.6 s to return; repeatable). From 0 (`0-3`): the
    /// session starts with no hand in view. With two hands, `left:A-B` or `right:A-B` names
    /// one hand; without, both go.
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
            println!("{i:>3} {n}");
        }
        println!("bimanual (--hand both; or one hand alone at the task with --hand left/right):");
        for (i, n) in bimanual_activity_names().iter().enumerate() {
            println!("{:>3} {n}", BIMANUAL_ID_BASE as usize + i);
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
    let bimanual = find_bimanual_activity(&activity).map(|(i, _)| i).or_else(|| {
        let id = activity.parse::<usize>().ok()?.checked_sub(BIMANUAL_ID_BASE as usize)?;
        (id < bimanual_activity_names().len()).then_some(id)
    });
    let present = match (hand, bimanual) {
        (SimHand::Both, None) => bail!(
            "--hand both takes a bimanual activity; `{activity}` is one-handed. Bimanual: {}",
            bimanual_activity_names().join(", ")
        ),
        (SimHand::Both, Some(_)) => HandsPresent::Both,
        (SimHand::Left, _) => HandsPresent::Only(HandSide::Left),
        (SimHand::Right, _) => HandsPresent::Only(HandSide::Right),
    };
    let mut configs = match bimanual {
        Some(index) => {
            let mut c = BimanualConfig::new(index, subject, session, duration);
            c.present = present;
            if let Some(s) = seed {
                c.set_seed(s);
            }
            c.hands.to_vec()
        }
        None => {
            let mut c = SessionConfig::new(parse_activity(&activity)?, subject, session, duration);
            c.side = match present {
                HandsPresent::Only(side) => side,
                HandsPresent::Both => unreachable!("refused above"),
            };
            if let Some(s) = seed {
                c.seed = s;
            }
            vec![c]
        }
    };
    let two_gloves = bimanual.is_some();
    let hand_model = match &hand_model {
        Some(path) => Some(HandModel::load(path).with_context(|| format!("loading hand model {}", path.display()))?),
        None => None,
    };
    let lost =
        head_tracking_lost.iter().map(|s| parse_interval(s, "--head-tracking-lost", s)).collect::<Result<Vec<_>>>()?;
    for config in &mut configs {
        let side = config.side;
        if let Some(loss) = report_loss {
            if !(0.0..=1.0).contains(&loss) {
                bail!("--report-loss {loss} must be between 0 and 1");
            }
            config.clock.report_loss = loss;
        }
        config.still = still;
        config.sensor_dropouts = for_hand(&drop_sensor, side, two_gloves, "--drop-sensor")?
            .into_iter()
            .map(parse_dropout)
            .collect::<Result<_>>()?;
        config.hand_away = for_hand(&hand_away, side, two_gloves, "--hand-away")?
            .into_iter()
            .map(|s| parse_interval(s, "--hand-away", s))
            .collect::<Result<_>>()?;
        // The head and the distractors belong to the scene: a bimanual session takes them from
        // the right hand's settings.
        if !two_gloves || side == HandSide::Right {
            config.head_tracking_lost = lost.clone();
            config.distractors = distractors;
        }
        config.hand_model = hand_model.clone();
    }
    let glove = match (glove, &hand_model) {
        (Some(path), _) => load_glove(Some(path))?,
        (None, Some(model)) => GloveCalibration::default_for(model),
        (None, None) => load_glove(None)?,
    };
    let rig = load_rig(rig)?;
    let started = Instant::now();
    let writing = || format!("writing {}", output.display());
    // `-o out/demo/session.mcap` on a fresh checkout: the folder is made, as `eval -o` makes its.
    if let Some(folder) = output.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(folder).with_context(|| format!("creating {}", folder.display()))?;
    }
    let (summary, what, subject_id, hand_scale, hands): (ExportSummary, &str, u32, f64, String) = match bimanual {
        Some(index) => {
            let config = BimanualConfig {
                activity: index,
                present,
                hands: configs.try_into().map_err(|_| anyhow::anyhow!("a bimanual session has two hands"))?,
            };
            let sim = BimanualSession::new(config, &rig, &glove)?;
            let summary = avi_ht_sim::export::write_bimanual_recording(&sim, &output).with_context(writing)?;
            let sides = sim.config.present_sides().iter().map(|s| s.name()).collect::<Vec<_>>().join(" and ");
            let head = sim.head();
            (summary, sim.activity.name, head.subject.id, head.model.hand_scale, format!("{sides} hand"))
        }
        None => {
            let sim = SimSession::new(configs.remove(0), &rig, &glove)?;
            let summary = avi_ht_sim::export::write_recording(&sim, &output).with_context(writing)?;
            let side = sim.config.side.name();
            (summary, sim.activity.name, sim.subject.id, sim.model.hand_scale, format!("{side} hand"))
        }
    };
    let wall = started.elapsed().as_secs_f64();
    println!(
        "wrote {}: {} s of {} ({hands}, subject {subject_id}, hand scale {hand_scale:.3}), {} glove reports, {} stereo frames, mean occlusion {:.2}; {:.1} s wall ({:.1} frames/s)",
        output.display(),
        duration,
        what,
        summary.glove_reports,
        summary.frames,
        summary.mean_occlusion_ratio,
        wall,
        summary.frames as f64 / wall
    );
    Ok(())
}

/// The values of a repeatable per-hand flag that apply to the hand on `side`: with two gloves
/// `left:X` and `right:X` name one hand and a bare `X` every hand; with one glove a side prefix is
/// refused.
fn for_hand<'a>(values: &'a [String], side: HandSide, two_gloves: bool, flag: &str) -> Result<Vec<&'a str>> {
    let mut out = Vec::new();
    for v in values {
        match v.split_once(':') {
            Some((prefix, rest)) if prefix == "left" || prefix == "right" => {
                if !two_gloves {
                    bail!(
                        "{flag} `{v}` names a hand; that is for bimanual sessions (--hand both or a bimanual activity)"
                    );
                }
                if prefix == side.name() {
                    out.push(rest);
                }
            }
            Some((prefix, _)) => bail!("{flag} `{v}`: `{prefix}:` is not a hand (left: or right:)"),
            None => out.push(v.as_str()),
        }
    }
    Ok(out)
}
