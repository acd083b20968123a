//! The per-frame path allocates nothing in steady state, except one small block inside
//! iceoryx2. A counting global allocator counts every Rust allocation made on this test's thread
//! while it is armed; the glove and camera ingest (bytes into the rings), the fusion loop
//! (pairing, IMU window, crops, ONNX Runtime through its C API, forward kinematics) and
//! publishing then run for many frames of a simulated session.
//!
//! iceoryx2 0.10.0's `Publisher::loan_uninit` allocates the sample's shared state (an `Rc`, 48
//! bytes) on every loan; its public API has no way around it. The test measures that on its own
//! and requires every frame to allocate exactly that much and nothing else. (ONNX Runtime's own
//! C++ heap use is not seen by a Rust allocator.)
//!
//! One hand. With two hands and `inference.hands_in_parallel` the second hand's tracker runs on
//! a thread started for each frame, which allocates (its stack and handle;
//! `daemon::fusion::track_in_parallel` says why, BENCHMARKS.md "Two hands" what it costs).

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicU64, Ordering};

use avi_ht_client::{Hand, PoseSubscriber};
use avi_ht_core::camera::CameraRig;
use avi_ht_core::features::{ImuFeatureBuilder, ImuSample, ReceivedHeadPose};
use avi_ht_core::glove::GloveCalibration;
use avi_ht_core::hand::default_left_hand;
use avi_ht_core::ring::ring;
use avi_ht_sim::session::{SessionConfig, SimSession};
use avi_htd::daemon::fusion::{FusionLoop, FusionSettings};
use avi_htd::daemon::publish::PosePublisher;
use avi_htd::inference::{ContractModel, InferenceSettings, load_runtime};
use avi_htd::sources::camera_ingest::FrameMeta;
use avi_htd::sources::{CameraFrame, CameraIngest, GloveIngest};
use avi_htd::tracker::{Models, Tracker, TrackerCalibration, TrackerSettings};

struct Counting;

thread_local! {
    // const-initialised and without a destructor: reading it never allocates.
    static ARMED: Cell<bool> = const { Cell::new(false) };
}
static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if ARMED.with(Cell::get) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if ARMED.with(Cell::get) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn counted<R>(f: impl FnOnce() -> R) -> (R, u64) {
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    ARMED.with(|a| a.set(true));
    let r = f();
    ARMED.with(|a| a.set(false));
    (r, ALLOCATIONS.load(Ordering::Relaxed) - before)
}

