//! Why a weight file could not be read or written: every variant names the file, and where a
//! tensor or a metadata key is at fault, that too.

use std::path::PathBuf;

use ncasense_agent::RuleError;

/// An error reading or writing an NCA weight file.
#[derive(Debug, thiserror::Error)]
pub enum ModelFileError {
    /// The file could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What the operating system said.
        source: std::io::Error,
    },
    /// The file is larger than [`ncasense_fsio::limits::MODEL_FILE`] (nothing past the limit
    /// was read).
    #[error(transparent)]
    TooLarge(ncasense_fsio::ReadError),
    /// The bytes are not a well-formed safetensors file (truncated, bad header, bad offsets).
    #[error("{}: not a readable safetensors file: {reason}", path.display())]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// What is wrong, in words.
        reason: String,
    },
    /// A tensor the model needs is not in the file.
    #[error("{}: tensor `{tensor}` is missing (the file holds: {})", path.display(), list(found))]
    MissingTensor {
        /// The missing tensor's name.
        tensor: &'static str,
        /// The names the file does hold.
        found: Vec<String>,
        /// The file.
        path: PathBuf,
    },
    /// The file holds a tensor that is not part of the NCA (nothing is silently dropped).
    #[error(
        "{}: unexpected tensor `{tensor}`; an NCA file holds exactly {}",
        path.display(),
        list(&super::TENSOR_NAMES.map(String::from))
    )]
    UnexpectedTensor {
        /// The unexpected name.
        tensor: String,
        /// The file.
        path: PathBuf,
    },
    /// A tensor has another element type than little-endian `F32`.
    #[error("{}: tensor `{tensor}` has dtype {found}, expected {expected} (convert with `.float()` before saving)", path.display())]
    WrongDtype {
        /// The tensor.
        tensor: &'static str,
        /// The dtype required.
        expected: &'static str,
        /// The dtype found.
        found: String,
        /// The file.
        path: PathBuf,
    },
    /// A tensor has the wrong shape for the model's layout.
    #[error("{}: tensor `{tensor}` has shape {found:?}, expected {expected:?}{}", path.display(), why(because))]
    WrongShape {
        /// The tensor.
        tensor: &'static str,
        /// The shape the layout implies.
        expected: Vec<usize>,
        /// The shape in the file.
        found: Vec<usize>,
        /// Where the expectation came from (e.g. "layout 2/2/1/10 from the metadata").
        because: String,
        /// The file.
        path: PathBuf,
    },
    /// A tensor's shape cannot describe any NCA (so no layout can be inferred from it).
    #[error("{}: tensor `{tensor}` has shape {found:?}, which no NCA has: {reason}", path.display())]
    UnusableShape {
        /// The tensor.
        tensor: &'static str,
        /// The shape in the file.
        found: Vec<usize>,
        /// Why, with the accepted form.
        reason: String,
        /// The file.
        path: PathBuf,
    },
    /// The shapes fit no layout with the paper's defaults and the file does not say which.
    #[error(
        "{}: cannot infer the state layout from {channels} state channels and {update_width} residual outputs \
         (known without metadata: 15 = 2/2/1/10 absolute, 13 = 2/0/1/10 relative); give the layout explicitly \
         (estimate/constants/sensor/hidden, e.g. --layout 2/2/1/10)",
        path.display()
    )]
    AmbiguousLayout {
        /// State channels implied by `update.1.weight`.
        channels: usize,
        /// Residual outputs implied by `update.3.weight`.
        update_width: usize,
        /// The file.
        path: PathBuf,
    },
    /// A weight is NaN or infinite.
    #[error("{}: tensor `{tensor}` holds a non-finite value {value} at flat index {index}", path.display())]
    NonFinite {
        /// The tensor.
        tensor: &'static str,
        /// Flat (row-major) index of the first bad value.
        index: usize,
        /// The value.
        value: f32,
        /// The file.
        path: PathBuf,
    },
    /// `update.0.weight` is not the fixed identity/Sobel bank of the neighbourhood.
    #[error(
        "{}: tensor `update.0.weight` is not the fixed {neighbourhood} perception bank: element {index:?} is {found}, \
         expected {expected} (out channel 3c+f = filter f on channel c; f = identity, sobel-x, sobel-y)",
        path.display()
    )]
    WrongFilters {
        /// The neighbourhood whose filters were expected.
        neighbourhood: &'static str,
        /// Index `[out_channel, 0, row, col]` of the first differing element.
        index: [usize; 4],
        /// The value the bank has there.
        expected: f32,
        /// The value in the file.
        found: f32,
        /// The file.
        path: PathBuf,
    },
    /// A metadata value is missing, unparsable or out of range.
    #[error("{}: metadata `{key}` = {value:?}: {reason}", path.display())]
    BadMetadata {
        /// The metadata key.
        key: &'static str,
        /// The value found (empty when missing).
        value: String,
        /// What is wrong and what is accepted.
        reason: String,
        /// The file.
        path: PathBuf,
    },
    /// The file was written by a newer format version than this build reads.
    #[error("{}: format_version {found}; this build reads versions up to {supported}", path.display())]
    UnsupportedVersion {
        /// The version in the file.
        found: u32,
        /// The newest version this build reads.
        supported: u32,
        /// The file.
        path: PathBuf,
    },
    /// A caller override (layout, fire rate, ...) is out of range.
    #[error("{}: override {option} = {value}: {reason}", path.display())]
    BadOverride {
        /// Which option.
        option: &'static str,
        /// The value given.
        value: String,
        /// What is accepted.
        reason: String,
        /// The file.
        path: PathBuf,
    },
    /// The layout and weights do not make a runnable rule (e.g. too many channels).
    #[error("{}: {source}", path.display())]
    Rule {
        /// What the agent crate refused.
        source: RuleErrorDisplay,
        /// The file.
        path: PathBuf,
    },
    /// Extra metadata given to a save collides with a key the format reserves.
    #[error("{}: extra metadata key `{key}` is reserved by the format", path.display())]
    ReservedKey {
        /// The key.
        key: String,
        /// The file.
        path: PathBuf,
    },
    /// The safetensors writer refused the data.
    #[error("{}: cannot serialise: {reason}", path.display())]
    Serialize {
        /// What the writer said.
        reason: String,
        /// The file.
        path: PathBuf,
    },
}

