//! Writes the default calibration files in `calib/` from the code that defines them.
use avi_ht_core::json::JsonFile;
use std::path::Path;

fn main() -> std::io::Result<()> {
    let calib = Path::new(env!("CARGO_MANIFEST_DIR")).join("calib");
    let hand = avi_ht_core::hand::default_left_hand();
    std::fs::write(calib.join("hand_model_default_left.json"), hand.to_json_string() + "\n")?;
    let glove = avi_ht_core::glove::GloveCalibration::default_for(&hand);
    std::fs::write(calib.join("glove_default.json"), glove.to_json_string() + "\n")?;
    let rig = avi_ht_core::camera::CameraRig::default_rig();
    std::fs::write(calib.join("camera_rig_default.json"), rig.to_json_string() + "\n")
}
