//! Turns a stream of input reports into complete, timestamped 12-sensor samples.
//!
//! Reports of one sample may arrive in any order and interleaved with the next sample's;
//! samples come out in sequence order. Whatever is wrong with a report is counted in
//! [`StreamStats`], never panicked on.

use super::protocol::{
    DeviceSample, PARTS_PER_SAMPLE, RawSensor, ReportError, ReportPart, SENSOR_COUNT, SENSORS_PER_REPORT, decode_report,
};

/// A complete sample with its host timestamp.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct GloveSample {
    pub sample: DeviceSample,
    /// Sequence number extended past its 16-bit wrap (first sample seen = its raw value).
    pub sequence_unwrapped: u64,
    /// Device clock extended past its 32-bit microsecond wrap.
    pub device_time_us_unwrapped: u64,
    /// Host CLOCK_MONOTONIC time at which the last report of the sample was received.
    pub host_receive_ns: u64,
    /// Host time at which the first report of the sample was received (least delayed, so the
    /// better observation for clock mapping).
    pub first_receive_ns: u64,
}

/// Counters of everything that went wrong (and right) in a report stream.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub struct StreamStats {
    pub reports: u64,
    pub samples: u64,
    /// Reports shorter or longer than 64 bytes.
    pub truncated: u64,
    /// Reports with a wrong id, a bad CRC or an inconsistent header.
    pub corrupt: u64,
    /// Reports whose part was already received, or that belong to a sample already emitted.
    pub duplicates: u64,
    /// Samples that were started but abandoned because a later sample completed first.
    pub incomplete: u64,
    /// Number of times the sequence jumped forward by more than one.
    pub gap_events: u64,
    /// Samples between the first and the newest sequence number seen in any report that never
    /// came out complete (never seen, or abandoned incomplete), less those still pending. Counted
    /// from every decoded report, not only from complete samples: with most reports lost, few
    /// samples complete, and a count between emitted samples alone would say nothing is missing.
    pub missing_samples: u64,
}

#[derive(Debug, Clone, Copy)]
struct Pending {
    sequence: u16,
    device_time_us: u32,
    parts_present: u8,
    sensors: [RawSensor; SENSOR_COUNT],
    fault_mask: u16,
    accel_saturation_mask: u16,
    gyro_saturation_mask: u16,
    first_receive_ns: u64,
    last_receive_ns: u64,
}

/// How many samples may be in flight at once (reports of the next samples can overtake).
const PENDING_SLOTS: usize = 4;

#[derive(Debug, Default)]
pub struct Reassembler {
    pending: [Option<Pending>; PENDING_SLOTS],
    last_emitted: Option<(u16, u64)>,
    last_device_time: Option<(u32, u64)>,
    /// The newest sequence number any decoded report carried (raw, unwrapped), and the first.
    newest_seen: Option<(u16, u64)>,
    first_seen: u64,
    stats: StreamStats,
}

/// Signed distance from `b` to `a` on the 16-bit sequence circle.
fn seq_delta(a: u16, b: u16) -> i32 {
    a.wrapping_sub(b) as i16 as i32
}

impl Reassembler {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn stats(&self) -> StreamStats {
        let mut st = self.stats;
        if let Some((_, newest)) = self.newest_seen {
            let span = newest - self.first_seen + 1;
            let pending = self.pending.iter().flatten().count() as u64;
            st.missing_samples = span.saturating_sub(st.samples + pending);
        }
        st
    }

    fn note_seen(&mut self, sequence: u16) {
        match self.newest_seen {
            None => {
                self.newest_seen = Some((sequence, sequence as u64));
                self.first_seen = sequence as u64;
            }
            Some((newest, unwrapped)) => {
                let ahead = seq_delta(sequence, newest);
                if ahead > 0 {
                    self.newest_seen = Some((sequence, unwrapped + ahead as u64));
                }
            }
        }
    }

