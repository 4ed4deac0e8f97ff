//! Weight files: an [`NcaModel`] as safetensors with the PyTorch `nn.Sequential` names of
//! SPEC §6, so a model trained by the reference kit loads here and one trained here loads into
//! the kit's PyTorch module.
//!
//! | tensor | shape | holds |
//! |---|---|---|
//! | `update.0.weight` | `[3C, 1, 3, 3]` | the fixed perception bank: out channel `3c + f` is filter `f` (identity, Sobel-x, Sobel-y) on state channel `c`, PyTorch's grouped-conv order |
//! | `update.1.weight` | `[H, 3C, 1, 1]` | first 1x1 layer ([`NcaModel::w1`]) |
//! | `update.1.bias` | `[H]` | |
//! | `update.3.weight` | `[U, H, 1, 1]` | second 1x1 layer ([`NcaModel::w2`]), `U` = estimate + hidden channels |
//! | `update.3.bias` | `[U]` | |
//!
//! All tensors are little-endian `F32`. The [`metadata`] block records the rest of the
//! [`NcaConfig`](crate::NcaConfig); files are written with sorted header keys, so the same model always gives the
//! same bytes.
//!
//! Loading checks every tensor's presence, dtype and shape, rejects NaN and infinite weights and
//! checks the metadata's ranges. Each setting is taken from, in order: the caller's
//! [`LoadOptions`], the file's metadata (this crate's keys, or for the layout the kit's
//! `estimation_dim`/`constant_dim`/`sensor_dim`/`hidden_dim`), and finally the paper's defaults:
//! the layout from the shapes (15 channels = 2/2/1/10, 13 = 2/0/1/10; otherwise estimate 2,
//! sensor 1, hidden = residual outputs - 2, and constants 0 or 2), the variant relative when the
//! layout has no constants and absolute otherwise, the pitch 37.5 mm (absolute) or 1 tile
//! (relative), fire rate 0.8, steps 15..30. This is how a file written by PyTorch's
//! `safetensors.torch.save_file(model.state_dict())` (no metadata) loads.
//!
//! The estimate order ([`EstimateOrder`]) comes from the caller, the file's `estimate_order`
//! key, or otherwise from the file's origin: a relative model whose layout is stated by the
//! reference kit's keys (`estimation_dim`, ...) is the kit's, and the kit's relative models
//! output `(Δrow, Δcol)`, so it reads as [`EstimateOrder::RowCol`]
//! ([`SettingSource::KitConvention`], recorded in [`ModelFileInfo::estimate_order_from`]);
//! every other file reads as `(x, y)`. `row-col` with the absolute variant is refused.
//!
//! The perception bank is checked against the neighbourhood: it must be the identity/Sobel
//! bank multiplied by the neighbourhood's mask, which is what the reference kit builds and
//! stores (`kernel * mask`), and what a plain PyTorch grouped conv then computes with. When no
//! neighbourhood is stated, the bank says which: exactly the Manhattan-masked bank is read as
//! Manhattan, the full bank as Chebyshev (the kit's shipped models, whose metadata does not name
//! the neighbourhood, hold the full bank). A stated neighbourhood that disagrees with the bank
//! is refused rather than run, because the result would differ from what PyTorch computes with
//! the same file.

mod error;
pub mod metadata;
mod read;
#[cfg(test)]
mod tests;

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use ncasense_agent::{Neighbourhood, StateLayout, Variant, FILTERS_PER_CHANNEL};
use safetensors::tensor::{Dtype, SafeTensorError, View};
use safetensors::SafeTensors;
use serde::{Deserialize, Serialize};

pub use error::{ModelFileError, RuleErrorDisplay};
pub use metadata::{format_layout, parse_layout, LayoutParseError, LayoutSource, FORMAT_VERSION};

use super::{EstimateOrder, NcaModel, StepRange};

