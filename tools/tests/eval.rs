//! `avi-ht eval`: the scoring is exact on ground truth, a short evaluation scores every frame of
//! every mode through the daemon, recordings are reused only when they are the right ones, and
//! bad arguments are errors that name them. Function only; the figures are in BENCHMARKS.md.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use avi_ht_core::camera::CameraRig;
use avi_ht_core::glove::GloveCalibration;
use avi_ht_core::recording::Recording;
use avi_ht_sim::session::{SessionConfig, SimSession};
use avi_ht_tools::eval::truth::SessionTruth;

fn scratch(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    std::fs::remove_dir_all(&dir).ok();
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn eval(args: &[&str], recordings: &Path, out: &Path) -> Output {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    Command::new(env!("CARGO_BIN_EXE_avi-ht"))
        .arg("eval")
        .args(args)
        .arg("--models")
        .arg(root.join("models"))
        .arg("--python-results")
        .arg(root.join("models/eval/results.json"))
        .arg("--recordings")
        .arg(recordings)
        .arg("-o")
        .arg(out)
        .env("RUST_LOG", "error")
        .output()
        .unwrap()
}

#[test]
fn the_ground_truth_pose_scores_zero() {
    let dir = scratch("eval-truth");
    let path = dir.join("s.mcap");
    let sim = SimSession::new(
        SessionConfig::new(3, 5, 0, 1.5),
        &CameraRig::default_rig(),
        &GloveCalibration::default_for(&avi_ht_core::hand::default_left_hand()),
    )
    .unwrap();
    avi_ht_sim::export::write_recording(&sim, &path).unwrap();
    let truth = SessionTruth::load(&Recording::open(&path).unwrap()).unwrap();
    assert_eq!(truth.by_exposure_ns.len(), sim.frame_timings().len());
    for frame in truth.by_exposure_ns.values() {
        let angles = frame.angles.map(|a| a as f32);
        let landmarks = frame.landmarks_in_rig.map(|p| p.as_vec3().to_array());
        let e = truth.errors(frame, &angles, &landmarks, true);
        let worst = e.aligned.iter().chain(e.full.as_ref().unwrap()).fold(0.0f32, |m, v| m.max(*v));
        assert!(worst < 0.01, "frame {}: {worst} mm", frame.frame_index);
        // A wrong pose is not: the wrist 10 mm off moves every full-error landmark by 10 mm.
        let shifted = landmarks.map(|p| [p[0] + 10.0, p[1], p[2]]);
        let e = truth.errors(frame, &angles, &shifted, true);
        assert!(e.full.unwrap().iter().all(|v| (v - 10.0).abs() < 0.01));
        assert!(truth.errors(frame, &angles, &shifted, false).full.is_none());
    }
}

#[test]
fn a_short_evaluation_scores_every_frame_of_every_mode_through_the_daemon() {
    let dir = scratch("eval-run");
    let (recordings, out) = (dir.join("recordings"), dir.join("out"));
    let args = ["--activities", "typing_on_keyboard", "--seconds", "4", "--frames-csv"];
    let run = eval(&args, &recordings, &out);
    let stderr = String::from_utf8_lossy(&run.stderr).to_string();
    assert!(run.status.success(), "{stderr}");
    assert!(stderr.contains("simulating"), "{stderr}");
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    let modes = report["modes"].as_array().unwrap();
    let names: Vec<&str> = modes.iter().map(|m| m["mode"].as_str().unwrap()).collect();
    assert_eq!(names, ["vision", "ekf", "imu", "avi-ht"]);
    for m in modes {
        // 4 s at 60 Hz, the first second left out.
        let frames = m["frames"].as_u64().unwrap();
        assert!((175..=181).contains(&frames), "{m}");
        assert_eq!(m["frames_without_pose"], 0, "every frame got a pose: {m}");
        assert_eq!(m["sequence_gaps"], 0, "{m}");
        assert_eq!(m["all_frames"]["frames"].as_u64(), Some(frames));
        let shard = m["shard_frames"]["frames"].as_u64().unwrap();
        assert!((29..=31).contains(&shard), "every 6th frame: {m}");
        let mkpe_t = m["all_frames"]["MKPE.T"].as_f64().unwrap();
        assert!(mkpe_t > 0.1 && mkpe_t < 25.0, "{m}");
        assert!(m["frames_per_s"].as_f64().unwrap() > 0.0);
    }
    for m in modes {
        // One session: its own figures are the whole run's.
        let sessions = m["per_session"].as_array().unwrap();
        assert_eq!(sessions.len(), 1, "{m}");
        assert_eq!(sessions[0]["session"], "typing_on_keyboard_s05_n00");
        assert_eq!(sessions[0]["frames"], m["all_frames"]["frames"]);
        assert_eq!(sessions[0]["mkpe_t"], m["all_frames"]["MKPE.T"]);
        assert_eq!(sessions[0]["mkpe"], m["all_frames"]["MKPE"]);
    }
    let imu = &modes[2];
    assert!(imu["all_frames"]["MKPE"].is_null(), "no wrist in IMU-only mode: {imu}");
    assert!(imu["per_session"][0]["wrist_lost_share"].is_null(), "{imu}");
    assert!(imu["lost_frames_reported_as_hand"].is_null(), "no wrist, so no lost wrist: {imu}");
    assert!(modes.iter().all(|m| m.get("lost_frames_reported_as_hand").is_some()), "{modes:?}");
    let fused = &modes[3];
    assert!(fused["all_frames"]["MKPE"].as_f64().unwrap() < 60.0, "{fused}");
    assert!(fused["all_frames"]["MKPE.T"].as_f64().unwrap() < 5.0, "{fused}");
    // The per-frame table holds the same frames and errors as the report.
    let csv = std::fs::read_to_string(out.join("frames.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some(avi_ht_tools::eval::frames::HEADER));
    let columns: Vec<&str> = avi_ht_tools::eval::frames::HEADER.split(',').collect();
    let at = |name: &str| columns.iter().position(|c| *c == name).unwrap();
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert!(rows.iter().all(|r| r.len() == columns.len()));
    for m in modes {
        let mine: Vec<&Vec<&str>> = rows.iter().filter(|r| r[at("mode")] == m["mode"].as_str().unwrap()).collect();
        assert_eq!(mine.len() as u64, m["frames"].as_u64().unwrap(), "{m}");
        assert!(mine.iter().all(|r| r[at("session")] == "typing_on_keyboard_s05_n00"));
        let mean = |col: &str| mine.iter().map(|r| r[at(col)].parse::<f64>().unwrap()).sum::<f64>() / mine.len() as f64;
        let mkpe_t = m["all_frames"]["MKPE.T"].as_f64().unwrap();
        assert!((mean("mkpe_t_mm") - mkpe_t).abs() < 0.01, "{m}");
        if let Some(mkpe) = m["all_frames"]["MKPE"].as_f64() {
            assert!((mean("mkpe_mm") - mkpe).abs() < 0.01, "{m}");
        } else {
            assert!(mine.iter().all(|r| r[at("mkpe_mm")].is_empty() && r[at("wrist_error_mm")].is_empty()));
        }
    }
    let md = std::fs::read_to_string(out.join("results.md")).unwrap();
    // Python's tables are of the whole test split: not compared with a 4-s session.
    assert!(!md.contains("## Against `models/evaluate`"), "{md}");
    assert!(md.contains("compared only on the full test split"), "{md}");
    assert!(md.contains("| AVI-HT-UME (ours) |"), "{md}");
    assert!(md.contains("1 simulated session of subject 5 (the test split)"), "{md}");
    assert!(md.contains("## Per session, all frames"), "{md}");
    assert!(md.contains("| typing_on_keyboard_s05_n00 | "), "{md}");

    // Run again: the recording is reused. A damaged one is simulated again.
    let again = eval(&["--activities", "typing_on_keyboard", "--seconds", "4", "--modes", "imu"], &recordings, &out);
    assert!(again.status.success());
    assert!(!String::from_utf8_lossy(&again.stderr).contains("simulating"));
    let file = std::fs::read_dir(&recordings).unwrap().next().unwrap().unwrap().path();
    std::fs::write(&file, b"not a recording").unwrap();
    let damaged = eval(&["--activities", "typing_on_keyboard", "--seconds", "4", "--modes", "imu"], &recordings, &out);
    assert!(damaged.status.success());
    assert!(String::from_utf8_lossy(&damaged.stderr).contains("simulating"));
    // Another length is another recording.
    let longer = eval(&["--activities", "typing_on_keyboard", "--seconds", "4.5", "--modes", "imu"], &recordings, &out);
    assert!(longer.status.success());
    assert!(String::from_utf8_lossy(&longer.stderr).contains("simulating"));
}

#[test]
fn crops_from_the_ground_truth_are_an_evaluation_option_not_a_daemon_setting() {
    let dir = scratch("eval-truth-crops");
    let (recordings, out) = (dir.join("recordings"), dir.join("out"));
    let args = ["--activities", "cutting_with_knife", "--seconds", "3", "--modes", "vision"];
    let tracked = eval(&args, &recordings, &out);
    assert!(tracked.status.success(), "{}", String::from_utf8_lossy(&tracked.stderr));
    let read = || -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap()
    };
    let tracked = read();
    let mut with_truth = args.to_vec();
    with_truth.push("--crops-from-truth");
    let run = eval(&with_truth, &recordings, &out);
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let truth = read();
    assert_eq!(truth["crops_from_truth"], true);
    assert_eq!(tracked["crops_from_truth"], false);
    let md = std::fs::read_to_string(out.join("results.md")).unwrap();
    assert!(md.contains("`--crops-from-truth`"), "{md}");
    // From the truth, the first frames need no search: the wrist is close from the start.
    let p90 = |r: &serde_json::Value| r["modes"][0]["wrist_error"]["p90_mm"].as_f64().unwrap();
    assert!(p90(&truth) < 40.0, "{truth}");
    assert!(p90(&truth) < p90(&tracked), "truth {} vs tracked {}", p90(&truth), p90(&tracked));
    // It is not a daemon setting: the daemon refuses it in a config.
    let config = dir.join("live.toml");
    std::fs::write(&config, "hand = \"right\"\n[source]\ncrops_from_ground_truth = true\n").unwrap();
    let refused = Command::new(Path::new(env!("CARGO_BIN_EXE_avi-ht")).with_file_name("avi-htd"))
        .arg("--config")
        .arg(&config)
        .arg("--check")
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&refused.stderr);
    assert!(!refused.status.success());
    assert!(stderr.contains("crops_from_ground_truth") && stderr.contains("unknown field"), "{stderr}");
}

#[test]
fn bad_arguments_are_errors_that_name_them() {
    let dir = scratch("eval-bad");
    let (recordings, out) = (dir.join("recordings"), dir.join("out"));
    for (args, named) in [
        (vec!["--modes", "fast", "--seconds", "3"], "\"fast\""),
        (vec!["--activities", "juggling", "--seconds", "3"], "juggling"),
        (vec!["--seconds", "1"], "--seconds"),
    ] {
        let run = eval(&args, &recordings, &out);
        let stderr = String::from_utf8_lossy(&run.stderr);
        assert!(!run.status.success(), "{args:?}");
        assert!(stderr.contains(named), "{args:?}: {stderr}");
    }
    // A results file that is not models/evaluate's is named, and the run goes on without it.
    let not_results = dir.join("results.json");
    std::fs::write(&not_results, "{\"table\": 1}").unwrap();
    let run = Command::new(env!("CARGO_BIN_EXE_avi-ht"))
        .args(["eval", "--activities", "typing_on_keyboard", "--seconds", "3", "--modes", "imu", "--models"])
        .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join("models"))
        .arg("--python-results")
        .arg(&not_results)
        .arg("--recordings")
        .arg(&recordings)
        .arg("-o")
        .arg(&out)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{stderr}");
    assert!(stderr.contains("has no models/evaluate tables") && stderr.contains("results.json"), "{stderr}");
    let missing = Command::new(env!("CARGO_BIN_EXE_avi-ht"))
        .args(["eval", "--seconds", "3", "--modes", "imu", "--models", "/nonexistent/models", "--recordings"])
        .arg(&recordings)
        .output()
        .unwrap();
    assert!(!missing.status.success());
    assert!(String::from_utf8_lossy(&missing.stderr).contains("/nonexistent/models"));
    // A per-frame table that cannot be written fails the run, naming it, after the report is saved.
    std::fs::remove_dir_all(&out).ok();
    std::fs::create_dir_all(out.join("frames.csv")).unwrap();
    let run = eval(
        &["--activities", "typing_on_keyboard", "--seconds", "3", "--modes", "imu", "--frames-csv"],
        &recordings,
        &out,
    );
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(!run.status.success(), "{stderr}");
    assert!(stderr.contains("--frames-csv") && stderr.contains("frames.csv"), "{stderr}");
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    assert_eq!(report["modes"][0]["mode"], "imu", "{report}");
    assert!(std::fs::read_to_string(out.join("results.md")).unwrap().contains("IMU"));
}