impl ModelFileError {
    /// The tensor this error is about, if any.
    pub fn tensor(&self) -> Option<&str> {
        match self {
            ModelFileError::MissingTensor { tensor, .. }
            | ModelFileError::WrongDtype { tensor, .. }
            | ModelFileError::WrongShape { tensor, .. }
            | ModelFileError::UnusableShape { tensor, .. }
            | ModelFileError::NonFinite { tensor, .. } => Some(tensor),
            ModelFileError::UnexpectedTensor { tensor, .. } => Some(tensor),
            ModelFileError::WrongFilters { .. } => Some(super::PERCEPTION),
            _ => None,
        }
    }
}

/// [`RuleError`] (from the `no_std` agent crate, which has no `std::error::Error`) wrapped so
/// it can be an error source.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RuleErrorDisplay(pub RuleError);

impl std::fmt::Display for RuleErrorDisplay {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.0.fmt(f)
    }
}

impl std::error::Error for RuleErrorDisplay {}

fn list(names: &[String]) -> String {
    if names.is_empty() {
        "no tensors".to_string()
    } else {
        names.join(", ")
    }
}

fn why(because: &str) -> String {
    if because.is_empty() {
        String::new()
    } else {
        format!(" ({because})")
    }
}

impl From<ncasense_fsio::ReadError> for ModelFileError {
    fn from(e: ncasense_fsio::ReadError) -> Self {
        match e {
            ncasense_fsio::ReadError::Io { path, source } => ModelFileError::Io { path, source },
            other => ModelFileError::TooLarge(other),
        }
    }
}
