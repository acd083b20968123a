//! The live-device path (`sources::devices::run_links`: glove thread, camera threads, fusion,
//! publishing) with the hardware replaced at the `drivers::link` traits only. The fake glove
//! answers the real feature reports and streams a simulated session's real HID input reports at
//! their recorded times; the fake cameras lend the recorded frames the way V4L2 lends its
//! buffers. Faults are the ones hardware has: an unplug mid-stream, corrupt reports, a camera
//! that is not there, a glove whose reports land late behind the cameras' frames.

mod common;

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use avi_ht_client::{FusionMode, Hand, HandPose, PoseSubscriber, status};
use avi_ht_core::clock::monotonic_ns;
use avi_ht_core::hand::HandSide;
use avi_ht_core::recording::ImageHeader;
use avi_ht_core::recording::{Recording, topics};
use avi_ht_drivers::glove::GloveSide;
use avi_ht_drivers::glove::handedness::open_glove_of_side;
use avi_ht_drivers::glove::protocol::{CONFIG_FEATURE_ID, DeviceConfig, INFO_FEATURE_ID};
use avi_ht_drivers::glove::usb::HotplugCounters;
use avi_ht_drivers::link::{CameraConnector, CameraLink, FrameInfo, GloveConnector, GloveLink, LinkError};
use avi_htd::daemon::Config;
use avi_htd::sources::replay::recorded_calibration;
use avi_htd::tracker::TrackerCalibration;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

struct Session {
    calibration: TrackerCalibration,
    info_report: Vec<u8>,
    /// (log time ns, bytes).
    reports: Vec<(u64, Vec<u8>)>,
    /// Per camera: (log time ns, header, pixels).
    frames: Vec<Vec<(u64, ImageHeader, Vec<u8>)>>,
    t0: u64,
}

fn session() -> Session {
    let path = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("devices-session.mcap");
    static MADE: Mutex<bool> = Mutex::new(false);
    {
        let mut made = MADE.lock().unwrap_or_else(|e| e.into_inner());
        if !*made {
            common::simulate_session(&path, &Default::default());
            *made = true;
        }
    }
    load_session(&path, topics::GLOVE_INFO, topics::GLOVE_HID)
}

/// A recording's cameras and the glove on `info_topic` / `hid_topic`.
fn load_session(path: &std::path::Path, info_topic: &str, hid_topic: &str) -> Session {
    let rec = Recording::open(path).unwrap();
    let c = recorded_calibration(&rec).unwrap().unwrap();
    let names: Vec<String> = c.camera_rig.cameras.iter().map(|c| topics::camera_image(&c.name)).collect();
    let mut s = Session {
        calibration: TrackerCalibration { rig: c.camera_rig, glove: c.glove, hand: c.hand_model, side: c.hand_side },
        info_report: Vec::new(),
        reports: Vec::new(),
        frames: vec![Vec::new(); names.len()],
        t0: u64::MAX,
    };
    for m in rec.messages().unwrap() {
        let m = m.unwrap();
        let topic = m.channel.topic.as_str();
        if topic == info_topic {
            s.info_report = m.data.to_vec();
        } else if topic == hid_topic {
            s.t0 = s.t0.min(m.log_time);
            s.reports.push((m.log_time, m.data.to_vec()));
        } else if let Some(v) = names.iter().position(|n| n == topic) {
            s.t0 = s.t0.min(m.log_time);
            let (header, pixels) = ImageHeader::decode(&m.data).unwrap();
            s.frames[v].push((m.log_time, header, pixels.to_vec()));
        }
    }
    s
}

/// Maps recording time onto this run's CLOCK_MONOTONIC and sleeps until a moment comes.
#[derive(Clone, Copy)]
struct Clock {
    start_ns: u64,
    t0: u64,
}

impl Clock {
    fn host(&self, log_ns: u64) -> u64 {
        // A frame's exposure comes before t0 when that frame is the first thing to arrive.
        self.start_ns.wrapping_add(log_ns.wrapping_sub(self.t0))
    }
    fn sleep_until(&self, host_ns: u64) {
        let now = monotonic_ns();
        if host_ns > now {
            std::thread::sleep(Duration::from_nanos(host_ns - now));
        }
    }
}

/// What the fake glove does, shared by its connector and its open link.
struct GloveScript {
    clock: Clock,
    info_report: Vec<u8>,
    reports: Vec<(u64, Vec<u8>)>,
    next: usize,
    /// Unplugged over these host times (ns): reads fail with Lost, connects with NotFound.
    unplugged: Option<(u64, u64)>,
    /// Every Nth report has a flipped payload byte (its CRC then fails).
    corrupt_every: usize,
    /// Reports due over these host times (ns) are held back and land together at the end, as
    /// when the host does not run the glove thread for a while.
    stalled: Option<(u64, u64)>,
    corrupted: u64,
    configured: Vec<DeviceConfig>,
    connects: u64,
}

impl GloveScript {
    /// A glove that streams `reports` as recorded, with no fault.
    fn idle(clock: Clock, info_report: Vec<u8>, reports: Vec<(u64, Vec<u8>)>) -> Self {
        GloveScript {
            clock,
            info_report,
            reports,
            next: 0,
            unplugged: None,
            corrupt_every: usize::MAX,
            stalled: None,
            corrupted: 0,
            configured: Vec::new(),
            connects: 0,
        }
    }
}

struct FakeGloveConnector(Arc<Mutex<GloveScript>>);
struct FakeGlove(Arc<Mutex<GloveScript>>);

