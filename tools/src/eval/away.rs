//! The hand out of every camera's view (`avi-ht eval --hand-away`): whether the published pose
//! says there is no hand, and how many frames the loop takes to track the hand again once it is
//! back in view (a frame is tracked when its pose says `HAND_PRESENT` and its wrist is within
//! `LOST_MM` of the truth). Two clocks start a return: the first landmark back inside an image
//! (a fingertip at the edge: nothing can find a hand from it yet), and the wrist back inside one.

use serde::Serialize;

use super::LOST_MM;

/// One scored frame, in time order.
#[derive(Debug, Clone, Copy)]
pub struct FrameView {
    /// Some landmark is inside some camera's view (visible or occluded).
    pub in_view: bool,
    /// The wrist landmark is inside some camera's view (visible or occluded).
    pub wrist_in_view: bool,
    pub hand_reported: bool,
    pub wrist_error_mm: f64,
}

impl FrameView {
    fn tracked(&self) -> bool {
        self.hand_reported && self.wrist_error_mm <= LOST_MM
    }
}

/// What the sessions of one mode showed.
#[derive(Debug, Default)]
pub struct AwayTotals {
    no_view_frames: usize,
    no_view_reported: usize,
    in_view_frames: usize,
    in_view_lost: usize,
    /// Per return into view: the frames until the hand was tracked (0: on the first frame back),
    /// None when it was not tracked before it left again or the session ended.
    returns: Vec<Option<u32>>,
    /// The same, counted from the wrist's return into view.
    wrist_returns: Vec<Option<u32>>,
}

/// Figures for frames with the hand in no view and for its returns into view.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AwayResult {
    pub no_view_frames: usize,
    /// Share of the frames with the hand in no view whose pose still said `HAND_PRESENT`.
    pub no_view_reported_as_hand: f64,
    pub in_view_frames: usize,
    /// Share of the frames with the hand in view whose wrist was more than `LOST_MM` off.
    pub in_view_wrist_lost: f64,
    pub returns: usize,
    /// Returns after which the hand was not tracked before it left again or the session ended.
    pub returns_not_tracked: usize,
    /// Frames from the hand's return into view to its first tracked frame, over the returns
    /// that were tracked: median and 95th percentile.
    pub frames_to_track_p50: Option<u32>,
    pub frames_to_track_p95: Option<u32>,
    /// The same, counted from the wrist's return into some view.
    pub wrist_returns: usize,
    pub wrist_returns_not_tracked: usize,
    pub frames_to_track_from_wrist_p50: Option<u32>,
    pub frames_to_track_from_wrist_p95: Option<u32>,
}

impl AwayTotals {
    /// Adds one session's frames, in time order.
    pub fn add_session(&mut self, frames: &[FrameView]) {
        for f in frames {
            if f.in_view {
                self.in_view_frames += 1;
                self.in_view_lost += usize::from(f.wrist_error_mm > LOST_MM);
            } else {
                self.no_view_frames += 1;
                self.no_view_reported += usize::from(f.hand_reported);
            }
        }
        add_returns(&mut self.returns, frames, |f| f.in_view);
        add_returns(&mut self.wrist_returns, frames, |f| f.wrist_in_view);
    }

    /// None when no frame had the hand out of view (a session without `--hand-away`).
    pub fn result(&self) -> Option<AwayResult> {
        if self.no_view_frames == 0 {
            return None;
        }
        let share = |n: usize, of: usize| if of == 0 { 0.0 } else { n as f64 / of as f64 };
        Some(AwayResult {
            no_view_frames: self.no_view_frames,
            no_view_reported_as_hand: share(self.no_view_reported, self.no_view_frames),
            in_view_frames: self.in_view_frames,
            in_view_wrist_lost: share(self.in_view_lost, self.in_view_frames),
            returns: self.returns.len(),
            returns_not_tracked: self.returns.iter().filter(|r| r.is_none()).count(),
            frames_to_track_p50: percentile(&self.returns, 0.5),
            frames_to_track_p95: percentile(&self.returns, 0.95),
            wrist_returns: self.wrist_returns.len(),
            wrist_returns_not_tracked: self.wrist_returns.iter().filter(|r| r.is_none()).count(),
            frames_to_track_from_wrist_p50: percentile(&self.wrist_returns, 0.5),
            frames_to_track_from_wrist_p95: percentile(&self.wrist_returns, 0.95),
        })
    }
}

