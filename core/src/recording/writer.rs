//! Writes a recording. Messages must be written in non-decreasing log time per channel.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

use super::reader::RecordingError;
use super::topics;
use super::{CalibrationMessage, GroundTruthMessage, HeadPoseMessage, ImageHeader, schemas};
use crate::hand::HandSide;

pub struct RecordingWriter {
    path: String,
    writer: mcap::Writer<BufWriter<File>>,
    glove_hid: u16,
    glove_info: u16,
    cameras: Vec<u16>,
    head_pose: u16,
    calibration: u16,
    ground_truth: u16,
    /// The published poses' channels, by hand, declared at a hand's first pose.
    poses: BTreeMap<String, u16>,
    /// A two-glove recording's glove channels (`topics::glove_hid_of`, `glove_info_of`), by
    /// topic, declared at their first message.
    side_gloves: BTreeMap<String, u16>,
    /// The daemon's status channel, declared at its first message.
    daemon_status: Option<u16>,
    sequence: BTreeMap<u16, u32>,
}

fn mcap_err(path: &Path) -> impl Fn(mcap::McapError) -> RecordingError + '_ {
    move |source| RecordingError::Mcap { path: path.display().to_string(), source }
}

impl RecordingWriter {
    /// Creates the file and declares every channel; `camera_names` in rig order.
    pub fn create(path: &Path, camera_names: &[String]) -> Result<Self, RecordingError> {
        let file =
            File::create(path).map_err(|source| RecordingError::Io { path: path.display().to_string(), source })?;
        let err = mcap_err(path);
        let mut writer = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .compression_level(1)
            .chunk_size(Some(4 << 20))
            .profile("avi-ht")
            .create(BufWriter::new(file))
            .map_err(&err)?;
        let none = BTreeMap::new();
        let glove_hid = writer.add_channel(0, topics::GLOVE_HID, topics::GLOVE_HID_ENCODING, &none).map_err(&err)?;
        let glove_info = writer.add_channel(0, topics::GLOVE_INFO, topics::GLOVE_INFO_ENCODING, &none).map_err(&err)?;
        let mut cameras = Vec::new();
        for (i, name) in camera_names.iter().enumerate() {
            let meta = BTreeMap::from([("camera_index".to_string(), i.to_string())]);
            cameras.push(
                writer
                    .add_channel(0, &topics::camera_image(name), topics::CAMERA_IMAGE_ENCODING, &meta)
                    .map_err(&err)?,
            );
        }
        let head_pose = writer.add_channel(0, topics::HEAD_POSE, topics::HEAD_POSE_ENCODING, &none).map_err(&err)?;
        let calib_schema = writer
            .add_schema("avi_ht.Calibration", topics::JSON_SCHEMA, schemas::CALIBRATION.as_bytes())
            .map_err(&err)?;
        let calibration = writer.add_channel(calib_schema, topics::CALIBRATION, topics::JSON, &none).map_err(&err)?;
        let gt_schema = writer
            .add_schema("avi_ht.GroundTruth", topics::JSON_SCHEMA, schemas::GROUND_TRUTH.as_bytes())
            .map_err(&err)?;
        let ground_truth = writer.add_channel(gt_schema, topics::GROUND_TRUTH, topics::JSON, &none).map_err(&err)?;
        Ok(RecordingWriter {
            path: path.display().to_string(),
            writer,
            glove_hid,
            glove_info,
            cameras,
            head_pose,
            calibration,
            ground_truth,
            poses: BTreeMap::new(),
            side_gloves: BTreeMap::new(),
            daemon_status: None,
            sequence: BTreeMap::new(),
        })
    }

    fn write(&mut self, channel_id: u16, log_time: u64, publish_time: u64, data: &[u8]) -> Result<(), RecordingError> {
        let seq = self.sequence.entry(channel_id).or_insert(0);
        let header = mcap::records::MessageHeader { channel_id, sequence: *seq, log_time, publish_time };
        *seq += 1;
        self.writer
            .write_to_known_channel(&header, data)
            .map_err(|source| RecordingError::Mcap { path: self.path.clone(), source })
    }

    pub fn metadata(&mut self, entries: BTreeMap<String, String>) -> Result<(), RecordingError> {
        self.writer
            .write_metadata(&mcap::records::Metadata { name: topics::SESSION_METADATA.to_string(), metadata: entries })
            .map_err(|source| RecordingError::Mcap { path: self.path.clone(), source })
    }

    /// A glove input report, logged at its host receive time.
    pub fn glove_report(&mut self, host_receive_ns: u64, bytes: &[u8]) -> Result<(), RecordingError> {
        self.write(self.glove_hid, host_receive_ns, host_receive_ns, bytes)
    }

