//! Two hands through the daemon (`avi-ht eval --two-hands`): every bimanual session replayed
//! with `hand = "both"`, and beside it its two paired one-hand sessions (the same motion, head
//! and frames with the other hand taken out of the scene: `HandsPresent::Only`), each replayed
//! with its hand. Every hand is scored against its own truth, at the lossless pace, as
//! `evaluate` scores one hand; swaps count the poses nearer the other hand's truth.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use glam::DVec3;
use serde::Serialize;

use super::daemon_run::{DaemonRun, replay_both_hands_through_daemon, replay_hand_through_daemon};
use super::truth::SessionTruth;
use super::{EvalError, ModeTotals};
use crate::dataset::{WARMUP_S, shard_frames};
use avi_ht_client::{Hand, HandPose, status};
use avi_ht_core::camera::CameraRig;
use avi_ht_core::glove::GloveCalibration;
use avi_ht_core::hand::HandSide;
use avi_ht_core::recording::Recording;
use avi_ht_sim::activities::bimanual_activity_names;
use avi_ht_sim::bimanual::{BimanualConfig, BimanualSession, HandsPresent};
use avi_htd::daemon::ReplayExtras;

#[derive(Debug, Clone)]
pub struct TwoHandConfig {
    pub subjects: Vec<u32>,
    /// Indices into `bimanual_activities()`; all when empty.
    pub activities: Vec<usize>,
    pub seconds: f64,
    pub models: PathBuf,
    pub recordings: PathBuf,
    pub shard_stride: u32,
    pub overrides: Vec<(String, String)>,
}

/// One hand's figures in one kind of run (both hands, or alone).
#[derive(Debug, Clone, Serialize)]
pub struct HandFigures {
    pub frames: usize,
    /// Over every scored frame (after the warm-up) with a pose.
    pub mkpe: Option<f64>,
    pub mkpe_t: f64,
    /// Share of the frames with the wrist more than 50 mm off.
    pub wrist_lost_share: Option<f64>,
    /// Poses saying `HAND_PRESENT`.
    pub present_share: f64,
}

/// One hand of one session, with both hands and alone.
#[derive(Debug, Clone, Serialize)]
pub struct HandComparison {
    pub session: String,
    pub hand: String,
    pub two_hands: HandFigures,
    pub alone: HandFigures,
    /// Poses of this hand (two-hand run, `HAND_PRESENT`) whose landmarks are nearer the other
    /// hand's true landmarks than its own.
    pub swaps: usize,
}

#[derive(Debug, Clone, Serialize)]
pub struct TwoHandReport {
    pub subjects: Vec<u32>,
    pub seconds_per_session: f64,
    pub hands: Vec<HandComparison>,
    /// Over every hand of every session.
    pub two_hands: HandFigures,
    pub alone: HandFigures,
    pub swaps: usize,
    /// Poses with `HAND_PRESENT` that the swap count looked at.
    pub swap_checked: usize,
    pub sequence_gaps: u64,
    pub wall_s: f64,
}

impl TwoHandReport {
    /// MKPE with both hands over MKPE alone (the target: at most 1.15).
    pub fn mkpe_ratio(&self) -> Option<f64> {
        Some(self.two_hands.mkpe? / self.alone.mkpe?)
    }
}

fn figures(totals: &ModeTotals, present: usize, poses: usize) -> HandFigures {
    let r = totals.result("avi-ht");
    HandFigures {
        frames: r.frames,
        mkpe: r.all_frames.mkpe,
        mkpe_t: r.all_frames.mkpe_t,
        wrist_lost_share: r.wrist_error.map(|w| w.share_over_lost_mm),
        present_share: present as f64 / poses.max(1) as f64,
    }
}