#[test]
fn steady_state_frames_allocate_nothing_but_the_iceoryx2_sample_handle() {
    let glove = GloveCalibration::default_for(&default_left_hand());
    let s = SimSession::new(SessionConfig::new(3, 5, 0, 2.5), &CameraRig::default_rig(), &glove).unwrap();
    let (reports, _) = s.glove_reports();
    let timings = s.frame_timings();
    let frames: Vec<_> = timings.iter().map(|t| (t.exposure_ns, t.arrival_ns, s.render_frame(t).images)).collect();

    let env = load_runtime(None).expect("ONNX Runtime (scripts/fetch-onnxruntime)");
    let models_dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("models");
    let load = |n: &str| Some(ContractModel::load(&env, &models_dir.join(n), InferenceSettings::default()).unwrap());
    let models =
        Models { fused: load("avi_ht_ume.onnx"), vision: load("umetrack_vision.onnx"), imu: load("imu_tracker.onnx") };
    let calibration = TrackerCalibration {
        rig: s.cameras.rig.clone(),
        glove: s.glove.clone(),
        hand: s.model.clone(),
        side: s.config.side,
    };
    let tracker = Tracker::new(calibration, models, TrackerSettings::default()).unwrap();
    let (imu_tx, imu_rx) = ring(512, ImuSample::zeroed);
    let mut glove_in = GloveIngest::new(s.glove.clone(), s.config.side, 930_000, imu_tx, true);
    glove_in.connect(&s.device_info().encode()).unwrap();
    let camera = &s.cameras.rig.cameras[0];
    let (w, h) = (camera.width, camera.height);
    let mut cameras_in = Vec::new();
    let mut consumers = Vec::new();
    for _ in 0..2 {
        let (tx, rx) = ring(4, || CameraFrame::with_capacity(w, h));
        cameras_in.push(CameraIngest::new(w, h, 7_000_000, tx, true));
        consumers.push(rx);
    }
    let prefix = format!("alloc{}", std::process::id());
    let subscriber = PoseSubscriber::open(&prefix, Hand::Right).unwrap();
    let publisher = PosePublisher::new(&prefix, Hand::Right).unwrap();
    let settings = FusionSettings {
        lossless: true,
        pair_tolerance_ns: 2_000_000,
        camera_timeout_ns: 100_000_000,
        glove_timeout_ns: 100_000_000,
        imu_only_period_ns: 16_666_667,
        glove_rate_poses: false,
        hands_in_parallel: true,
        glove_poses_while_tracking: true,
    };
    let status = glove_in.status.clone();
    // The head tracker's poses go through their ring too (the fused model may read them).
    let head_poses = s.head_poses();
    let (mut head_tx, head_rx) = ring(64, ReceivedHeadPose::empty);
    let mut fusion = FusionLoop::new(
        imu_rx,
        consumers,
        head_rx,
        ImuFeatureBuilder::new(&s.glove, s.config.side),
        tracker,
        publisher,
        status,
        settings,
    );

    // Everything that arrived up to each frame's arrival goes in, then the loop runs: what the
    // driver threads and the fusion thread do, on one thread so the count is exact.
    let mut next_report = 0;
    let mut next_pose = 0;
    let mut per_frame = Vec::new();
    let mut received = 0;
    for (k, (exposure_ns, arrival_ns, images)) in frames.iter().enumerate() {
        let (_, n) = counted(|| {
            while next_report < reports.len() && reports[next_report].host_receive_ns <= *arrival_ns {
                glove_in.push_report(&reports[next_report].bytes, reports[next_report].host_receive_ns);
                next_report += 1;
            }
            while next_pose < head_poses.len() && head_poses[next_pose].arrival_ns <= *arrival_ns {
                let p = &head_poses[next_pose];
                let item = ReceivedHeadPose { receive_ns: p.arrival_ns, pose: p.pose };
                assert!(head_tx.try_push_with(|slot| *slot = item), "the fusion loop drains the head poses");
                next_pose += 1;
            }
            for (c, image) in cameras_in.iter_mut().zip(images) {
                let meta = FrameMeta {
                    sequence: k as u32,
                    device_exposure_mid_ns: Some(*exposure_ns),
                    receive_ns: *arrival_ns,
                    width: w,
                    height: h,
                    stride: w,
                };
                c.push_frame(meta, image);
            }
            while fusion.step() {}
        });
        per_frame.push(n);
        while subscriber.try_receive().unwrap().is_some() {
            received += 1;
        }
    }
    let stats = fusion.stats();
    assert_eq!(stats.paired_frames as usize, frames.len(), "{stats:?}");
    assert_eq!(received, frames.len(), "every pose published and received");
    assert!(stats.acquisitions >= 1);

    // iceoryx2's own allocation per published sample, measured alone.
    let mut pose = avi_ht_client::HandPose::empty();
    let (_, per_publish) = counted(|| {
        for _ in 0..10 {
            fusion.publisher_mut().publish(&mut pose).unwrap();
        }
    });
    assert_eq!(per_publish % 10, 0, "{per_publish} allocations in 10 publishes");
    let per_publish = per_publish / 10;
    assert!(per_publish <= 1, "iceoryx2 allocates {per_publish} blocks per sample");
    eprintln!("iceoryx2 loan: {per_publish} allocation(s) per published pose");

    // The first frames build the IMU history and search for the hand; after that, one pose
    // per frame and nothing else.
    let allocating: Vec<(usize, u64)> =
        per_frame.iter().enumerate().skip(30).filter(|(_, n)| **n != per_publish).map(|(i, n)| (i, *n)).collect();
    assert!(
        allocating.is_empty(),
        "frames that allocated other than the iceoryx2 loan (frame, allocations): {allocating:?}; first 30: {:?}",
        &per_frame[..30]
    );
}
