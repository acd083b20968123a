//! Forward kinematics (product of exponentials) and landmark skinning.

use glam::{DAffine3, DMat3, DVec3};
use serde::{Deserialize, Serialize};

use super::model::{HandModel, NONE, NUM_DOFS, NUM_FRAMES, NUM_LANDMARKS};

/// Which hand. The model file describes a left hand; a right hand is its mirror image.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum HandSide {
    Left,
    Right,
}

impl HandSide {
    /// Both hands, left first.
    pub const BOTH: [HandSide; 2] = [HandSide::Left, HandSide::Right];

    /// "left" or "right", as in topics, service names and JSON.
    pub fn name(self) -> &'static str {
        match self {
            HandSide::Left => "left",
            HandSide::Right => "right",
        }
    }

    /// 0 for the left hand, 1 for the right (the order of `BOTH`).
    pub fn index(self) -> usize {
        match self {
            HandSide::Left => 0,
            HandSide::Right => 1,
        }
    }

    pub fn other(self) -> HandSide {
        match self {
            HandSide::Left => HandSide::Right,
            HandSide::Right => HandSide::Left,
        }
    }

    /// Reflection from the canonical (left) wrist frame to this hand's wrist frame.
    pub fn mirror(self) -> DMat3 {
        match self {
            HandSide::Left => DMat3::IDENTITY,
            HandSide::Right => DMat3::from_diagonal(DVec3::new(-1.0, 1.0, 1.0)),
        }
    }
}

/// Skinning frames (world_from_frame for frames 0..17) of a posed hand.
pub type SkinningFrames = [DAffine3; NUM_FRAMES];

impl HandModel {
    /// Rest-pose joint point `j` scaled to this subject, in the canonical wrist frame (mm).
    pub fn joint_point(&self, j: usize) -> DVec3 {
        DVec3::from_array(self.joint_rest_positions[j]) * self.hand_scale
    }

    pub fn joint_axis(&self, j: usize) -> DVec3 {
        DVec3::from_array(self.joint_rotation_axes[j])
    }

    /// Rest-pose landmark `l` scaled to this subject, in the canonical wrist frame (mm).
    pub fn landmark_rest(&self, l: usize) -> DVec3 {
        DVec3::from_array(self.landmark_rest_positions[l]) * self.hand_scale
    }

    /// wrist_from_joint transforms of every joint for the canonical (left) hand: the product of
    /// the local rotations from the root down to the joint, each about its rest axis and point.
    pub fn joint_transforms(&self, angles: &[f64; NUM_DOFS]) -> [DAffine3; NUM_DOFS] {
        let mut out = [DAffine3::IDENTITY; NUM_DOFS];
        let Some(order) = self.topological_order() else { return out };
        for j in order {
            let rotation = DMat3::from_axis_angle(self.joint_axis(j), angles[j]);
            let point = self.joint_point(j);
            let local = DAffine3 { matrix3: rotation, translation: point - rotation * point };
            let parent = self.joint_parent[j];
            out[j] = if parent == NONE { local } else { out[parent as usize] * local };
        }
        out
    }

    /// world_from_frame skinning matrices. `world_from_wrist` places the hand; for a right hand
    /// the canonical frames are conjugated by the mirror so they stay proper rotations.
    pub fn skinning_frames(
        &self,
        angles: &[f64; NUM_DOFS],
        world_from_wrist: DAffine3,
        side: HandSide,
    ) -> SkinningFrames {
        let joints = self.joint_transforms(angles);
        let mut depth_of_frame = [None::<usize>; NUM_FRAMES];
        let mut canonical = [DAffine3::IDENTITY; NUM_FRAMES];
        for j in 0..NUM_DOFS {
            let f = self.joint_frame_index[j];
            if f == NONE {
                continue;
            }
            let depth = self.depth(j);
            let slot = &mut depth_of_frame[f as usize];
            if slot.is_none_or(|d| depth > d) {
                *slot = Some(depth);
                canonical[f as usize] = joints[j];
            }
        }
        let mirror = DAffine3::from_mat3(side.mirror());
        canonical.map(|c| world_from_wrist * mirror * c * mirror)
    }

    fn depth(&self, mut j: usize) -> usize {
        let mut d = 0;
        while self.joint_parent[j] != NONE && d <= NUM_DOFS {
            j = self.joint_parent[j] as usize;
            d += 1;
        }
        d
    }

    /// The 21 landmarks (mm, in the frame of `world_from_wrist`'s output).
    pub fn landmarks(
        &self,
        angles: &[f64; NUM_DOFS],
        world_from_wrist: DAffine3,
        side: HandSide,
    ) -> [DVec3; NUM_LANDMARKS] {
        let frames = self.skinning_frames(angles, world_from_wrist, side);
        self.skin_landmarks(&frames, side)
    }

    pub fn skin_landmarks(&self, frames: &SkinningFrames, side: HandSide) -> [DVec3; NUM_LANDMARKS] {
        let mirror = side.mirror();
        std::array::from_fn(|l| {
            let rest = mirror * self.landmark_rest(l);
            let weights = self.landmark_rest_bone_weights[l];
            let bones = self.landmark_rest_bone_indices[l];
            (0..3)
                .filter(|&k| weights[k] > 0.0)
                .map(|k| frames[bones[k] as usize].transform_point3(rest) * weights[k])
                .sum()
        })
    }
}
