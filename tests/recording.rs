//! Recordings written by the simulator read back channel by channel, agree with the
//! contracts, and bad bytes get named errors.

use std::path::PathBuf;

use avi_ht_core::camera::CameraRig;
use avi_ht_core::glove::GloveCalibration;
use avi_ht_core::hand::HandSide;
use avi_ht_core::hand::default_left_hand;
use avi_ht_core::recording::{
    CalibrationMessage, GroundTruthMessage, HeadPoseError, HeadPoseMessage, ImageError, ImageHeader, Recording, topics,
};
use avi_ht_sim::activities::find_bimanual_activity;
use avi_ht_sim::bimanual::{BimanualConfig, BimanualSession};
use avi_ht_sim::export::{write_bimanual_recording, write_recording};
use avi_ht_sim::session::{SessionConfig, SimSession};
use glam::{DAffine3, DVec3};

/// A scratch file under cargo's target/tmp (rewritten each run, removed by `cargo clean`).
fn temp(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("recording-tests");
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn simulate(name: &str, tweak: impl FnOnce(&mut SessionConfig)) -> (PathBuf, SimSession) {
    let glove = GloveCalibration::default_for(&default_left_hand());
    let mut c = SessionConfig::new(12, 2, 1, 2.0);
    tweak(&mut c);
    let s = SimSession::new(c, &CameraRig::default_rig(), &glove).unwrap();
    let path = temp(name);
    write_recording(&s, &path).unwrap();
    (path, s)
}

#[test]
fn every_channel_reads_back_and_matches_its_contract() {
    let (path, session) = simulate("all.mcap", |c| c.clock.report_loss = 0.0);
    let rec = Recording::open(&path).unwrap();
    let mut calibration: Option<CalibrationMessage> = None;
    let mut truths = Vec::new();
    let mut image_sequences = vec![Vec::new(); 2];
    let mut hid = 0;
    let mut head_poses: Vec<HeadPoseMessage> = Vec::new();
    let mut last_log = 0;
    for m in rec.messages().unwrap() {
        let m = m.unwrap();
        assert!(m.log_time >= last_log, "messages are in log-time order");
        last_log = m.log_time;
        match m.channel.topic.as_str() {
            topics::GLOVE_HID => {
                assert_eq!(m.channel.message_encoding, topics::GLOVE_HID_ENCODING);
                assert_eq!(m.data.len(), 64);
                hid += 1;
            }
            topics::CALIBRATION => calibration = Some(serde_json::from_slice(&m.data).unwrap()),
            topics::GROUND_TRUTH => {
                assert_eq!(m.channel.schema.as_ref().unwrap().encoding, "jsonschema");
                let gt: GroundTruthMessage = serde_json::from_slice(&m.data).unwrap();
                assert_eq!(m.log_time, gt.exposure_mid_ns);
                truths.push(gt);
            }
            t if t.starts_with("/camera/") => {
                let (h, pixels) = ImageHeader::decode(&m.data).unwrap();
                assert_eq!((h.width, h.height, pixels.len()), (640, 512, 640 * 512));
                assert_eq!(m.publish_time, h.exposure_mid_ns);
                assert!(m.log_time > h.exposure_mid_ns, "frames arrive after their exposure");
                let index: usize = m.channel.metadata["camera_index"].parse().unwrap();
                image_sequences[index].push(h.sequence);
            }
            topics::GLOVE_INFO => {
                let info = avi_ht_drivers::glove::DeviceInfo::decode(&m.data).unwrap();
                assert_eq!(info, session.device_info());
            }
            topics::HEAD_POSE => {
                assert_eq!(m.channel.message_encoding, topics::HEAD_POSE_ENCODING);
                let pose = HeadPoseMessage::decode(&m.data).unwrap();
                assert_eq!(m.publish_time, pose.time_ns);
                assert!(m.log_time > pose.time_ns, "poses arrive after their instant");
                assert!(pose.is_tracking());
                head_poses.push(pose);
            }
            other => panic!("undocumented channel {other}"),
        }
    }
    assert_eq!(hid, session.glove_reports().0.len());
    // 200 Hz head poses, each near the truth: gravity in the rig within a degree, position within
    // a centimetre (the simulated tracker's errors are a few tenths of a degree and millimetres).
    assert_eq!(head_poses.len(), session.head_poses().len());
    assert!((395..=401).contains(&head_poses.len()), "{} poses in 2 s", head_poses.len());
    for gt in &truths {
        let nearest = head_poses.iter().min_by_key(|p| p.time_ns.abs_diff(gt.exposure_mid_ns)).unwrap();
        assert!(nearest.time_ns.abs_diff(gt.exposure_mid_ns) <= 2_600_000);
        let truth = DAffine3::from(gt.world_from_rig);
        let tracked = nearest.world_from_rig();
        let down = |a: &DAffine3| a.matrix3.transpose() * DVec3::NEG_Y;
        let tilt_error = down(&truth).angle_between(down(&tracked)).to_degrees();
        assert!(tilt_error < 1.0, "frame {}: gravity {tilt_error:.2} degrees off", gt.frame_index);
        assert!((truth.translation - tracked.translation).length() < 10.0);
    }
    assert_eq!(truths.len(), 119);
    assert_eq!(image_sequences[0], (0..119).collect::<Vec<u32>>());
    assert_eq!(image_sequences[0], image_sequences[1]);
    // The calibration's hand model and each frame's angles and wrist pose reproduce its landmarks.
    let calibration = calibration.unwrap();
    assert_eq!(calibration.camera_rig, CameraRig::default_rig());
    for gt in truths.iter().step_by(10) {
        let lm = calibration.hand_model.landmarks(
            &gt.hand.joint_angles_rad,
            DAffine3::from(gt.hand.world_from_wrist),
            calibration.hand_side,
        );
        for (a, b) in lm.iter().zip(&gt.hand.landmarks_world_mm) {
            assert!((*a - DVec3::from_array(*b)).length() < 1e-6);
        }
        // ...and the camera landmarks are the world ones seen from that camera.
        let world_from_rig = DAffine3::from(gt.world_from_rig);
        for (c, cam) in gt.hand.cameras.iter().zip(&calibration.camera_rig.cameras) {
            let camera_from_world = (world_from_rig * cam.rig_from_camera()).inverse();
            let p = camera_from_world.transform_point3(DVec3::from_array(gt.hand.landmarks_world_mm[0]));
            assert!((p - DVec3::from_array(c.landmarks_camera_mm[0])).length() < 1e-6);
        }
    }
    let meta = rec.session_metadata().unwrap();
    assert_eq!(meta["activity"], "squeezing_ball");
    assert_eq!(meta["subject"], "2");
}

#[test]
fn inspect_reports_rates_and_finds_gaps() {
    let (clean, _) = simulate("clean.mcap", |c| c.clock.report_loss = 0.0);
    let report = avi_ht_tools::inspect::inspect(&Recording::open(&clean).unwrap()).unwrap();
    assert_eq!(report.gloves.len(), 1);
    let glove = &report.gloves[0];
    assert_eq!(glove.topic, topics::GLOVE_HID);
    assert!((glove.sample_rate_hz - 200.0).abs() < 0.1, "{}", glove.sample_rate_hz);
    assert_eq!((glove.stream.gap_events, glove.stream.corrupt, glove.stream.truncated), (0, 0, 0));
    for c in &report.cameras {
        assert_eq!((c.frames, c.sequence_gaps), (119, 0));
    }
    let camera = report.channels.iter().find(|c| c.topic == "/camera/left/image").unwrap();
    assert!((camera.rate_hz - 60.0).abs() < 0.5);
    assert!((report.duration_s - 2.0).abs() < 0.05);
    assert!(format!("{report}").contains("/glove/hid_report"));

    let (lossy, _) = simulate("lossy.mcap", |c| c.clock.report_loss = 0.05);
    let report = avi_ht_tools::inspect::inspect(&Recording::open(&lossy).unwrap()).unwrap();
    let glove = &report.gloves[0];
    assert!(glove.stream.gap_events > 0 && glove.stream.incomplete > 0, "{glove:?}");
}

#[test]
fn a_cut_off_recording_is_inspected_up_to_the_cut() {
    // A recorder that crashed leaves a file without its summary and with a partial chunk.
    let (path, _) = simulate("cut.mcap", |c| c.clock.report_loss = 0.0);
    let bytes = std::fs::read(&path).unwrap();
    let cut = temp("cut-half.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let report = avi_ht_tools::inspect::inspect(&Recording::open(&cut).unwrap()).unwrap();
    let error = report.read_error.as_deref().unwrap_or_default();
    assert!(error.contains("reading stopped after"), "{error}");
    assert!(report.ground_truth_frames > 10 && report.ground_truth_frames < 119, "{}", report.ground_truth_frames);
    assert!(format!("{report}").contains("WARNING"));
    let complete = avi_ht_tools::inspect::inspect(&Recording::open(&path).unwrap()).unwrap();
    assert!(complete.read_error.is_none());
}

#[test]
fn bad_files_and_bad_image_bytes_get_named_errors() {
    let path = temp("garbage.mcap");
    std::fs::write(&path, b"this is not an mcap file at all").unwrap();
    let err = Recording::open(&path).err().unwrap().to_string();
    assert!(err.contains("garbage.mcap") && err.contains("not an MCAP file"), "{err}");
    // The magic and nothing after it: an empty report that says the file ends early.
    std::fs::write(&path, mcap::MAGIC).unwrap();
    let report = avi_ht_tools::inspect::inspect(&Recording::open(&path).unwrap()).unwrap();
    assert!(report.channels.is_empty() && report.read_error.is_some(), "{report}");
    let missing = Recording::open(&temp("missing.mcap")).err().unwrap().to_string();
    assert!(missing.contains("missing.mcap"), "{missing}");
    let directory = Recording::open(&std::env::temp_dir()).err().unwrap().to_string();
    assert!(directory.contains("is a directory"), "{directory}");

    // A chunk header claiming 2^60 bytes uncompressed (found by fuzzing: the MCAP reader
    // allocated what it said) is refused when the file is opened.
    let (good, _) = simulate("oversized-chunk", |c| c.duration_s = 0.2);
    let mut bytes = std::fs::read(&good).unwrap();
    let mut at = mcap::MAGIC.len();
    while bytes[at] != 0x06 {
        let len = u64::from_le_bytes(bytes[at + 1..at + 9].try_into().unwrap()) as usize;
        at += 9 + len;
    }
    // Chunk body: message start time, message end time, uncompressed size (u64 each).
    bytes[at + 9 + 16..at + 9 + 24].copy_from_slice(&(1u64 << 60).to_le_bytes());
    let oversized = temp("oversized-chunk-bad.mcap");
    std::fs::write(&oversized, &bytes).unwrap();
    let err = Recording::open(&oversized).err().unwrap().to_string();
    assert!(err.contains("chunk 0") && err.contains("1152921504606846976") && err.contains("corrupt"), "{err}");
    let from_memory = Recording::from_bytes("in-memory", bytes).err().unwrap().to_string();
    assert!(from_memory.contains("in-memory: chunk 0"), "{from_memory}");

    // A header record whose profile string claims 4 GB (found by fuzzing: the MCAP parser
    // reserved it before reading) is refused by field when the file is opened.
    let mut bytes = std::fs::read(&good).unwrap();
    let at = mcap::MAGIC.len();
    assert_eq!(bytes[at], 0x01, "the first record is the header");
    bytes[at + 9..at + 13].copy_from_slice(&u32::MAX.to_le_bytes());
    let err = Recording::from_bytes("long-string", bytes).err().unwrap().to_string();
    assert!(
        err.contains("long-string: a corrupt record at byte 8") && err.contains("profile claims 4294967295"),
        "{err}"
    );

    let header = ImageHeader {
        width: 4,
        height: 2,
        stride: 4,
        sequence: 7,
        exposure_mid_ns: 1 << 40,
        exposure_us: 2000,
        gain_centi: 100,
        flags: 1,
    };
    let bytes = header.encode(&[1, 2, 3, 4, 5, 6, 7, 8]);
    let (back, pixels) = ImageHeader::decode(&bytes).unwrap();
    assert_eq!((back, pixels), (header, &[1u8, 2, 3, 4, 5, 6, 7, 8][..]));
    assert_eq!(ImageHeader::decode(&bytes[..10]), Err(ImageError::Short(10)));
    assert!(matches!(ImageHeader::decode(&bytes[..bytes.len() - 1]), Err(ImageError::Size { .. })));
    let mut magic = bytes.clone();
    magic[0] = b'X';
    assert_eq!(ImageHeader::decode(&magic), Err(ImageError::BadMagic));
}

#[test]
fn head_pose_bytes_round_trip_and_bad_ones_get_named_errors() {
    let world_from_rig = DAffine3::from_rotation_translation(
        glam::DQuat::from_euler(glam::EulerRot::YXZ, -0.12, -0.38, 0.02),
        DVec3::new(10.0, 1650.0, -40.0),
    );
    let pose = HeadPoseMessage::from_world_from_rig(123_456_789_012, world_from_rig, true);
    let bytes = pose.encode();
    assert_eq!(bytes.len(), 48);
    assert_eq!(&bytes[..4], b"AVIH");
    let back = HeadPoseMessage::decode(&bytes).unwrap();
    assert_eq!(back, pose);
    let r = back.world_from_rig();
    assert!((r.matrix3 - world_from_rig.matrix3).abs_diff_eq(glam::DMat3::ZERO, 1e-6));
    assert!((r.translation - world_from_rig.translation).length() < 1e-3);

    assert_eq!(HeadPoseMessage::decode(&bytes[..47]), Err(HeadPoseError::Length(47)));
    let mut bad = bytes;
    bad[1] = b'X';
    assert_eq!(HeadPoseMessage::decode(&bad), Err(HeadPoseError::BadMagic));
    let mut bad = bytes;
    bad[4] = 9;
    assert_eq!(HeadPoseMessage::decode(&bad), Err(HeadPoseError::Version(9)));
    let mut bad = bytes;
    bad[16..20].copy_from_slice(&2.0f32.to_le_bytes());
    assert!(matches!(HeadPoseMessage::decode(&bad), Err(HeadPoseError::NotUnit(_))));
    let mut bad = bytes;
    bad[36..40].copy_from_slice(&f32::NAN.to_le_bytes());
    let err = HeadPoseMessage::decode(&bad).unwrap_err();
    assert!(matches!(err, HeadPoseError::NonFinite(_)) && err.to_string().contains("non-finite"), "{err}");
}

#[test]
fn a_two_hand_recording_has_each_glove_on_its_hand_s_channels_and_both_hands_in_its_truth() {
    let glove = GloveCalibration::default_for(&default_left_hand());
    let (index, _) = find_bimanual_activity("bimanual_dealing_cards").unwrap();
    let mut config = BimanualConfig::new(index, 2, 1, 1.5);
    for c in &mut config.hands {
        c.clock.report_loss = 0.0;
    }
    let session = BimanualSession::new(config, &CameraRig::default_rig(), &glove).unwrap();
    let path = temp("two-hands.mcap");
    write_bimanual_recording(&session, &path).unwrap();
    let rec = Recording::open(&path).unwrap();
    let meta = rec.session_metadata().unwrap();
    assert_eq!((meta["hand_side"].as_str(), meta["activity_id"].as_str()), ("both", "104"));
    let mut reports: std::collections::BTreeMap<String, usize> = Default::default();
    let (mut infos, mut truths, mut calibration) = (Vec::new(), Vec::new(), None);
    for m in rec.messages().unwrap() {
        let m = m.unwrap();
        match m.channel.message_encoding.as_str() {
            topics::GLOVE_HID_ENCODING => *reports.entry(m.channel.topic.clone()).or_default() += 1,
            topics::GLOVE_INFO_ENCODING => {
                infos.push((m.channel.topic.clone(), avi_ht_drivers::glove::DeviceInfo::decode(&m.data).unwrap()))
            }
            _ if m.channel.topic == topics::GROUND_TRUTH => {
                truths.push(serde_json::from_slice::<GroundTruthMessage>(&m.data).unwrap())
            }
            _ if m.channel.topic == topics::CALIBRATION => {
                calibration = Some(serde_json::from_slice::<CalibrationMessage>(&m.data).unwrap())
            }
            _ => {}
        }
    }
    // Each glove on its own channels, its device information saying its hand.
    for side in HandSide::BOTH {
        let n = reports[&topics::glove_hid_of(side.name())];
        assert!((890..=900).contains(&n), "{side:?}: {n} reports in 1.5 s at 600/s");
        let (_, info) = infos.iter().find(|(t, _)| *t == topics::glove_info_of(side.name())).unwrap();
        assert_eq!(*info, session.hand(side).device_info());
    }
    assert!(!reports.contains_key(topics::GLOVE_HID), "the one-glove channel stays empty");
    let calibration = calibration.unwrap();
    assert_eq!((calibration.hand_side, calibration.other_hand_side), (HandSide::Right, Some(HandSide::Left)));
    // Every frame holds both hands, each with its side, its landmarks its own hand's.
    assert_eq!(truths.len(), session.frame_timings().len());
    for gt in truths.iter().step_by(15) {
        let right = gt.hand_of(HandSide::Right).unwrap();
        let left = gt.hand_of(HandSide::Left).unwrap();
        assert_eq!((gt.hand.hand_side, gt.hands().count()), (HandSide::Right, 2));
        for (hand, truth) in [(right, HandSide::Right), (left, HandSide::Left)] {
            let lm =
                calibration.hand_model.landmarks(&hand.joint_angles_rad, DAffine3::from(hand.world_from_wrist), truth);
            for (a, b) in lm.iter().zip(&hand.landmarks_world_mm) {
                assert!((*a - DVec3::from_array(*b)).length() < 1e-6);
            }
        }
        assert!(
            DVec3::from_array(right.landmarks_world_mm[5]).distance(DVec3::from_array(left.landmarks_world_mm[5]))
                > 50.0
        );
    }
    // inspect reads each glove apart.
    let report = avi_ht_tools::inspect::inspect(&rec).unwrap();
    assert_eq!(report.gloves.len(), 2);
    for g in &report.gloves {
        assert!((g.sample_rate_hz - 200.0).abs() < 0.1 && g.stream.corrupt == 0 && g.stream.duplicates == 0, "{g:?}");
    }
}

#[test]
fn a_one_hand_ground_truth_has_no_other_hand_and_older_field_orders_still_read() {
    let (path, _) = simulate("one-hand-truth.mcap", |_| {});
    let rec = Recording::open(&path).unwrap();
    let m = rec.messages().unwrap().map(Result::unwrap).find(|m| m.channel.topic == topics::GROUND_TRUTH).unwrap();
    let json: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
    assert!(json.get("other_hand").is_none() && json.get("hand").is_none(), "the hand's fields are at the top level");
    // Recordings written before two hands had `world_from_rig` among the hand's fields: key order
    // does not matter to the reader.
    let mut object: Vec<(String, serde_json::Value)> = json.as_object().unwrap().clone().into_iter().collect();
    object.reverse();
    let reordered = format!(
        "{{{}}}",
        object.iter().map(|(k, v)| format!("{}:{v}", serde_json::to_string(k).unwrap())).collect::<Vec<_>>().join(",")
    );
    let a: GroundTruthMessage = serde_json::from_slice(&m.data).unwrap();
    let b: GroundTruthMessage = serde_json::from_str(&reordered).unwrap();
    assert_eq!(a, b);
    assert_eq!(a.hands().count(), 1);
}
