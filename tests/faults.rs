//! Hostile inputs and faults through the real `avi-htd` process (issue 25's findings): a
//! recording with a corrupt time, a cut-off or corrupt recording, an embedded calibration out of
//! range, a second daemon on a taken service, a daemon killed with SIGKILL and restarted under a
//! running subscriber, signals that stop and continue processes. Each says what the daemon does
//! now; `docs/daemon.md` and `docs/ipc.md` promise it.

mod common;

use std::borrow::Cow;
use std::io::BufRead;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use avi_ht_client::{Hand, HandPose, PoseSubscriber};
use avi_ht_core::recording::{CalibrationMessage, Recording, topics};
use common::daemon::{config, one_daemon_at_a_time, recording, scratch, start_daemon};

/// Copies `src` to `dst` message by message through `edit` (which may change a message's log
/// time or bytes), uncompressed: so a flipped byte lands in message data, not in a compressed
/// stream whose decoder would notice on its own.
fn rewrite(src: &Path, dst: &Path, mut edit: impl FnMut(usize, &str, &mut u64, &mut Vec<u8>)) {
    let recording = Recording::open(src).unwrap();
    let file = std::io::BufWriter::new(std::fs::File::create(dst).unwrap());
    let mut writer = mcap::WriteOptions::new().compression(None).profile("avi-ht").create(file).unwrap();
    for (i, message) in recording.messages().unwrap().enumerate() {
        let message = message.unwrap();
        let mut log_time = message.log_time;
        let mut data = message.data.to_vec();
        edit(i, &message.channel.topic, &mut log_time, &mut data);
        let out = mcap::Message { log_time, data: Cow::Owned(data), ..message };
        writer.write(&out).unwrap();
    }
    writer.finish().unwrap();
}

