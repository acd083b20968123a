//! Two hands' tracks on one hand (`hand = "both"`, `docs/daemon.md`, "Two hands"): a track of
//! one hand that slid onto the other hand (a hand hidden behind the object it holds, its crop
//! full of the other hand) publishes the other hand's pose under its own side: a left/right
//! swap. Two real hands never come that close: in the simulated bimanual sessions the two
//! hands' mean landmark distance is 88 mm at its smallest (`BENCHMARKS.md`, "Two hands"), so
//! two tracks within `SAME_HAND_MM` of each other are one hand tracked twice, and the younger
//! track is the one that moved onto the other's hand.

use avi_ht_client::{HandPose, status};

/// Mean landmark distance (mm) under which two hands' poses are taken for one hand.
pub const SAME_HAND_MM: f32 = 40.0;

/// Which of two overlapping tracks goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SameHand {
    /// Apart, or not both tracked.
    Apart,
    /// This hand's track is on the other's hand: drop it.
    DropThis,
    /// The other hand's track is on this hand: drop that one.
    DropOther,
}

/// Mean distance of the two poses' 21 landmarks, mm.
pub fn mean_landmark_distance_mm(a: &HandPose, b: &HandPose) -> f32 {
    let sum: f32 = a
        .landmarks_mm
        .iter()
        .zip(&b.landmarks_mm)
        .map(|(p, q)| ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt())
        .sum();
    sum / a.landmarks_mm.len() as f32
}

/// `this` (tracked `this_age` frames in a row) against the other hand's newest pose (`other`,
/// `other_age`): the younger track goes; of two as old, the less confident one (then this).
/// A distance that is not finite is no overlap.
pub fn judge(this: &HandPose, this_age: u32, other: &HandPose, other_age: u32) -> SameHand {
    let tracked = |p: &HandPose| p.has(status::HAND_PRESENT);
    if !(tracked(this) && tracked(other)) {
        return SameHand::Apart;
    }
    let d = mean_landmark_distance_mm(this, other);
    if !(d < SAME_HAND_MM) {
        return SameHand::Apart;
    }
    let other_wins = (other_age, other.hand_present) >= (this_age, this.hand_present);
    if other_wins { SameHand::DropThis } else { SameHand::DropOther }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pose(offset_mm: f32, present: bool, confidence: f32) -> HandPose {
        let mut p = HandPose::empty();
        for (i, l) in p.landmarks_mm.iter_mut().enumerate() {
            *l = [i as f32 * 10.0 + offset_mm, -50.0, 400.0];
        }
        p.status = if present { status::HAND_PRESENT } else { 0 };
        p.hand_present = confidence;
        p
    }

    #[test]
    fn the_younger_of_two_tracks_on_one_hand_goes() {
        let (a, b) = (pose(0.0, true, 0.9), pose(15.0, true, 0.9));
        assert!((mean_landmark_distance_mm(&a, &b) - 15.0).abs() < 1e-4);
        assert_eq!(judge(&a, 3, &b, 200), SameHand::DropThis);
        assert_eq!(judge(&a, 200, &b, 3), SameHand::DropOther);
        // As old: the less confident one; as confident too: this one.
        assert_eq!(judge(&a, 5, &pose(15.0, true, 0.5), 5), SameHand::DropOther);
        assert_eq!(judge(&a, 5, &b, 5), SameHand::DropThis);
    }

    #[test]
    fn two_hands_apart_or_not_both_tracked_are_left_alone() {
        let a = pose(0.0, true, 0.9);
        assert_eq!(judge(&a, 1, &pose(SAME_HAND_MM + 1.0, true, 0.9), 100), SameHand::Apart);
        assert_eq!(judge(&a, 1, &pose(5.0, false, 0.9), 100), SameHand::Apart);
        assert_eq!(judge(&pose(5.0, false, 0.9), 1, &a, 100), SameHand::Apart);
        let mut nan = pose(5.0, true, 0.9);
        nan.landmarks_mm[3][0] = f32::NAN;
        assert_eq!(judge(&a, 1, &nan, 100), SameHand::Apart);
    }
}