#[test]
fn a_hand_sent_away_is_scored_apart_with_its_returns() {
    let dir = scratch("eval-hand-away");
    let (recordings, out) = (dir.join("recordings"), dir.join("out"));
    let args = ["--activities", "pouring_from_bottle", "--seconds", "7", "--modes", "vision", "--hand-away", "2.5-5"];
    let run = eval(&args, &recordings, &out);
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    assert_eq!(report["hand_away_s"][0][0], 2.5);
    let away = &report["modes"][0]["hand_away"];
    // About 1.3 s of the 2.5 s with the hand wholly out of view (it takes 0.6 s to go and 0.6 s
    // to come back), at 60 Hz.
    let no_view = away["no_view_frames"].as_u64().unwrap();
    assert!((60..=110).contains(&no_view), "{away}");
    assert_eq!(away["returns"], 1, "{away}");
    let share = away["no_view_reported_as_hand"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&share), "{away}");
    let md = std::fs::read_to_string(out.join("results.md")).unwrap();
    assert!(md.contains("The hand out of every view") && md.contains("2.5-5"), "{md}");
    // Its recording is kept apart from the plain session's, which has no such figures.
    let plain = eval(&args[..6], &recordings, &out);
    assert!(plain.status.success(), "{}", String::from_utf8_lossy(&plain.stderr));
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    assert!(report["modes"][0]["hand_away"].is_null(), "{report}");
    let files = std::fs::read_dir(&recordings).unwrap().count();
    assert_eq!(files, 2, "one recording with the hand away, one without");
}

