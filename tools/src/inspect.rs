//! `avi-ht inspect`: what is in a recording, and whether its streams are healthy.

use std::collections::BTreeMap;

use serde::Serialize;

use avi_ht_core::recording::{GroundTruthMessage, ImageHeader, Recording, RecordingError, topics};
use avi_ht_drivers::glove::{DeviceInfo, Reassembler, StreamStats};

#[derive(Debug, Clone, Serialize)]
pub struct ChannelReport {
    pub topic: String,
    pub message_encoding: String,
    pub schema: Option<String>,
    pub messages: u64,
    pub first_log_ns: u64,
    pub last_log_ns: u64,
    pub rate_hz: f64,
    pub max_interval_ms: f64,
    pub bytes: u64,
}

#[derive(Debug, Clone, Serialize)]
pub struct GloveReport {
    #[serde(flatten)]
    pub stream: StreamStats,
    pub sample_rate_hz: f64,
    pub device: Option<String>,
}

#[derive(Debug, Clone, Serialize)]
pub struct CameraReport {
    pub topic: String,
    pub frames: u64,
    pub bad_frames: u64,
    pub sequence_gaps: u64,
    pub missing_frames: u64,
    pub width: u32,
    pub height: u32,
}

#[derive(Debug, Clone, Serialize)]
pub struct InspectReport {
    pub path: String,
    pub duration_s: f64,
    pub metadata: BTreeMap<String, String>,
    pub channels: Vec<ChannelReport>,
    pub glove: Option<GloveReport>,
    pub cameras: Vec<CameraReport>,
    pub ground_truth_frames: u64,
    pub bad_ground_truth: u64,
    pub mean_occlusion_ratio: f64,
    /// Why reading stopped early (a recording cut off by a crash, say); everything before it
    /// is reported.
    pub read_error: Option<String>,
}

#[derive(Default)]
struct ChannelAcc {
    encoding: String,
    schema: Option<String>,
    count: u64,
    first: u64,
    last: u64,
    max_interval: u64,
    bytes: u64,
}

#[derive(Default)]
struct CameraAcc {
    frames: u64,
    bad: u64,
    gaps: u64,
    missing: u64,
    last_sequence: Option<u32>,
    size: (u32, u32),
}

