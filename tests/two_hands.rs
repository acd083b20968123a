//! Both hands through one daemon (`hand = "both"`): two gloves and the shared cameras of a
//! simulated bimanual session, each hand tracked and published on its own service to
//! subscribers in another process; one hand's glove lost leaves the other's alone.

mod common;

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

use glam::{DAffine3, DVec3};

use avi_ht_client::{Hand, HandPose, PoseSubscriber, status};
use avi_ht_core::hand::HandSide;
use avi_ht_core::recording::{GroundTruthMessage, Recording, topics};
use avi_ht_sim::bimanual::HandsPresent;
use avi_htd::daemon::{Config, ReplayExtras};
use avi_htd::sources::replay::ReplayFaults;

use common::daemon::{config, one_daemon_at_a_time, scratch, start_daemon};

/// A 3-s two-hand session of the test subject (5), made once per test binary run.
fn two_hand_recording(activity: &str) -> PathBuf {
    recording_of(activity, HandsPresent::Both)
}

/// A 3-s session of the test subject (5) at a bimanual task with `present` hands.
fn recording_of(activity: &str, present: HandsPresent) -> PathBuf {
    static MADE: std::sync::Mutex<Vec<String>> = std::sync::Mutex::new(Vec::new());
    let mut made = MADE.lock().unwrap_or_else(|e| e.into_inner());
    let which = match present {
        HandsPresent::Both => "both",
        HandsPresent::Only(side) => side.name(),
    };
    let key = format!("{activity}-{which}");
    let path = scratch("recordings").join(format!("two-hands-{key}.mcap"));
    if !made.contains(&key) {
        common::simulate_two_hand_session(&path, activity, present);
        made.push(key);
    }
    path
}

fn ground_truth(path: &Path) -> Vec<GroundTruthMessage> {
    let rec = Recording::open(path).unwrap();
    rec.messages()
        .unwrap()
        .filter_map(|m| {
            let m = m.unwrap();
            (m.channel.topic == topics::GROUND_TRUTH).then(|| serde_json::from_slice(&m.data).unwrap())
        })
        .collect()
}

