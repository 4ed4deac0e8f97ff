//! The stages of [`super::reproduce`], one function each, in the order they run: the data,
//! the training, then every protocol on the test split, and the targets at the end. Each stage
//! seeds its own generator from the master seed, so the order of the calls is the only thing
//! that ties them together.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::stages::{
    best_of_restarts, reading_scale, run_name, sample_set, stage_seed, tetromino_on_board, train_baseline, train_nca,
    train_nca_with_faults, Stage,
};
use super::user_data::{prepare_user_data, UserSplit};
use super::DataSource;
use super::ReproduceError;
use crate::experiments::engine_predictor::EngineNca;
use crate::experiments::faults::{FaultKind, NoiseKind};
use crate::experiments::predictor::{NcaPredictor, Predictor};
use crate::experiments::protocols::{self, all_fault_counts, pick_samples, SampleSet};
use crate::experiments::results::{
    targets, Architecture, DataKind, DataSummary, ModelAccuracy, ModelConvergence, ModelCurve, ModelId,
    ReproduceSettings, SampleAnimation, Significance, SkippedProtocol, TargetCheck, TrainingSummary,
};
use crate::experiments::scalability::{run_contact_sample, scalability, ScaleMode, ScalePoint, ScaleSettings};
use crate::experiments::stats::{self, mann_whitney_u, welch_t};
use ncasense_baseline::{cnn_train_step_ms, CnnModel};
use ncasense_board::BoardGeometry;
use ncasense_data::{generate, Dataset, GenerateOptions, ReadingKind};
use ncasense_model::{NcaConfig, NcaModel};
use ncasense_train::scalability::{scalability_data, ScalabilityConfig};
use ncasense_train::FaultRates;

/// The two data kinds, as the report names them and as the data set stores them.
const KINDS: [(DataKind, ReadingKind); 2] =
    [(DataKind::Calibrated, ReadingKind::Calibrated), (DataKind::Uncalibrated, ReadingKind::Uncalibrated)];

/// The sample sets of every split, per data kind (calibrated, uncalibrated), already divided
/// by their kind's divisor, and what the report says about them.
pub(super) struct PreparedData {
    /// The data kinds the sets hold, in the order of every per-kind vector below.
    pub(super) kinds: Vec<(DataKind, ReadingKind)>,
    /// Training runs per model (the settings' unless too few placements to hold some out).
    pub(super) restarts: usize,
    /// The user's test data (after the quirks were handled); `None` for the twin.
    pub(super) test_dataset: Option<Dataset>,
    /// Protocols the data cannot support.
    pub(super) skipped: Vec<SkippedProtocol>,
    pub(super) geometry: BoardGeometry,
    pub(super) pitch: f32,
    pub(super) train_sets: Vec<SampleSet>,
    /// Empty without restarts (nothing is held out then).
    pub(super) val_sets: Vec<SampleSet>,
    pub(super) test_sets: Vec<SampleSet>,
    /// The reading scale of each kind's test set.
    pub(super) scales: Vec<f64>,
    pub(super) summary: DataSummary,
}

/// Stage 1: generate the twin's data set, split it by placement (and hold out validation
/// placements when there are restarts), rescale if asked.
pub(super) fn prepare_data(
    settings: &ReproduceSettings,
    source: &DataSource,
    stage: &mut Stage<'_>,
) -> Result<PreparedData, ReproduceError> {
    match source {
        DataSource::Twin => prepare_twin_data(settings, stage),
        user => {
            stage.start("data set (yours)", 2);
            let split = prepare_user_data(settings, user)?;
            stage.progress.advance(1, "split by placement");
            finish_split(settings, split, stage)
        }
    }
}

/// The twin a run generates its data set from (its objects, seed and board).
pub(super) fn twin_options(settings: &ReproduceSettings) -> GenerateOptions {
    GenerateOptions {
        placements_scale: settings.placements_scale,
        samples_per_placement: settings.samples_per_placement,
        ..if settings.quick {
            GenerateOptions::quick(stage_seed(settings.seed, 10))
        } else {
            GenerateOptions::paper(stage_seed(settings.seed, 10))
        }
    }
}

