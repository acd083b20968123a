//! The tracker's decisions as small pure functions of what the model answered and what the
//! sensors gave, so that each can be tested on a fixture (`tracker/mod.rs` applies them):
//! whether a wrist is within reach, whether the track holds on a frame, when a track is lost,
//! and which re-acquisition candidate wins (`docs/daemon.md`, "Fusion modes and fall-backs").

use glam::{DAffine3, DVec3};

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

/// How much the pose model's own uncertainty lowers the confidence: 1 / (1 + (sigma / half)^2),
/// a half at `half` mm of mean landmark sigma (a non-finite sigma: 0).
pub fn sigma_factor(mean_sigma_mm: f32, half_mm: f32) -> f32 {
    if !mean_sigma_mm.is_finite() {
        return 0.0;
    }
    let r = mean_sigma_mm.max(0.0) / half_mm.max(1e-3);
    1.0 / (1.0 + r * r)
}

/// With one view the pose model's wrist depth drifts (it was trained on two); the detector's
/// one-view wrist (`detection::wrist_from_one_view`) is unbiased but noisy per frame. Moves the
/// wrist along its ray from the camera by `gain` of the way to the detector's depth: the model's
/// image position stays, and over frames the depth follows the detector's, averaged.
pub fn pull_depth(camera: DVec3, model_wrist: DVec3, detected_wrist: DVec3, gain: f64) -> DVec3 {
    let model_depth = (model_wrist - camera).length();
    let detected_depth = (detected_wrist - camera).length();
    if !(model_depth > 1e-6 && detected_depth.is_finite()) {
        return model_wrist;
    }
    let depth = model_depth + gain.clamp(0.0, 1.0) * (detected_depth - model_depth);
    camera + (model_wrist - camera) * (depth / model_depth)
}

/// How fast the tracked wrist moved from its last tracked frame (`dt_ns` before) to this one,
/// mm/s; infinite when that frame is too old (over 100 ms) or not before this one: unknown.
pub fn wrist_speed_mm_s(last: DVec3, now: DVec3, dt_ns: u64) -> f64 {
    if dt_ns == 0 || dt_ns > 100_000_000 {
        return f64::INFINITY;
    }
    (now - last).length() / (dt_ns as f64 * 1e-9)
}

/// Counts frames on which something held, in a row; says when it has held `after` of them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct InARow {
    held: u32,
    after: u32,
}

impl InARow {
    pub fn new(after: u32) -> Self {
        InARow { held: 0, after: after.max(1) }
    }

    /// Counts this frame; true while it has held on the last `after` frames.
    pub fn count(&mut self, holds: bool) -> bool {
        self.held = if holds { self.held.saturating_add(1) } else { 0 };
        self.held >= self.after
    }
}

/// What the hand detector says of a track on a frame it ran.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DetectorVerdict {
    /// It sees the hand where the track is.
    Agrees,
    /// It sees no hand in any view: whatever the pose model says, nothing is tracked.
    NoHand,
    /// It sees the hand, but the track is farther from it than the limits (or projects into
    /// no view that sees it): the track is on something else, or at the wrong depth.
    Elsewhere,
}

/// How far a track is from the detection, as a share of the limits: the larger of its
/// reprojection distance over `max_px` and (with both views, triangulated) its 3D distance over
/// `max_mm`. None: the track projects into no view that sees the hand.
pub fn disagreement_ratio(px: Option<f64>, mm: Option<f64>, max_px: f64, max_mm: f64) -> Option<f64> {
    let px = px.map(|e| e / max_px.max(1e-9));
    let mm = mm.map(|e| e / max_mm.max(1e-9));
    match (px, mm) {
        (Some(a), Some(b)) => Some(a.max(b)),
        (a, b) => a.or(b),
    }
}

pub fn detector_verdict(seen: bool, disagreement_ratio: Option<f64>) -> DetectorVerdict {
    match (seen, disagreement_ratio) {
        (false, _) => DetectorVerdict::NoHand,
        (true, Some(r)) if r <= 1.0 => DetectorVerdict::Agrees,
        (true, _) => DetectorVerdict::Elsewhere,
    }
}