fn run_daemon(cfg: &Path, prefix: &str, extra: &[&str], timeout: Duration) -> (Output, Duration) {
    let start = Instant::now();
    let mut child = start_daemon(cfg, prefix, extra);
    while child.try_wait().unwrap().is_none() {
        if start.elapsed() > timeout {
            child.kill().unwrap();
            panic!("avi-htd still running after {timeout:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    (child.wait_with_output().unwrap(), start.elapsed())
}

fn report_file(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))).unwrap()
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

fn prefix(tag: &str) -> String {
    format!("f{}{tag}", std::process::id())
}

#[test]
fn a_corrupt_log_time_neither_stalls_nor_overflows_a_real_time_replay() {
    let _serial = one_daemon_at_a_time();
    let dir = scratch("future-time");
    let bad = dir.join("future.mcap");
    // One glove report a year ahead, one at u64::MAX (the wrap in `start + since_start`), one
    // camera frame an hour back: each used to sleep for its whole gap.
    let mut glove_reports = 0;
    rewrite(&recording("plain", Default::default()), &bad, |_, topic, log_time, _| {
        if topic == topics::GLOVE_HID {
            glove_reports += 1;
            match glove_reports {
                100 => *log_time += 365 * 24 * 3_600_000_000_000,
                300 => *log_time = u64::MAX,
                _ => {}
            }
        } else if topic.starts_with("/camera") && glove_reports == 400 {
            *log_time -= 3_600_000_000_000;
        }
    });
    let report = dir.join("report.json");
    let cfg = config(&dir, &bad, "realtime", "");
    let (out, took) = run_daemon(&cfg, &prefix("t"), &["--report", report.to_str().unwrap()], Duration::from_secs(60));
    assert!(out.status.success(), "{}", stderr(&out));
    let r = report_file(&report);
    assert!(r["replay"]["time_jumps"].as_u64().unwrap() >= 4, "{r}");
    assert!(stderr(&out).contains("replaying on without the gap"), "{}", stderr(&out));
    // The 3-s session plays in about 3 s, not a year.
    assert!(took < Duration::from_secs(30), "{took:?}");
    assert!(r["fusion"]["published"].as_u64().unwrap() > 150, "{r}");
}

#[test]
fn sigterm_and_sighup_stop_a_real_time_replay_at_once_with_a_report() {
    let _serial = one_daemon_at_a_time();
    let rec = recording("plain", Default::default());
    for signal in [libc::SIGTERM, libc::SIGHUP] {
        let dir = scratch(&format!("signal-{signal}"));
        let report = dir.join("report.json");
        std::fs::remove_file(&report).ok();
        // 100 passes: five minutes of replay, stopped after 1.5 s.
        let cfg = config(&dir, &rec, "realtime", "# source\nloops = 100");
        let mut daemon = start_daemon(&cfg, &prefix(&format!("s{signal}")), &["--report", report.to_str().unwrap()]);
        std::thread::sleep(Duration::from_millis(1500));
        let sent = Instant::now();
        // SAFETY: signalling our own child process.
        assert_eq!(unsafe { libc::kill(daemon.id() as i32, signal) }, 0);
        while daemon.try_wait().unwrap().is_none() {
            assert!(sent.elapsed() < Duration::from_secs(10), "signal {signal} did not stop avi-htd");
            std::thread::sleep(Duration::from_millis(10));
        }
        let out = daemon.wait_with_output().unwrap();
        assert!(out.status.success(), "signal {signal}: {}", stderr(&out));
        let r = report_file(&report);
        assert!(r["fusion"]["published"].as_u64().unwrap() > 0, "{r}");
    }
}

/// `--duration`: a run stops by itself after that long, as on SIGTERM (report written); a
/// duration that is not a positive number of seconds is refused by name.
#[test]
fn duration_stops_a_run_after_that_long_with_a_report() {
    let _serial = one_daemon_at_a_time();
    let rec = recording("plain", Default::default());
    let dir = scratch("duration");
    let report = dir.join("report.json");
    std::fs::remove_file(&report).ok();
    // 100 passes: five minutes of replay, stopped by itself after 2 s.
    let cfg = config(&dir, &rec, "realtime", "# source\nloops = 100");
    let started = Instant::now();
    let (out, _) = run_daemon(
        &cfg,
        &prefix("dur"),
        &["--duration", "2", "--report", report.to_str().unwrap()],
        Duration::from_secs(60),
    );
    let took = started.elapsed();
    assert!(out.status.success(), "{}", stderr(&out));
    // Model loading comes first; then about 2 s of replay (60 stereo frames a second), counted
    // from READY.
    assert!(took < Duration::from_secs(30), "{took:?}");
    let r = report_file(&report);
    let frames = r["fusion"]["frames"].as_u64().unwrap();
    assert!((90..=150).contains(&frames), "{frames} frames in a 2-s run: {r}");
    for bad in ["0", "-1", "nan", "soon"] {
        let out = Command::new(env!("CARGO_BIN_EXE_avi-htd"))
            .arg("--config")
            .arg(&cfg)
            .arg(format!("--duration={bad}"))
            .output()
            .unwrap();
        assert!(
            !out.status.success() && stderr(&out).contains(&format!("`{bad}` is not a number of seconds")),
            "{bad}: {}",
            stderr(&out)
        );
    }
}

#[test]
fn a_cut_off_recording_is_tracked_to_the_cut_and_its_report_says_why_it_ended() {
    let _serial = one_daemon_at_a_time();
    let dir = scratch("cut");
    let whole = std::fs::read(recording("plain", Default::default())).unwrap();
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &whole[..whole.len() * 6 / 10]).unwrap();
    let report = dir.join("report.json");
    std::fs::remove_file(&report).ok();
    let cfg = config(&dir, &cut, "fast", "");
    let (out, _) = run_daemon(&cfg, &prefix("c"), &["--report", report.to_str().unwrap()], Duration::from_secs(60));
    assert!(!out.status.success(), "a damaged recording is a failed run");
    assert!(stderr(&out).contains("the recording ended in an error"), "{}", stderr(&out));
    let r = report_file(&report);
    assert!(r["fusion"]["published"].as_u64().unwrap() > 20, "what came before the cut is tracked: {r}");
    assert!(r["replay"]["error"].as_str().is_some_and(|e| e.contains("cut.mcap")), "{r}");
}