/// Appends, per return of `in_view` from false to true, the frames until the hand was tracked
/// (None when `in_view` ended first, or the session did).
fn add_returns(returns: &mut Vec<Option<u32>>, frames: &[FrameView], in_view: impl Fn(&FrameView) -> bool) {
    let mut waiting: Option<u32> = None; // frames since the hand came back, until tracked
    let mut was_in_view = frames.first().is_none_or(&in_view);
    for f in frames {
        let now = in_view(f);
        if now {
            if !was_in_view {
                waiting = Some(0);
            }
            if let Some(n) = waiting {
                if f.tracked() {
                    returns.push(Some(n));
                    waiting = None;
                } else {
                    waiting = Some(n + 1);
                }
            }
        } else if waiting.take().is_some() {
            returns.push(None); // gone again before it was tracked
        }
        was_in_view = now;
    }
    if waiting.is_some() {
        returns.push(None);
    }
}

/// The p-th percentile (nearest rank) of the returns that were tracked.
fn percentile(returns: &[Option<u32>], p: f64) -> Option<u32> {
    let mut tracked: Vec<u32> = returns.iter().flatten().copied().collect();
    tracked.sort_unstable();
    (!tracked.is_empty()).then(|| tracked[((tracked.len() - 1) as f64 * p).round() as usize])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(in_view: bool, hand_reported: bool, wrist_error_mm: f64) -> FrameView {
        FrameView { in_view, wrist_in_view: in_view, hand_reported, wrist_error_mm }
    }

    #[test]
    fn without_frames_out_of_view_there_is_nothing_to_report() {
        let mut t = AwayTotals::default();
        t.add_session(&[frame(true, true, 5.0), frame(true, false, 80.0)]);
        assert_eq!(t.result(), None);
    }

    #[test]
    fn returns_count_the_frames_until_the_hand_is_tracked() {
        let mut t = AwayTotals::default();
        let (tracked, lost, away_said, away_quiet) =
            (frame(true, true, 5.0), frame(true, true, 120.0), frame(false, true, 300.0), frame(false, false, 300.0));
        // Away (once still called a hand), back, tracked on the third frame back.
        t.add_session(&[tracked, away_said, away_quiet, away_quiet, lost, lost, tracked, tracked]);
        // A second session: back and tracked at once, then away again, back and never tracked.
        t.add_session(&[away_quiet, tracked, away_quiet, lost, lost]);
        let r = t.result().unwrap();
        assert_eq!(r.no_view_frames, 5);
        assert!((r.no_view_reported_as_hand - 0.2).abs() < 1e-12);
        assert_eq!(r.in_view_frames, 8);
        assert!((r.in_view_wrist_lost - 4.0 / 8.0).abs() < 1e-12);
        assert_eq!((r.returns, r.returns_not_tracked), (3, 1));
        assert_eq!((r.frames_to_track_p50, r.frames_to_track_p95), (Some(2), Some(2)));
    }

    #[test]
    fn a_hand_that_leaves_again_before_it_is_tracked_is_a_return_not_tracked() {
        let mut t = AwayTotals::default();
        let (lost, away) = (frame(true, false, 90.0), frame(false, false, 300.0));
        t.add_session(&[away, lost, away, lost]);
        let r = t.result().unwrap();
        assert_eq!((r.returns, r.returns_not_tracked, r.frames_to_track_p50), (2, 2, None));
    }

    #[test]
    fn returns_from_the_wrist_start_when_the_wrist_is_back_in_view() {
        let mut t = AwayTotals::default();
        let away = frame(false, false, 300.0);
        let fingers_only = FrameView { wrist_in_view: false, ..frame(true, false, 90.0) };
        let (lost, tracked) = (frame(true, false, 90.0), frame(true, true, 5.0));
        // Fingertips back for 2 frames, the wrist for 1 more, then tracked.
        t.add_session(&[away, fingers_only, fingers_only, lost, tracked]);
        let r = t.result().unwrap();
        assert_eq!((r.returns, r.frames_to_track_p50), (1, Some(3)));
        assert_eq!((r.wrist_returns, r.frames_to_track_from_wrist_p50), (1, Some(1)));
        assert_eq!(r.wrist_returns_not_tracked, 0);
    }
}
