//! The daemon end to end: `avi-htd` replays a simulated recording through the real parsers,
//! rings, features, crops, ONNX Runtime and iceoryx2; subscribers run in this (another)
//! process. Also every degraded path: glove unplugged and back, a camera missing, both cameras
//! dark (faults injected into the replay, the pipeline in this process), a missing or wrong
//! model, a bad config, a subscriber that crashes.

mod common;

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

use glam::{DAffine3, DVec3};

use avi_ht_client::{FusionMode, Hand, HandPose, PoseSubscriber, status};
use avi_ht_core::recording::{GroundTruthMessage, Recording, topics};
use avi_htd::daemon::{Config, ReplayExtras};
use avi_htd::sources::replay::ReplayFaults;

use common::daemon::{config, one_daemon_at_a_time, recording, root, scratch, start_daemon};

/// Receives until the daemon exits (and a little after); returns the poses and the daemon's report.
fn collect(subscriber: &PoseSubscriber, daemon: Child, _dir: &Path) -> (Vec<HandPose>, serde_json::Value, String) {
    let (mut poses, report, stderr) = common::daemon::collect_poses(std::slice::from_ref(subscriber), daemon);
    (poses.swap_remove(0), report, stderr)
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

/// The one-camera test's bound on the median wrist error, mm. Measured on its recording: 19.5 mm
/// with the fine-tuned models at the default `detector.one_view_depth_gain` 0.1 (2026-12-24); with
/// the models trained on two views only, 16.9 mm with the detector's depth (gain 1) and 140.5 mm
/// without it (2026-12-21).
const ONE_VIEW_WRIST_MM: f64 = 60.0;

/// Median wrist position error (mm) and median mean-landmark error (mm) of the poses that
/// claim a valid wrist, matched to ground truth by relative capture time.
fn accuracy(poses: &[HandPose], truth: &[GroundTruthMessage]) -> (f64, f64, usize) {
    accuracy_of(poses, truth, status::WRIST_VALID)
}

/// `accuracy` over the poses with status bit `flag`.
fn accuracy_of(poses: &[HandPose], truth: &[GroundTruthMessage], flag: u32) -> (f64, f64, usize) {
    let t0_pose = poses[0].capture_time_ns as i64;
    let t0_truth = truth[0].exposure_mid_ns as i64;
    let (mut wrist, mut landmarks) = (Vec::new(), Vec::new());
    for p in poses.iter().filter(|p| p.has(flag)) {
        let dt = p.capture_time_ns as i64 - t0_pose;
        let Some(gt) = truth.iter().find(|g| (g.exposure_mid_ns as i64 - t0_truth - dt).abs() < 1_000_000) else {
            continue;
        };
        let rig_from_wrist: DAffine3 = gt.hand.rig_from_wrist.into();
        let w = DVec3::from_array(p.wrist_position_mm.map(|v| v as f64));
        wrist.push((w - rig_from_wrist.translation).length());
        let rig_from_world = DAffine3::from(gt.world_from_rig).inverse();
        let err: f64 = (0..21)
            .map(|l| {
                let truth = rig_from_world.transform_point3(DVec3::from_array(gt.hand.landmarks_world_mm[l]));
                (DVec3::from_array(p.landmarks_mm[l].map(|v| v as f64)) - truth).length()
            })
            .sum::<f64>()
            / 21.0;
        landmarks.push(err);
    }
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
    };
    let n = wrist.len();
    (median(&mut wrist), median(&mut landmarks), n)
}

fn assert_in_order(poses: &[HandPose]) {
    for w in poses.windows(2) {
        assert_eq!(w[1].sequence, w[0].sequence + 1, "sequence gap");
        assert!(w[1].capture_time_ns > w[0].capture_time_ns, "capture times not increasing");
    }
}

