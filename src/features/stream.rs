//! From glove report bytes to timestamped physical samples: reassembly, clock mapping and
//! unit conversion, the ingest path shared by recordings, the dataset export and the tracker.

use super::imu_sample::{ImuSample, ImuScales};
use crate::timing::ClockMapper;
use avi_ht_drivers::glove::{Reassembler, StreamStats};

pub struct ImuStream {
    reassembler: Reassembler,
    clock: ClockMapper,
    scales: ImuScales,
    clock_resets: u64,
}

/// A sample cannot arrive before it was taken (beyond mapping error), and USB does not hold one
/// for a quarter of a second: a mapped time outside [receive - 250 ms, receive + 5 ms] means the
/// device clock jumped (a firmware restart, a reset counter), so the mapping starts over.
const CLOCK_AHEAD_NS: i64 = 5_000_000;
const CLOCK_BEHIND_NS: i64 = 250_000_000;

impl ImuStream {
    /// `fixed_latency_ns`: the non-jitter part of the glove's delivery latency (docs/timing).
    pub fn new(scales: ImuScales, fixed_latency_ns: i64) -> Self {
        ImuStream { reassembler: Reassembler::new(), clock: ClockMapper::new(fixed_latency_ns), scales, clock_resets: 0 }
    }

    /// Feeds one report; returns a sample when it completes one, stamped in host time.
    pub fn push_report(&mut self, bytes: &[u8], host_receive_ns: u64) -> Option<ImuSample> {
        let sample = self.reassembler.push(bytes, host_receive_ns)?;
        self.clock.observe(sample.device_time_us_unwrapped, sample.first_receive_ns);
        let mut host = self.clock.host_ns(sample.device_time_us_unwrapped).unwrap_or(sample.first_receive_ns);
        let lead = host as i64 - sample.first_receive_ns as i64;
        if !(-CLOCK_BEHIND_NS..=CLOCK_AHEAD_NS).contains(&lead) {
            self.clock.reset();
            self.clock_resets += 1;
            self.clock.observe(sample.device_time_us_unwrapped, sample.first_receive_ns);
            host = self.clock.host_ns(sample.device_time_us_unwrapped).unwrap_or(sample.first_receive_ns);
        }
        Some(self.scales.convert(&sample, host))
    }

    /// Times the device clock jumped and its mapping started over.
    pub fn clock_resets(&self) -> u64 {
        self.clock_resets
    }

    /// The clock mapping has a fitted line (not in its first second).
    pub fn clock_settled(&self) -> bool {
        self.clock.is_settled()
    }

    pub fn stats(&self) -> StreamStats {
        self.reassembler.stats()
    }
}
