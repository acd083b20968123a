//! Cropping from the recorded truth (`avi-ht eval --crops-from-truth`), as the training shards
//! are: every frame's crops are planned around the true pose of the frame before it, not around
//! the tracked pose. What the loop's own crops cost is then the difference to a plain run.
//!
//! An adapter around the daemon's replay, not part of it: the replay hands the recording's
//! ground truth to a ring, and a hook on the fusion thread sets each frame's prior from it
//! (`avi_htd::daemon::ReplayExtras`).

use avi_ht_core::ring::ring;
use avi_htd::daemon::ReplayExtras;
use avi_htd::sources::replay::TruthPose;
use avi_htd::tracker::Prior;

/// Ground-truth poses in flight from the replay to the fusion thread: the replay waits for
/// room, and the hook takes one per frame.
const TRUTH_RING: usize = 64;

/// Replay extras that crop every frame around the truth of the frame before it.
pub fn truth_crops() -> ReplayExtras {
    let (producer, mut consumer) = ring(TRUTH_RING, TruthPose::empty);
    ReplayExtras {
        ground_truth: Some(producer),
        before_track: Some(Box::new(move |capture_ns, tracker| {
            // The truth of the newest frame before this one.
            let mut before = None;
            while let Some(t) = consumer.front().filter(|t| t.capture_ns < capture_ns) {
                before = Some(Prior { rig_from_wrist: t.rig_from_wrist, angles: t.angles });
                consumer.pop();
            }
            if let Some(prior) = before {
                tracker.set_prior(prior);
            }
        })),
        ..ReplayExtras::default()
    }
}