#[test]
fn a_replayed_session_reaches_a_subscriber_in_another_process_every_frame_in_order() {
    let _serial = one_daemon_at_a_time();
    let dir = scratch("realtime");
    let rec = recording("plain", Default::default());
    let cfg = config(&dir, &rec, "realtime", "");
    let prefix = format!("t{}a", std::process::id());
    let subscriber = PoseSubscriber::open(&prefix, Hand::Right).unwrap();
    let daemon = start_daemon(&cfg, &prefix, &[]);
    let (poses, report, log) = collect(&subscriber, daemon, &dir);
    let frames = report["fusion"]["frames"].as_u64().unwrap();
    let published = report["fusion"]["published"].as_u64().unwrap();
    let recorded_frames = report["camera_frames"][0].as_u64().unwrap();
    assert!(recorded_frames >= 170, "{report}");
    // No camera preview unless asked for (`publish.camera_preview_hz`).
    assert_eq!(report["camera_previews"], 0, "{report}");
    // Real time: the first frame's re-acquisition search takes a few frame periods, so the camera
    // frames that arrive meanwhile are dropped as stale (never queued). On a loaded machine one
    // camera's frame can go stale while its partner is tracked alone (a single-view frame). Every
    // camera frame is accounted for: in a tracked pair, tracked alone, or dropped (stale, or by the
    // camera source when its ring was full).
    let f = &report["fusion"];
    let stale = f["stale_frames_dropped"].as_u64().unwrap();
    let (paired, single) = (f["paired_frames"].as_u64().unwrap(), f["single_view_frames"].as_u64().unwrap());
    assert_eq!(frames, paired + single, "{report}");
    let camera_frames = recorded_frames + report["camera_frames"][1].as_u64().unwrap();
    // A share, not a count: how many go stale depends on the machine's load (a quiet 2-core
    // machine drops a few at the start, a CI runner beside other jobs up to ~7%).
    assert!(stale * 10 <= camera_frames, "{report}");
    let dropped_by_source: u64 = (0..2).map(|c| report["camera_dropped_frames"][c].as_u64().unwrap()).sum();
    assert_eq!(
        2 * paired + single + stale + dropped_by_source,
        camera_frames,
        "every camera frame tracked once or dropped: {report}"
    );
    // When both cameras' frames are late past `cameras.timeout_ms` (a 2-core machine under the
    // test harness), the glove alone gives a pose in between: rare, flagged, and counted.
    let imu_only = f["imu_only_poses"].as_u64().unwrap();
    assert!(imu_only * 50 <= frames, "IMU-only poses are rare with both cameras live: {report}");
    assert_eq!(published, frames + imu_only, "a pose for every frame: {report}\n{log}");
    // Every tracked frame's stages are in the report's histograms, in a sensible order; every
    // attempt to publish, the IMU-only poses too, in the publish stage's.
    let t = &report["timings"];
    for stage in ["queue", "imu_window", "crop", "inference", "track", "receive_to_publish", "capture_to_publish"] {
        assert_eq!(t[stage]["count"].as_u64(), Some(frames), "{stage}: {t}");
    }
    let attempts = published + f["publish_errors"].as_u64().unwrap();
    assert_eq!(t["publish"]["count"].as_u64(), Some(attempts), "publish: {t}");
    let p50 = |stage: &str| t[stage]["p50_us"].as_f64().unwrap();
    assert!(
        p50("inference") > 0.0 && p50("inference") < p50("track") && p50("track") <= p50("receive_to_publish"),
        "{t}"
    );
    assert!(p50("receive_to_publish") < p50("capture_to_publish"), "{t}");
    assert_eq!(poses.len() as u64, published, "the subscriber got every pose");
    assert_in_order(&poses);
    assert_eq!(poses[0].sequence, 0);
    // CLOCK_SETTLING only while the first IMU window fills after the glove connects
    // (docs/ipc.md): never past the first 200 ms.
    let settling_until = poses[0].capture_time_ns + 200_000_000;
    assert!(
        poses.iter().all(|p| p.status & status::CLOCK_SETTLING == 0 || p.capture_time_ns < settling_until),
        "CLOCK_SETTLING after the first window"
    );
    // A pose tells the drops since the pose before it; a drop after the last pose has no pose to
    // tell it (at most the last stereo pair, when the replay ends on a loaded machine).
    let told: u64 = poses.iter().map(|p| p.dropped_frames as u64).sum();
    assert!(
        told <= stale && stale - told <= 2,
        "each pose says how many camera frames were dropped before it: {told} told, {stale} dropped"
    );
    let truth = ground_truth(&rec);
    let (wrist, landmarks, n) = accuracy(&poses, &truth);
    eprintln!(
        "real-time replay: {n} tracked poses, median wrist error {wrist:.1} mm, median landmark error {landmarks:.1} mm"
    );
    assert!(n as u64 > frames * 8 / 10, "tracked {n} of {frames}");
    assert!(wrist < 12.0 && landmarks < 15.0, "wrist {wrist:.1} mm, landmarks {landmarks:.1} mm");
    for p in &poses {
        assert_eq!(p.layout_version, avi_ht_client::LAYOUT_VERSION);
        assert_eq!(p.hand_side, 1);
        assert!(p.publish_time_ns >= p.receive_time_ns && p.receive_time_ns >= p.capture_time_ns);
        assert!(!p.has(status::HEAD_GRAVITY_MISSING), "the recording's head tracker covers every frame");
    }
    assert!(report["replay"]["head_poses"].as_u64().unwrap() > 500, "{report}");
    let fused: Vec<_> = poses.iter().filter(|p| p.mode() == Some(FusionMode::AviHt)).collect();
    assert!(fused.len() > poses.len() * 9 / 10, "AVI-HT mode ran");
    assert!(fused.iter().any(|p| p.imu_importance.iter().sum::<f32>() > 0.0), "IMU importance published");
}

/// Runs a real-time replay with `extra` config and returns the poses and the report.
fn run_with(name: &str, rec: &Path, extra: &str, suffix: &str) -> (Vec<HandPose>, serde_json::Value) {
    let dir = scratch(name);
    let cfg = config(&dir, rec, "realtime", extra);
    let prefix = format!("t{}{suffix}", std::process::id());
    let subscriber = PoseSubscriber::open(&prefix, Hand::Right).unwrap();
    let daemon = start_daemon(&cfg, &prefix, &[]);
    let (poses, report, _) = collect(&subscriber, daemon, &dir);
    assert_in_order(&poses);
    assert_eq!(poses.len() as u64, report["fusion"]["published"].as_u64().unwrap());
    (poses, report)
}

/// Like `run_with`, with `faults` injected into the replay: the daemon's pipeline runs in this
/// process (`daemon::run_replay`: faults are not a daemon setting), the subscriber beside it.
fn run_with_faults(name: &str, rec: &Path, faults: ReplayFaults, suffix: &str) -> (Vec<HandPose>, serde_json::Value) {
    let dir = scratch(name);
    let config = Config::load(&config(&dir, rec, "realtime", "")).unwrap();
    let prefix = format!("t{}{suffix}", std::process::id());
    let subscriber = PoseSubscriber::open(&prefix, Hand::Right).unwrap();
    let mut config = config;
    config.publish.service_prefix = prefix;
    let stop = Arc::new(AtomicBool::new(false));
    let extras = ReplayExtras { faults, ..Default::default() };
    let daemon = std::thread::spawn(move || avi_htd::daemon::run_replay(&config, extras, stop, || {}));
    let mut poses = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(120);
    while !daemon.is_finished() && Instant::now() < deadline {
        while let Some(p) = subscriber.try_receive().unwrap() {
            poses.push(p);
        }
        std::thread::sleep(Duration::from_micros(500));
    }
    let report = daemon.join().expect("the daemon thread").expect("the replay runs");
    while let Some(p) = subscriber.try_receive().unwrap() {
        poses.push(p);
    }
    let report = serde_json::to_value(&report).unwrap();
    assert_in_order(&poses);
    assert_eq!(poses.len() as u64, report["fusion"]["published"].as_u64().unwrap());
    (poses, report)
}

/// Seconds of the pose after the first pose.
fn t_of(p: &HandPose, first: &HandPose) -> f64 {
    (p.capture_time_ns - first.capture_time_ns) as f64 * 1e-9
}