impl GloveConnector for FakeGloveConnector {
    fn connect(&mut self) -> Result<Box<dyn GloveLink>, LinkError> {
        let mut s = self.0.lock().unwrap();
        let now = monotonic_ns();
        if s.unplugged.is_some_and(|(a, b)| now >= a && now < b) {
            return Err(LinkError::NotFound("no glove 1209:a71e".into()));
        }
        // Whatever the glove sampled while unplugged is gone.
        let clock = s.clock;
        while s.next < s.reports.len() && clock.host(s.reports[s.next].0) < now {
            s.next += 1;
        }
        s.connects += 1;
        Ok(Box::new(FakeGlove(self.0.clone())))
    }
}

impl GloveLink for FakeGlove {
    fn get_feature_report(&mut self, buf: &mut [u8]) -> Result<usize, LinkError> {
        let s = self.0.lock().unwrap();
        assert_eq!(buf[0], INFO_FEATURE_ID, "the daemon asks for the device information first");
        buf[..s.info_report.len()].copy_from_slice(&s.info_report);
        Ok(s.info_report.len())
    }

    fn send_feature_report(&mut self, data: &[u8]) -> Result<(), LinkError> {
        assert_eq!(data[0], CONFIG_FEATURE_ID);
        let config = DeviceConfig::decode(data).map_err(|e| LinkError::Unusable(e.to_string()))?;
        self.0.lock().unwrap().configured.push(config);
        Ok(())
    }

    fn read_report(&mut self, buf: &mut [u8], timeout: Duration) -> Result<usize, LinkError> {
        let (due, bytes) = {
            let mut s = self.0.lock().unwrap();
            if s.next >= s.reports.len() {
                return Err(LinkError::EndOfStream);
            }
            let due = s.clock.host(s.reports[s.next].0);
            if s.unplugged.is_some_and(|(a, b)| due >= a && due < b) {
                return Err(LinkError::Lost("hid_read: No such device".into()));
            }
            let due = match s.stalled {
                Some((a, b)) if due >= a && due < b => b,
                _ => due,
            };
            if due > monotonic_ns() + timeout.as_nanos() as u64 {
                drop(s);
                std::thread::sleep(timeout);
                return Ok(0);
            }
            let mut bytes = s.reports[s.next].1.clone();
            s.next += 1;
            if s.next % s.corrupt_every == 0 {
                bytes[20] ^= 0x40;
                s.corrupted += 1;
            }
            (due, bytes)
        };
        self.0.lock().unwrap().clock.sleep_until(due);
        buf[..bytes.len()].copy_from_slice(&bytes);
        Ok(bytes.len())
    }
}

struct FakeCameraConnector {
    clock: Clock,
    frames: Option<Arc<Vec<(u64, ImageHeader, Vec<u8>)>>>,
    name: &'static str,
    /// When the session is over (host ns): a camera that is not there stops being retried then.
    end_ns: u64,
}

struct FakeCamera {
    clock: Clock,
    frames: Arc<Vec<(u64, ImageHeader, Vec<u8>)>>,
    next: usize,
}

impl CameraConnector for FakeCameraConnector {
    fn connect(&mut self) -> Result<Box<dyn CameraLink>, LinkError> {
        match &self.frames {
            Some(frames) => Ok(Box::new(FakeCamera { clock: self.clock, frames: frames.clone(), next: 0 })),
            None if monotonic_ns() > self.end_ns => Err(LinkError::EndOfStream),
            None => Err(LinkError::NotFound(format!("{}: No such file or directory", self.name))),
        }
    }
    fn describe(&self) -> String {
        self.name.into()
    }
}

impl CameraLink for FakeCamera {
    fn next_frame(&mut self, timeout: Duration, f: &mut dyn FnMut(&FrameInfo, &[u8])) -> Result<bool, LinkError> {
        let Some((log, header, pixels)) = self.frames.get(self.next) else { return Err(LinkError::EndOfStream) };
        let due = self.clock.host(*log);
        if due > monotonic_ns() + timeout.as_nanos() as u64 {
            std::thread::sleep(timeout);
            return Ok(false);
        }
        self.clock.sleep_until(due);
        self.next += 1;
        // V4L2 stamps the start of exposure on this (simulated) sensor.
        let start = self.clock.host(header.exposure_mid_ns) - header.exposure_us as u64 * 500;
        let info = FrameInfo {
            sequence: header.sequence,
            monotonic_timestamp_ns: Some(start),
            timestamp_is_start_of_exposure: true,
            width: header.width,
            height: header.height,
            stride: header.stride,
        };
        f(&info, pixels);
        Ok(true)
    }
}

/// The live runs are real time: one at a time, so that they do not slow each other.
static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

struct Run {
    poses: Vec<HandPose>,
    report: avi_htd::daemon::RunReport,
    glove: Arc<Mutex<GloveScript>>,
    clock: Clock,
    /// Frames each camera recorded.
    recorded_frames: Vec<u64>,
    /// Session time of the last camera exposure: after it only the glove is left (IMU-only poses).
    cameras_end_s: f64,
    /// With a glove stall: the exposure (host ns) of the frame that arrived while it lasted.
    stalled_frame_ns: Option<u64>,
}

