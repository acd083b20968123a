//! The hand as OpenXR's 26 hand joints (`XR_EXT_hand_tracking`): a pose and a radius per joint,
//! from the hand model's forward kinematics. Conventions and the mapping from our 21 landmarks:
//! `docs/openxr.md`.
//!
//! Each joint's frame follows OpenXR: +Z along the bone, away from the fingertip; +Y out of the
//! back of the hand, perpendicular to the nail; +X by the right-hand rule. The hand model gives
//! the bones and their flexion axes; the nail's side is the side a flexion curls away from, so
//! a calibrated model (UmeTrack's file, say) gets its own joint frames without a table of ours.

use glam::{DAffine3, DMat3, DQuat, DVec3};

use super::kinematics::{HandSide, SkinningFrames};
use super::model::{HandModel, NONE, NUM_FRAMES, NUM_LANDMARKS};

/// OpenXR's `XR_HAND_JOINT_COUNT_EXT`.
pub const XR_JOINT_COUNT: usize = 26;

/// OpenXR's joint names (`XrHandJointEXT`), in its order.
pub const XR_JOINT_NAMES: [&str; XR_JOINT_COUNT] = [
    "PALM",
    "WRIST",
    "THUMB_METACARPAL",
    "THUMB_PROXIMAL",
    "THUMB_DISTAL",
    "THUMB_TIP",
    "INDEX_METACARPAL",
    "INDEX_PROXIMAL",
    "INDEX_INTERMEDIATE",
    "INDEX_DISTAL",
    "INDEX_TIP",
    "MIDDLE_METACARPAL",
    "MIDDLE_PROXIMAL",
    "MIDDLE_INTERMEDIATE",
    "MIDDLE_DISTAL",
    "MIDDLE_TIP",
    "RING_METACARPAL",
    "RING_PROXIMAL",
    "RING_INTERMEDIATE",
    "RING_DISTAL",
    "RING_TIP",
    "LITTLE_METACARPAL",
    "LITTLE_PROXIMAL",
    "LITTLE_INTERMEDIATE",
    "LITTLE_DISTAL",
    "LITTLE_TIP",
];

/// Where a long finger's metacarpal joint (its carpometacarpal joint, which our landmarks do not
/// have) sits: this share of the way from the wrist landmark to the finger's MCP landmark, at
/// rest, rigid with the wrist. Our convention (`docs/openxr.md`): adult metacarpals are about 70%
/// of the wrist-to-knuckle distance.
pub const METACARPAL_BASE_SHARE: f64 = 0.3;

/// Joint radii (skin to the joint's centre) at `hand_scale` 1, mm, in OpenXR order. Our own
/// numbers: half the breadth of an adult hand at each joint, rounded, shrinking towards the tips
/// and from the middle finger to the little finger (`docs/openxr.md`).
pub const XR_JOINT_RADII_MM: [f64; XR_JOINT_COUNT] = [
    16.0, 18.0, // palm, wrist
    15.0, 12.0, 10.5, 9.5, // thumb: metacarpal, proximal, distal, tip
    13.0, 11.0, 9.5, 8.5, 7.5, // index: metacarpal, proximal, intermediate, distal, tip
    13.0, 11.5, 10.0, 9.0, 8.0, // middle
    12.5, 10.5, 9.0, 8.0, 7.0, // ring
    12.0, 9.0, 8.0, 7.0, 6.5, // little
];

/// One joint: position (mm) and orientation in the frame `world_from_wrist` maps to, radius (mm).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct XrJointPose {
    pub position_mm: DVec3,
    pub orientation: DQuat,
    pub radius_mm: f64,
}

/// Where a joint's position comes from.
#[derive(Debug, Clone, Copy)]
enum Anchor {
    /// A published landmark (so the joint and the landmark agree to the bit).
    Landmark(usize),
    /// A point fixed in a skinning frame, rest coordinates of this hand's side, mm.
    Point { frame: usize, rest_mm: DVec3 },
}