/// Name of the fixed perception filters.
pub const PERCEPTION: &str = "update.0.weight";
/// Name of the first layer's weights.
pub const W1: &str = "update.1.weight";
/// Name of the first layer's bias.
pub const B1: &str = "update.1.bias";
/// Name of the second layer's weights.
pub const W2: &str = "update.3.weight";
/// Name of the second layer's bias.
pub const B2: &str = "update.3.bias";
/// Every tensor of an NCA file.
pub const TENSOR_NAMES: [&str; 5] = [PERCEPTION, W1, B1, W2, B2];

/// Caller overrides for settings a file may not state (files without metadata) or that the
/// caller wants otherwise. A `Some` wins over the file's metadata; the shapes are still checked
/// against the result.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LoadOptions {
    /// The state layout (channel counts).
    pub layout: Option<StateLayout>,
    /// Absolute or relative.
    pub variant: Option<Variant>,
    /// Chebyshev or Manhattan.
    pub neighbourhood: Option<Neighbourhood>,
    /// Fire rate in `(0, 1]`.
    pub fire_rate: Option<f32>,
    /// Steps per run.
    pub steps: Option<StepRange>,
    /// Board pitch in the estimate's units.
    pub pitch: Option<f32>,
    /// The order of the estimate channels (for the relative variant only `row-col` differs).
    pub estimate_order: Option<EstimateOrder>,
}

/// Where a setting of a loaded model came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SettingSource {
    /// The caller's [`LoadOptions`].
    Override,
    /// The file's metadata.
    Metadata,
    /// The reference kit's convention, the file being the kit's (its layout is stated by the
    /// kit's metadata keys).
    KitConvention,
    /// Not stated: the format's default.
    Default,
}

/// What a loaded file said about itself, beyond the model.
#[derive(Clone, Debug, PartialEq)]
pub struct ModelFileInfo {
    /// The raw `__metadata__` block (empty when the file has none), unknown keys included.
    pub metadata: BTreeMap<String, String>,
    /// Where the state layout came from.
    pub layout_from: LayoutSource,
    /// Settings neither stated by the file nor overridden, so taken from the paper's defaults
    /// or inferred (names: `layout`, `variant`, `neighbourhood`, `fire_rate`, `steps`, `pitch`).
    pub defaulted: Vec<&'static str>,
    /// Where the estimate order came from.
    pub estimate_order_from: SettingSource,
}

/// A model read from a file, with what the file said about itself.
#[derive(Clone, Debug, PartialEq)]
pub struct LoadedModel {
    /// The model.
    pub model: NcaModel,
    /// Provenance of its settings.
    pub info: ModelFileInfo,
}

/// Read a weight file (see the module docs for what is checked and the order of precedence).
pub fn load(path: impl AsRef<Path>, options: &LoadOptions) -> Result<LoadedModel, ModelFileError> {
    let path = path.as_ref();
    let bytes = ncasense_fsio::limits::MODEL_FILE.read(path)?;
    from_bytes(&bytes, path, options)
}

/// Write a model to `path` with the standard metadata.
pub fn save(model: &NcaModel, path: impl AsRef<Path>) -> Result<(), ModelFileError> {
    save_with_metadata(model, path, &BTreeMap::new())
}

/// Write a model with extra metadata (e.g. training provenance); the extra keys must not be
/// ones the format reserves.
pub fn save_with_metadata(
    model: &NcaModel,
    path: impl AsRef<Path>,
    extra: &BTreeMap<String, String>,
) -> Result<(), ModelFileError> {
    let path = path.as_ref();
    let bytes = encode(model, extra, path)?;
    // Through a temporary sibling renamed over the old file: an interrupted save leaves the
    // old model or the new one, never a truncated file.
    ncasense_fsio::replace_file_atomically(path, &bytes).map_err(|e| {
        let (path, source) = e.into_path_and_io();
        ModelFileError::Io { path, source }
    })
}

/// The bytes of a weight file for `model` (what [`save_with_metadata`] writes).
pub fn to_bytes(model: &NcaModel, extra: &BTreeMap<String, String>) -> Result<Vec<u8>, ModelFileError> {
    encode(model, extra, Path::new("<memory>"))
}

