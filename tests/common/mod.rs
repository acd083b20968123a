//! Shared by the daemon's integration tests.

use std::path::Path;
use std::process::{Command, Stdio};

/// Simulates the tests' standard session (3 s of pouring, subject 5, right hand; the test
/// subject) into `path` with `avi-ht sim`, plus `extra` arguments (faults).
pub fn simulate_session(path: &Path, extra: &[&str]) {
    let status = Command::new(env!("CARGO_BIN_EXE_avi-ht"))
        .args([
            "sim",
            "--activity",
            "pouring_from_bottle",
            "--subject",
            "5",
            "--duration",
            "3",
            "--hand",
            "right",
            "-o",
        ])
        .arg(path)
        .args(extra)
        .stdout(Stdio::null())
        .status()
        .expect("run avi-ht sim");
    assert!(status.success(), "avi-ht sim failed");
}
