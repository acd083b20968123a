//! The `avi-ht` command line: the main flow works end to end, bad input is named.

use avi_ht_core::json::JsonFile;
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
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().to_path_buf();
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
    // Both spellings of several frames: `--frame 10 --frame 80` and `--frame 10 80` (the README's).
    let (ok, out, err) = avi_ht(&["render", m, "--frame", "10", "--frame", "80", "-o", pictures.to_str().unwrap()]);
    assert!(ok, "{err}");
    let (ok, _, err) = avi_ht(&["render", m, "--frame", "20", "70", "-o", pictures.to_str().unwrap()]);
    assert!(ok, "{err}");
    for f in ["frame_00010.png", "frame_00080.png", "frame_00020.png", "frame_00070.png", "crops.png"] {
        let bytes = std::fs::read(pictures.join(f)).unwrap();
        assert_eq!(&bytes[1..4], b"PNG", "{f}");
    }
    assert!(out.contains("crops.png"));
    // A frame the recording does not have is an error, not a black picture.
    let (ok, _, err) = avi_ht(&["render", m, "--frame", "9999", "-o", pictures.to_str().unwrap()]);
    assert!(!ok && err.contains("frame 9999 is not in the recording") && err.contains("0 to 88"), "{err}");
    // A recording cut off by a crash: drawn up to the cut, with a warning that says so.
    let whole = std::fs::read(&mcap).unwrap();
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &whole[..whole.len() / 2]).unwrap();
    let (ok, _, err) = avi_ht(&["render", cut.to_str().unwrap(), "--frame", "3", "-o", pictures.to_str().unwrap()]);
    assert!(ok && err.contains("warning:") && err.contains("the messages end after frame"), "{err}");
}

#[test]
fn a_users_own_hand_model_drives_the_simulation() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().to_path_buf();
    // A larger hand in the file format: the recording's calibration carries it unchanged.
    let mut model: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../calib/hand_model_default_left.json"))
            .unwrap(),
    )
    .unwrap();
    model["hand_scale"] = serde_json::json!(1.2);
    let hand = dir.join("hand.json");
    std::fs::write(&hand, model.to_string()).unwrap();
    // Into a folder that does not exist yet (made, as on a fresh checkout's `out/demo/`).
    let mcap = dir.join("new").join("s.mcap");
    let (ok, out, err) =
        avi_ht(&["sim", "--duration", "0.5", "--hand-model", hand.to_str().unwrap(), "-o", mcap.to_str().unwrap()]);
    assert!(ok, "{err}");
    assert!(out.contains("hand scale 1.200"), "{out}");
    assert!(mcap.is_file());
}

#[test]
fn bad_arguments_are_named() {
    let (ok, _, err) = avi_ht(&["sim", "--activity", "juggling"]);
    assert!(!ok && err.contains("unknown activity `juggling`") && err.contains("cutting_with_knife"), "{err}");
    let (ok, _, err) = avi_ht(&["sim", "--drop-sensor", "3@x-2"]);
    assert!(!ok && err.contains("--drop-sensor `3@x-2`"), "{err}");
    let (ok, _, err) = avi_ht(&["sim", "--drop-sensor", "14@1-2", "--duration", "1"]);
    assert!(!ok && err.contains("sensor 14"), "{err}");
    let (ok, _, err) = avi_ht(&["sim", "--head-tracking-lost", "3-1"]);
    assert!(!ok && err.contains("--head-tracking-lost `3-1`: start must be before end"), "{err}");
    let (ok, _, err) = avi_ht(&["sim", "--head-tracking-lost", "soon"]);
    assert!(!ok && err.contains("--head-tracking-lost `soon`"), "{err}");
    let (ok, _, err) = avi_ht(&["sim", "--report-loss", "2"]);
    assert!(!ok && err.contains("--report-loss"), "{err}");
    let (ok, _, err) = avi_ht(&["inspect", "/nonexistent/x.mcap"]);
    assert!(!ok && err.contains("/nonexistent/x.mcap"), "{err}");
    let (ok, _, err) = avi_ht(&["sim", "--hand-model", "/nonexistent/hand.json"]);
    assert!(!ok && err.contains("loading hand model /nonexistent/hand.json"), "{err}");
    let (ok, out, _) = avi_ht(&["sim", "--list"]);
    assert!(ok && out.lines().count() >= 17);
    // A fault scripted after the session's end would change nothing: refused, with what to do.
    let (ok, _, err) = avi_ht(&["sim", "--drop-sensor", "5@10-12"]);
    assert!(
        !ok && err.contains("sensor dropout over 10..12 s is not inside the 10 s session")
            && err.contains("--duration"),
        "{err}"
    );
    let (ok, _, err) = avi_ht(&["sim", "--duration", "3", "--hand-away", "4-8"]);
    assert!(!ok && err.contains("hand away over 4..8 s is not inside the 3 s session"), "{err}");
    // Held-out subjects the run does not have.
    let (ok, _, err) = avi_ht(&["dataset", "--subjects", "2", "--val-subjects", "4", "-o", "/nonexistent/x"]);
    assert!(!ok && err.contains("--val-subjects 4: the run has subjects 0 to 1"), "{err}");
}

