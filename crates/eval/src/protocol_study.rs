//! The training-protocol study: the paper's protocol, each departure of the improved one on
//! its own (an ablation), and the improved protocol, each trained with several seeds and
//! scored on two data sets, so that what the improved protocol keeps is measured, not assumed.
//!
//! The data: the board twin's paper-sized data set ([`GenerateOptions::paper`]) split 50/50 by
//! placement (train on one half, score on the other: "twin"), and a second set made by another
//! twin ([`other_twin_parameters`], another seed) with the paper's nine objects and four that
//! are not in the training set ([`SECOND_SET_EXTRA_OBJECTS`]), scored whole ("other twin").
//! Both use the calibrated readings. Every model is scored by the accuracy protocol (each
//! sample's step count drawn from the model's range, its fire rate), on every test sample.
//!
//! `cargo run --release -p ncasense-eval --example training_protocols` runs it and prints the
//! table the README shows.

use std::time::Instant;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::experiments::protocols::{accuracy, ExperimentError, SampleSet};
use crate::experiments::stats::Summary;
use crate::experiments::EngineNca;
use ncasense_board::objects::{catalogue_object, paper_objects};
use ncasense_board::TwinParameters;
use ncasense_data::generate::{generate, GenerateOptions};
use ncasense_data::{Dataset, DatasetError, ReadingKind};
use ncasense_engine::{EngineError, LossKind};
use ncasense_model::NcaConfig;
use ncasense_train::{
    train_with_plan, FaultRates, LrSchedule, TrainConfig, TrainError, TrainPlan, TrainProtocol, TrainingData,
};

/// Objects of the second data set that the training set does not have.
pub const SECOND_SET_EXTRA_OBJECTS: [&str; 4] = ["O", "I", "pentagon", "ring"];

