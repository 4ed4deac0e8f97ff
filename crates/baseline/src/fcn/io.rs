//! FCN weight files: safetensors with PyTorch `Conv2d` names (`conv.{l}.weight`,
//! `conv.{l}.bias`, `head.weight`, `head.bias`) and metadata that says what the file is:
//! `model` = [`FCN_MODEL_KIND`] (neither the NCA's metadata nor the CNN's
//! `ncasense-centralized-cnn`), `channels`, `conv_layers`, `pitch`, `input_scale`, and the
//! training settings as JSON under `ncasense_training` when known. The pitch and input scale
//! cannot be read from the tensors, so a file without them is refused.

use std::collections::HashMap;
use std::path::Path;

use safetensors::tensor::{Dtype, SafeTensors, TensorView};
use thiserror::Error;

use super::train::FcnTrainSettings;
use super::{FcnConfig, FcnModel};
use crate::weight_file::{self, WeightFileError, IN_MEMORY};

/// The `model` metadata value of an FCN file.
pub const FCN_MODEL_KIND: &str = "ncasense-fcn";

/// The metadata key of the training settings (JSON of [`FcnTrainSettings`]).
pub const FCN_TRAINING_KEY: &str = "ncasense_training";

/// Why an FCN file could not be read or written.
#[derive(Debug, Error)]
pub enum FcnFileError {
    /// The file could not be read or written, is larger than
    /// [`ncasense_fsio::limits::MODEL_FILE`], or is not safetensors.
    #[error(transparent)]
    File(#[from] WeightFileError),
    /// A metadata entry is missing or wrong.
    #[error("{path}: metadata {key}: {message}")]
    Metadata {
        /// The file.
        path: String,
        /// The key.
        key: &'static str,
        /// What is wrong.
        message: String,
    },
    /// A tensor is missing, has another dtype than F32, or the wrong shape.
    #[error("{path}: tensor {name}: {message}")]
    Tensor {
        /// The file.
        path: String,
        /// The tensor.
        name: String,
        /// What is wrong.
        message: String,
    },
    /// The file holds tensors an FCN of its metadata does not have.
    #[error("{path}: unexpected tensors {names:?} (an FCN of {layers} layers has conv.0..conv.{last} and head)", last = layers.saturating_sub(1))]
    UnexpectedTensors {
        /// The file.
        path: String,
        /// Their names.
        names: Vec<String>,
        /// Layers the metadata says.
        layers: usize,
    },
}

/// The model as safetensors bytes with its metadata, and the training settings when given.
pub fn fcn_to_bytes(model: &FcnModel, training: Option<&FcnTrainSettings>) -> Result<Vec<u8>, FcnFileError> {
    let c = &model.config;
    let format = |e: String| WeightFileError::format(IN_MEMORY, e);
    let bytes: Vec<Vec<u8>> = model.tensors.iter().map(|t| t.iter().flat_map(|v| v.to_le_bytes()).collect()).collect();
    let names: Vec<String> = (0..c.tensor_count()).map(|i| c.tensor_name(i)).collect();
    let mut views = Vec::with_capacity(names.len());
    for (i, shape) in c.tensor_shapes().into_iter().enumerate() {
        let view = TensorView::new(Dtype::F32, shape, &bytes[i]).map_err(|e| format(e.to_string()))?;
        views.push((names[i].as_str(), view));
    }
    let mut metadata = HashMap::from([
        ("model".to_string(), FCN_MODEL_KIND.to_string()),
        ("channels".to_string(), c.channels.to_string()),
        ("conv_layers".to_string(), c.conv_layers.to_string()),
        ("pitch".to_string(), c.pitch.to_string()),
        ("input_scale".to_string(), c.input_scale.to_string()),
    ]);
    if let Some(t) = training {
        metadata.insert(FCN_TRAINING_KEY.to_string(), serde_json::to_string(t).map_err(|e| format(e.to_string()))?);
    }
    Ok(safetensors::serialize(views, Some(metadata)).map_err(|e| format(e.to_string()))?)
}

/// Write the model (and, when given, its training settings) to `path`, atomically: a reader
/// of the old file reads it whole.
pub fn save_fcn(model: &FcnModel, training: Option<&FcnTrainSettings>, path: &Path) -> Result<(), FcnFileError> {
    Ok(weight_file::write(path, &fcn_to_bytes(model, training)?)?)
}

/// Read a model from `path` (see [`fcn_from_bytes`]).
pub fn load_fcn(path: &Path) -> Result<FcnModel, FcnFileError> {
    let bytes = weight_file::read(&ncasense_fsio::limits::MODEL_FILE, path)?;
    fcn_from_bytes(&bytes, &path.display().to_string())
}

/// Whether safetensors bytes say they are an FCN (`model` metadata = [`FCN_MODEL_KIND`]).
pub fn is_fcn_file(bytes: &[u8]) -> bool {
    SafeTensors::read_metadata(bytes)
        .ok()
        .and_then(|(_, h)| h.metadata().as_ref().and_then(|m| m.get("model").cloned()))
        .is_some_and(|m| m == FCN_MODEL_KIND)
}

/// The training settings a file records, if any.
pub fn fcn_training_settings(bytes: &[u8], source: &str) -> Result<Option<FcnTrainSettings>, FcnFileError> {
    match weight_file::metadata_entry(bytes, source, FCN_TRAINING_KEY)? {
        None => Ok(None),
        Some(json) => serde_json::from_str(&json).map(Some).map_err(|e| FcnFileError::Metadata {
            path: source.into(),
            key: FCN_TRAINING_KEY,
            message: e.to_string(),
        }),
    }
}

/// Parse a model from safetensors bytes; `source` names the file in errors. The metadata
/// must say `model = ncasense-fcn` and give the configuration; every tensor's dtype and shape
/// is checked against it.
pub fn fcn_from_bytes(bytes: &[u8], source: &str) -> Result<FcnModel, FcnFileError> {
    let path = source.to_string();
    let (st, meta) = weight_file::parse(bytes, &path)?;
    let get = |key: &'static str| {
        meta.get(key).map(|s| s.trim().to_string()).ok_or_else(|| FcnFileError::Metadata {
            path: path.clone(),
            key,
            message: "missing (an FCN file records its configuration)".into(),
        })
    };
    let kind = get("model")?;
    if kind != FCN_MODEL_KIND {
        return Err(FcnFileError::Metadata {
            path,
            key: "model",
            message: format!("{kind:?}, expected {FCN_MODEL_KIND:?}"),
        });
    }
    let bad = |key: &'static str, v: &str, what: &str| FcnFileError::Metadata {
        path: path.clone(),
        key,
        message: format!("{v:?} is not {what}"),
    };
    let whole = |key: &'static str| -> Result<usize, FcnFileError> {
        let v = get(key)?;
        v.parse().map_err(|_| bad(key, &v, "a whole number"))
    };
    let real = |key: &'static str| -> Result<f32, FcnFileError> {
        let v = get(key)?;
        v.parse().map_err(|_| bad(key, &v, "a number"))
    };
    let config = FcnConfig {
        channels: whole("channels")?,
        conv_layers: whole("conv_layers")?,
        pitch: real("pitch")?,
        input_scale: real("input_scale")?,
    };
    config.check().map_err(|e| FcnFileError::Metadata {
        path: path.clone(),
        key: "configuration",
        message: e.to_string(),
    })?;
    let names: Vec<String> = (0..config.tensor_count()).map(|i| config.tensor_name(i)).collect();
    let mut unexpected: Vec<String> =
        st.names().into_iter().filter(|n| !names.iter().any(|m| m == *n)).map(str::to_string).collect();
    if !unexpected.is_empty() {
        unexpected.sort();
        return Err(FcnFileError::UnexpectedTensors { path, names: unexpected, layers: config.conv_layers });
    }
    let mut tensors = Vec::with_capacity(names.len());
    for (name, shape) in names.iter().zip(config.tensor_shapes()) {
        let err = |message: String| FcnFileError::Tensor { path: path.clone(), name: name.clone(), message };
        let v = st.tensor(name).map_err(|_| err("missing".into()))?;
        if v.dtype() != Dtype::F32 {
            return Err(err(format!("dtype {:?}; accepted: F32", v.dtype())));
        }
        if v.shape() != shape.as_slice() {
            return Err(err(format!("shape {:?}, expected {shape:?}", v.shape())));
        }
        tensors.push(v.data().chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect());
    }
    Ok(FcnModel { config, tensors })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn model() -> FcnModel {
        let c = FcnConfig { channels: 4, conv_layers: 2, pitch: 37.5, input_scale: 12.25 };
        FcnModel::new(c, &mut rand_chacha::ChaCha8Rng::seed_from_u64(9))
    }

    #[test]
    fn round_trip_keeps_every_number_and_the_settings() {
        let m = model();
        let s = FcnTrainSettings { steps: 77, seed: 3, ..Default::default() };
        let bytes = fcn_to_bytes(&m, Some(&s)).unwrap();
        assert!(is_fcn_file(&bytes));
        assert_eq!(fcn_from_bytes(&bytes, "mem").unwrap(), m);
        assert_eq!(fcn_training_settings(&bytes, "mem").unwrap(), Some(s));
        let dir = std::env::temp_dir().join(format!("ncasense-fcn-io-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("f.safetensors");
        save_fcn(&m, None, &path).unwrap();
        assert_eq!(load_fcn(&path).unwrap(), m);
        assert_eq!(fcn_training_settings(&std::fs::read(&path).unwrap(), "f").unwrap(), None);
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn other_files_are_refused_by_name() {
        let m = model();
        // A CNN file is not an FCN.
        let cnn = crate::CnnModel::new(crate::CnnConfig::paper(), &mut rand_chacha::ChaCha8Rng::seed_from_u64(1));
        let bytes = crate::io::cnn_to_bytes(&cnn).unwrap();
        assert!(!is_fcn_file(&bytes));
        let e = fcn_from_bytes(&bytes, "cnn.safetensors").unwrap_err();
        assert!(e.to_string().starts_with("cnn.safetensors: metadata model: \"ncasense-centralized-cnn\""), "{e}");
        // A wrong shape names the tensor: the metadata say 5 channels, the tensors have 4.
        let bytes = fcn_to_bytes(&m, None).unwrap();
        let (start, len) = (8, u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize);
        let header = String::from_utf8(bytes[start..start + len].to_vec()).unwrap();
        let edited = header.replace("\"channels\":\"4\"", "\"channels\":\"5\"");
        assert_ne!(edited, header);
        let mut bytes = bytes.clone();
        bytes[start..start + len].copy_from_slice(edited.as_bytes());
        let e = fcn_from_bytes(&bytes, "f").unwrap_err();
        assert!(e.to_string().contains("tensor conv.0.weight: shape [4, 1, 3, 3], expected [5, 1, 3, 3]"), "{e}");
        let e = fcn_from_bytes(b"junk", "j").unwrap_err();
        assert!(matches!(e, FcnFileError::File(WeightFileError::Format { .. })), "{e}");
        assert!(load_fcn(Path::new("/nonexistent/f.safetensors")).unwrap_err().to_string().contains("/nonexistent"));
    }
}