#[test]
fn a_corrupt_byte_in_a_chunk_is_caught_by_its_crc() {
    let _serial = one_daemon_at_a_time();
    let dir = scratch("crc");
    let clean = dir.join("clean.mcap");
    rewrite(&recording("plain", Default::default()), &clean, |_, _, _, _| {});
    let mut bytes = std::fs::read(&clean).unwrap();
    // Halfway through the file: inside a chunk's message data (camera images are most of it).
    let at = bytes.len() / 2;
    bytes[at] ^= 0x5A;
    let corrupt = dir.join("corrupt.mcap");
    std::fs::write(&corrupt, &bytes).unwrap();
    let report = dir.join("report.json");
    std::fs::remove_file(&report).ok();
    let cfg = config(&dir, &corrupt, "fast", "");
    let (out, _) = run_daemon(&cfg, &prefix("k"), &["--report", report.to_str().unwrap()], Duration::from_secs(60));
    assert!(!out.status.success());
    let r = report_file(&report);
    assert!(r["replay"]["error"].as_str().is_some_and(|e| e.contains("CRC")), "{r}");
    // The clean copy replays without an error (the rewrite itself is sound).
    let cfg = config(&dir, &clean, "fast", "");
    let (out, _) = run_daemon(&cfg, &prefix("k2"), &[], Duration::from_secs(60));
    assert!(out.status.success(), "{}", stderr(&out));
}

/// A copy of the plain recording with its embedded calibration changed by `edit`, and a config
/// that replays it.
fn with_calibration(dir: &Path, name: &str, mut edit: impl FnMut(&mut CalibrationMessage)) -> PathBuf {
    let bad = dir.join(name);
    rewrite(&recording("plain", Default::default()), &bad, |_, topic, _, data| {
        if topic == topics::CALIBRATION {
            let mut c: CalibrationMessage = serde_json::from_slice(data).unwrap();
            edit(&mut c);
            *data = serde_json::to_vec(&c).unwrap();
        }
    });
    config(dir, &bad, "fast", "")
}

#[test]
fn an_embedded_calibration_out_of_range_is_refused_like_a_config_file() {
    let _serial = one_daemon_at_a_time();
    let cfg = with_calibration(&scratch("embedded-calibration"), "huge-hand.mcap", |c| {
        for p in &mut c.hand_model.landmark_rest_positions {
            p.iter_mut().for_each(|x| *x *= 1e30);
        }
    });
    let (out, _) = run_daemon(&cfg, &prefix("h"), &[], Duration::from_secs(60));
    assert!(!out.status.success());
    let e = stderr(&out);
    assert!(e.contains("embedded calibration's hand model is invalid") && e.contains("landmark_rest_positions"), "{e}");
}

#[test]
fn a_hand_model_without_joint_frames_is_refused_at_start_and_by_check_naming_the_joint() {
    let _serial = one_daemon_at_a_time();
    // The index PIP on its MCP: a bone without length, so OpenXR's joint has no +Z.
    let cfg = with_calibration(&scratch("degenerate-bone"), "flat-bone.mcap", |c| {
        c.hand_model.landmark_rest_positions[9] = c.hand_model.landmark_rest_positions[8];
    });
    let (out, _) = run_daemon(&cfg, &prefix("x"), &[], Duration::from_secs(60));
    assert!(!out.status.success());
    let e = stderr(&out);
    assert!(e.contains("OpenXR joint INDEX_PROXIMAL") && e.contains("no length"), "{e}");
    let out = check(&cfg);
    assert!(!out.status.success() && stderr(&out).contains("OpenXR joint INDEX_PROXIMAL"), "{}", stderr(&out));
}

