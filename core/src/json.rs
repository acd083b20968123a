//! The one loader of AVI-HT's JSON files (camera rig, glove calibration, hand model:
//! `docs/calibration.md`, `docs/hand-model.md`): read, parse, validate, each error naming the
//! file and what is wrong with it.

use std::path::Path;

use serde::Serialize;
use serde::de::DeserializeOwned;

/// Reading or parsing a JSON file failed (validation errors are the file type's own).
#[derive(Debug, thiserror::Error)]
pub enum JsonFileError {
    #[error("cannot read {what} {path}: {source}")]
    Io { what: &'static str, path: String, source: std::io::Error },
    #[error("{what} is not valid JSON for the format: {source}")]
    Json { what: &'static str, source: serde_json::Error },
}

/// A validated JSON file format. Implement `WHAT` and `validate`; loading, parsing and writing
/// come with it.
pub trait JsonFile: Serialize + DeserializeOwned {
    /// What the file is, for messages: "camera rig".
    const WHAT: &'static str;
    type Error: From<JsonFileError>;

    /// Checks what the types cannot; names the first bad field.
    fn validate(&self) -> Result<(), Self::Error>;

    fn from_json_str(text: &str) -> Result<Self, Self::Error> {
        let value: Self =
            serde_json::from_str(text).map_err(|source| JsonFileError::Json { what: Self::WHAT, source })?;
        value.validate()?;
        Ok(value)
    }

    fn load(path: &Path) -> Result<Self, Self::Error> {
        let text = std::fs::read_to_string(path).map_err(|source| JsonFileError::Io {
            what: Self::WHAT,
            path: path.display().to_string(),
            source,
        })?;
        Self::from_json_str(&text)
    }

    fn to_json_string(&self) -> String {
        // Serialising plain numbers, strings and vectors cannot fail.
        serde_json::to_string_pretty(self).unwrap_or_default()
    }
}
