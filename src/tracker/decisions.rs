//! The tracker's decisions as small pure functions of what the model answered and what the
//! sensors gave, so that each can be tested on a fixture (`tracker/mod.rs` applies them):
//! whether a wrist is within reach, whether the track holds on a frame, when a track is lost,
//! and which re-acquisition candidate wins (`docs/daemon.md`, "Fusion modes and fall-backs").

use glam::DAffine3;

/// Where a hand of the headset's wearer can be: its wrist between `min_mm` and `max_mm` from
/// the rig (`max_mm` 0: no far limit).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reach {
    pub min_mm: f64,
    pub max_mm: f64,
}

impl Reach {
    pub fn contains(&self, rig_from_wrist: &DAffine3) -> bool {
        let distance = rig_from_wrist.translation.length();
        (self.max_mm <= 0.0 || distance <= self.max_mm) && distance >= self.min_mm
    }
}

/// Whether the track holds on this frame: the prior put the hand in every camera that
/// delivered (a view lost to a stale prior means search again: a one-view wrist is not
/// reliable), the model says a hand is there, and its wrist is within reach.
pub fn track_holds(used_views: u32, delivered_views: u32, hand_present: f32, threshold: f32, in_reach: bool) -> bool {
    used_views != 0 && used_views == delivered_views && hand_present >= threshold && in_reach
}

/// A re-acquisition candidate's score: the model's presence, or -1 for an answer out of reach
/// (no hand, however sure the model is; it still beats no candidate at all).
pub fn candidate_score(hand_present: f32, in_reach: bool) -> f32 {
    if in_reach { hand_present } else { -1.0 }
}

/// Frames in a row without the hand; the track is lost (the prior dropped, a search next) after
/// `after` of them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LossCounter {
    missed: u32,
    after: u32,
}

impl LossCounter {
    pub fn new(after: u32) -> Self {
        LossCounter { missed: 0, after: after.max(1) }
    }

    pub fn hand_seen(&mut self) {
        self.missed = 0;
    }

    /// Counts a frame without the hand; true when the track is lost now (the count starts over).
    pub fn hand_missed(&mut self) -> bool {
        self.missed += 1;
        if self.missed >= self.after {
            self.missed = 0;
            return true;
        }
        false
    }

    pub fn reset(&mut self) {
        self.missed = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec3;

    fn wrist_at(mm: DVec3) -> DAffine3 {
        DAffine3::from_translation(mm)
    }

    #[test]
    fn reach_is_a_shell_around_the_rig() {
        let reach = Reach { min_mm: 200.0, max_mm: 900.0 };
        assert!(reach.contains(&wrist_at(DVec3::new(100.0, -100.0, -350.0))));
        assert!(!reach.contains(&wrist_at(DVec3::new(0.0, 0.0, -150.0))), "nearer than the minimum");
        assert!(!reach.contains(&wrist_at(DVec3::new(0.0, 0.0, -950.0))), "beyond the maximum");
        let no_far_limit = Reach { min_mm: 200.0, max_mm: 0.0 };
        assert!(no_far_limit.contains(&wrist_at(DVec3::new(0.0, 0.0, -5000.0))));
    }

    #[test]
    fn the_track_holds_only_with_every_delivered_view_a_sure_model_and_a_wrist_in_reach() {
        assert!(track_holds(0b11, 0b11, 0.9, 0.5, true));
        assert!(track_holds(0b01, 0b01, 0.9, 0.5, true), "one camera delivered, one used");
        assert!(!track_holds(0b01, 0b11, 0.9, 0.5, true), "the prior left a view that delivered");
        assert!(!track_holds(0, 0, 0.9, 0.5, true), "no view cropped");
        assert!(!track_holds(0b11, 0b11, 0.4, 0.5, true), "the model is not sure");
        assert!(track_holds(0b11, 0b11, 0.5, 0.5, true), "the threshold itself holds");
        assert!(!track_holds(0b11, 0b11, 0.99, 0.5, false), "out of reach");
    }

    #[test]
    fn a_candidate_out_of_reach_loses_to_any_in_reach_but_beats_none() {
        let sure_far = candidate_score(0.999, false);
        let unsure_near = candidate_score(0.1, true);
        assert!(unsure_near > sure_far);
        assert!(sure_far > f32::NEG_INFINITY);
        assert_eq!(candidate_score(0.7, true), 0.7);
    }

    #[test]
    fn a_track_is_lost_after_the_set_number_of_missed_frames_in_a_row() {
        let mut loss = LossCounter::new(3);
        assert!(!loss.hand_missed());
        assert!(!loss.hand_missed());
        loss.hand_seen();
        assert!(!loss.hand_missed());
        assert!(!loss.hand_missed());
        assert!(loss.hand_missed(), "third in a row");
        assert!(!loss.hand_missed(), "the count starts over after a loss");
        let mut at_once = LossCounter::new(0);
        assert!(at_once.hand_missed(), "0 is taken as 1");
    }
}