/// Receives for `window` and returns what came.
fn receive_for(subscriber: &PoseSubscriber, window: Duration) -> Vec<HandPose> {
    let mut poses = Vec::new();
    let end = Instant::now() + window;
    while Instant::now() < end {
        if let Some(p) = subscriber.wait(Duration::from_millis(20)).unwrap() {
            poses.push(p);
        }
    }
    poses
}

/// What a test of a long-running daemon starts from: the one-daemon lock, a config that plays
/// the standard session 100 times in real time (five minutes), and a service prefix of its own.
fn long_replay(name: &str, tag: &str) -> (std::sync::MutexGuard<'static, ()>, PathBuf, String) {
    let serial = one_daemon_at_a_time();
    let rec = recording("plain", Default::default());
    let cfg = config(&scratch(name), &rec, "realtime", "# source\nloops = 100");
    (serial, cfg, prefix(tag))
}

fn kill_and_reap(mut child: Child, signal: i32) {
    // SAFETY: signalling our own child process.
    unsafe { libc::kill(child.id() as i32, signal) };
    child.wait().unwrap();
}

#[test]
fn a_second_daemon_on_a_taken_service_refuses_and_a_killed_one_can_be_restarted() {
    let (_serial, cfg, prefix) = long_replay("two-daemons", "two");
    let subscriber = PoseSubscriber::open(&prefix, Hand::Right).unwrap();
    let first = start_daemon(&cfg, &prefix, &[]);
    let before = receive_for(&subscriber, Duration::from_secs(2));
    assert!(before.len() > 30, "the first daemon publishes: {}", before.len());

    let (out, _) = run_daemon(&cfg, &prefix, &[], Duration::from_secs(30));
    assert!(!out.status.success(), "the second daemon must not start");
    assert!(stderr(&out).contains("already has its publisher"), "{}", stderr(&out));
    let during = receive_for(&subscriber, Duration::from_secs(1));
    let sequences: Vec<u64> = before.iter().chain(&during).map(|p| p.sequence).collect();
    assert!(sequences.windows(2).all(|w| w[1] > w[0]), "one publisher, one sequence: {sequences:?}");

    // SIGKILL: no clean-up on its side. The next daemon finds the dead node, removes its
    // publisher and takes the service; the subscriber that stayed receives from it.
    kill_and_reap(first, libc::SIGKILL);
    let second = start_daemon(&cfg, &prefix, &[]);
    let after = receive_for(&subscriber, Duration::from_secs(4));
    kill_and_reap(second, libc::SIGTERM);
    assert!(after.len() > 30, "the restarted daemon reaches the old subscriber: {}", after.len());
    assert!(after.iter().any(|p| p.sequence < 20), "its sequence starts over");
}

/// Starts this test binary's helper test `name` as a subscriber process on `prefix`; returns
/// once it has subscribed, with the rest of its output to read.
fn subscriber_helper(
    name: &str,
    prefix: &str,
) -> (Child, std::io::Lines<std::io::BufReader<std::process::ChildStdout>>) {
    let mut helper = Command::new(std::env::current_exe().unwrap())
        .args(["--ignored", "--exact", name, "--nocapture"])
        .env("AVI_HT_TEST_PREFIX", prefix)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = std::io::BufReader::new(helper.stdout.take().unwrap()).lines();
    // The test harness prints its own lines around the helper's.
    assert!(lines.by_ref().map_while(Result::ok).any(|l| l.contains("subscribed")));
    (helper, lines)
}

