//! Glove bytes to IMU samples in the ring: the feature report configures the units, each input
//! report goes through the shared parser (`features::ImuStream`: reassembly, clock mapping,
//! units). Live HID and replay both call this, so replay tests the live path's parsing.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use avi_ht_drivers::glove::{DeviceInfo, FeatureError, GloveSide};

use crate::features::{ImuSample, ImuScales, ImuStream};
use crate::glove::GloveCalibration;
use crate::hand::HandSide;
use crate::ring::Producer;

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
        if info.sensor_count as usize != crate::glove::NUM_SENSORS {
            return Err(GloveConnectError::SensorCount(info.sensor_count));
        }
        self.stream = Some(ImuStream::new(ImuScales::new(&info, &self.calibration), self.fixed_latency_ns));
        self.status.connects.fetch_add(1, Ordering::Relaxed);
        self.status.connected.store(true, Ordering::Release);
        Ok(info)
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