/// Each pose with a valid wrist against both hands' truths at its frame: (distance to its own
/// hand's true wrist, distance to the other hand's), mm. Frames matched by relative capture time.
fn wrist_distances(poses: &[HandPose], side: HandSide, truth: &[GroundTruthMessage]) -> Vec<(f64, f64)> {
    let t0_pose = poses[0].capture_time_ns as i64;
    let t0_truth = truth[0].exposure_mid_ns as i64;
    poses
        .iter()
        .filter(|p| p.has(status::WRIST_VALID))
        .filter_map(|p| {
            let dt = p.capture_time_ns as i64 - t0_pose;
            let gt = truth.iter().find(|g| (g.exposure_mid_ns as i64 - t0_truth - dt).abs() < 1_000_000)?;
            let w = DVec3::from_array(p.wrist_position_mm.map(|v| v as f64));
            let at = |s: HandSide| {
                let rig_from_wrist: DAffine3 = gt.hand_of(s).unwrap().rig_from_wrist.into();
                (w - rig_from_wrist.translation).length()
            };
            Some((at(side), at(side.other())))
        })
        .collect()
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

fn assert_in_order(poses: &[HandPose]) {
    for w in poses.windows(2) {
        assert_eq!(w[1].sequence, w[0].sequence + 1, "sequence gap");
        assert!(w[1].capture_time_ns > w[0].capture_time_ns, "capture times not increasing");
    }
}

/// Replays `rec` in real time through `avi-htd` with `hand` ("both", "left", "right") and
/// receives every hand's poses in this process: (poses by hand, left first; the report).
fn run_daemon(name: &str, rec: &Path, hand: &str) -> ([Vec<HandPose>; 2], serde_json::Value) {
    run_daemon_with(name, rec, hand, "realtime", "")
}

/// `run_daemon` at `pace` with `extra` config lines (`common::daemon::config`).
fn run_daemon_with(
    name: &str,
    rec: &Path,
    hand: &str,
    pace: &str,
    extra: &str,
) -> ([Vec<HandPose>; 2], serde_json::Value) {
    let dir = scratch(name);
    let cfg = config(&dir, rec, pace, extra);
    let text = std::fs::read_to_string(&cfg).unwrap().replacen("hand = \"right\"", &format!("hand = {hand:?}"), 1);
    std::fs::write(&cfg, text).unwrap();
    let prefix = format!("t{}{name}", std::process::id());
    let subscribers = [Hand::Left, Hand::Right].map(|h| PoseSubscriber::open(&prefix, h).unwrap());
    let daemon = start_daemon(&cfg, &prefix, &[]);
    let (poses, report, _) = common::daemon::collect_poses(&subscribers, daemon);
    let poses: [Vec<HandPose>; 2] = poses.try_into().unwrap();
    (poses, report)
}

#[test]
fn both_hands_are_tracked_from_one_pair_of_cameras_each_on_its_own_service() {
    let _serial = one_daemon_at_a_time();
    let rec = two_hand_recording("bimanual_dealing_cards");
    let (poses, report) = run_daemon("both", &rec, "both");
    let truth = ground_truth(&rec);
    let reports = [&report, &report["other_hand"]];
    let frames = report["fusion"]["frames"].as_u64().unwrap();
    assert!(frames >= 170, "{report}");
    for side in HandSide::BOTH {
        let (p, r) = (&poses[side.index()], reports[side.index()]);
        assert!(r["service"].as_str().unwrap().ends_with(&format!("/{}/pose", side.name())), "{r}");
        // Every pose of each hand received, in order, on its own sequence; one per frame.
        assert_eq!(p.len() as u64, r["fusion"]["published"].as_u64().unwrap(), "{side:?}: {r}");
        assert_in_order(p);
        assert_eq!(p[0].sequence, 0);
        assert_eq!(r["fusion"]["frames"].as_u64(), Some(frames), "both hands tracked on every frame");
        assert!(p.iter().all(|q| q.hand_side == side.index() as u8));
        // Each glove went to its own hand.
        assert_eq!(r["glove_connects"], 1, "{side:?}: {r}");
        assert!(r["fusion"]["imu_samples"].as_u64().unwrap() > 550, "{side:?}: {r}");
        assert!(p.iter().filter(|q| q.has(status::GLOVE_MISSING)).count() * 20 < p.len(), "{side:?} lost its glove");
        // No pose of one hand is nearer the other hand's truth.
        let d = wrist_distances(p, side, &truth);
        let swaps = d.iter().filter(|(own, other)| other < own).count();
        eprintln!(
            "{side:?}: {} poses, {} with a wrist, median wrist error {:.1} mm, {swaps} nearer the other hand",
            p.len(),
            d.len(),
            median(d.iter().map(|x| x.0).collect())
        );
        assert_eq!(swaps, 0, "{side:?}");
    }
    // One detector run per frame, before both hands, and each hand decodes its output (the
    // detector checks every frame by default).
    for fusion in reports.map(|r| &r["fusion"]) {
        assert_eq!(fusion["shared_detections"], fusion["detections"], "{fusion}");
        assert!(fusion["detections"].as_u64().unwrap() * 10 >= frames * 9, "{fusion}");
    }
    // Both hands are found and tracked (the two-hand detector; BENCHMARKS.md, "Two hands").
    for side in HandSide::BOTH {
        let d = wrist_distances(&poses[side.index()], side, &truth);
        let m = median(d.iter().map(|x| x.0).collect());
        assert!(d.len() > 120 && m < 20.0, "{side:?}: {} wrists, median error {m:.1} mm", d.len());
    }
}

#[test]
fn one_hand_s_glove_unplugged_leaves_the_other_hand_s_glove_in_use() {
    let _serial = one_daemon_at_a_time();
    let rec = two_hand_recording("bimanual_dealing_cards");
    let dir = scratch("two-hands-unplug");
    let cfg = config(&dir, &rec, "realtime", "");
    let text = std::fs::read_to_string(&cfg).unwrap().replacen("hand = \"right\"", "hand = \"both\"", 1);
    std::fs::write(&cfg, text).unwrap();
    let mut config = Config::load(&cfg).unwrap();
    let prefix = format!("t{}u", std::process::id());
    config.publish.service_prefix = prefix.clone();
    let subscribers = [Hand::Left, Hand::Right].map(|h| PoseSubscriber::open(&prefix, h).unwrap());
    let faults = ReplayFaults {
        glove_unplugged_s: vec![(1.0, 2.0)],
        glove_unplugged_hand: Some(HandSide::Left),
        ..Default::default()
    };
    let stop = Arc::new(AtomicBool::new(false));
    let extras = ReplayExtras { faults, ..Default::default() };
    let daemon = std::thread::spawn(move || avi_htd::daemon::run_replay(&config, extras, stop, || {}));
    let mut poses: [Vec<HandPose>; 2] = Default::default();
    let deadline = Instant::now() + Duration::from_secs(120);
    let mut done = false;
    while !done && Instant::now() < deadline {
        done = daemon.is_finished();
        for (s, out) in subscribers.iter().zip(poses.iter_mut()) {
            while let Some(p) = s.try_receive().unwrap() {
                out.push(p);
            }
        }
        std::thread::sleep(Duration::from_micros(500));
    }
    let report = serde_json::to_value(daemon.join().unwrap().expect("the replay runs")).unwrap();
    assert_eq!(report["glove_connects"], 2, "the left glove is replugged: {report}");
    assert_eq!(report["other_hand"]["glove_connects"], 1, "the right glove stays: {report}");
    let [left, right] = &poses;
    assert_eq!(left.len(), right.len(), "both hands publish every frame");
    let first = left[0].capture_time_ns;
    let t = |p: &HandPose| (p.capture_time_ns - first) as f64 * 1e-9;
    let during = |p: &&HandPose| (1.2..1.9).contains(&t(p));
    assert!(left.iter().filter(during).count() > 30);
    assert!(left.iter().filter(during).all(|p| p.has(status::GLOVE_MISSING)), "the left glove is gone");
    assert!(right.iter().filter(during).all(|p| !p.has(status::GLOVE_MISSING)), "the right glove is not");
    assert!(left.iter().filter(|p| t(p) > 2.4).all(|p| !p.has(status::GLOVE_MISSING)), "the left glove is back");
}

#[test]
fn a_replay_tracks_only_hands_its_recording_has() {
    let _serial = one_daemon_at_a_time();
    let one_hand = common::daemon::recording("plain", Default::default());
    let dir = scratch("two-hands-refused");
    // The config says "right"; `--hand both` overrides it.
    let cfg = config(&dir, &one_hand, "fast", "");
    let daemon = |hand: &str| {
        std::process::Command::new(env!("CARGO_BIN_EXE_avi-htd"))
            .arg("--config")
            .arg(&cfg)
            .args(["--hand", hand])
            .output()
            .unwrap()
    };
    let out = daemon("both");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("the recording is of the right hand") && err.contains("no left hand"),
        "{err}"
    );
    let out = daemon("bofh");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("unknown hand `bofh`, expected one of \"left\", \"right\", \"both\""),
        "{err}"
    );
    // One hand of a two-hand recording: its glove's channels only.
    let rec = two_hand_recording("bimanual_dealing_cards");
    let (poses, report) = run_daemon("left-only", &rec, "left");
    assert!(report["other_hand"].is_null() && poses[1].is_empty(), "{report}");
    assert_eq!(report["glove_connects"], 1);
    assert!(poses[0].iter().filter(|p| p.has(status::GLOVE_MISSING)).count() * 20 < poses[0].len());
}