#[test]
fn an_unplugged_glove_degrades_to_vision_only_and_recovers_on_replug() {
    let _serial = one_daemon_at_a_time();
    let rec = recording("plain", Default::default());
    let (poses, report) = run_with_faults(
        "unplug",
        &rec,
        ReplayFaults { glove_unplugged_s: vec![(1.2, 2.0)], ..Default::default() },
        "b",
    );
    assert_eq!(report["glove_connects"], 2, "{report}");
    let first = poses[0];
    let during: Vec<_> = poses.iter().filter(|p| (1.4..1.9).contains(&t_of(p, &first))).collect();
    let after: Vec<_> = poses.iter().filter(|p| t_of(p, &first) > 2.4).collect();
    assert!(!during.is_empty() && !after.is_empty());
    for p in &during {
        assert!(p.has(status::GLOVE_MISSING | status::DEGRADED), "status {:#x}", p.status);
        assert_eq!(p.mode(), Some(FusionMode::Vision));
    }
    // Vision still tracks the hand. A frame whose partner went stale on a loaded machine is
    // tracked on one view, and a one-view wrist is not published as valid
    // (tracking.single_view_wrist); a frame on which the detector sees the hand in neither view
    // is not tracked (docs/detector.md: one of the 30 here with the two-hand detector).
    let tracked = during.iter().filter(|p| p.has(status::WRIST_VALID) || p.cameras_used_mask != 0b11).count();
    assert!(tracked * 10 >= during.len() * 9, "vision tracks the hand on {tracked} of {} frames", during.len());
    for p in &after {
        assert!(!p.has(status::GLOVE_MISSING) && !p.has(status::DEGRADED), "status {:#x}", p.status);
        assert_eq!(p.mode(), Some(FusionMode::AviHt));
    }
}

#[test]
fn a_wrist_nearer_than_the_reach_allows_is_a_lost_hand_and_searched_for() {
    let _serial = one_daemon_at_a_time();
    let rec = recording("plain", Default::default());
    // The simulated hands stay 330-500 mm from the headset: with the nearest allowed wrist at
    // 850 mm (and the farthest at 900) the true hand is never in reach, so the tracker keeps
    // searching, and no pose nearer than 850 mm is ever called a hand.
    let (poses, report) = run_with("too-near", &rec, "[tracking]\nmin_wrist_distance_mm = 850.0\n", "n");
    let vision: Vec<_> = poses.iter().filter(|p| p.mode() != Some(FusionMode::Imu)).collect();
    assert!(vision.len() > poses.len() / 2, "{report}");
    for p in poses.iter().filter(|p| p.has(status::HAND_PRESENT)) {
        let distance = p.wrist_position_mm.iter().map(|v| v * v).sum::<f32>().sqrt();
        assert!((850.0..=900.0).contains(&distance), "a hand at {distance} mm: {report}");
    }
    let present = vision.iter().filter(|p| p.has(status::HAND_PRESENT)).count();
    assert!(present * 2 < vision.len(), "{present} of {} poses with a hand: {report}", vision.len());
    let searching = vision.iter().filter(|p| p.has(status::REACQUIRING)).count();
    assert!(searching * 4 >= vision.len(), "a search at least every 4th frame: {searching} of {}", vision.len());
    // With the default reach the same recording is tracked.
    let (poses, report) = run_with("near-default", &rec, "", "o");
    let present = poses.iter().filter(|p| p.has(status::HAND_PRESENT)).count();
    assert!(present * 10 >= poses.len() * 9, "{present} of {} poses with a hand: {report}", poses.len());
}

#[test]
fn a_hand_that_leaves_every_view_is_not_reported_and_is_tracked_again_soon_after_it_returns() {
    let _serial = one_daemon_at_a_time();
    // Away over 1.0-3.0 s: gone from 1.6 s, starts back at 2.4 s, in view again by 3.0 s.
    let faults = common::SimFaults { hand_away: vec![(1.0, 3.0)], duration_s: Some(4.5), ..Default::default() };
    let rec = recording("away", faults);
    let (poses, report) = run_with("away", &rec, "", "w");
    let first = poses[0];
    let away: Vec<_> = poses.iter().filter(|p| (1.75..2.35).contains(&t_of(p, &first))).collect();
    assert!(away.len() > 20, "{} poses while away: {report}", away.len());
    let said = away.iter().filter(|p| p.has(status::HAND_PRESENT)).count();
    assert_eq!(said, 0, "{said} of {} poses with the hand in no view said HAND_PRESENT: {report}", away.len());
    // The detector ran on every frame; the pose model on none without a hand (a re-acquisition
    // runs it twice), so it ran fewer times than there were frames.
    assert!(report["fusion"]["detections"].as_u64().unwrap() >= poses.len() as u64, "{report}");
    assert!(report["fusion"]["inferences"].as_u64().unwrap() < poses.len() as u64, "{report}");
    // Back in view by 3.0 s: tracked within 10 frames, and held from then on.
    let back: Vec<_> = poses.iter().filter(|p| t_of(p, &first) >= 3.0).collect();
    let first_tracked = back.iter().position(|p| p.has(status::HAND_PRESENT)).unwrap_or(back.len());
    assert!(first_tracked <= 10, "tracked {first_tracked} frames after the return: {report}");
    let held = back[first_tracked..].iter().filter(|p| p.has(status::HAND_PRESENT)).count();
    assert!(held * 10 >= (back.len() - first_tracked) * 9, "{held} of {} after: {report}", back.len() - first_tracked);
    // The hand coming back moves fast: some frames were cropped where the detector saw it, not
    // where the last pose left it (`detector.recentre_px`); with it off, none.
    let recentred = report["fusion"]["recentred"].as_u64().unwrap();
    assert!(recentred > 0 && recentred < poses.len() as u64, "{report}");
    let (_, off) = run_with("away-no-recentre", &rec, "[detector]\nrecentre_px = 0.0\n", "y");
    assert_eq!(off["fusion"]["recentred"].as_u64(), Some(0), "{off}");
}

#[test]
fn without_its_detector_the_daemon_searches_a_grid_and_says_why() {
    let _serial = one_daemon_at_a_time();
    let rec = recording("plain", Default::default());
    let (poses, report) =
        run_with("no-detector", &rec, "# inference\ndetector_model = \"/nonexistent/hand_detector.onnx\"\n", "g");
    assert_eq!(report["fusion"]["detections"].as_u64(), Some(0), "{report}");
    assert!(report["fusion"]["acquisitions"].as_u64().unwrap() >= 1, "{report}");
    let present = poses.iter().filter(|p| p.has(status::HAND_PRESENT)).count();
    assert!(present * 10 >= poses.len() * 8, "{present} of {} tracked by the grid: {report}", poses.len());
}

