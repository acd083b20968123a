//! Reads a recording (memory-mapped) message by message.

use std::borrow::Cow;
use std::collections::HashMap;
use std::fs::File;
use std::path::Path;
use std::sync::Arc;

use super::record_check::{LengthError, check_lengths, opcode};

#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    #[error("cannot open recording {path}: {source}")]
    Io { path: String, source: std::io::Error },
    #[error("{path} is not a readable MCAP file: {source}")]
    Mcap { path: String, source: mcap::McapError },
    #[error("message is not valid JSON for its schema: {0}")]
    Json(serde_json::Error),
    #[error("{path} is not an MCAP file (it does not start with the MCAP magic bytes)")]
    NotMcap { path: String },
    #[error(
        "{path}: chunk {index} says it holds {size} bytes uncompressed, more than the {limit} a recording's chunk may \
         (a corrupt chunk header)"
    )]
    OversizedChunk { path: String, index: usize, size: u64, limit: u64 },
    #[error("{path}: chunk {index}'s header names a compression {name_len} bytes long (a corrupt chunk header)")]
    BadChunkHeader { path: String, index: usize, name_len: u32 },
    #[error("{path}: a corrupt record at byte {offset}: {problem}")]
    BadRecord { path: String, offset: usize, problem: LengthError },
    #[error("{path}: a corrupt record inside a chunk: {problem}")]
    BadChunkRecord { path: String, problem: LengthError },
    #[error("{path}: {what}")]
    Inconsistent { path: String, what: String },
    #[error("{path} is a directory, not a recording (an MCAP file)")]
    Directory { path: String },
    #[error("no camera channel with index {0}")]
    NoSuchCamera(usize),
    #[error("{path}: its embedded calibration's {what} is invalid: {problem}")]
    InvalidCalibration { path: String, what: &'static str, problem: String },
}

pub struct Recording {
    path: String,
    map: Bytes,
    /// File offsets of the top-level metadata records the length check walked: a metadata
    /// index pointing anywhere else is not followed.
    metadata_offsets: Vec<u64>,
}

/// A recording's bytes: a file mapped read-only, or bytes already in memory (fuzzing, tests).
enum Bytes {
    Mapped(memmap2::Mmap),
    Owned(Vec<u8>),
}

impl std::ops::Deref for Bytes {
    type Target = [u8];
    fn deref(&self) -> &[u8] {
        match self {
            Bytes::Mapped(m) => m,
            Bytes::Owned(v) => v,
        }
    }
}

/// The longest record (a message, a schema) a recording may hold: a 4096x4096 image is 16 MiB.
pub const MAX_RECORD_BYTES: u64 = 64 << 20;

/// A recording's messages in file order (`Recording::messages`); each owns its bytes. Every
/// record's length fields are checked before the `mcap` crate parses it (`record_check`), the
/// records inside chunks too; the first error ends the stream.
pub struct Messages<'a> {
    path: &'a str,
    bytes: &'a [u8],
    reader: mcap::sans_io::LinearReader,
    schemas: HashMap<u16, Arc<mcap::Schema<'static>>>,
    channels: HashMap<u16, Arc<mcap::Channel<'static>>>,
    done: bool,
}

impl Messages<'_> {
    fn mcap_error(&self, source: mcap::McapError) -> RecordingError {
        RecordingError::Mcap { path: self.path.to_string(), source }
    }

    fn inconsistent(&self, what: String) -> RecordingError {
        RecordingError::Inconsistent { path: self.path.to_string(), what }
    }

    /// The message a record is, if it is one; schemas and channels are kept for the messages.
    fn on_record(&mut self, op: u8, data: &[u8]) -> Result<Option<mcap::Message<'static>>, RecordingError> {
        use mcap::records::Record;
        if let Err(problem) = check_lengths(op, data) {
            return Err(RecordingError::BadChunkRecord { path: self.path.to_string(), problem });
        }
        match mcap::parse_record(op, data).map_err(|e| self.mcap_error(e))? {
            Record::Schema { header, data } => {
                if header.id == 0 {
                    return Err(self.mcap_error(mcap::McapError::InvalidSchemaId));
                }
                let schema = mcap::Schema {
                    id: header.id,
                    name: header.name,
                    encoding: header.encoding,
                    data: Cow::Owned(data.into_owned()),
                };
                self.schemas.insert(schema.id, Arc::new(schema));
            }
            Record::Channel(c) => {
                let schema = match c.schema_id {
                    0 => None,
                    id => Some(self.schemas.get(&id).cloned().ok_or_else(|| {
                        self.inconsistent(format!(
                            "channel {} ({}) names schema {id}, which came before it nowhere",
                            c.id, c.topic
                        ))
                    })?),
                };
                let channel = mcap::Channel {
                    id: c.id,
                    topic: c.topic,
                    schema,
                    message_encoding: c.message_encoding,
                    metadata: c.metadata,
                };
                self.channels.insert(channel.id, Arc::new(channel));
            }
            Record::Message { header, data } => {
                let channel = self.channels.get(&header.channel_id).cloned().ok_or_else(|| {
                    self.inconsistent(format!(
                        "message {} names channel {}, which came before it nowhere",
                        header.sequence, header.channel_id
                    ))
                })?;
                return Ok(Some(mcap::Message {
                    channel,
                    sequence: header.sequence,
                    log_time: header.log_time,
                    publish_time: header.publish_time,
                    data: Cow::Owned(data.into_owned()),
                }));
            }
            _ => {}
        }
        Ok(None)
    }
}

