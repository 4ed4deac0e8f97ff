//! Calibrating an existing model file: `ncasense eval --calibrate-on DATA --calibrated-out
//! FILE` (the flags are [`CalibrateArgs`]). The model is calibrated on the data set (its
//! training split, [`super::calibrate`]) and written with its calibration to a new file, keeping
//! the original file's other metadata (training provenance); the original is not changed.

use std::path::{Path, PathBuf};

use ncasense_data::ReadingKind;
use ncasense_model::io::{self, ModelFileError};
use ncasense_model::NcaModel;

use super::{calibrate, CalibrationError, CalibrationOptions};
use crate::{DataError, TrainingData};

/// Why a model file could not be calibrated.
#[derive(Debug, thiserror::Error)]
pub enum CalibrateFileError {
    /// The model file could not be read.
    #[error("reading the model to calibrate: {0}")]
    Load(ModelFileError),
    /// The calibration data could not be read.
    #[error("--calibrate-on {path}: {reason}")]
    Data {
        /// The data set given.
        path: PathBuf,
        /// What went wrong.
        reason: String,
    },
    /// `--calibrate-on` without `--calibrated-out`.
    #[error(
        "--calibrate-on needs --calibrated-out FILE: the calibrated model is written there (the original is kept)"
    )]
    NoOut,
    /// The calibration failed.
    #[error(transparent)]
    Calibration(#[from] CalibrationError),
    /// The calibrated model could not be written.
    #[error("writing the calibrated model: {0}")]
    Save(ModelFileError),
}

/// The flags that calibrate a model file before it is used.
#[derive(Clone, Debug, Default, PartialEq)]
#[cfg_attr(feature = "clap", derive(clap::Args))]
pub struct CalibrateArgs {
    /// Calibrate the NCA's stated 90 % radius on this data set (a data-set folder or training
    /// JSON from the training split; best placements the model did not train on, else the
    /// radius comes out too small for new placements) first, and use the calibrated model.
    #[cfg_attr(feature = "clap", arg(long))]
    pub calibrate_on: Option<PathBuf>,
    /// Where `--calibrate-on` writes the calibrated model (safetensors; the original is kept).
    #[cfg_attr(feature = "clap", arg(long))]
    pub calibrated_out: Option<PathBuf>,
}

impl CalibrateArgs {
    /// With `--calibrate-on`: calibrate `model` on that data's `kind` readings (below
    /// `threshold` set to 0) with fire masks from `seed`, write the result to
    /// `--calibrated-out` and return it; without: `None`.
    pub fn apply(
        &self,
        model: &Path,
        kind: ReadingKind,
        threshold: Option<f32>,
        seed: u64,
    ) -> Result<Option<NcaModel>, CalibrateFileError> {
        let Some(data_path) = &self.calibrate_on else { return Ok(None) };
        let out = self.calibrated_out.as_deref().ok_or(CalibrateFileError::NoOut)?;
        let bad = |reason: String| CalibrateFileError::Data { path: data_path.clone(), reason };
        let arrays =
            ncasense_data::load::load_training_arrays(data_path, kind, threshold).map_err(|e| bad(e.to_string()))?;
        let data = TrainingData::new(arrays.rows, arrays.cols, arrays.readings, arrays.targets)
            .map_err(|e: DataError| bad(e.to_string()))?;
        let options = CalibrationOptions { seed, ..Default::default() };
        calibrate_file(model, &data, out, &options).map(Some)
    }
}

/// Calibrate the model file `model` on `data` (its training split, [`calibrate`]) and write it
/// with its calibration to `out`, keeping the file's other metadata (training provenance).
pub fn calibrate_file(
    model: &Path,
    data: &TrainingData,
    out: &Path,
    options: &CalibrationOptions,
) -> Result<NcaModel, CalibrateFileError> {
    let loaded = io::load(model, &Default::default()).map_err(CalibrateFileError::Load)?;
    let mut m = loaded.model;
    m.config.uncertainty = Some(calibrate(&m, data, options)?);
    // The format's own keys come back from the configuration; the others are kept as they were.
    let own = io::to_bytes(&m, &Default::default()).map_err(CalibrateFileError::Save)?;
    let own = io::from_bytes(&own, out, &Default::default()).map_err(CalibrateFileError::Save)?.info.metadata;
    let extra = loaded.info.metadata.into_iter().filter(|(k, _)| !own.contains_key(k)).collect();
    io::save_with_metadata(&m, out, &extra).map_err(CalibrateFileError::Save)?;
    Ok(m)
}

#[cfg(test)]
mod tests {
    use super::*;
    use ncasense_model::NcaConfig;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn set(n: usize) -> TrainingData {
        let readings: Vec<f32> = (0..n * 16).map(|i| ((i * 13) % 9) as f32 * 10.0).collect();
        let targets: Vec<[f32; 2]> = (0..n).map(|i| [i as f32 * 5.0 - 20.0, 30.0 - i as f32 * 4.0]).collect();
        TrainingData::new(4, 4, readings, targets).unwrap()
    }

    #[test]
    fn a_model_file_is_calibrated_and_keeps_its_other_metadata() {
        let dir = std::env::temp_dir().join(format!("ncasense-calibrate-file-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let model = NcaModel::random(NcaConfig::paper_absolute(), 0.05, &mut ChaCha8Rng::seed_from_u64(4));
        let extra = [("ncasense_protocol".to_string(), "paper".to_string())].into();
        io::save_with_metadata(&model, dir.join("m.safetensors"), &extra).unwrap();
        let options = CalibrationOptions { max_samples: 30, seed: 2, coverage: 0.9 };
        let m = calibrate_file(&dir.join("m.safetensors"), &set(30), &dir.join("c.safetensors"), &options).unwrap();
        let back = io::load(dir.join("c.safetensors"), &Default::default()).unwrap();
        assert_eq!(back.model, m);
        assert!(back.model.config.uncertainty.is_some());
        assert_eq!(back.info.metadata["ncasense_protocol"], "paper");
        assert_eq!(io::load(dir.join("m.safetensors"), &Default::default()).unwrap().model.config.uncertainty, None);
        let e = calibrate_file(&dir.join("none.safetensors"), &set(3), &dir.join("x.safetensors"), &options);
        assert!(matches!(e, Err(CalibrateFileError::Load(_))));
        // The flags: nothing without --calibrate-on; --calibrated-out is required with it.
        let m_path = dir.join("m.safetensors");
        let none = CalibrateArgs::default().apply(&m_path, ReadingKind::Calibrated, None, 0).unwrap();
        assert!(none.is_none());
        let args = CalibrateArgs { calibrate_on: Some(dir.join("no-data")), calibrated_out: None };
        let e = args.apply(&m_path, ReadingKind::Calibrated, None, 0).unwrap_err();
        assert!(matches!(e, CalibrateFileError::NoOut), "{e}");
        let args = CalibrateArgs { calibrated_out: Some(dir.join("y.safetensors")), ..args };
        let e = args.apply(&m_path, ReadingKind::Calibrated, None, 0).unwrap_err();
        assert!(e.to_string().starts_with("--calibrate-on"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
