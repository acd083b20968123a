//! Fuzzing entry points: one per parser of outside bytes (the glove's HID reports, the
//! recording's message layouts, the JSON calibration files, the config, a whole recording).
//! Each takes arbitrary bytes and must return: no panic, no hang, no unbounded allocation.
//! `fuzz/` drives them with libFuzzer (`scripts/fuzz`); `tests/fuzz_corpus.rs` replays the
//! committed corpora through them on the stable toolchain, so CI holds every input ever found.

use std::path::Path;
use std::sync::atomic::AtomicBool;

use avi_ht_core::camera::CameraRig;
use avi_ht_core::clock::ManualClock;
use avi_ht_core::features::{ImuSample, ReceivedHeadPose};
use avi_ht_core::glove::GloveCalibration;
use avi_ht_core::hand::{HandModel, HandSide, default_left_hand};
use avi_ht_core::json::JsonFile;
use avi_ht_core::recording::{CalibrationMessage, GroundTruthMessage, HeadPoseMessage, ImageHeader, Recording, topics};
use avi_ht_core::ring::ring;
use avi_ht_drivers::glove::protocol::REPORT_LEN;
use avi_ht_drivers::glove::{DeviceConfig, DeviceInfo, Reassembler};

use crate::frame::CameraFrame;
use crate::sources::replay::{Pace, ReplayFaults, recorded_calibration, replay};
use crate::sources::{CameraIngest, GloveIngest};

/// The glove stream: the first 64 bytes are the device-information feature report, the rest
/// input reports of 64 bytes (the last may be short), through the reassembler alone and through
/// the ingest (reassembly, clock mapping, units, the rate check), for both hands.
pub fn glove_reports(data: &[u8]) {
    let (info, reports) = data.split_at(data.len().min(REPORT_LEN));
    let mut reassembler = Reassembler::new();
    for (k, report) in reports.chunks(REPORT_LEN).enumerate() {
        reassembler.push(report, k as u64 * 1_666_667);
    }
    let _ = reassembler.stats();
    for side in [HandSide::Left, HandSide::Right] {
        let (tx, mut rx) = ring(8, ImuSample::zeroed);
        let calibration = GloveCalibration::default_for(&default_left_hand());
        let mut glove = GloveIngest::new(calibration, side, 930_000, tx, false);
        if glove.connect(info).is_err() {
            continue;
        }
        for (k, report) in reports.chunks(REPORT_LEN).enumerate() {
            glove.push_report(report, 1_000_000_000 + k as u64 * 1_666_667);
            while rx.pop() {}
        }
        let _ = glove.parser_counts();
    }
}

/// The glove's feature reports: device information (what it is) and device configuration
/// (what the daemon asks for, read back).
pub fn feature_reports(data: &[u8]) {
    if let Ok(info) = DeviceInfo::decode(data) {
        let _ = (info.accel_mps2_per_lsb(), info.gyro_radps_per_lsb(), info.encode());
    }
    if let Ok(config) = DeviceConfig::decode(data) {
        let _ = config.validate();
    }
}

/// The recording's binary message layouts: the image header (and a frame through the camera
/// ingest), the head pose.
pub fn message_layouts(data: &[u8]) {
    let _ = ImageHeader::decode(data);
    let _ = HeadPoseMessage::decode(data);
    let (width, height) = (64, 48);
    let (tx, _rx) = ring(2, || CameraFrame::with_capacity(width, height));
    let mut camera = CameraIngest::new(width, height, 7_000_000, tx, false);
    camera.push_message(data, 1_000_000_000, -5_000);
    camera.push_message(data, u64::MAX, i64::MIN);
}

/// The JSON files: a recording's embedded calibration and ground truth, and the hand-model,
/// camera-rig and glove-calibration files as the config names them.
pub fn calibration_json(data: &[u8]) {
    if let Ok(c) = serde_json::from_slice::<CalibrationMessage>(data) {
        let valid = c.camera_rig.validate().is_ok() && c.glove.validate().is_ok() && c.hand_model.validate().is_ok();
        if valid {
            // What a replay does with a valid one: the hand's forward kinematics.
            let pose = c.hand_model.neutral_pose();
            let _ = avi_ht_core::crop::hand_points(&c.hand_model, &pose, glam::DAffine3::IDENTITY, c.hand_side);
        }
    }
    let _ = serde_json::from_slice::<GroundTruthMessage>(data);
    let Ok(text) = std::str::from_utf8(data) else { return };
    let _ = HandModel::from_json_str(text);
    let _ = CameraRig::from_json_str(text);
    let _ = GloveCalibration::from_json_str(text);
}

/// The daemon's TOML config, parsed and validated as a start does.
pub fn config_toml(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let _ = crate::daemon::Config::from_toml(text, "fuzz.toml", Path::new("/nonexistent"));
}

/// A whole recording through the replay source: the embedded calibration validated, every
/// message through the parsers and ingests the daemon uses (fast pace on a manual clock, so
/// the recorded times cost no waiting).
pub fn recording(data: &[u8]) {
    let Ok(recording) = Recording::from_bytes("fuzz.mcap", data.to_vec()) else { return };
    let calibration = match recorded_calibration(&recording) {
        Ok(Some(c)) => c,
        Ok(None) | Err(_) => CalibrationMessage {
            camera_rig: CameraRig::default_rig(),
            glove: GloveCalibration::default_for(&default_left_hand()),
            hand_side: HandSide::Right,
            hand_model: default_left_hand(),
            other_hand_side: None,
        },
    };
    let (imu_tx, _imu_rx) = ring(64, ImuSample::zeroed);
    let mut glove = GloveIngest::new(calibration.glove.clone(), calibration.hand_side, 930_000, imu_tx, false);
    let mut cameras = Vec::new();
    let mut camera_topics = Vec::new();
    for camera in calibration.camera_rig.cameras.iter().take(2) {
        let (w, h) = (camera.width, camera.height);
        let (tx, _rx) = ring(2, || CameraFrame::with_capacity(w, h));
        cameras.push(CameraIngest::new(w, h, 7_000_000, tx, false));
        camera_topics.push(topics::camera_image(&camera.name));
    }
    // No fusion thread takes head poses here: without a consumer, the fast pace drops them
    // instead of waiting for room.
    let (mut head_tx, head_rx) = ring(8, ReceivedHeadPose::empty);
    drop(head_rx);
    let stop = AtomicBool::new(false);
    let clock = ManualClock::new(1_000_000_000);
    let _ = replay(
        &recording,
        Pace::Fast,
        1,
        &ReplayFaults::default(),
        std::slice::from_mut(&mut glove),
        &mut cameras,
        &camera_topics,
        &mut head_tx,
        None,
        &stop,
        &clock,
    );
}

/// The entry points by name, as the fuzz targets and the corpus directories are named.
pub const TARGETS: [(&str, fn(&[u8])); 6] = [
    ("glove_reports", glove_reports),
    ("feature_reports", feature_reports),
    ("message_layouts", message_layouts),
    ("calibration_json", calibration_json),
    ("config_toml", config_toml),
    ("recording", recording),
];