/// `glove_stall_s`: hold the glove's reports back from 25 ms before the exposure of the first
/// left-camera frame after this session time until 5 ms after that frame arrives.
fn run(
    name: &str,
    unplug_s: Option<(f64, f64)>,
    corrupt_every: usize,
    right_camera_present: bool,
    glove_stall_s: Option<f64>,
    record: &str,
) -> Run {
    let _serial = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let s = session();
    let models = root().join("models");
    let prefix = format!("dev{}{name}", std::process::id());
    let text = format!(
        "hand = \"right\"\n[inference]\nfused_model = {:?}\nvision_model = {:?}\nimu_model = {:?}\n[publish]\nservice_prefix = \"{prefix}\"\n{record}",
        models.join("avi_ht_ume.onnx"),
        models.join("umetrack_vision.onnx"),
        models.join("imu_tracker.onnx"),
    );
    let config = Config::from_toml(&text, "test", &root()).unwrap();
    // Model loading takes a moment; start the fake devices' clock well after it.
    let clock = Clock { start_ns: monotonic_ns() + 1_500_000_000, t0: s.t0 };
    let at = |t: f64| clock.start_ns + (t * 1e9) as u64;
    let stalled_frame = glove_stall_s.and_then(|t| {
        s.frames[0].iter().find(|f| clock.host(f.1.exposure_mid_ns) > at(t)).map(|f| {
            let exposure = clock.host(f.1.exposure_mid_ns);
            (exposure, (exposure - 25_000_000, clock.host(f.0) + 5_000_000))
        })
    });
    let glove = Arc::new(Mutex::new(GloveScript {
        clock,
        info_report: s.info_report.clone(),
        reports: s.reports.clone(),
        next: 0,
        unplugged: unplug_s.map(|(a, b)| (at(a), at(b))),
        corrupt_every,
        stalled: stalled_frame.map(|f| f.1),
        corrupted: 0,
        configured: Vec::new(),
        connects: 0,
    }));
    let end_ns = clock.host(s.reports.last().unwrap().0);
    let recorded_frames: Vec<u64> = s.frames.iter().map(|f| f.len() as u64).collect();
    let last_exposure = s.frames.iter().filter_map(|f| f.last()).map(|f| f.1.exposure_mid_ns).max().unwrap();
    let cameras_end_s = (clock.host(last_exposure) - clock.start_ns) as f64 * 1e-9;
    let mut frames = s.frames.into_iter().map(Arc::new);
    let cameras: Vec<Box<dyn CameraConnector>> = vec![
        Box::new(FakeCameraConnector { clock, frames: frames.next(), name: "/dev/video0", end_ns }),
        Box::new(FakeCameraConnector {
            clock,
            frames: frames.next().filter(|_| right_camera_present),
            name: "/dev/video1",
            end_ns,
        }),
    ];
    let stop = Arc::new(AtomicBool::new(false));
    let (done, collector) = collect_poses(&prefix, &[Hand::Right]);
    // The USB hotplug event of the replug, as rusb would deliver it.
    let hotplug = Arc::new(HotplugCounters::default());
    let plugged_back = unplug_s.map(|(_, b)| {
        let (hotplug, when) = (hotplug.clone(), at(b));
        std::thread::spawn(move || {
            clock.sleep_until(when);
            hotplug.arrivals.fetch_add(1, Ordering::Release);
        })
    });
    let report = avi_htd::daemon::live::run_links(
        &config,
        s.calibration,
        vec![Box::new(FakeGloveConnector(glove.clone()))],
        cameras,
        hotplug,
        stop,
        || {},
    )
    .unwrap();
    if let Some(t) = plugged_back {
        t.join().unwrap();
    }
    std::thread::sleep(Duration::from_millis(50));
    done.store(true, Ordering::Release);
    Run {
        poses: collector.join().unwrap().remove(0),
        report,
        glove,
        clock,
        recorded_frames,
        cameras_end_s,
        stalled_frame_ns: stalled_frame.map(|f| f.0),
    }
}

fn session_time(run: &Run, p: &HandPose) -> f64 {
    (p.capture_time_ns as f64 - run.clock.start_ns as f64) * 1e-9
}

#[test]
fn live_threads_track_every_frame_and_count_corrupt_reports() {
    let r = run("a", None, 29, true, None, "");
    let f = &r.report.fusion;
    let glove = r.glove.lock().unwrap();
    // The daemon configured the glove once, as the config says.
    assert_eq!(
        glove.configured,
        vec![DeviceConfig { streaming: true, sample_rate_hz: 200, accel_range_g: 16, gyro_range_dps: 2000 }]
    );
    assert_eq!(r.report.glove_connects, 1);
    assert!(glove.corrupted > 40, "{}", glove.corrupted);
    assert_eq!(r.report.glove_malformed_reports, glove.corrupted, "every corrupt report is counted");
    // A corrupt report loses one part of one sample: the sample is missing, the rest are not.
    assert_eq!(r.report.glove_missing_samples, glove.corrupted, "{:?}", r.report);
    assert_eq!(r.report.camera_frames, r.recorded_frames);
    assert_eq!(f.published, r.poses.len() as u64);
    // Every frame is tracked (a pair uses two), dropped as stale, or refused by a full ring.
    let all: u64 = r.recorded_frames.iter().sum();
    let refused: u64 = r.report.camera_dropped_frames.iter().sum();
    assert_eq!(2 * f.paired_frames + f.single_view_frames + f.stale_frames_dropped + refused, all, "{:?}", r.report);
    // Most are tracked in pairs. How many go stale depends on the machine's load (each
    // re-acquisition search takes a few frame periods), so this is a share, not a count: a
    // 2-core CI runner beside other jobs measured 167 of 179 pairs (23 frames stale).
    assert!(2 * f.paired_frames >= all * 3 / 4, "{f:?}");
    for w in r.poses.windows(2) {
        assert_eq!(w[1].sequence, w[0].sequence + 1);
        assert!(w[1].capture_time_ns > w[0].capture_time_ns);
    }
    // After the first IMU window: fused, with every sensor (gaps from corrupt reports bridged).
    let settled: Vec<&HandPose> =
        r.poses.iter().filter(|p| (0.2..=r.cameras_end_s).contains(&session_time(&r, p))).collect();
    let odd: Vec<_> = settled
        .iter()
        .filter(|p| p.status & status::GLOVE_MISSING != 0 || p.fusion_mode != 0)
        .map(|p| (session_time(&r, p), p.status, p.fusion_mode))
        .collect();
    assert!(odd.is_empty(), "{odd:?}");
    assert!(settled.iter().any(|p| p.status & status::IMU_GAP_BRIDGED != 0));
    let tracked = settled.iter().filter(|p| p.status & status::WRIST_VALID != 0).count();
    assert!(tracked > settled.len() * 9 / 10, "{tracked} of {}", settled.len());
}

