//! Writes the fuzzers' seed corpora (`fuzz/corpus/<target>/seed-*`) from a short simulated
//! session on a tiny camera rig (so a whole recording is a few hundred KB) and the committed
//! calibration and deploy files. Deterministic: the same seeds every run.
//! `cargo run --release -p avi-ht-tools --example fuzz_seeds -- fuzz/corpus`

use std::path::{Path, PathBuf};

use avi_ht_core::camera::CameraRig;
use avi_ht_core::glove::GloveCalibration;
use avi_ht_core::hand::{HandSide, default_left_hand};
use avi_ht_core::recording::{Recording, topics};
use avi_ht_drivers::glove::DeviceConfig;
use avi_ht_sim::activities::activity_names;
use avi_ht_sim::session::{SessionConfig, SimSession};

fn write(dir: &Path, name: &str, bytes: &[u8]) {
    std::fs::create_dir_all(dir).unwrap();
    std::fs::write(dir.join(name), bytes).unwrap();
}

fn main() {
    let out = PathBuf::from(std::env::args().nth(1).unwrap_or_else(|| "fuzz/corpus".into()));
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    // A 64x52 rig (the default one scaled down by 10) keeps images to 3 KB.
    let mut rig = CameraRig::default_rig();
    for c in &mut rig.cameras {
        c.width = 64;
        c.height = 52;
        c.fx /= 10.0;
        c.fy /= 10.0;
        c.cx = (c.cx + 0.5) / 10.0 - 0.5;
        c.cy = (c.cy + 0.5) / 10.0 - 0.5;
    }
    let activity = activity_names().iter().position(|n| *n == "opening_jar").unwrap();
    let mut config = SessionConfig::new(activity, 5, 0, 0.4);
    config.side = HandSide::Right;
    let glove = GloveCalibration::default_for(&default_left_hand());
    let sim = SimSession::new(config, &rig, &glove).unwrap();
    let scratch = std::env::temp_dir().join("avi-ht-fuzz-seed.mcap");
    avi_ht_sim::export::write_recording(&sim, &scratch).unwrap();
    let recording_bytes = std::fs::read(&scratch).unwrap();
    write(&out.join("recording"), "seed-session", &recording_bytes);
    // Cut off halfway: the replay's error path.
    write(&out.join("recording"), "seed-cut", &recording_bytes[..recording_bytes.len() / 2]);

    let recording = Recording::open(&scratch).unwrap();
    let (mut info, mut reports, mut images, mut head, mut json) =
        (None, Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for m in recording.messages().unwrap() {
        let m = m.unwrap();
        match m.channel.topic.as_str() {
            topics::GLOVE_INFO => info = Some(m.data.to_vec()),
            topics::GLOVE_HID => reports.push(m.data.to_vec()),
            topics::HEAD_POSE => head.push(m.data.to_vec()),
            topics::CALIBRATION | topics::GROUND_TRUTH if json.len() < 3 => json.push(m.data.to_vec()),
            t if t.starts_with("/camera") && images.len() < 2 => images.push(m.data.to_vec()),
            _ => {}
        }
    }
    let info = info.expect("the session has a device-information report");
    // The glove stream: the info report, then 60 samples' reports; and one with a sample lost.
    let mut stream = info.clone();
    reports.iter().take(180).for_each(|r| stream.extend_from_slice(r));
    write(&out.join("glove_reports"), "seed-stream", &stream);
    let mut lossy = info.clone();
    reports.iter().take(90).enumerate().filter(|(k, _)| k % 7 != 3).for_each(|(_, r)| lossy.extend_from_slice(r));
    write(&out.join("glove_reports"), "seed-lossy", &lossy);
    write(&out.join("feature_reports"), "seed-info", &info);
    write(&out.join("feature_reports"), "seed-config", &DeviceConfig::default().encode());
    for (k, image) in images.iter().enumerate() {
        write(&out.join("message_layouts"), &format!("seed-image-{k}"), image);
    }
    for (k, pose) in head.iter().take(2).enumerate() {
        write(&out.join("message_layouts"), &format!("seed-head-pose-{k}"), pose);
    }
    for (k, message) in json.iter().enumerate() {
        write(&out.join("calibration_json"), &format!("seed-message-{k}.json"), message);
    }
    for name in ["camera_rig_default.json", "glove_default.json", "hand_model_default_left.json"] {
        write(
            &out.join("calibration_json"),
            &format!("seed-{name}"),
            &std::fs::read(root.join("calib").join(name)).unwrap(),
        );
    }
    for name in ["avi-htd.toml", "replay-demo.toml"] {
        write(
            &out.join("config_toml"),
            &format!("seed-{name}"),
            &std::fs::read(root.join("deploy").join(name)).unwrap(),
        );
    }
    std::fs::remove_file(&scratch).ok();
    println!("wrote seeds under {}", out.display());
}