/// The published confidence (`hand_present`) on a frame the detector ran: the lower of the pose
/// model's and the detector's presence, discounted as the track moves away from the detection
/// (to a half at the limits: `disagreement_ratio` 1). Lost tracks score low on every factor.
pub fn confidence(model_presence: f32, detector_presence: f32, disagreement_ratio: Option<f64>) -> f32 {
    let agreement = match disagreement_ratio {
        Some(r) => 1.0 / (1.0 + r * r),
        None => 0.5,
    };
    if !(model_presence.is_finite() && detector_presence.is_finite()) {
        return 0.0;
    }
    (model_presence.min(detector_presence) as f64 * agreement) as f32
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

    #[test]
    fn the_detector_vetoes_a_track_with_no_hand_or_a_hand_elsewhere() {
        assert_eq!(detector_verdict(true, Some(0.25)), DetectorVerdict::Agrees);
        assert_eq!(detector_verdict(true, Some(1.0)), DetectorVerdict::Agrees, "the limit itself agrees");
        assert_eq!(detector_verdict(true, Some(1.01)), DetectorVerdict::Elsewhere);
        assert_eq!(detector_verdict(true, None), DetectorVerdict::Elsewhere, "the track is in no view that sees it");
        assert_eq!(detector_verdict(false, Some(0.0)), DetectorVerdict::NoHand);
    }

    #[test]
    fn the_sigma_factor_halves_at_its_sigma_and_refuses_nan() {
        assert_eq!(sigma_factor(0.0, 10.0), 1.0);
        assert!((sigma_factor(10.0, 10.0) - 0.5).abs() < 1e-6);
        assert!(sigma_factor(40.0, 10.0) < 0.06);
        assert_eq!(sigma_factor(f32::NAN, 10.0), 0.0);
    }

    #[test]
    fn the_depth_pull_keeps_the_direction_and_moves_the_depth_by_its_gain() {
        let camera = DVec3::new(50.0, 0.0, 0.0);
        let model = DVec3::new(50.0, -100.0, -400.0);
        let detected = DVec3::new(60.0, -150.0, -600.0);
        assert_eq!(pull_depth(camera, model, detected, 0.0), model);
        let full = pull_depth(camera, model, detected, 1.0);
        assert!(((full - camera).length() - (detected - camera).length()).abs() < 1e-9);
        assert!(
            (full - camera).normalize().abs_diff_eq((model - camera).normalize(), 1e-12),
            "the direction is the model's"
        );
        let half = pull_depth(camera, model, detected, 0.5);
        let (m, d) = ((model - camera).length(), (detected - camera).length());
        assert!(((half - camera).length() - (m + d) / 2.0).abs() < 1e-9);
        assert_eq!(pull_depth(camera, model, DVec3::NAN, 0.5), model, "no detection, no pull");
    }

    #[test]
    fn the_wrist_speed_is_unknown_across_a_gap() {
        let (a, b) = (DVec3::new(0.0, 0.0, -400.0), DVec3::new(3.0, 4.0, -400.0));
        assert!((wrist_speed_mm_s(a, b, 10_000_000) - 500.0).abs() < 1e-9, "5 mm in 10 ms");
        assert_eq!(wrist_speed_mm_s(a, b, 100_000_001), f64::INFINITY, "over 100 ms");
        assert_eq!(wrist_speed_mm_s(a, b, 0), f64::INFINITY, "the same frame");
    }

    #[test]
    fn in_a_row_needs_that_many_frames_without_a_break() {
        let mut depth = InARow::new(3);
        assert!(!depth.count(true) && !depth.count(true));
        assert!(depth.count(true), "the third in a row");
        assert!(depth.count(true), "and on while it holds");
        assert!(!depth.count(false));
        assert!(!depth.count(true), "the count starts over");
        assert!(InARow::new(0).count(true), "0 is taken as 1");
    }

    #[test]
    fn the_disagreement_is_the_worse_of_pixels_and_millimetres() {
        assert_eq!(disagreement_ratio(Some(20.0), Some(30.0), 40.0, 60.0), Some(0.5));
        assert_eq!(
            disagreement_ratio(Some(20.0), Some(90.0), 40.0, 60.0),
            Some(1.5),
            "right in the images, wrong in depth"
        );
        assert_eq!(disagreement_ratio(Some(80.0), None, 40.0, 60.0), Some(2.0), "one view: pixels only");
        assert_eq!(disagreement_ratio(None, None, 40.0, 60.0), None);
    }

    #[test]
    fn confidence_falls_with_either_presence_and_with_disagreement() {
        let agreed = confidence(0.95, 0.9, Some(0.0));
        assert!((agreed - 0.9).abs() < 1e-6, "the lower presence: {agreed}");
        assert!((confidence(0.95, 0.9, Some(1.0)) - 0.45).abs() < 1e-6, "half at the limit");
        assert!(confidence(0.95, 0.9, Some(5.0)) < 0.05);
        assert!(confidence(0.2, 0.9, Some(0.0)) < agreed);
        assert_eq!(confidence(f32::NAN, 0.9, Some(0.0)), 0.0, "NaN is no confidence");
    }
}