#[derive(Debug, Clone, Copy)]
struct XrJointRest {
    anchor: Anchor,
    /// The skinning frame whose rotation turns the joint.
    frame: usize,
    /// frame_from_joint at rest: the OpenXR axes in this side's rest wrist coordinates.
    rest_rotation: DMat3,
}

/// The 26 joints of one hand model and side, precomputed so that a pose costs 26 rotations.
#[derive(Debug, Clone)]
pub struct XrSkeleton {
    joints: [XrJointRest; XR_JOINT_COUNT],
    radii_mm: [f64; XR_JOINT_COUNT],
}

/// A long finger's chain in our model: its landmarks from the knuckle outwards and the DoF
/// whose axis flexes each bone, MCP_FE, PIP_FE, DIP_FE (`docs/hand-model.md`).
struct Finger {
    /// MCP, PIP, DIP landmarks, then the tip's.
    landmarks: [usize; 4],
    flexion_dofs: [usize; 3],
}

const THUMB_LANDMARKS: [usize; 3] = [6, 7, 0]; // MCP, IP, tip
const THUMB_FLEXION_DOFS: [usize; 3] = [0, 2, 3]; // CMC_FE, MCP_FE, IP_FE
const LONG_FINGERS: [Finger; 4] = [
    Finger { landmarks: [8, 9, 10, 1], flexion_dofs: [5, 6, 7] },
    Finger { landmarks: [11, 12, 13, 2], flexion_dofs: [9, 10, 11] },
    Finger { landmarks: [14, 15, 16, 3], flexion_dofs: [13, 14, 15] },
    Finger { landmarks: [17, 18, 19, 4], flexion_dofs: [17, 18, 19] },
];
const WRIST: usize = 5;
const PALM_CENTER: usize = 20;
const MIDDLE_MCP: usize = 11;
const MIDDLE_MCP_FE: usize = 9;
const WRIST_FRAME: usize = 1;