/// Run as a child process by the stop/continue test: receives for 6 s, then prints how many.
#[test]
#[ignore = "helper process for a_subscriber_stopped_and_continued_keeps_receiving"]
fn stopped_subscriber_helper_process() {
    let Ok(prefix) = std::env::var("AVI_HT_TEST_PREFIX") else { return };
    let subscriber = PoseSubscriber::open(&prefix, Hand::Right).unwrap();
    println!("subscribed");
    let mut received = 0;
    let end = Instant::now() + Duration::from_secs(6);
    while Instant::now() < end {
        // Panics (a failed child) if a signal's wake-up comes back as an error.
        if subscriber.wait(Duration::from_millis(200)).unwrap().is_some() {
            received += 1;
        }
    }
    println!("received {received}");
}

#[test]
fn a_subscriber_stopped_and_continued_keeps_receiving() {
    let (_serial, cfg, prefix) = long_replay("stop-continue", "sc");
    let (helper, lines) = subscriber_helper("stopped_subscriber_helper_process", &prefix);
    let daemon = start_daemon(&cfg, &prefix, &[]);
    std::thread::sleep(Duration::from_millis(1000));
    // A debugger or a suspended terminal: stop and continue the subscriber, then the daemon.
    for pid in [helper.id(), daemon.id()] {
        for _ in 0..3 {
            // SAFETY: signalling our own child processes.
            unsafe { libc::kill(pid as i32, libc::SIGSTOP) };
            std::thread::sleep(Duration::from_millis(150));
            unsafe { libc::kill(pid as i32, libc::SIGCONT) };
            std::thread::sleep(Duration::from_millis(150));
        }
    }
    let out = helper.wait_with_output().unwrap();
    let tail: Vec<String> = lines.map_while(Result::ok).collect();
    kill_and_reap(daemon, libc::SIGTERM);
    assert!(out.status.success(), "the subscriber died: {}", String::from_utf8_lossy(&out.stderr));
    let received: u64 = tail
        .iter()
        .find_map(|l| l.split("received ").nth(1))
        .map(|n| n.split_whitespace().next().unwrap_or(""))
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("{tail:?}"));
    assert!(received > 100, "{received} poses in 5 s of a 60-Hz stream with stops");
}

fn check(cfg: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_avi-htd")).arg("--config").arg(cfg).arg("--check").output().unwrap()
}

/// `ORT_DYLIB_PATH` names the runtime when the config does not (an installed daemon, or one
/// started from elsewhere), and the log has no colour codes when it is not a terminal (the
/// journal stores them as text).
#[test]
fn the_runtime_from_ort_dylib_path_and_a_plain_log_off_a_terminal() {
    let rec = recording("plain", Default::default());
    let dir = scratch("ort-path");
    let cfg = config(&dir, &rec, "fast", "");
    let run = |path: &Path| {
        Command::new(env!("CARGO_BIN_EXE_avi-htd"))
            .arg("--config")
            .arg(&cfg)
            .arg("--check")
            .env("ORT_DYLIB_PATH", path)
            .output()
            .unwrap()
    };
    let missing = run(Path::new("/nonexistent/libonnxruntime.so.1.31.1"));
    assert!(!missing.status.success());
    let e = stderr(&missing);
    assert!(e.contains("tried /nonexistent/libonnxruntime.so.1.31.1") && e.contains("ORT_DYLIB_PATH"), "{e}");
    // The repository's copy, named from outside: found, and the check passes.
    let copy = common::daemon::root().join("target/onnxruntime/libonnxruntime.so.1.31.1");
    let found = run(&copy);
    assert!(found.status.success(), "{}", stderr(&found));
    assert!(!stderr(&found).contains('\u{1b}'), "escape codes in a log that is not a terminal: {}", stderr(&found));
}

