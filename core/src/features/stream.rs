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
        ImuStream {
            reassembler: Reassembler::new(),
            clock: ClockMapper::new(fixed_latency_ns),
            scales,
            clock_resets: 0,
        }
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::glove::GloveCalibration;
    use crate::hand::default_left_hand;
    use avi_ht_drivers::glove::protocol::{PROTOCOL_VERSION, SENSOR_COUNT};
    use avi_ht_drivers::glove::{DeviceInfo, DeviceSample, GloveSide, RawSensor, encode_sample};

    fn stream() -> ImuStream {
        let info = DeviceInfo {
            protocol_version: PROTOCOL_VERSION,
            firmware_version: 0x0100,
            serial: "TEST".into(),
            sensor_count: SENSOR_COUNT as u8,
            side: GloveSide::Left,
            sample_rate_hz: 200,
            accel_range_g: 16,
            gyro_range_dps: 2000,
            device_time_us: 0,
        };
        ImuStream::new(ImuScales::new(&info, &GloveCalibration::default_for(&default_left_hand())), 1_000_000)
    }

    /// Feeds sample `k` stamped `device_us`, received 1 ms (plus a little jitter) after `host_ns`.
    fn feed(s: &mut ImuStream, k: u16, device_us: u32, host_ns: u64) -> ImuSample {
        let sample = DeviceSample {
            sequence: k,
            device_time_us: device_us,
            sensors: [RawSensor { accel: [0, 0, 2048], gyro: [0; 3] }; SENSOR_COUNT],
            fault_mask: 0,
            accel_saturation_mask: 0,
            gyro_saturation_mask: 0,
        };
        let jitter = (k as u64 * 7919 % 300) * 1000;
        let mut out = None;
        for r in encode_sample(&sample) {
            out = out.or(s.push_report(&r, host_ns + 1_000_000 + jitter));
        }
        out.expect("three parts make a sample")
    }

    #[test]
    fn a_device_clock_jump_restarts_the_mapping_instead_of_shifting_samples() {
        let mut s = stream();
        let host0 = 50_000_000_000u64;
        let mut k = 0u16;
        // 3 s at 200 Hz: the mapping settles and puts samples at their instants.
        for i in 0..600u64 {
            let got = feed(&mut s, k, 1_000_000 + (i * 5000) as u32, host0 + i * 5_000_000);
            if i > 250 {
                assert!((got.host_time_ns as i64 - (host0 + i * 5_000_000) as i64).abs() < 400_000, "{i}");
            }
            k = k.wrapping_add(1);
        }
        assert!(s.clock_settled());
        assert_eq!(s.clock_resets(), 0);
        // The firmware restarts: its clock starts again near zero (the sequence goes on).
        for i in 600..900u64 {
            let host = host0 + i * 5_000_000;
            let got = feed(&mut s, k, ((i - 600) * 5000) as u32 + 20, host);
            // Never a sample far from when it was received, not even the first after the jump.
            let lead = got.host_time_ns as i64 - (host + 1_000_000) as i64;
            assert!((-250_000_000..=5_000_000).contains(&lead), "sample {i}: {lead} ns from its arrival");
            k = k.wrapping_add(1);
        }
        assert_eq!(s.clock_resets(), 1);
    }
}
