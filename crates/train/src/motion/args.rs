//! The motion flags of `ncasense train` ([`MotionArgs`], a `clap::Args` group with the `clap`
//! feature) and what they do ([`train_motion`]): load the moving-object data set, start from a
//! fresh model or a given one, train, and hand back the model with its metadata. The CLI only
//! wires this in and saves the result.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::{MotionConfig, MotionData, MotionError, MotionMetadata, MotionTrainer, MAX_STEPS_PER_FRAME, MAX_WINDOW};
use crate::uncertainty::{calibrate, holdout, CalibrationOptions};
use crate::{LossCurve, StepReport, TrainConfig, TrainingData};
use ncasense_agent::Variant;
use ncasense_data::{Dataset, ReadingKind};
use ncasense_model::{NcaConfig, NcaModel};

/// `--motion DATASET`, `--steps-per-frame`, `--window`, `--still-share`, `--init-model`.
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "clap", derive(clap::Args))]
pub struct MotionArgs {
    /// Train for moving objects on this data set of sequences (format version 2, `data
    /// generate --motion`): backpropagation through windows of --window frames with
    /// --steps-per-frame NCA steps per frame, the state carried from window to window; the
    /// --data samples (or the built-in twin's) are mixed in as objects lying still.
    #[cfg_attr(feature = "clap", arg(long = "motion", value_name = "DATASET"))]
    pub motion_data: Option<PathBuf>,
    /// With --motion: NCA steps per frame (1..=1000), as the model will run live.
    #[cfg_attr(feature = "clap", arg(long, default_value_t = 2, value_parser = steps_per_frame_flag, requires = "motion_data"))]
    pub steps_per_frame: usize,
    /// With --motion: frames per training window, the span of backpropagation (1..=1000, at
    /// most a sequence's length).
    #[cfg_attr(feature = "clap", arg(long, default_value_t = 8, value_parser = window_flag, requires = "motion_data"))]
    pub window: usize,
    /// With --motion: share of fresh pool entries that are objects lying still (0..=1).
    #[cfg_attr(feature = "clap", arg(long, default_value_t = 0.5, value_parser = still_share_flag, requires = "motion_data"))]
    pub still_share: f32,
    /// With --motion: start from this model's weights (fine-tune a static model) instead of
    /// a fresh one; its configuration is kept.
    #[cfg_attr(feature = "clap", arg(long, value_name = "MODEL", requires = "motion_data"))]
    pub init_model: Option<PathBuf>,
}

impl Default for MotionArgs {
    fn default() -> Self {
        let d = MotionConfig::default();
        MotionArgs {
            motion_data: None,
            steps_per_frame: d.steps_per_frame,
            window: d.window,
            still_share: d.still_share,
            init_model: None,
        }
    }
}

#[cfg_attr(not(any(feature = "clap", test)), allow(dead_code))]
fn bounded(s: &str, max: usize) -> Result<usize, String> {
    let v: usize = s.trim().parse().map_err(|_| format!("{s:?} is not a whole number"))?;
    if (1..=max).contains(&v) {
        Ok(v)
    } else {
        Err(format!("{v}: accepted range is 1..={max}"))
    }
}

/// `--steps-per-frame`: `1..=MAX_STEPS_PER_FRAME`.
#[cfg_attr(not(any(feature = "clap", test)), allow(dead_code))]
pub(crate) fn steps_per_frame_flag(s: &str) -> Result<usize, String> {
    bounded(s, MAX_STEPS_PER_FRAME)
}

/// `--window`: `1..=MAX_WINDOW`.
#[cfg_attr(not(any(feature = "clap", test)), allow(dead_code))]
pub(crate) fn window_flag(s: &str) -> Result<usize, String> {
    bounded(s, MAX_WINDOW)
}

/// `--still-share`: a number in `0..=1`.
#[cfg_attr(not(any(feature = "clap", test)), allow(dead_code))]
pub(crate) fn still_share_flag(s: &str) -> Result<f32, String> {
    match s.trim().parse::<f32>() {
        Ok(v) if (0.0..=1.0).contains(&v) => Ok(v),
        Ok(v) => Err(format!("{v}: accepted range is 0..=1")),
        Err(_) => Err(format!("{s:?} is not a number")),
    }
}

/// A model trained for motion, ready to save.
#[derive(Clone, Debug)]
pub struct MotionTrained {
    /// The model (the averaged weights when the settings average them).
    pub model: NcaModel,
    /// The loss of every step.
    pub curve: LossCurve,
    /// How it was trained.
    pub motion: MotionMetadata,
}

impl MotionTrained {
    /// The metadata to save beside the weights (`ncasense_motion`).
    pub fn metadata(&self) -> BTreeMap<String, String> {
        self.motion.to_metadata()
    }

    /// Write the model with its metadata: a normal model file that every command runs.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<(), MotionError> {
        let path = path.as_ref();
        ncasense_model::io::save_with_metadata(&self.model, path, &self.metadata()).map_err(|e| MotionError::Read {
            what: "writing the model",
            path: path.to_path_buf(),
            message: e.to_string(),
        })
    }
}

/// What `train --motion` does: the sequences of `args.motion_data` (`readings`: the kind, and
/// the threshold below which a reading is set to 0), the static samples `still`, the pool trainer's settings `train`
/// (pool, batch, steps, Adam, seed, weight average), a fresh model of `model_config` or the
/// weights of `args.init_model`; `progress` after each step. As `ncasense train` does for a
/// static model, a quarter of `still`'s placements are held out of the training
/// ([`holdout::for_calibration`]) and the stated 90 % radius is calibrated on them afterwards.
pub fn train_motion(
    args: &MotionArgs,
    model_config: NcaConfig,
    train: &TrainConfig,
    still: &TrainingData,
    readings: (ReadingKind, Option<f32>),
    progress: impl FnMut(&StepReport),
) -> Result<MotionTrained, MotionError> {
    let (kind, threshold) = readings;
    let dir = args.motion_data.clone().ok_or(MotionError::NoSequences)?;
    let read_error = |what, path: &PathBuf, e: &dyn std::fmt::Display| MotionError::Read {
        what,
        path: path.clone(),
        message: e.to_string(),
    };
    let dataset = Dataset::load(&dir).map_err(|e| read_error("--motion", &dir, &e))?;
    let data = MotionData::from_dataset(&dataset, kind, threshold)?;
    let config = MotionConfig::with_training(train, args.steps_per_frame, args.window, args.still_share);
    let model = match &args.init_model {
        Some(path) => NcaModel::load(path).map_err(|e| read_error("--init-model", path, &e))?,
        None => NcaModel::new(model_config, &mut ChaCha8Rng::seed_from_u64(config.seed)),
    };
    if model.config.variant != Variant::Absolute {
        // The sequences' centres are millimetres; the relative variant is trained in tiles.
        return Err(MotionError::Variant);
    }
    let split = holdout::for_calibration(still, train.seed)?;
    let (fit, held) = split.as_ref().map_or((still, still), |s| (&s.fit, &s.calibration));
    let mut trainer = MotionTrainer::with_model(model, config, &data, Some(fit))?;
    trainer.run(progress)?;
    let motion = trainer.metadata(args.init_model.as_ref().map(|p| p.display().to_string()));
    let mut model = trainer.averaged_model();
    // The stated 90 % radius, fitted again (a fine-tuned model's inherited one no longer holds).
    let options = CalibrationOptions { seed: config.seed, ..Default::default() };
    model.config.uncertainty = Some(calibrate(&model, held, &options)?);
    Ok(MotionTrained { model, curve: trainer.curve().clone(), motion })
}
