//! The stage of [`super::reproduce`] that measures the size-independent centralized baseline
//! (the FCN, a departure from the paper): one FCN per data kind trained on the training
//! split as the CNN is (its steps and batch), scored on the accuracy stage's test samples, and
//! one trained on the scalability NCA's 8x8 tetrominoes and run through the scalability
//! protocol at every size. One run per model (no restarts: it is a baseline beside the
//! paper's, not a model chosen among seeds).

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::pipeline::PreparedData;
use super::stages::{stage_seed, tetromino_on_board, Stage};
use super::ReproduceError;
use crate::experiments::fcn::{train_for_report, FcnAccuracy, FcnPredictor, FcnResults};
use crate::experiments::protocols;
use crate::experiments::results::{ReproduceSettings, TrainingSummary};
use crate::experiments::scalability::fcn_scalability;
use ncasense_baseline::FcnModel;
use ncasense_train::scalability::{scalability_data, ScalabilityConfig};
use ncasense_train::TrainingData;

/// The FCNs a run trained, with their file names relative to the report directory
/// (`models/fcn_calibrated.safetensors`, ..., `models/fcn_scalability.safetensors`).
pub(super) type FcnFiles = Vec<(String, FcnModel)>;

/// Train and measure the FCNs (see the module docs).
pub(super) fn measure_fcn(
    settings: &ReproduceSettings,
    data: &PreparedData,
    stage: &mut Stage<'_>,
) -> Result<(FcnResults, FcnFiles), ReproduceError> {
    let seed = settings.seed;
    let mut training = Vec::new();
    let mut accuracy = Vec::new();
    let mut files = Vec::new();
    // The accuracy stage's test samples: its generator's first draw.
    let indices = super::pipeline::accuracy_draw(settings, data).0;
    let mut rng = ChaCha8Rng::seed_from_u64(stage_seed(seed, 51));
    for (i, (kind, set)) in data.kinds.iter().zip(&data.train_sets).enumerate() {
        let name = format!("FCN {} (departure)", kind.0.name());
        let (model, summary) =
            train_stage(&name, set, data.pitch, settings.cnn_train_steps, stage_seed(seed, 36 + i as u64), stage)?;
        let p = FcnPredictor::new(&model, set.rows, set.cols);
        let a = protocols::accuracy(&p, &data.test_sets[i], &indices, data.pitch, &mut rng)?;
        accuracy.push(FcnAccuracy { data: kind.0, accuracy: a });
        training.push(summary);
        files.push((format!("models/fcn_{}.safetensors", kind.0.name()), model));
    }
    // The scalability NCA's training data, in tiles.
    let tetrominoes =
        scalability_data(&ScalabilityConfig { seed: stage_seed(seed, 40), ..ScalabilityConfig::default() });
    let (scale_model, summary) = train_stage(
        "FCN scalability (8x8 tetrominoes, departure)",
        &tetrominoes,
        1.0,
        settings.scale_train_steps,
        stage_seed(seed, 43),
        stage,
    )?;
    training.push(summary);
    let scale_settings = super::pipeline::scale_settings(settings);
    stage.start("FCN scalability", scale_settings.sizes.len() as u64);
    let mut rng = ChaCha8Rng::seed_from_u64(stage_seed(seed, 81));
    let progress = &mut *stage.progress;
    let scalability = fcn_scalability(&scale_model, &scale_settings, tetromino_on_board, &mut rng, |n| {
        progress.advance(1, &format!("{n}x{n}"))
    });
    let worst = scalability.iter().map(|p| p.error_tiles.mean).fold(0.0, f64::max);
    stage.done(&format!("worst mean error {worst:.3} tiles"));
    let config = scale_model.config;
    files.push(("models/fcn_scalability.safetensors".into(), scale_model));
    let results = FcnResults {
        parameters: config.parameter_count(),
        multiply_adds_per_cell: config.multiply_adds_per_cell(),
        training,
        accuracy,
        scalability,
    };
    Ok((results, files))
}

/// One FCN training run as a stage with a progress bar.
fn train_stage(
    name: &str,
    set: &TrainingData,
    pitch: f32,
    steps: usize,
    seed: u64,
    stage: &mut Stage<'_>,
) -> Result<(FcnModel, TrainingSummary), ReproduceError> {
    stage.start(&format!("train {name}"), steps as u64);
    let progress = &mut *stage.progress;
    let (model, summary) = train_for_report(name, set, pitch, steps, seed, |step, loss| {
        if (step - 1) % 100 == 0 {
            progress.advance(100.min(steps + 1 - step) as u64, &format!("loss {loss:.3}"));
        }
    })?;
    stage.done(&format!("{name}: final loss {:.3} in {:.1} s", summary.final_loss, summary.seconds));
    Ok((model, summary))
}
