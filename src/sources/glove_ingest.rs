//! Glove bytes to IMU samples in the ring: the feature report configures the units, each input
//! report goes through the shared parser (`features::ImuStream`: reassembly, clock mapping,
//! units). Live HID and replay both call this, so replay tests the live path's parsing.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use avi_ht_drivers::glove::{DeviceInfo, FeatureError, GloveSide};

use avi_ht_core::features::{ImuSample, ImuScales, ImuStream};
use avi_ht_core::glove::GloveCalibration;
use avi_ht_core::hand::HandSide;
use avi_ht_core::ring::Producer;

/// Counters and state the glove's driver thread shares with the rest of the daemon.
#[derive(Debug, Default)]
pub struct GloveStatus {
    pub connected: AtomicBool,
    pub clock_settled: AtomicBool,
    pub connects: AtomicU64,
    pub reports: AtomicU64,
    pub samples: AtomicU64,
    /// Reports the parser rejected (truncated, corrupt) or that duplicated a part.
    pub malformed_reports: AtomicU64,
    pub missing_samples: AtomicU64,
    /// Samples refused by a full ring (the fusion thread fell behind).
    pub dropped_samples: AtomicU64,
    pub clock_resets: AtomicU64,
    /// The sample rate the glove's device-information report claims, and the one its samples
    /// show (device clock over sequence numbers, mHz; 0 until `RATE_CHECK_SAMPLES` have come).
    pub claimed_rate_hz: AtomicU64,
    pub measured_rate_mhz: AtomicU64,
    /// Connections whose measured rate was more than `RATE_TOLERANCE` off the claimed one.
    pub rate_mismatches: AtomicU64,
}

/// Samples after which a connection's rate is measured (one second at 200 Hz).
pub const RATE_CHECK_SAMPLES: u64 = 200;
/// How far the measured rate may be from the claimed one (a glove that says 100 Hz and sends
/// 200 Hz is wrong, one whose crystal is 1% off is not).
pub const RATE_TOLERANCE: f64 = 0.25;

/// The first sample of a connection (sequence, device time), to measure its rate from.
#[derive(Debug, Clone, Copy)]
struct RateProbe {
    first: Option<(u64, u64)>,
    claimed_hz: u16,
    done: bool,
}

#[derive(Debug, thiserror::Error)]
pub enum GloveConnectError {
    #[error("glove device-information report: {0}")]
    Info(#[from] FeatureError),
    #[error("the glove is a {glove:?} glove but the daemon tracks the {configured:?} hand")]
    WrongSide { glove: GloveSide, configured: HandSide },
    #[error("the glove reports {0} sensors, the glove calibration has 12")]
    SensorCount(u8),
}

pub struct GloveIngest {
    calibration: GloveCalibration,
    side: HandSide,
    fixed_latency_ns: i64,
    stream: Option<ImuStream>,
    producer: Producer<ImuSample>,
    /// Wait for room instead of dropping (as-fast-as-possible replay).
    lossless: bool,
    rate: RateProbe,
    pub status: Arc<GloveStatus>,
}

pub enum Pushed {
    Nothing,
    Sample,
    /// The ring was full: the sample was dropped (live) or the consumer is gone (lossless).
    Dropped,
}

impl GloveIngest {
    pub fn new(
        calibration: GloveCalibration,
        side: HandSide,
        fixed_latency_ns: i64,
        producer: Producer<ImuSample>,
        lossless: bool,
    ) -> Self {
        GloveIngest {
            calibration,
            side,
            fixed_latency_ns,
            stream: None,
            producer,
            lossless,
            rate: RateProbe { first: None, claimed_hz: 0, done: true },
            status: Arc::new(GloveStatus::default()),
        }
    }

    /// A (re)connected glove: its device-information feature report sets the units; the clock
    /// mapping and reassembly start fresh.
    pub fn connect(&mut self, info_report: &[u8]) -> Result<DeviceInfo, GloveConnectError> {
        self.disconnect();
        let info = DeviceInfo::decode(info_report)?;
        let expected = match self.side {
            HandSide::Left => GloveSide::Left,
            HandSide::Right => GloveSide::Right,
        };
        if info.side != expected {
            return Err(GloveConnectError::WrongSide { glove: info.side, configured: self.side });
        }
        if info.sensor_count as usize != avi_ht_core::glove::NUM_SENSORS {
            return Err(GloveConnectError::SensorCount(info.sensor_count));
        }
        self.stream = Some(ImuStream::new(ImuScales::new(&info, &self.calibration), self.fixed_latency_ns));
        self.rate = RateProbe { first: None, claimed_hz: info.sample_rate_hz, done: false };
        self.status.claimed_rate_hz.store(info.sample_rate_hz as u64, Ordering::Relaxed);
        self.status.measured_rate_mhz.store(0, Ordering::Relaxed);
        self.status.connects.fetch_add(1, Ordering::Relaxed);
        self.status.connected.store(true, Ordering::Release);
        Ok(info)
    }

