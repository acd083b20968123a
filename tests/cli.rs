//! The `avi-ht` command line: the main flow works end to end, bad input is named.

use std::process::Command;

fn avi_ht(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_avi-ht")).args(args).output().unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn simulate_inspect_and_render_a_short_session() {
    let dir = std::env::temp_dir().join(format!("avi-ht-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mcap = dir.join("s.mcap");
    let m = mcap.to_str().unwrap();
    let (ok, out, err) = avi_ht(&["sim", "--activity", "opening_jar", "--duration", "1.5", "--hand", "left", "-o", m]);
    assert!(ok, "{err}");
    assert!(out.contains("opening_jar"), "{out}");
    let (ok, out, err) = avi_ht(&["inspect", m, "--json"]);
    assert!(ok, "{err}");
    let report: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(report["metadata"]["hand_side"], "left");
    assert_eq!(report["ground_truth_frames"], 89);
    let pictures = dir.join("pictures");
    let (ok, out, err) = avi_ht(&["render", m, "--frame", "10", "--frame", "80", "-o", pictures.to_str().unwrap()]);
    assert!(ok, "{err}");
    for f in ["frame_00010.png", "frame_00080.png", "crops.png"] {
        let bytes = std::fs::read(pictures.join(f)).unwrap();
        assert_eq!(&bytes[1..4], b"PNG", "{f}");
    }
    assert!(out.contains("crops.png"));
}

#[test]
fn a_users_own_hand_model_drives_the_simulation() {
    let dir = std::env::temp_dir().join(format!("avi-ht-cli-hand-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // A larger hand in the file format: the recording's calibration carries it unchanged.
    let mut model: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/calib/hand_model_default_left.json")).unwrap(),
    )
    .unwrap();
    model["hand_scale"] = serde_json::json!(1.2);
    let hand = dir.join("hand.json");
    std::fs::write(&hand, model.to_string()).unwrap();
    let mcap = dir.join("s.mcap");
    let (ok, out, err) =
        avi_ht(&["sim", "--duration", "0.5", "--hand-model", hand.to_str().unwrap(), "-o", mcap.to_str().unwrap()]);
    assert!(ok, "{err}");
    assert!(out.contains("hand scale 1.200"), "{out}");
}

#[test]
fn bad_arguments_are_named() {
    let (ok, _, err) = avi_ht(&["sim", "--activity", "juggling"]);
    assert!(!ok && err.contains("unknown activity `juggling`") && err.contains("cutting_with_knife"), "{err}");
    let (ok, _, err) = avi_ht(&["sim", "--drop-sensor", "3@x-2"]);
    assert!(!ok && err.contains("--drop-sensor `3@x-2`"), "{err}");
    let (ok, _, err) = avi_ht(&["sim", "--drop-sensor", "14@1-2", "--duration", "1"]);
    assert!(!ok && err.contains("sensor 14"), "{err}");
    let (ok, _, err) = avi_ht(&["sim", "--report-loss", "2"]);
    assert!(!ok && err.contains("--report-loss"), "{err}");
    let (ok, _, err) = avi_ht(&["inspect", "/nonexistent/x.mcap"]);
    assert!(!ok && err.contains("/nonexistent/x.mcap"), "{err}");
    let (ok, _, err) = avi_ht(&["sim", "--hand-model", "/nonexistent/hand.json"]);
    assert!(!ok && err.contains("loading hand model /nonexistent/hand.json"), "{err}");
    let (ok, out, _) = avi_ht(&["sim", "--list"]);
    assert!(ok && out.lines().count() >= 17);
}
