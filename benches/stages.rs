//! Per-stage costs of the per-frame path: glove report parsing, IMU features, the ring hand-off,
//! the camera frame copy, crops, the EKF, one whole tracked frame (crops, ONNX Runtime, forward
//! kinematics) with and without the hand detector checking it, the detector alone, publishing
//! over iceoryx2, and the simulator's frame rendering.
//! Run: `cargo bench --bench stages`.

use std::hint::black_box;

use avi_ht_client::{Hand, HandPose};
use avi_ht_core::camera::CameraRig;
use avi_ht_core::crop::{CROP_PIXELS, CropCamera, hand_points};
use avi_ht_core::detection::downsample_for_detector;
use avi_ht_core::features::ImuSample;
use avi_ht_core::features::{ImuFeatureBuilder, ImuScales, ImuStream, ImuWindow};
use avi_ht_core::glove::GloveCalibration;
use avi_ht_core::hand::default_left_hand;
use avi_ht_core::ring::ring;
use avi_ht_drivers::glove::Reassembler;
use avi_ht_sim::session::{SessionConfig, SimSession};
use avi_ht_tools::dataset::SIM_GLOVE_FIXED_LATENCY_NS;
use avi_htd::daemon::publish::PosePublisher;
use avi_htd::fusion::ekf::{EkfFrame, EkfSettings, FingerEkf, STATE};
use avi_htd::inference::detector::DetectorModel;
use avi_htd::inference::{ContractModel, InferenceSettings, load_runtime};
use avi_htd::sources::camera_ingest::FrameMeta;
use avi_htd::sources::{CameraFrame, CameraIngest};
use avi_htd::tracker::{FrameInput, Models, Tracker, TrackerCalibration, TrackerSettings};
use criterion::{Criterion, criterion_group, criterion_main};

fn session() -> SimSession {
    let glove = GloveCalibration::default_for(&default_left_hand());
    SimSession::new(SessionConfig::new(0, 1, 0, 4.0), &CameraRig::default_rig(), &glove).expect("valid session")
}

fn stages(c: &mut Criterion) {
    let s = session();
    let (reports, _) = s.glove_reports();

    c.bench_function("glove: reassemble one 12-sensor sample (3 reports)", |b| {
        let mut r = Reassembler::new();
        let mut i = 0;
        b.iter(|| {
            let mut out = None;
            for _ in 0..3 {
                let rep = &reports[i % reports.len()];
                out = r.push(black_box(&rep.bytes), rep.host_receive_ns).or(out);
                i += 1;
            }
            if i >= reports.len() - 3 {
                r = Reassembler::new();
                i = 0;
            }
            out
        })
    });

    // Samples ready for the feature stage.
    let mut stream = ImuStream::new(ImuScales::new(&s.device_info(), &s.glove), SIM_GLOVE_FIXED_LATENCY_NS);
    let samples: Vec<_> = reports.iter().filter_map(|r| stream.push_report(&r.bytes, r.host_receive_ns)).collect();
    c.bench_function("features: push one sample through 12 orientation filters", |b| {
        let mut builder = ImuFeatureBuilder::new(&s.glove, s.config.side);
        let mut i = 0;
        b.iter(|| {
            builder.push(black_box(&samples[i % samples.len()]));
            i += 1;
        })
    });
    let mut builder = ImuFeatureBuilder::new(&s.glove, s.config.side);
    for x in &samples[..400] {
        builder.push(x);
    }
    let frame_time = samples[390].host_time_ns;
    c.bench_function("features: build the 14x23x3 window for a frame", |b| {
        let mut w = ImuWindow::default();
        b.iter(|| builder.window(black_box(frame_time), 0, &mut w))
    });

    let timing = s.frame_timings()[120];
    let frame = s.render_frame(&timing);
    let state = s.motion.state_at(timing.exposure_s);
    let rig_from_wrist = state.world_from_rig.inverse() * state.world_from_wrist;
    let camera = &s.cameras.rig.cameras[0];
    let camera_from_rig = camera.rig_from_camera().inverse();
    c.bench_function("crop: plan one view from a pose", |b| {
        b.iter(|| {
            let points = hand_points(&s.model, &state.angles, rig_from_wrist, s.config.side)
                .map(|p| camera_from_rig.transform_point3(p));
            CropCamera::plan(camera, black_box(&points), s.config.side)
        })
    });
    let points = hand_points(&s.model, &state.angles, rig_from_wrist, s.config.side)
        .map(|p| camera_from_rig.transform_point3(p));
    let plan = CropCamera::plan(camera, &points, s.config.side).expect("hand in view");
    c.bench_function("crop: resample one 96x96 view from the fisheye image", |b| {
        let mut out = [0f32; CROP_PIXELS];
        b.iter(|| plan.sample(camera, black_box(&frame.images[0]), &mut out))
    });

    let model = default_left_hand();
    let glove = GloveCalibration::default_for(&model);
    let mut ekf = FingerEkf::new(&model, &glove, EkfSettings::default());
    let mut window = ImuWindow::default();
    builder.window(frame_time, 0, &mut window).expect("window");
    let imu_window = window.features;
    let imu_valid = [true; avi_ht_core::glove::NUM_SENSORS];
    let vision = state.angles;
    let mut t = 0.0;
    c.bench_function("fusion: one EKF frame (vision + 11 gravity measurements)", |b| {
        b.iter(|| {
            t += 1.0 / 60.0;
            ekf.step(&EkfFrame {
                time_s: t,
                vision_angles: black_box(&vision),
                vision_var: &[0.01; STATE],
                imu_window: &imu_window,
                imu_valid: &imu_valid,
            })
        })
    });

    daemon_stages(c, &s, &samples, &frame.images, timing.exposure_ns);

    let mut group = c.benchmark_group("simulator");
    group.sample_size(20);
    group
        .bench_function("render one stereo frame with ground truth", |b| b.iter(|| s.render_frame(black_box(&timing))));
    group.finish();
}