#[test]
fn an_unplugged_glove_reconnects_and_fusion_resumes() {
    let r = run("b", Some((1.0, 1.45)), usize::MAX, true, None, "");
    let glove = r.glove.lock().unwrap();
    assert_eq!(glove.connects, 2, "connected, lost, reconnected");
    assert_eq!(glove.configured.len(), 2, "configured again after the reconnect");
    assert_eq!(r.report.glove_connects, 2);
    assert_eq!(r.report.glove_malformed_reports, 0);
    let in_window = |a: f64, b: f64| -> Vec<&HandPose> {
        r.poses.iter().filter(|p| (a..b).contains(&session_time(&r, p))).collect()
    };
    // Unplugged (after the 100-ms glove timeout): vision only, and the poses say so.
    let unplugged = in_window(1.12, 1.42);
    assert!(unplugged.len() >= 15, "{}", unplugged.len());
    let degraded = status::GLOVE_MISSING | status::DEGRADED;
    assert!(unplugged.iter().all(|p| p.status & degraded == degraded && p.fusion_mode == 1));
    // The hotplug arrival cuts the reconnect back-off short: fused again within a window (70 ms)
    // and a little of the replug, not at the next back-off tick (1.75 s).
    let first_fused = r.poses.iter().map(|p| (session_time(&r, p), p)).find(|(t, p)| *t > 1.45 && p.fusion_mode == 0);
    let (t, _) = first_fused.expect("fused again after the replug");
    assert!(t < 1.65, "first fused pose after the replug at {t:.3} s");
    // Replugged: fused again once a window of new samples exists (the back-off is at most 1 s).
    // (Up to the last frame: after it the glove is alone and the poses are IMU-only.)
    let back = in_window(2.6, r.cameras_end_s + 1e-6);
    let summary: Vec<_> = back.iter().map(|p| (p.sequence, p.status, p.fusion_mode)).collect();
    assert!(
        !back.is_empty() && back.iter().all(|p| p.status & status::GLOVE_MISSING == 0 && p.fusion_mode == 0),
        "{summary:?}"
    );
}

#[test]
fn a_camera_that_is_not_there_degrades_to_one_view() {
    let r = run("c", None, usize::MAX, false, None, "");
    let f = &r.report.fusion;
    assert_eq!(r.report.camera_frames, vec![r.recorded_frames[0], 0]);
    assert_eq!(f.paired_frames, 0);
    let refused = r.report.camera_dropped_frames[0];
    assert_eq!(f.single_view_frames + f.stale_frames_dropped + refused, r.recorded_frames[0], "{:?}", r.report);
    let late: Vec<&HandPose> =
        r.poses.iter().filter(|p| (0.3..=r.cameras_end_s).contains(&session_time(&r, p))).collect();
    assert!(late.len() > 100);
    for w in r.poses.windows(2) {
        let show = |p: &HandPose| (p.sequence, session_time(&r, p), p.status, p.fusion_mode);
        assert!(w[1].capture_time_ns > w[0].capture_time_ns, "back in time: {:?} then {:?}", show(&w[0]), show(&w[1]));
    }
    // On a loaded machine a re-acquisition search can outlast `cameras.timeout_ms`: the one camera
    // then looks gone for a moment and the glove alone gives a pose, both cameras flagged (seen once,
    // at 0.81 s, on a 2-core VM). Rare, and every other pose is held to the one-view contract.
    let (imu_only, late): (Vec<&HandPose>, Vec<&HandPose>) =
        late.into_iter().partition(|p| p.mode() == Some(FusionMode::Imu));
    assert!(imu_only.len() * 20 <= late.len(), "{} IMU-only poses of {}", imu_only.len(), late.len());
    for p in &imu_only {
        let both = status::LEFT_CAMERA_MISSING | status::RIGHT_CAMERA_MISSING;
        assert_eq!(p.status & both, both, "{} s: {:#x}", session_time(&r, p), p.status);
    }
    for p in late {
        assert!(
            p.status & status::RIGHT_CAMERA_MISSING != 0 && p.status & status::LEFT_CAMERA_MISSING == 0,
            "{} s: {:#x}",
            session_time(&r, p),
            p.status
        );
        assert_eq!(p.cameras_used_mask, 0b01);
        // The committed models are not trained on single views: fingers yes, wrist not claimed.
        assert_eq!(p.status & status::WRIST_VALID, 0);
    }
}

#[test]
fn a_frame_waits_for_glove_reports_that_land_late() {
    let r = run("d", None, usize::MAX, true, Some(1.0), "");
    let f = &r.report.fusion;
    let exposure = r.stalled_frame_ns.expect("a frame after 1 s");
    // The frame arrived with the glove's newest sample 25 ms before its exposure (more than the
    // window's 20-ms reach): tracked at once it would have had no IMU window. It waited for the
    // held-back reports instead and was fused with them.
    assert!(f.imu_waits >= 1, "{f:?}");
    let pose = r.poses.iter().find(|p| p.capture_time_ns.abs_diff(exposure) < 1_000_000).expect("the frame's pose");
    assert_eq!(pose.fusion_mode, 0, "status {:#x}", pose.status);
    assert_eq!(pose.status & status::GLOVE_MISSING, 0, "status {:#x}", pose.status);
    // So were the frames around it (those before it waited, timed out and took a sample < 20 ms
    // old).
    let around: Vec<_> = r
        .poses
        .iter()
        .filter(|p| p.capture_time_ns.abs_diff(exposure) < 100_000_000)
        .map(|p| (session_time(&r, p), p.status, p.fusion_mode))
        .collect();
    assert!(around.iter().all(|&(_, status, mode)| status & status::GLOVE_MISSING == 0 && mode == 0), "{around:?}");
    assert_eq!(r.report.glove_connects, 1, "a stall is not a disconnect");
}