/// The recording of `session` with `present` hands under `dir`, simulated unless already there
/// with the same settings.
fn recording_of(dir: &Path, session: &BimanualSession, name: &str) -> Result<PathBuf, EvalError> {
    let path = dir.join(format!("{name}.mcap"));
    let c = session.head().config.clone();
    let fresh = Recording::open(&path).ok().and_then(|r| r.session_metadata().ok()).is_some_and(|m| {
        m.get("seed").map(String::as_str) == Some(c.seed.to_string().as_str())
            && m.get("duration_s").map(String::as_str) == Some(c.duration_s.to_string().as_str())
    });
    if !fresh {
        avi_ht_sim::export::write_bimanual_recording(session, &path)
            .map_err(|source| EvalError::Recording { path: path.display().to_string(), source })?;
    }
    Ok(path)
}

/// Poses with `HAND_PRESENT` nearer the other hand's truth than their own (mean landmark
/// distance over the 21 landmarks), and how many were checked. `shift_ns` takes a pose's
/// capture time back to the recording's clock (the replay's `shift_ns`).
pub fn swaps(poses: &[HandPose], shift_ns: i64, own: &SessionTruth, other: &SessionTruth) -> (usize, usize) {
    let (mut swapped, mut checked) = (0, 0);
    for pose in poses.iter().filter(|p| p.has(status::HAND_PRESENT)) {
        let recorded = (pose.capture_time_ns as i64 - shift_ns) as u64;
        let (Some(a), Some(b)) = (own.by_exposure_ns.get(&recorded), other.by_exposure_ns.get(&recorded)) else {
            continue;
        };
        let distance = |truth: &[DVec3; 21]| {
            (0..21).map(|l| (DVec3::from_array(pose.landmarks_mm[l].map(f64::from)) - truth[l]).length()).sum::<f64>()
                / 21.0
        };
        checked += 1;
        swapped += usize::from(distance(&b.landmarks_in_rig) < distance(&a.landmarks_in_rig));
    }
    (swapped, checked)
}

