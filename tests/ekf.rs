//! The EKF fusion baseline: gravity measurements must pull noisy vision angles towards the truth,
//! missing sensors must be ignored, and the offline runner must reject mismatched inputs.

use avi_ht_core::features::{FEATURES, WINDOW_LEN};
use avi_ht_core::glove::{GloveCalibration, NUM_SENSORS};
use avi_ht_core::hand::{HandSide, NUM_DOFS, default_left_hand};
use avi_ht_core::rng::Rng;
use avi_ht_tools::npz::{NpzReader, NpzWriter};
use avi_htd::fusion::ekf::{EkfFrame, EkfSettings, FingerEkf, STATE};
use glam::{DAffine3, DVec3};

type Window = [[[f32; 3]; FEATURES]; WINDOW_LEN];

/// The IMU window a perfect glove gives for `angles` with the hand back's gravity `g_back`.
fn window_for(angles: &[f64; NUM_DOFS], g_back: DVec3) -> Window {
    let model = default_left_hand();
    let glove = GloveCalibration::default_for(&model);
    let frames = model.skinning_frames(angles, DAffine3::IDENTITY, HandSide::Left);
    let sensors = glove.world_from_sensors(&frames, 1.0, HandSide::Left);
    let g_wrist = sensors[0].matrix3 * g_back;
    let mut w = [[[0.0f32; 3]; FEATURES]; WINDOW_LEN];
    for row in w.iter_mut() {
        for i in 0..NUM_SENSORS {
            let g = sensors[i].matrix3.transpose() * g_wrist;
            row[i] = [g.x as f32, g.y as f32, g.z as f32];
        }
    }
    w
}

fn random_pose(rng: &mut Rng) -> [f64; NUM_DOFS] {
    let model = default_left_hand();
    let mut a = [0.0; NUM_DOFS];
    for j in 0..20 {
        let [lo, hi] = model.joint_limits[j];
        a[j] = rng.range(lo + 0.2 * (hi - lo), hi - 0.2 * (hi - lo));
    }
    a
}

fn mean_abs(a: &[f64; NUM_DOFS], b: &[f64; NUM_DOFS]) -> f64 {
    (0..STATE).map(|j| (a[j] - b[j]).abs()).sum::<f64>() / STATE as f64
}

#[test]
fn gravity_pulls_noisy_vision_towards_the_truth() {
    let model = default_left_hand();
    let glove = GloveCalibration::default_for(&model);
    let mut rng = Rng::new(5);
    let vision_sigma = 0.15;
    let vision_var = [vision_sigma * vision_sigma; STATE];
    let (mut err_vision, mut err_ekf) = (0.0, 0.0);
    for _ in 0..20 {
        let truth = random_pose(&mut rng);
        let g_back = rng.normal3(1.0).normalize();
        let window = window_for(&truth, g_back);
        let mut ekf = FingerEkf::new(&model, &glove, EkfSettings { gravity_var: 1e-4, ..EkfSettings::default() });
        for k in 0..5 {
            let mut vision = truth;
            for a in vision.iter_mut().take(STATE) {
                *a += rng.normal() * vision_sigma;
            }
            let out = ekf.step(&EkfFrame {
                time_s: k as f64 * 0.1,
                vision_angles: &vision,
                vision_var: &vision_var,
                imu_window: &window,
                imu_valid: &[true; NUM_SENSORS],
            });
            if k == 4 {
                err_vision += mean_abs(&vision, &truth);
                err_ekf += mean_abs(&out, &truth);
            }
        }
    }
    eprintln!("mean |angle error|: vision {:.4} rad, EKF {:.4} rad", err_vision / 20.0, err_ekf / 20.0);
    assert!(err_ekf < 0.6 * err_vision, "EKF {err_ekf} vs vision {err_vision}");
}

#[test]
fn without_the_glove_the_filter_follows_vision() {
    let model = default_left_hand();
    let glove = GloveCalibration::default_for(&model);
    let mut rng = Rng::new(6);
    let truth = random_pose(&mut rng);
    // Gravity says a different pose, but no sensor is valid: it must be ignored.
    let window = window_for(&random_pose(&mut rng), DVec3::Y);
    let mut ekf = FingerEkf::new(&model, &glove, EkfSettings::default());
    let out = ekf.step(&EkfFrame {
        time_s: 0.0,
        vision_angles: &truth,
        vision_var: &[0.01; STATE],
        imu_window: &window,
        imu_valid: &[false; NUM_SENSORS],
    });
    assert!(mean_abs(&out, &truth) < 1e-9);
    // Only the hand back missing: no reference for the others, so also ignored.
    let mut valid = [true; NUM_SENSORS];
    valid[0] = false;
    let mut ekf = FingerEkf::new(&model, &glove, EkfSettings::default());
    let out = ekf.step(&EkfFrame {
        time_s: 0.0,
        vision_angles: &truth,
        vision_var: &[0.01; STATE],
        imu_window: &window,
        imu_valid: &valid,
    });
    assert!(mean_abs(&out, &truth) < 1e-9);
}

#[test]
fn npz_round_trip_and_errors() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().to_path_buf();
    let path = dir.join("a.npz");
    let mut w = NpzWriter::create(&path).unwrap();
    w.add("x", &[2, 3], &[1.5f32, -2.0, 3.25, 0.0, 1e-3, 7.0]).unwrap();
    w.add("y", &[3], &[1u8, 2, 255]).unwrap();
    w.add("t", &[1], &[123_456_789_012u64]).unwrap();
    w.finish().unwrap();
    let mut r = NpzReader::open(&path).unwrap();
    let x = r.read("x").unwrap();
    assert_eq!(x.shape, vec![2, 3]);
    assert_eq!(x.data, vec![1.5, -2.0, 3.25, 0.0, 1e-3f32 as f64, 7.0]);
    assert_eq!(r.read("y").unwrap().data, vec![1.0, 2.0, 255.0]);
    assert_eq!(r.read("t").unwrap().data, vec![123_456_789_012.0]);
    let err = r.read("missing").unwrap_err().to_string();
    assert!(err.contains("no array `missing`"), "{err}");
    std::fs::write(dir.join("bad.npz"), b"not a zip").unwrap();
    assert!(NpzReader::open(&dir.join("bad.npz")).is_err());
}