#[test]
fn check_refuses_what_a_start_would_miss_and_states_the_memory() {
    let rec = recording("plain", Default::default());
    let dir = scratch("check");
    let ok = check(&config(&dir, &rec, "fast", ""));
    let said = String::from_utf8_lossy(&ok.stdout);
    assert!(ok.status.success(), "{}", stderr(&ok));
    assert!(said.contains("OK (recording") && said.contains("detector") && said.contains("MiB resident"), "{said}");

    let missing = check(&config(&dir, &dir.join("absent.mcap"), "fast", ""));
    assert!(!missing.status.success() && stderr(&missing).contains("absent.mcap"), "{}", stderr(&missing));

    // A fall-back model that does not load: a start runs without its mode; --check says so.
    let broken = dir.join("broken.onnx");
    std::fs::write(&broken, b"not a model").unwrap();
    let cfg = config(&dir, &rec, "fast", "");
    let text = std::fs::read_to_string(&cfg).unwrap();
    let vision = text.lines().find(|l| l.starts_with("vision_model")).unwrap().to_string();
    std::fs::write(&cfg, text.replace(&vision, &format!("vision_model = {broken:?}"))).unwrap();
    let fallback = check(&cfg);
    assert!(
        !fallback.status.success() && stderr(&fallback).contains("vision model does not load"),
        "{}",
        stderr(&fallback)
    );

    // Live devices: a camera node that is not there is named.
    let root = common::daemon::root();
    let devices = dir.join("devices.toml");
    std::fs::write(
        &devices,
        format!(
            "hand = \"right\"\n[source]\nkind = \"devices\"\n[cameras]\ndevices = [{a:?}, {b:?}]\n[calibration]\n\
             camera_rig = {rig:?}\nglove = {glove:?}\nhand_model = {hand:?}\n[inference]\nfused_model = {f:?}\n",
            a = dir.join("video-absent-0"),
            b = dir.join("video-absent-1"),
            rig = root.join("calib/camera_rig_default.json"),
            glove = root.join("calib/glove_default.json"),
            hand = root.join("calib/hand_model_default_left.json"),
            f = root.join("models/avi_ht_ume.onnx"),
        ),
    )
    .unwrap();
    let camera = check(&devices);
    assert!(
        !camera.status.success() && stderr(&camera).contains("video-absent-0 does not exist"),
        "{}",
        stderr(&camera)
    );
    // The cameras there, no glove: the glove is named; with both hands, the glove of each side
    // is looked for (by its device information), the left first.
    let text = std::fs::read_to_string(&devices).unwrap();
    let present: Vec<PathBuf> = (0..2).map(|i| dir.join(format!("video-present-{i}"))).collect();
    for p in &present {
        std::fs::write(p, b"").unwrap();
    }
    let with_cameras = text
        .replace(&format!("{:?}", dir.join("video-absent-0")), &format!("{:?}", present[0]))
        .replace(&format!("{:?}", dir.join("video-absent-1")), &format!("{:?}", present[1]));
    for (hand, named) in [("right", "glove: "), ("both", "left glove: ")] {
        let cfg = dir.join(format!("devices-{hand}.toml"));
        std::fs::write(&cfg, with_cameras.replacen("hand = \"right\"", &format!("hand = {hand:?}"), 1)).unwrap();
        let glove = check(&cfg);
        let e = stderr(&glove);
        assert!(!glove.status.success() && e.contains(named) && e.contains("no glove"), "{hand}: {e}");
        assert!(hand == "right" || !e.contains("error: glove: "), "{e}");
    }
    // Live devices with no camera rig named: a start could not track.
    let without: String = text.lines().filter(|l| !l.starts_with("camera_rig")).map(|l| format!("{l}\n")).collect();
    std::fs::write(&devices, without).unwrap();
    let calibration = check(&devices);
    assert!(
        !calibration.status.success() && stderr(&calibration).contains("no camera_rig"),
        "{}",
        stderr(&calibration)
    );
}

/// Run as a child process by the churn test: subscribes, reads, waits to be killed.
#[test]
#[ignore = "helper process for subscribers_killed_in_churn_disturb_neither_the_daemon_nor_the_others"]
fn churning_subscriber_helper_process() {
    let Ok(prefix) = std::env::var("AVI_HT_TEST_PREFIX") else { return };
    let subscriber = PoseSubscriber::open(&prefix, Hand::Right).unwrap();
    println!("subscribed");
    loop {
        let _ = subscriber.wait(Duration::from_millis(20));
    }
}

