use avi_ht_core::json::JsonFile;
use std::path::Path;

use avi_ht_core::camera::CameraRig;
use avi_ht_core::glove::{GloveCalibration, NUM_SENSORS, SENSOR_NAMES};
use avi_ht_core::hand::{HandModel, HandSide, default_left_hand};
use glam::{DAffine3, DVec2, DVec3};

fn calib(name: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("calib").join(name)
}

#[test]
fn committed_calibration_files_match_the_code() {
    assert_eq!(HandModel::load(&calib("hand_model_default_left.json")).unwrap(), default_left_hand());
    assert_eq!(
        GloveCalibration::load(&calib("glove_default.json")).unwrap(),
        GloveCalibration::default_for(&default_left_hand())
    );
    assert_eq!(CameraRig::load(&calib("camera_rig_default.json")).unwrap(), CameraRig::default_rig());
}

#[test]
fn fisheye_projection_round_trips_over_the_field() {
    let rig = CameraRig::default_rig();
    for cam in &rig.cameras {
        for v in (0..cam.height).step_by(37) {
            for u in (0..cam.width).step_by(41) {
                let px = DVec2::new(u as f64, v as f64);
                if let Some(ray) = cam.unproject(px) {
                    assert!((ray.length() - 1.0).abs() < 1e-9);
                    let back = cam.project(ray * 437.0).unwrap();
                    assert!((back - px).length() < 1e-6, "{px} -> {back}");
                }
            }
        }
        // The optical axis hits the principal point; points behind the lens do not project.
        assert!((cam.project(DVec3::Z * 100.0).unwrap() - DVec2::new(cam.cx, cam.cy)).length() < 1e-9);
        assert!(cam.project(DVec3::new(0.0, 0.0, -100.0)).is_none());
    }
}

#[test]
fn default_cameras_look_forward_and_down_from_the_headset() {
    for cam in &CameraRig::default_rig().cameras {
        let forward_in_rig = cam.rig_from_camera().transform_vector3(DVec3::Z);
        assert!(forward_in_rig.z < -0.8 && forward_in_rig.y < -0.3, "{} looks along {forward_in_rig}", cam.name);
        let down_in_rig = cam.rig_from_camera().transform_vector3(DVec3::Y);
        assert!(down_in_rig.y < -0.8, "image down should be roughly rig down");
    }
}

#[test]
fn glove_sites_sit_on_the_back_of_their_segments() {
    let model = default_left_hand();
    let glove = GloveCalibration::default_for(&model);
    assert_eq!(glove.sites.len(), NUM_SENSORS);
    let frames = model.skinning_frames(&[0.0; 22], DAffine3::IDENTITY, HandSide::Left);
    let poses = glove.world_from_sensors(&frames, 1.0, HandSide::Left);
    for (i, (site, pose)) in glove.sites.iter().zip(&poses).enumerate() {
        assert_eq!(site.name, SENSOR_NAMES[i]);
        // Long fingers and the hand back: the back of the hand faces +y.
        if ![1, 2, 3].contains(&i) {
            assert!(pose.translation.y > 6.0, "{} at {}", site.name, pose.translation);
            assert!(pose.matrix3.z_axis.y > 0.9, "{} z axis {}", site.name, pose.matrix3.z_axis);
        }
        assert!((pose.matrix3.determinant() - 1.0).abs() < 1e-9);
    }
    // Right glove: mirrored positions, proper rotations.
    let frames_r = model.skinning_frames(&[0.0; 22], DAffine3::IDENTITY, HandSide::Right);
    for (l, r) in poses.iter().zip(glove.world_from_sensors(&frames_r, 1.0, HandSide::Right)) {
        assert!((DVec3::new(-l.translation.x, l.translation.y, l.translation.z) - r.translation).length() < 1e-9);
        assert!((r.matrix3.determinant() - 1.0).abs() < 1e-9);
    }
}