impl XrSkeleton {
    /// The joints of `model` for `side`. Refused, naming the joint, when a bone has no length or
    /// its flexion axis lies along it (no nail side to point +Y at). The tracker builds it at
    /// start, so such a model stops the daemon there with this message.
    pub fn new(model: &HandModel, side: HandSide) -> Result<Self, XrSkeletonError> {
        let mirror = side.mirror();
        let lm = |l: usize| model.landmark_rest(l);
        let frame_of = |dof: usize| -> Result<usize, XrSkeletonError> {
            let f = model.joint_frame_index.get(dof).copied().unwrap_or(NONE);
            if f == NONE || f as usize >= NUM_FRAMES {
                return Err(degenerate(dof_joint(dof), "its flexion DoF drives no skinning frame"));
            }
            Ok(f as usize)
        };
        // OpenXR axes at rest for a bone from `from` towards `to`, flexed about `axis` (all in
        // the canonical left wrist frame), expressed in this side's rest wrist frame.
        let axes = |joint: usize, from: DVec3, to: DVec3, axis: DVec3| -> Result<DMat3, XrSkeletonError> {
            let along = to - from;
            if along.length() < 1e-6 {
                return Err(degenerate(joint, "its bone has no length"));
            }
            // A flexion moves the bone's far end towards the palm: axis x along. The nail faces away.
            let palmward = axis.cross(along);
            if palmward.length() < 1e-6 * along.length() {
                return Err(degenerate(joint, "its flexion axis lies along its bone"));
            }
            // The mirror maps directions and (see docs/hand-model.md) the palm side alike.
            let z = -(mirror * along).normalize();
            let y = -(mirror * palmward).reject_from(z).normalize();
            Ok(DMat3::from_cols(y.cross(z), y, z))
        };
        let at_landmark = |l: usize| Anchor::Landmark(l);
        let point = |frame: usize, canonical_mm: DVec3| Anchor::Point { frame, rest_mm: mirror * canonical_mm };

        let mut joints =
            [XrJointRest { anchor: at_landmark(WRIST), frame: WRIST_FRAME, rest_rotation: DMat3::IDENTITY };
                XR_JOINT_COUNT];
        let palm_axes = axes(0, lm(WRIST), lm(MIDDLE_MCP), model.joint_axis(MIDDLE_MCP_FE))?;
        joints[0] = XrJointRest { anchor: at_landmark(PALM_CENTER), frame: WRIST_FRAME, rest_rotation: palm_axes };
        joints[1] = XrJointRest { anchor: at_landmark(WRIST), frame: WRIST_FRAME, rest_rotation: palm_axes };

        // Thumb: the metacarpal joint is the CMC (the joint point of CMC_FE), then MCP, IP, tip.
        let cmc = model.joint_point(THUMB_FLEXION_DOFS[0]);
        let chain = [cmc, lm(THUMB_LANDMARKS[0]), lm(THUMB_LANDMARKS[1]), lm(THUMB_LANDMARKS[2])];
        for b in 0..3 {
            let dof = THUMB_FLEXION_DOFS[b];
            let frame = frame_of(dof)?;
            let rest_rotation = axes(2 + b, chain[b], chain[b + 1], model.joint_axis(dof))?;
            let anchor = if b == 0 { point(frame, cmc) } else { at_landmark(THUMB_LANDMARKS[b - 1]) };
            joints[2 + b] = XrJointRest { anchor, frame, rest_rotation };
        }
        joints[5] = XrJointRest { anchor: at_landmark(THUMB_LANDMARKS[2]), ..joints[4] };

        // Long fingers: metacarpal (rigid with the wrist), proximal, intermediate, distal, tip.
        for (f, finger) in LONG_FINGERS.iter().enumerate() {
            let j0 = 6 + 5 * f;
            let mcp = lm(finger.landmarks[0]);
            let base = lm(WRIST) + (mcp - lm(WRIST)) * METACARPAL_BASE_SHARE;
            let rest_rotation = axes(j0, base, mcp, model.joint_axis(finger.flexion_dofs[0]))?;
            joints[j0] = XrJointRest { anchor: point(WRIST_FRAME, base), frame: WRIST_FRAME, rest_rotation };
            for b in 0..3 {
                let dof = finger.flexion_dofs[b];
                let (from, to) = (lm(finger.landmarks[b]), lm(finger.landmarks[b + 1]));
                let rest_rotation = axes(j0 + 1 + b, from, to, model.joint_axis(dof))?;
                joints[j0 + 1 + b] =
                    XrJointRest { anchor: at_landmark(finger.landmarks[b]), frame: frame_of(dof)?, rest_rotation };
            }
            joints[j0 + 4] = XrJointRest { anchor: at_landmark(finger.landmarks[3]), ..joints[j0 + 3] };
        }
        let radii_mm = XR_JOINT_RADII_MM.map(|r| r * model.hand_scale);
        Ok(XrSkeleton { joints, radii_mm })
    }

    /// The 26 joints of a posed hand, from its skinning frames and its landmarks (both from
    /// `HandModel::skinning_frames` / `skin_landmarks` of the same pose and side).
    pub fn pose(&self, frames: &SkinningFrames, landmarks: &[DVec3; NUM_LANDMARKS]) -> [XrJointPose; XR_JOINT_COUNT] {
        std::array::from_fn(|j| {
            let rest = &self.joints[j];
            let world_from_frame: &DAffine3 = &frames[rest.frame];
            let position_mm = match rest.anchor {
                Anchor::Landmark(l) => landmarks[l],
                Anchor::Point { frame, rest_mm } => frames[frame].transform_point3(rest_mm),
            };
            let orientation = DQuat::from_mat3(&(world_from_frame.matrix3 * rest.rest_rotation)).normalize();
            XrJointPose { position_mm, orientation, radius_mm: self.radii_mm[j] }
        })
    }
}

