//! The daemon end to end: `avi-htd` replays a simulated recording through the real parsers,
//! rings, features, crops, ONNX Runtime and iceoryx2; subscribers run in this (another)
//! process. Also every degraded path: glove unplugged and back, a camera missing, both cameras
//! dark, a missing or wrong model, a bad config, a subscriber that crashes.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use glam::{DAffine3, DVec3};

use avi_ht::recording::{GroundTruthMessage, Recording, topics};
use avi_ht_client::{FusionMode, Hand, HandPose, PoseSubscriber, status};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn scratch(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("daemon-tests").join(name);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A simulated recording (made once per test binary run and name).
fn recording(name: &str, extra: &[&str]) -> PathBuf {
    let path = scratch("recordings").join(format!("{name}.mcap"));
    let status = Command::new(env!("CARGO_BIN_EXE_avi-ht"))
        .args(["sim", "--activity", "pouring_from_bottle", "--subject", "5", "--duration", "3", "--hand", "right", "-o"])
        .arg(&path)
        .args(extra)
        .stdout(Stdio::null())
        .status()
        .unwrap();
    assert!(status.success());
    path
}

/// A config for `recording`, with `extra` TOML appended (sections after the defaults).
fn config(dir: &Path, recording: &Path, pace: &str, extra: &str) -> PathBuf {
    let models = root().join("models");
    let text = format!(
        "hand = \"right\"\n{extra_top}\n[source]\nkind = \"replay\"\nrecording = {rec:?}\npace = \"{pace}\"\n{source_extra}\n\
         [inference]\nfused_model = {f:?}\nvision_model = {v:?}\nimu_model = {i:?}\n{inference_extra}\n",
        extra_top = section(extra, ""),
        rec = recording,
        source_extra = section(extra, "source"),
        f = models.join("avi_ht_ume.onnx"),
        v = models.join("umetrack_vision.onnx"),
        i = models.join("imu_tracker.onnx"),
        inference_extra = section(extra, "inference"),
    );
    let path = dir.join("avi-htd.toml");
    std::fs::write(&path, text).unwrap();
    path
}

/// Lines of `extra` under "# name" up to the next "# " marker ("" = before any marker).
fn section(extra: &str, name: &str) -> String {
    let mut current = "";
    let mut out = String::new();
    for line in extra.lines() {
        if let Some(n) = line.strip_prefix("# ") {
            current = n.trim();
            continue;
        }
        if current == name {
            out.push_str(line);
            out.push('\n');
        }
    }
    out
}

fn start_daemon(config: &Path, prefix: &str, extra: &[&str]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_avi-htd"))
        .arg("--config")
        .arg(config)
        .args(["--service-prefix", prefix])
        .args(extra)
        .env("RUST_LOG", "warn")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// Receives until the daemon exits (and a little after); returns the poses and the daemon's report.
fn collect(subscriber: &PoseSubscriber, mut daemon: Child, dir: &Path) -> (Vec<HandPose>, serde_json::Value, String) {
    let mut poses = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(120);
    let mut exited_at: Option<Instant> = None;
    loop {
        while let Some(p) = subscriber.try_receive().unwrap() {
            poses.push(p);
        }
        if exited_at.is_none() && daemon.try_wait().unwrap().is_some() {
            exited_at = Some(Instant::now());
        }
        if exited_at.is_some_and(|t| t.elapsed() > Duration::from_millis(300)) || Instant::now() > deadline {
            break;
        }
        std::thread::sleep(Duration::from_micros(500));
    }
    let out = daemon.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(out.status.success(), "avi-htd failed:\n{stderr}");
    let _ = dir;
    let json_start = stderr.find("{\n").unwrap_or_else(|| panic!("no report in:\n{stderr}"));
    let report: serde_json::Value = serde_json::from_str(&stderr[json_start..]).unwrap();
    (poses, report, stderr)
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

/// Median wrist position error (mm) and median mean-landmark error (mm) of the poses that
/// claim a valid wrist, matched to ground truth by relative capture time.
fn accuracy(poses: &[HandPose], truth: &[GroundTruthMessage]) -> (f64, f64, usize) {
    let t0_pose = poses[0].capture_time_ns as i64;
    let t0_truth = truth[0].exposure_mid_ns as i64;
    let (mut wrist, mut landmarks) = (Vec::new(), Vec::new());
    for p in poses.iter().filter(|p| p.has(status::WRIST_VALID)) {
        let dt = p.capture_time_ns as i64 - t0_pose;
        let Some(gt) = truth.iter().find(|g| (g.exposure_mid_ns as i64 - t0_truth - dt).abs() < 1_000_000) else {
            continue;
        };
        let rig_from_wrist: DAffine3 = gt.rig_from_wrist.into();
        let w = DVec3::from_array(p.wrist_position_mm.map(|v| v as f64));
        wrist.push((w - rig_from_wrist.translation).length());
        let rig_from_world = DAffine3::from(gt.world_from_rig).inverse();
        let err: f64 = (0..21)
            .map(|l| {
                let truth = rig_from_world.transform_point3(DVec3::from_array(gt.landmarks_world_mm[l]));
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
    let dir = scratch("realtime");
    let rec = recording("plain", &[]);
    let cfg = config(&dir, &rec, "realtime", "");
    let prefix = format!("t{}a", std::process::id());
    let subscriber = PoseSubscriber::open(&prefix, Hand::Right).unwrap();
    let daemon = start_daemon(&cfg, &prefix, &[]);
    let (poses, report, log) = collect(&subscriber, daemon, &dir);
    let frames = report["fusion"]["frames"].as_u64().unwrap();
    let published = report["fusion"]["published"].as_u64().unwrap();
    let recorded_frames = report["camera_frames"][0].as_u64().unwrap();
    assert!(recorded_frames >= 170, "{report}");
    assert_eq!(report["fusion"]["stale_frames_dropped"], 0, "{report}");
    assert_eq!(frames, recorded_frames, "every stereo pair tracked once: {report}");
    assert_eq!(published, frames, "a pose for every frame: {report}\n{log}");
    assert_eq!(poses.len() as u64, published, "the subscriber got every pose");
    assert_in_order(&poses);
    assert_eq!(poses[0].sequence, 0);
    let truth = ground_truth(&rec);
    let (wrist, landmarks, n) = accuracy(&poses, &truth);
    eprintln!("real-time replay: {n} tracked poses, median wrist error {wrist:.1} mm, median landmark error {landmarks:.1} mm");
    assert!(n as u64 > frames * 8 / 10, "tracked {n} of {frames}");
    assert!(wrist < 12.0 && landmarks < 15.0, "wrist {wrist:.1} mm, landmarks {landmarks:.1} mm");
    for p in &poses {
        assert_eq!(p.layout_version, avi_ht_client::LAYOUT_VERSION);
        assert_eq!(p.hand_side, 1);
        assert!(p.publish_time_ns >= p.receive_time_ns && p.receive_time_ns >= p.capture_time_ns);
    }
    let fused: Vec<_> = poses.iter().filter(|p| p.mode() == Some(FusionMode::AviHt)).collect();
    assert!(fused.len() > poses.len() * 9 / 10, "AVI-HT mode ran");
    assert!(fused.iter().any(|p| p.imu_importance.iter().sum::<f32>() > 0.0), "IMU importance published");
}