#[test]
fn two_hands_are_scored_each_against_its_own_truth_beside_the_same_hands_alone() {
    let dir = scratch("eval-two-hands");
    let (recordings, out) = (dir.join("recordings"), dir.join("out"));
    let args = ["--two-hands", "--activities", "bimanual_dealing_cards", "--seconds", "3"];
    let run = eval(&args, &recordings, &out);
    let stderr = String::from_utf8_lossy(&run.stderr).to_string();
    assert!(run.status.success(), "{stderr}");
    // The two-hand recording and each hand's own.
    let mut files: Vec<String> =
        std::fs::read_dir(&recordings).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into()).collect();
    files.sort();
    assert_eq!(
        files,
        [
            "bimanual_dealing_cards_s05_n00_both.mcap",
            "bimanual_dealing_cards_s05_n00_left.mcap",
            "bimanual_dealing_cards_s05_n00_right.mcap"
        ]
    );
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("two_hands.json")).unwrap()).unwrap();
    let hands = report["hands"].as_array().unwrap();
    assert_eq!(hands.iter().map(|h| h["hand"].as_str().unwrap()).collect::<Vec<_>>(), ["left", "right"]);
    for h in hands {
        for kind in ["two_hands", "alone"] {
            // 3 s at 60 Hz, the first second left out.
            let frames = h[kind]["frames"].as_u64().unwrap();
            assert!((115..=121).contains(&frames), "{kind}: {h}");
            let mkpe_t = h[kind]["mkpe_t"].as_f64().unwrap();
            assert!(mkpe_t > 0.1 && mkpe_t < 25.0, "{kind}: {h}");
        }
    }
    assert_eq!(report["sequence_gaps"], 0, "{report}");
    assert!(report["swap_checked"].as_u64().unwrap() > 0, "{report}");
    let frames: u64 = hands.iter().map(|h| h["two_hands"]["frames"].as_u64().unwrap()).sum();
    assert_eq!(report["two_hands"]["frames"].as_u64(), Some(frames));
    let md = std::fs::read_to_string(out.join("two_hands.md")).unwrap();
    assert!(md.contains("| bimanual_dealing_cards_s05_n00 | left |"), "{md}");
    assert!(md.contains("MKPE with both hands / alone:"), "{md}");

    // A one-hand activity is not a two-hand session.
    let wrong = eval(&["--two-hands", "--activities", "typing_on_keyboard", "--seconds", "3"], &recordings, &out);
    assert!(!wrong.status.success());
    let stderr = String::from_utf8_lossy(&wrong.stderr);
    assert!(stderr.contains("`typing_on_keyboard` is not one of bimanual_opening_jar"), "{stderr}");
}