impl Iterator for Messages<'_> {
    type Item = Result<mcap::Message<'static>, RecordingError>;

    fn next(&mut self) -> Option<Self::Item> {
        use mcap::sans_io::LinearReadEvent;
        while !self.done {
            let event = match self.reader.next_event() {
                None => break,
                Some(Ok(event)) => event,
                Some(Err(e)) => {
                    self.done = true;
                    return Some(Err(self.mcap_error(e)));
                }
            };
            let (op, data) = match event {
                LinearReadEvent::ReadRequest(need) => {
                    let n = need.min(self.bytes.len());
                    self.reader.insert(n).copy_from_slice(&self.bytes[..n]);
                    self.reader.notify_read(n);
                    self.bytes = &self.bytes[n..];
                    continue;
                }
                // The summary after the data section repeats schemas and channels: the
                // messages end here.
                LinearReadEvent::Record { opcode: opcode::DATA_END, .. } => break,
                LinearReadEvent::Record { opcode, data } => (opcode, data.to_vec()),
            };
            match self.on_record(op, &data) {
                Ok(Some(message)) => return Some(Ok(message)),
                Ok(None) => {}
                Err(e) => {
                    self.done = true;
                    return Some(Err(e));
                }
            }
        }
        self.done = true;
        None
    }
}

/// The most a chunk may hold uncompressed. Ours are 4 MiB (`RecordingWriter`); the MCAP
/// reader allocates what a chunk's header says before it decompresses, so a corrupt header
/// must be refused before that.
pub const MAX_CHUNK_BYTES: u64 = 256 << 20;

/// The longest compression name a chunk header may carry ("zstd", "lz4", "").
const MAX_COMPRESSION_NAME: u32 = 16;

/// Walks the file's top-level records by their opcode and length fields (no allocation,
/// nothing decompressed), the data section and the summary after it, and refuses one whose
/// length fields do not fit in it (`record_check`), a chunk that claims more than
/// `MAX_CHUNK_BYTES` uncompressed, or a compression name longer than `MAX_COMPRESSION_NAME`:
/// the MCAP parser allocates what a length says before it checks it. Stops quietly where the
/// file is cut off or the records stop making sense (reading the messages reports that, after
/// the ones before it). Returns the offsets of the metadata records it checked.
fn check_records(path: &str, bytes: &[u8]) -> Result<Vec<u64>, RecordingError> {
    let u64_at = |at: usize| bytes.get(at..at + 8).map(|b| u64::from_le_bytes(b.try_into().expect("8 bytes")));
    let u32_at = |at: usize| bytes.get(at..at + 4).map(|b| u32::from_le_bytes(b.try_into().expect("4 bytes")));
    let oversized =
        |index, size| RecordingError::OversizedChunk { path: path.to_string(), index, size, limit: MAX_CHUNK_BYTES };
    let mut metadata_offsets = Vec::new();
    let mut at = mcap::MAGIC.len();
    let mut index = 0;
    while let (Some(&op), Some(len)) = (bytes.get(at), u64_at(at + 1)) {
        let body = at + 9;
        let Some(declared_end) = usize::try_from(len).ok().and_then(|l| body.checked_add(l)) else { break };
        if op == opcode::CHUNK && u32_at(body + 28) == Some(0) {
            // Also a chunk cut off by the file's end: the reader streams its records anyway.
            check_uncompressed_chunk(path, bytes, body + 32, declared_end)?;
        }
        let Some(end) = Some(declared_end).filter(|&e| e <= bytes.len()) else { break };
        if op == opcode::CHUNK {
            // Chunk body: message start and end time, uncompressed size (u64 each), CRC (u32),
            // the compression name (u32 length, bytes).
            let (Some(size), Some(name_len)) = (u64_at(body + 16), u32_at(body + 28)) else { break };
            if size > MAX_CHUNK_BYTES {
                return Err(oversized(index, size));
            }
            if name_len > MAX_COMPRESSION_NAME {
                return Err(RecordingError::BadChunkHeader { path: path.to_string(), index, name_len });
            }
            index += 1;
        }
        if let Err(problem) = check_lengths(op, &bytes[body..end]) {
            return Err(RecordingError::BadRecord { path: path.to_string(), offset: at, problem });
        }
        if op == opcode::METADATA {
            metadata_offsets.push(at as u64);
        }
        if op == opcode::FOOTER {
            break;
        }
        at = end;
    }
    Ok(metadata_offsets)
}