#[test]
fn a_missing_camera_tracks_on_one_view_and_says_so() {
    let _serial = one_daemon_at_a_time();
    let rec = recording("plain", Default::default());
    let (poses, report) =
        run_with_faults("one-camera", &rec, ReplayFaults { cameras_missing: vec![1], ..Default::default() }, "c");
    assert_eq!(report["camera_frames"][1], 0, "{report}");
    let f = &report["fusion"];
    let dropped = f["stale_frames_dropped"].as_u64().unwrap() + report["camera_dropped_frames"][0].as_u64().unwrap();
    assert_eq!(f["single_view_frames"].as_u64().unwrap() + dropped, 179, "{report}");
    // On a loaded machine a re-acquisition search can outlast `cameras.timeout_ms`: the one camera
    // then looks gone for a moment, and the glove alone gives a pose (both cameras flagged). Seen:
    // 3% of poses with a dataset being generated beside the test suite on a 2-core VM.
    let imu_only = poses.iter().filter(|p| p.mode() == Some(FusionMode::Imu)).count();
    assert!(imu_only * 20 <= poses.len(), "{imu_only} IMU-only poses: {f}");
    for p in poses.iter().filter(|p| p.mode() != Some(FusionMode::Imu)) {
        let (seq, status, mode) = (p.sequence, p.status, p.fusion_mode);
        let said = format!("pose {seq}: status {status:#x}, mode {mode}: {f}");
        assert!(p.has(status::RIGHT_CAMERA_MISSING) && !p.has(status::LEFT_CAMERA_MISSING), "{said}");
        assert_eq!(p.cameras_used_mask & 2, 0);
    }
    // The fingers are tracked from one view; the wrist is not claimed (single_view_wrist = false).
    let tracked = poses.iter().filter(|p| p.has(status::FINGERS_VALID)).count();
    assert!(tracked > poses.len() / 2, "one view still tracks most frames: {tracked} of {}", poses.len());
    assert!(poses.iter().all(|p| !p.has(status::WRIST_VALID)));
    for p in &poses {
        assert!(p.landmarks_mm.iter().flatten().chain(&p.joint_angles_rad).all(|v| v.is_finite()), "no NaN published");
    }
    // The wrist's depth is the fused model's own one-view depth (trained with one view dropped),
    // pulled a little towards the detector's (`detector.one_view_depth_gain`; BENCHMARKS.md,
    // issue 24, "the committed models fine-tuned on the loop recipe").
    let (wrist, _, n) = accuracy_of(&poses, &ground_truth(&rec), status::FINGERS_VALID);
    eprintln!("one camera: {n} tracked poses, median wrist error {wrist:.1} mm");
    assert!(wrist < ONE_VIEW_WRIST_MM, "one-view wrist p50 {wrist:.1} mm over {n} poses");
}

#[test]
fn with_both_cameras_dark_the_glove_alone_keeps_the_fingers_and_vision_reacquires_after() {
    let _serial = one_daemon_at_a_time();
    let rec = recording("plain", Default::default());
    let (poses, report) =
        run_with_faults("dark", &rec, ReplayFaults { cameras_dark_s: vec![(1.0, 2.0)], ..Default::default() }, "d");
    assert!(report["fusion"]["imu_only_poses"].as_u64().unwrap() >= 40, "{report}");
    let first = poses[0];
    let dark: Vec<_> = poses.iter().filter(|p| (1.3..1.9).contains(&t_of(p, &first))).collect();
    assert!(dark.len() >= 30, "IMU-only poses at the camera rate: {}", dark.len());
    for p in &dark {
        assert_eq!(p.mode(), Some(FusionMode::Imu));
        assert!(p.has(
            status::FINGERS_VALID | status::DEGRADED | status::LEFT_CAMERA_MISSING | status::RIGHT_CAMERA_MISSING
        ));
        assert!(!p.has(status::WRIST_VALID), "the wrist is held, not tracked");
    }
    let after: Vec<_> = poses.iter().filter(|p| t_of(p, &first) > 2.5).collect();
    assert!(after.iter().all(|p| p.mode() == Some(FusionMode::AviHt)), "fused again when the cameras return");
    let tracked = after.iter().filter(|p| p.has(status::WRIST_VALID)).count();
    let flags: Vec<String> = after.iter().map(|p| format!("{:#x}", p.status)).collect();
    assert!(tracked > after.len() / 2, "vision tracks again: {tracked} of {}: {flags:?} {report}", after.len());
}

#[test]
fn lost_glove_reports_are_bridged_and_every_frame_is_still_tracked() {
    let _serial = one_daemon_at_a_time();
    let rec = recording("lossy", common::SimFaults { report_loss: Some(0.03), ..Default::default() });
    let (poses, report) = run_with("lossy", &rec, "", "e");
    assert!(report["glove_missing_samples"].as_u64().unwrap() > 0, "{report}");
    // Every camera frame gives a pose; so does a rare wait past `cameras.timeout_ms` (IMU-only).
    let frames = report["fusion"]["frames"].as_u64().unwrap();
    let imu_only = report["fusion"]["imu_only_poses"].as_u64().unwrap();
    assert!(imu_only * 50 <= frames, "{report}");
    assert_eq!(poses.len() as u64, frames + imu_only, "{report}");
    assert!(poses.iter().any(|p| p.has(status::IMU_GAP_BRIDGED)), "gaps are flagged");
    assert!(poses.iter().filter(|p| p.mode() == Some(FusionMode::AviHt)).count() > poses.len() * 9 / 10);
}

