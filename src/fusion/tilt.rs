//! The wrist's tilt from the glove: with the headset's gravity in the rig, the hand-back IMU's
//! gravity fixes 2 of the wrist's 3 rotations (never its heading). The EKF baseline turns the
//! vision wrist a fixed share of the way towards it; the fused model learns the share per frame
//! (`TiltCorrection` in `models/avi_ht/nets.py`, the same geometry).

use glam::{DMat3, DVec3};

use avi_ht_core::hand::HandSide;

/// `canon_from_wrist` turned so that the gravity it implies in the wrist frame moves `share` of
/// the way towards `gravity_in_back` (the hand-back sensor's, in its frame) seen through
/// `wrist_from_back`. Everything in the canonical (left-hand) frame of `model-contract.md`.
/// Returns the rotation unchanged when either gravity is not a usable unit vector.
pub fn tilt_toward(
    canon_from_wrist: DMat3,
    gravity_in_canon: DVec3,
    gravity_in_back: DVec3,
    wrist_from_back: DMat3,
    share: f64,
) -> DMat3 {
    let usable = |g: DVec3| (g.length() - 1.0).abs() < 0.2;
    if !(share > 0.0 && usable(gravity_in_canon) && usable(gravity_in_back)) {
        return canon_from_wrist;
    }
    let predicted = (canon_from_wrist.transpose() * gravity_in_canon).normalize();
    let measured = (wrist_from_back * gravity_in_back).normalize();
    let target = (predicted + share.min(1.0) * (measured - predicted)).normalize_or_zero();
    if target == DVec3::ZERO {
        return canon_from_wrist;
    }
    // The smallest rotation q with q * predicted = target; then canon_from_wrist * q^T.
    let q = DMat3::from_quat(glam::DQuat::from_rotation_arc(predicted, target));
    canon_from_wrist * q.transpose()
}

/// The rig frame's rotation in the canonical frame (mirrored for a right hand) and back: the
/// mirror is its own inverse.
pub fn canonical(rotation: DMat3, side: HandSide) -> DMat3 {
    match side {
        HandSide::Left => rotation,
        HandSide::Right => {
            let m = DMat3::from_diagonal(DVec3::new(-1.0, 1.0, 1.0));
            m * rotation * m
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn down_in_wrist(canon_from_wrist: DMat3, g: DVec3) -> DVec3 {
        canon_from_wrist.transpose() * g
    }

    #[test]
    fn full_share_gives_the_measured_tilt_half_share_half_the_angle_and_no_gravity_nothing() {
        let wrist_from_back = DMat3::from_euler(glam::EulerRot::XYZ, 1.4, 0.1, -0.3);
        let truth = DMat3::from_euler(glam::EulerRot::XYZ, 0.3, -0.8, 2.0);
        let g = DVec3::new(0.1, -0.9, 0.4).normalize();
        let back = wrist_from_back.transpose() * down_in_wrist(truth, g);
        let vision = truth * DMat3::from_axis_angle(DVec3::new(1.0, 2.0, 0.5).normalize(), 0.25);
        let measured = down_in_wrist(truth, g);

        let full = tilt_toward(vision, g, back, wrist_from_back, 1.0);
        assert!((down_in_wrist(full, g) - measured).length() < 1e-9);
        assert!((full * full.transpose() - DMat3::IDENTITY).abs_diff_eq(DMat3::ZERO, 1e-12));
        let before = down_in_wrist(vision, g).angle_between(measured);
        let half = tilt_toward(vision, g, back, wrist_from_back, 0.5);
        assert!((down_in_wrist(half, g).angle_between(measured) - before / 2.0).abs() < 1e-9);

        assert_eq!(tilt_toward(vision, DVec3::ZERO, back, wrist_from_back, 1.0), vision, "no headset gravity");
        assert_eq!(tilt_toward(vision, g, DVec3::ZERO, wrist_from_back, 1.0), vision, "no hand-back gravity");
        assert_eq!(tilt_toward(vision, g, back, wrist_from_back, 0.0), vision, "share 0");
    }

    #[test]
    fn the_canonical_frame_is_the_mirror_for_a_right_hand() {
        let r = DMat3::from_euler(glam::EulerRot::XYZ, 0.3, -0.8, 2.0);
        assert_eq!(canonical(r, HandSide::Left), r);
        let c = canonical(r, HandSide::Right);
        assert!((canonical(c, HandSide::Right) - r).abs_diff_eq(DMat3::ZERO, 1e-12));
        assert!((c.determinant() - 1.0).abs() < 1e-12, "a rotation stays a rotation");
    }
}