/// The records of an uncompressed chunk (its records' length at `at`, the chunk's body declared
/// to end at `end`, which may lie past a cut-off file's end): each must fit in the chunk, and its
/// length fields in itself. The MCAP reader subtracts an inner record's length from what is left
/// of the chunk unchecked (found by fuzzing: an overflow); for a compressed chunk the
/// decompressor bounds it. Where the file ends first, the records read so far are all there is.
fn check_uncompressed_chunk(path: &str, bytes: &[u8], at: usize, end: usize) -> Result<(), RecordingError> {
    let u64_at = |i: usize| bytes.get(i..i + 8).map(|b| u64::from_le_bytes(b.try_into().expect("8 bytes")));
    let Some(records_len) = u64_at(at) else { return Ok(()) };
    let start = at + 8;
    let stop = usize::try_from(records_len).ok().and_then(|l| start.checked_add(l)).map_or(end, |s| s.min(end));
    let mut inner = start;
    while inner < stop {
        let bad = |claimed: u64| RecordingError::BadRecord {
            path: path.to_string(),
            offset: inner,
            problem: LengthError {
                opcode: opcode::CHUNK,
                field: "record inside the chunk",
                claimed,
                available: stop - inner,
            },
        };
        if inner + 9 > stop {
            return Err(bad(9));
        }
        let (Some(&op), Some(len)) = (bytes.get(inner), u64_at(inner + 1)) else { return Ok(()) };
        let Some(record_end) =
            usize::try_from(len).ok().and_then(|l| (inner + 9).checked_add(l)).filter(|&e| e <= stop)
        else {
            return Err(bad(len.saturating_add(9)));
        };
        let Some(body) = bytes.get(inner + 9..record_end) else { return Ok(()) };
        if let Err(problem) = check_lengths(op, body) {
            return Err(RecordingError::BadRecord { path: path.to_string(), offset: inner, problem });
        }
        inner = record_end;
    }
    Ok(())
}

impl Recording {
    /// A recording held in memory; `name` stands for its path in messages.
    pub fn from_bytes(name: &str, bytes: Vec<u8>) -> Result<Self, RecordingError> {
        if !bytes.starts_with(mcap::MAGIC) {
            return Err(RecordingError::NotMcap { path: name.to_string() });
        }
        let metadata_offsets = check_records(name, &bytes)?;
        Ok(Recording { path: name.to_string(), map: Bytes::Owned(bytes), metadata_offsets })
    }

    pub fn open(path: &Path) -> Result<Self, RecordingError> {
        let io = |source| RecordingError::Io { path: path.display().to_string(), source };
        let file = File::open(path).map_err(io)?;
        // A directory opens but cannot be mapped ("No such device"): say what it is.
        if file.metadata().map_err(io)?.is_dir() {
            return Err(RecordingError::Directory { path: path.display().to_string() });
        }
        // SAFETY: the file is opened read-only; a recording is not modified while it is read
        // (if another process truncated it, reads would fault, which is why we only read files
        // this project wrote or was handed).
        let map = unsafe { memmap2::Mmap::map(&file) }.map_err(io)?;
        if !map.starts_with(mcap::MAGIC) {
            return Err(RecordingError::NotMcap { path: path.display().to_string() });
        }
        let metadata_offsets = check_records(&path.display().to_string(), &map)?;
        Ok(Recording { path: path.display().to_string(), map: Bytes::Mapped(map), metadata_offsets })
    }

    pub fn path(&self) -> &str {
        &self.path
    }