/// Read a weight file from memory; `origin` names it in errors. Three stages: parse the
/// container and its metadata, validate the tensors against the layout, build the model.
pub fn from_bytes(bytes: &[u8], origin: &Path, options: &LoadOptions) -> Result<LoadedModel, ModelFileError> {
    let file = read::parse_file(bytes, origin, options)?;
    let tensors = read::validate_tensors(&file, options, origin)?;
    read::build_model(file, tensors, options, origin)
}

impl NcaModel {
    /// Read a weight file with no overrides (see [`load`]).
    pub fn load(path: impl AsRef<Path>) -> Result<NcaModel, ModelFileError> {
        load(path, &LoadOptions::default()).map(|l| l.model)
    }

    /// Write this model to a weight file (see [`save`]).
    pub fn save(&self, path: impl AsRef<Path>) -> Result<(), ModelFileError> {
        save(self, path)
    }
}

/// The perception bank `[3C, 1, 3, 3]` for `channels` state channels, masked by the
/// neighbourhood, flat row-major: element `((3c + f) * 3 + row) * 3 + col`.
pub fn perception_bank(channels: usize, neighbourhood: Neighbourhood) -> Vec<f32> {
    let kernels = neighbourhood.kernels();
    let mut out = Vec::with_capacity(channels * FILTERS_PER_CHANNEL * 9);
    for _ in 0..channels {
        for k in &kernels {
            for row in k {
                out.extend_from_slice(row);
            }
        }
    }
    out
}

/// The first element where `bank` differs from the expected bank (tolerance 1e-6).
fn filter_mismatch(bank: &[f32], channels: usize, n: Neighbourhood) -> Option<(usize, f32, f32)> {
    let expected = perception_bank(channels, n);
    expected.iter().zip(bank).enumerate().find(|(_, (e, f))| (*e - *f).abs() > 1e-6).map(|(i, (e, f))| (i, *e, *f))
}

fn wrong_filters(bank: &[f32], channels: usize, n: Neighbourhood, path: &Path) -> ModelFileError {
    let (i, expected, found) = filter_mismatch(bank, channels, n).unwrap_or((0, 0.0, 0.0));
    ModelFileError::WrongFilters {
        neighbourhood: n.name(),
        index: [i / 9, 0, (i % 9) / 3, i % 3],
        expected,
        found,
        path: path.to_path_buf(),
    }
}

/// The layout from the shapes with the paper's defaults.
fn infer_layout(w1: &[usize], w2: &[usize], path: &Path) -> Result<StateLayout, ModelFileError> {
    let unusable = |tensor, found: &[usize], reason: &str| ModelFileError::UnusableShape {
        tensor,
        found: found.to_vec(),
        reason: reason.to_string(),
        path: path.to_path_buf(),
    };
    let pw = match w1 {
        [_, pw, 1, 1] if *pw > 0 && pw % FILTERS_PER_CHANNEL == 0 => *pw,
        _ => return Err(unusable(W1, w1, "expected [hidden_units, 3*channels, 1, 1]")),
    };
    let uw = match w2 {
        [uw, _, 1, 1] if *uw > 0 => *uw,
        _ => return Err(unusable(W2, w2, "expected [estimate+hidden channels, hidden_units, 1, 1]")),
    };
    let channels = pw / FILTERS_PER_CHANNEL;
    let ambiguous = ModelFileError::AmbiguousLayout { channels, update_width: uw, path: path.to_path_buf() };
    // estimate 2, sensor 1, hidden = uw - 2, constants = the rest (0 or 2).
    if uw < 2 || channels < uw + 1 {
        return Err(ambiguous);
    }
    let constants = channels - uw - 1;
    if constants != 0 && constants != 2 {
        return Err(ambiguous);
    }
    let layout = StateLayout { estimate: 2, constants, sensor: 1, hidden: uw - 2 };
    layout.check().map_err(|_| ambiguous)?;
    Ok(layout)
}

