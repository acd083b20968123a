//! The IMU feature window: gravity accuracy on simulated motion, layout, alignment, gaps,
//! faults and handedness.

use avi_ht_core::camera::CameraRig;
use avi_ht_core::features::{FEATURES, ImuFeatureBuilder, ImuScales, ImuStream, ImuWindow, WINDOW_LEN, WindowError};
use avi_ht_core::glove::GloveCalibration;
use avi_ht_core::hand::{HandSide, default_left_hand};
use avi_ht_sim::imu::{GRAVITY_IN_WORLD, sensor_poses, true_imu};
use avi_ht_sim::session::{SessionConfig, SimSession};
use avi_ht_tools::dataset::SIM_GLOVE_FIXED_LATENCY_NS;
use glam::{DVec3, Vec3};

fn session(activity: usize, seconds: f64, side: HandSide, tweak: impl FnOnce(&mut SessionConfig)) -> SimSession {
    let glove = GloveCalibration::default_for(&default_left_hand());
    let mut config = SessionConfig::new(activity, 2, 0, seconds);
    config.side = side;
    tweak(&mut config);
    SimSession::new(config, &CameraRig::default_rig(), &glove).unwrap()
}

/// Windows for every 6th camera frame after `warmup_s`, built exactly as the dataset does.
fn windows(s: &SimSession, warmup_s: f64) -> Vec<(f64, Result<ImuWindow, WindowError>)> {
    let (reports, _) = s.glove_reports();
    let mut stream = ImuStream::new(ImuScales::new(&s.device_info(), &s.glove), SIM_GLOVE_FIXED_LATENCY_NS);
    let mut builder = ImuFeatureBuilder::new(&s.glove, s.config.side);
    let mut next = 0;
    let mut out = Vec::new();
    for t in s.frame_timings().iter().step_by(6).filter(|t| t.exposure_s > warmup_s) {
        while next < reports.len() && reports[next].host_receive_ns <= t.arrival_ns {
            if let Some(sample) = stream.push_report(&reports[next].bytes, reports[next].host_receive_ns) {
                builder.push(&sample);
            }
            next += 1;
        }
        let mut w = ImuWindow::default();
        out.push((t.exposure_s, builder.window(t.exposure_ns, 0, &mut w).map(|_| w)));
    }
    out
}

fn canonical(side: HandSide, v: DVec3) -> DVec3 {
    if side == HandSide::Right { DVec3::new(-v.x, v.y, v.z) } else { v }
}

#[test]
fn gravity_directions_track_the_truth_on_simulated_motion() {
    for (activity, side) in [(0, HandSide::Right), (4, HandSide::Left), (9, HandSide::Right)] {
        let s = session(activity, 20.0, side, |_| {});
        let mut errors_deg = Vec::new();
        let mut per_sensor = vec![Vec::new(); 12];
        for (t, w) in windows(&s, 3.0) {
            let w = w.unwrap();
            let poses = sensor_poses(&s.motion, &s.glove, t);
            for i in 0..12 {
                let truth = canonical(side, poses[i].matrix3.transpose() * GRAVITY_IN_WORLD.normalize());
                let est = Vec3::from_array(w.features[WINDOW_LEN - 1][i]).as_dvec3();
                errors_deg.push(est.angle_between(truth).to_degrees());
                per_sensor[i].push(est.angle_between(truth).to_degrees());
            }
        }
        for p in per_sensor.iter_mut() {
            p.sort_by(f64::total_cmp);
        }
        let p90: Vec<String> = per_sensor.iter().map(|p| format!("{:.1}", p[p.len() * 9 / 10])).collect();
        println!("activity {activity}: per-sensor p90 [{}] deg", p90.join(", "));
        errors_deg.sort_by(f64::total_cmp);
        let q = |p: usize| errors_deg[errors_deg.len() * p / 100];
        println!("activity {activity}: gravity error median {:.2} p90 {:.2} p99 {:.2} deg", q(50), q(90), q(99));
        // Includes the 1.5-degree-per-axis mounting misalignment the filter cannot know about.
        // Fingertip sensors during fast typing taps are the hard case (accelerations of ~1 g).
        assert!(q(50) < 5.0 && q(90) < 15.0, "activity {activity}: median {} p90 {}", q(50), q(90));
    }
}