#[test]
fn the_headset_gravity_reaches_a_model_that_reads_it_and_its_loss_is_flagged() {
    let _serial = one_daemon_at_a_time();
    let rec = recording("head-lost", common::SimFaults { head_tracking_lost: vec![(1.2, 2.0)], ..Default::default() });
    let dir = scratch("head-gravity");
    let cfg = config(&dir, &rec, "fast", "");
    // The fused model is the contract fixture that reads gravity_in_rig (contract version 2); the
    // committed models of version 1 are never fed it and never flag it.
    let committed = root().join("models").join("avi_ht_ume.onnx");
    let reads_gravity = root().join("tests/fixtures/onnx/valid_tiny_v2.onnx");
    let text = std::fs::read_to_string(&cfg).unwrap();
    let text = text.replace(&format!("{committed:?}"), &format!("{reads_gravity:?}"));
    assert!(text.contains("valid_tiny_v2"), "{text}");
    std::fs::write(&cfg, text).unwrap();
    let prefix = format!("t{}g", std::process::id());
    let subscriber = PoseSubscriber::open(&prefix, Hand::Right).unwrap();
    let (poses, report, _) = collect(&subscriber, start_daemon(&cfg, &prefix, &[]), &dir);
    let head_poses = report["replay"]["head_poses"].as_u64().unwrap();
    assert!((595..=601).contains(&head_poses), "3 s of 200-Hz head poses: {report}");
    assert_eq!(report["replay"]["malformed_head_poses"], 0);
    let first = poses[0];
    let during: Vec<_> = poses.iter().filter(|p| (1.3..1.9).contains(&t_of(p, &first))).collect();
    let outside: Vec<_> = poses.iter().filter(|p| !(1.1..2.1).contains(&t_of(p, &first))).collect();
    assert!(during.len() > 20 && outside.len() > 60, "{} and {} poses", during.len(), outside.len());
    for p in &during {
        assert!(p.has(status::HEAD_GRAVITY_MISSING), "tracking lost, status {:#x}", p.status);
        assert_eq!(p.mode(), Some(FusionMode::AviHt), "the model still runs, without the gravity");
    }
    for p in &outside {
        assert!(!p.has(status::HEAD_GRAVITY_MISSING), "at {:.2} s: status {:#x}", t_of(p, &first), p.status);
    }
}

#[test]
fn a_failed_sensor_is_flagged_and_fusion_continues() {
    let _serial = one_daemon_at_a_time();
    let rec = recording("sensor5", common::SimFaults { sensor_dropouts: vec![(5, 1.0, 2.0)], ..Default::default() });
    let (poses, _) = run_with("sensor", &rec, "", "f");
    let first = poses[0];
    let during: Vec<_> = poses.iter().filter(|p| (1.2..1.9).contains(&t_of(p, &first))).collect();
    assert!(!during.is_empty());
    for p in &during {
        assert!(p.has(status::IMU_SENSOR_MISSING), "status {:#x}", p.status);
        assert_eq!(p.imu_valid_mask & (1 << 5), 0);
        assert_eq!(p.mode(), Some(FusionMode::AviHt), "one sensor out does not stop fusion");
    }
}

#[test]
fn every_fusion_mode_runs_through_the_daemon() {
    let _serial = one_daemon_at_a_time();
    let rec = recording("plain", Default::default());
    for (i, mode) in ["vision", "ekf", "imu"].iter().enumerate() {
        let (poses, report) =
            run_with(&format!("mode-{mode}"), &rec, &format!("mode = \"{mode}\"\n"), &format!("g{i}"));
        assert_eq!(report["mode"], *mode);
        let expected = FusionMode::from_name(mode).unwrap();
        let ran = poses.iter().filter(|p| p.mode() == Some(expected)).count();
        assert!(ran > poses.len() * 9 / 10, "{mode}: {ran} of {} poses", poses.len());
        if expected == FusionMode::Imu {
            let imu_poses = poses.iter().filter(|p| p.mode() == Some(FusionMode::Imu));
            assert!(imu_poses.clone().all(|p| !p.has(status::WRIST_VALID)), "IMU-only never claims the wrist");
            assert!(poses.iter().filter(|p| p.has(status::FINGERS_VALID)).count() > poses.len() * 9 / 10);
        } else {
            let (wrist, landmarks, n) = accuracy(&poses, &ground_truth(&rec));
            eprintln!("{mode}: {n} tracked, median wrist {wrist:.1} mm, landmarks {landmarks:.1} mm");
            assert!(wrist < 15.0 && landmarks < 20.0, "{mode}: wrist {wrist:.1} landmarks {landmarks:.1}");
        }
    }
}

/// Runs the daemon on `cfg` with no subscriber until it exits; returns its run report.
fn run_to_report(cfg: &Path, dir: &Path, prefix_suffix: &str) -> serde_json::Value {
    let out = Command::new(env!("CARGO_BIN_EXE_avi-htd"))
        .arg("--config")
        .arg(cfg)
        .args(["--service-prefix", &format!("t{}{prefix_suffix}", std::process::id()), "--report"])
        .arg(dir.join("report.json"))
        .env("RUST_LOG", "warn")
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap()).unwrap()
}

#[test]
fn the_fast_pace_is_lossless() {
    let _serial = one_daemon_at_a_time();
    let dir = scratch("fast");
    let rec = recording("plain", Default::default());
    let cfg = config(&dir, &rec, "fast", "");
    let report = run_to_report(&cfg, &dir, "h");
    assert_eq!(report["fusion"]["frames"], report["camera_frames"][0], "{report}");
    assert_eq!(report["fusion"]["published"], report["fusion"]["frames"], "{report}");
    assert_eq!(report["glove_dropped_samples"], 0);
    assert_eq!(report["camera_dropped_frames"][0], 0);
}

fn daemon_error(cfg: &Path) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_avi-htd"))
        .arg("--config")
        .arg(cfg)
        .arg("--check")
        .env("RUST_LOG", "error")
        .output()
        .unwrap();
    assert!(!out.status.success(), "should fail");
    String::from_utf8_lossy(&out.stderr).to_string()
}

#[test]
fn a_missing_or_wrong_model_stops_the_start_with_an_error_naming_it() {
    let _serial = one_daemon_at_a_time();
    let rec = recording("plain", Default::default());
    let dir = scratch("missing-model");
    let cfg = config(&dir, &rec, "fast", "# inference\n");
    let text = std::fs::read_to_string(&cfg).unwrap().replace("avi_ht_ume.onnx", "no_such_model.onnx");
    std::fs::write(&cfg, text).unwrap();
    let err = daemon_error(&cfg);
    assert!(err.contains("no_such_model.onnx") && err.contains("does not exist"), "{err}");

    let wrong = root().join("tests/fixtures/onnx/wrong_crops_shape.onnx");
    let text = std::fs::read_to_string(&cfg)
        .unwrap()
        .replace(&format!("{:?}", root().join("models").join("no_such_model.onnx")), &format!("{wrong:?}"));
    std::fs::write(&cfg, text).unwrap();
    let err = daemon_error(&cfg);
    assert!(err.contains("does not match the model contract") && err.contains("`crops`"), "{err}");
}

