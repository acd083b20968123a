//! Re-acquisition: with no tracked pose to crop from (at start, after loss), try crops around a
//! few prior poses spread over where a hand usually is in front of the headset, keep the one the
//! model is most sure shows a hand, and refine by re-cropping around the model's own answer.

use glam::{DAffine3, DMat3, DQuat, DVec3};

use avi_ht_core::hand::HandSide;

/// A pose to crop around: the wrist in the rig and the finger angles.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Prior {
    pub rig_from_wrist: DAffine3,
    pub angles: [f64; avi_ht_core::hand::NUM_DOFS],
}

/// Wrist positions (rig frame, mm, right hand; x is mirrored for a left hand) and orientations
/// tried during acquisition. The rig looks along -z with +y up; the grid covers the middle 90% of
/// the wrist positions of the simulated sessions (mean (101, -112, -364) mm).
#[derive(Debug, Clone, PartialEq)]
pub struct AcquisitionGrid {
    pub positions_mm: Vec<[f64; 3]>,
    /// rig_from_wrist rotations (right hand), as rotation vectors (axis * angle, rad).
    pub rotations: Vec<[f64; 3]>,
    /// Re-crops around the best candidate's answer.
    pub refine_iterations: usize,
}

impl Default for AcquisitionGrid {
    fn default() -> Self {
        let mut positions_mm = Vec::new();
        for y in [-230.0, -110.0, 0.0] {
            for x in [40.0, 150.0] {
                positions_mm.push([x, y, -370.0]);
            }
        }
        // The mean wrist orientation of the simulated sessions, and that turned 60 degrees
        // either way about the forearm's long axis.
        let mean = DQuat::from_mat3(&DMat3::from_cols(
            DVec3::new(0.547, 0.203, 0.812),
            DVec3::new(0.477, 0.721, -0.502),
            DVec3::new(-0.688, 0.662, 0.298),
        ))
        .normalize();
        let roll = |deg: f64| (mean * DQuat::from_rotation_y(deg.to_radians())).to_scaled_axis().to_array();
        AcquisitionGrid { positions_mm, rotations: vec![roll(0.0), roll(60.0), roll(-60.0)], refine_iterations: 2 }
    }
}

impl AcquisitionGrid {
    /// The candidate priors for `side`, with the fingers at `neutral`.
    pub fn candidates(&self, side: HandSide, neutral: [f64; avi_ht_core::hand::NUM_DOFS]) -> Vec<Prior> {
        // The grid is for a right hand; a left hand is its image in the rig's x = 0 plane.
        let mirror = match side {
            HandSide::Right => DMat3::IDENTITY,
            HandSide::Left => DMat3::from_diagonal(DVec3::new(-1.0, 1.0, 1.0)),
        };
        let mut out = Vec::with_capacity(self.positions_mm.len() * self.rotations.len());
        for p in &self.positions_mm {
            for r in &self.rotations {
                let rotation = DMat3::from_quat(DQuat::from_scaled_axis(DVec3::from_array(*r)));
                let rig_from_wrist =
                    DAffine3 { matrix3: mirror * rotation * mirror, translation: mirror * DVec3::from_array(*p) };
                out.push(Prior { rig_from_wrist, angles: neutral });
            }
        }
        out
    }
}
