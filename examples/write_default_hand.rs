//! Writes `calib/hand_model_default_left.json` from the code's default hand.
fn main() -> std::io::Result<()> {
    let json = avi_ht::hand::default_left_hand().to_json_string();
    std::fs::write(concat!(env!("CARGO_MANIFEST_DIR"), "/calib/hand_model_default_left.json"), json + "\n")
}