fn check_overrides(options: &LoadOptions, path: &Path) -> Result<(), ModelFileError> {
    let bad = |option, value: String, reason: String| ModelFileError::BadOverride {
        option,
        value,
        reason,
        path: path.to_path_buf(),
    };
    if let Some(l) = options.layout {
        let max = ncasense_agent::MAX_CHANNELS;
        if [l.estimate, l.constants, l.sensor, l.hidden].iter().any(|&n| n > max) {
            return Err(bad("layout", format!("{l:?}"), format!("each channel count must be in 0..={max}")));
        }
        l.check().map_err(|e| bad("layout", format_layout(&l), e.to_string()))?;
    }
    if let Some(r) = options.fire_rate {
        metadata::check_fire_rate(r).map_err(|e| bad("fire_rate", r.to_string(), e))?;
    }
    if let Some(s) = options.steps {
        metadata::check_steps(s).map_err(|e| bad("steps", format!("{}..{}", s.min, s.max), e))?;
    }
    if let Some(p) = options.pitch {
        metadata::check_pitch(p).map_err(|e| bad("pitch", p.to_string(), e))?;
    }
    Ok(())
}

/// Parse the container, turning the safetensors crate's errors into words.
fn parse<'a>(bytes: &'a [u8], path: &Path) -> Result<SafeTensors<'a>, ModelFileError> {
    let corrupt = |reason: String| ModelFileError::Corrupt { path: path.to_path_buf(), reason };
    if bytes.len() < 8 {
        return Err(corrupt(format!(
            "the file is {} bytes long; a safetensors file starts with an 8-byte header length",
            bytes.len()
        )));
    }
    let header_len = u64::from_le_bytes(bytes[..8].try_into().unwrap_or_default());
    let rest = bytes.len() as u64 - 8;
    if header_len > rest {
        return Err(corrupt(format!(
            "the header length field says {header_len} bytes but only {rest} follow (truncated, or not safetensors)"
        )));
    }
    SafeTensors::deserialize(bytes).map_err(|e| {
        corrupt(match e {
            SafeTensorError::MetadataIncompleteBuffer => {
                let data = rest - header_len;
                match declared_data_len(bytes, header_len as usize) {
                    Some(need) if need > data => {
                        format!("truncated: the header's tensors need {need} data bytes, the file holds {data}")
                    }
                    Some(need) => format!("{} unexpected bytes after the last tensor's data", data - need),
                    None => "the data section does not match the header".to_string(),
                }
            }
            SafeTensorError::InvalidHeader(e) => format!("the header is not UTF-8: {e}"),
            SafeTensorError::InvalidHeaderDeserialization(e) => format!("the header is not a valid JSON table: {e}"),
            other => other.to_string(),
        })
    })
}

/// The end of the last tensor's data according to the header, if the header parses.
fn declared_data_len(bytes: &[u8], header_len: usize) -> Option<u64> {
    let header: serde_json::Value = serde_json::from_slice(bytes.get(8..8 + header_len)?).ok()?;
    header
        .as_object()?
        .iter()
        .filter(|(k, _)| k.as_str() != "__metadata__")
        .filter_map(|(_, v)| v.get("data_offsets")?.get(1)?.as_u64())
        .max()
}

/// One tensor to write: its dtype, shape and little-endian bytes (the tests also write other
/// dtypes and damaged bytes through it).
struct RawTensor {
    dtype: Dtype,
    shape: Vec<usize>,
    bytes: Vec<u8>,
}

impl RawTensor {
    /// An `F32` tensor of `shape` holding `values`.
    fn f32(shape: Vec<usize>, values: &[f32]) -> Self {
        RawTensor { dtype: Dtype::F32, shape, bytes: values.iter().flat_map(|v| v.to_le_bytes()).collect() }
    }
}

impl View for &RawTensor {
    fn dtype(&self) -> Dtype {
        self.dtype
    }
    fn shape(&self) -> &[usize] {
        &self.shape
    }
    fn data(&self) -> Cow<'_, [u8]> {
        Cow::Borrowed(&self.bytes)
    }
    fn data_len(&self) -> usize {
        self.bytes.len()
    }
}

