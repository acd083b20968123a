//! Time on the simulated rig. The host's CLOCK_MONOTONIC is the reference; session time t (s)
//! is host time since the session's start. The glove runs its own microsecond clock with an
//! offset and a rate error, and its reports reach the host through a USB full-speed interrupt
//! pipe (one report per 1 ms frame) with scheduling jitter.

use avi_ht_core::rng::Rng;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClockSpec {
    /// One-sigma rate error of the glove's crystal, parts per million.
    pub drift_ppm_sigma: f64,
    /// Time from the sample instant until its first report is queued for USB, s.
    pub ready_delay_s: f64,
    /// Host-side latency: fixed part and mean of an exponential part, s.
    pub host_latency_s: f64,
    pub host_jitter_mean_s: f64,
    /// Chance per sample of a scheduling hiccup that holds the reports back.
    pub hiccup_probability: f64,
    pub hiccup_max_s: f64,
    /// Chance that a single report is lost.
    pub report_loss: f64,
}

impl Default for ClockSpec {
    fn default() -> Self {
        ClockSpec {
            drift_ppm_sigma: 30.0,
            ready_delay_s: 350e-6,
            host_latency_s: 80e-6,
            host_jitter_mean_s: 150e-6,
            hiccup_probability: 0.003,
            hiccup_max_s: 8e-3,
            report_loss: 2e-4,
        }
    }
}

#[derive(Debug, Clone)]
pub struct DeviceClock {
    /// Host CLOCK_MONOTONIC at session time 0, ns.
    pub host_start_ns: u64,
    /// Device clock (extended, us) at session time 0.
    pub device_start_us: u64,
    /// Device seconds per host second minus one.
    pub rate_error: f64,
    /// Session time of the first IMU sample, s.
    pub first_sample_s: f64,
}

impl DeviceClock {
    pub fn new(spec: &ClockSpec, rng: &Rng) -> Self {
        let mut r = rng.fork("clock");
        // Some sessions start just before the device clock's 32-bit wrap, to exercise it.
        let device_start_us = if r.uniform() < 0.25 {
            (u32::MAX as u64) - (r.uniform() * 20e6) as u64
        } else {
            (r.uniform() * 3.0e9) as u64
        };
        DeviceClock {
            host_start_ns: 3_600_000_000_000 + (r.uniform() * 3.6e12) as u64,
            device_start_us,
            rate_error: r.normal() * spec.drift_ppm_sigma * 1e-6,
            first_sample_s: r.uniform() * 5e-3,
        }
    }

    pub fn host_ns(&self, t: f64) -> u64 {
        self.host_start_ns + (t * 1e9).round() as u64
    }

    /// Session time of IMU sample k (the device samples every `period_us` of its own clock).
    pub fn sample_time(&self, k: u64, period_us: u64) -> f64 {
        self.first_sample_s + (k * period_us) as f64 * 1e-6 / (1.0 + self.rate_error)
    }

    /// Device timestamp (32-bit, as on the wire) of sample k.
    pub fn sample_device_us(&self, k: u64, period_us: u64) -> u32 {
        let first = self.device_start_us + (self.first_sample_s * 1e6 * (1.0 + self.rate_error)) as u64;
        (first + k * period_us) as u32
    }
}

/// The USB pipe from the glove to the host.
pub struct UsbLink {
    spec: ClockSpec,
    rng: Rng,
    /// Host time at which the pipe is free again, s, and the last delivery time.
    next_frame_s: f64,
    last_delivery_s: f64,
    /// Offset of the USB 1 ms frame grid, s.
    frame_phase_s: f64,
}

impl UsbLink {
    pub fn new(spec: &ClockSpec, rng: &Rng) -> Self {
        let mut r = rng.fork("usb");
        let frame_phase_s = r.uniform() * 1e-3;
        UsbLink {
            spec: *spec,
            rng: r,
            next_frame_s: f64::NEG_INFINITY,
            last_delivery_s: f64::NEG_INFINITY,
            frame_phase_s,
        }
    }

    /// Session times at which the host receives each of a sample's reports (None if lost).
    pub fn deliver<const N: usize>(&mut self, sample_time_s: f64) -> [Option<f64>; N] {
        let ready = sample_time_s + self.spec.ready_delay_s;
        let hiccup = if self.rng.uniform() < self.spec.hiccup_probability {
            self.rng.uniform() * self.spec.hiccup_max_s
        } else {
            0.0
        };
        std::array::from_fn(|_| {
            // Next 1 ms frame boundary at or after both readiness and the previous report's frame.
            let earliest = ready.max(self.next_frame_s);
            let frame = ((earliest - self.frame_phase_s) / 1e-3).ceil() * 1e-3 + self.frame_phase_s;
            self.next_frame_s = frame + 1e-3;
            let receive =
                (frame + self.spec.host_latency_s + self.rng.exponential(self.spec.host_jitter_mean_s) + hiccup)
                    .max(self.last_delivery_s + 1e-6);
            if self.rng.uniform() < self.spec.report_loss {
                return None;
            }
            self.last_delivery_s = receive;
            Some(receive)
        })
    }
}