#[test]
fn subscribers_killed_in_churn_disturb_neither_the_daemon_nor_the_others() {
    let _serial = one_daemon_at_a_time();
    let rec = recording("plain", Default::default());
    let dir = scratch("churn");
    let report = dir.join("report.json");
    std::fs::remove_file(&report).ok();
    let cfg = config(&dir, &rec, "realtime", "# source\nloops = 2");
    let prefix = prefix("ch");
    let subscriber = PoseSubscriber::open(&prefix, Hand::Right).unwrap();
    let daemon = start_daemon(&cfg, &prefix, &["--report", report.to_str().unwrap()]);
    let churn_prefix = prefix.clone();
    let churn = std::thread::spawn(move || {
        // Eight subscribers in turn, each killed (SIGKILL: no clean-up) a moment after it joined.
        for k in 0..8u64 {
            let (mut helper, _lines) = subscriber_helper("churning_subscriber_helper_process", &churn_prefix);
            std::thread::sleep(Duration::from_millis(150 + 40 * k));
            helper.kill().unwrap();
            helper.wait().unwrap();
        }
    });
    let mut daemon = daemon;
    let mut poses = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(60);
    while daemon.try_wait().unwrap().is_none() && Instant::now() < deadline {
        while let Some(p) = subscriber.try_receive().unwrap() {
            poses.push(p);
        }
        std::thread::sleep(Duration::from_micros(500));
    }
    while let Some(p) = subscriber.try_receive().unwrap() {
        poses.push(p);
    }
    churn.join().unwrap();
    let out = daemon.wait_with_output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let r = report_file(&report);
    assert_eq!(
        poses.len() as u64,
        r["fusion"]["published"].as_u64().unwrap(),
        "every pose reached the one that stayed"
    );
    assert!(poses.windows(2).all(|w| w[1].sequence == w[0].sequence + 1), "in order, no gaps");
    assert_eq!(r["fusion"]["publish_errors"], 0, "{r}");
}

/// Runs `script` under `sh` as `user` (who has no login); returns its stdout (its stderr holds
/// the shell's "Permission denied" for each refused redirection).
fn as_user(user: &str, script: &str) -> String {
    let out = Command::new("setpriv")
        .args(["--reuid", user, "--regid", user, "--clear-groups", "--", "sh", "-c", script])
        .output()
        .unwrap();
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// A second local user with no login, made if missing (`avi-ht-other`); None (the test is
/// skipped, and says so) where this process is not root or `useradd` is missing.
fn second_user() -> Option<&'static str> {
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } != 0 || Command::new("useradd").arg("--help").output().is_err() {
        eprintln!("skipped: acting as a second user needs root and useradd");
        return None;
    }
    let other = "avi-ht-other";
    if Command::new("id").arg(other).output().is_ok_and(|o| !o.status.success()) {
        let made = Command::new("useradd")
            .args(["--system", "--no-create-home", "--shell", "/usr/sbin/nologin", other])
            .status();
        assert!(made.is_ok_and(|s| s.success()), "useradd {other}");
    }
    Some(other)
}