fn encode(model: &NcaModel, extra: &BTreeMap<String, String>, path: &Path) -> Result<Vec<u8>, ModelFileError> {
    let p = || PathBuf::from(path);
    model.rule().map_err(|e| ModelFileError::Rule { source: RuleErrorDisplay(e), path: p() })?;
    let c = &model.config;
    let bad = |key, value: String, reason| ModelFileError::BadMetadata { key, value, reason, path: p() };
    metadata::check_fire_rate(c.fire_rate).map_err(|r| bad("fire_rate", c.fire_rate.to_string(), r))?;
    metadata::check_steps(c.steps).map_err(|r| bad("steps_max", format!("{}..{}", c.steps.min, c.steps.max), r))?;
    metadata::check_pitch(c.pitch).map_err(|r| bad("pitch", c.pitch.to_string(), r))?;
    if let Some(u) = &c.uncertainty {
        u.check().map_err(|r| bad(metadata::UNCERTAINTY, format!("{u:?}"), r))?;
    }
    if let Some(key) = extra.keys().find(|k| metadata::RESERVED.contains(&k.as_str())) {
        return Err(ModelFileError::ReservedKey { key: key.clone(), path: p() });
    }
    let (l, hu) = (c.layout, c.hidden_units);
    let bank = perception_bank(l.channels(), c.neighbourhood);
    let tensors = [
        (PERCEPTION, RawTensor::f32(vec![FILTERS_PER_CHANNEL * l.channels(), 1, 3, 3], &bank)),
        (W1, RawTensor::f32(vec![hu, l.perception_width(), 1, 1], &model.w1)),
        (B1, RawTensor::f32(vec![hu], &model.b1)),
        (W2, RawTensor::f32(vec![l.update_width(), hu, 1, 1], &model.w2)),
        (B2, RawTensor::f32(vec![l.update_width()], &model.b2)),
    ];
    for (name, t) in &tensors {
        let values = t.bytes.chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]));
        if let Some((index, value)) = values.enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(ModelFileError::NonFinite { tensor: name, index, value, path: p() });
        }
    }
    let mut meta = metadata::write(c);
    meta.extend(extra.iter().map(|(k, v)| (k.clone(), v.clone())));
    let bytes = safetensors::serialize(tensors.iter().map(|(n, t)| (*n, t)), Some(meta.into_iter().collect()))
        .map_err(|e| ModelFileError::Serialize { reason: e.to_string(), path: p() })?;
    canonical_header(bytes).map_err(|reason| ModelFileError::Serialize { reason, path: p() })
}

/// One entry of a safetensors JSON header: a tensor's place in the data section, or the
/// `__metadata__` table of strings. Field order is alphabetical, as the sorted header has it.
#[derive(Serialize, Deserialize)]
#[serde(untagged)]
enum HeaderEntry {
    /// A tensor.
    Tensor {
        /// Start and end in the data section.
        data_offsets: [u64; 2],
        /// Element type, e.g. `F32`.
        dtype: String,
        /// Dimensions.
        shape: Vec<usize>,
    },
    /// The `__metadata__` strings.
    Metadata(BTreeMap<String, String>),
}

/// Rewrite the JSON header with sorted keys (the writer's hash maps give a random order), so a
/// model always gives the same bytes: the header is read into a `BTreeMap`, whose serialisation
/// is sorted. The data section is unchanged.
fn canonical_header(bytes: Vec<u8>) -> Result<Vec<u8>, String> {
    let n = u64::from_le_bytes(bytes[..8].try_into().map_err(|_| "short buffer".to_string())?) as usize;
    let header: BTreeMap<String, HeaderEntry> = serde_json::from_slice(&bytes[8..8 + n]).map_err(|e| e.to_string())?;
    let mut json = serde_json::to_vec(&header).map_err(|e| e.to_string())?;
    json.resize(json.len().next_multiple_of(8), b' ');
    let mut out = Vec::with_capacity(8 + json.len() + bytes.len() - 8 - n);
    out.extend_from_slice(&(json.len() as u64).to_le_bytes());
    out.extend_from_slice(&json);
    out.extend_from_slice(&bytes[8 + n..]);
    Ok(out)
}