    /// The hand this ingest takes a glove for.
    pub fn side(&self) -> HandSide {
        self.side
    }

    pub fn disconnect(&mut self) {
        if let Some(stream) = self.stream.take() {
            self.fold_stats(&stream);
        }
        self.status.connected.store(false, Ordering::Release);
        self.status.clock_settled.store(false, Ordering::Release);
    }

    fn fold_stats(&self, stream: &ImuStream) {
        // Counters of a finished connection are added once, at disconnect (see `publish_stats`).
        let st = stream.stats();
        let s = &self.status;
        s.malformed_reports.fetch_add(st.truncated + st.corrupt + st.duplicates, Ordering::Relaxed);
        s.missing_samples.fetch_add(st.missing_samples, Ordering::Relaxed);
        s.clock_resets.fetch_add(stream.clock_resets(), Ordering::Relaxed);
    }

    /// One input report as received at `host_receive_ns`. Allocation-free.
    pub fn push_report(&mut self, bytes: &[u8], host_receive_ns: u64) -> Pushed {
        self.status.reports.fetch_add(1, Ordering::Relaxed);
        let Some(stream) = self.stream.as_mut() else { return Pushed::Nothing };
        let Some(sample) = stream.push_report(bytes, host_receive_ns) else { return Pushed::Nothing };
        self.status.clock_settled.store(stream.clock_settled(), Ordering::Relaxed);
        self.status.samples.fetch_add(1, Ordering::Relaxed);
        self.check_rate(&sample);
        loop {
            if self.producer.try_push_with(|slot| *slot = sample) {
                return Pushed::Sample;
            }
            if !self.lossless || self.producer.consumer_gone() {
                self.status.dropped_samples.fetch_add(1, Ordering::Relaxed);
                return Pushed::Dropped;
            }
            std::thread::yield_now();
        }
    }

    /// Measures the connection's rate once, from its device clock: a glove whose
    /// device-information report says another rate than it sends is logged (once per
    /// connection) and counted. Two integer operations per sample until then.
    fn check_rate(&mut self, sample: &ImuSample) {
        if self.rate.done {
            return;
        }
        let Some((seq0, t0)) = self.rate.first else {
            self.rate.first = Some((sample.sequence, sample.device_time_us));
            return;
        };
        let steps = sample.sequence.saturating_sub(seq0);
        if steps < RATE_CHECK_SAMPLES {
            return;
        }
        self.rate.done = true;
        let span_us = sample.device_time_us.saturating_sub(t0);
        if span_us == 0 {
            return;
        }
        let measured_hz = steps as f64 * 1e6 / span_us as f64;
        self.status.measured_rate_mhz.store((measured_hz * 1000.0) as u64, Ordering::Relaxed);
        let claimed = self.rate.claimed_hz as f64;
        if (measured_hz / claimed - 1.0).abs() > RATE_TOLERANCE {
            self.status.rate_mismatches.fetch_add(1, Ordering::Relaxed);
            // Once per connection, off the per-frame path (the glove thread, a second in).
            tracing::error!(
                "the glove says it samples at {claimed} Hz but its samples come at {measured_hz:.1} Hz \
                 (its device-information report is wrong: check the firmware)"
            );
        }
    }

    /// Parser counters of the current connection plus all earlier ones.
    pub fn parser_counts(&self) -> (u64, u64) {
        let s = &self.status;
        let (mut malformed, mut missing) =
            (s.malformed_reports.load(Ordering::Relaxed), s.missing_samples.load(Ordering::Relaxed));
        if let Some(stream) = &self.stream {
            let st = stream.stats();
            malformed += st.truncated + st.corrupt + st.duplicates;
            missing += st.missing_samples;
        }
        (malformed, missing)
    }