/// A hand model whose bones give a joint no OpenXR frame.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("the hand model gives OpenXR joint {joint} no orientation: {why}")]
pub struct XrSkeletonError {
    pub joint: &'static str,
    pub why: &'static str,
}

/// The OpenXR joint a flexion DoF's bone starts at (for error messages).
fn dof_joint(dof: usize) -> usize {
    match dof {
        0 => 2,
        2 => 3,
        3 => 4,
        d => {
            let finger = LONG_FINGERS.iter().position(|f| f.flexion_dofs.contains(&d)).unwrap_or(0);
            let b = LONG_FINGERS[finger].flexion_dofs.iter().position(|&x| x == d).unwrap_or(0);
            7 + 5 * finger + b
        }
    }
}

fn degenerate(joint: usize, why: &'static str) -> XrSkeletonError {
    XrSkeletonError { joint: XR_JOINT_NAMES[joint], why }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::hand::default_left_hand;

    fn posed(
        side: HandSide,
        angles: &[f64; 22],
        world_from_wrist: DAffine3,
    ) -> ([XrJointPose; XR_JOINT_COUNT], [DVec3; NUM_LANDMARKS]) {
        let model = default_left_hand();
        let frames = model.skinning_frames(angles, world_from_wrist, side);
        let landmarks = model.skin_landmarks(&frames, side);
        (XrSkeleton::new(&model, side).unwrap().pose(&frames, &landmarks), landmarks)
    }

    fn axis(q: DQuat, v: DVec3) -> DVec3 {
        q * v
    }

    /// Every finger joint's +Z points from the next joint towards it (away from the tip), its
    /// frame is a proper rotation, for both hands and a flexed, turned pose.
    #[test]
    fn z_runs_along_each_bone_away_from_the_tip() {
        let model = default_left_hand();
        let mut angles = model.neutral_pose();
        angles[6] = 1.2;
        let world = DAffine3::from_rotation_translation(
            DQuat::from_euler(glam::EulerRot::XYZ, 0.4, -1.1, 0.3),
            DVec3::new(10.0, -200.0, -350.0),
        );
        for side in [HandSide::Left, HandSide::Right] {
            let (joints, _) = posed(side, &angles, world);
            // (joint, next joint along the finger)
            let mut pairs = vec![(2, 3), (3, 4), (4, 5)];
            for f in 0..4 {
                let j0 = 6 + 5 * f;
                pairs.extend([(j0, j0 + 1), (j0 + 1, j0 + 2), (j0 + 2, j0 + 3), (j0 + 3, j0 + 4)]);
            }
            for (a, b) in pairs {
                let want = (joints[a].position_mm - joints[b].position_mm).normalize();
                let z = axis(joints[a].orientation, DVec3::Z);
                assert!(z.dot(want) > 0.9999, "{side:?} {}: +Z {z} is not along {want}", XR_JOINT_NAMES[a]);
            }
            for j in &joints {
                let m = DMat3::from_quat(j.orientation);
                assert!((m.determinant() - 1.0).abs() < 1e-9);
            }
        }
    }

    /// In the open (rest) pose +Y of every long-finger joint is the back of the hand, the palm
    /// and wrist included; a flexed finger's intermediate joint turns its +Y with the bone.
    #[test]
    fn y_leaves_the_back_of_the_hand() {
        let rest = [0.0; 22];
        for side in [HandSide::Left, HandSide::Right] {
            let (joints, _) = posed(side, &rest, DAffine3::IDENTITY);
            for j in (0..2).chain(6..26) {
                let y = axis(joints[j].orientation, DVec3::Y);
                // The default hand's back faces +y in both sides' wrist frames.
                assert!(y.dot(DVec3::Y) > 0.999, "{side:?} {}: +Y {y}", XR_JOINT_NAMES[j]);
            }
            // The thumb's nail faces away from where it flexes to (across the palm, -y -z).
            for j in 2..6 {
                let y = axis(joints[j].orientation, DVec3::Y);
                assert!(y.y > 0.3 && y.z > 0.3, "{side:?} {}: +Y {y}", XR_JOINT_NAMES[j]);
            }
        }
        let mut angles = rest;
        angles[6] = std::f64::consts::FRAC_PI_2; // index PIP at 90 degrees
        let (joints, _) = posed(HandSide::Left, &angles, DAffine3::IDENTITY);
        let y = axis(joints[8].orientation, DVec3::Y);
        assert!(y.x > 0.99, "the flexed intermediate's +Y {y} should point along the hand (+x)");
    }

    /// A right hand is the mirror image of a left one: positions mirrored, each joint's Z and Y
    /// mirrored as directions, X following the right-hand rule.
    #[test]
    fn right_hand_joints_mirror_the_left() {
        let model = default_left_hand();
        let mut angles = model.neutral_pose();
        angles[1] = 0.3;
        let (left, _) = posed(HandSide::Left, &angles, DAffine3::IDENTITY);
        let (right, _) = posed(HandSide::Right, &angles, DAffine3::IDENTITY);
        let m = HandSide::Right.mirror();
        for j in 0..XR_JOINT_COUNT {
            assert!((right[j].position_mm - m * left[j].position_mm).length() < 1e-9);
            for v in [DVec3::Y, DVec3::Z] {
                let want = m * axis(left[j].orientation, v);
                assert!((axis(right[j].orientation, v) - want).length() < 1e-9, "{}", XR_JOINT_NAMES[j]);
            }
        }
    }

    /// Landmark joints sit on the landmarks; the metacarpal bases and the thumb's CMC on the
    /// hand, between the wrist and the knuckles; radii scale with the hand.
    #[test]
    fn positions_come_from_the_landmarks_and_scale_with_the_hand() {
        let model = default_left_hand();
        let angles = model.neutral_pose();
        let (joints, landmarks) = posed(HandSide::Left, &angles, DAffine3::IDENTITY);
        for (j, l) in [(0, 20), (1, 5), (3, 6), (4, 7), (5, 0), (7, 8), (10, 1), (25, 4)] {
            assert_eq!(joints[j].position_mm, landmarks[l], "{}", XR_JOINT_NAMES[j]);
        }
        for (j, mcp) in [(6, 8), (11, 11), (16, 14), (21, 17)] {
            let d = (joints[j].position_mm - landmarks[5]).length() / (landmarks[mcp] - landmarks[5]).length();
            assert!((d - METACARPAL_BASE_SHARE).abs() < 1e-9);
        }
        assert!(
            (joints[2].position_mm - model.joint_point(0)).length() < 1e-9,
            "the CMC is the thumb's metacarpal joint"
        );
        let big = XrSkeleton::new(&model.scaled(1.1), HandSide::Left).unwrap();
        assert!((big.radii_mm[12] - 1.1 * XR_JOINT_RADII_MM[12]).abs() < 1e-12);
    }

    /// A bone without length is refused by the joint's name, not turned into NaN frames.
    #[test]
    fn a_degenerate_bone_is_refused_by_name() {
        let mut model = default_left_hand();
        model.landmark_rest_positions[9] = model.landmark_rest_positions[8];
        let e = XrSkeleton::new(&model, HandSide::Left).unwrap_err().to_string();
        assert!(e.contains("INDEX_PROXIMAL") && e.contains("no length"), "{e}");
        let mut model = default_left_hand();
        let along = (model.landmark_rest(12) - model.landmark_rest(11)).normalize();
        model.joint_rotation_axes[10] = along.to_array();
        let e = XrSkeleton::new(&model, HandSide::Left).unwrap_err().to_string();
        assert!(e.contains("MIDDLE_INTERMEDIATE") && e.contains("along its bone"), "{e}");
    }
}