/// Stage 1 on the twin.
fn prepare_twin_data(settings: &ReproduceSettings, stage: &mut Stage<'_>) -> Result<PreparedData, ReproduceError> {
    let seed = settings.seed;
    stage.start("data set (board twin)", 2);
    let opts = twin_options(settings);
    let generated = generate(&opts)?;
    stage.progress.advance(1, "split by placement");
    let (train, test) = generated.dataset.split_by_placement(0.5, stage_seed(seed, 11))?;
    let source = format!(
        "board twin, {} objects, {} placements x {} samples (seed {})",
        generated.dataset.info.objects.len(),
        generated.dataset.info.placements.len(),
        settings.samples_per_placement,
        opts.seed
    );
    let split = UserSplit {
        train,
        test,
        source,
        kinds: KINDS.to_vec(),
        description: None,
        skipped: Vec::new(),
        user: false,
        units: vec![
            (DataKind::Calibrated, generated.dataset.info.calibrated_unit.clone()),
            (DataKind::Uncalibrated, generated.dataset.info.uncalibrated_unit.clone()),
        ],
    };
    finish_split(settings, split, stage)
}

/// The last step of stage 1 for either source: [`prepare_split`], then the stage's summary line.
fn finish_split(
    settings: &ReproduceSettings,
    split: UserSplit,
    stage: &mut Stage<'_>,
) -> Result<PreparedData, ReproduceError> {
    let data = prepare_split(settings, split, stage)?;
    stage.progress.advance(1, "");
    stage.done(&format!(
        "{} train / {} test samples, {} shared placements",
        data.summary.train_samples, data.summary.test_samples, data.summary.shared_placements
    ));
    Ok(data)
}

/// The sample sets of a split (validation placements held out with restarts), rescaled if
/// asked, and the summary.
fn prepare_split(
    settings: &ReproduceSettings,
    split: UserSplit,
    _stage: &mut Stage<'_>,
) -> Result<PreparedData, ReproduceError> {
    let seed = settings.seed;
    let UserSplit { train, test, source, kinds, description, mut skipped, user, units } = split;
    let parents = |d: &Dataset| -> Vec<u32> { d.info.placements.iter().filter_map(|p| p.parent_id).collect() };
    let (tp, sp) = (parents(&train), parents(&test));
    // (The validation placements, if any, are a subset of the training side.)
    let shared = tp.iter().filter(|p| sp.contains(p)).count();
    // With restarts, a tenth of the training placements is held out to choose among them.
    let mut restarts = settings.restarts;
    if restarts > 1 && train.info.placements.len() < 3 {
        skipped.push(SkippedProtocol {
            protocol: format!("choice among {restarts} training runs"),
            reason: format!(
                "the training side has {} placement(s); holding some out to choose among runs needs 3 or more, so one \
                 run per model is trained",
                train.info.placements.len()
            ),
        });
        restarts = 1;
    }
    let (fit, val) = if restarts > 1 {
        let (f, v) = train.split_by_placement(0.1, stage_seed(seed, 12))?;
        (f, Some(v))
    } else {
        (train.clone(), None)
    };
    let mut train_sets: Vec<SampleSet> = kinds.iter().map(|k| sample_set(&fit, k.1)).collect();
    let mut val_sets: Vec<SampleSet> =
        val.as_ref().map(|v| kinds.iter().map(|k| sample_set(v, k.1)).collect()).unwrap_or_default();
    let mut test_sets: Vec<SampleSet> = kinds.iter().map(|k| sample_set(&test, k.1)).collect();
    // Optional global rescaling (one constant per data kind, from the training split): a
    // change of unit, not a per-coil calibration.
    let divisors: Vec<f64> = train_sets
        .iter()
        .map(|t| match settings.reading_scale_target {
            Some(target) => reading_scale(t) / target as f64,
            None => 1.0,
        })
        .collect();
    for (i, set) in
        train_sets.iter_mut().enumerate().chain(test_sets.iter_mut().enumerate()).chain(val_sets.iter_mut().enumerate())
    {
        let inv = (1.0 / divisors[i]) as f32;
        set.readings.iter_mut().for_each(|v| *v *= inv);
    }
    let geometry = test.info.geometry;
    let pitch = geometry.pitch as f32;
    let scales: Vec<f64> = test_sets.iter().map(reading_scale).collect();
    let summary = DataSummary {
        source,
        rows: geometry.rows,
        cols: geometry.cols,
        pitch_mm: geometry.pitch,
        train_samples: fit.samples.len(),
        validation_samples: val.as_ref().map_or(0, |v| v.samples.len()),
        validation_placements: val.as_ref().map_or(0, |v| v.info.placements.len()),
        test_samples: test.samples.len(),
        train_placements: fit.info.placements.len(),
        test_placements: test.info.placements.len(),
        shared_placements: shared,
        reading_scale: kinds.iter().zip(&scales).map(|(k, s)| (k.0, *s)).collect(),
        input_divisor: kinds.iter().zip(&divisors).map(|(k, d)| (k.0, *d)).collect(),
        units,
        dataset: description,
    };
    let test_dataset = user.then_some(test);
    Ok(PreparedData {
        kinds,
        restarts,
        test_dataset,
        skipped,
        geometry,
        pitch,
        train_sets,
        val_sets,
        test_sets,
        scales,
        summary,
    })
}

