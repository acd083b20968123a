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
