//! `avi-ht foxglove` on what only a live recording has (`avi-htd --record`: the tracker's poses)
//! and on bad input: a corrupt glove report and image are counted and copied as recorded, a file
//! cut off is exported up to the cut. (The Foxglove packages' own decoding of every channel of a
//! simulated recording: tests/python/test_foxglove.py.)

use std::collections::BTreeMap;
use std::path::PathBuf;

use foxglove::Decode;
use foxglove::schemas::SceneUpdate;

use avi_ht_client::{HandPose, status};
use avi_ht_core::camera::CameraRig;
use avi_ht_core::glove::GloveCalibration;
use avi_ht_core::recording::{ImageHeader, Recording, RecordingWriter, topics};
use avi_ht_sim::session::{SessionConfig, SimSession};
use avi_ht_tools::foxglove::{FoxgloveOptions, export};

/// A one-hand session of the test subject (5): `activity`, `seconds` long.
fn session(activity: usize, seconds: f64) -> SimSession {
    let glove = GloveCalibration::default_for(&avi_ht_core::hand::default_left_hand());
    SimSession::new(SessionConfig::new(activity, 5, 0, seconds), &CameraRig::default_rig(), &glove).unwrap()
}

fn scratch(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A recording as `avi-htd --record` writes one: the calibration, a camera frame, a corrupt
/// glove report, a corrupt image, and two published poses (the hand, then no hand).
fn live_like_recording(path: &std::path::Path) -> [HandPose; 2] {
    let sim = session(3, 0.5);
    let rig = CameraRig::default_rig();
    let names: Vec<String> = rig.cameras.iter().map(|c| c.name.clone()).collect();
    let mut w = RecordingWriter::create(path, &names).unwrap();
    w.calibration(1_000, &avi_ht_sim::export::calibration_message(&sim)).unwrap();
    let (cw, ch) = (rig.cameras[0].width, rig.cameras[0].height);
    let header = ImageHeader {
        width: cw,
        height: ch,
        stride: cw,
        sequence: 0,
        exposure_mid_ns: 2_000,
        exposure_us: 2000,
        gain_centi: 100,
        flags: 0,
    };
    let pixels: Vec<u8> = (0..cw * ch).map(|i| (i % 251) as u8).collect();
    w.image(0, 2_000, &header, &pixels).unwrap();
    w.glove_report(3_000, &[0x01; 64]).unwrap();
    let mut tracked = HandPose::empty();
    tracked.status = status::HAND_PRESENT | status::WRIST_VALID;
    tracked.hand_side = 1;
    tracked.hand_present = 0.9;
    tracked.wrist_position_mm = [10.0, -20.0, 350.0];
    for (i, l) in tracked.landmarks_mm.iter_mut().enumerate() {
        *l = [i as f32, 2.0 * i as f32, 300.0];
    }
    tracked.publish_time_ns = 4_000;
    let mut lost = HandPose { status: status::REACQUIRING, hand_present: 0.0, publish_time_ns: 5_000, ..tracked };
    lost.sequence = 1;
    for p in [&tracked, &lost] {
        w.pose("right", p.publish_time_ns, p.as_bytes()).unwrap();
    }
    w.finish().unwrap();
    [tracked, lost]
}

#[test]
fn a_live_recording_s_poses_become_skeletons_and_plottable_fields() {
    let dir = scratch("foxglove-live");
    let (input, output) = (dir.join("live.mcap"), dir.join("live.foxglove.mcap"));
    let [tracked, _] = live_like_recording(&input);
    let summary = export(&input, &output, FoxgloveOptions::default()).unwrap();
    assert_eq!(summary.undecodable, BTreeMap::from([(topics::GLOVE_HID.to_string(), 1)]), "{summary:?}");
    assert!(summary.stopped_early.is_none());
    let rec = Recording::open(&output).unwrap();
    let mut fields = Vec::new();
    let mut skeletons = Vec::new();
    let mut copied = BTreeMap::<String, u64>::new();
    for m in rec.messages().unwrap() {
        let m = m.unwrap();
        match m.channel.topic.as_str() {
            "/foxglove/tracker/right/pose" => {
                assert_eq!(m.channel.schema.as_ref().unwrap().name, "avi_ht.PoseFields");
                fields.push(serde_json::from_slice::<serde_json::Value>(&m.data).unwrap());
            }
            "/foxglove/tracker/right/skeleton" => {
                assert_eq!(m.channel.schema.as_ref().unwrap().name, "foxglove.SceneUpdate");
                skeletons.push(SceneUpdate::decode(&m.data[..]).unwrap());
            }
            t if !t.starts_with("/foxglove/") => *copied.entry(t.to_string()).or_default() += 1,
            _ => {}
        }
    }
    // The pose's fields, the status bits by name.
    assert_eq!(fields.len(), 2);
    assert_eq!(fields[0]["status"]["HAND_PRESENT"], true);
    assert_eq!(fields[1]["status"]["HAND_PRESENT"], false);
    assert_eq!(fields[1]["status"]["REACQUIRING"], true);
    assert_eq!(fields[0]["wrist_position_mm"]["z"], 350.0);
    // The tracked hand drawn in the rig (metres); no hand, nothing drawn.
    let entity = &skeletons[0].entities[0];
    assert_eq!((entity.frame_id.as_str(), entity.spheres.len()), ("rig", 21));
    let p = entity.spheres[3].pose.as_ref().unwrap().position.as_ref().unwrap();
    let l = tracked.landmarks_mm[3];
    assert!((p.x - l[0] as f64 * 1e-3).abs() < 1e-9 && (p.y - l[1] as f64 * 1e-3).abs() < 1e-9);
    assert!(skeletons[1].entities.is_empty());
    // Everything recorded is copied (the corrupt report too), so the export replays.
    assert_eq!(copied.get(topics::GLOVE_HID), Some(&1));
    assert_eq!(copied.get("/tracker/right/pose"), Some(&2));
    assert_eq!(copied.get("/camera/left/image"), Some(&1));

    // --drop-raw: only what Foxglove decodes (and our JSON channels).
    let lean = dir.join("lean.mcap");
    let summary = export(&input, &lean, FoxgloveOptions { drop_raw: true }).unwrap();
    assert!(summary.messages.keys().all(|t| t.starts_with("/foxglove/") || t == topics::CALIBRATION), "{summary:?}");
}

#[test]
fn a_cut_off_recording_is_exported_up_to_the_cut() {
    let dir = scratch("foxglove-cut");
    let (input, output) = (dir.join("whole.mcap"), dir.join("cut.foxglove.mcap"));
    let sim = session(1, 1.0);
    avi_ht_sim::export::write_recording(&sim, &input).unwrap();
    let bytes = std::fs::read(&input).unwrap();
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).unwrap();
    let summary = export(&cut, &output, FoxgloveOptions::default()).unwrap();
    assert!(summary.stopped_early.is_some(), "{summary:?}");
    let images = summary.messages.get("/foxglove/camera/left/image").copied().unwrap_or(0);
    assert!(images > 10 && images < 60, "{summary:?}");
    // The output is a whole file.
    assert!(Recording::open(&output).unwrap().messages().unwrap().all(|m| m.is_ok()));
    // Not a recording: the error names the file.
    std::fs::write(dir.join("not.mcap"), b"hello").unwrap();
    let e = export(&dir.join("not.mcap"), &dir.join("x.mcap"), FoxgloveOptions::default()).unwrap_err().to_string();
    assert!(e.contains("not.mcap"), "{e}");
}

