//! The whole evaluation of the paper in one call: generate the twin's data set (or take the
//! user's, [`DataSource`]), split it by placement, train the four models (NCA and CNN, calibrated and uncalibrated) and the
//! scalability NCA, run every protocol on the test split, and collect every number.
//!
//! [`reproduce`] reports its progress through [`Progress`] (the CLI draws a bar per stage) and
//! returns the [`ReproduceResults`] plus the animation of one test sample; the report module
//! writes them out. Every stage derives its seed from the master seed, so a run is repeatable.

use super::evaluate::EvaluateOptions;
use super::protocols::ExperimentError;
use super::results::{ModelId, ReproduceResults, ReproduceSettings, SampleAnimation, SavedModelFigures};
use super::saved_model::{evaluate_saved, SavedModel};
use super::scalability::ScaleSettings;
use ncasense_baseline::CnnModel;
use ncasense_model::NcaModel;

mod fault_stage;
mod fcn_stage;
mod objects_stage;
mod pipeline;
mod stages;
mod uncertainty_stage;
mod user_data;

/// Where a run's data come from.
#[derive(Clone, Debug)]
pub enum DataSource {
    /// The board twin's data set, generated from the seed (the paper's protocol here).
    Twin,
    /// A user's data set, split by placement (seeded from the master seed).
    Split {
        /// The data set (boxed: a data set is large beside the twin's empty variant).
        data: Box<ncasense_data::Dataset>,
        /// Its name in the report (the folder).
        name: String,
        /// Share of the placements in the test set, in (0, 1).
        test_fraction: f64,
    },
    /// A user's training and test sets as given.
    TrainTest {
        /// The training set (boxed, as above).
        train: Box<ncasense_data::Dataset>,
        /// Its name in the report.
        train_name: String,
        /// The test set (boxed, as above).
        test: Box<ncasense_data::Dataset>,
        /// Its name in the report.
        test_name: String,
    },
}

/// The file of a model of the run, relative to the report directory.
pub fn model_file(model: &ModelId) -> String {
    format!("models/{}.safetensors", model.slug())
}

use stages::Stage;
pub use stages::{reading_scale, stage_seed, tetromino_on_board, Progress, Silent};
pub use user_data::MIN_SPLIT_PLACEMENTS;