/// Why the study could not run.
#[derive(Debug, thiserror::Error)]
pub enum StudyError {
    /// A data set could not be generated or split.
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    /// Training failed.
    #[error("training candidate {candidate:?}, seed {seed}: {source}")]
    Train {
        /// The candidate.
        candidate: String,
        /// The seed.
        seed: u64,
        /// Why.
        source: TrainError,
    },
    /// The engine refused a trained model.
    #[error(transparent)]
    Engine(#[from] EngineError),
    /// Scoring refused a set.
    #[error(transparent)]
    Experiment(#[from] ExperimentError),
    /// A setting outside its range.
    #[error("protocol study setting {name} = {value}; accepted: {range}")]
    Setting {
        /// The setting.
        name: &'static str,
        /// Its value.
        value: String,
        /// What is accepted.
        range: String,
    },
}

/// One training recipe of the study.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Candidate {
    /// Its name in the table.
    pub name: String,
    /// What differs from the paper's protocol.
    pub change: String,
    /// The plan (its seed is replaced by each run's).
    pub plan: TrainPlan,
}

/// The paper's protocol, each candidate departure alone, the compositions that led to the
/// improved protocol (`ema-distance`, `ema-distance-lr2`, `reset30`), a combination of three,
/// changes tried on top of `reset30` (`reset30-*`: the improved protocol is `reset30-dead10`),
/// and the improved protocol itself.
pub fn candidates() -> Vec<Candidate> {
    let paper = TrainProtocol::Paper.plan(0);
    let improved = TrainProtocol::Improved.plan(0);
    // The improved protocol without its dead agents (the improved protocol before them).
    let reset30 = TrainPlan { config: TrainConfig { faults: FaultRates::none(), ..improved.config }, ..improved };
    let with = |name: &str, change: &str, f: &dyn Fn(&mut TrainPlan)| {
        let mut plan = paper;
        f(&mut plan);
        Candidate { name: name.into(), change: change.into(), plan }
    };
    let on_reset30 = |name: &str, change: &str, f: &dyn Fn(&mut TrainPlan)| {
        let mut plan = reset30;
        f(&mut plan);
        Candidate { name: name.into(), change: change.into(), plan }
    };
    vec![
        with("paper", "the paper's protocol (5000 steps, batch 10, lr 1e-3 constant, last weights)", &|_| {}),
        with("scale", "readings / (95th percentile of the training split's positive readings)", &|p| {
            p.reading_scale_target = Some(1.0)
        }),
        with("cosine", "learning rate: 500 warm-up steps, cosine decay to 5 %", &|p| {
            p.config.schedule = LrSchedule::WarmupCosine { warmup_steps: 500, final_fraction: 0.05 }
        }),
        with("ema", "keep the moving average of the weights (decay 0.999)", &|p| p.config.ema_decay = Some(0.999)),
        with("ema9995", "keep the moving average of the weights (decay 0.9995)", &|p| {
            p.config.ema_decay = Some(0.9995)
        }),
        with("batch20", "batch 20 instead of 10", &|p| p.config.batch_size = 20),
        with("steps12k", "12000 steps instead of 5000", &|p| p.config.steps = 12_000),
        with("ema-distance", "ema + loss: mean distance to the centre instead of mean squared error", &|p| {
            p.config.ema_decay = Some(0.999);
            p.config.loss = LossKind::MeanDistance;
        }),
        with("ema-distance-lr2", "ema-distance + learning rate 2e-3 instead of 1e-3", &|p| {
            p.config.ema_decay = Some(0.999);
            p.config.loss = LossKind::MeanDistance;
            p.config.adam.learning_rate = 2e-3;
        }),
        with("combined", "cosine + ema + steps12k together", &|p| {
            p.config.schedule = LrSchedule::WarmupCosine { warmup_steps: 500, final_fraction: 0.05 };
            p.config.ema_decay = Some(0.999);
            p.config.steps = 12_000;
        }),
        on_reset30("reset30", "ema-distance-lr2 + 30 % of each batch reset instead of 15 %", &|_| {}),
        on_reset30("reset30-steps7k", "reset30 with 7000 steps", &|p| p.config.steps = 7000),
        on_reset30("reset30-batch20", "reset30 with batch 20", &|p| p.config.batch_size = 20),
        on_reset30("reset30-reset50", "reset30 with 50 % resets", &|p| p.config.reset_fraction = 0.5),
        on_reset30("reset30-lr3", "reset30 with learning rate 3e-3", &|p| p.config.adam.learning_rate = 3e-3),
        on_reset30("reset30-cosine", "reset30 with 250 warm-up steps and cosine decay to 10 %", &|p| {
            p.config.schedule = LrSchedule::WarmupCosine { warmup_steps: 250, final_fraction: 0.1 }
        }),
        on_reset30("reset30-ema9995", "reset30 with weight-average decay 0.9995", &|p| {
            p.config.ema_decay = Some(0.9995)
        }),
        on_reset30("reset30-drop5", "reset30 with 5 % of neighbour messages dropped in training", &|p| {
            p.config.faults.drop = 0.05
        }),
        on_reset30("reset30-zeroed10", "reset30 with 10 % of readings zeroed in training", &|p| {
            p.config.faults.zeroed = 0.1
        }),
        on_reset30("reset30-dead5", "reset30 with 5 % of agents dead in training", &|p| p.config.faults.dead = 0.05),
        on_reset30("reset30-dead10", "reset30 with 10 % of agents dead in training", &|p| p.config.faults.dead = 0.1),
        on_reset30("reset30-dead20", "reset30 with 20 % of agents dead in training", &|p| p.config.faults.dead = 0.2),
        on_reset30("reset30-dead10-drop5", "reset30 with 10 % dead agents and 5 % dropped messages", &|p| {
            p.config.faults.dead = 0.1;
            p.config.faults.drop = 0.05
        }),
        on_reset30("reset30-dead20-drop5", "reset30 with 20 % dead agents and 5 % dropped messages", &|p| {
            p.config.faults.dead = 0.2;
            p.config.faults.drop = 0.05
        }),
        Candidate {
            name: "improved".into(),
            change: "the improved protocol (`TrainProtocol::Improved`)".into(),
            plan: improved,
        },
    ]
}

/// The second set's twin: a different board build (stiffer foam, more crosstalk, weaker and
/// more spread coils, more noise and seating spread than [`TwinParameters::default`]).
pub fn other_twin_parameters() -> TwinParameters {
    let d = TwinParameters::default();
    TwinParameters {
        crosstalk_edge: d.crosstalk_edge * 1.5,
        crosstalk_diagonal: d.crosstalk_diagonal * 1.5,
        saturation_n: d.saturation_n * 0.9,
        sensitivity_per_n: d.sensitivity_per_n * 0.85,
        sensitivity_sd: d.sensitivity_sd * 1.5,
        noise_codes: d.noise_codes * 1.5,
        seating_gain_sd: d.seating_gain_sd * 1.5,
        ..d
    }
}

/// How the study runs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StudySettings {
    /// Training seeds (5).
    pub seeds: Vec<u64>,
    /// Seed of the twin data set and its split (1).
    pub data_seed: u64,
    /// Placements of the twin set (1 = the paper's 887).
    pub placements_scale: f64,
    /// Placements of the second set, per object, relative to the paper's rule (0.3).
    pub second_placements_scale: f64,
    /// Training steps of every candidate are multiplied by this (1; smaller for a smoke run).
    pub steps_scale: f64,
    /// Candidates to run, by name (empty: all of [`candidates`]).
    pub only: Vec<String>,
}

