//! CNN weight files: safetensors with the reference kit's PyTorch names (SPEC §6).
//!
//! A file written here loads in PyTorch with `load_state_dict(safetensors.torch.load_file(p))`
//! for the kit's `Centralized` module, and the kit's own files load here. The metadata records
//! the board size (`rows`, `cols`); a file without it (PyTorch's `save_file` writes none) gets
//! a square board inferred from `update.0.weight`'s width.

use std::collections::HashMap;
use std::path::Path;

use safetensors::tensor::{Dtype, TensorView};
use thiserror::Error;

use super::{CnnConfig, CnnModel, CnnTrainSettings, TENSOR_COUNT, TENSOR_NAMES};
use crate::weight_file::{self, WeightFileError, IN_MEMORY};

/// The `model` metadata value of a file written by ncasense.
pub const CNN_MODEL_KIND: &str = "ncasense-centralized-cnn";

/// Why a CNN weight file could not be read or written.
#[derive(Debug, Error)]
pub enum CnnFileError {
    /// The file could not be read or written, is larger than
    /// [`ncasense_fsio::limits::CNN_FILE`], or is not safetensors.
    #[error(transparent)]
    File(#[from] WeightFileError),
    /// A tensor the network needs is absent.
    #[error("{path}: tensor {name} is missing (a centralized CNN needs {})", TENSOR_NAMES.join(", "))]
    MissingTensor {
        /// The file.
        path: String,
        /// The tensor.
        name: &'static str,
    },
    /// The file holds tensors the network does not have.
    #[error("{path}: unexpected tensors {names:?} (a centralized CNN has only {})", TENSOR_NAMES.join(", "))]
    UnexpectedTensors {
        /// The file.
        path: String,
        /// Their names.
        names: Vec<String>,
    },
    /// A tensor has another element type than F32.
    #[error("{path}: tensor {name} has dtype {dtype}; accepted: F32")]
    Dtype {
        /// The file.
        path: String,
        /// The tensor.
        name: &'static str,
        /// Its dtype.
        dtype: String,
    },
    /// A tensor has the wrong shape.
    #[error("{path}: tensor {name} has shape {found:?}, expected {expected:?}")]
    Shape {
        /// The file.
        path: String,
        /// The tensor.
        name: &'static str,
        /// Shape implied by the rest of the file.
        expected: Vec<usize>,
        /// Shape found.
        found: Vec<usize>,
    },
    /// The board size cannot be known or is inconsistent with the tensors.
    #[error("{path}: {message}")]
    Board {
        /// The file.
        path: String,
        /// What is wrong.
        message: String,
    },
}

/// The metadata key of the training settings a file was trained with (JSON of
/// [`CnnTrainSettings`]), as the NCA's files record theirs.
pub const CNN_TRAINING_KEY: &str = "ncasense_training";

/// The model as safetensors bytes, with metadata `model`, `rows`, `cols`.
pub fn cnn_to_bytes(model: &CnnModel) -> Result<Vec<u8>, CnnFileError> {
    cnn_to_bytes_with_training(model, None)
}

/// [`cnn_to_bytes`] plus, when given, the training settings under [`CNN_TRAINING_KEY`].
pub fn cnn_to_bytes_with_training(
    model: &CnnModel,
    training: Option<&CnnTrainSettings>,
) -> Result<Vec<u8>, CnnFileError> {
    let shapes = model.config.tensor_shapes();
    let bytes: Vec<Vec<u8>> = model.tensors.iter().map(|t| t.iter().flat_map(|v| v.to_le_bytes()).collect()).collect();
    let mut views = Vec::with_capacity(TENSOR_COUNT);
    for i in 0..TENSOR_COUNT {
        let view = TensorView::new(Dtype::F32, shapes[i].clone(), &bytes[i])
            .map_err(|e| WeightFileError::format(IN_MEMORY, e))?;
        views.push((TENSOR_NAMES[i], view));
    }
    let mut metadata = HashMap::from([
        ("model".to_string(), CNN_MODEL_KIND.to_string()),
        ("rows".to_string(), model.config.rows.to_string()),
        ("cols".to_string(), model.config.cols.to_string()),
    ]);
    if let Some(t) = training {
        let json = serde_json::to_string(t).map_err(|e| WeightFileError::format(IN_MEMORY, e))?;
        metadata.insert(CNN_TRAINING_KEY.to_string(), json);
    }
    Ok(safetensors::serialize(views, Some(metadata)).map_err(|e| WeightFileError::format(IN_MEMORY, e))?)
}

/// Write the model to `path`.
pub fn save_cnn(model: &CnnModel, path: &Path) -> Result<(), CnnFileError> {
    Ok(weight_file::write(path, &cnn_to_bytes(model)?)?)
}

/// Write the model to `path` with the settings it was trained with in the metadata
/// ([`cnn_training_settings`] reads them back).
pub fn save_cnn_trained(model: &CnnModel, training: &CnnTrainSettings, path: &Path) -> Result<(), CnnFileError> {
    Ok(weight_file::write(path, &cnn_to_bytes_with_training(model, Some(training))?)?)
}

/// The training settings a file's metadata records, if any (files of PyTorch or of
/// [`save_cnn`] have none); `Err` when the bytes are not safetensors or the entry is not
/// [`CnnTrainSettings`] JSON.
pub fn cnn_training_settings(bytes: &[u8]) -> Result<Option<CnnTrainSettings>, CnnFileError> {
    match weight_file::metadata_entry(bytes, IN_MEMORY, CNN_TRAINING_KEY)? {
        None => Ok(None),
        Some(json) => serde_json::from_str(&json)
            .map(Some)
            .map_err(|e| WeightFileError::format(IN_MEMORY, format!("{CNN_TRAINING_KEY}: {e}")).into()),
    }
}

/// Read a model from `path` (see [`cnn_from_bytes`]).
pub fn load_cnn(path: &Path) -> Result<CnnModel, CnnFileError> {
    let bytes = weight_file::read(&ncasense_fsio::limits::CNN_FILE, path)?;
    cnn_from_bytes(&bytes, &path.display().to_string())
}

/// Parse a model from safetensors bytes; `source` names the file in errors. Every tensor's
/// dtype and shape is checked against the network the file implies.
pub fn cnn_from_bytes(bytes: &[u8], source: &str) -> Result<CnnModel, CnnFileError> {
    let path = source.to_string();
    let (st, meta) = weight_file::parse(bytes, &path)?;
    let mut unexpected: Vec<String> =
        st.names().into_iter().filter(|n| !TENSOR_NAMES.contains(n)).map(str::to_string).collect();
    if !unexpected.is_empty() {
        unexpected.sort();
        return Err(CnnFileError::UnexpectedTensors { path, names: unexpected });
    }
    let mut views = Vec::with_capacity(TENSOR_COUNT);
    for name in TENSOR_NAMES {
        let v = st.tensor(name).map_err(|_| CnnFileError::MissingTensor { path: path.clone(), name })?;
        if v.dtype() != Dtype::F32 {
            return Err(CnnFileError::Dtype { path, name, dtype: format!("{:?}", v.dtype()) });
        }
        views.push(v);
    }
    // The convolution width and hidden width from the first layers, the board from update.0.
    let shape_err = |i: usize, expected: Vec<usize>, found: &[usize]| CnnFileError::Shape {
        path: path.clone(),
        name: TENSOR_NAMES[i],
        expected,
        found: found.to_vec(),
    };
    let c0 = views[0].shape();
    if c0.len() != 4 || c0[1] != 1 || c0[2] != 3 || c0[3] != 3 || c0[0] == 0 {
        return Err(shape_err(0, vec![16, 1, 3, 3], c0));
    }
    let k = c0[0];
    let u0 = views[4].shape();
    if u0.len() != 2 || u0[0] == 0 || u0[1] == 0 || u0[1] % k != 0 {
        return Err(shape_err(4, vec![128, 16 * k], u0));
    }
    let hidden = u0[0];
    let cells = u0[1] / k;
    let read_dim = |key: &str| -> Result<Option<usize>, CnnFileError> {
        match meta.get(key) {
            None => Ok(None),
            Some(s) => s.trim().parse::<usize>().map(Some).map_err(|_| CnnFileError::Board {
                path: path.clone(),
                message: format!("metadata {key} = {s:?} is not a whole number"),
            }),
        }
    };
    let (rows, cols) = match (read_dim("rows")?, read_dim("cols")?) {
        (Some(r), Some(c)) => (r, c),
        (None, None) => {
            let side = (cells as f64).sqrt().round() as usize;
            if side * side != cells {
                return Err(CnnFileError::Board {
                    path,
                    message: format!(
                        "no rows/cols metadata and update.0.weight's {cells} cells per channel are not a square board"
                    ),
                });
            }
            (side, side)
        }
        _ => {
            return Err(CnnFileError::Board { path, message: "metadata has only one of rows and cols".into() });
        }
    };
    if rows * cols != cells {
        return Err(CnnFileError::Board {
            path,
            message: format!("metadata board {rows}x{cols} does not match update.0.weight's {cells} cells per channel"),
        });
    }
    let config = CnnConfig { rows, cols, conv_channels: k, hidden_units: hidden };
    let shapes = config.tensor_shapes();
    for i in 0..TENSOR_COUNT {
        if views[i].shape() != shapes[i].as_slice() {
            return Err(shape_err(i, shapes[i].clone(), views[i].shape()));
        }
    }
    let tensors: [Vec<f32>; TENSOR_COUNT] = std::array::from_fn(|i| {
        views[i].data().chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect()
    });
    Ok(CnnModel { config, tensors })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn kit_fixture(name: &str) -> std::path::PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../ncasense/tests/fixtures/kit").join(name)
    }