/// Why a run failed.
#[derive(Debug, thiserror::Error)]
pub enum ReproduceError {
    /// Data set generation or splitting failed.
    #[error("data set: {0}")]
    Dataset(#[from] ncasense_data::DatasetError),
    /// NCA training failed.
    #[error("NCA training: {0}")]
    Train(#[from] ncasense_train::TrainError),
    /// CNN training failed.
    #[error("CNN training: {0}")]
    Cnn(#[from] ncasense_baseline::CnnTrainError),
    /// The engine refused a model.
    #[error("engine: {0}")]
    Engine(#[from] ncasense_engine::EngineError),
    /// A protocol could not run.
    #[error("experiment: {0}")]
    Experiment(#[from] ExperimentError),
    /// A setting is out of range.
    #[error("setting {0}")]
    Setting(String),
    /// A data set split by placement has too few placements for a training and a test side.
    #[error(
        "data set {name}: {placements} placement(s) usable; a split by placement needs at least {minimum} (one to \
         train on, one to test on): record more placements, or give the training and test sets apart"
    )]
    TooFewPlacements {
        /// The data set's name.
        name: String,
        /// Its placements (after the quirks were handled).
        placements: usize,
        /// The fewest accepted ([`MIN_SPLIT_PLACEMENTS`]).
        minimum: usize,
    },
    /// A model could not be written.
    #[error("saving a model: {0}")]
    Save(String),
    /// The model trained for motion (the "Moving objects" section) could not be trained.
    #[error("motion training: {0}")]
    Motion(#[from] ncasense_train::motion::MotionError),
    /// The FCN baseline (a departure from the paper) could not be trained.
    #[error("FCN baseline: {0}")]
    Fcn(#[from] super::fcn::FcnError),
    /// A saved model could not be scored.
    #[error("scoring a saved model: {0}")]
    Evaluate(#[from] super::evaluate::EvaluateError),
    /// Placements could not be held out to calibrate the radius on (the "Uncertainty" section).
    #[error("holding placements out for the radius: {0}")]
    Holdout(#[from] ncasense_train::uncertainty::holdout::HoldoutError),
}

impl ReproduceSettings {
    /// The paper's protocol: the whole data set, 5000 training steps, 1000 test samples, 100
    /// trials, every scalability size, 50 samples each.
    pub fn full(seed: u64) -> Self {
        ReproduceSettings {
            seed,
            quick: false,
            nca_train_steps: 5000,
            cnn_train_steps: 5000,
            scale_train_steps: 5000,
            accuracy_samples: 1000,
            trials: 100,
            noise_levels: (0..=10).map(|i| i as f32 / 10.0).collect(),
            additive_noise_fractions: vec![0.0, 0.02, 0.05, 0.1, 0.2, 0.3, 0.5],
            stuck_fraction: 1.0,
            drift_fraction: 0.25,
            scale_sizes: ScaleSettings::paper().sizes,
            scale_samples: 50,
            agree_threshold: 0.2,
            max_steps: 60,
            convergence_samples: 200,
            placements_scale: 1.0,
            samples_per_placement: 50,
            reading_scale_target: None,
            restarts: 3,
        }
    }

    /// A small run (seconds in a release build): a tenth of the placements, short training,
    /// fewer samples and trials, a few scalability sizes.
    pub fn quick(seed: u64) -> Self {
        ReproduceSettings {
            quick: true,
            nca_train_steps: 300,
            cnn_train_steps: 500,
            scale_train_steps: 300,
            accuracy_samples: 200,
            trials: 20,
            noise_levels: vec![0.0, 0.2, 0.5, 1.0],
            additive_noise_fractions: vec![0.0, 0.1, 0.3],
            scale_sizes: vec![4, 8, 20, 100, 1000],
            scale_samples: 10,
            max_steps: 40,
            convergence_samples: 20,
            placements_scale: 0.1,
            samples_per_placement: 10,
            restarts: 1,
            ..Self::full(seed)
        }
    }

    /// The smallest run that exercises every stage (for tests in debug builds).
    pub fn tiny(seed: u64) -> Self {
        ReproduceSettings {
            nca_train_steps: 20,
            cnn_train_steps: 30,
            scale_train_steps: 20,
            accuracy_samples: 20,
            trials: 4,
            noise_levels: vec![0.0, 0.5],
            additive_noise_fractions: vec![0.0, 0.2],
            scale_sizes: vec![4, 12, 300],
            scale_samples: 3,
            max_steps: 32,
            convergence_samples: 3,
            placements_scale: 0.05,
            samples_per_placement: 4,
            restarts: 2,
            ..Self::quick(seed)
        }
    }

    fn check(&self) -> Result<(), ReproduceError> {
        let bad =
            |name: &str, v: String, ok: &str| Err(ReproduceError::Setting(format!("{name} = {v}; accepted: {ok}")));
        if self.accuracy_samples == 0 {
            return bad("accuracy_samples", "0".into(), "1 or more");
        }
        if self.trials == 0 {
            return bad("trials", "0".into(), "1 or more");
        }
        if self.scale_sizes.iter().any(|&n| n < 4) {
            return bad("scale_sizes", format!("{:?}", self.scale_sizes), "sides of 4 or more");
        }
        if self.max_steps < 30 {
            return bad("max_steps", self.max_steps.to_string(), "30 or more (the model's step range is 15..30)");
        }
        Ok(())
    }
}

/// What a run produced: the numbers, the animation of one test sample and the trained models
/// (in [`ModelId::all`](super::results::ModelId::all) order per architecture: calibrated, uncalibrated).
#[derive(Clone, Debug)]
pub struct Reproduction {
    /// Every number.
    pub results: ReproduceResults,
    /// One test sample's run, for the GIF.
    pub animation: SampleAnimation,
    /// The NCAs the experiments used (calibrated, uncalibrated).
    pub ncas: Vec<NcaModel>,
    /// The CNNs (calibrated, uncalibrated).
    pub cnns: Vec<CnnModel>,
    /// The scalability NCA (relative variant, tiles).
    pub scale_model: NcaModel,
    /// The models of [`Self::ncas`] and [`Self::cnns`], in that order.
    pub models: Vec<ModelId>,
    /// The user's test data the saved models were scored on (`None` for the twin).
    pub test_data: Option<ncasense_data::Dataset>,
    /// The FCN baselines (a departure from the paper), with their files relative to the
    /// report directory.
    pub fcns: Vec<(String, ncasense_baseline::FcnModel)>,
}

impl Reproduction {
    /// Write every model to `dir` under its [`model_file`] name (plus
    /// `models/nca_scalability.safetensors`).
    pub fn save_models(&self, dir: &std::path::Path) -> Result<(), ReproduceError> {
        let models = dir.join("models");
        std::fs::create_dir_all(&models)
            .map_err(|e| ReproduceError::Setting(format!("creating {}: {e}", models.display())))?;
        let (ncas, cnns) = self.models.split_at(self.ncas.len());
        for (m, nca) in ncas.iter().zip(&self.ncas) {
            nca.save(dir.join(model_file(m))).map_err(|e| ReproduceError::Save(e.to_string()))?;
        }
        for (m, cnn) in cnns.iter().zip(&self.cnns) {
            ncasense_baseline::io::save_cnn(cnn, &dir.join(model_file(m)))
                .map_err(|e| ReproduceError::Save(e.to_string()))?;
        }
        for (file, fcn) in &self.fcns {
            ncasense_baseline::fcn::io::save_fcn(fcn, None, &dir.join(file))
                .map_err(|e| ReproduceError::Save(e.to_string()))?;
        }
        self.scale_model
            .save(models.join("nca_scalability.safetensors"))
            .map_err(|e| ReproduceError::Save(e.to_string()))
    }
}

/// Run everything on the board twin's data (see the module docs).
pub fn reproduce(settings: &ReproduceSettings, progress: &mut dyn Progress) -> Result<Reproduction, ReproduceError> {
    reproduce_on(settings, &DataSource::Twin, progress)
}

/// Run everything on the data of `source`: every protocol the data allow, the scalability
/// section on the twin (it needs boards of every size); what the data cannot support is
/// listed in [`ReproduceResults::skipped`]. On a user's data, the saved models are also scored
/// on the test data as `ncasense eval` scores them ([`ReproduceResults::saved_models`]).
pub fn reproduce_on(
    settings: &ReproduceSettings,
    source: &DataSource,
    progress: &mut dyn Progress,
) -> Result<Reproduction, ReproduceError> {
    settings.check()?;
    let mut stage = Stage { progress, timings: Vec::new(), started: None };
    let data = pipeline::prepare_data(settings, source, &mut stage)?;
    let trained = pipeline::train_models(settings, &data, &mut stage)?;
    let predictors = pipeline::Predictors::new(&trained, &data)?;
    let (accuracy, significance) = pipeline::measure_accuracy(settings, &data, &predictors, &mut stage)?;
    let faults = pipeline::measure_faults(settings, &data, &predictors, &mut stage)?;
    let noise = pipeline::measure_noise(settings, &data, &predictors, &mut stage)?;
    let scalability = pipeline::measure_scalability(settings, &trained.scale_model, &mut stage);
    let (fcn, fcns) = fcn_stage::measure_fcn(settings, &data, &mut stage)?;
    let fault_training = fault_stage::measure_fault_training(settings, &data, &mut stage)?;
    let (convergence, animation) = pipeline::measure_convergence(settings, &data, &trained.ncas, &mut stage)?;
    let moving_objects = objects_stage::measure_moving(settings, &data, &trained.ncas, &[], &mut stage)?;
    let several_objects = Some(objects_stage::measure_several(settings, &trained.scale_model, &mut stage)?);
    let cnn_train_step_ms = pipeline::time_cnn_step(settings, &mut stage);
    let targets = pipeline::check_targets(&data, &accuracy, &faults, &scalability);
    drop(predictors);
    let models = data.models();
    let uncertainty = uncertainty_stage::measure_uncertainty(settings, &data, &trained.ncas, &mut stage)?;
    let mut saved_models = Vec::new();
    if let Some(test) = &data.test_dataset {
        let options = EvaluateOptions { max_samples: settings.accuracy_samples, seed: settings.seed };
        let objects = test.sample_objects();
        let pitch = data.geometry.pitch as f32;
        let saved =
            trained.ncas.iter().cloned().map(SavedModel::Nca).chain(trained.cnns.iter().cloned().map(SavedModel::Cnn));
        for (m, model) in models.iter().zip(saved) {
            let set = &data.test_sets[data.index_of(m.data)];
            let evaluation = evaluate_saved(&model, set, Some(&objects), pitch, &options, None)?.accuracy;
            saved_models.push(SavedModelFigures { model: *m, file: model_file(m), evaluation });
        }
    }
    let results = ReproduceResults {
        settings: settings.clone(),
        timings: stage.timings,
        data: data.summary,
        training: trained.training,
        accuracy,
        significance,
        uncertainty,
        faults,
        noise,
        scalability,
        convergence,
        targets,
        cnn_train_step_ms,
        skipped: data.skipped.clone(),
        saved_models,
        fcn: Some(fcn),
        fault_training: Some(fault_training),
        moving_objects,
        several_objects,
    };
    Ok(Reproduction {
        results,
        animation,
        ncas: trained.ncas,
        cnns: trained.cnns,
        scale_model: trained.scale_model,
        models,
        test_data: data.test_dataset,
        fcns,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_settings_are_named() {
        let mut s = ReproduceSettings::tiny(1);
        s.max_steps = 10;
        let err = reproduce(&s, &mut Silent).unwrap_err();
        assert!(err.to_string().contains("max_steps = 10"), "{err}");
    }
}
