//! The whole evaluation of the paper in one call: generate the twin's data set, split it by
//! placement, train the four models (NCA and CNN, calibrated and uncalibrated) and the
//! scalability NCA, run every protocol on the test split, and collect every number.
//!
//! [`reproduce`] reports its progress through [`Progress`] (the CLI draws a bar per stage) and
//! returns the [`ReproduceResults`] plus the animation of one test sample; the report module
//! writes them out. Every stage derives its seed from the master seed, so a run is repeatable.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::engine_predictor::EngineNca;
use super::faults::{FaultKind, NoiseKind};
use super::predictor::{NcaPredictor, Predictor};
use super::protocols::{self, all_fault_counts, pick_samples, ExperimentError, SampleSet};
use super::scalability::{run_contact_sample, scalability, ScaleMode, ScaleSettings};
use super::stats::{self, mann_whitney_u, welch_t};
use crate::report::animation::SampleAnimation;
use crate::report::results::{
    targets, Architecture, DataKind, DataSummary, ModelAccuracy, ModelConvergence, ModelCurve, ModelId,
    ReproduceResults, ReproduceSettings, Significance, TargetCheck,
};
use ncasense_baseline::{cnn_train_step_ms, CnnModel};
use ncasense_data::{generate, Dataset, GenerateOptions, ReadingKind};
use ncasense_model::{NcaConfig, NcaModel};
use ncasense_train::scalability::scalability_data;
use ncasense_train::scalability::ScalabilityConfig;
use ncasense_train::TrainingData;

mod stages;

use stages::{best_of_restarts, run_name, sample_set, train_baseline, train_nca, Stage};
pub use stages::{reading_scale, stage_seed, tetromino_on_board, Progress, Silent};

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
/// (in [`ModelId::all`] order per architecture: calibrated, uncalibrated).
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
}