#[test]
fn a_missing_onnx_runtime_is_an_error_naming_where_it_looked() {
    let _serial = one_daemon_at_a_time();
    let rec = recording("plain", Default::default());
    let dir = scratch("missing-runtime");
    let cfg = config(&dir, &rec, "fast", "# inference\nonnxruntime = \"/nonexistent/libonnxruntime.so.1.31.1\"\n");
    let err = daemon_error(&cfg);
    assert!(
        err.contains("ONNX Runtime library not found") && err.contains("/nonexistent/libonnxruntime.so.1.31.1"),
        "{err}"
    );
}

#[test]
fn a_bad_config_value_is_an_error_naming_the_key_and_value() {
    let _serial = one_daemon_at_a_time();
    let rec = recording("plain", Default::default());
    let dir = scratch("bad-config");
    let cfg = config(&dir, &rec, "fast", "mode = \"turbo\"\n");
    let err = daemon_error(&cfg);
    assert!(err.contains("`mode`") && err.contains("\"turbo\""), "{err}");
    let cfg = config(&dir, &rec, "fast", "# source\nglove_unplug = 3\n");
    let err = daemon_error(&cfg);
    assert!(err.contains("glove_unplug"), "unknown key named: {err}");
}

/// Run as a child process by the crash test: subscribes and waits to be killed.
#[test]
#[ignore = "helper process for a_crashed_subscriber_does_not_disturb_the_daemon_or_other_subscribers"]
fn subscriber_helper_process() {
    let Ok(prefix) = std::env::var("AVI_HT_TEST_PREFIX") else { return };
    let subscriber = PoseSubscriber::open(&prefix, Hand::Right).unwrap();
    println!("subscribed");
    loop {
        // Take a few poses and then hold on to nothing: a crash can come at any point.
        let _ = subscriber.wait(Duration::from_millis(50));
    }
}

#[test]
fn a_crashed_subscriber_does_not_disturb_the_daemon_or_other_subscribers() {
    let _serial = one_daemon_at_a_time();
    let rec = recording("plain", Default::default());
    let dir = scratch("crash");
    let cfg = config(&dir, &rec, "realtime", "");
    let prefix = format!("t{}i", std::process::id());
    let subscriber = PoseSubscriber::open(&prefix, Hand::Right).unwrap();
    let mut helper = Command::new(std::env::current_exe().unwrap())
        .args(["--ignored", "--exact", "subscriber_helper_process", "--nocapture"])
        .env("AVI_HT_TEST_PREFIX", &prefix)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut line = String::new();
    std::io::BufRead::read_line(&mut std::io::BufReader::new(helper.stdout.take().unwrap()), &mut line).unwrap();
    let daemon = start_daemon(&cfg, &prefix, &[]);
    let killer = std::thread::spawn(move || {
        std::thread::sleep(Duration::from_millis(1200));
        helper.kill().unwrap(); // SIGKILL: no clean-up on its side
        helper.wait().unwrap();
    });
    let (poses, report, _) = collect(&subscriber, daemon, &dir);
    killer.join().unwrap();
    assert_in_order(&poses);
    assert_eq!(poses.len() as u64, report["fusion"]["published"].as_u64().unwrap(), "{report}");
    assert_eq!(report["fusion"]["publish_errors"], 0, "{report}");
    let f = &report["fusion"];
    // Real time on 2 cores with a third process: a late frame may be dropped as stale, never
    // queued. Every camera frame is tracked (a pair uses two), dropped, or refused by a ring
    // that the fusion thread had no time to drain.
    let n = |v: &serde_json::Value| v.as_u64().unwrap();
    let refused = n(&report["camera_dropped_frames"][0]) + n(&report["camera_dropped_frames"][1]);
    assert_eq!(
        2 * n(&f["paired_frames"]) + n(&f["single_view_frames"]) + n(&f["stale_frames_dropped"]) + refused,
        n(&report["camera_frames"][0]) + n(&report["camera_frames"][1]),
        "{report}"
    );
}

#[test]
fn under_systemd_the_daemon_notifies_ready_status_watchdog_and_stopping() {
    let _serial = one_daemon_at_a_time();
    let rec = recording("plain", Default::default());
    let dir = scratch("notify");
    let cfg = config(&dir, &rec, "realtime", "");
    // Play the service manager: a datagram socket in $NOTIFY_SOCKET, a 200-ms watchdog.
    let socket_path = dir.join("notify.sock");
    std::fs::remove_file(&socket_path).ok();
    let socket = std::os::unix::net::UnixDatagram::bind(&socket_path).unwrap();
    socket.set_read_timeout(Some(Duration::from_millis(200))).unwrap();
    let daemon = Command::new(env!("CARGO_BIN_EXE_avi-htd"))
        .arg("--config")
        .arg(&cfg)
        .args(["--service-prefix", &format!("t{}n", std::process::id())])
        .env("NOTIFY_SOCKET", &socket_path)
        .env("WATCHDOG_USEC", "200000")
        .env("RUST_LOG", "warn")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut messages = Vec::new();
    let mut buf = [0u8; 512];
    let deadline = Instant::now() + Duration::from_secs(60);
    while Instant::now() < deadline {
        match socket.recv(&mut buf) {
            Ok(n) => {
                let m = String::from_utf8_lossy(&buf[..n]).to_string();
                let stopping = m == "STOPPING=1";
                messages.push(m);
                if stopping {
                    break;
                }
            }
            Err(_) => continue,
        }
    }
    let out = daemon.wait_with_output().unwrap();
    assert!(out.status.success());
    assert_eq!(messages.first().map(String::as_str), Some("READY=1"), "{messages:?}");
    assert!(messages[1].starts_with("STATUS=tracking the right hand (avi-ht mode) on avi-ht/"), "{messages:?}");
    // A 3-s replay with a 200-ms watchdog: petted every 100 ms.
    let pets = messages.iter().filter(|m| *m == "WATCHDOG=1").count();
    assert!(pets >= 20, "{pets} watchdog messages: {messages:?}");
    assert_eq!(messages.last().map(String::as_str), Some("STOPPING=1"));
}

