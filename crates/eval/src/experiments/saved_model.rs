//! Any kind of saved model, told apart by its file: an NCA (safetensors with the NCA's
//! metadata, `ncasense_model::io`), the centralized CNN (safetensors whose `model` metadata
//! is [`CNN_MODEL_KIND`], or the kit's CNN tensor names) or the size-independent FCN
//! baseline (`model` metadata [`FCN_MODEL_KIND`]), and the accuracy protocol of
//! [`super::evaluate`] for either, with the fault protocols on request.
//!
//! `ncasense eval --model M --data DS` and the "saved models" table of a `reproduce --data`
//! report both call [`evaluate_saved`], so the two print the same figures for the same files.

use std::path::Path;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use thiserror::Error;

use super::evaluate::{
    evaluate, names_at, per_object_means, scored_samples, EvaluateError, EvaluateOptions, Evaluation,
};
use super::faults::FaultKind;
use super::fcn::FcnPredictor;
use super::predictor::{ConstantGuess, Predictor};
use super::protocols::{accuracy, all_fault_counts, fault_curve, Curve, SampleSet};
use super::reproduce::reading_scale;
use super::uncertainty::evaluate_uncertainty;
pub use super::uncertainty::UncertaintyEvaluation;
use super::EngineNca;
use ncasense_baseline::fcn::io::{fcn_from_bytes, is_fcn_file, FCN_MODEL_KIND};
use ncasense_baseline::io::{load_cnn, CNN_MODEL_KIND};
use ncasense_baseline::{CnnModel, FcnModel};
use ncasense_model::NcaModel;

/// A saved model of either architecture.
#[derive(Clone, Debug)]
pub enum SavedModel {
    /// The decentralized NCA.
    Nca(NcaModel),
    /// The centralized CNN baseline.
    Cnn(CnnModel),
    /// The size-independent fully convolutional baseline (a departure from the paper).
    Fcn(FcnModel),
}

/// Why a model file could not be read as either kind.
#[derive(Debug, Error)]
pub enum SavedModelError {
    /// The file could not be read, or is larger than [`ncasense_fsio::limits::MODEL_FILE`]
    /// (nothing past the limit was read); the error names the file.
    #[error(transparent)]
    Read(ncasense_fsio::ReadError),
    /// The file says it is a CNN but does not load as one.
    #[error("{path}: a CNN file (metadata model = {CNN_MODEL_KIND:?}) that does not load: {source}")]
    Cnn {
        /// The file.
        path: String,
        /// What the CNN reader said.
        source: ncasense_baseline::CnnFileError,
    },
    /// The file says it is an FCN but does not load as one.
    #[error("{path}: an FCN file (metadata model = {FCN_MODEL_KIND:?}) that does not load: {source}")]
    Fcn {
        /// The file.
        path: String,
        /// What the FCN reader said.
        source: ncasense_baseline::FcnFileError,
    },
    /// Neither reader accepted the file.
    #[error(
        "{path} is neither an NCA model nor a CNN model: no metadata model = {CNN_MODEL_KIND:?} and no CNN tensor \
         names, and as an NCA file: {nca}"
    )]
    Neither {
        /// The file.
        path: String,
        /// What the NCA reader said.
        nca: String,
    },
}

/// The tensor names of a CNN file (the kit's `Centralized` module) that an NCA file lacks.
const CNN_ONLY_TENSOR: &str = "conv.0.weight";

impl SavedModel {
    /// Load `path`, telling the kind from the file: the `model` metadata (written by
    /// [`ncasense_baseline::io::save_cnn`]) or, for a kit file without metadata, the CNN's
    /// tensor names; anything else is read as an NCA.
    pub fn load(path: &Path) -> Result<SavedModel, SavedModelError> {
        let p = path.display().to_string();
        // Bounded as every model reader is: nothing past the limit is read.
        let bytes = ncasense_fsio::limits::MODEL_FILE.read(path).map_err(SavedModelError::Read)?;
        if is_fcn_file(&bytes) {
            let fcn = fcn_from_bytes(&bytes, &p);
            return fcn.map(SavedModel::Fcn).map_err(|source| SavedModelError::Fcn { path: p, source });
        }
        let is_cnn = match safetensors::SafeTensors::read_metadata(&bytes) {
            Ok((_, header)) => {
                let meta = header.metadata().clone().unwrap_or_default();
                meta.get("model").is_some_and(|m| m == CNN_MODEL_KIND)
                    || safetensors::SafeTensors::deserialize(&bytes)
                        .is_ok_and(|st| st.names().contains(&CNN_ONLY_TENSOR))
            }
            Err(_) => false,
        };
        if is_cnn {
            return load_cnn(path).map(SavedModel::Cnn).map_err(|source| SavedModelError::Cnn { path: p, source });
        }
        NcaModel::load(path).map(SavedModel::Nca).map_err(|e| SavedModelError::Neither { path: p, nca: e.to_string() })
    }