#[test]
fn noise_scaled_test_split_and_ekf_over_it() {
    use avi_ht_tools::npz::{NpzReader, NpzWriter};
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().to_path_buf();
    let d = |name: &str| dir.join(name).to_str().unwrap().to_string();
    let common = ["--subjects", "2", "--val-subjects", "0", "--test-subjects", "1", "--seconds", "2.5"];
    let generate = |out: &str, noise: &str, bias: &str| {
        let mut args =
            vec!["dataset", "-o", out, "--splits", "test", "--imu-noise-scale", noise, "--imu-bias-scale", bias];
        args.extend(common);
        args.extend(["--activities", "opening_jar"]);
        avi_ht(&args)
    };
    let (ok, _, err) = generate(&d("quiet"), "0", "0");
    assert!(ok, "{err}");
    let (ok, _, err) = generate(&d("noisy"), "1", "1");
    assert!(ok, "{err}");
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("quiet/manifest.json")).unwrap()).unwrap();
    let shards = manifest["shards"].as_array().unwrap();
    assert_eq!(shards.len(), 1, "only the test subject");
    assert_eq!(shards[0]["split"], "test");
    assert_eq!(manifest["imu_noise_scale"], 0.0);
    assert_eq!(manifest["imu_bias_scale"], 0.0);
    let file = shards[0]["file"].as_str().unwrap().to_string();
    let mut quiet = NpzReader::open(&dir.join("quiet").join(&file)).unwrap();
    let mut noisy = NpzReader::open(&dir.join("noisy").join(&file)).unwrap();
    // Same session: identical images and labels, different IMU noise.
    assert_eq!(quiet.read("crops").unwrap(), noisy.read("crops").unwrap());
    assert_eq!(quiet.read("joint_angles").unwrap(), noisy.read("joint_angles").unwrap());
    let (wq, wn) = (quiet.read("imu_window").unwrap(), noisy.read("imu_window").unwrap());
    assert_ne!(wq.data, wn.data);
    // Only the bias scaled: the IMU stream differs from both (the bias is a separate knob).
    let (ok, _, err) = generate(&d("biased"), "0", "3");
    assert!(ok, "{err}");
    let mut biased = NpzReader::open(&dir.join("biased").join(&file)).unwrap();
    assert_eq!(quiet.read("crops").unwrap(), biased.read("crops").unwrap());
    assert_ne!(wq.data, biased.read("imu_window").unwrap().data);
    let (ok, _, err) = avi_ht(&["dataset", "-o", &d("bad"), "--imu-bias-scale", "200"]);
    assert!(!ok && err.contains("--imu-bias-scale"), "{err}");
    let (ok, _, err) = avi_ht(&["dataset", "-o", &d("bad"), "--finger-lift", "3"]);
    assert!(!ok && err.contains("--finger-lift"), "{err}");
    let (ok, _, err) = avi_ht(&["dataset", "-o", &d("bad"), "--distal-flex", "1.5"]);
    assert!(!ok && err.contains("--distal-flex"), "{err}");

    // The EKF over vision "predictions" (here the truth plus an offset) writes one output per shard.
    let truth = quiet.read("joint_angles").unwrap();
    let n = truth.shape[0];
    std::fs::create_dir_all(dir.join("pred")).unwrap();
    let mut w = NpzWriter::create(&dir.join("pred").join(&file)).unwrap();
    let offset: Vec<f32> =
        truth.data.iter().enumerate().map(|(i, &a)| (a + if i % 22 < 20 { 0.2 } else { 0.0 }) as f32).collect();
    w.add("joint_angles", &[n, 22], &offset).unwrap();
    w.add("rig_from_wrist", &[n, 4, 4], &vec![0f32; n * 16]).unwrap();
    w.finish().unwrap();
    let run = |extra: &[&str]| {
        let mut args = vec![
            "ekf".to_string(),
            "--data".into(),
            d("quiet"),
            "--predictions".into(),
            d("pred"),
            "-o".into(),
            d("ekf"),
        ];
        args.extend(extra.iter().map(|s| s.to_string()));
        avi_ht(&args.iter().map(String::as_str).collect::<Vec<_>>())
    };
    let (ok, out, err) = run(&["--vision-var", "0.04"]);
    assert!(ok, "{err}");
    assert!(out.contains(&format!("fused {n} frames")), "{out}");
    let fused = NpzReader::open(&dir.join("ekf").join(&file)).unwrap().read("joint_angles").unwrap();
    let err_of = |a: &[f64]| {
        (0..n).map(|k| (0..20).map(|j| (a[k * 22 + j] - truth.data[k * 22 + j]).abs()).sum::<f64>()).sum::<f64>()
    };
    let offset64: Vec<f64> = offset.iter().map(|&v| v as f64).collect();
    assert!(err_of(&fused.data) < 0.8 * err_of(&offset64), "gravity should pull a 0.2-rad offset back");

    let (ok, _, err) = run(&["--vision-var", "0.1,0.2"]);
    assert!(!ok && err.contains("--vision-var takes 1 or 20 values, got 2"), "{err}");
    let (ok, _, err) = run(&["--process-var=-1"]);
    assert!(!ok && err.contains("--process-var must be a positive number"), "{err}");
    std::fs::remove_file(dir.join("pred").join(&file)).unwrap();
    let (ok, _, err) = run(&[]);
    assert!(!ok && err.contains(&file), "a missing prediction file is named: {err}");
    let (ok, _, err) = avi_ht(&["dataset", "-o", &d("bad"), "--imu-noise-scale=-1"]);
    assert!(!ok && err.contains("--imu-noise-scale"), "{err}");
    let (ok, _, err) = avi_ht(&["dataset", "-o", &d("bad"), "--splits", "tset"]);
    assert!(!ok && err.contains("unknown split 'tset'"), "{err}");
}

