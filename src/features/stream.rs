//! From glove report bytes to timestamped physical samples: reassembly, clock mapping and
//! unit conversion, the ingest path shared by recordings, the dataset export and the tracker.

use super::imu_sample::{ImuSample, ImuScales};
use crate::timing::ClockMapper;
use avi_ht_drivers::glove::{Reassembler, StreamStats};

pub struct ImuStream {
    reassembler: Reassembler,
    clock: ClockMapper,
    scales: ImuScales,
}

impl ImuStream {
    /// `fixed_latency_ns`: the non-jitter part of the glove's delivery latency (docs/timing).
    pub fn new(scales: ImuScales, fixed_latency_ns: i64) -> Self {
        ImuStream { reassembler: Reassembler::new(), clock: ClockMapper::new(fixed_latency_ns), scales }
    }

    /// Feeds one report; returns a sample when it completes one, stamped in host time.
    pub fn push_report(&mut self, bytes: &[u8], host_receive_ns: u64) -> Option<ImuSample> {
        let sample = self.reassembler.push(bytes, host_receive_ns)?;
        self.clock.observe(sample.device_time_us_unwrapped, sample.first_receive_ns);
        let host = self.clock.host_ns(sample.device_time_us_unwrapped).unwrap_or(sample.first_receive_ns);
        Some(self.scales.convert(&sample, host))
    }

    pub fn stats(&self) -> StreamStats {
        self.reassembler.stats()
    }
}