#[test]
fn another_local_user_can_neither_read_nor_inject_nor_deny_service() {
    let Some(other) = second_user() else { return };
    // Before the daemon starts, the other user does what denied service in iceoryx2's default
    // domain: takes /tmp/iceoryx2 and scribbles over the default management segment.
    // (What it scribbles over is put back at the end: other software may use that domain.)
    let default_segments: Vec<(PathBuf, Vec<u8>)> = std::fs::read_dir("/dev/shm")
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.file_name().unwrap().to_string_lossy().starts_with("iox2_"))
        .filter_map(|p| std::fs::read(&p).ok().map(|bytes| (p, bytes)))
        .collect();
    as_user(
        other,
        "mkdir -p /tmp/iceoryx2 2>/dev/null; for f in /dev/shm/iox2_*global_mgmt; do printf 0123456789abcdef > \"$f\"; done",
    );
    let restore = || {
        for (path, bytes) in &default_segments {
            std::fs::write(path, bytes).ok();
        }
    };

    let (_serial, cfg, prefix) = long_replay("two-users", "u");
    let subscriber = PoseSubscriber::open(&prefix, Hand::Right).unwrap();
    let daemon = start_daemon(&cfg, &prefix, &[]);
    let before = receive_for(&subscriber, Duration::from_secs(2));
    assert!(before.len() > 30, "the daemon starts and publishes beside the other user's leftovers");

    // While it runs: read, write or create anything of ours.
    let domain = avi_ht_client::domain::domain().unwrap();
    let shm: Vec<String> = std::fs::read_dir("/dev/shm")
        .unwrap()
        .flatten()
        .map(|e| e.path().display().to_string())
        .filter(|p| p.contains(&domain.prefix))
        .collect();
    assert!(shm.len() >= 4, "the domain's segments: {shm:?}");
    let mut script = String::new();
    for f in &shm {
        script += &format!(
            "cat '{f}' > /dev/null 2>&1 && echo READ '{f}'; printf x >> '{f}' 2>/dev/null && echo WROTE '{f}'; "
        );
    }
    let d = domain.dir.display();
    script += &format!(
        "ls '{d}' > /dev/null 2>&1 && echo LISTED; cat '{d}/domain' > /dev/null 2>&1 && echo TOKEN; \
         touch '{d}/x' 2>/dev/null && echo CREATED; echo done"
    );
    let said = as_user(other, &script);
    assert_eq!(said.trim(), "done", "the other user got in: {said}");

    // A node of the other user's own cannot join our domain (it cannot read the token), and our
    // service goes on: a new subscriber of ours joins, and the first one misses nothing.
    let late = PoseSubscriber::open(&prefix, Hand::Right).unwrap();
    let after = receive_for(&subscriber, Duration::from_secs(1));
    assert!(late.wait(Duration::from_secs(2)).unwrap().is_some(), "a subscriber opened after the attempts receives");
    kill_and_reap(daemon, libc::SIGTERM);
    restore();
    let sequences: Vec<u64> = before.iter().chain(&after).map(|p| p.sequence).collect();
    assert!(after.len() > 20 && sequences.windows(2).all(|w| w[1] > w[0]), "in order, one stream: {sequences:?}");
}

#[test]
fn a_non_root_daemon_starts_where_root_owns_the_default_iceoryx2_directory() {
    let Some(other) = second_user() else { return };
    // iceoryx2's default domain would need this directory; ours does not use it.
    std::fs::create_dir_all("/tmp/iceoryx2").unwrap();
    let _serial = one_daemon_at_a_time();
    let rec = recording("plain", Default::default());
    let dir = scratch("non-root");
    let cfg = config(&dir, &rec, "fast", "");
    let report = std::env::temp_dir().join(format!("avi-ht-non-root-{}.json", std::process::id()));
    std::fs::remove_file(&report).ok();
    let daemon = env!("CARGO_BIN_EXE_avi-htd");
    let said = as_user(
        other,
        &format!(
            "unset XDG_RUNTIME_DIR AVI_HT_IPC_DIR; HOME=/nonexistent RUST_LOG=error '{daemon}' --config '{}' \
             --service-prefix nonroot --report '{}' 2>&1 | tail -3; echo \"rc=$?\"; ls -ld /tmp/avi-ht-$(id -u)",
            cfg.display(),
            report.display()
        ),
    );
    let r = report_file(&report);
    std::fs::remove_file(&report).ok();
    assert!(r["fusion"]["published"].as_u64().unwrap() > 150, "{said}\n{r}");
    assert!(said.contains("drwx------") && said.contains(other), "its own private domain: {said}");
}
