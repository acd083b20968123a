//! Writes `models/tests/fixtures/fk_parity.json` (FK cases the PyTorch hand model is tested on).
use std::path::Path;

use avi_ht_core::hand::parity::{FK_PARITY_FIXTURE, fk_parity_cases};

fn main() -> std::io::Result<()> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(FK_PARITY_FIXTURE);
    std::fs::create_dir_all(path.parent().unwrap())?;
    let cases = fk_parity_cases(&avi_ht_core::hand::default_left_hand(), 16, 20261213);
    std::fs::write(path, serde_json::to_string_pretty(&cases).unwrap() + "\n")
}