/// Runs the two-hand evaluation; `progress` gets a line per hand and session, `session_done`
/// each session's name once its three runs are done.
pub fn evaluate_two_hands(
    config: &TwoHandConfig,
    rig: &CameraRig,
    glove: &GloveCalibration,
    mut progress: impl FnMut(&str),
    mut session_done: impl FnMut(&str),
) -> Result<TwoHandReport, EvalError> {
    let started = std::time::Instant::now();
    let io = |p: &Path| {
        let p = p.display().to_string();
        move |e| EvalError::Io(p, e)
    };
    std::fs::create_dir_all(&config.recordings).map_err(io(&config.recordings))?;
    let models = std::fs::canonicalize(&config.models).map_err(io(&config.models))?;
    let names = bimanual_activity_names();
    let activities: Vec<usize> =
        if config.activities.is_empty() { (0..names.len()).collect() } else { config.activities.clone() };
    let (mut two_all, mut alone_all) = (ModeTotals::default(), ModeTotals::default());
    let (mut present_two, mut present_alone, mut poses_two, mut poses_alone) = (0, 0, 0, 0);
    let (mut swapped, mut checked, mut gaps) = (0, 0, 0);
    let mut hands = Vec::new();
    let mut run = 0u32;
    let daemon_error = |path: &Path, mode: &str| {
        let path = path.display().to_string();
        let mode = mode.to_string();
        move |source| EvalError::Daemon { path, mode, source: Box::new(source) }
    };
    for &subject in &config.subjects {
        for &activity in &activities {
            let name = format!("{}_s{subject:02}_n00", names.get(activity).copied().unwrap_or("?"));
            let session_with = |present| -> Result<BimanualSession, EvalError> {
                let mut c = BimanualConfig::new(activity, subject, 0, config.seconds);
                c.present = present;
                BimanualSession::new(c, rig, glove).map_err(|e| EvalError::Io(name.clone(), std::io::Error::other(e)))
            };
            let both = session_with(HandsPresent::Both)?;
            let both_path = recording_of(&config.recordings, &both, &format!("{name}_both"))?;
            let timings = both.frame_timings();
            let mut scored: HashMap<u32, bool> =
                timings.iter().filter(|t| t.exposure_s >= WARMUP_S).map(|t| (t.index, false)).collect();
            for i in shard_frames(&timings, config.shard_stride) {
                scored.insert(timings[i].index, true);
            }
            let recording = Recording::open(&both_path)
                .map_err(|source| EvalError::Recording { path: both_path.display().to_string(), source })?;
            let truth = [
                SessionTruth::load_hand(&recording, Some(HandSide::Left))?,
                SessionTruth::load_hand(&recording, Some(HandSide::Right))?,
            ];
            run += 1;
            let prefix = format!("eval{}y{run}", std::process::id());
            let runs = replay_both_hands_through_daemon(&both_path, &models, "avi-ht", &prefix, &config.overrides)
                .map_err(daemon_error(&both_path, "avi-ht, both hands"))?;
            for side in HandSide::BOTH {
                let k = side.index();
                let alone_session = session_with(HandsPresent::Only(side))?;
                let alone_path = recording_of(&config.recordings, &alone_session, &format!("{name}_{}", side.name()))?;
                let alone_truth = SessionTruth::load(
                    &Recording::open(&alone_path)
                        .map_err(|source| EvalError::Recording { path: alone_path.display().to_string(), source })?,
                )?;
                run += 1;
                let prefix = format!("eval{}y{run}", std::process::id());
                let hand = if side == HandSide::Left { Hand::Left } else { Hand::Right };
                let alone = replay_hand_through_daemon(
                    &alone_path,
                    &models,
                    "avi-ht",
                    hand,
                    &prefix,
                    &config.overrides,
                    ReplayExtras::default(),
                )
                .map_err(daemon_error(&alone_path, "avi-ht, one hand"))?;
                let (mut two_t, mut alone_t) = (ModeTotals::default(), ModeTotals::default());
                let label = format!("{name} {}", side.name());
                two_t.add(&label, &runs[k], &truth[k], &scored, "avi-ht");
                two_all.add(&label, &runs[k], &truth[k], &scored, "avi-ht");
                alone_t.add(&label, &alone, &alone_truth, &scored, "avi-ht");
                alone_all.add(&label, &alone, &alone_truth, &scored, "avi-ht");
                let present = |r: &DaemonRun| r.poses.iter().filter(|p| p.has(status::HAND_PRESENT)).count();
                let (p2, p1) = (present(&runs[k]), present(&alone));
                present_two += p2;
                present_alone += p1;
                poses_two += runs[k].poses.len();
                poses_alone += alone.poses.len();
                gaps += runs[k].sequence_gaps + alone.sequence_gaps;
                let shift = runs[k].report.replay.as_ref().map_or(0, |r| r.shift_ns);
                let (s, c) = swaps(&runs[k].poses, shift, &truth[k], &truth[1 - k]);
                swapped += s;
                checked += c;
                let comparison = HandComparison {
                    session: name.clone(),
                    hand: side.name().to_string(),
                    two_hands: figures(&two_t, p2, runs[k].poses.len()),
                    alone: figures(&alone_t, p1, alone.poses.len()),
                    swaps: s,
                };
                let mm = |f: &HandFigures| f.mkpe.map_or("-".to_string(), |m| format!("{m:.1}"));
                progress(&format!(
                    "{label}: MKPE {} mm with both hands, {} alone; present {:.0}% / {:.0}%; {s} swaps",
                    mm(&comparison.two_hands),
                    mm(&comparison.alone),
                    100.0 * comparison.two_hands.present_share,
                    100.0 * comparison.alone.present_share,
                ));
                hands.push(comparison);
            }
            session_done(&name);
        }
    }
    Ok(TwoHandReport {
        subjects: config.subjects.clone(),
        seconds_per_session: config.seconds,
        two_hands: figures(&two_all, present_two, poses_two),
        alone: figures(&alone_all, present_alone, poses_alone),
        hands,
        swaps: swapped,
        swap_checked: checked,
        sequence_gaps: gaps,
        wall_s: started.elapsed().as_secs_f64(),
    })
}

