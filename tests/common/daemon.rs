//! Helpers for the tests that run `avi-htd` on simulated recordings (`tests/daemon.rs`,
//! `tests/faults.rs`).
// Each test binary uses some of these.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

pub fn scratch(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("daemon-tests").join(name);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A simulated recording (made once per test binary run and name; tests run in parallel, so
/// the lock keeps one test from rewriting a file another daemon is replaying).
pub fn recording(name: &str, faults: super::SimFaults) -> PathBuf {
    static MADE: std::sync::Mutex<Vec<String>> = std::sync::Mutex::new(Vec::new());
    let mut made = MADE.lock().unwrap_or_else(|e| e.into_inner());
    let path = scratch("recordings").join(format!("{name}.mcap"));
    if made.iter().any(|m| m == name) {
        return path;
    }
    made.push(name.to_string());
    super::simulate_session(&path, &faults);
    path
}

/// A config for `recording`, with `extra` TOML appended (sections after the defaults).
pub fn config(dir: &Path, recording: &Path, pace: &str, extra: &str) -> PathBuf {
    let models = root().join("models");
    let text = format!(
        "hand = \"right\"\n{extra_top}\n[source]\nkind = \"replay\"\nrecording = {rec:?}\npace = \"{pace}\"\n{source_extra}\n\
         [inference]\nfused_model = {f:?}\nvision_model = {v:?}\nimu_model = {i:?}\ndetector_model = {d:?}\n{inference_extra}\n",
        extra_top = section(extra, ""),
        rec = recording,
        source_extra = section(extra, "source"),
        f = models.join("avi_ht_ume.onnx"),
        v = models.join("umetrack_vision.onnx"),
        i = models.join("imu_tracker.onnx"),
        d = models.join("hand_detector.onnx"),
        inference_extra = section(extra, "inference"),
    );
    // A test that names its own detector replaces the default one.
    let text = if section(extra, "inference").contains("detector_model") {
        text.replacen(&format!("detector_model = {:?}\n", models.join("hand_detector.onnx")), "", 1)
    } else {
        text
    };
    let path = dir.join("avi-htd.toml");
    std::fs::write(&path, text).unwrap();
    path
}

/// Lines of `extra` under "# name" up to the next "# " marker ("" = before any marker).
pub fn section(extra: &str, name: &str) -> String {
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

/// Every test holds this: one daemon at a time keeps the 2-core machine from falling behind the
/// recorded rate (the daemon would then, correctly, drop stale frames and break exact counts).
pub fn one_daemon_at_a_time() -> std::sync::MutexGuard<'static, ()> {
    static ONE_DAEMON: std::sync::Mutex<()> = std::sync::Mutex::new(());
    ONE_DAEMON.lock().unwrap_or_else(|e| e.into_inner())
}

pub fn start_daemon(config: &Path, prefix: &str, extra: &[&str]) -> Child {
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

/// Receives every subscriber's poses until `daemon` has exited (and 300 ms after, for the last
/// ones), at most 120 s; then the daemon's run report from its stderr, and that stderr. The
/// daemon must have succeeded.
pub fn collect_poses(
    subscribers: &[avi_ht_client::PoseSubscriber],
    mut daemon: Child,
) -> (Vec<Vec<avi_ht_client::HandPose>>, serde_json::Value, String) {
    use std::time::{Duration, Instant};
    let mut poses = vec![Vec::new(); subscribers.len()];
    let deadline = Instant::now() + Duration::from_secs(120);
    let mut exited_at: Option<Instant> = None;
    loop {
        for (s, out) in subscribers.iter().zip(poses.iter_mut()) {
            while let Some(p) = s.try_receive().unwrap() {
                out.push(p);
            }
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
    let json_start = stderr.find("{\n").unwrap_or_else(|| panic!("no report in:\n{stderr}"));
    let report: serde_json::Value = serde_json::from_str(&stderr[json_start..]).unwrap();
    (poses, report, stderr)
}