#[test]
fn gyro_bias_writes_a_glove_calibration_from_a_still_recording() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().to_path_buf();
    let still = dir.join("still.mcap");
    let (ok, _, err) = avi_ht(&["sim", "--still", "--duration", "3", "-o", still.to_str().unwrap()]);
    assert!(ok, "{err}");
    let out_path = dir.join("glove.json");
    let (ok, out, err) = avi_ht(&["gyro-bias", still.to_str().unwrap(), "-o", out_path.to_str().unwrap()]);
    assert!(ok, "{err}");
    assert!(out.contains("hand_back") && out.contains("wrote"), "{out}");
    let glove = avi_ht_core::glove::GloveCalibration::load(&out_path).unwrap();
    assert!(glove.gyro_bias_radps.iter().all(|b| b.iter().any(|v| *v != 0.0)), "{:?}", glove.gyro_bias_radps);
    // The sites come from the recording's calibration, unchanged.
    assert_eq!(glove.sites.len(), avi_ht_core::glove::NUM_SENSORS);
    // A file that is not a recording is named.
    let (ok, _, err) = avi_ht(&["gyro-bias", out_path.to_str().unwrap(), "-o", dir.join("x.json").to_str().unwrap()]);
    assert!(!ok && err.contains("glove.json"), "{err}");
}

