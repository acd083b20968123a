//! Reads a recording (memory-mapped) message by message.

use std::fs::File;
use std::path::Path;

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

/// A recording's messages in file order (`Recording::messages`); each owns its bytes.
pub struct Messages<'a> {
    bytes: &'a [u8],
    reader: mcap::sans_io::MessageReader,
}

impl Iterator for Messages<'_> {
    type Item = Result<mcap::Message<'static>, mcap::McapError>;

    fn next(&mut self) -> Option<Self::Item> {
        use mcap::sans_io::MessageReadEvent;
        loop {
            match self.reader.next_event()? {
                Ok(MessageReadEvent::ReadRequest(need)) => {
                    let n = need.min(self.bytes.len());
                    self.reader.insert(n).copy_from_slice(&self.bytes[..n]);
                    self.reader.notify_read(n);
                    self.bytes = &self.bytes[n..];
                }
                Ok(MessageReadEvent::Message(m)) => return Some(Ok(m)),
                Err(e) => return Some(Err(e)),
            }
        }
    }
}

/// The most a chunk may hold uncompressed. Ours are 4 MiB (`RecordingWriter`); the MCAP
/// reader allocates what a chunk's header says before it decompresses, so a corrupt header
/// must be refused before that.
pub const MAX_CHUNK_BYTES: u64 = 256 << 20;

/// The longest compression name a chunk header may carry ("zstd", "lz4", "").
const MAX_COMPRESSION_NAME: u32 = 16;

/// Refuses a recording whose chunk headers claim more than `MAX_CHUNK_BYTES` uncompressed, or a
/// compression name longer than `MAX_COMPRESSION_NAME`: the MCAP reader allocates what a
/// header says before it checks it. Walks the records' opcode and length fields by hand (no
/// allocation, nothing decompressed); stops quietly where the file is cut off or stops making
/// sense (reading the messages reports that, after the ones before it).
fn check_chunk_sizes(path: &str, bytes: &[u8]) -> Result<(), RecordingError> {
    const CHUNK: u8 = 0x06;
    const DATA_END: u8 = 0x0F;
    let u64_at = |at: usize| bytes.get(at..at + 8).map(|b| u64::from_le_bytes(b.try_into().expect("8 bytes")));
    let u32_at = |at: usize| bytes.get(at..at + 4).map(|b| u32::from_le_bytes(b.try_into().expect("4 bytes")));
    let oversized =
        |index, size| RecordingError::OversizedChunk { path: path.to_string(), index, size, limit: MAX_CHUNK_BYTES };
    let mut at = mcap::MAGIC.len();
    let mut index = 0;
    while let (Some(&opcode), Some(len)) = (bytes.get(at), u64_at(at + 1)) {
        let body = at + 9;
        if opcode == DATA_END {
            break;
        }
        if opcode == CHUNK {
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
        let Some(next) = usize::try_from(len).ok().and_then(|l| body.checked_add(l)) else { break };
        at = next;
    }
    Ok(())
}

impl Recording {
    /// A recording held in memory; `name` stands for its path in messages.
    pub fn from_bytes(name: &str, bytes: Vec<u8>) -> Result<Self, RecordingError> {
        if !bytes.starts_with(mcap::MAGIC) {
            return Err(RecordingError::NotMcap { path: name.to_string() });
        }
        check_chunk_sizes(name, &bytes)?;
        Ok(Recording { path: name.to_string(), map: Bytes::Owned(bytes) })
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
        check_chunk_sizes(&path.display().to_string(), &map)?;
        Ok(Recording { path: path.display().to_string(), map: Bytes::Mapped(map) })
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
        Ok(Messages { bytes: &self.map, reader: mcap::sans_io::MessageReader::new_with_options(options) })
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
                return Ok(mcap::read::metadata(&self.map, index).map_err(err)?.metadata);
            }
        }
        Ok(Default::default())
    }
}