    /// Feeds one report as read from the device (report id first). Returns a sample when this
    /// report completes one. Reports that cannot be used are counted and dropped.
    pub fn push(&mut self, bytes: &[u8], host_receive_ns: u64) -> Option<GloveSample> {
        self.stats.reports += 1;
        let part = match decode_report(bytes) {
            Ok(p) => p,
            Err(ReportError::Truncated(_)) => {
                self.stats.truncated += 1;
                return None;
            }
            Err(_) => {
                self.stats.corrupt += 1;
                return None;
            }
        };
        self.note_seen(part.sequence);
        if let Some((last, _)) = self.last_emitted
            && seq_delta(part.sequence, last) <= 0
        {
            self.stats.duplicates += 1;
            return None;
        }
        let slot = self.slot_for(part.sequence, part.device_time_us);
        let Some(p) = self.pending[slot].as_mut() else { return None };
        if p.device_time_us != part.device_time_us {
            // Same sequence number, different clock: one of the two is corrupt. Keep the first.
            self.stats.corrupt += 1;
            return None;
        }
        let bit = 1u8 << part.part;
        if p.parts_present & bit != 0 {
            self.stats.duplicates += 1;
            return None;
        }
        merge(p, &part);
        p.parts_present |= bit;
        p.last_receive_ns = p.last_receive_ns.max(host_receive_ns);
        p.first_receive_ns =
            if p.parts_present == bit { host_receive_ns } else { p.first_receive_ns.min(host_receive_ns) };
        if p.parts_present.count_ones() as usize == PARTS_PER_SAMPLE {
            let done = *p;
            self.pending[slot] = None;
            return Some(self.emit(done));
        }
        None
    }

    /// Finds or opens the pending slot of `sequence`; evicts the oldest when all are busy.
    fn slot_for(&mut self, sequence: u16, device_time_us: u32) -> usize {
        if let Some(i) = self.pending.iter().position(|p| p.is_some_and(|p| p.sequence == sequence)) {
            return i;
        }
        let free = match self.pending.iter().position(Option::is_none) {
            Some(i) => i,
            None => {
                let oldest = (0..PENDING_SLOTS)
                    .filter_map(|i| self.pending[i].map(|p| (i, p.sequence)))
                    .min_by_key(|&(_, s)| seq_delta(s, sequence))
                    .map_or(0, |(i, _)| i); // every slot is busy here, so there is a minimum
                self.pending[oldest] = None;
                self.stats.incomplete += 1;
                oldest
            }
        };
        self.pending[free] = Some(Pending {
            sequence,
            device_time_us,
            parts_present: 0,
            sensors: [RawSensor::default(); SENSOR_COUNT],
            fault_mask: 0,
            accel_saturation_mask: 0,
            gyro_saturation_mask: 0,
            first_receive_ns: 0,
            last_receive_ns: 0,
        });
        free
    }

    fn emit(&mut self, done: Pending) -> GloveSample {
        // Samples older than this one can no longer be emitted in order: abandon them.
        for slot in self.pending.iter_mut() {
            if slot.is_some_and(|p| seq_delta(p.sequence, done.sequence) < 0) {
                *slot = None;
                self.stats.incomplete += 1;
            }
        }
        let sequence_unwrapped = match self.last_emitted {
            None => done.sequence as u64,
            Some((last, last_unwrapped)) => {
                let jump = seq_delta(done.sequence, last) as u64; // > 0, checked in push
                if jump > 1 {
                    self.stats.gap_events += 1;
                }
                last_unwrapped + jump
            }
        };
        self.last_emitted = Some((done.sequence, sequence_unwrapped));
        let device_time_us_unwrapped = match self.last_device_time {
            None => done.device_time_us as u64,
            Some((last, last_unwrapped)) => last_unwrapped + done.device_time_us.wrapping_sub(last) as u64,
        };
        self.last_device_time = Some((done.device_time_us, device_time_us_unwrapped));
        self.stats.samples += 1;
        GloveSample {
            sample: DeviceSample {
                sequence: done.sequence,
                device_time_us: done.device_time_us,
                sensors: done.sensors,
                fault_mask: done.fault_mask,
                accel_saturation_mask: done.accel_saturation_mask,
                gyro_saturation_mask: done.gyro_saturation_mask,
            },
            sequence_unwrapped,
            device_time_us_unwrapped,
            host_receive_ns: done.last_receive_ns,
            first_receive_ns: done.first_receive_ns,
        }
    }
}

fn merge(p: &mut Pending, part: &ReportPart) {
    let first = part.part as usize * SENSORS_PER_REPORT;
    p.sensors[first..first + SENSORS_PER_REPORT].copy_from_slice(&part.sensors);
    for k in 0..SENSORS_PER_REPORT {
        let bit = 1u16 << (first + k);
        if part.fault_bits & (1 << k) != 0 {
            p.fault_mask |= bit;
        }
        if part.saturation_bits & (1 << k) != 0 {
            p.accel_saturation_mask |= bit;
        }
        if part.saturation_bits & (1 << (k + 4)) != 0 {
            p.gyro_saturation_mask |= bit;
        }
    }
}
