//! The C engine sample (`client/examples/c/render_loop.c`) against the live daemon: compiled
//! against `libavi_ht.so` (built for this test: the C library is a dev-dependency) and run as a
//! 90 Hz render loop beside `avi-htd` replaying a simulated session in real time. It must read
//! poses of the hand with every OpenXR joint located, and exit cleanly.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use common::daemon::{config, one_daemon_at_a_time, recording, scratch, start_daemon};

/// `libavi_ht.so` as cargo built it for this test binary (deps/, beside it).
fn library_dir() -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    let deps = exe.parent().unwrap().to_path_buf();
    assert!(deps.join("libavi_ht.so").exists(), "libavi_ht.so is not in {}", deps.display());
    deps
}

fn compile_sample(exe: &Path) {
    let root = common::daemon::root();
    let lib = library_dir();
    let out = Command::new("cc")
        .args(["-std=c11", "-Wall", "-Wextra", "-Werror", "-I"])
        .arg(root.join("client/include"))
        .arg(root.join("client/examples/c/render_loop.c"))
        .arg("-L")
        .arg(&lib)
        .args(["-lavi_ht", "-lm"])
        .arg(format!("-Wl,-rpath,{}", lib.display()))
        .arg("-o")
        .arg(exe)
        .output()
        .expect("run the C compiler `cc`");
    assert!(out.status.success(), "the sample does not compile:\n{}", String::from_utf8_lossy(&out.stderr));
}

/// Runs the sample (`hand`: left, right or both) for 4 s at 90 Hz beside the daemon on `cfg`;
/// its output, once it exited cleanly.
fn run_sample_beside_daemon(exe: &Path, cfg: &Path, hand: &str, prefix: &str) -> String {
    let mut daemon = start_daemon(cfg, prefix, &[]);
    let sample = Command::new(exe)
        .args([hand, "--seconds", "4", "--hz", "90", "--prefix", prefix])
        // The rpath's library, not an older copy on cargo's LD_LIBRARY_PATH.
        .env_remove("LD_LIBRARY_PATH")
        .output()
        .unwrap();
    daemon.kill().ok();
    daemon.wait().ok();
    let text = String::from_utf8_lossy(&sample.stdout).to_string();
    assert!(sample.status.success(), "{}\n{text}", String::from_utf8_lossy(&sample.stderr));
    text
}

/// The number just before `label` in the sample's summary line.
fn count_before(line: &str, label: &str) -> f64 {
    let end = line.find(label).unwrap_or_else(|| panic!("no {label:?} in {line}"));
    line[..end].rsplit(' ').next().unwrap().parse().unwrap_or_else(|_| panic!("no number before {label:?} in {line}"))
}

#[test]
fn the_c_engine_sample_renders_the_live_daemons_hand() {
    let _serial = one_daemon_at_a_time();
    let dir = scratch("c-sample");
    let exe = dir.join("render_loop");
    compile_sample(&exe);
    let rec = recording("plain", Default::default());
    let cfg = config(&dir, &rec, "realtime", "# source\nloops = 100");
    let text = run_sample_beside_daemon(&exe, &cfg, "right", &format!("csample{}", std::process::id()));
    // Once a second: the index tip in metres in front of the headset, every flag set.
    let tracked: Vec<&str> =
        text.lines().filter(|l| l.contains("active, index tip") && l.contains("flags 0xf")).collect();
    assert!(tracked.len() >= 2, "{text}");
    let summary = text.lines().find(|l| l.starts_with("summary:")).unwrap_or_else(|| panic!("{text}"));
    let (frames, new_poses, active) =
        (count_before(summary, " frames"), count_before(summary, " new poses"), count_before(summary, " active"));
    // 4 s at 90 Hz; the daemon starts within the first second and then publishes at 60 Hz.
    assert!(frames >= 300.0, "{summary}");
    assert!(new_poses >= 120.0 && active >= 0.9 * new_poses, "{summary}");
}

#[test]
fn the_c_engine_sample_renders_both_hands_of_a_two_hand_daemon() {
    let _serial = one_daemon_at_a_time();
    let dir = scratch("c-sample-both");
    let exe = dir.join("render_loop");
    compile_sample(&exe);
    let rec = dir.join("two-hands.mcap");
    common::simulate_two_hand_session(&rec, "bimanual_dealing_cards", avi_ht_sim::bimanual::HandsPresent::Both);
    let cfg = config(&dir, &rec, "realtime", "# source\nloops = 100");
    let text = std::fs::read_to_string(&cfg).unwrap().replacen("hand = \"right\"", "hand = \"both\"", 1);
    std::fs::write(&cfg, text).unwrap();
    let text = run_sample_beside_daemon(&exe, &cfg, "both", &format!("csboth{}", std::process::id()));
    // Once a second, each hand: its index tip with every flag set while it is tracked.
    for hand in ["left", "right"] {
        let lines: Vec<&str> = text.lines().filter(|l| l.starts_with(&format!("{hand} frame "))).collect();
        assert!(lines.len() >= 2, "{hand}: {text}");
    }
    let summary = text.lines().find(|l| l.starts_with("summary:")).unwrap_or_else(|| panic!("{text}"));
    let (frames, new_poses) = (count_before(summary, " frames"), count_before(summary, " new poses"));
    // Both hands at 60 Hz each, read at 90 Hz: about twice the one-hand sample's new poses.
    assert!(frames >= 300.0 && new_poses >= 240.0, "{summary}");
}