#[test]
fn window_layout_is_unit_gravity_then_relative_gyro() {
    let s = session(2, 4.0, HandSide::Right, |_| {});
    let all = windows(&s, 1.0);
    assert!(!all.is_empty());
    for (t, w) in &all {
        let w = w.as_ref().unwrap();
        assert_eq!(w.features.len(), WINDOW_LEN);
        assert_eq!(w.features[0].len(), FEATURES);
        assert_eq!(w.sensor_valid, [1.0; 12]);
        for step in &w.features {
            for g in &step[..12] {
                assert!((Vec3::from_array(*g).length() - 1.0).abs() < 1e-4);
            }
        }
        // The aligned sample is the one nearest the frame: within half an IMU period (+ mapping bias).
        let frame_ns = s.clock.host_ns(*t) as i64;
        assert!((w.end_time_ns as i64 - frame_ns).abs() < 4_000_000, "end {} frame {}", w.end_time_ns, frame_ns);
    }
    // Wrist-relative gyro of sensor 1 is its rate minus the hand back's (rotated at rest):
    // compare with the truth at the aligned sample for a screwdriver twist.
    let (t, w) = &all[all.len() / 2];
    let truth = true_imu(&s.motion, &s.glove, *t);
    let rel = Vec3::from_array(w.as_ref().unwrap().features[WINDOW_LEN - 1][12 + 3]).as_dvec3(); // sensor 4
    let rest = |i: usize| s.glove.sites[i].rest_wrist_from_sensor(1.0).matrix3;
    let m = glam::DMat3::from_diagonal(DVec3::new(-1.0, 1.0, 1.0));
    let sensor_from_back = m * rest(4).transpose() * rest(0) * m;
    let expected = truth[4].angular_rate - sensor_from_back * truth[0].angular_rate;
    let expected = DVec3::new(expected.x, -expected.y, -expected.z); // right -> canonical (axial)
    assert!((rel - expected).length() < 0.15 + 0.1 * expected.length(), "{rel} vs {expected}");
}

#[test]
fn left_and_right_hands_give_mirror_equivalent_features() {
    // The same seeded session performed with either hand is the mirror image, so the
    // canonicalised features agree up to sensor noise.
    let l = windows(&session(7, 6.0, HandSide::Left, |_| {}), 2.0);
    let r = windows(&session(7, 6.0, HandSide::Right, |_| {}), 2.0);
    let (mut g_diff, mut w_diff, mut n) = (0.0, 0.0, 0);
    for ((_, a), (_, b)) in l.iter().zip(&r) {
        let (a, b) = (a.as_ref().unwrap(), b.as_ref().unwrap());
        for t in 0..WINDOW_LEN {
            for f in 0..FEATURES {
                let d = (Vec3::from_array(a.features[t][f]) - Vec3::from_array(b.features[t][f])).length();
                if f < 12 { g_diff += d } else { w_diff += d }
            }
            n += 1;
        }
    }
    let (g, w) = (g_diff / (12 * n) as f32, w_diff / (11 * n) as f32);
    assert!(g < 0.08 && w < 0.15, "mean difference: gravity {g}, gyro {w} rad/s");
}

#[test]
fn faulted_sensors_are_flagged_and_zeroed_and_gaps_are_bridged() {
    let s = session(1, 5.0, HandSide::Right, |c| {
        c.sensor_dropouts = vec![(7, 2.0, 3.0)];
        c.clock.report_loss = 0.02; // lose 2% of reports: sample gaps inside windows
    });
    let all = windows(&s, 1.0);
    let mut bridged = 0;
    let mut flagged = 0;
    for (t, w) in &all {
        let w = w.as_ref().unwrap();
        bridged += w.bridged;
        let dropped = (2.01..2.99).contains(t);
        if w.sensor_valid[7] == 0.0 {
            flagged += 1;
            assert!(w.features[WINDOW_LEN - 1][7] == [0.0; 3] || !dropped);
        } else {
            assert!(!(2.08..3.0).contains(t), "sensor 7 valid at {t} during its dropout");
        }
        assert!(w.sensor_valid.iter().filter(|v| **v == 0.0).count() <= 1);
    }
    assert!(flagged >= 5, "flagged {flagged}");
    assert!(bridged > 0, "2% report loss should bridge some samples");
}

#[test]
fn a_window_needs_history_and_a_nearby_sample() {
    let s = session(0, 1.0, HandSide::Right, |_| {});
    let builder = ImuFeatureBuilder::new(&s.glove, HandSide::Right);
    let mut w = ImuWindow::default();
    assert!(matches!(builder.window(0, 0, &mut w), Err(WindowError::NotEnoughHistory { have: 0 })));
    let all = windows(&s, 0.0);
    // The first frames come before 14 samples (70 ms) exist.
    assert!(matches!(all[0].1, Err(WindowError::NotEnoughHistory { .. })));
    let (reports, _) = s.glove_reports();
    let mut stream = ImuStream::new(ImuScales::new(&s.device_info(), &s.glove), 0);
    let mut b = ImuFeatureBuilder::new(&s.glove, HandSide::Right);
    for r in &reports {
        if let Some(x) = stream.push_report(&r.bytes, r.host_receive_ns) {
            b.push(&x);
        }
    }
    let far_future = s.clock.host_ns(10.0);
    assert!(matches!(b.window(far_future, 0, &mut w), Err(WindowError::NoSampleNear { .. })));
}
