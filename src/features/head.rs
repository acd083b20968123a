//! The headset's gravity direction for a camera frame, from the head tracker's poses: the one
//! input that ties the glove's gravity vectors (each in its own sensor's frame) to the rig, so
//! a fused model can correct the wrist's tilt when vision cannot see it (`imu-features.md`).
//! Shared by the dataset export and the tracker.

use glam::{DMat3, DVec3, Vec3};

use crate::hand::HandSide;
use crate::recording::HeadPoseMessage;

/// A pose further than this from the frame's exposure is not used (the tracker lost it).
pub const MAX_HEAD_POSE_GAP_NS: u64 = 50_000_000;
const KEPT: usize = 8;

/// A head pose and when it reached the host (the ring item from a source to the fusion thread).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReceivedHeadPose {
    pub receive_ns: u64,
    pub pose: HeadPoseMessage,
}

impl ReceivedHeadPose {
    pub fn empty() -> Self {
        ReceivedHeadPose {
            receive_ns: 0,
            pose: HeadPoseMessage { time_ns: 0, flags: 0, rotation_wxyz: [1.0, 0.0, 0.0, 0.0], translation_mm: [0.0; 3] },
        }
    }
}

/// The newest few head poses, in arrival order; fixed size, no allocation.
#[derive(Debug, Clone, Default)]
pub struct HeadPoseTrack {
    poses: [Option<HeadPoseMessage>; KEPT],
    next: usize,
    received: u64,
}

impl HeadPoseTrack {
    pub fn push(&mut self, pose: HeadPoseMessage) {
        self.poses[self.next] = Some(pose);
        self.next = (self.next + 1) % KEPT;
        self.received += 1;
    }

    pub fn received(&self) -> u64 {
        self.received
    }

    /// Forget every pose (the head tracker went away).
    pub fn clear(&mut self) {
        self.poses = [None; KEPT];
    }

    /// The pose nearest in time to `at_ns`, if one is within `MAX_HEAD_POSE_GAP_NS` and the
    /// runtime was tracking then.
    pub fn nearest(&self, at_ns: u64) -> Option<&HeadPoseMessage> {
        let nearest = self.poses.iter().flatten().min_by_key(|p| p.time_ns.abs_diff(at_ns))?;
        (nearest.time_ns.abs_diff(at_ns) <= MAX_HEAD_POSE_GAP_NS && nearest.is_tracking()).then_some(nearest)
    }

    /// Unit vector towards the ground in the rig frame at `at_ns`, if the headset knows it.
    pub fn gravity_in_rig(&self, at_ns: u64) -> Option<DVec3> {
        self.nearest(at_ns).map(|p| gravity_in_rig(&p.world_from_rig().matrix3))
    }
}

/// Towards the ground (the world's -y) in the rig frame.
pub fn gravity_in_rig(world_from_rig: &DMat3) -> DVec3 {
    world_from_rig.transpose() * DVec3::NEG_Y
}

/// The model's `gravity_in_rig` input (`model-contract.md`): the model sees left hands only, so
/// for a right hand the vector is mirrored like the crops and IMU features (x negated); zeros
/// when the headset's orientation is unknown.
pub fn model_gravity(gravity_in_rig: Option<DVec3>, side: HandSide) -> [f32; 3] {
    match gravity_in_rig {
        None => [0.0; 3],
        Some(g) => {
            let g = g.normalize_or_zero().as_vec3();
            let g = if side == HandSide::Right { Vec3::new(-g.x, g.y, g.z) } else { g };
            g.to_array()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DAffine3;

    fn pose(time_ns: u64, world_from_rig: DAffine3, tracking: bool) -> HeadPoseMessage {
        HeadPoseMessage::from_world_from_rig(time_ns, world_from_rig, tracking)
    }

    #[test]
    fn a_level_headset_sees_gravity_along_its_minus_y_and_a_pitched_one_tilted() {
        let mut track = HeadPoseTrack::default();
        track.push(pose(1_000_000_000, DAffine3::IDENTITY, true));
        let g = track.gravity_in_rig(1_000_000_000).expect("a pose at that time");
        assert!((g - DVec3::NEG_Y).length() < 1e-6, "{g}");
        // Pitched by 0.4 rad about the rig's x axis: gravity turns by 0.4 rad in the y-z plane.
        let pitched = DAffine3::from_rotation_x(-0.4);
        track.push(pose(1_005_000_000, pitched, true));
        let g = track.gravity_in_rig(1_005_000_000).expect("the newer pose");
        assert!((g.length() - 1.0).abs() < 1e-6);
        assert!((g.y + 0.4f64.cos()).abs() < 1e-6 && (g.z.abs() - 0.4f64.sin()).abs() < 1e-6, "{g}");
    }

    #[test]
    fn the_nearest_pose_in_time_is_used_and_none_beyond_the_gap_or_without_tracking() {
        let mut track = HeadPoseTrack::default();
        for k in 0..20u64 {
            track.push(pose(k * 5_000_000, DAffine3::from_rotation_z(k as f64 * 0.01), true));
        }
        // 51 ms: between poses 10 (50 ms) and 11 (55 ms), nearer 10.
        let got = track.nearest(51_000_000).expect("in range");
        assert_eq!(got.time_ns, 50_000_000);
        // Only the last 8 are kept: pose 5 (25 ms) is gone, the nearest then is 12 (60 ms).
        assert_eq!(track.nearest(25_000_000).map(|p| p.time_ns), Some(60_000_000));
        assert!(track.nearest(95_000_000 + MAX_HEAD_POSE_GAP_NS + 1).is_none(), "too far past the newest");
        track.push(pose(100_000_000, DAffine3::IDENTITY, false));
        assert!(track.gravity_in_rig(100_000_000).is_none(), "not tracking");
        track.clear();
        assert!(track.nearest(95_000_000).is_none());
    }

    #[test]
    fn a_right_hand_gets_the_mirrored_vector_and_an_unknown_one_zeros() {
        let g = DVec3::new(0.3, -0.9, 0.1).normalize();
        let left = model_gravity(Some(g), HandSide::Left);
        let right = model_gravity(Some(g), HandSide::Right);
        assert!((left[0] - g.x as f32).abs() < 1e-6 && (right[0] + g.x as f32).abs() < 1e-6);
        assert_eq!(left[1..], right[1..]);
        assert_eq!(model_gravity(None, HandSide::Right), [0.0; 3]);
    }
}
