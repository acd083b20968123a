//! Shared forward-kinematics fixtures: the Python (PyTorch) hand model in `models/` is tested
//! against these cases, and a Rust test checks the committed file against this code, so the two
//! implementations cannot drift apart silently.

use glam::{DAffine3, DQuat, DVec3};
use serde::Serialize;

use super::{HandModel, HandSide, NUM_DOFS};
use crate::rng::Rng;

/// Where the fixture lives in the repository.
pub const FK_PARITY_FIXTURE: &str = "models/tests/fixtures/fk_parity.json";

#[derive(Debug, Serialize, PartialEq)]
pub struct FkCase {
    pub side: HandSide,
    pub hand_scale: f64,
    pub joint_angles: [f64; NUM_DOFS],
    /// Row-major 4x4.
    pub world_from_wrist: [[f64; 4]; 4],
    /// The 21 landmarks, mm.
    pub landmarks: Vec<[f64; 3]>,
}

/// `n` seeded cases: random angles inside the joint limits (wrist DoFs too), random wrist poses,
/// both sides, hand scales 0.85-1.15.
pub fn fk_parity_cases(model: &HandModel, n: usize, seed: u64) -> Vec<FkCase> {
    let mut rng = Rng::new(seed);
    (0..n)
        .map(|i| {
            let side = if i % 2 == 0 { HandSide::Left } else { HandSide::Right };
            let hand_scale = rng.range(0.85, 1.15);
            let scaled = model.scaled(hand_scale);
            let joint_angles: [f64; NUM_DOFS] = std::array::from_fn(|j| {
                let [lo, hi] = model.joint_limits[j];
                rng.range(lo, hi)
            });
            let axis = rng.normal3(1.0).normalize_or(DVec3::Z);
            let rotation = DQuat::from_axis_angle(axis, rng.range(-3.0, 3.0));
            let translation = rng.normal3(200.0);
            let wrist = DAffine3::from_rotation_translation(rotation, translation);
            let m = glam::DMat4::from(wrist).transpose().to_cols_array_2d();
            let landmarks = scaled.landmarks(&joint_angles, wrist, side).iter().map(|p| p.to_array()).collect();
            FkCase { side, hand_scale, joint_angles, world_from_wrist: m, landmarks }
        })
        .collect()
}
