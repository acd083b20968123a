//! The C library as a C program uses it: compile `tests/api_test.c` and the engine sample
//! (`client/examples/c/render_loop.c`, as C and as C++) against `libavi_ht.so` and the header,
//! and run them against poses published here over iceoryx2 (this user's private domain).

use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use avi_ht_client::{Hand, HandPose, HandServices, NUM_XR_JOINTS, monotonic_ns, status};
use iceoryx2::prelude::*;

/// The directory of the `libavi_ht.so` cargo built with this test.
fn library_dir() -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    let deps = exe.parent().unwrap();
    let profile = deps.parent().unwrap();
    // deps/ first: `cargo test` rebuilds the library there; the profile directory holds the one
    // `cargo build` copied out, possibly older.
    for dir in [deps, profile] {
        if dir.join("libavi_ht.so").exists() {
            return dir.to_path_buf();
        }
    }
    panic!("libavi_ht.so is not in {} or {}: cargo builds it with this test", profile.display(), deps.display());
}

fn include_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../include")
}

/// Compiles `source` with the system compiler (`cc`, or `c++` when `cplusplus`) into `exe`.
fn compile(source: &Path, exe: &Path, cplusplus: bool) {
    let lib = library_dir();
    let (compiler, standard) = if cplusplus { ("c++", "-std=c++17") } else { ("cc", "-std=c11") };
    let mut cmd = Command::new(compiler);
    cmd.arg(standard).args(["-Wall", "-Wextra", "-Werror"]);
    if cplusplus {
        cmd.args(["-x", "c++"]);
    }
    let out = cmd
        .arg("-I")
        .arg(include_dir())
        .arg(source)
        .args(["-x", "none"])
        .arg("-L")
        .arg(&lib)
        .arg("-lavi_ht")
        .arg("-lm")
        .arg(format!("-Wl,-rpath,{}", lib.display()))
        .arg("-o")
        .arg(exe)
        .output()
        .unwrap_or_else(|e| panic!("cannot run the compiler `{compiler}`: {e}"));
    assert!(out.status.success(), "{} did not compile:\n{}", source.display(), String::from_utf8_lossy(&out.stderr));
}

/// A compiled program, run with its rpath's library: cargo's LD_LIBRARY_PATH (which the loader
/// searches before a RUNPATH) could hold an older copy.
fn c_program(exe: &Path) -> Command {
    let mut cmd = Command::new(exe);
    cmd.env_remove("LD_LIBRARY_PATH");
    cmd
}

/// A publisher on `prefix`'s right-hand service, as the daemon's (the same settings).
struct TestPublisher {
    publisher: iceoryx2::port::publisher::Publisher<ipc::Service, HandPose, ()>,
    sequence: u64,
    _services: HandServices,
}

impl TestPublisher {
    fn new(prefix: &str) -> Self {
        let services = HandServices::open("c-api-test-publisher", prefix, Hand::Right).unwrap();
        let publisher = services.pose.publisher_builder().create().unwrap();
        TestPublisher { publisher, sequence: 0, _services: services }
    }

    /// A tracked pose whose joint j sits at x = j mm, radius 10 mm.
    fn publish(&mut self, capture_time_ns: u64) {
        let mut pose = HandPose::empty();
        pose.sequence = self.sequence;
        pose.capture_time_ns = capture_time_ns;
        pose.hand_side = 1;
        pose.status = status::HAND_PRESENT | status::WRIST_VALID | status::FINGERS_VALID;
        for j in 0..NUM_XR_JOINTS {
            pose.xr_joint_position_mm[j] = [j as f32, -100.0, -300.0];
            pose.xr_joint_radius_mm[j] = 10.0;
        }
        self.publisher.loan_uninit().unwrap().write_payload(pose).send().unwrap();
        self.sequence += 1;
    }
}

#[test]
fn the_c_calls_read_poses_and_name_every_bad_argument() {
    let dir = tempfile::tempdir().unwrap();
    let exe = dir.path().join("api_test");
    compile(&Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/api_test.c"), &exe, false);
    let prefix = format!("capi{}", std::process::id());
    let mut publisher = TestPublisher::new(&prefix);
    let mut child = c_program(&exe).arg(&prefix).stdin(Stdio::piped()).stdout(Stdio::piped()).spawn().unwrap();
    let mut stdout = BufReader::new(child.stdout.take().unwrap());
    let mut line = String::new();
    stdout.read_line(&mut line).unwrap();
    assert_eq!(line.trim(), "ready", "the C program did not get as far as subscribing");
    let now = monotonic_ns();
    for i in 0..5 {
        publisher.publish(now + i * 16_000_000);
    }
    writeln!(child.stdin.as_mut().unwrap(), "go").unwrap();
    let mut rest = String::new();
    std::io::Read::read_to_string(&mut stdout, &mut rest).unwrap();
    let status = child.wait().unwrap();
    assert!(status.success(), "the C checks failed (stderr above); stdout: {rest}");
    assert!(rest.contains("all checks passed"));
}

#[test]
fn the_engine_sample_builds_as_c_and_cpp_and_renders_the_hand() {
    let dir = tempfile::tempdir().unwrap();
    let sample = Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/c/render_loop.c");
    let c_exe = dir.path().join("render_loop");
    let cpp_exe = dir.path().join("render_loop_cpp");
    compile(&sample, &c_exe, false);
    compile(&sample, &cpp_exe, true);
    for (exe, tag) in [(&c_exe, "c"), (&cpp_exe, "cpp")] {
        let prefix = format!("csample{tag}{}", std::process::id());
        let mut publisher = TestPublisher::new(&prefix);
        let child = c_program(exe)
            .args(["right", "--seconds", "1.5", "--hz", "90", "--prefix", &prefix])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        // Poses at 60 Hz while the sample renders at 90 Hz.
        let start = Instant::now();
        while start.elapsed() < Duration::from_millis(1700) {
            publisher.publish(monotonic_ns());
            std::thread::sleep(Duration::from_micros(16_667));
        }
        let out = child.wait_with_output().unwrap();
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(out.status.success(), "{tag}: {}", String::from_utf8_lossy(&out.stderr));
        assert!(text.contains("active, index tip (0.010 -0.100 -0.300) m flags 0xf, radius 10.0 mm"), "{tag}: {text}");
        let summary = text.lines().find(|l| l.starts_with("summary:")).unwrap_or_else(|| panic!("{tag}: {text}"));
        let (frames, new_poses, active) =
            (count_before(summary, " frames"), count_before(summary, " new poses"), count_before(summary, " active"));
        // 1.5 s at 90 Hz, about 90 new poses at 60 Hz, all of them a hand.
        assert!((100.0..=140.0).contains(&frames), "{tag}: {summary}");
        assert!(new_poses >= 60.0 && active == new_poses, "{tag}: {summary}");
    }
}

/// The number just before `label` in a summary line ("... 12 new poses ...").
pub fn count_before(line: &str, label: &str) -> f64 {
    let end = line.find(label).unwrap_or_else(|| panic!("no {label:?} in {line}"));
    line[..end].rsplit(' ').next().unwrap().parse().unwrap_or_else(|_| panic!("no number before {label:?} in {line}"))
}