impl PreparedData {
    /// The models of the data's kinds, in the report's order.
    pub(super) fn models(&self) -> Vec<ModelId> {
        ModelId::of_kinds(&self.kinds.iter().map(|k| k.0).collect::<Vec<_>>())
    }

    /// The NCAs of the data's kinds.
    pub(super) fn nca_models(&self) -> Vec<ModelId> {
        self.models().into_iter().filter(|m| m.architecture == Architecture::Nca).collect()
    }

    /// The index of a data kind's sets.
    pub(super) fn index_of(&self, kind: DataKind) -> usize {
        self.kinds.iter().position(|k| k.0 == kind).unwrap_or(0)
    }
}

/// The models the experiments use and every training run that led to them.
pub(super) struct TrainedModels {
    /// Calibrated, uncalibrated.
    pub(super) ncas: Vec<NcaModel>,
    /// Calibrated, uncalibrated.
    pub(super) cnns: Vec<CnnModel>,
    pub(super) scale_model: NcaModel,
    pub(super) training: Vec<TrainingSummary>,
}

/// Stage 2: `restarts` runs per model (seeds differ); the one with the lowest error on the
/// validation placements (held out of the training split) is kept.
pub(super) fn train_models(
    settings: &ReproduceSettings,
    data: &PreparedData,
    stage: &mut Stage<'_>,
) -> Result<TrainedModels, ReproduceError> {
    let seed = settings.seed;
    let (pitch, val_sets) = (data.pitch, &data.val_sets);
    let mut training = Vec::new();
    let mut validation = validation_draw(settings, data);
    let mut ncas = Vec::new();
    let restarts = data.restarts;
    for (i, k) in data.kinds.iter().enumerate() {
        let label = ModelId { architecture: Architecture::Nca, data: k.0 }.label();
        let steps = settings.nca_train_steps;
        let m =
            best_nca(settings, data, i, (&label, steps, FaultRates::none()), &mut validation, &mut training, stage)?;
        ncas.push(m);
    }
    let (val_indices, val_rng) = (&validation.0, &mut validation.1);
    let mut cnns = Vec::new();
    for (i, (k, set)) in data.kinds.iter().zip(&data.train_sets).enumerate() {
        let id = ModelId { architecture: Architecture::Cnn, data: k.0 };
        let m = best_of_restarts(restarts, &mut training, |r| {
            let name = run_name(&id.label(), restarts, r);
            let run_seed = stage_seed(seed, 30 + i as u64 + 100 * r as u64);
            let (m, mut s) = train_baseline(&name, set, settings.cnn_train_steps, run_seed, stage)?;
            if let Some(v) = val_sets.get(i) {
                s.validation_error = Some(protocols::accuracy(&m, v, val_indices, pitch, val_rng)?.summary.mean);
            }
            Ok((m, s))
        })?;
        cnns.push(m);
    }
    let scale_model = train_scalability_model(settings, &mut training, stage)?;
    Ok(TrainedModels { ncas, cnns, scale_model, training })
}