/// docs/foxglove.md's channel table: (topic patterns, schema name). `<x>` is any one segment;
/// `[/<hand>]` is there or not.
fn documented_channels() -> Vec<(Vec<String>, String)> {
    let doc = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/foxglove.md")).unwrap();
    doc.lines()
        .filter(|l| l.starts_with("| `/foxglove/"))
        .map(|l| {
            let cells: Vec<&str> = l.trim_matches('|').split('|').map(str::trim).collect();
            let topic = cells[0].trim_matches('`');
            let patterns = match topic.split_once("[/<hand>]") {
                Some((a, b)) => vec![format!("{a}/<hand>{b}"), format!("{a}{b}")],
                None => vec![topic.to_string()],
            };
            let schema = cells[1].split('`').nth(1).unwrap().to_string();
            (patterns, schema)
        })
        .collect()
}

fn matches(pattern: &str, topic: &str) -> bool {
    let (p, t): (Vec<&str>, Vec<&str>) = (pattern.split('/').collect(), topic.split('/').collect());
    p.len() == t.len() && p.iter().zip(&t).all(|(p, t)| (p.starts_with('<') && p.ends_with('>')) || p == t)
}

/// Every channel an export writes is in docs/foxglove.md's table with its schema, and every row
/// of the table is written by some export (a simulated two-hand session, a one-glove session
/// and the live-like recording above).
#[test]
fn the_exported_channels_are_the_documented_ones() {
    let dir = scratch("foxglove-doc");
    let documented = documented_channels();
    assert!(documented.len() >= 8, "{documented:?}");
    let two = dir.join("two.mcap");
    let glove = GloveCalibration::default_for(&avi_ht_core::hand::default_left_hand());
    let config = avi_ht_sim::bimanual::BimanualConfig::new(0, 5, 0, 0.5);
    let bimanual = avi_ht_sim::bimanual::BimanualSession::new(config, &CameraRig::default_rig(), &glove).unwrap();
    avi_ht_sim::export::write_bimanual_recording(&bimanual, &two).unwrap();
    let one = dir.join("one.mcap");
    let sim = session(2, 0.5);
    avi_ht_sim::export::write_recording(&sim, &one).unwrap();
    let live = dir.join("live.mcap");
    live_like_recording(&live);
    let mut used = vec![false; documented.len()];
    for input in [&two, &one, &live] {
        let output = input.with_extension("foxglove.mcap");
        export(input, &output, FoxgloveOptions::default()).unwrap();
        for m in Recording::open(&output).unwrap().messages().unwrap() {
            let m = m.unwrap();
            let topic = m.channel.topic.as_str();
            if !topic.starts_with("/foxglove/") {
                continue;
            }
            let schema = m.channel.schema.as_ref().map(|s| s.name.clone()).unwrap_or_default();
            let row = documented.iter().position(|(patterns, _)| patterns.iter().any(|p| matches(p, topic)));
            let row = row.unwrap_or_else(|| panic!("{topic} is not in docs/foxglove.md"));
            assert_eq!(schema, documented[row].1, "{topic}'s schema");
            used[row] = true;
        }
    }
    let unused: Vec<_> = documented.iter().zip(&used).filter(|(_, u)| !**u).map(|(d, _)| &d.0).collect();
    assert!(unused.is_empty(), "documented, never written: {unused:?}");
}