#[test]
fn a_looped_replay_plays_every_pass_and_reconnects_the_glove_each_time() {
    let _serial = one_daemon_at_a_time();
    let dir = scratch("loops");
    let rec = recording("plain", Default::default());
    let cfg = config(&dir, &rec, "fast", "# source\nloops = 3\n");
    let report = run_to_report(&cfg, &dir, "l");
    let per_pass = report["replay"]["camera_frames"].as_u64().unwrap() / 2 / 3;
    assert!(per_pass >= 170, "{report}");
    // Three passes of every frame, each tracked and published (fast pace is lossless).
    assert_eq!(report["camera_frames"][0].as_u64(), Some(3 * per_pass), "{report}");
    assert_eq!(report["fusion"]["published"], report["fusion"]["frames"], "{report}");
    assert_eq!(report["fusion"]["frames"].as_u64(), Some(3 * per_pass), "{report}");
    assert_eq!(report["glove_connects"], 3, "{report}");
    assert!(report["replay"]["duration_s"].as_f64().unwrap() > 8.5, "{report}");
}

/// `publish.glove_rate_poses`: between camera frames a pose per glove sample, each describing a
/// later instant than the one before, saying what made it and how old its vision part is; the
/// camera frames are all still tracked and published.
#[test]
fn glove_rate_poses_come_between_the_frames_in_time_order() {
    let _serial = one_daemon_at_a_time();
    let rec = recording("plain", Default::default());
    let dir = scratch("glove-rate");
    let cfg = config(&dir, &rec, "realtime", "[publish]\nglove_rate_poses = true");
    let prefix = format!("t{}gr", std::process::id());
    let subscriber = PoseSubscriber::open(&prefix, Hand::Right).unwrap();
    let (poses, report, _) = collect(&subscriber, start_daemon(&cfg, &prefix, &[]), &dir);
    assert_eq!(poses.len() as u64, report["fusion"]["published"].as_u64().unwrap());
    assert!(poses.windows(2).all(|w| w[1].sequence == w[0].sequence + 1), "sequence gap");
    let fusion = &report["fusion"];
    let glove: Vec<&HandPose> = poses.iter().filter(|p| p.source() == Some(avi_ht_client::PoseSource::Glove)).collect();
    assert_eq!(glove.len() as u64, fusion["glove_poses"].as_u64().unwrap());
    let camera = poses.len() - glove.len();
    assert_eq!(camera as u64, fusion["frames"].as_u64().unwrap() - fusion["untracked_frames"].as_u64().unwrap());
    // 200-Hz samples, 60-Hz frames: about 2.3 glove poses per frame while the hand is tracked.
    assert!(glove.len() > camera * 3 / 2, "{} glove poses for {camera} frames", glove.len());
    // Live pacing: the samples that came while a frame was tracked went out then (the trackers
    // on their own thread), not after the frame's pose: a sample every 5 ms against a few ms of
    // tracking per 16.7-ms frame.
    let while_tracking = fusion["glove_poses_while_tracking"].as_u64().unwrap();
    assert!(while_tracking > camera as u64 / 10, "{while_tracking} glove poses while tracking, {camera} frames");
    for w in poses.windows(2) {
        assert!(
            w[1].capture_time_ns >= w[0].capture_time_ns,
            "capture times went back: {:?}",
            (w[0].sequence, w[1].sequence)
        );
    }
    for p in &glove {
        assert!(
            p.vision_capture_time_ns < p.capture_time_ns && p.capture_time_ns - p.vision_capture_time_ns < 60_000_000
        );
        assert!(p.has(status::HAND_PRESENT | status::FINGERS_VALID));
        // Landmark 5 is the wrist: the kinematics were written for the carried pose.
        let wrist = DVec3::from_array(p.wrist_position_mm.map(f64::from));
        assert!((DVec3::from_array(p.landmarks_mm[5].map(f64::from)) - wrist).length() < 1.0);
    }
    // Consecutive glove poses of one frame interval differ: the fingers move with the glove.
    let moved = glove.windows(2).filter(|w| w[0].joint_angles_rad != w[1].joint_angles_rad).count();
    assert!(moved > glove.len() / 2, "{moved} of {} glove poses changed the angles", glove.len());
}

/// Median angle (degrees) between the published wrist rotation and the truth's, over the poses
/// with a hand, matched to ground truth as `accuracy` does.
fn rotation_error_deg(poses: &[HandPose], truth: &[GroundTruthMessage]) -> (f64, usize) {
    let t0_pose = poses[0].capture_time_ns as i64;
    let t0_truth = truth[0].exposure_mid_ns as i64;
    let mut errors = Vec::new();
    for p in poses.iter().filter(|p| p.has(status::HAND_PRESENT)) {
        let dt = p.capture_time_ns as i64 - t0_pose;
        let Some(gt) = truth.iter().find(|g| (g.exposure_mid_ns as i64 - t0_truth - dt).abs() < 1_000_000) else {
            continue;
        };
        let rig_from_wrist: DAffine3 = gt.hand.rig_from_wrist.into();
        let [x, y, z, w] = p.wrist_rotation_xyzw.map(f64::from);
        let published = glam::DQuat::from_xyzw(x, y, z, w);
        assert!((published.length() - 1.0).abs() < 1e-4, "a unit quaternion: {published}");
        errors.push(published.angle_between(glam::DQuat::from_mat3(&rig_from_wrist.matrix3)).to_degrees());
    }
    errors.sort_by(f64::total_cmp);
    (errors.get(errors.len() / 2).copied().unwrap_or(f64::NAN), errors.len())
}