/// The validation samples the choice among restarts scores (up to 500 of the validation
/// placements' samples; none without restarts) and the generator after the draw, which every
/// validation of the run goes on with.
pub(super) fn validation_draw(settings: &ReproduceSettings, data: &PreparedData) -> (Vec<usize>, ChaCha8Rng) {
    let mut rng = ChaCha8Rng::seed_from_u64(stage_seed(settings.seed, 19));
    let indices = data.val_sets.first().map(|v| pick_samples(v.len(), 500.min(v.len()), &mut rng)).unwrap_or_default();
    (indices, rng)
}

/// The paper's NCA on data kind `i`, `run = (label, steps, faults)`: `data.restarts` runs (the
/// seeds of kind `i`'s NCA, so a fault-aware NCA trains the same runs with faults), each scored
/// on the validation samples `validation` when the data hold some, the best kept
/// ([`best_of_restarts`]); every run's summary goes to `training`.
pub(super) fn best_nca(
    settings: &ReproduceSettings,
    data: &PreparedData,
    i: usize,
    (label, steps, faults): (&str, usize, FaultRates),
    validation: &mut (Vec<usize>, ChaCha8Rng),
    training: &mut Vec<TrainingSummary>,
    stage: &mut Stage<'_>,
) -> Result<NcaModel, ReproduceError> {
    let (set, restarts) = (&data.train_sets[i], data.restarts);
    let mut config = NcaConfig::paper_absolute();
    config.pitch = data.pitch;
    best_of_restarts(restarts, training, |r| {
        let name = run_name(label, restarts, r);
        let run_seed = stage_seed(settings.seed, 20 + i as u64 + 100 * r as u64);
        let (m, mut s) = train_nca_with_faults(&name, config, set, steps, run_seed, faults, stage)?;
        if let Some(v) = data.val_sets.get(i) {
            let p = EngineNca::new(&m, set.rows, set.cols)?;
            let (indices, rng) = (&validation.0, &mut validation.1);
            s.validation_error = Some(protocols::accuracy(&p, v, indices, data.pitch, rng)?.summary.mean);
        }
        Ok((m, s))
    })
}

/// The fault kinds of the fault stage for readings of scale `scale` (stuck and drift are
/// fractions of it): zeroed, stuck, drift, dead agent.
pub(super) fn fault_kinds(settings: &ReproduceSettings, scale: f64) -> [FaultKind; 4] {
    [
        FaultKind::Zeroed,
        FaultKind::Stuck { value: (settings.stuck_fraction as f64 * scale) as f32 },
        FaultKind::Drift { offset: (settings.drift_fraction as f64 * scale) as f32 },
        FaultKind::DeadAgent,
    ]
}

/// The scalability model: the same restarts, chosen on fresh 8x8 tetrominoes.
fn train_scalability_model(
    settings: &ReproduceSettings,
    training: &mut Vec<TrainingSummary>,
    stage: &mut Stage<'_>,
) -> Result<NcaModel, ReproduceError> {
    let seed = settings.seed;
    let scale_data =
        scalability_data(&ScalabilityConfig { seed: stage_seed(seed, 40), ..ScalabilityConfig::default() });
    best_of_restarts(settings.restarts, training, |r| {
        let name = run_name("NCA scalability (8x8 tetrominoes)", settings.restarts, r);
        let run_seed = stage_seed(seed, 41 + 100 * r as u64);
        let (m, mut s) =
            train_nca(&name, NcaConfig::paper_relative(), &scale_data, settings.scale_train_steps, run_seed, stage)?;
        if settings.restarts > 1 {
            let mut vr = ChaCha8Rng::seed_from_u64(stage_seed(seed, 42));
            let errs: Vec<f64> = (0..200)
                .filter_map(|_| {
                    let sample = tetromino_on_board(8, &mut vr);
                    let t = m.config.steps.sample(&mut vr);
                    run_contact_sample(&m, &sample, ScaleMode::Window, t, t, settings.agree_threshold, &mut vr).error
                })
                .collect();
            s.validation_error = Some(stats::mean(&errs));
        }
        Ok((m, s))
    })
}