#[test]
fn two_hands_simulate_with_per_hand_faults_and_bad_hand_choices_are_named() {
    let tmp = tempfile::tempdir().unwrap();
    let m = tmp.path().join("two.mcap");
    let m = m.to_str().unwrap();
    // A one-handed activity has one hand.
    let (ok, _, err) = avi_ht(&["sim", "--hand", "both", "--activity", "cutting_with_knife", "-o", m]);
    assert!(!ok && err.contains("one-handed") && err.contains("bimanual_cutting_food"), "{err}");
    // A hand prefix means nothing with one glove; an unknown prefix is named.
    let (ok, _, err) = avi_ht(&["sim", "--drop-sensor", "left:5@0.2-0.5", "--duration", "1", "-o", m]);
    assert!(!ok && err.contains("left:5@0.2-0.5") && err.contains("bimanual"), "{err}");
    let (ok, _, err) =
        avi_ht(&["sim", "--hand", "both", "--activity", "bimanual_typing", "--hand-away", "top:1-2", "-o", m]);
    assert!(!ok && err.contains("`top:` is not a hand"), "{err}");
    // The left glove's sensor 5 drops out, the right glove's does not.
    let (ok, out, err) = avi_ht(&[
        "sim",
        "--hand",
        "both",
        "--activity",
        "bimanual_typing",
        "--duration",
        "1.2",
        "--drop-sensor",
        "left:5@0.2-0.9",
        "-o",
        m,
    ]);
    assert!(ok && out.contains("right and left hand"), "{err}");
    let (ok, out, err) = avi_ht(&["inspect", m, "--json"]);
    assert!(ok, "{err}");
    let report: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(report["metadata"]["hand_side"], "both");
    let gloves = report["gloves"].as_array().unwrap();
    let topics: Vec<&str> = gloves.iter().map(|g| g["topic"].as_str().unwrap()).collect();
    assert_eq!(topics, ["/glove/left/hid_report", "/glove/right/hid_report"]);
    // Samples with sensor 5's fault bit, per glove channel.
    let recording = avi_ht_core::recording::Recording::open(std::path::Path::new(m)).unwrap();
    let mut faulted = std::collections::BTreeMap::<String, u32>::new();
    let mut reassemblers = std::collections::BTreeMap::<String, avi_ht_drivers::glove::Reassembler>::new();
    for msg in recording.messages().unwrap().map(Result::unwrap) {
        if msg.channel.topic.ends_with("/hid_report") {
            let r =
                reassemblers.entry(msg.channel.topic.clone()).or_insert_with(avi_ht_drivers::glove::Reassembler::new);
            if let Some(s) = r.push(&msg.data, msg.log_time) {
                *faulted.entry(msg.channel.topic.clone()).or_default() +=
                    u32::from(s.sample.fault_mask & (1 << 5) != 0);
            }
        }
    }
    assert!(faulted["/glove/left/hid_report"] > 100 && faulted["/glove/right/hid_report"] == 0, "{faulted:?}");
    // One hand alone at a bimanual task is a one-glove recording.
    let (ok, _, err) =
        avi_ht(&["sim", "--hand", "left", "--activity", "bimanual_typing", "--duration", "0.5", "-o", m]);
    assert!(ok, "{err}");
    let (_, out, _) = avi_ht(&["inspect", m, "--json"]);
    let report: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(
        (report["metadata"]["hand_side"].as_str(), report["gloves"][0]["topic"].as_str()),
        (Some("left"), Some("/glove/hid_report"))
    );
}

/// `avi-ht record` runs the daemon beside it with `--record FILE --no-tracking` (the tools have
/// no device drivers): its errors come through, and a replay config is refused by the daemon as
/// nothing to record.
#[test]
fn record_runs_the_daemon_without_tracking_and_passes_its_errors_on() {
    let exe = std::path::PathBuf::from(env!("CARGO_BIN_EXE_avi-ht"));
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("r.mcap");
    let config = concat!(env!("CARGO_MANIFEST_DIR"), "/../deploy/replay-demo.toml");
    let (ok, _, err) = avi_ht(&["record", "-c", config, "-o", out.to_str().unwrap(), "--duration", "1"]);
    assert!(!ok);
    if exe.with_file_name("avi-htd").is_file() {
        assert!(err.contains("`record.path`") && err.contains("records live devices"), "{err}");
        assert!(err.contains("--no-tracking failed"), "{err}");
    } else {
        assert!(err.contains("avi-htd not found next to"), "{err}");
    }
    assert!(!out.exists(), "nothing recorded");
}