impl Default for StudySettings {
    fn default() -> Self {
        StudySettings {
            seeds: vec![1, 2, 3, 4, 5],
            data_seed: 1,
            placements_scale: 1.0,
            second_placements_scale: 0.3,
            steps_scale: 1.0,
            only: Vec::new(),
        }
    }
}

/// One trained model's figures.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Run {
    /// Training seed.
    pub seed: u64,
    /// Mean error on the twin's test half, mm.
    pub twin_mm: f64,
    /// Mean error on the second set, mm.
    pub other_mm: f64,
    /// Training wall time, s (two runs at a time on a shared machine).
    pub train_s: f64,
}

/// One candidate over every seed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CandidateResult {
    /// The candidate.
    pub candidate: Candidate,
    /// One per seed.
    pub runs: Vec<Run>,
}

impl CandidateResult {
    /// Summary over seeds of the twin means.
    pub fn twin(&self) -> Summary {
        Summary::of(&self.runs.iter().map(|r| r.twin_mm).collect::<Vec<_>>())
    }
    /// Summary over seeds of the second set's means.
    pub fn other(&self) -> Summary {
        Summary::of(&self.runs.iter().map(|r| r.other_mm).collect::<Vec<_>>())
    }
    /// Median training time over seeds, s.
    pub fn train_s(&self) -> f64 {
        Summary::of(&self.runs.iter().map(|r| r.train_s).collect::<Vec<_>>()).median
    }
}

/// Everything the study measured.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StudyResults {
    /// The settings.
    pub settings: StudySettings,
    /// Training samples, twin test samples, second-set samples.
    pub samples: [usize; 3],
    /// One per candidate, in [`candidates`] order.
    pub results: Vec<CandidateResult>,
}

fn set_of(d: &Dataset) -> TrainingData {
    TrainingData::from(d.training_arrays(ReadingKind::Calibrated, None))
}

/// The study's three sample sets: training, twin test, second set.
pub fn study_data(settings: &StudySettings) -> Result<[TrainingData; 3], StudyError> {
    let s = settings.data_seed;
    let twin = generate(&GenerateOptions { placements_scale: settings.placements_scale, ..GenerateOptions::paper(s) })?;
    let (train, test) = twin.dataset.split_by_placement(0.5, s)?;
    let mut objects = paper_objects();
    for name in SECOND_SET_EXTRA_OBJECTS {
        objects.extend(catalogue_object(name));
    }
    let other_seed = s.wrapping_add(1000);
    let other = generate(&GenerateOptions {
        params: other_twin_parameters(),
        objects,
        placements_scale: settings.second_placements_scale,
        ..GenerateOptions::paper(other_seed)
    })?;
    Ok([set_of(&train), set_of(&test), set_of(&other.dataset)])
}

fn mean_error(model: &ncasense_model::NcaModel, set: &SampleSet, seed: u64) -> Result<f64, StudyError> {
    let nca = EngineNca::new(model, set.rows, set.cols)?;
    let indices: Vec<usize> = (0..set.len()).collect();
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed);
    Ok(accuracy(&nca, set, &indices, model.config.pitch, &mut rng)?.summary.mean)
}