/// The four models as predictors, in [`ModelId::all`] order.
pub(super) struct Predictors<'m> {
    engines: Vec<EngineNca<'m>>,
    cnns: &'m [CnnModel],
    kinds: Vec<DataKind>,
}

impl<'m> Predictors<'m> {
    pub(super) fn new(trained: &'m TrainedModels, data: &PreparedData) -> Result<Self, ReproduceError> {
        let engines = trained
            .ncas
            .iter()
            .map(|m| EngineNca::new(m, data.geometry.rows, data.geometry.cols))
            .collect::<Result<_, _>>()?;
        Ok(Predictors { engines, cnns: &trained.cnns, kinds: data.kinds.iter().map(|k| k.0).collect() })
    }

    /// A model's predictor and the index of its data kind's sample sets.
    fn get(&self, m: &ModelId) -> (&dyn Predictor, usize) {
        let i = self.kinds.iter().position(|k| *k == m.data).unwrap_or(0);
        match m.architecture {
            Architecture::Nca => (&self.engines[i], i),
            Architecture::Cnn => (&self.cnns[i], i),
        }
    }
}

/// Stage 3: accuracy on the same test samples for every model, and the calibrated vs
/// uncalibrated NCA significance tests.
pub(super) fn measure_accuracy(
    settings: &ReproduceSettings,
    data: &PreparedData,
    predictors: &Predictors<'_>,
    stage: &mut Stage<'_>,
) -> Result<(Vec<ModelAccuracy>, Option<Significance>), ReproduceError> {
    let models = data.models();
    stage.start("accuracy", models.len() as u64);
    let (indices, mut rng) = accuracy_draw(settings, data);
    let mut accuracy = Vec::new();
    for m in &models {
        let (p, i) = predictors.get(m);
        let a = protocols::accuracy(p, &data.test_sets[i], &indices, data.pitch, &mut rng)?;
        stage.progress.advance(1, &format!("{}: {:.2} mm", m.label(), a.summary.mean));
        accuracy.push(ModelAccuracy { model: *m, accuracy: a });
    }
    let significance = (data.kinds.len() == 2).then(|| Significance {
        mann_whitney: mann_whitney_u(&accuracy[0].accuracy.errors, &accuracy[1].accuracy.errors),
        welch: welch_t(&accuracy[0].accuracy.errors, &accuracy[1].accuracy.errors),
    });
    let means: Vec<String> =
        accuracy.iter().map(|a| format!("{} {:.2}", a.model.label(), a.accuracy.summary.mean)).collect();
    stage.done(&format!("{} mm", means.join(", ")));
    Ok((accuracy, significance))
}

/// The mean error of a fault curve at 3 faulty coils, if the curve has that level.
fn mean_at_3_faults(curve: &ModelCurve) -> Option<f64> {
    curve.curve.points.iter().find(|p| p.level == 3.0).map(|p| p.summary.mean)
}

/// Stage 4: fault curves, every fault kind for the NCAs, zeroed readings for the CNNs.
pub(super) fn measure_faults(
    settings: &ReproduceSettings,
    data: &PreparedData,
    predictors: &Predictors<'_>,
    stage: &mut Stage<'_>,
) -> Result<Vec<ModelCurve>, ReproduceError> {
    let ks = all_fault_counts(data.geometry.rows * data.geometry.cols);
    let jobs: Vec<(ModelId, FaultKind)> = data
        .models()
        .iter()
        .flat_map(|m| {
            let i = predictors.get(m).1;
            let all = fault_kinds(settings, data.scales[i]);
            let n = if m.architecture == Architecture::Nca { all.len() } else { 1 };
            all.into_iter().take(n).map(move |k| (*m, k))
        })
        .collect();
    stage.start("fault tolerance", jobs.len() as u64);
    let mut rng = ChaCha8Rng::seed_from_u64(stage_seed(settings.seed, 60));
    let mut faults = Vec::new();
    for (m, kind) in jobs {
        let (p, i) = predictors.get(&m);
        let curve = protocols::fault_curve(p, &data.test_sets[i], kind, &ks, settings.trials, &mut rng)?;
        stage.progress.advance(1, &format!("{} {}", m.label(), kind.name()));
        faults.push(ModelCurve { model: m, curve });
    }
    stage.done(&format!(
        "{} at 3 faults: {:.2} mm",
        faults[0].model.label(),
        mean_at_3_faults(&faults[0]).unwrap_or(f64::NAN)
    ));
    Ok(faults)
}