/// Run everything (see the module docs).
pub fn reproduce(settings: &ReproduceSettings, progress: &mut dyn Progress) -> Result<Reproduction, ReproduceError> {
    settings.check()?;
    let seed = settings.seed;
    let mut stage = Stage { progress, timings: Vec::new(), started: None };

    // 1. Data.
    stage.start("data set (board twin)", 2);
    let opts = GenerateOptions {
        placements_scale: settings.placements_scale,
        samples_per_placement: settings.samples_per_placement,
        ..if settings.quick {
            GenerateOptions::quick(stage_seed(seed, 10))
        } else {
            GenerateOptions::paper(stage_seed(seed, 10))
        }
    };
    let generated = generate(&opts)?;
    stage.progress.advance(1, "split by placement");
    let (train, test) = generated.dataset.split_by_placement(0.5, stage_seed(seed, 11))?;
    let parents = |d: &Dataset| -> Vec<u32> { d.info.placements.iter().filter_map(|p| p.parent_id).collect() };
    let (tp, sp) = (parents(&train), parents(&test));
    // (The validation placements, if any, are a subset of the training side.)
    let shared = tp.iter().filter(|p| sp.contains(p)).count();
    let kinds = [(DataKind::Calibrated, ReadingKind::Calibrated), (DataKind::Uncalibrated, ReadingKind::Uncalibrated)];
    // With restarts, a tenth of the training placements is held out to choose among them.
    let (fit, val) = if settings.restarts > 1 {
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
    let geometry = generated.dataset.info.geometry;
    let pitch = geometry.pitch as f32;
    let scales: Vec<f64> = test_sets.iter().map(reading_scale).collect();
    let data = DataSummary {
        source: format!(
            "board twin, {} objects, {} placements x {} samples (seed {})",
            generated.dataset.info.objects.len(),
            generated.dataset.info.placements.len(),
            settings.samples_per_placement,
            opts.seed
        ),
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
        units: vec![
            (DataKind::Calibrated, generated.dataset.info.calibrated_unit.clone()),
            (DataKind::Uncalibrated, generated.dataset.info.uncalibrated_unit.clone()),
        ],
    };
    stage.progress.advance(1, "");
    stage.done(&format!(
        "{} train / {} test samples, {} shared placements",
        data.train_samples, data.test_samples, shared
    ));

    // 2. Training: `restarts` runs per model (seeds differ), the one with the lowest error on
    // the validation placements (held out of the training split) is kept.
    let mut training = Vec::new();
    let mut val_rng = ChaCha8Rng::seed_from_u64(stage_seed(seed, 19));
    let val_indices =
        val_sets.first().map(|v| pick_samples(v.len(), 500.min(v.len()), &mut val_rng)).unwrap_or_default();
    let mut ncas = Vec::new();
    for (i, (k, set)) in kinds.iter().zip(&train_sets).enumerate() {
        let td = TrainingData::new(set.rows, set.cols, set.readings.clone(), set.targets.clone())
            .map_err(ncasense_train::TrainError::from)?;
        let id = ModelId { architecture: Architecture::Nca, data: k.0 };
        let mut config = NcaConfig::paper_absolute();
        config.pitch = pitch;
        let m = best_of_restarts(settings.restarts, &mut training, |r| {
            let name = run_name(&id.label(), settings.restarts, r);
            let run_seed = stage_seed(seed, 20 + i as u64 + 100 * r as u64);
            let (m, mut s) = train_nca(&name, config, &td, settings.nca_train_steps, run_seed, &mut stage)?;
            if let Some(v) = val_sets.get(i) {
                let p = EngineNca::new(&m, geometry.rows, geometry.cols)?;
                s.validation_error = Some(protocols::accuracy(&p, v, &val_indices, pitch, &mut val_rng)?.summary.mean);
            }
            Ok((m, s))
        })?;
        ncas.push(m);
    }
    let mut cnns = Vec::new();
    for (i, (k, set)) in kinds.iter().zip(&train_sets).enumerate() {
        let id = ModelId { architecture: Architecture::Cnn, data: k.0 };
        let m = best_of_restarts(settings.restarts, &mut training, |r| {
            let name = run_name(&id.label(), settings.restarts, r);
            let run_seed = stage_seed(seed, 30 + i as u64 + 100 * r as u64);
            let (m, mut s) = train_baseline(&name, set, settings.cnn_train_steps, run_seed, &mut stage)?;
            if let Some(v) = val_sets.get(i) {
                s.validation_error = Some(protocols::accuracy(&m, v, &val_indices, pitch, &mut val_rng)?.summary.mean);
            }
            Ok((m, s))
        })?;
        cnns.push(m);
    }
    let scale_data =
        scalability_data(&ScalabilityConfig { seed: stage_seed(seed, 40), ..ScalabilityConfig::default() });
    // The scalability model: the same restarts, chosen on fresh 8x8 tetrominoes.
    let scale_model = best_of_restarts(settings.restarts, &mut training, |r| {
        let name = run_name("NCA scalability (8x8 tetrominoes)", settings.restarts, r);
        let run_seed = stage_seed(seed, 41 + 100 * r as u64);
        let (m, mut s) = train_nca(
            &name,
            NcaConfig::paper_relative(),
            &scale_data,
            settings.scale_train_steps,
            run_seed,
            &mut stage,
        )?;
        if settings.restarts > 1 {
            let mut vr = ChaCha8Rng::seed_from_u64(stage_seed(seed, 42));
            let errs: Vec<f64> = (0..200)
                .map(|_| {
                    let sample = tetromino_on_board(8, &mut vr);
                    let t = m.config.steps.sample(&mut vr);
                    run_contact_sample(&m, &sample, ScaleMode::Window, t, t, settings.agree_threshold, &mut vr).error
                })
                .collect();
            s.validation_error = Some(stats::mean(&errs));
        }
        Ok((m, s))
    })?;

    // Predictors, in ModelId::all() order.
    let engines: Vec<EngineNca<'_>> =
        ncas.iter().map(|m| EngineNca::new(m, geometry.rows, geometry.cols)).collect::<Result<_, _>>()?;
    let models = ModelId::all();
    let predictor = |m: &ModelId| -> (&dyn Predictor, usize) {
        let i = match m.data {
            DataKind::Calibrated => 0,
            DataKind::Uncalibrated => 1,
        };
        match m.architecture {
            Architecture::Nca => (&engines[i], i),
            Architecture::Cnn => (&cnns[i], i),
        }
    };

    // 3. Accuracy on the same test samples for every model.
    stage.start("accuracy", models.len() as u64);
    let mut rng = ChaCha8Rng::seed_from_u64(stage_seed(seed, 50));
    let indices = pick_samples(test_sets[0].len(), settings.accuracy_samples, &mut rng);
    let mut accuracy = Vec::new();
    for m in &models {
        let (p, i) = predictor(m);
        let a = protocols::accuracy(p, &test_sets[i], &indices, pitch, &mut rng)?;
        stage.progress.advance(1, &format!("{}: {:.2} mm", m.label(), a.summary.mean));
        accuracy.push(ModelAccuracy { model: *m, accuracy: a });
    }
    let significance = Significance {
        mann_whitney: mann_whitney_u(&accuracy[0].accuracy.errors, &accuracy[1].accuracy.errors),
        welch: welch_t(&accuracy[0].accuracy.errors, &accuracy[1].accuracy.errors),
    };
    stage.done(&format!(
        "NCA {:.2} / {:.2} mm, CNN {:.2} / {:.2} mm",
        accuracy[0].accuracy.summary.mean,
        accuracy[1].accuracy.summary.mean,
        accuracy[2].accuracy.summary.mean,
        accuracy[3].accuracy.summary.mean
    ));

    // 4. Faults.
    let cells = geometry.rows * geometry.cols;
    let ks = all_fault_counts(cells);
    let fault_kinds = |scale: f64| {
        [
            FaultKind::Zeroed,
            FaultKind::Stuck { value: (settings.stuck_fraction as f64 * scale) as f32 },
            FaultKind::Drift { offset: (settings.drift_fraction as f64 * scale) as f32 },
            FaultKind::DeadAgent,
        ]
    };
    let jobs: Vec<(ModelId, FaultKind)> = models
        .iter()
        .flat_map(|m| {
            let i = predictor(m).1;
            let all = fault_kinds(scales[i]);
            let n = if m.architecture == Architecture::Nca { all.len() } else { 1 };
            all.into_iter().take(n).map(move |k| (*m, k))
        })
        .collect();
    stage.start("fault tolerance", jobs.len() as u64);
    let mut rng = ChaCha8Rng::seed_from_u64(stage_seed(seed, 60));
    let mut faults = Vec::new();
    for (m, kind) in jobs {
        let (p, i) = predictor(&m);
        let curve = protocols::fault_curve(p, &test_sets[i], kind, &ks, settings.trials, &mut rng)?;
        stage.progress.advance(1, &format!("{} {}", m.label(), kind.name()));
        faults.push(ModelCurve { model: m, curve });
    }
    let at3 = |m: usize| faults[m].curve.points.iter().find(|p| p.level == 3.0).map(|p| p.summary.mean);
    stage.done(&format!("NCA calibrated at 3 faults: {:.2} mm", at3(0).unwrap_or(f64::NAN)));

    // 5. Noise.
    stage.start("noise tolerance", 2 * models.len() as u64);
    let mut rng = ChaCha8Rng::seed_from_u64(stage_seed(seed, 70));
    let mut noise = Vec::new();
    for m in &models {
        let (p, i) = predictor(m);
        let c = protocols::noise_curve(
            p,
            &test_sets[i],
            NoiseKind::Multiplicative,
            &settings.noise_levels,
            settings.trials,
            &mut rng,
        )?;
        noise.push(ModelCurve { model: *m, curve: c });
        stage.progress.advance(1, &format!("{} multiplicative", m.label()));
        let sigmas: Vec<f32> =
            settings.additive_noise_fractions.iter().map(|f| (*f as f64 * scales[i]) as f32).collect();
        let mut c = protocols::noise_curve(p, &test_sets[i], NoiseKind::Additive, &sigmas, settings.trials, &mut rng)?;
        // Record the levels as fractions of the reading scale, comparable across data kinds.
        for (pt, f) in c.points.iter_mut().zip(&settings.additive_noise_fractions) {
            pt.level = *f as f64;
        }
        c.detail = format!("r + N(0,1) * fraction * {:.4} (the reading scale)", scales[i]);
        noise.push(ModelCurve { model: *m, curve: c });
        stage.progress.advance(1, &format!("{} additive", m.label()));
    }
    stage.done("");

    // 6. Scalability.
    let scale_settings = ScaleSettings {
        sizes: settings.scale_sizes.clone(),
        samples: settings.scale_samples,
        agree_threshold: settings.agree_threshold,
        max_steps: settings.max_steps,
        dense_up_to: 100,
    };
    stage.start("scalability", scale_settings.sizes.len() as u64);
    let mut rng = ChaCha8Rng::seed_from_u64(stage_seed(seed, 80));
    let progress = &mut *stage.progress;
    let scale_points = scalability(&scale_model, &scale_settings, tetromino_on_board, &mut rng, |n| {
        progress.advance(1, &format!("{n}x{n}"))
    });
    let worst = scale_points.iter().map(|p| p.error_tiles.mean).fold(0.0, f64::max);
    stage.done(&format!("worst mean error {worst:.3} tiles"));

    // 7. Convergence and the animation.
    stage.start("convergence", 3);
    let mut rng = ChaCha8Rng::seed_from_u64(stage_seed(seed, 90));
    let conv_idx = pick_samples(test_sets[0].len(), settings.convergence_samples, &mut rng);
    let mut convergence = Vec::new();
    for (i, m) in models.iter().take(2).enumerate() {
        let nca = NcaPredictor::new(&ncas[i], geometry.rows, geometry.cols);
        let points = protocols::convergence(&nca, &test_sets[i], &conv_idx, settings.max_steps, &mut rng)?;
        convergence.push(ModelConvergence { model: *m, points });
        stage.progress.advance(1, &m.label());
    }
    let sample = conv_idx[0];
    let nca = NcaPredictor::new(&ncas[0], geometry.rows, geometry.cols);
    let reading = test_sets[0].reading(sample).to_vec();
    let frames = nca.trajectory(&reading, None, ncas[0].config.steps.max - 1, &mut rng);
    let means = frames.iter().map(|f| nca.global_estimate(f, &reading, None)).collect();
    let animation = SampleAnimation {
        rows: geometry.rows,
        cols: geometry.cols,
        pitch,
        coil: geometry.coil_size as f32,
        reading,
        frames,
        means,
        truth: test_sets[0].targets[sample],
        title: "NCA calibrated".into(),
    };
    stage.progress.advance(1, "animation");
    stage.done("");

    // 8. Timing of the CNN step.
    stage.start("CNN step timing", 1);
    let step_ms = cnn_train_step_ms(if settings.quick { 100 } else { 500 });
    stage.progress.advance(1, "");
    stage.done(&format!("{step_ms:.3} ms per step"));

    let mut checks = vec![
        TargetCheck::at_most("NCA calibrated mean error (mm)", accuracy[0].accuracy.summary.mean, targets::NCA_MEAN_MM),
        TargetCheck::at_most(
            "NCA uncalibrated mean error (mm)",
            accuracy[1].accuracy.summary.mean,
            targets::NCA_MEAN_MM,
        ),
    ];
    for p in &scale_points {
        checks.push(TargetCheck::at_most(
            format!("scalability {0}x{0} mean error (tiles)", p.size),
            p.error_tiles.mean,
            targets::SCALABILITY_TILES,
        ));
    }
    for (i, m) in models.iter().take(2).enumerate() {
        let idx = faults.iter().position(|c| c.model == *m && c.curve.kind == "zeroed").unwrap_or(i);
        if let Some(v) = at3(idx) {
            checks.push(TargetCheck::at_most(
                format!("{} with 3 of {cells} readings zeroed (mm)", m.label()),
                v,
                targets::FAULTS_3_MM,
            ));
        }
    }
    let results = ReproduceResults {
        settings: settings.clone(),
        timings: stage.timings,
        data,
        training,
        accuracy,
        significance,
        faults,
        noise,
        scalability: scale_points,
        convergence,
        targets: checks,
        cnn_train_step_ms: step_ms,
    };
    Ok(Reproduction { results, animation, ncas, cnns, scale_model })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The whole pipeline on the tiny configuration, report included: every stage runs, the
    /// split does not leak, every number the report needs is there.
    #[test]
    fn tiny_pipeline_runs_end_to_end() {
        let settings = ReproduceSettings::tiny(3);
        let run = reproduce(&settings, &mut Silent).unwrap();
        let r = &run.results;
        assert_eq!((run.ncas.len(), run.cnns.len()), (2, 2));
        assert_eq!(r.data.shared_placements, 0, "no placement in both splits");
        assert!(r.data.train_samples > 0 && r.data.test_samples > 0);
        assert!(r.data.validation_samples > 0, "restarts hold out validation placements");
        assert_eq!(r.training.len(), 2 * 5, "two runs of each of the four models and of the scalability model");
        assert_eq!(r.training.iter().filter(|t| t.selected).count(), 5, "one run kept per model");
        assert_eq!(r.accuracy.len(), 4);
        assert!(r.accuracy.iter().all(|a| a.accuracy.errors.len() == settings.accuracy_samples));
        assert!(r.accuracy.iter().all(|a| a.accuracy.summary.mean.is_finite()));
        // 4 fault kinds for each NCA, zeroed readings for each CNN, every k from 0 to 16.
        assert_eq!(r.faults.len(), 4 + 4 + 1 + 1);
        assert!(r.faults.iter().all(|c| c.curve.points.len() == 17));
        assert_eq!(r.noise.len(), 8);
        assert_eq!(r.scalability.len(), settings.scale_sizes.len());
        assert_eq!(r.scalability[2].mode, crate::experiments::ScaleMode::Window);
        assert_eq!(r.convergence.len(), 2);
        assert_eq!(r.convergence[0].points.len(), settings.max_steps + 1);
        assert!(r.significance.mann_whitney.p_value >= 0.0 && r.significance.mann_whitney.p_value <= 1.0);
        let names: Vec<&str> = r.timings.iter().map(|t| t.stage.as_str()).collect();
        assert!(names.contains(&"accuracy") && names.contains(&"scalability"));
        let dir = std::env::temp_dir().join(format!("ncasense-reproduce-{}", std::process::id()));
        crate::report::write_report(r, &dir, Some(&run.animation)).unwrap();
        let md = std::fs::read_to_string(dir.join("report.md")).unwrap();
        for needle in ["## Targets", "7.19", "12.7", "accuracy_histogram.png", "sample_run.gif", "Mann–Whitney"] {
            assert!(md.contains(needle), "report.md lacks {needle}");
        }
        for f in ["results.json", "models_boxplot.svg", "faults_zeroed.png", "scalability.png", "convergence.png"] {
            assert!(dir.join(f).exists(), "{f} written");
        }
        // results.json is plain JSON (a value that is not a number, e.g. the sd of one value, is null).
        let back: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("results.json")).unwrap()).unwrap();
        assert_eq!(back["accuracy"].as_array().unwrap().len(), 4);
        assert!(back["accuracy"][0]["accuracy"]["summary"]["mean"].is_f64());
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn bad_settings_are_named() {
        let mut s = ReproduceSettings::tiny(1);
        s.max_steps = 10;
        let err = reproduce(&s, &mut Silent).unwrap_err();
        assert!(err.to_string().contains("max_steps = 10"), "{err}");
    }
}
