//! What the CNN's and the FCN's weight files share: reading one within a size limit, writing
//! one atomically, parsing its safetensors bytes, and the errors of those steps
//! ([`WeightFileError`]), so that each model's file error ([`crate::CnnFileError`],
//! [`crate::FcnFileError`]) adds only what is its own (its tensors, its metadata).

use std::collections::HashMap;
use std::path::Path;

use safetensors::SafeTensors;
use thiserror::Error;

/// Why a weight file could not be read, written or parsed as safetensors.
#[derive(Debug, Error)]
pub enum WeightFileError {
    /// The file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The underlying error.
        source: std::io::Error,
    },
    /// The file is larger than its limit ([`ncasense_fsio::limits`]; nothing past the limit
    /// was read).
    #[error(transparent)]
    TooLarge(ncasense_fsio::ReadError),
    /// The bytes are not a safetensors file (or could not be made into one).
    #[error("{path}: not a safetensors file: {message}")]
    Format {
        /// The file (`(in memory)` for bytes being written).
        path: String,
        /// What the parser said.
        message: String,
    },
}

impl WeightFileError {
    /// A [`WeightFileError::Format`] of `path`.
    pub fn format(path: &str, message: impl ToString) -> Self {
        WeightFileError::Format { path: path.to_string(), message: message.to_string() }
    }
}

/// The name bytes being written have in errors.
pub(crate) const IN_MEMORY: &str = "(in memory)";

/// Read `path` within `limit`.
pub(crate) fn read(limit: &ncasense_fsio::limits::FileLimit, path: &Path) -> Result<Vec<u8>, WeightFileError> {
    limit.read(path).map_err(|e| match e {
        ncasense_fsio::ReadError::Io { source, .. } => WeightFileError::Io { path: path.display().to_string(), source },
        other => WeightFileError::TooLarge(other),
    })
}

/// Write `bytes` to `path` through a temporary sibling renamed over it: an interrupted save
/// never truncates the old file.
pub(crate) fn write(path: &Path, bytes: &[u8]) -> Result<(), WeightFileError> {
    ncasense_fsio::replace_file_atomically(path, bytes).map_err(|e| {
        let (path, source) = e.into_path_and_io();
        WeightFileError::Io { path: path.display().to_string(), source }
    })
}

/// The tensors and the metadata (empty when absent) of safetensors `bytes`; `path` names the
/// file in errors.
pub(crate) fn parse<'b>(
    bytes: &'b [u8],
    path: &str,
) -> Result<(SafeTensors<'b>, HashMap<String, String>), WeightFileError> {
    let st = SafeTensors::deserialize(bytes).map_err(|e| WeightFileError::format(path, e))?;
    let (_, header) = SafeTensors::read_metadata(bytes).map_err(|e| WeightFileError::format(path, e))?;
    Ok((st, header.metadata().clone().unwrap_or_default()))
}

/// The metadata entry `key` of safetensors `bytes`, if any.
pub(crate) fn metadata_entry(bytes: &[u8], path: &str, key: &str) -> Result<Option<String>, WeightFileError> {
    let (_, header) = SafeTensors::read_metadata(bytes).map_err(|e| WeightFileError::format(path, e))?;
    Ok(header.metadata().as_ref().and_then(|m| m.get(key).cloned()))
}