    pub fn close(&self) {
        self.producer.close();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use avi_ht_core::hand::default_left_hand;
    use avi_ht_core::ring::{Consumer, ring};
    use avi_ht_drivers::glove::protocol::{PROTOCOL_VERSION, SENSOR_COUNT};
    use avi_ht_drivers::glove::{DeviceSample, RawSensor, encode_sample};

    fn info(side: GloveSide, sensors: u8) -> Vec<u8> {
        info_at(side, sensors, 200)
    }

    fn info_at(side: GloveSide, sensors: u8, sample_rate_hz: u16) -> Vec<u8> {
        DeviceInfo {
            protocol_version: PROTOCOL_VERSION,
            firmware_version: 0x0100,
            serial: "TEST".into(),
            sensor_count: sensors,
            side,
            sample_rate_hz,
            accel_range_g: 16,
            gyro_range_dps: 2000,
            device_time_us: 0,
        }
        .encode()
        .to_vec()
    }

    fn ingest(slots: usize) -> (GloveIngest, Consumer<ImuSample>) {
        let (tx, rx) = ring(slots, ImuSample::zeroed);
        (GloveIngest::new(GloveCalibration::default_for(&default_left_hand()), HandSide::Left, 0, tx, false), rx)
    }

    fn reports(k: u16) -> [[u8; 64]; 3] {
        encode_sample(&DeviceSample {
            sequence: k,
            device_time_us: 10_000 + k as u32 * 5000,
            sensors: [RawSensor { accel: [0, 0, 2048], gyro: [0; 3] }; SENSOR_COUNT],
            fault_mask: 0,
            accel_saturation_mask: 0,
            gyro_saturation_mask: 0,
        })
    }

    #[test]
    fn a_glove_for_the_other_hand_or_with_other_sensors_is_refused() {
        let (mut g, _rx) = ingest(8);
        let e = g.connect(&info(GloveSide::Right, 12)).unwrap_err().to_string();
        assert!(e.contains("Right glove") && e.contains("Left hand"), "{e}");
        let e = g.connect(&info(GloveSide::Left, 10)).unwrap_err().to_string();
        assert!(e.contains("sensor_count") && e.contains("10"), "{e}");
        assert!(g.connect(&info(GloveSide::Left, 12)[..20]).is_err(), "a truncated feature report");
        assert!(!g.status.connected.load(Ordering::Relaxed));
        // Reports before a successful connect go nowhere (no units to convert them with).
        assert!(matches!(g.push_report(&reports(0)[0], 1), Pushed::Nothing));
        g.connect(&info(GloveSide::Left, 12)).unwrap();
        assert!(g.status.connected.load(Ordering::Relaxed));
    }

    #[test]
    fn malformed_reports_are_counted_across_reconnects_and_a_full_ring_drops() {
        let (mut g, rx) = ingest(2);
        g.connect(&info(GloveSide::Left, 12)).unwrap();
        let mut t = 1_000_000u64;
        for k in 0..4u16 {
            for (p, mut r) in reports(k).into_iter().enumerate() {
                if k == 1 && p == 2 {
                    r[30] ^= 1; // CRC now fails
                }
                g.push_report(&r, t);
                t += 1_600_000;
            }
        }
        g.push_report(&[0x01, 0x30], t); // truncated
        assert_eq!(g.parser_counts().0, 2);
        // Samples 0, 2 and 3 complete; the ring holds two, the third is dropped (live).
        assert_eq!(rx.len(), 2);
        assert_eq!(g.status.dropped_samples.load(Ordering::Relaxed), 1);
        // Unplug and replug: the counts carry over the new connection.
        g.disconnect();
        g.connect(&info(GloveSide::Left, 12)).unwrap();
        g.push_report(&[0xFF; 64], t);
        assert_eq!(g.parser_counts().0, 3);
        assert_eq!(g.status.connects.load(Ordering::Relaxed), 2);
    }

    #[test]
    fn a_glove_that_claims_another_rate_than_it_sends_is_counted() {
        for (claimed, mismatches) in [(200u16, 0u64), (100, 1)] {
            let (mut g, _rx) = ingest(4);
            g.connect(&info_at(GloveSide::Left, 12, claimed)).unwrap();
            // reports(k): 5 ms apart on the device clock, i.e. 200 Hz.
            for k in 0..=RATE_CHECK_SAMPLES as u16 + 1 {
                for r in reports(k) {
                    g.push_report(&r, 1_000_000 + k as u64 * 5_000_000);
                }
            }
            let measured = g.status.measured_rate_mhz.load(Ordering::Relaxed) as f64 / 1000.0;
            assert!((measured - 200.0).abs() < 0.5, "{measured}");
            assert_eq!(g.status.rate_mismatches.load(Ordering::Relaxed), mismatches, "claimed {claimed}");
        }
    }
}
