//! Per-stage costs of what exists so far: glove report parsing, IMU features, crops, the EKF
//! fusion baseline, and the simulator's frame rendering. Run: `cargo bench --bench stages`.

use std::hint::black_box;

use avi_ht::camera::CameraRig;
use avi_ht::crop::{CROP_PIXELS, CropCamera, hand_points};
use avi_ht::dataset::SIM_GLOVE_FIXED_LATENCY_NS;
use avi_ht::features::{ImuFeatureBuilder, ImuScales, ImuStream, ImuWindow};
use avi_ht::fusion::ekf::{EkfFrame, EkfSettings, FingerEkf, STATE};
use avi_ht::glove::GloveCalibration;
use avi_ht::hand::default_left_hand;
use avi_ht::sim::session::{SessionConfig, SimSession};
use avi_ht_drivers::glove::Reassembler;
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
    let imu_valid = [true; avi_ht::glove::NUM_SENSORS];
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

    let mut group = c.benchmark_group("simulator");
    group.sample_size(20);
    group
        .bench_function("render one stereo frame with ground truth", |b| b.iter(|| s.render_frame(black_box(&timing))));
    group.finish();
}

criterion_group!(benches, stages);
criterion_main!(benches);
