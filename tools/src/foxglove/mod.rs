//! `avi-ht foxglove`: any of our recordings (simulated, `avi-htd --record`) as Foxglove shows it,
//! with the official Foxglove schemas (`docs/foxglove.md`): the camera images, the cameras'
//! calibrations and the rig's transforms, the hand skeletons of the truth and of the tracker in
//! 3D, the glove's IMU readings and the tracker's pose fields as plottable messages. The
//! recording's own channels are copied too (unless `--drop-raw`), so the file still replays.
//!
//! A file of its own rather than extra channels in every recording: the images would be written
//! twice, and a live recording already writes ~37.5 MiB/s (`docs/recording.md`).

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

use foxglove::Encode;

use avi_ht_core::recording::{Recording, RecordingError, topics};

mod convert;
pub mod live;

pub use convert::{Converter, RIG_FRAME, Sink, WORLD_FRAME, camera_frame};

#[derive(Debug, thiserror::Error)]
pub enum FoxgloveError {
    #[error(transparent)]
    Recording(#[from] RecordingError),
    #[error("{path}: {source}")]
    Create { path: String, source: std::io::Error },
    #[error("writing {path}: {source}")]
    Write { path: String, source: mcap::McapError },
    #[error("encoding a {schema} message: {message}")]
    Encode { schema: &'static str, message: String },
}

/// What the export wrote.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct FoxgloveSummary {
    /// Messages written, by topic.
    pub messages: BTreeMap<String, u64>,
    /// Messages of the recording that could not be decoded (a corrupt report or image), by topic;
    /// they are still copied as recorded unless `--drop-raw`.
    pub undecodable: BTreeMap<String, u64>,
    /// Why reading stopped before the recording's end (a file cut off), if it did: what was read
    /// up to there is in the output.
    pub stopped_early: Option<String>,
}

/// How to export.
#[derive(Debug, Clone, Copy, Default)]
pub struct FoxgloveOptions {
    /// Leave out the recording's channels that Foxglove cannot decode (raw glove reports, our
    /// image and pose encodings): a smaller file that no longer replays.
    pub drop_raw: bool,
}

/// Writes `output`: `input`'s messages in Foxglove's schemas (and its own channels, see
/// `FoxgloveOptions`).
pub fn export(input: &Path, output: &Path, options: FoxgloveOptions) -> Result<FoxgloveSummary, FoxgloveError> {
    let recording = Recording::open(input)?;
    let mut out = Out::create(output)?;
    // Read through the file's summary: a file cut off has none, and its messages up to the cut
    // are still worth showing (the cut is reported below).
    let metadata = recording.session_metadata().unwrap_or_default();
    if !metadata.is_empty() {
        out.metadata(topics::SESSION_METADATA, metadata)?;
    }
    let mut converter = Converter::default();
    let mut messages = recording.messages()?;
    for message in messages.by_ref() {
        let message = match message {
            Ok(m) => m,
            Err(e) => {
                out.summary.stopped_early = Some(e.to_string());
                break;
            }
        };
        let topic = message.channel.topic.as_str();
        let t = message.log_time;
        let raw = is_raw(&message.channel.message_encoding);
        if !(raw && options.drop_raw) {
            out.copy(&message.channel, t, message.publish_time, &message.data)?;
        }
        let decoded = converter.convert(&mut out, topic, t, &message.data)?;
        if !decoded {
            *out.summary.undecodable.entry(topic.to_string()).or_default() += 1;
        }
    }
    out.finish()
}

/// A channel of ours that Foxglove cannot decode (no schema it knows).
fn is_raw(encoding: &str) -> bool {
    encoding != topics::JSON
}

/// The output file: channels made on first use.
struct Out {
    path: String,
    writer: mcap::Writer<BufWriter<File>>,
    channels: HashMap<String, u16>,
    /// The recording's channel ids -> ours (copied channels).
    copied: HashMap<u16, u16>,
    sequence: HashMap<u16, u32>,
    summary: FoxgloveSummary,
}

impl Out {
    fn create(path: &Path) -> Result<Out, FoxgloveError> {
        let name = path.display().to_string();
        let file = File::create(path).map_err(|source| FoxgloveError::Create { path: name.clone(), source })?;
        let writer = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .compression_level(1)
            .chunk_size(Some(4 << 20))
            .profile("")
            .create(BufWriter::new(file))
            .map_err(|source| FoxgloveError::Write { path: name.clone(), source })?;
        Ok(Out {
            path: name,
            writer,
            channels: HashMap::new(),
            copied: HashMap::new(),
            sequence: HashMap::new(),
            summary: FoxgloveSummary::default(),
        })
    }