/// `[record]` (`avi-htd --record`): what the devices delivered, as delivered (corrupt reports
/// too), every published pose and the daemon's counters go into the file, and the file replays
/// through the daemon like any recording.
#[test]
fn a_live_run_records_what_the_devices_delivered_and_the_recording_replays() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("live.mcap");
    let r = run("rec", None, 29, true, None, &format!("[record]\npath = {path:?}\n"));
    let summary = r.report.record.as_ref().expect("a recording summary");
    assert_eq!((summary.dropped, &summary.error, summary.size_limit_reached), (0, &None, false), "{summary:?}");
    let glove = r.glove.lock().unwrap();
    let rec = Recording::open(&path).unwrap();
    let mut count = std::collections::BTreeMap::<String, u64>::new();
    let mut recorded_poses = Vec::new();
    for m in rec.messages().unwrap() {
        let m = m.unwrap();
        *count.entry(m.channel.topic.clone()).or_default() += 1;
        if m.channel.topic == topics::tracker_pose("right") {
            assert_eq!(m.channel.message_encoding, topics::POSE_ENCODING);
            recorded_poses.push(HandPose::from_bytes(&m.data).expect("a whole pose of this layout"));
        }
        if m.channel.topic == topics::DAEMON_STATUS {
            let status: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
            assert!(status["published"].is_u64(), "{status}");
        }
    }
    assert_eq!(count[topics::CALIBRATION], 1);
    assert_eq!(count[topics::GLOVE_INFO], glove.connects);
    assert_eq!(count[topics::GLOVE_HID], glove.next as u64, "every report read, the corrupt ones too");
    assert_eq!(count["/camera/left/image"], r.report.camera_frames[0]);
    assert_eq!(count["/camera/right/image"], r.report.camera_frames[1]);
    assert!(count[topics::DAEMON_STATUS] >= 1, "{count:?}");
    assert_eq!(recorded_poses, r.poses, "the recorded poses are the ones a subscriber received");
    assert_eq!(summary.messages, count.values().sum::<u64>() - 1, "the calibration is written at start");

    // The recording replays: the same frames and reports reach the pipeline, corrupt ones as
    // corrupt, and the replay tracks as the live run did.
    let config = replay_config(&path, "right", "replayed");
    let stop = Arc::new(AtomicBool::new(false));
    let replayed = avi_htd::daemon::run_replay(&config, Default::default(), stop, || {}).unwrap();
    assert_eq!(replayed.camera_frames, r.report.camera_frames);
    assert_eq!(replayed.glove_malformed_reports, r.report.glove_malformed_reports);
    let (live, again) = (r.report.fusion.published, replayed.fusion.published);
    assert!(again * 10 >= live * 9 && again <= live * 11 / 10, "{again} poses replayed, {live} live");
}

/// A recording that cannot be made stops the start, naming the file; one that reaches its size
/// limit stops recording (not tracking) and is still a whole file.
#[test]
fn a_recording_into_a_missing_folder_is_refused_and_one_at_its_limit_stops_whole() {
    let s = session();
    let text = "hand = \"right\"\n[record]\npath = \"/nonexistent-folder/live.mcap\"\n";
    let config = Config::from_toml(text, "test", &root()).unwrap();
    let (gloves, cameras) = absent_devices();
    let err = avi_htd::daemon::live::run_links(
        &config,
        s.calibration,
        gloves,
        cameras,
        Arc::new(HotplugCounters::default()),
        Arc::new(AtomicBool::new(false)),
        || {},
    )
    .map(|_| ())
    .unwrap_err()
    .to_string();
    assert!(err.contains("/nonexistent-folder/live.mcap"), "{err}");

    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("limited.mcap");
    let r = run("lim", None, usize::MAX, true, None, &format!("[record]\npath = {path:?}\nmax_mib = 1\n"));
    let summary = r.report.record.as_ref().unwrap();
    assert!(summary.size_limit_reached && summary.error.is_none(), "{summary:?}");
    assert!(summary.bytes >= 1 << 20 && summary.bytes < 2 << 20, "{summary:?}");
    let rec = Recording::open(&path).unwrap();
    let messages = rec.messages().unwrap().map(|m| m.unwrap()).count() as u64;
    assert_eq!(messages, summary.messages + 1, "the calibration and what was written before the limit");
    assert!(r.report.fusion.published > 150, "tracking went on: {:?}", r.report.fusion);
}

/// Two gloves on one bus, as `glove::hid::HidGloveConnector::for_side` sees them: each hand's
/// connector opens every glove and keeps the one whose device information says its side.
struct FakeBusConnector {
    side: GloveSide,
    /// In bus order (the right glove first, so that "the first glove found" would be wrong for
    /// the left hand).
    gloves: Vec<Arc<Mutex<GloveScript>>>,
}

impl GloveConnector for FakeBusConnector {
    fn connect(&mut self) -> Result<Box<dyn GloveLink>, LinkError> {
        let opened = self
            .gloves
            .iter()
            .enumerate()
            .map(|(i, g)| (format!("/dev/hidraw{i}"), FakeGloveConnector(g.clone()).connect()))
            .collect::<Vec<_>>();
        open_glove_of_side(self.side, opened).map(|(_, link)| link)
    }
}

