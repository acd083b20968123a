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
    #[error("no camera channel with index {0}")]
    NoSuchCamera(usize),
    #[error("{path}: its embedded calibration's {what} is invalid: {problem}")]
    InvalidCalibration { path: String, what: &'static str, problem: String },
}

pub struct Recording {
    path: String,
    map: memmap2::Mmap,
}

impl Recording {
    pub fn open(path: &Path) -> Result<Self, RecordingError> {
        let io = |source| RecordingError::Io { path: path.display().to_string(), source };
        let file = File::open(path).map_err(io)?;
        // SAFETY: the file is opened read-only; a recording is not modified while it is read
        // (if another process truncated it, reads would fault, which is why we only read files
        // this project wrote or was handed).
        let map = unsafe { memmap2::Mmap::map(&file) }.map_err(io)?;
        if !map.starts_with(mcap::MAGIC) {
            return Err(RecordingError::NotMcap { path: path.display().to_string() });
        }
        Ok(Recording { path: path.display().to_string(), map })
    }

    pub fn path(&self) -> &str {
        &self.path
    }

    /// All messages in file order. A file cut off before its end (a crashed recorder) is read
    /// up to the cut, where the stream yields an error; so does a chunk whose CRC does not match
    /// its bytes (a corrupt file is an error, not data: `docs/recording.md`).
    pub fn messages(&self) -> Result<mcap::MessageStream<'_>, RecordingError> {
        let options = mcap::read::Options::IgnoreEndMagic | mcap::read::Options::ValidateChunkCrcs;
        mcap::MessageStream::new_with_options(&self.map, options)
            .map_err(|source| RecordingError::Mcap { path: self.path.clone(), source })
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