    /// "NCA", "CNN" or "FCN".
    pub fn architecture(&self) -> &'static str {
        match self {
            SavedModel::Nca(_) => "NCA",
            SavedModel::Cnn(_) => "CNN",
            SavedModel::Fcn(_) => "FCN",
        }
    }
}

/// A saved model's figures on one sample set: the accuracy protocol and, when asked, the
/// fault curves.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SavedEvaluation {
    /// "NCA" or "CNN".
    pub architecture: String,
    /// The accuracy protocol's figures (flattened: `eval --json` keeps the fields of an
    /// [`Evaluation`] at the top level, beside `architecture` and `faults`).
    #[serde(flatten)]
    pub accuracy: Evaluation,
    /// Fault curves (empty unless asked): zeroed, stuck, drift, dead agent.
    pub faults: Vec<Curve>,
    /// An NCA's stated 90 % radius against the truth ([`super::uncertainty`]; absent for the
    /// centralized models, which have no agents to disagree).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub uncertainty: Option<UncertaintyEvaluation>,
}

/// How [`evaluate_saved`] runs the fault protocols.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FaultOptions {
    /// Trials per fault count (the paper: 100).
    pub trials: usize,
}

/// Score `model` on `set` with the accuracy protocol (and the fault protocols when `faults`
/// is given); `pitch_mm` is the board's pitch (the CNN has none of its own; an NCA uses its
/// own). `objects`, one name per sample, gives the per-object means.
pub fn evaluate_saved(
    model: &SavedModel,
    set: &SampleSet,
    objects: Option<&[&str]>,
    pitch_mm: f32,
    options: &EvaluateOptions,
    faults: Option<FaultOptions>,
) -> Result<SavedEvaluation, EvaluateError> {
    let (accuracy_figures, predictor): (Evaluation, Box<dyn Predictor + '_>) = match model {
        SavedModel::Nca(m) => (evaluate(m, set, objects, options)?, Box::new(EngineNca::new(m, set.rows, set.cols)?)),
        SavedModel::Cnn(m) => (evaluate_cnn(m, set, objects, pitch_mm, options)?, Box::new(m.clone())),
        SavedModel::Fcn(m) => {
            let p = FcnPredictor::new(m, set.rows, set.cols);
            (evaluate_cnn(&p, set, objects, pitch_mm, options)?, Box::new(p))
        }
    };
    let curves = match faults {
        Some(f) => fault_curves(predictor.as_ref(), set, f.trials.max(1), options.seed)?,
        None => Vec::new(),
    };
    let uncertainty = match model {
        SavedModel::Nca(m) => {
            let (_, indices) = scored_samples(set, objects, options)?;
            Some(evaluate_uncertainty(m, set, &indices, options.seed ^ 0xca1b, faults.is_some())?)
        }
        _ => None,
    };
    let architecture = model.architecture().into();
    Ok(SavedEvaluation { architecture, accuracy: accuracy_figures, faults: curves, uncertainty })
}

/// The accuracy protocol of [`evaluate`] for a centralized model (the CNN, the FCN): the
/// same first samples, the same board-centre guess; it takes no steps (`steps` is 0).
fn evaluate_cnn(
    model: &dyn Predictor,
    set: &SampleSet,
    objects: Option<&[&str]>,
    pitch_mm: f32,
    options: &EvaluateOptions,
) -> Result<Evaluation, EvaluateError> {
    let (n, indices) = scored_samples(set, objects, options)?;
    let mut rng = ChaCha8Rng::seed_from_u64(options.seed ^ 0x5eed);
    let a = accuracy(model, set, &indices, pitch_mm, &mut rng)?;
    let centre = accuracy(&ConstantGuess::board_centre(set.rows, set.cols), set, &indices, pitch_mm, &mut rng)?;
    Ok(Evaluation {
        samples: n,
        steps: 0,
        unit: "mm".into(),
        error: a.summary,
        mean_fraction_of_pitch: a.mean_fraction_of_pitch,
        board_centre: centre.summary,
        per_object: per_object_means(names_at(objects, &indices).as_deref(), &a.errors),
        objects: None,
    })
}

/// Every fault kind at every count of faulty coils, `trials` each; the stuck value and drift
/// offset are the reproduction's (1 and 0.25 times the set's reading scale).
fn fault_curves(
    predictor: &dyn Predictor,
    set: &SampleSet,
    trials: usize,
    seed: u64,
) -> Result<Vec<Curve>, EvaluateError> {
    let scale = reading_scale(set);
    let ks = all_fault_counts(set.cells());
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xfa17);
    let kinds = [
        FaultKind::Zeroed,
        FaultKind::Stuck { value: scale as f32 },
        FaultKind::Drift { offset: (0.25 * scale) as f32 },
        FaultKind::DeadAgent,
    ];
    let mut out = Vec::new();
    for kind in kinds {
        out.push(fault_curve(predictor, set, kind, &ks, trials, &mut rng)?);
    }
    Ok(out)
}