pub fn inspect(recording: &Recording) -> Result<InspectReport, RecordingError> {
    let mut channels: BTreeMap<String, ChannelAcc> = BTreeMap::new();
    let mut cameras: BTreeMap<String, CameraAcc> = BTreeMap::new();
    let mut glove = Reassembler::new();
    let mut glove_seen = false;
    let mut device = None;
    // (device time us, unwrapped sequence) of the first and last sample.
    let (mut first_sample, mut last_sample) = (None, (0u64, 0u64));
    let (mut gt_frames, mut bad_gt, mut occlusion) = (0u64, 0u64, 0.0);
    let mut read_error = None;
    let mut read = 0u64;
    for message in recording.messages()? {
        let m = match message {
            Ok(m) => m,
            // Nothing readable at all: not a recording. Otherwise report what came before.
            Err(e) if read == 0 => return Err(e),
            Err(e) => {
                read_error = Some(format!("reading stopped after {read} messages: {e}"));
                break;
            }
        };
        read += 1;
        let topic = m.channel.topic.clone();
        let acc = channels.entry(topic.clone()).or_default();
        if acc.count == 0 {
            acc.encoding = m.channel.message_encoding.clone();
            acc.schema = m.channel.schema.as_ref().map(|s| s.name.clone());
            acc.first = m.log_time;
        } else {
            acc.max_interval = acc.max_interval.max(m.log_time.saturating_sub(acc.last));
        }
        acc.count += 1;
        acc.last = m.log_time;
        acc.bytes += m.data.len() as u64;
        match m.channel.message_encoding.as_str() {
            topics::GLOVE_HID_ENCODING => {
                glove_seen = true;
                if let Some(s) = glove.push(&m.data, m.log_time) {
                    let here = (s.device_time_us_unwrapped, s.sequence_unwrapped);
                    first_sample.get_or_insert(here);
                    last_sample = here;
                }
            }
            topics::GLOVE_INFO_ENCODING => {
                device = Some(match DeviceInfo::decode(&m.data) {
                    Ok(i) => format!(
                        "serial {} {:?} fw {:#06x}, {} Hz, +-{} g, +-{} dps",
                        i.serial, i.side, i.firmware_version, i.sample_rate_hz, i.accel_range_g, i.gyro_range_dps
                    ),
                    Err(e) => format!("unreadable device info: {e}"),
                });
            }
            topics::CAMERA_IMAGE_ENCODING => {
                let cam = cameras.entry(topic).or_default();
                match ImageHeader::decode(&m.data) {
                    Ok((h, _)) => {
                        cam.frames += 1;
                        cam.size = (h.width, h.height);
                        if let Some(last) = cam.last_sequence {
                            let jump = h.sequence.wrapping_sub(last);
                            if jump != 1 {
                                cam.gaps += 1;
                                cam.missing += jump.saturating_sub(1) as u64;
                            }
                        }
                        cam.last_sequence = Some(h.sequence);
                    }
                    Err(_) => cam.bad += 1,
                }
            }
            _ if topic == topics::GROUND_TRUTH => match serde_json::from_slice::<GroundTruthMessage>(&m.data) {
                Ok(gt) => {
                    gt_frames += 1;
                    occlusion += gt.occlusion_ratio;
                }
                Err(_) => bad_gt += 1,
            },
            _ => {}
        }
    }
    // A cut-off file has no summary, so no metadata index: say so and go on.
    let metadata = match recording.session_metadata() {
        Ok(m) => m,
        Err(e) => {
            read_error.get_or_insert_with(|| format!("no summary section (metadata unavailable): {e}"));
            BTreeMap::new()
        }
    };
    let first = channels.values().map(|c| c.first).min().unwrap_or(0);
    let last = channels.values().map(|c| c.last).max().unwrap_or(0);
    let stats: StreamStats = glove.stats();
    // The device's sampling rate: sequence steps per second of device clock (missing samples
    // do not lower it; they are counted as gaps).
    let (glove_span_s, glove_steps) = first_sample
        .map(|(t, seq)| ((last_sample.0 - t) as f64 * 1e-6, (last_sample.1 - seq) as f64))
        .unwrap_or((0.0, 0.0));
    Ok(InspectReport {
        path: recording.path().to_string(),
        duration_s: last.saturating_sub(first) as f64 * 1e-9,
        metadata,
        channels: channels
            .into_iter()
            .map(|(topic, c)| {
                let span = c.last.saturating_sub(c.first) as f64 * 1e-9;
                ChannelReport {
                    topic,
                    message_encoding: c.encoding,
                    schema: c.schema,
                    messages: c.count,
                    first_log_ns: c.first,
                    last_log_ns: c.last,
                    rate_hz: if span > 0.0 { (c.count - 1) as f64 / span } else { 0.0 },
                    max_interval_ms: c.max_interval as f64 * 1e-6,
                    bytes: c.bytes,
                }
            })
            .collect(),
        glove: glove_seen.then(|| GloveReport {
            stream: stats,
            sample_rate_hz: if glove_span_s > 0.0 { glove_steps / glove_span_s } else { 0.0 },
            device,
        }),
        cameras: cameras
            .into_iter()
            .map(|(topic, c)| CameraReport {
                topic,
                frames: c.frames,
                bad_frames: c.bad,
                sequence_gaps: c.gaps,
                missing_frames: c.missing,
                width: c.size.0,
                height: c.size.1,
            })
            .collect(),
        ground_truth_frames: gt_frames,
        bad_ground_truth: bad_gt,
        mean_occlusion_ratio: if gt_frames > 0 { occlusion / gt_frames as f64 } else { 0.0 },
        read_error,
    })
}

impl std::fmt::Display for InspectReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(f, "recording  {}", self.path)?;
        writeln!(f, "duration   {:.3} s", self.duration_s)?;
        if let Some(e) = &self.read_error {
            writeln!(f, "WARNING    {e}")?;
        }
        for (k, v) in &self.metadata {
            writeln!(f, "  {k:<12} {v}")?;
        }
        writeln!(
            f,
            "\n{:<24} {:>8} {:>10} {:>12} {:>11}  encoding",
            "channel", "messages", "rate Hz", "max gap ms", "MB"
        )?;
        for c in &self.channels {
            writeln!(
                f,
                "{:<24} {:>8} {:>10.2} {:>12.2} {:>11.2}  {}",
                c.topic,
                c.messages,
                c.rate_hz,
                c.max_interval_ms,
                c.bytes as f64 / 1e6,
                c.message_encoding
            )?;
        }
        if let Some(GloveReport { stream: g, sample_rate_hz, device }) = &self.glove {
            writeln!(
                f,
                "\nglove      {} samples at {:.2} Hz (device clock) from {} reports",
                g.samples, sample_rate_hz, g.reports
            )?;
            writeln!(
                f,
                "           gaps {} ({} samples missing), incomplete {}, duplicates {}, truncated {}, corrupt {}",
                g.gap_events, g.missing_samples, g.incomplete, g.duplicates, g.truncated, g.corrupt
            )?;
            if let Some(d) = device {
                writeln!(f, "           {d}")?;
            }
        }
        for c in &self.cameras {
            writeln!(
                f,
                "camera     {} {} frames {}x{}, sequence gaps {} ({} missing), unreadable {}",
                c.topic, c.frames, c.width, c.height, c.sequence_gaps, c.missing_frames, c.bad_frames
            )?;
        }
        writeln!(
            f,
            "truth      {} frames (unreadable {}), mean occlusion ratio {:.3}",
            self.ground_truth_frames, self.bad_ground_truth, self.mean_occlusion_ratio
        )
    }
}