    /// All messages in file order. A file cut off before its end (a crashed recorder) is read
    /// up to the cut, where the stream yields an error; so does a chunk whose CRC does not match
    /// its bytes, and a record longer than `MAX_RECORD_BYTES` (a corrupt length, which the
    /// reader would otherwise allocate): a corrupt file is an error, not data
    /// (`docs/recording.md`).
    pub fn messages(&self) -> Result<Messages<'_>, RecordingError> {
        let options = mcap::sans_io::LinearReaderOptions::default()
            .with_skip_end_magic(true)
            .with_validate_chunk_crcs(true)
            .with_record_length_limit(MAX_RECORD_BYTES as usize);
        Ok(Messages {
            path: &self.path,
            bytes: &self.map,
            reader: mcap::sans_io::LinearReader::new_with_options(options),
            schemas: HashMap::new(),
            channels: HashMap::new(),
            done: false,
        })
    }

    pub fn summary(&self) -> Result<Option<mcap::Summary>, RecordingError> {
        mcap::Summary::read(&self.map).map_err(|source| RecordingError::Mcap { path: self.path.clone(), source })
    }

    /// The `session` metadata record, if present.
    pub fn session_metadata(&self) -> Result<std::collections::BTreeMap<String, String>, RecordingError> {
        let err = |source| RecordingError::Mcap { path: self.path.clone(), source };
        let Some(summary) = self.summary()? else { return Ok(Default::default()) };
        for index in &summary.metadata_indexes {
            if index.name == super::topics::SESSION_METADATA {
                // Only a record the length check has seen (a corrupt index could point anywhere).
                if !self.metadata_offsets.contains(&index.offset) {
                    let what =
                        format!("its metadata index points at byte {}, where no metadata record is", index.offset);
                    return Err(RecordingError::Inconsistent { path: self.path.clone(), what });
                }
                return Ok(mcap::read::metadata(&self.map, index).map_err(err)?.metadata);
            }
        }
        Ok(Default::default())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An uncompressed chunk whose inner record claims more than the chunk holds (found by
    /// fuzzing: the MCAP reader's count of what is left of the chunk overflowed): refused at open.
    #[test]
    fn an_uncompressed_chunk_whose_record_overruns_it_is_refused() {
        let record = |op: u8, body: &[u8]| {
            let mut r = vec![op];
            r.extend((body.len() as u64).to_le_bytes());
            r.extend(body);
            r
        };
        let mut header = 0u32.to_le_bytes().to_vec();
        header.extend(0u32.to_le_bytes());
        // Inside the chunk: a record that says 58 bytes and has 4.
        let mut inner = vec![0x05];
        inner.extend(58u64.to_le_bytes());
        inner.extend([0u8; 4]);
        let mut chunk = vec![0u8; 24];
        chunk.extend(0u32.to_le_bytes()); // crc
        chunk.extend(0u32.to_le_bytes()); // compression "" (uncompressed)
        chunk.extend((inner.len() as u64).to_le_bytes());
        chunk.extend(&inner);
        let file = [mcap::MAGIC.to_vec(), record(0x01, &header), record(opcode::CHUNK, &chunk)].concat();
        let e = Recording::from_bytes("overrun", file).err().expect("refused").to_string();
        assert!(
            e.contains("overrun: a corrupt record at byte 74")
                && e.contains("record inside the chunk claims 67 bytes, 13 are left"),
            "{e}"
        );
    }

    /// A channel record inside a chunk whose topic claims more than its record: refused by field
    /// before the MCAP parser sees it (the file-level walk cannot see into compressed chunks).
    #[test]
    fn a_record_inside_a_chunk_is_checked_before_it_is_parsed() {
        let recording = Recording::from_bytes("tiny", mcap::MAGIC.to_vec()).unwrap();
        let mut messages = recording.messages().unwrap();
        let mut channel = vec![1, 0, 0, 0];
        channel.extend(100u32.to_le_bytes());
        channel.extend(b"/calibration");
        let e = messages.on_record(opcode::CHANNEL, &channel).unwrap_err().to_string();
        assert!(
            e.contains("tiny: a corrupt record inside a chunk") && e.contains("topic claims 100 bytes, 12 are left"),
            "{e}"
        );
        // A message before its channel: named, not a panic.
        let message = [vec![9, 0], vec![0; 4], vec![0; 16]].concat();
        let e = messages.on_record(0x05, &message).unwrap_err().to_string();
        assert!(e.contains("names channel 9, which came before it nowhere"), "{e}");
    }
}