impl SavedEvaluation {
    /// The figures as text: the accuracy lines, then each fault curve's mean per count.
    pub fn to_text(&self) -> String {
        let mut s = format!("{} model: {}", self.architecture, self.accuracy.to_text());
        for c in &self.faults {
            s.push_str(&format!("  faults, {} ({}), {} trials per count:\n   ", c.kind, c.detail, c.trials));
            for p in &c.points {
                s.push_str(&format!(" k={}: {:.2}", p.level, p.summary.mean));
            }
            s.push('\n');
        }
        if let Some(u) = &self.uncertainty {
            s.push_str(&u.to_text(&self.accuracy.unit));
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ncasense_baseline::io::save_cnn;
    use ncasense_baseline::CnnConfig;
    use ncasense_model::NcaConfig;
    use ncasense_train::TrainingData;

    fn set(n: usize) -> SampleSet {
        let readings: Vec<f32> = (0..n * 16).map(|i| ((i * 7) % 11) as f32 * 3.0).collect();
        let targets: Vec<[f32; 2]> = (0..n).map(|i| [i as f32 * 4.0 - 10.0, 12.0 - i as f32 * 3.0]).collect();
        TrainingData::new(4, 4, readings, targets).unwrap()
    }

    #[test]
    fn either_kind_loads_by_its_metadata_and_scores() {
        let dir = std::env::temp_dir().join(format!("ncasense-saved-model-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let cnn = CnnModel::new(CnnConfig::paper(), &mut rng);
        let nca = NcaModel::random(NcaConfig::paper_absolute(), 0.05, &mut rng);
        save_cnn(&cnn, &dir.join("c.safetensors")).unwrap();
        nca.save(dir.join("n.safetensors")).unwrap();
        let c = SavedModel::load(&dir.join("c.safetensors")).unwrap();
        let n = SavedModel::load(&dir.join("n.safetensors")).unwrap();
        assert_eq!((c.architecture(), n.architecture()), ("CNN", "NCA"));
        let data = set(6);
        let names = ["A", "A", "B", "B", "B", "T"];
        let opts = EvaluateOptions { max_samples: 100, seed: 3 };
        let ec = evaluate_saved(&c, &data, Some(&names), 37.5, &opts, Some(FaultOptions { trials: 3 })).unwrap();
        assert_eq!((ec.accuracy.samples, ec.accuracy.steps, ec.faults.len()), (6, 0, 4));
        assert!(ec.faults.iter().all(|f| f.points.len() == 17));
        // The CNN's figures are its own predictions' distances.
        let est = cnn.predict_batch(&data.readings);
        let mean =
            est.iter().zip(&data.targets).map(|(e, t)| ((e[0] - t[0]) as f64).hypot((e[1] - t[1]) as f64)).sum::<f64>()
                / 6.0;
        assert!((ec.accuracy.error.mean - mean).abs() < 1e-4, "{} vs {mean}", ec.accuracy.error.mean);
        assert_eq!(ec.accuracy.per_object.len(), 3);
        // The NCA's are evaluate's.
        let en = evaluate_saved(&n, &data, Some(&names), 37.5, &opts, None).unwrap();
        assert_eq!(en.accuracy, evaluate(&nca, &data, Some(&names), &opts).unwrap());
        assert!(en.faults.is_empty() && en.to_text().starts_with("NCA model"));
        // As JSON the accuracy figures sit at the top level, and read back.
        let json = serde_json::to_value(&ec).unwrap();
        assert!(json["error"]["mean"].is_f64() && json["architecture"] == "CNN", "{json}");
        assert_eq!(serde_json::from_value::<SavedEvaluation>(json).unwrap(), ec);
        // A file that is neither.
        std::fs::write(dir.join("junk.safetensors"), b"not a model").unwrap();
        let e = SavedModel::load(&dir.join("junk.safetensors")).unwrap_err();
        assert!(matches!(e, SavedModelError::Neither { .. }) && e.to_string().contains("neither"), "{e}");
        let e = SavedModel::load(&dir.join("absent.safetensors")).unwrap_err();
        assert!(matches!(e, SavedModelError::Read(ncasense_fsio::ReadError::Io { .. })), "{e}");
        // A file past the model-file limit is refused without reading it whole (sparse here).
        let huge = std::fs::File::create(dir.join("huge.safetensors")).unwrap();
        huge.set_len(ncasense_fsio::limits::MODEL_FILE.max_bytes + 1).unwrap();
        let e = SavedModel::load(&dir.join("huge.safetensors")).unwrap_err();
        assert!(matches!(e, SavedModelError::Read(_)) && e.to_string().contains("model file"), "{e}");
        std::fs::remove_file(dir.join("huge.safetensors")).ok();
        std::fs::remove_dir_all(&dir).ok();
    }
}