/// Stage 5: multiplicative and additive noise curves for every model.
pub(super) fn measure_noise(
    settings: &ReproduceSettings,
    data: &PreparedData,
    predictors: &Predictors<'_>,
    stage: &mut Stage<'_>,
) -> Result<Vec<ModelCurve>, ReproduceError> {
    let models = data.models();
    stage.start("noise tolerance", 2 * models.len() as u64);
    let mut rng = ChaCha8Rng::seed_from_u64(stage_seed(settings.seed, 70));
    let mut noise = Vec::new();
    for m in &models {
        let (p, i) = predictors.get(m);
        let set = &data.test_sets[i];
        let c = protocols::noise_curve(
            p,
            set,
            NoiseKind::Multiplicative,
            &settings.noise_levels,
            settings.trials,
            &mut rng,
        )?;
        noise.push(ModelCurve { model: *m, curve: c });
        stage.progress.advance(1, &format!("{} multiplicative", m.label()));
        let scale = data.scales[i];
        let sigmas: Vec<f32> = settings.additive_noise_fractions.iter().map(|f| (*f as f64 * scale) as f32).collect();
        let mut c = protocols::noise_curve(p, set, NoiseKind::Additive, &sigmas, settings.trials, &mut rng)?;
        // Record the levels as fractions of the reading scale, comparable across data kinds.
        for (pt, f) in c.points.iter_mut().zip(&settings.additive_noise_fractions) {
            pt.level = *f as f64;
        }
        c.detail = format!("r + N(0,1) * fraction * {scale:.4} (the reading scale)");
        noise.push(ModelCurve { model: *m, curve: c });
        stage.progress.advance(1, &format!("{} additive", m.label()));
    }
    stage.done("");
    Ok(noise)
}

/// The accuracy stage's test samples (`settings.accuracy_samples` drawn from the whole test
/// split) and its generator after the draw: the samples every later stage that sets its
/// figures beside the accuracy table scores (FCN, fault-aware NCA, uncertainty).
pub(super) fn accuracy_draw(settings: &ReproduceSettings, data: &PreparedData) -> (Vec<usize>, ChaCha8Rng) {
    let mut rng = ChaCha8Rng::seed_from_u64(stage_seed(settings.seed, 50));
    let indices = pick_samples(data.test_sets[0].len(), settings.accuracy_samples, &mut rng);
    (indices, rng)
}

/// The scalability protocol's settings of a run (the NCA's and the FCN's).
pub(super) fn scale_settings(settings: &ReproduceSettings) -> ScaleSettings {
    ScaleSettings {
        sizes: settings.scale_sizes.clone(),
        samples: settings.scale_samples,
        agree_threshold: settings.agree_threshold,
        max_steps: settings.max_steps,
        dense_up_to: 100,
    }
}

/// Stage 6: the scalability model on every board size.
pub(super) fn measure_scalability(
    settings: &ReproduceSettings,
    scale_model: &NcaModel,
    stage: &mut Stage<'_>,
) -> Vec<ScalePoint> {
    let scale_settings = scale_settings(settings);
    stage.start("scalability", scale_settings.sizes.len() as u64);
    let mut rng = ChaCha8Rng::seed_from_u64(stage_seed(settings.seed, 80));
    let progress = &mut *stage.progress;
    let scale_points = scalability(scale_model, &scale_settings, tetromino_on_board, &mut rng, |n| {
        progress.advance(1, &format!("{n}x{n}"))
    });
    let worst = scale_points.iter().map(|p| p.error_tiles.mean).fold(0.0, f64::max);
    stage.done(&format!("worst mean error {worst:.3} tiles"));
    scale_points
}

