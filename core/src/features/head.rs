//! The headset's gravity direction for a camera frame, from the head tracker's poses: the one
//! input that ties the glove's gravity vectors (each in its own sensor's frame) to the rig, so
//! a fused model can correct the wrist's tilt when vision cannot see it (`imu-features.md`).
//! Shared by the dataset export and the tracker.

use glam::{DAffine3, DMat3, DVec3, Vec3};

use crate::hand::HandSide;
use crate::recording::HeadPoseMessage;

/// A pose further than this from the frame's exposure is not used (the tracker lost it).
pub const MAX_HEAD_POSE_GAP_NS: u64 = 50_000_000;
/// Poses kept: 320 ms at 200 Hz, more than a frame can lag behind the newest pose.
const KEPT: usize = 64;

/// A head pose and when it reached the host (the ring item from a source to the fusion thread).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReceivedHeadPose {
    pub receive_ns: u64,
    pub pose: HeadPoseMessage,
}

impl ReceivedHeadPose {
    pub fn empty() -> Self {
        ReceivedHeadPose { receive_ns: 0, pose: HeadPoseMessage::from_world_from_rig(0, DAffine3::IDENTITY, false) }
    }
}

/// The newest head poses, in arrival order; fixed size, no allocation.
#[derive(Debug, Clone)]
pub struct HeadPoseTrack {
    poses: [Option<ReceivedHeadPose>; KEPT],
    next: usize,
}

impl Default for HeadPoseTrack {
    fn default() -> Self {
        HeadPoseTrack { poses: [None; KEPT], next: 0 }
    }
}

impl HeadPoseTrack {
    pub fn push(&mut self, pose: ReceivedHeadPose) {
        self.poses[self.next] = Some(pose);
        self.next = (self.next + 1) % KEPT;
    }

    /// Of the poses that had reached the host by `received_by_ns` (a frame's arrival: what a
    /// tracker has then, however far a replay has read ahead), the one nearest in time to
    /// `at_ns`, if it is within `MAX_HEAD_POSE_GAP_NS` and the runtime was tracking then.
    pub fn nearest(&self, at_ns: u64, received_by_ns: u64) -> Option<&HeadPoseMessage> {
        let nearest = self
            .poses
            .iter()
            .flatten()
            .filter(|p| p.receive_ns <= received_by_ns)
            .map(|p| &p.pose)
            .min_by_key(|p| p.time_ns.abs_diff(at_ns))?;
        (nearest.time_ns.abs_diff(at_ns) <= MAX_HEAD_POSE_GAP_NS && nearest.is_tracking()).then_some(nearest)
    }

    /// Unit vector towards the ground in the rig frame at `at_ns`, if the headset knows it.
    pub fn gravity_in_rig(&self, at_ns: u64, received_by_ns: u64) -> Option<DVec3> {
        self.nearest(at_ns, received_by_ns).map(|p| gravity_in_rig(&p.world_from_rig().matrix3))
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

    /// A pose received 2 ms after its instant.
    fn pose(time_ns: u64, world_from_rig: DAffine3, tracking: bool) -> ReceivedHeadPose {
        ReceivedHeadPose {
            receive_ns: time_ns + 2_000_000,
            pose: HeadPoseMessage::from_world_from_rig(time_ns, world_from_rig, tracking),
        }
    }
    const LATER: u64 = u64::MAX;

    #[test]
    fn a_level_headset_sees_gravity_along_its_minus_y_and_a_pitched_one_tilted() {
        let mut track = HeadPoseTrack::default();
        track.push(pose(1_000_000_000, DAffine3::IDENTITY, true));
        assert!(track.gravity_in_rig(1_000_000_000, 1_001_000_000).is_none(), "not yet received");
        let g = track.gravity_in_rig(1_000_000_000, LATER).expect("a pose at that time");
        assert!((g - DVec3::NEG_Y).length() < 1e-6, "{g}");
        // Pitched by 0.4 rad about the rig's x axis: gravity turns by 0.4 rad in the y-z plane.
        let pitched = DAffine3::from_rotation_x(-0.4);
        track.push(pose(1_005_000_000, pitched, true));
        let g = track.gravity_in_rig(1_005_000_000, LATER).expect("the newer pose");
        assert!((g.length() - 1.0).abs() < 1e-6);
        assert!((g.y + 0.4f64.cos()).abs() < 1e-6 && (g.z.abs() - 0.4f64.sin()).abs() < 1e-6, "{g}");
    }

    #[test]
    fn the_nearest_received_pose_in_time_is_used_and_none_beyond_the_gap_or_without_tracking() {
        let mut track = HeadPoseTrack::default();
        for k in 0..80u64 {
            track.push(pose(k * 5_000_000, DAffine3::from_rotation_z(k as f64 * 0.01), true));
        }
        // 351 ms: between poses 70 (350 ms) and 71 (355 ms), nearer 70.
        assert_eq!(track.nearest(351_000_000, LATER).map(|p| p.time_ns), Some(350_000_000));
        // A frame that arrived at 354 ms only has the poses received by then (up to 350 ms)...
        assert_eq!(track.nearest(356_000_000, 354_000_000).map(|p| p.time_ns), Some(350_000_000));
        // ...and given everything, the nearest to 356 ms is 355 ms.
        assert_eq!(track.nearest(356_000_000, LATER).map(|p| p.time_ns), Some(355_000_000));
        // Only the last 64 are kept (pose 16 at 80 ms onwards): at 40 ms pose 8 is gone and the
        // nearest kept one is 40 ms away; at 25 ms nothing is near enough.
        assert_eq!(track.nearest(40_000_000, LATER).map(|p| p.time_ns), Some(80_000_000));
        assert!(track.nearest(25_000_000, LATER).is_none());
        assert!(track.nearest(395_000_000 + MAX_HEAD_POSE_GAP_NS + 1, LATER).is_none(), "too far past the newest");
        track.push(pose(400_000_000, DAffine3::IDENTITY, false));
        assert!(track.gravity_in_rig(400_000_000, LATER).is_none(), "not tracking");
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