/// The glove's gyro carries the wrist's rotation between frames (`tracking.wrist_rotation_gain`,
/// src/tracker/wrist_rotation.rs): the published rotations differ from the model's own, and are
/// no farther from the truth.
#[test]
fn the_hand_back_gyro_filters_the_wrist_rotation() {
    let _serial = one_daemon_at_a_time();
    let rec = recording("plain", Default::default());
    let truth = ground_truth(&rec);
    let run = |name: &str, extra: &str, suffix: &str| {
        let dir = scratch(name);
        let cfg = config(&dir, &rec, "fast", extra);
        let prefix = format!("t{}{suffix}", std::process::id());
        let subscriber = PoseSubscriber::open(&prefix, Hand::Right).unwrap();
        let (poses, report, _) = collect(&subscriber, start_daemon(&cfg, &prefix, &[]), &dir);
        assert_in_order(&poses);
        assert_eq!(poses.len() as u64, report["fusion"]["published"].as_u64().unwrap(), "{report}");
        poses
    };
    let filtered = run("rotation-filtered", "", "w");
    let model_only = run("rotation-model", "[tracking]\nwrist_rotation_gain = 1.0\n", "x");
    let (filtered_deg, n) = rotation_error_deg(&filtered, &truth);
    let (model_deg, m) = rotation_error_deg(&model_only, &truth);
    assert!(n > 100 && m > 100, "{n} and {m} poses with a hand");
    // The same frames, other rotations: the filter is on the published path.
    // Matched by capture time after each run's first pose (the replay maps the recording's
    // times onto this run's clock).
    let since_first = |poses: &[HandPose], p: &HandPose| p.capture_time_ns - poses[0].capture_time_ns;
    let by_time: std::collections::HashMap<u64, &HandPose> =
        model_only.iter().map(|p| (since_first(&model_only, p), p)).collect();
    let differ = filtered
        .iter()
        .filter_map(|a| by_time.get(&since_first(&filtered, a)).map(|b| (a, *b)))
        .filter(|(a, b)| a.has(status::HAND_PRESENT) && b.has(status::HAND_PRESENT))
        .filter(|(a, b)| {
            let q = |p: &HandPose| glam::Quat::from_array(p.wrist_rotation_xyzw);
            q(a).angle_between(q(b)) > 1e-3
        })
        .count();
    assert!(differ * 2 > n, "{differ} of {n} rotations changed by the filter");
    assert!(
        filtered_deg <= model_deg * 1.1,
        "median rotation error {filtered_deg:.2} deg filtered, {model_deg:.2} not"
    );
}

#[test]
fn the_camera_preview_carries_the_tracked_frames_at_its_rate() {
    use avi_ht_client::{PREVIEW_LAYOUT_VERSION, create_node, open_preview_service};
    use avi_ht_core::recording::ImageHeader;

    let _serial = one_daemon_at_a_time();
    let dir = scratch("preview");
    let rec = recording("plain", Default::default());
    let mut config = Config::load(&config(&dir, &rec, "realtime", "[publish]\ncamera_preview_hz = 10.0\n")).unwrap();
    let prefix = format!("t{}pv", std::process::id());
    config.publish.service_prefix = prefix.clone();
    let poses = PoseSubscriber::open(&prefix, Hand::Right).unwrap();
    let node = create_node("preview-test").unwrap();
    let previews: Vec<_> = (0..2)
        .map(|camera| open_preview_service(&node, &prefix, camera).unwrap().subscriber_builder().create().unwrap())
        .collect();
    let stop = Arc::new(AtomicBool::new(false));
    let daemon = std::thread::spawn(move || avi_htd::daemon::run_replay(&config, Default::default(), stop, || {}));
    let (mut received, mut published) = (Vec::new(), Vec::new());
    let deadline = Instant::now() + Duration::from_secs(120);
    loop {
        let finished = daemon.is_finished();
        for (camera, subscriber) in previews.iter().enumerate() {
            while let Some(sample) = subscriber.receive().unwrap() {
                received.push((camera, *sample.user_header(), sample.payload().to_vec()));
            }
        }
        while let Some(p) = poses.try_receive().unwrap() {
            published.push(p);
        }
        if finished || Instant::now() > deadline {
            break;
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    let report = serde_json::to_value(daemon.join().unwrap().unwrap()).unwrap();
    assert_eq!(report["camera_preview_errors"], 0, "{report}");
    let sent = report["camera_previews"].as_u64().unwrap();
    // 3 s of frames at 60 Hz previewed at 10 Hz per camera: about 30 each, never more than the
    // rate allows.
    for camera in 0..2 {
        let n = received.iter().filter(|(c, ..)| *c == camera).count();
        assert!((20..=32).contains(&n), "camera {camera}: {n} previews of {sent} sent: {report}");
    }
    assert_eq!(received.len() as u64, sent, "every preview reached a subscriber that kept up");
    // Each is a frame the tracker used (a pose has its capture time), with the recorded pixels.
    let shift = report["replay"]["shift_ns"].as_i64().unwrap();
    let recording = Recording::open(&rec).unwrap();
    let first_camera = recording_camera_names(&recording).swap_remove(0);
    let mut recorded = std::collections::HashMap::new();
    for m in recording.messages().unwrap() {
        let m = m.unwrap();
        if let Some(name) = m.channel.topic.strip_prefix("/camera/").and_then(|t| t.strip_suffix("/image")) {
            let (header, pixels) = ImageHeader::decode(&m.data).unwrap();
            let camera = if name == first_camera { 0 } else { 1 };
            recorded.insert((camera, header.exposure_mid_ns), pixels.to_vec());
        }
    }
    for (camera, header, pixels) in &received {
        assert_eq!((header.layout_version, header.camera_index as usize), (PREVIEW_LAYOUT_VERSION, *camera));
        assert!(published.iter().any(|p| p.capture_time_ns == header.capture_time_ns), "{header:?}: no pose of it");
        let exposure = (header.capture_time_ns as i64 - shift) as u64;
        let original = recorded.get(&(*camera, exposure)).unwrap_or_else(|| panic!("{header:?}: not a recorded frame"));
        assert_eq!((header.width * header.height) as usize, pixels.len());
        assert!(original == pixels, "{header:?}: other pixels than recorded");
    }
    for pair in received.iter().filter(|(c, ..)| *c == 0).collect::<Vec<_>>().windows(2) {
        let (a, b) = (&pair[0].1, &pair[1].1);
        assert_eq!(b.sequence, a.sequence + 1);
        assert!(b.capture_time_ns - a.capture_time_ns >= 95_000_000, "{a:?} then {b:?}: faster than 10 Hz");
    }
}

/// The recording's camera names, index order (its calibration's).
fn recording_camera_names(recording: &Recording) -> Vec<String> {
    let calibration = avi_htd::sources::replay::recorded_calibration(recording).unwrap().unwrap();
    calibration.camera_rig.cameras.iter().map(|c| c.name.clone()).collect()
}