    fn err(&self) -> impl Fn(mcap::McapError) -> FoxgloveError + '_ {
        |source| FoxgloveError::Write { path: self.path.clone(), source }
    }

    fn write(
        &mut self,
        channel_id: u16,
        topic: &str,
        log_time: u64,
        publish_time: u64,
        data: &[u8],
    ) -> Result<(), FoxgloveError> {
        let seq = self.sequence.entry(channel_id).or_insert(0);
        let header = mcap::records::MessageHeader { channel_id, sequence: *seq, log_time, publish_time };
        *seq += 1;
        let path = self.path.clone();
        self.writer.write_to_known_channel(&header, data).map_err(|source| FoxgloveError::Write { path, source })?;
        *self.summary.messages.entry(topic.to_string()).or_default() += 1;
        Ok(())
    }

    /// A message of the recording, on a copy of its channel (and schema).
    fn copy(
        &mut self,
        channel: &mcap::Channel,
        log_time: u64,
        publish_time: u64,
        data: &[u8],
    ) -> Result<(), FoxgloveError> {
        let id = match self.copied.get(&channel.id) {
            Some(&c) => c,
            None => {
                let schema_id = match &channel.schema {
                    Some(s) => self.writer.add_schema(&s.name, &s.encoding, &s.data).map_err(self.err())?,
                    None => 0,
                };
                let c = self
                    .writer
                    .add_channel(schema_id, &channel.topic, &channel.message_encoding, &channel.metadata)
                    .map_err(self.err())?;
                self.copied.insert(channel.id, c);
                c
            }
        };
        let topic = channel.topic.clone();
        self.write(id, &topic, log_time, publish_time, data)
    }

    fn metadata(&mut self, name: &str, metadata: BTreeMap<String, String>) -> Result<(), FoxgloveError> {
        let record = mcap::records::Metadata { name: name.to_string(), metadata };
        self.writer.write_metadata(&record).map_err(self.err())
    }

    fn finish(mut self) -> Result<FoxgloveSummary, FoxgloveError> {
        let path = self.path.clone();
        self.writer.finish().map_err(|source| FoxgloveError::Write { path, source })?;
        Ok(self.summary)
    }
}

impl Sink for Out {
    fn log<T: Encode>(&mut self, topic: &str, t: u64, message: &T) -> Result<(), FoxgloveError> {
        let channel = match self.channels.get(topic) {
            Some(&c) => c,
            None => {
                let schema_id = match T::get_schema() {
                    Some(s) => self.writer.add_schema(&s.name, &s.encoding, &s.data).map_err(self.err())?,
                    None => 0,
                };
                let c = self
                    .writer
                    .add_channel(schema_id, topic, &T::get_message_encoding(), &BTreeMap::new())
                    .map_err(self.err())?;
                self.channels.insert(topic.to_string(), c);
                c
            }
        };
        let mut data = Vec::with_capacity(message.encoded_len().unwrap_or(256));
        message
            .encode(&mut data)
            .map_err(|e| FoxgloveError::Encode { schema: std::any::type_name::<T>(), message: e.to_string() })?;
        self.write(channel, topic, t, t, &data)
    }

    fn json(
        &mut self,
        topic: &str,
        schema_name: &str,
        schema: &str,
        t: u64,
        value: &serde_json::Value,
    ) -> Result<(), FoxgloveError> {
        let channel = match self.channels.get(topic) {
            Some(&c) => c,
            None => {
                let schema_id =
                    self.writer.add_schema(schema_name, topics::JSON_SCHEMA, schema.as_bytes()).map_err(self.err())?;
                let c =
                    self.writer.add_channel(schema_id, topic, topics::JSON, &BTreeMap::new()).map_err(self.err())?;
                self.channels.insert(topic.to_string(), c);
                c
            }
        };
        let data =
            serde_json::to_vec(value).map_err(|e| FoxgloveError::Encode { schema: "json", message: e.to_string() })?;
        self.write(channel, topic, t, t, &data)
    }
}
