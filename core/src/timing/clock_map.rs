//! Maps the glove's microsecond clock onto host time from (device time, host receive time)
//! pairs. USB delivery only ever adds delay, so the lower envelope of host - device is the
//! offset plus the fixed part of the latency: the mapper tracks per-block minima and fits a
//! line through the recent ones, which follows crystal drift and ignores jitter and hiccups.

/// Device time span of one block of observations, us.
const BLOCK_US: u64 = 1_000_000;
const BLOCKS: usize = 10;

#[derive(Debug, Clone)]
pub struct ClockMapper {
    /// Subtracted from the estimated offset: the part of the delivery latency that is never
    /// jitter (sensor read-out, packing, USB frame), configured per device.
    fixed_latency_ns: i64,
    current: Option<(u64, i64)>,
    current_block: u64,
    /// (device time us, minimum offset ns) of the last completed blocks, oldest first.
    minima: Vec<(u64, i64)>,
    fit: Option<(f64, f64, f64)>,
}

impl ClockMapper {
    pub fn new(fixed_latency_ns: i64) -> Self {
        ClockMapper {
            fixed_latency_ns,
            current: None,
            current_block: 0,
            minima: Vec::with_capacity(BLOCKS + 1),
            fit: None,
        }
    }

    /// Adds one observation: a sample stamped `device_us` by the device was received at `host_ns`.
    pub fn observe(&mut self, device_us: u64, host_ns: u64) {
        let offset = host_ns as i64 - (device_us as i64) * 1000;
        let block = device_us / BLOCK_US;
        if block != self.current_block {
            if let Some(done) = self.current.take() {
                if self.minima.len() == BLOCKS {
                    self.minima.remove(0);
                }
                self.minima.push(done);
                self.refit();
            }
            self.current_block = block;
        }
        if self.current.is_none_or(|(_, best)| offset < best) {
            self.current = Some((device_us, offset));
        }
    }

    fn refit(&mut self) {
        let n = self.minima.len() as f64;
        let mean_d = self.minima.iter().map(|m| m.0 as f64).sum::<f64>() / n;
        let mean_o = self.minima.iter().map(|m| m.1 as f64).sum::<f64>() / n;
        let (mut sdd, mut sdo) = (0.0, 0.0);
        for &(d, o) in &self.minima {
            let (dd, oo) = (d as f64 - mean_d, o as f64 - mean_o);
            sdd += dd * dd;
            sdo += dd * oo;
        }
        let slope = if n >= 3.0 && sdd > 0.0 { sdo / sdd } else { 0.0 };
        // Minima sit at the low edge of the jitter; a line through them is a lower envelope
        // only up to the scatter of the minima, so shift it down onto the lowest one.
        let lowest =
            self.minima.iter().map(|&(d, o)| o as f64 - (mean_o + slope * (d as f64 - mean_d))).fold(0.0f64, f64::min);
        self.fit = Some((mean_d, mean_o + lowest, slope));
    }

    /// A line is fitted (the first second of observations is complete).
    pub fn is_settled(&self) -> bool {
        self.fit.is_some()
    }

    /// Forgets everything (the device clock restarted or jumped).
    pub fn reset(&mut self) {
        *self = ClockMapper::new(self.fixed_latency_ns);
    }

    /// Host time of a device timestamp; None before the first observation.
    pub fn host_ns(&self, device_us: u64) -> Option<u64> {
        // Until a block completes, the running minimum is the best estimate.
        let (d0, o0, slope) = match (self.fit, self.current) {
            (Some(fit), _) => fit,
            (None, Some((d, o))) => (d as f64, o as f64, 0.0),
            (None, None) => return None,
        };
        let offset = o0 + slope * (device_us as f64 - d0) - self.fixed_latency_ns as f64;
        Some((device_us as f64 * 1000.0 + offset).max(0.0) as u64)
    }
}