/// `hand = "both"` on live devices: two gloves (each with its own serial, side and reports)
/// and the shared cameras of a two-hand session; each hand's connector finds its glove by its
/// side, and both hands are tracked from every frame, each on its own service. Recorded
/// (`--record`), each glove on its own side's channels, and the recording replays both hands.
#[test]
fn two_live_gloves_are_each_found_by_their_side_and_both_hands_tracked() {
    let dir = tempfile::tempdir().unwrap();
    let recorded = dir.path().join("two-gloves.mcap");
    let path = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("devices-two-hands.mcap");
    common::simulate_two_hand_session(&path, "bimanual_dealing_cards", avi_ht_sim::bimanual::HandsPresent::Both);
    let [left, right] =
        ["left", "right"].map(|side| load_session(&path, &topics::glove_info_of(side), &topics::glove_hid_of(side)));
    assert!(!left.info_report.is_empty() && !right.info_report.is_empty());
    assert_ne!(left.info_report, right.info_report, "each glove its own device information");
    let models = root().join("models");
    let prefix = format!("dev{}both", std::process::id());
    let text = format!(
        "hand = \"both\"\n[inference]\nfused_model = {:?}\nvision_model = {:?}\nimu_model = {:?}\n[publish]\nservice_prefix = \"{prefix}\"\n[record]\npath = {recorded:?}\n",
        models.join("avi_ht_ume.onnx"),
        models.join("umetrack_vision.onnx"),
        models.join("imu_tracker.onnx"),
    );
    let config = Config::from_toml(&text, "test", &root()).unwrap();
    let _serial = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let clock = Clock { start_ns: monotonic_ns() + 2_500_000_000, t0: left.t0.min(right.t0) };
    let scripts = [&right, &left]
        .map(|s| Arc::new(Mutex::new(GloveScript::idle(clock, s.info_report.clone(), s.reports.clone()))));
    let end_ns = clock.host(left.reports.last().unwrap().0.max(right.reports.last().unwrap().0));
    let recorded_frames: Vec<u64> = left.frames.iter().map(|f| f.len() as u64).collect();
    let cameras: Vec<Box<dyn CameraConnector>> = left
        .frames
        .into_iter()
        .zip(["/dev/video0", "/dev/video1"])
        .map(|(f, name)| {
            Box::new(FakeCameraConnector { clock, frames: Some(Arc::new(f)), name, end_ns }) as Box<dyn CameraConnector>
        })
        .collect();
    let gloves: Vec<Box<dyn GloveConnector>> = [GloveSide::Left, GloveSide::Right]
        .into_iter()
        .map(|side| Box::new(FakeBusConnector { side, gloves: scripts.to_vec() }) as Box<dyn GloveConnector>)
        .collect();
    let (done, collector) = collect_poses(&prefix, &[Hand::Left, Hand::Right]);
    let report = avi_htd::daemon::live::run_links(
        &config,
        left.calibration,
        gloves,
        cameras,
        Arc::new(HotplugCounters::default()),
        Arc::new(AtomicBool::new(false)),
        || {},
    )
    .unwrap();
    std::thread::sleep(Duration::from_millis(50));
    done.store(true, Ordering::Release);
    let poses = collector.join().unwrap();
    let other = report.other_hand.as_ref().expect("the right hand's part of the report");
    // Each glove connected once, to its own hand, and configured once.
    assert_eq!((report.glove_connects, other.glove_connects), (1, 1), "{report:?}");
    assert!(scripts.iter().all(|g| g.lock().unwrap().configured.len() == 1));
    assert_eq!(report.camera_frames, recorded_frames);
    for (k, hand_poses) in poses.iter().enumerate() {
        let fusion = if k == 0 { &report.fusion } else { &other.fusion };
        assert_eq!(fusion.published, hand_poses.len() as u64, "hand {k}");
        // A share, not a count: how many frames go stale depends on the machine's load.
        assert!(fusion.paired_frames >= recorded_frames[0] * 3 / 4, "hand {k}: {fusion:?}");
        assert!(hand_poses.iter().all(|p| p.hand_side as usize == k));
        for w in hand_poses.windows(2) {
            assert_eq!(w[1].sequence, w[0].sequence + 1);
        }
        // After the first IMU window, until the last frame: each hand with its glove.
        let t = |p: &HandPose| (p.capture_time_ns as f64 - clock.start_ns as f64) * 1e-9;
        let settled: Vec<&HandPose> = hand_poses.iter().filter(|p| (0.3..2.9).contains(&t(p))).collect();
        let missing = settled.iter().filter(|p| p.has(status::GLOVE_MISSING)).count();
        assert!(settled.len() > 120 && missing == 0, "hand {k}: {missing} of {} without a glove", settled.len());
    }

    // The recording: each glove's device information and every report it streamed on its own
    // side's channels (none on the one-glove ones), both hands' poses, a two-hand calibration.
    let summary = report.record.as_ref().expect("a recording summary");
    assert_eq!((summary.dropped, &summary.error), (0, &None), "{summary:?}");
    let rec = Recording::open(&recorded).unwrap();
    let mut count = std::collections::BTreeMap::<String, u64>::new();
    let mut recorded_poses: [Vec<HandPose>; 2] = Default::default();
    for m in rec.messages().unwrap() {
        let m = m.unwrap();
        *count.entry(m.channel.topic.clone()).or_default() += 1;
        if m.channel.topic == topics::CALIBRATION {
            let c: avi_ht_core::recording::CalibrationMessage = serde_json::from_slice(&m.data).unwrap();
            assert_eq!((c.hand_side, c.other_hand_side), (HandSide::Left, Some(HandSide::Right)));
        }
        for (k, side) in ["left", "right"].into_iter().enumerate() {
            if m.channel.topic == topics::tracker_pose(side) {
                recorded_poses[k].push(HandPose::from_bytes(&m.data).unwrap());
            }
        }
    }
    assert!(!count.contains_key(topics::GLOVE_HID) && !count.contains_key(topics::GLOVE_INFO), "{count:?}");
    // `scripts` is in bus order: the right glove first.
    for (side, script) in ["right", "left"].into_iter().zip(&scripts) {
        let streamed = script.lock().unwrap().next as u64;
        assert!(streamed > 500, "{side}: {streamed}");
        assert_eq!(count[&topics::glove_hid_of(side)], streamed, "{side}: every report read: {count:?}");
        assert_eq!(count[&topics::glove_info_of(side)], 1, "{side}: {count:?}");
    }
    assert_eq!(recorded_poses[..], poses[..], "the recorded poses are the ones the subscribers received");

    // It replays as a two-hand recording: both hands, each from its own glove.
    let config = replay_config(&recorded, "both", "bothreplayed");
    let replayed =
        avi_htd::daemon::run_replay(&config, Default::default(), Arc::new(AtomicBool::new(false)), || {}).unwrap();
    let replayed_other = replayed.other_hand.as_ref().expect("the right hand replayed");
    assert_eq!(replayed.camera_frames, report.camera_frames);
    assert_eq!((replayed.glove_connects, replayed_other.glove_connects), (1, 1), "{replayed:?}");
    for (live, again) in [(&report.fusion, &replayed.fusion), (&other.fusion, &replayed_other.fusion)] {
        assert!(again.published * 10 >= live.published * 9, "{} replayed, {} live", again.published, live.published);
        assert!(
            again.imu_samples * 10 >= live.imu_samples * 9,
            "{} replayed, {} live",
            again.imu_samples,
            live.imu_samples
        );
    }
}