impl std::fmt::Display for TwoHandReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let mm = |v: Option<f64>| v.map_or("-".to_string(), |m| format!("{m:.2}"));
        let pct = |v: Option<f64>| v.map_or("-".to_string(), |m| format!("{:.1}%", 100.0 * m));
        writeln!(
            f,
            "| session | hand | MKPE both / alone | MKPE.T both / alone | wrist > 50 mm both / alone | present both / alone | swaps |"
        )?;
        writeln!(f, "|---|---|---|---|---|---|---|")?;
        for h in &self.hands {
            let (b, a) = (&h.two_hands, &h.alone);
            writeln!(
                f,
                "| {} | {} | {} / {} | {:.2} / {:.2} | {} / {} | {:.0}% / {:.0}% | {} |",
                h.session,
                h.hand,
                mm(b.mkpe),
                mm(a.mkpe),
                b.mkpe_t,
                a.mkpe_t,
                pct(b.wrist_lost_share),
                pct(a.wrist_lost_share),
                100.0 * b.present_share,
                100.0 * a.present_share,
                h.swaps
            )?;
        }
        let (b, a) = (&self.two_hands, &self.alone);
        writeln!(
            f,
            "| all | both | {} / {} | {:.2} / {:.2} | {} / {} | {:.0}% / {:.0}% | {} of {} |",
            mm(b.mkpe),
            mm(a.mkpe),
            b.mkpe_t,
            a.mkpe_t,
            pct(b.wrist_lost_share),
            pct(a.wrist_lost_share),
            100.0 * b.present_share,
            100.0 * a.present_share,
            self.swaps,
            self.swap_checked
        )?;
        writeln!(
            f,
            "\nMKPE with both hands / alone: {} (target <= 1.15); swaps {} of {} present poses; {} poses missed by the subscribers; {:.0} s",
            self.mkpe_ratio().map_or("-".to_string(), |r| format!("{r:.3}")),
            self.swaps,
            self.swap_checked,
            self.sequence_gaps,
            self.wall_s
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Poses made of one hand's truth count as swaps against the other hand and as none against
    /// their own; poses without `HAND_PRESENT` are not looked at.
    #[test]
    fn a_pose_on_the_other_hand_s_truth_is_a_swap() {
        let dir = std::env::temp_dir().join(format!("avi-ht-swaps-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let rig = CameraRig::default_rig();
        let glove = GloveCalibration::default_for(&avi_ht_core::hand::default_left_hand());
        let session = BimanualSession::new(BimanualConfig::new(4, 3, 0, 1.0), &rig, &glove).unwrap();
        let path = dir.join("both.mcap");
        avi_ht_sim::export::write_bimanual_recording(&session, &path).unwrap();
        let recording = Recording::open(&path).unwrap();
        let left = SessionTruth::load_hand(&recording, Some(HandSide::Left)).unwrap();
        let right = SessionTruth::load_hand(&recording, Some(HandSide::Right)).unwrap();
        let shift = 1_000;
        let poses: Vec<HandPose> = left
            .exposures
            .iter()
            .enumerate()
            .map(|(i, t)| HandPose {
                capture_time_ns: t + shift as u64,
                status: if i % 4 == 0 { 0 } else { status::HAND_PRESENT },
                landmarks_mm: left.by_exposure_ns[t].landmarks_in_rig.map(|p| p.as_vec3().to_array()),
                ..HandPose::default()
            })
            .collect();
        let present = poses.iter().filter(|p| p.has(status::HAND_PRESENT)).count();
        assert!(present > 40, "{present}");
        assert_eq!(swaps(&poses, shift, &left, &left), (0, present));
        assert_eq!(swaps(&poses, shift, &right, &left), (present, present));
        // Another clock shift finds no frames to compare.
        assert_eq!(swaps(&poses, 0, &right, &left), (0, 0));
        std::fs::remove_dir_all(&dir).ok();
    }
}