/// Run the study: every chosen candidate with every seed, all runs two at a time (rayon);
/// `progress` hears of the data and of each finished run.
pub fn run_study(settings: &StudySettings, progress: &(dyn Fn(&str) + Sync)) -> Result<StudyResults, StudyError> {
    if settings.seeds.is_empty() {
        return Err(StudyError::Setting { name: "seeds", value: "[]".into(), range: "at least one seed".into() });
    }
    if !(settings.steps_scale > 0.0 && settings.steps_scale <= 10.0) {
        return Err(StudyError::Setting {
            name: "steps_scale",
            value: settings.steps_scale.to_string(),
            range: "0 < steps_scale <= 10".into(),
        });
    }
    let all = candidates();
    if let Some(bad) = settings.only.iter().find(|n| !all.iter().any(|c| &c.name == *n)) {
        let names = all.iter().map(|c| c.name.as_str()).collect::<Vec<_>>().join(", ");
        return Err(StudyError::Setting { name: "only", value: bad.clone(), range: names });
    }
    let chosen: Vec<Candidate> =
        all.into_iter().filter(|c| settings.only.is_empty() || settings.only.contains(&c.name)).collect();
    let [train, test, other] = study_data(settings)?;
    progress(&format!(
        "data: {} training samples, {} twin test samples, {} second-set samples",
        train.len(),
        test.len(),
        other.len()
    ));
    let jobs: Vec<(usize, u64)> = (0..chosen.len()).flat_map(|c| settings.seeds.iter().map(move |&s| (c, s))).collect();
    let runs: Result<Vec<(usize, Run)>, StudyError> = jobs
        .par_iter()
        .with_max_len(1)
        .map(|&(ci, seed)| {
            let c = &chosen[ci];
            let mut plan = c.plan;
            plan.config.seed = seed;
            plan.config.steps = ((plan.config.steps as f64 * settings.steps_scale).round() as usize).max(1);
            let t0 = Instant::now();
            let trained = train_with_plan(NcaConfig::paper_absolute(), &plan, &train, |_| {})
                .map_err(|source| StudyError::Train { candidate: c.name.clone(), seed, source })?;
            let train_s = t0.elapsed().as_secs_f64();
            let run = Run {
                seed,
                twin_mm: mean_error(&trained.model, &test, seed)?,
                other_mm: mean_error(&trained.model, &other, seed)?,
                train_s,
            };
            progress(&format!(
                "{} seed {seed}: twin {:.3} mm, other twin {:.3} mm, trained in {:.1} s",
                c.name, run.twin_mm, run.other_mm, run.train_s
            ));
            Ok((ci, run))
        })
        .collect();
    let runs = runs?;
    let results = chosen
        .iter()
        .enumerate()
        .map(|(ci, c)| CandidateResult {
            candidate: c.clone(),
            runs: runs.iter().filter(|(i, _)| *i == ci).map(|(_, r)| r.clone()).collect(),
        })
        .collect();
    Ok(StudyResults { settings: settings.clone(), samples: [train.len(), test.len(), other.len()], results })
}

impl StudyResults {
    /// The table: per candidate, mean / median / sd over seeds of each set's mean error, the
    /// change against `paper` (when it ran), and the median training time.
    pub fn to_markdown(&self) -> String {
        let paper = self.results.iter().find(|r| r.candidate.name == "paper").map(|r| (r.twin().mean, r.other().mean));
        let vs = |x: f64, base: Option<f64>| match base {
            Some(b) if b > 0.0 => format!("{:+.0} %", 100.0 * (x - b) / b),
            _ => "".to_string(),
        };
        let mut s = String::from(
            "| candidate | change | twin mean / median / sd (mm) | vs paper | other twin mean / median / sd (mm) | vs paper | train s |\n|---|---|---|---|---|---|---|\n",
        );
        for r in &self.results {
            let (t, o) = (r.twin(), r.other());
            s.push_str(&format!(
                "| {} | {} | {:.2} / {:.2} / {:.2} | {} | {:.2} / {:.2} / {:.2} | {} | {:.1} |\n",
                r.candidate.name,
                r.candidate.change,
                t.mean,
                t.median,
                t.sd,
                vs(t.mean, paper.map(|p| p.0)),
                o.mean,
                o.median,
                o.sd,
                vs(o.mean, paper.map(|p| p.1)),
                r.train_s()
            ));
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every candidate has its own name, `paper` and `improved` are the protocols themselves,
    /// and the improved protocol is `reset30` with its dead agents (`reset30-dead10`).
    #[test]
    fn the_candidates_are_named_once_and_the_improved_protocol_is_reset30_with_dead_agents() {
        let all = candidates();
        let plan = |n: &str| all.iter().find(|c| c.name == n).unwrap_or_else(|| panic!("{n}")).plan;
        for (i, c) in all.iter().enumerate() {
            assert!(all[..i].iter().all(|d| d.name != c.name), "{} twice", c.name);
        }
        assert_eq!(plan("paper"), TrainProtocol::Paper.plan(0));
        assert_eq!(plan("improved"), TrainProtocol::Improved.plan(0));
        assert_eq!(plan("reset30-dead10").config, plan("improved").config);
        assert!(plan("reset30").config.faults.is_none() && !plan("improved").config.faults.is_none());
        let e = run_study(&StudySettings { only: vec!["improved-dead10".into()], ..Default::default() }, &|_| {});
        assert!(e.unwrap_err().to_string().contains("reset30-dead10"), "the accepted names are listed");
    }
}