    pub fn glove_info(&mut self, host_ns: u64, bytes: &[u8]) -> Result<(), RecordingError> {
        self.write(self.glove_info, host_ns, host_ns, bytes)
    }

    /// A two-glove recording's input report from the glove on `side`, logged at its host
    /// receive time (`topics::glove_hid_of`).
    pub fn glove_report_of(
        &mut self,
        side: HandSide,
        host_receive_ns: u64,
        bytes: &[u8],
    ) -> Result<(), RecordingError> {
        let channel = self.side_glove_channel(topics::glove_hid_of(side.name()), topics::GLOVE_HID_ENCODING)?;
        self.write(channel, host_receive_ns, host_receive_ns, bytes)
    }

    /// A two-glove recording's device-information report of the glove on `side`.
    pub fn glove_info_of(&mut self, side: HandSide, host_ns: u64, bytes: &[u8]) -> Result<(), RecordingError> {
        let channel = self.side_glove_channel(topics::glove_info_of(side.name()), topics::GLOVE_INFO_ENCODING)?;
        self.write(channel, host_ns, host_ns, bytes)
    }

    fn side_glove_channel(&mut self, topic: String, encoding: &str) -> Result<u16, RecordingError> {
        if let Some(&c) = self.side_gloves.get(&topic) {
            return Ok(c);
        }
        let c = self
            .writer
            .add_channel(0, &topic, encoding, &BTreeMap::new())
            .map_err(|source| RecordingError::Mcap { path: self.path.clone(), source })?;
        self.side_gloves.insert(topic, c);
        Ok(c)
    }

    /// A camera frame, logged at its arrival; publish time is the exposure timestamp.
    pub fn image(
        &mut self,
        camera: usize,
        arrival_ns: u64,
        header: &ImageHeader,
        pixels: &[u8],
    ) -> Result<(), RecordingError> {
        let channel = *self.cameras.get(camera).ok_or(RecordingError::NoSuchCamera(camera))?;
        self.write(channel, arrival_ns, header.exposure_mid_ns, &header.encode(pixels))
    }

    /// A head-tracker pose, logged when it reached the host (`arrival_ns`).
    pub fn head_pose(&mut self, arrival_ns: u64, pose: &HeadPoseMessage) -> Result<(), RecordingError> {
        self.write(self.head_pose, arrival_ns, pose.time_ns, &pose.encode())
    }

    pub fn calibration(&mut self, host_ns: u64, message: &CalibrationMessage) -> Result<(), RecordingError> {
        let json = serde_json::to_vec(message).map_err(RecordingError::Json)?;
        self.write(self.calibration, host_ns, host_ns, &json)
    }

    /// Ground truth, logged at the frame's exposure time.
    pub fn ground_truth(&mut self, message: &GroundTruthMessage) -> Result<(), RecordingError> {
        let json = serde_json::to_vec(message).map_err(RecordingError::Json)?;
        self.write(self.ground_truth, message.exposure_mid_ns, message.exposure_mid_ns, &json)
    }

    /// A pose the daemon published for `hand` (`left`, `right`): the IPC payload's bytes
    /// (`avi_ht_client::HandPose::as_bytes`), logged at its publish time.
    pub fn pose(&mut self, hand: &str, publish_ns: u64, payload: &[u8]) -> Result<(), RecordingError> {
        let channel = match self.poses.get(hand) {
            Some(&c) => c,
            None => {
                let c = self
                    .writer
                    .add_channel(0, &topics::tracker_pose(hand), topics::POSE_ENCODING, &BTreeMap::new())
                    .map_err(|source| RecordingError::Mcap { path: self.path.clone(), source })?;
                self.poses.insert(hand.to_string(), c);
                c
            }
        };
        self.write(channel, publish_ns, publish_ns, payload)
    }

    /// The daemon's counters as JSON (`topics::DAEMON_STATUS`), logged when they were taken.
    pub fn daemon_status(&mut self, host_ns: u64, json: &[u8]) -> Result<(), RecordingError> {
        let channel = match self.daemon_status {
            Some(c) => c,
            None => {
                let c = self
                    .writer
                    .add_channel(0, topics::DAEMON_STATUS, topics::JSON, &BTreeMap::new())
                    .map_err(|source| RecordingError::Mcap { path: self.path.clone(), source })?;
                self.daemon_status = Some(c);
                c
            }
        };
        self.write(channel, host_ns, host_ns, json)
    }

    pub fn finish(mut self) -> Result<(), RecordingError> {
        self.writer.finish().map_err(|source| RecordingError::Mcap { path: self.path.clone(), source })?;
        Ok(())
    }
}