#[test]
fn invalid_calibration_names_the_problem() {
    let mut rig = CameraRig::default_rig();
    rig.cameras[0].k = [0.0, 0.0, 0.0, -1.0];
    let err = CameraRig::from_json_str(&serde_json::to_string(&rig).unwrap()).unwrap_err().to_string();
    assert!(err.contains("cameras[0]") && err.contains("monotonic"), "{err}");

    let mut glove = GloveCalibration::default_for(&default_left_hand());
    glove.sites[3].name = "thumb_tip".into();
    let err = GloveCalibration::from_json_str(&serde_json::to_string(&glove).unwrap()).unwrap_err().to_string();
    assert!(err.contains("sites[3].name"), "{err}");
    glove = GloveCalibration::default_for(&default_left_hand());
    glove.gyro_bias_radps.pop();
    let err = glove.validate().unwrap_err().to_string();
    assert!(err.contains("gyro_bias_radps"), "{err}");

    let err = CameraRig::from_json_str("{\"format\": 3}").unwrap_err().to_string();
    assert!(err.contains("JSON"), "{err}");
    let missing = CameraRig::load(Path::new("/nonexistent/rig.json")).unwrap_err().to_string();
    assert!(missing.contains("/nonexistent/rig.json"), "{missing}");
}

mod gyro_bias {
    use avi_ht_core::camera::CameraRig;
    use avi_ht_core::glove::GloveCalibration;
    use avi_ht_core::hand::default_left_hand;
    use avi_ht_core::recording::Recording;
    use avi_ht_sim::export::write_recording;
    use avi_ht_sim::session::{SessionConfig, SimSession};
    use avi_ht_tools::calibrate::{CalibrateError, estimate_gyro_bias};
    use std::path::PathBuf;

    fn recorded(name: &str, config: SessionConfig) -> (SimSession, PathBuf) {
        let glove = GloveCalibration::default_for(&default_left_hand());
        let session = SimSession::new(config, &CameraRig::default_rig(), &glove).unwrap();
        let path = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("gyro-bias-{name}.mcap"));
        write_recording(&session, &path).unwrap();
        (session, path)
    }

    #[test]
    fn a_still_recording_gives_the_simulated_biases() {
        let mut config = SessionConfig::new(3, 1, 0, 5.0);
        config.still = true;
        let (session, path) = recorded("still", config);
        let truth = session.glove_reports().1.gyro_biases();
        let estimate = estimate_gyro_bias(&Recording::open(&path).unwrap(), &session.glove).unwrap();
        assert!(estimate.still_s > 4.5, "{} s still", estimate.still_s);
        let mut worst: f64 = 0.0;
        for (i, (b, t)) in estimate.bias_radps.iter().zip(&truth).enumerate() {
            let err = (glam::DVec3::from_array(*b) - *t).length().to_degrees();
            // The turn-on biases are 0.5 deg/s (1 sigma); noise averages down to ~0.002 deg/s and the
            // bias random walk adds ~0.01 deg/s over the recording.
            assert!(err < 0.05, "sensor {i}: estimate {b:?} truth {t:?} ({err:.3} deg/s)");
            assert!(t.length().to_degrees() > 0.05, "sensor {i}: the simulated bias is too small to test");
            worst = worst.max(err);
        }
        println!("gyro bias from a 5 s still recording: worst error {worst:.4} deg/s");
    }

    #[test]
    fn a_moving_recording_is_refused_naming_the_sensor() {
        let (session, path) = recorded("moving", SessionConfig::new(3, 1, 0, 3.0));
        match estimate_gyro_bias(&Recording::open(&path).unwrap(), &session.glove) {
            Err(e @ CalibrateError::NotStill { .. }) => {
                let text = e.to_string();
                assert!(
                    text.contains("is still (need 2 s)") && text.contains("record with the glove lying still"),
                    "{text}"
                );
            }
            other => panic!("expected NotStill, got {other:?}"),
        }
    }
}
