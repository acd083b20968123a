//! `avi-ht bench` runs end to end on a short simulated session: the daemon and the subscribers
//! are real processes; this checks that it measures (every pose received, every stage counted),
//! not how fast (speed is for BENCHMARKS.md).

use std::process::Command;

#[test]
fn the_harness_measures_a_short_real_time_run() {
    let out = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("bench");
    std::fs::remove_dir_all(&out).ok();
    let models = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join("models");
    let run = Command::new(env!("CARGO_BIN_EXE_avi-ht"))
        .args([
            "bench",
            "--duration",
            "4",
            "--steady-after",
            "1.5",
            "--ipc-messages",
            "60",
            "--subscriber",
            "busy",
            "--subscriber",
            "event",
            "--models",
        ])
        .arg(&models)
        .arg("-o")
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(run.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&run.stderr));
    let bench: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("bench.json")).unwrap()).unwrap();
    let published = bench["published"].as_u64().unwrap();
    assert!(published >= 200, "{bench}");
    for s in bench["subscribers"].as_array().unwrap() {
        assert_eq!(s["received"].as_u64(), Some(published), "every pose reached every subscriber: {s}");
        assert_eq!(s["sequence_gaps"], 0);
        let ipc = &s["publish_to_receive"];
        assert_eq!(ipc["count"].as_u64(), Some(published));
        assert!(ipc["p50_us"].as_f64().unwrap() > 0.0);
        assert!(s["capture_to_receive"]["p50_us"].as_f64().unwrap() > ipc["p50_us"].as_f64().unwrap());
    }
    // Every pose is a tracked camera frame or, while no camera is there (after a stall that
    // overflowed the camera rings, say), an IMU-only one; the camera stages time the frames.
    // A frame on which the detector finds no hand is published without a crop or a pose model.
    let stages = &bench["stages"];
    let fusion = &bench["daemon_report"]["fusion"];
    let imu_only = fusion["imu_only_poses"].as_u64().unwrap();
    let no_hand = fusion["no_hand_frames"].as_u64().unwrap();
    assert!(imu_only * 10 < published && no_hand * 10 < published, "{fusion}");
    let camera_poses = published - imu_only;
    for stage in ["queue", "imu_window", "detector", "track", "receive_to_publish"] {
        assert!(stages[stage]["count"].as_u64().unwrap() >= camera_poses, "{stage}: {stages}");
    }
    for stage in ["crop", "inference"] {
        assert!(stages[stage]["count"].as_u64().unwrap() >= camera_poses - no_hand, "{stage}: {stages}");
    }
    assert!(stages["publish"]["count"].as_u64().unwrap() >= published, "{stages}");
    let process = &bench["daemon_process"];
    let (rss, anon) = (process["peak_rss_mib"].as_f64().unwrap(), process["peak_rss_anon_mib"].as_f64().unwrap());
    assert!(anon > 10.0 && rss >= anon, "{process}");
    assert!(process["cpu_percent_of_one_core"].as_f64().unwrap() > 0.0, "{process}");
    // Per thread: the fusion thread (the daemon's main thread) and the replay thread.
    let threads = process["cpu_percent_by_thread"].as_object().unwrap();
    assert!(threads["avi-htd"].as_f64().unwrap() > 0.0 && threads.contains_key("avi-htd-replay"), "{process}");
    assert!(stdout.contains("sub 0 (busy): publish->recv") && stdout.contains("wrote"), "{stdout}");
    let png = std::fs::read(out.join("bench.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    // The side-by-side IPC comparison: every message over both transports.
    let ipc = &bench["ipc_comparison"];
    assert_eq!(ipc["iceoryx2_received"], 60, "{ipc}");
    assert_eq!(ipc["unix_socket_received"], 60, "{ipc}");
    assert_eq!(ipc["iceoryx2"]["count"], 60);
    assert!(ipc["unix_socket"]["p50_us"].as_f64().unwrap() > 0.0);
}