    #[test]
    fn round_trip_keeps_every_number() {
        let c = CnnConfig { rows: 3, cols: 5, conv_channels: 4, hidden_units: 7 };
        let m = CnnModel::new(c, &mut rand_chacha::ChaCha8Rng::seed_from_u64(9));
        let bytes = cnn_to_bytes(&m).unwrap();
        let back = cnn_from_bytes(&bytes, "mem").unwrap();
        assert_eq!(back, m);
        assert_eq!(cnn_training_settings(&bytes).unwrap(), None);
    }

    #[test]
    fn training_settings_travel_in_the_metadata() {
        let c = CnnConfig { rows: 2, cols: 3, conv_channels: 2, hidden_units: 3 };
        let m = CnnModel::new(c, &mut rand_chacha::ChaCha8Rng::seed_from_u64(4));
        let settings = CnnTrainSettings { steps: 123, seed: 7, ..CnnTrainSettings::default() };
        let bytes = cnn_to_bytes_with_training(&m, Some(&settings)).unwrap();
        assert_eq!(cnn_training_settings(&bytes).unwrap(), Some(settings));
        assert_eq!(cnn_from_bytes(&bytes, "mem").unwrap(), m, "the weights read as before");
        let dir = std::env::temp_dir().join(format!("ncasense-cnn-trained-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("t.safetensors");
        save_cnn_trained(&m, &settings, &path).unwrap();
        assert_eq!(cnn_training_settings(&std::fs::read(&path).unwrap()).unwrap(), Some(settings));
        assert!(cnn_training_settings(b"not safetensors").is_err());
        std::fs::remove_dir_all(&dir).ok();
    }

    /// `save_cnn` over an existing model replaces it in one rename: a reader of the old file
    /// reads it whole, and no temporary file is left beside it.
    #[test]
    fn saving_over_a_cnn_replaces_it_atomically() {
        let dir = std::env::temp_dir().join(format!("ncasense-cnn-atomic-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("cnn.safetensors");
        let c = CnnConfig { rows: 2, cols: 2, conv_channels: 2, hidden_units: 3 };
        let (a, b) = (
            CnnModel::new(c, &mut rand_chacha::ChaCha8Rng::seed_from_u64(1)),
            CnnModel::new(c, &mut rand_chacha::ChaCha8Rng::seed_from_u64(2)),
        );
        save_cnn(&a, &path).unwrap();
        let old = std::fs::read(&path).unwrap();
        let mut reader = std::fs::File::open(&path).unwrap();
        save_cnn(&b, &path).unwrap();
        let mut seen = Vec::new();
        std::io::Read::read_to_end(&mut reader, &mut seen).unwrap();
        assert_eq!(seen, old);
        assert_eq!(load_cnn(&path).unwrap(), b);
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 1, "no temporary file is left");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn kit_centralized_models_load_and_predict_on_the_board() {
        for name in ["Calibrated_Centralized.safetensors", "Uncalibrated_Centralized.safetensors"] {
            let m = load_cnn(&kit_fixture(name)).unwrap();
            assert_eq!(m.config, CnnConfig::paper());
            // The kit's model was trained on readings in grams: a load on the top-left coil
            // puts the estimate somewhere on the board (within its 150 mm extent).
            let mut r = [0.0f32; 16];
            r[0] = 100.0;
            let y = m.predict(&r);
            assert!(y.iter().all(|v| v.is_finite() && v.abs() < 150.0), "{name}: {y:?}");
        }
    }

    /// The kit's models give what an independent NumPy forward pass gives
    /// (`../ncasense/tests/fixtures/kit/cnn_reference.py`, output committed as `cnn_reference.json`).
    #[test]
    fn kit_models_match_the_numpy_reference() {
        let text = std::fs::read_to_string(kit_fixture("cnn_reference.json")).unwrap();
        let reference: serde_json::Value = serde_json::from_str(&text).unwrap();
        let mut compared = 0;
        for (name, cases) in reference.as_object().unwrap() {
            let m = load_cnn(&kit_fixture(&format!("{name}.safetensors"))).unwrap();
            for case in cases.as_array().unwrap() {
                let reading: Vec<f32> =
                    case["reading"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap() as f32).collect();
                let want: Vec<f64> = case["output"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
                let got = m.predict(&reading);
                for k in 0..2 {
                    let tol = 1e-3 + 1e-4 * want[k].abs();
                    assert!((got[k] as f64 - want[k]).abs() <= tol, "{name} {reading:?}: {got:?} vs {want:?}");
                }
                compared += 1;
            }
        }
        assert_eq!(compared, 10);
    }

    #[test]
    fn wrong_files_are_named() {
        let c = CnnConfig::paper();
        let m = CnnModel::new(c, &mut rand_chacha::ChaCha8Rng::seed_from_u64(9));
        let bytes = cnn_to_bytes(&m).unwrap();
        let err = cnn_from_bytes(&bytes[..bytes.len() - 10], "cut.safetensors").unwrap_err();
        assert!(err.to_string().starts_with("cut.safetensors: not a safetensors file"), "{err}");

        // A file whose second convolution is too narrow.
        let mut bad = m.clone();
        bad.tensors[2].truncate(16 * 8 * 9);
        let shapes = c.tensor_shapes();
        let raw: Vec<Vec<u8>> = bad.tensors.iter().map(|t| t.iter().flat_map(|v| v.to_le_bytes()).collect()).collect();
        let views: Vec<_> = (0..TENSOR_COUNT)
            .map(|i| {
                let shape = if i == 2 { vec![16, 8, 3, 3] } else { shapes[i].clone() };
                (TENSOR_NAMES[i], TensorView::new(Dtype::F32, shape, &raw[i]).unwrap())
            })
            .collect();
        let bytes = safetensors::serialize(views, None).unwrap();
        let err = cnn_from_bytes(&bytes, "narrow.safetensors").unwrap_err();
        assert_eq!(
            err.to_string(),
            "narrow.safetensors: tensor conv.2.weight has shape [16, 8, 3, 3], expected [16, 16, 3, 3]"
        );
        assert!(load_cnn(Path::new("/nonexistent/x.safetensors")).unwrap_err().to_string().contains("/nonexistent"));
        let e = load_cnn(Path::new("/dev/zero")).unwrap_err();
        assert!(
            matches!(e, CnnFileError::File(WeightFileError::TooLarge(_))) && e.to_string().contains("256 MiB"),
            "{e}"
        );
    }
}