/// A lossless replay of `recording` tracking `hand` with the committed models, publishing on
/// a prefix of this process and `name`.
fn replay_config(recording: &std::path::Path, hand: &str, name: &str) -> Config {
    let models = root().join("models");
    let text = format!(
        "hand = {hand:?}\n[source]\nkind = \"replay\"\nrecording = {recording:?}\npace = \"fast\"\n\
         [inference]\nfused_model = {:?}\nvision_model = {:?}\nimu_model = {:?}\n\
         [publish]\nservice_prefix = \"dev{}{name}\"\n",
        models.join("avi_ht_ume.onnx"),
        models.join("umetrack_vision.onnx"),
        models.join("imu_tracker.onnx"),
        std::process::id(),
    );
    Config::from_toml(&text, "test", &root()).unwrap()
}

/// Receives every pose of `hands` on `prefix` on a thread of its own (iceoryx2 ports stay on the
/// thread that made them), subscribed before this returns, until `done` is set: then the poses,
/// by hand in `hands`' order.
fn collect_poses(prefix: &str, hands: &[Hand]) -> (Arc<AtomicBool>, std::thread::JoinHandle<Vec<Vec<HandPose>>>) {
    let done = Arc::new(AtomicBool::new(false));
    let (subscribed_tx, subscribed) = std::sync::mpsc::channel();
    let collector = {
        let (done, prefix, hands) = (done.clone(), prefix.to_string(), hands.to_vec());
        std::thread::spawn(move || {
            let subscribers: Vec<PoseSubscriber> =
                hands.iter().map(|&h| PoseSubscriber::open(&prefix, h).unwrap()).collect();
            subscribed_tx.send(()).unwrap();
            let mut poses = vec![Vec::new(); subscribers.len()];
            loop {
                let finished = done.load(Ordering::Acquire);
                for (s, out) in subscribers.iter().zip(poses.iter_mut()) {
                    while let Some(p) = s.try_receive().unwrap() {
                        out.push(p);
                    }
                }
                if finished {
                    return poses;
                }
                std::thread::sleep(Duration::from_micros(500));
            }
        })
    };
    subscribed.recv().unwrap();
    (done, collector)
}