/// The two hands' trackers at once on two threads (the default) track exactly what they track
/// one after the other: a replay of every frame in order publishes the same poses either way.
#[test]
fn hands_tracked_in_parallel_publish_what_hands_tracked_in_turn_do() {
    let _serial = one_daemon_at_a_time();
    let rec = two_hand_recording("bimanual_dealing_cards");
    let run = |name: &str, parallel: bool| {
        run_daemon_with(name, &rec, "both", "fast", &format!("# inference\nhands_in_parallel = {parallel}"))
    };
    let (parallel, _) = run("parallel", true);
    let (in_turn, report) = run("in-turn", false);
    for side in HandSide::BOTH {
        let (a, b) = (&parallel[side.index()], &in_turn[side.index()]);
        assert_eq!(a.len(), b.len(), "{side:?}: {report}");
        assert!(a.iter().filter(|p| p.has(status::HAND_PRESENT)).count() * 2 > a.len(), "{side:?} barely tracked");
        // The recording's end is not an unplug: the last frames, queued behind the gloves' last
        // samples when the replay ended, keep their IMU windows (`glove_present`).
        for p in a.iter().rev().take(10).chain(b.iter().rev().take(10)) {
            assert!(!p.has(status::GLOVE_MISSING), "{side:?} pose {}: glove missing at the end", p.sequence);
        }
        for (p, q) in a.iter().zip(b) {
            let what = |p: &HandPose| {
                (p.status, p.fusion_mode, p.hand_present, p.wrist_position_mm, p.wrist_rotation_xyzw, p.landmarks_mm)
            };
            assert_eq!(what(p), what(q), "{side:?} pose {}", p.sequence);
        }
    }
}