#[test]
fn offline_runner_rejects_predictions_of_the_wrong_length() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().to_path_buf();
    let shard = dir.join("shard.npz");
    let mut w = NpzWriter::create(&shard).unwrap();
    w.add("imu_window", &[2, WINDOW_LEN, FEATURES, 3], &vec![0f32; 2 * WINDOW_LEN * FEATURES * 3]).unwrap();
    w.add("imu_valid", &[2, NUM_SENSORS], &[0u8; 2 * NUM_SENSORS]).unwrap();
    w.add("exposure_ns", &[2], &[0u64, 100_000_000]).unwrap();
    w.finish().unwrap();
    let pred = dir.join("pred.npz");
    let mut w = NpzWriter::create(&pred).unwrap();
    w.add("joint_angles", &[3, NUM_DOFS], &[0f32; 3 * NUM_DOFS]).unwrap();
    w.add("rig_from_wrist", &[3, 4, 4], &[0f32; 48]).unwrap();
    w.finish().unwrap();
    let model = default_left_hand();
    let glove = GloveCalibration::default_for(&model);
    let err = avi_ht_tools::ekf_offline::fuse_shard(
        &shard,
        &pred,
        &dir.join("out.npz"),
        &model,
        &glove,
        EkfSettings::default(),
        &[0.01; STATE],
    )
    .unwrap_err()
    .to_string();
    assert!(err.contains("3 predictions for the 2 frames"), "{err}");
}

#[test]
fn with_the_headset_gravity_the_offline_ekf_turns_a_right_wrist_to_the_gloves_tilt() {
    use glam::{DMat3, DQuat};
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().to_path_buf();
    let model = default_left_hand();
    let glove = GloveCalibration::default_for(&model);
    let mirror = DMat3::from_diagonal(DVec3::new(-1.0, 1.0, 1.0));
    // A right hand: the truth in the rig, the headset's gravity in the rig, and what a perfect
    // glove's hand-back sensor reads in the canonical (mirrored) frame.
    let truth = DMat3::from_quat(DQuat::from_euler(glam::EulerRot::XYZ, 0.4, -1.1, 2.2));
    let gravity = DVec3::new(0.05, -0.93, 0.36).normalize();
    let (truth_canon, gravity_canon) = (mirror * truth * mirror, mirror * gravity);
    let back_rotation = glove.sites[0].rest_wrist_from_sensor(1.0).matrix3;
    let g_back = back_rotation.transpose() * (truth_canon.transpose() * gravity_canon);
    let neutral = model.neutral_pose();
    let window = window_for(&neutral, g_back);
    // Vision's wrist is 12 degrees off.
    let vision = truth * DMat3::from_axis_angle(DVec3::new(0.3, 1.0, -0.4).normalize(), 12f64.to_radians());
    let shard = dir.join("shard.npz");
    let mut w = NpzWriter::create(&shard).unwrap();
    let flat: Vec<f32> = window.iter().flatten().flatten().copied().collect();
    w.add("imu_window", &[1, WINDOW_LEN, FEATURES, 3], &flat).unwrap();
    w.add("imu_valid", &[1, NUM_SENSORS], &[1u8; NUM_SENSORS]).unwrap();
    w.add("exposure_ns", &[1], &[0u64]).unwrap();
    w.add("hand_side", &[1], &[1u8]).unwrap();
    w.add("gravity_in_rig", &[1, 3], &gravity_canon.as_vec3().to_array()).unwrap();
    w.finish().unwrap();
    let pred = dir.join("pred.npz");
    let mut w = NpzWriter::create(&pred).unwrap();
    w.add("joint_angles", &[1, NUM_DOFS], &neutral.map(|a| a as f32)).unwrap();
    let m: Vec<f32> = (0..16)
        .map(|i| if i / 4 < 3 && i % 4 < 3 { vision.col(i % 4)[i / 4] as f32 } else { (i == 15) as u8 as f32 })
        .collect();
    w.add("rig_from_wrist", &[1, 4, 4], &m).unwrap();
    w.finish().unwrap();
    let tilt_error = |share: f64| {
        let out = dir.join(format!("out-{share}.npz"));
        let settings = EkfSettings { wrist_tilt_share: share, ..EkfSettings::default() };
        avi_ht_tools::ekf_offline::fuse_shard(&shard, &pred, &out, &model, &glove, settings, &[0.01; STATE]).unwrap();
        let r = NpzReader::open(&out).unwrap().read("rig_from_wrist").unwrap().data;
        let got =
            DMat3::from_cols(DVec3::new(r[0], r[4], r[8]), DVec3::new(r[1], r[5], r[9]), DVec3::new(r[2], r[6], r[10]));
        (got.transpose() * gravity).angle_between(truth.transpose() * gravity).to_degrees()
    };
    let before = tilt_error(0.0);
    assert!(before > 3.0, "vision's tilt is off: {before} degrees");
    assert!(tilt_error(1.0) < 0.01, "share 1: the glove's tilt ({} degrees left)", tilt_error(1.0));
    assert!((tilt_error(0.5) - before / 2.0).abs() < 0.01, "share 0.5: half the angle");
}
