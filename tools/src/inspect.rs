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
    /// The glove's report channel (`/glove/hid_report`; `/glove/<side>/hid_report` in a
    /// two-glove recording).
    pub topic: String,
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
    /// One per glove, by channel.
    pub gloves: Vec<GloveReport>,
    pub cameras: Vec<CameraReport>,
    pub ground_truth_frames: u64,
    pub bad_ground_truth: u64,
    /// Of the first hand (the one at the top level of the ground truth).
    pub mean_occlusion_ratio: f64,
    /// Each hand's in a two-hand recording, by side; empty with one hand.
    pub mean_occlusion_by_hand: BTreeMap<String, f64>,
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

/// One glove's stream, reassembled: the channel's reports and its device information.
struct GloveAcc {
    reassembler: Reassembler,
    device: Option<String>,
    /// (device time us, unwrapped sequence) of the first and last sample.
    first_sample: Option<(u64, u64)>,
    last_sample: (u64, u64),
}

impl GloveAcc {
    fn new() -> Self {
        GloveAcc { reassembler: Reassembler::new(), device: None, first_sample: None, last_sample: (0, 0) }
    }

    fn report(self, topic: String) -> GloveReport {
        // The device's sampling rate: sequence steps per second of device clock (missing
        // samples do not lower it; they are counted as gaps).
        let (span_s, steps) = self
            .first_sample
            .map(|(t, seq)| ((self.last_sample.0 - t) as f64 * 1e-6, (self.last_sample.1 - seq) as f64))
            .unwrap_or((0.0, 0.0));
        GloveReport {
            topic,
            stream: self.reassembler.stats(),
            sample_rate_hz: if span_s > 0.0 { steps / span_s } else { 0.0 },
            device: self.device,
        }
    }
}

/// The report channel a glove's device-information channel belongs with.
fn report_topic_of_info(info_topic: &str) -> String {
    match info_topic.strip_suffix("/device_info") {
        Some(prefix) => format!("{prefix}/hid_report"),
        None => topics::GLOVE_HID.to_string(),
    }
}

pub fn inspect(recording: &Recording) -> Result<InspectReport, RecordingError> {
    let mut channels: BTreeMap<String, ChannelAcc> = BTreeMap::new();
    let mut cameras: BTreeMap<String, CameraAcc> = BTreeMap::new();
    // By report channel: a two-glove recording's streams must not be reassembled as one.
    let mut gloves: BTreeMap<String, GloveAcc> = BTreeMap::new();
    let (mut gt_frames, mut bad_gt, mut occlusion) = (0u64, 0u64, 0.0);
    let mut two_hands: BTreeMap<String, f64> = BTreeMap::new();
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
                let glove = gloves.entry(topic).or_insert_with(GloveAcc::new);
                if let Some(s) = glove.reassembler.push(&m.data, m.log_time) {
                    let here = (s.device_time_us_unwrapped, s.sequence_unwrapped);
                    glove.first_sample.get_or_insert(here);
                    glove.last_sample = here;
                }
            }
            topics::GLOVE_INFO_ENCODING => {
                let glove = gloves.entry(report_topic_of_info(&topic)).or_insert_with(GloveAcc::new);
                glove.device = Some(match DeviceInfo::decode(&m.data) {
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
                    occlusion += gt.hand.occlusion_ratio;
                    if let Some(other) = &gt.other_hand {
                        for h in [&gt.hand, other] {
                            *two_hands.entry(h.hand_side.name().to_string()).or_insert(0.0) += h.occlusion_ratio;
                        }
                    }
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
        gloves: gloves.into_iter().map(|(topic, g)| g.report(topic)).collect(),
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
        mean_occlusion_by_hand: two_hands
            .into_iter()
            .map(|(side, sum)| (side, sum / gt_frames.max(1) as f64))
            .collect(),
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
        for GloveReport { topic, stream: g, sample_rate_hz, device } in &self.gloves {
            writeln!(
                f,
                "\nglove      {topic}: {} samples at {:.2} Hz (device clock) from {} reports",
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
        write!(
            f,
            "truth      {} frames (unreadable {}), mean occlusion ratio {:.3}",
            self.ground_truth_frames, self.bad_ground_truth, self.mean_occlusion_ratio
        )?;
        for (side, ratio) in &self.mean_occlusion_by_hand {
            write!(f, "; {side} hand {ratio:.3}")?;
        }
        writeln!(f)
    }
}