/// `avi-htd --record FILE --no-tracking` (`avi-ht record`): the devices through the same
/// drivers and threads, no model loaded, nothing published. Every report (corrupt ones too) and
/// frame is in the file, which replays through the daemon and exports for Foxglove with every
/// image, the glove's IMU readings and the rig decoded in the official schemas.
#[test]
fn a_recording_without_tracking_holds_what_the_devices_delivered_replays_and_opens_in_foxglove() {
    use foxglove::Decode;
    use foxglove::schemas::{CameraCalibration, FrameTransforms, RawImage};

    let _serial = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("devices.mcap");
    let s = session();
    // No models in the config: recording loads none.
    let text = format!("hand = \"right\"\n[record]\npath = {path:?}\n");
    let config = Config::from_toml(&text, "test", &root()).unwrap();
    let clock = Clock { start_ns: monotonic_ns() + 200_000_000, t0: s.t0 };
    let mut script = GloveScript::idle(clock, s.info_report.clone(), s.reports.clone());
    script.corrupt_every = 31;
    let glove = Arc::new(Mutex::new(script));
    let end_ns = clock.host(s.reports.last().unwrap().0);
    let recorded_frames: Vec<usize> = s.frames.iter().map(Vec::len).collect();
    let cameras: Vec<Box<dyn CameraConnector>> = s
        .frames
        .into_iter()
        .zip(["/dev/video0", "/dev/video1"])
        .map(|(f, name)| {
            Box::new(FakeCameraConnector { clock, frames: Some(Arc::new(f)), name, end_ns }) as Box<dyn CameraConnector>
        })
        .collect();
    let report = avi_htd::daemon::live::record_links(
        &config,
        s.calibration,
        vec![Box::new(FakeGloveConnector(glove.clone()))],
        cameras,
        Arc::new(HotplugCounters::default()),
        Arc::new(AtomicBool::new(false)),
        || {},
    )
    .unwrap();
    let r = &report.record;
    assert_eq!((r.dropped, &r.error, r.size_limit_reached), (0, &None, false), "{report:?}");
    let glove = glove.lock().unwrap();
    assert_eq!(report.camera_frames, recorded_frames.iter().map(|&n| n as u64).collect::<Vec<_>>());
    assert_eq!(report.glove_reports, vec![glove.next as u64]);
    assert!(report.glove_malformed_reports[0] >= glove.corrupted, "{report:?}");
    let rec = Recording::open(&path).unwrap();
    let mut count = std::collections::BTreeMap::<String, u64>::new();
    for m in rec.messages().unwrap() {
        *count.entry(m.unwrap().channel.topic.clone()).or_default() += 1;
    }
    assert_eq!(count[topics::CALIBRATION], 1);
    assert_eq!(count[topics::GLOVE_INFO], glove.connects);
    assert_eq!(count[topics::GLOVE_HID], glove.next as u64, "every report read, the corrupt ones too");
    assert_eq!(count["/camera/left/image"], recorded_frames[0] as u64);
    assert_eq!(count["/camera/right/image"], recorded_frames[1] as u64);
    assert!(!count.keys().any(|t| t.starts_with("/tracker/")), "nothing tracked: {count:?}");
    assert!(count[topics::DAEMON_STATUS] >= 1, "{count:?}");

    // It replays: every frame and report reaches the pipeline, which tracks them.
    let stop = Arc::new(AtomicBool::new(false));
    let replayed =
        avi_htd::daemon::run_replay(&replay_config(&path, "right", "norec"), Default::default(), stop, || {}).unwrap();
    assert_eq!(replayed.camera_frames, report.camera_frames);
    assert_eq!(replayed.glove_malformed_reports, report.glove_malformed_reports[0]);
    assert!(replayed.fusion.published as usize >= recorded_frames[0] * 9 / 10, "{:?}", replayed.fusion);

    // And it opens in Foxglove: every frame an image, each whole sample 12 IMU readings.
    let out = dir.path().join("devices.foxglove.mcap");
    let summary = avi_ht_tools::foxglove::export(&path, &out, Default::default()).unwrap();
    assert_eq!(summary.messages["/foxglove/camera/left/image"], recorded_frames[0] as u64);
    assert!(summary.messages["/foxglove/glove/imu/hand_back"] * 3 + 3 >= glove.next as u64 - glove.corrupted * 3);
    // Every channel of ours in Foxglove's schemas decodes: protobuf ones with the official
    // definitions, JSON ones as JSON.
    let exported = Recording::open(&out).unwrap();
    let (mut images, mut transforms, mut decoded) = (0, 0, std::collections::BTreeMap::<String, u64>::new());
    for m in exported.messages().unwrap() {
        let m = m.unwrap();
        let topic = m.channel.topic.as_str();
        if !topic.starts_with("/foxglove/") {
            continue;
        }
        let schema = m.channel.schema.as_ref().map(|s| s.name.as_str()).unwrap_or_default();
        match schema {
            "foxglove.RawImage" => {
                let image = RawImage::decode(&m.data[..]).unwrap();
                assert_eq!(
                    (image.encoding.as_str(), image.data.len()),
                    ("mono8", (image.width * image.height) as usize)
                );
                images += u64::from(topic == "/foxglove/camera/right/image");
            }
            "foxglove.FrameTransforms" => {
                assert_eq!(FrameTransforms::decode(&m.data[..]).unwrap().transforms.len(), 2);
                transforms += 1;
            }
            "foxglove.CameraCalibration" => {
                let c = CameraCalibration::decode(&m.data[..]).unwrap();
                assert_eq!((c.distortion_model.as_str(), c.k.len()), ("kannala_brandt", 9));
            }
            _ => {
                assert_eq!(m.channel.message_encoding, "json", "{topic}: schema {schema}");
                let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
                assert!(v["accel_mps2"]["z"].is_f64() && v["gyro_radps"]["x"].is_f64(), "{topic}: {v}");
            }
        }
        *decoded.entry(topic.to_string()).or_default() += 1;
    }
    assert_eq!(images, recorded_frames[1] as u64);
    assert!(transforms >= 1);
    assert_eq!(decoded.keys().filter(|t| t.contains("/imu/")).count(), 12, "a channel per sensor: {decoded:?}");
    assert!(decoded.contains_key("/foxglove/camera/left/calibration"), "{decoded:?}");
}

/// Recording without tracking needs a file to record into.
#[test]
fn recording_without_tracking_and_without_a_file_is_refused() {
    let s = session();
    let config = Config::from_toml("hand = \"right\"\n", "test", &root()).unwrap();
    let (gloves, cameras) = absent_devices();
    let err = avi_htd::daemon::live::record_links(
        &config,
        s.calibration,
        gloves,
        cameras,
        Arc::new(HotplugCounters::default()),
        Arc::new(AtomicBool::new(false)),
        || {},
    )
    .map(|_| ())
    .unwrap_err()
    .to_string();
    assert!(err.contains("--record FILE"), "{err}");
}

/// A glove with nothing to send and two cameras that are not there: for the refusals that come
/// before any device opens.
fn absent_devices() -> (Vec<Box<dyn GloveConnector>>, Vec<Box<dyn CameraConnector>>) {
    let clock = Clock { start_ns: 0, t0: 0 };
    let glove = GloveScript::idle(clock, Vec::new(), Vec::new());
    let cameras = (0..2)
        .map(|_| {
            Box::new(FakeCameraConnector { clock, frames: None, name: "/dev/video9", end_ns: 0 })
                as Box<dyn CameraConnector>
        })
        .collect();
    (vec![Box::new(FakeGloveConnector(Arc::new(Mutex::new(glove))))], cameras)
}
