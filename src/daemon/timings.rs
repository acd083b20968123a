//! Per-stage latency histograms of the fusion thread (HDR histograms in nanoseconds, allocated
//! once at start; recording allocates nothing), reported in the run report and by `avi-ht bench`.

use hdrhistogram::Histogram;

/// Up to 60 s in ns at 3 significant figures: any stage, including a stalled one, fits.
fn histogram() -> Histogram<u64> {
    Histogram::new_with_bounds(1, 60_000_000_000, 3).expect("valid histogram bounds")
}

/// Where a tracked frame's time went, in order.
pub struct StageHistograms {
    /// Frame arrival (the later view of a pair) to the fusion thread starting on it: ring
    /// hand-off, waiting for the partner frame, and the previous frame's work.
    pub queue: Histogram<u64>,
    /// The frame's 14-sample IMU window.
    pub imu_window: Histogram<u64>,
    /// Perspective crops (both views; every candidate during a re-acquisition search).
    pub crop: Histogram<u64>,
    /// ONNX Runtime (every inference of the frame).
    pub inference: Histogram<u64>,
    /// The hand detector: both views downsampled and run (frames it ran on).
    pub detector: Histogram<u64>,
    /// The whole tracker call (window, crops, inference, forward kinematics, pose).
    pub track: Histogram<u64>,
    /// Loan, write, send and notify over iceoryx2.
    pub publish: Histogram<u64>,
    /// Frame arrival to the pose published: the daemon's own latency.
    pub receive_to_publish: Histogram<u64>,
    /// Mid-exposure to the pose published (includes the camera's read-out before arrival).
    pub capture_to_publish: Histogram<u64>,
    /// Frame arrival to the last of its hands' poses published (with one hand, the same as
    /// `receive_to_publish`): what a two-hand frame costs.
    pub receive_to_all_published: Histogram<u64>,
}

impl Default for StageHistograms {
    fn default() -> Self {
        StageHistograms {
            queue: histogram(),
            imu_window: histogram(),
            crop: histogram(),
            inference: histogram(),
            detector: histogram(),
            track: histogram(),
            publish: histogram(),
            receive_to_publish: histogram(),
            capture_to_publish: histogram(),
            receive_to_all_published: histogram(),
        }
    }
}

/// Percentiles of one histogram, microseconds.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LatencySummary {
    pub count: u64,
    pub p50_us: f64,
    pub p90_us: f64,
    pub p99_us: f64,
    pub p99_9_us: f64,
    pub max_us: f64,
}

impl LatencySummary {
    pub fn of(h: &Histogram<u64>) -> Self {
        let us = |ns: u64| ns as f64 / 1e3;
        LatencySummary {
            count: h.len(),
            p50_us: us(h.value_at_quantile(0.5)),
            p90_us: us(h.value_at_quantile(0.9)),
            p99_us: us(h.value_at_quantile(0.99)),
            p99_9_us: us(h.value_at_quantile(0.999)),
            max_us: us(h.max()),
        }
    }
}

/// The report form of [`StageHistograms`].
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct StageSummaries {
    pub queue: LatencySummary,
    pub imu_window: LatencySummary,
    pub crop: LatencySummary,
    pub inference: LatencySummary,
    #[serde(default)]
    pub detector: LatencySummary,
    pub track: LatencySummary,
    pub publish: LatencySummary,
    pub receive_to_publish: LatencySummary,
    pub capture_to_publish: LatencySummary,
    #[serde(default)]
    pub receive_to_all_published: LatencySummary,
}

impl StageHistograms {
    pub fn summaries(&self) -> StageSummaries {
        StageSummaries {
            queue: LatencySummary::of(&self.queue),
            imu_window: LatencySummary::of(&self.imu_window),
            crop: LatencySummary::of(&self.crop),
            inference: LatencySummary::of(&self.inference),
            detector: LatencySummary::of(&self.detector),
            track: LatencySummary::of(&self.track),
            publish: LatencySummary::of(&self.publish),
            receive_to_publish: LatencySummary::of(&self.receive_to_publish),
            capture_to_publish: LatencySummary::of(&self.capture_to_publish),
            receive_to_all_published: LatencySummary::of(&self.receive_to_all_published),
        }
    }
}
