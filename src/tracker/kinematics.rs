//! What a published pose says of the hand's shape: the wrist, the joint angles, the landmarks
//! and the OpenXR joints, all from one hand model's forward kinematics (`docs/ipc.md`,
//! `docs/openxr.md`). Apart from the tracker so that the glove-rate poses can be written on the
//! fusion thread while the tracker works on a camera frame on another (`docs/daemon.md`,
//! "Glove-rate poses").

use glam::{DAffine3, DQuat};

use avi_ht_client::HandPose;
use avi_ht_core::hand::{HandModel, HandSide, NUM_DOFS, XrSkeleton, XrSkeletonError};

/// One hand model and side, with its OpenXR joints precomputed.
#[derive(Debug, Clone)]
pub struct PoseKinematics {
    hand: HandModel,
    side: HandSide,
    xr: XrSkeleton,
}

impl PoseKinematics {
    pub fn new(hand: &HandModel, side: HandSide) -> Result<Self, XrSkeletonError> {
        Ok(PoseKinematics { hand: hand.clone(), side, xr: XrSkeleton::new(hand, side)? })
    }

    /// Writes the wrist, angles, landmarks and OpenXR joints of the hand at `angles` and
    /// `rig_from_wrist` into `out`; the other fields are left as they are.
    pub fn write(&self, angles: &[f64; NUM_DOFS], rig_from_wrist: DAffine3, out: &mut HandPose) {
        let q = DQuat::from_mat3(&rig_from_wrist.matrix3).normalize();
        out.wrist_rotation_xyzw = [q.x as f32, q.y as f32, q.z as f32, q.w as f32];
        out.wrist_position_mm = rig_from_wrist.translation.as_vec3().to_array();
        for (dst, a) in out.joint_angles_rad.iter_mut().zip(angles) {
            *dst = *a as f32;
        }
        let frames = self.hand.skinning_frames(angles, rig_from_wrist, self.side);
        let landmarks = self.hand.skin_landmarks(&frames, self.side);
        for (dst, p) in out.landmarks_mm.iter_mut().zip(&landmarks) {
            *dst = p.as_vec3().to_array();
        }
        for (j, joint) in self.xr.pose(&frames, &landmarks).iter().enumerate() {
            out.xr_joint_position_mm[j] = joint.position_mm.as_vec3().to_array();
            let q = joint.orientation.as_quat();
            out.xr_joint_rotation_xyzw[j] = [q.x, q.y, q.z, q.w];
            out.xr_joint_radius_mm[j] = joint.radius_mm as f32;
        }
    }
}