/// The daemon's own stages, on one rendered stereo frame and the session's IMU samples.
fn daemon_stages(c: &mut Criterion, s: &SimSession, samples: &[ImuSample], images: &[Vec<u8>], exposure_ns: u64) {
    let (mut tx, mut rx) = ring(512, || samples[0]);
    c.bench_function("ring: hand one IMU sample from the glove thread to the fusion thread", |b| {
        let mut i = 0;
        b.iter(|| {
            tx.try_push_with(|slot| *slot = samples[i % samples.len()]);
            i += 1;
            let got = rx.front().map(|x| x.sequence);
            rx.pop();
            got
        })
    });

    let camera = &s.cameras.rig.cameras[0];
    let (w, h) = (camera.width, camera.height);
    let (ctx, mut crx) = ring(4, || CameraFrame::with_capacity(w, h));
    let mut ingest = CameraIngest::new(w, h, 7_000_000, ctx, false);
    c.bench_function("camera: copy one 640x512 frame into its ring slot (and release it)", |b| {
        b.iter(|| {
            let meta =
                FrameMeta { sequence: 0, device_exposure_mid_ns: None, receive_ns: 1, width: w, height: h, stride: w };
            ingest.push_frame(meta, black_box(&images[0]));
            crx.pop();
        })
    });

    let env = load_runtime(None).expect("ONNX Runtime (run scripts/fetch-onnxruntime)");
    let models_dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("models");
    let load =
        |name: &str| ContractModel::load(&env, &models_dir.join(name), InferenceSettings::default()).expect(name);
    // A tracker with the committed models and the session's calibration.
    let new_tracker = || {
        let models = Models {
            fused: Some(load("avi_ht_ume.onnx")),
            vision: Some(load("umetrack_vision.onnx")),
            imu: Some(load("imu_tracker.onnx")),
        };
        let calibration = TrackerCalibration {
            rig: s.cameras.rig.clone(),
            glove: s.glove.clone(),
            hand: s.model.clone(),
            side: s.config.side,
        };
        Tracker::new(calibration, models, TrackerSettings::default()).expect("tracker")
    };
    let mut tracker = new_tracker();
    let mut builder = ImuFeatureBuilder::new(&s.glove, s.config.side);
    // Samples up to the frame, so its IMU window exists.
    for x in samples.iter().take_while(|x| x.host_time_ns <= exposure_ns + 5_000_000) {
        builder.push(x);
    }
    let frames: Vec<CameraFrame> = images
        .iter()
        .map(|img| {
            let mut f = CameraFrame::with_capacity(w, h);
            f.pixels.copy_from_slice(img);
            f.exposure_mid_ns = exposure_ns;
            f.receive_ns = exposure_ns + 7_000_000;
            f
        })
        .collect();
    let input = FrameInput {
        views: [Some(&frames[0]), Some(&frames[1])],
        capture_ns: exposure_ns,
        receive_ns: exposure_ns,
        gravity_in_rig: None,
        world_from_rig: None,
        detections: None,
    };
    let mut pose = HandPose::empty();
    // The first call searches for the hand (re-acquisition); later ones track from the prior.
    tracker.track(&input, &builder, true, &mut pose).expect("tracks");
    c.bench_function("tracker: one stereo frame, AVI-HT mode (window, 2 crops, ONNX Runtime, FK)", |b| {
        b.iter(|| tracker.track(black_box(&input), &builder, true, &mut pose))
    });

    // The same frame with the hand detector checking the track (the daemon's default), side by
    // side with the run above; and the detector alone (both views downsampled and run).
    let detector = || {
        DetectorModel::load(&env, &models_dir.join("hand_detector.onnx"), InferenceSettings::default())
            .expect("detector")
    };
    let mut checked = new_tracker().with_detector(detector());
    checked.track(&input, &builder, true, &mut pose).expect("tracks");
    c.bench_function("tracker: the same frame, the hand detector checking the track", |b| {
        b.iter(|| checked.track(black_box(&input), &builder, true, &mut pose))
    });
    // Said, so a reader knows the figure above is a checked track and not a re-acquisition per frame.
    eprintln!(
        "tracker with the detector: {} detector runs, {} tracks dropped as wrong, {} acquisitions",
        checked.detections, checked.wrong_tracks, checked.acquisitions
    );
    // Two hands' trackers on one frame (`hand = "both"`): one after the other, and at once with
    // the second on a scoped thread started for the frame, as the fusion loop runs them
    // (`daemon::fusion::track_in_parallel`); and what starting and joining that thread costs.
    let mut second = new_tracker();
    let mut second_pose = HandPose::empty();
    second.track(&input, &builder, true, &mut second_pose).expect("tracks");
    c.bench_function("two hands: both trackers on one frame, one after the other", |b| {
        b.iter(|| {
            let first = tracker.track(black_box(&input), &builder, true, &mut pose);
            (first, second.track(black_box(&input), &builder, true, &mut second_pose))
        })
    });
    c.bench_function("two hands: both trackers on one frame, the second on a scoped thread", |b| {
        b.iter(|| {
            std::thread::scope(|scope| {
                let other = scope.spawn(|| second.track(black_box(&input), &builder, true, &mut second_pose));
                let first = tracker.track(black_box(&input), &builder, true, &mut pose);
                (first, other.join().expect("tracks"))
            })
        })
    });
    c.bench_function("two hands: start and join a scoped thread (nothing on it)", |b| {
        b.iter(|| std::thread::scope(|scope| scope.spawn(|| black_box(1)).join().expect("joins")))
    });

    let mut alone = detector();
    c.bench_function("detector: downsample both views and run the hand detector", |b| {
        b.iter(|| {
            for (v, frame) in frames.iter().enumerate() {
                downsample_for_detector(&frame.pixels, w as usize, h as usize, alone.input_mut(v)).expect("640x512");
            }
            alone.run().expect("runs").len()
        })
    });

    let mut publisher = PosePublisher::new(&format!("bench{}", std::process::id()), Hand::Right).expect("publisher");
    c.bench_function("publish: one pose over iceoryx2 (loan, write, send, notify)", |b| {
        b.iter(|| publisher.publish(black_box(&mut pose)))
    });
}

criterion_group!(benches, stages);
criterion_main!(benches);