/// Stage 7: convergence of the two NCAs over their steps, and the animation of one test
/// sample of the calibrated NCA.
pub(super) fn measure_convergence(
    settings: &ReproduceSettings,
    data: &PreparedData,
    ncas: &[NcaModel],
    stage: &mut Stage<'_>,
) -> Result<(Vec<ModelConvergence>, SampleAnimation), ReproduceError> {
    let geometry = data.geometry;
    stage.start("convergence", 3);
    let mut rng = ChaCha8Rng::seed_from_u64(stage_seed(settings.seed, 90));
    let conv_idx = pick_samples(data.test_sets[0].len(), settings.convergence_samples, &mut rng);
    let mut convergence = Vec::new();
    for (i, m) in data.nca_models().iter().enumerate() {
        let nca = NcaPredictor::new(&ncas[i], geometry.rows, geometry.cols);
        let points = protocols::convergence(&nca, &data.test_sets[i], &conv_idx, settings.max_steps, &mut rng)?;
        convergence.push(ModelConvergence { model: *m, points });
        stage.progress.advance(1, &m.label());
    }
    let sample = conv_idx[0];
    let nca = NcaPredictor::new(&ncas[0], geometry.rows, geometry.cols);
    let reading = data.test_sets[0].reading(sample).to_vec();
    let frames = nca.trajectory(&reading, None, ncas[0].config.steps.max - 1, &mut rng);
    let means = frames.iter().map(|f| nca.global_estimate(f, &reading, None)).collect();
    let animation = SampleAnimation {
        rows: geometry.rows,
        cols: geometry.cols,
        pitch: data.pitch,
        coil: geometry.coil_size as f32,
        reading,
        frames,
        means,
        truth: data.test_sets[0].targets[sample],
        title: data.nca_models()[0].label(),
    };
    stage.progress.advance(1, "animation");
    stage.done("");
    Ok((convergence, animation))
}

/// Stage 8: the median time of one CNN training step, ms.
pub(super) fn time_cnn_step(settings: &ReproduceSettings, stage: &mut Stage<'_>) -> f64 {
    stage.start("CNN step timing", 1);
    let step_ms = cnn_train_step_ms(if settings.quick { 100 } else { 500 });
    stage.progress.advance(1, "");
    stage.done(&format!("{step_ms:.3} ms per step"));
    step_ms
}

/// The targets, checked against the measured numbers.
pub(super) fn check_targets(
    data: &PreparedData,
    accuracy: &[ModelAccuracy],
    faults: &[ModelCurve],
    scale_points: &[ScalePoint],
) -> Vec<TargetCheck> {
    let cells = data.geometry.rows * data.geometry.cols;
    let mut checks: Vec<TargetCheck> = data
        .nca_models()
        .iter()
        .zip(accuracy)
        .map(|(m, a)| {
            TargetCheck::at_most(
                format!("{} mean error (mm)", m.label()),
                a.accuracy.summary.mean,
                targets::NCA_MEAN_MM,
            )
        })
        .collect();
    for p in scale_points {
        checks.push(TargetCheck::at_most(
            format!("scalability {0}x{0} mean error (tiles)", p.size),
            p.error_tiles.mean,
            targets::SCALABILITY_TILES,
        ));
    }
    for (i, m) in data.nca_models().iter().enumerate() {
        let idx = faults.iter().position(|c| c.model == *m && c.curve.kind == "zeroed").unwrap_or(i);
        if let Some(v) = faults.get(idx).and_then(mean_at_3_faults) {
            checks.push(TargetCheck::at_most(
                format!("{} with 3 of {cells} readings zeroed (mm)", m.label()),
                v,
                targets::FAULTS_3_MM,
            ));
        }
    }
    checks
}
