//! Simulated subjects: hand size, how they move, where they sit.

use glam::DVec3;
use serde::Serialize;

use avi_ht_core::rng::Rng;

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Subject {
    pub id: u32,
    /// Uniform scale of the default hand (hand length 187 mm at 1.0).
    pub hand_scale: f64,
    /// Amplitude of physiological tremor at the wrist, mm.
    pub tremor_mm: f64,
    /// Tempo multiplier of every cycle.
    pub speed: f64,
    /// Eye point (rig origin) in the world, mm.
    pub head_position: DVec3,
    /// How far the head is pitched down, radians.
    pub head_pitch: f64,
    /// Where a right hand grasps, mm (left-handed sessions are the mirror image).
    pub work_point: DVec3,
}

impl Subject {
    /// Subject `id`, deterministic: hand lengths span roughly the 5th to 95th percentile of adults.
    pub fn new(id: u32) -> Self {
        let mut rng = Rng::new(0x5B_1EC7 ^ (id as u64).wrapping_mul(0x9E37_79B9));
        let hand_scale = 0.86 + 0.26 * rng.uniform();
        let head = DVec3::new(0.0, 1240.0 + rng.range(-60.0, 60.0), 0.0);
        let reach = 0.9 + 0.2 * hand_scale;
        Subject {
            id,
            hand_scale,
            tremor_mm: rng.range(0.08, 0.35),
            speed: rng.range(0.85, 1.2),
            head_position: head,
            head_pitch: rng.range(0.30, 0.45),
            work_point: head
                + DVec3::new(rng.range(40.0, 100.0), rng.range(-300.0, -250.0), -rng.range(270.0, 330.0) * reach),
        }
    }
}
