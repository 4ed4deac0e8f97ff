//! Training protocols: the paper's ([`TrainProtocol::Paper`], exactly what the pool trainer
//! always did) and an improved one ([`TrainProtocol::Improved`]: the paper's with a moving
//! average of the weights, the mean-distance loss, a higher learning rate, more resets and a
//! tenth of the agents dead in each training sample), chosen from candidate departures each
//! measured against the paper's (`cargo run --release -p ncasense-eval --example training_protocols`;
//! the table is in the README).
//!
//! A plan may also scale the readings ([`TrainPlan::reading_scale_target`]): divide every
//! reading by one constant taken from the training split (the 95th percentile of its positive
//! readings, [`reading_scale`]), so the network sees readings of order 1 whatever their unit.
//! The improved protocol does not: on the twin it trained worse than the readings as recorded
//! (the README's ablation), so it stays a measured option. The sensor channel enters the
//! rule only through the perception filters, which are linear, and the first layer, so after
//! training the constant is folded into the first layer's sensor columns
//! ([`fold_reading_divisor`]): the saved model takes the readings as recorded and every
//! consumer (`infer`, `live`, `swarm`, `export`, the int8 quantizer, whose per-feature scales
//! absorb the change) runs it unchanged. The divisor is recorded in the model file's metadata
//! ([`Trained::metadata`], key `ncasense_reading_divisor`) for provenance only.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use super::adam::AdamConfig;
use super::curve::LossCurve;
use super::data::TrainingData;
use super::faults::FaultRates;
use super::pool::{PoolTrainer, StepReport, TrainConfig, TrainError};
use ncasense_agent::FILTERS_PER_CHANNEL;
use ncasense_engine::LossKind;
use ncasense_model::{NcaConfig, NcaModel};

/// Which training protocol to follow.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "kebab-case")]
pub enum TrainProtocol {
    /// The paper's: readings as recorded, 5000 steps, batch 10, constant learning rate
    /// 1e-3, the last weights kept.
    Paper,
    /// The paper's protocol with five departures, each measured in the README's study: the
    /// weights kept are an exponential moving average of the trained ones
    /// ([`Ema`](crate::schedule::Ema), cap 0.999, which within 5000 steps its warm-up never
    /// reaches), the loss is the mean distance of the agents' estimates from the centre
    /// ([`LossKind::MeanDistance`]) instead of the mean squared error, the learning rate is
    /// 2e-3, the 30 % of each batch with the highest loss go back to the pool reset (the
    /// paper: 15 %), and each agent of each training sample is dead with probability
    /// [`IMPROVED_DEAD_RATE`] (fault-aware training's dead agents, [`crate::faults`]: a dropout
    /// of whole agents, which made the rule more accurate on the twin and on another build).
    /// Same steps, batch, pool and readings, so about the same cost.
    #[default]
    Improved,
}

impl TrainProtocol {
    /// The protocol's name (`paper`, `improved`).
    pub fn name(self) -> &'static str {
        match self {
            TrainProtocol::Paper => "paper",
            TrainProtocol::Improved => "improved",
        }
    }

    /// The protocol's plan with `seed`.
    pub fn plan(self, seed: u64) -> TrainPlan {
        let paper = TrainConfig { seed, ..TrainConfig::default() };
        match self {
            TrainProtocol::Paper => TrainPlan { protocol: self, config: paper, reading_scale_target: None },
            TrainProtocol::Improved => TrainPlan {
                protocol: self,
                config: TrainConfig {
                    ema_decay: Some(IMPROVED_EMA_DECAY),
                    loss: LossKind::MeanDistance,
                    adam: AdamConfig { learning_rate: IMPROVED_LEARNING_RATE, ..paper.adam },
                    reset_fraction: IMPROVED_RESET_FRACTION,
                    faults: FaultRates { dead: IMPROVED_DEAD_RATE, ..FaultRates::none() },
                    ..paper
                },
                reading_scale_target: None,
            },
        }
    }
}

/// The weight-averaging decay of [`TrainProtocol::Improved`].
pub const IMPROVED_EMA_DECAY: f32 = 0.999;

/// The learning rate of [`TrainProtocol::Improved`] (the paper's: 1e-3).
pub const IMPROVED_LEARNING_RATE: f32 = 2e-3;

/// The share of each batch [`TrainProtocol::Improved`] resets by highest loss (the paper's: 0.15).
pub const IMPROVED_RESET_FRACTION: f32 = 0.3;

/// The probability that an agent is dead in a training sample under [`TrainProtocol::Improved`]
/// (the paper's: 0, no faults). `ncasense train --faults` replaces the protocol's rates.
pub const IMPROVED_DEAD_RATE: f32 = 0.1;

/// Everything a protocol decides: the trainer's settings and the reading scaling.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainPlan {
    /// The protocol this plan came from (or was derived from, for ablations).
    pub protocol: TrainProtocol,
    /// The pool trainer's settings.
    pub config: TrainConfig,
    /// Divide the readings so that the training split's [`reading_scale`] becomes this value
    /// (`None`: the readings as recorded). Must be finite and > 0.
    pub reading_scale_target: Option<f32>,
}

/// A trained model ready for readings as recorded, with how it was trained.
#[derive(Clone, Debug)]
pub struct Trained {
    /// The model (the reading divisor folded in).
    pub model: NcaModel,
    /// The loss of every step.
    pub curve: LossCurve,
    /// The plan followed.
    pub plan: TrainPlan,
    /// The constant the readings were divided by in training (1: none).
    pub reading_divisor: f32,
}

impl Trained {
    /// The metadata to save beside the weights: `ncasense_training` (the trainer's settings
    /// as JSON), `ncasense_protocol`, `ncasense_reading_divisor` and, for fault-aware
    /// training, `ncasense_faults` (JSON of [`FaultRates`](crate::FaultRates)).
    pub fn metadata(&self) -> BTreeMap<String, String> {
        let mut m = BTreeMap::new();
        let training = serde_json::to_string(&self.plan.config).unwrap_or_default();
        m.insert("ncasense_training".to_string(), training);
        m.insert("ncasense_protocol".to_string(), self.plan.protocol.name().to_string());
        m.insert("ncasense_reading_divisor".to_string(), self.reading_divisor.to_string());
        if !self.plan.config.faults.is_none() {
            m.insert(crate::faults::FAULTS_METADATA_KEY.to_string(), self.plan.config.faults.to_json());
        }
        m
    }
}

/// The scale of a set's readings: the 95th percentile of its positive readings (1 when none is
/// positive), the statistic the evaluation's fault and noise levels also use.
pub fn reading_scale(data: &TrainingData) -> f32 {
    let mut positive: Vec<f32> = data.readings.iter().copied().filter(|v| *v > 0.0).collect();
    if positive.is_empty() {
        return 1.0;
    }
    let k = ((positive.len() - 1) as f64 * 0.95).round() as usize;
    let (_, v, _) = positive.select_nth_unstable_by(k, f32::total_cmp);
    *v
}

/// Make `model`, trained on readings divided by `divisor`, take the undivided readings: the
/// first layer's columns of the sensor channels' perception features are divided by it.
pub fn fold_reading_divisor(model: &mut NcaModel, divisor: f32) {
    let layout = model.config.layout;
    let pw = layout.perception_width();
    let inv = 1.0 / divisor;
    for row in model.w1.chunks_exact_mut(pw) {
        for c in layout.sensor_range() {
            for f in 0..FILTERS_PER_CHANNEL {
                row[FILTERS_PER_CHANNEL * c + f] *= inv;
            }
        }
    }
}

/// Train a fresh model by `plan` on `data`, calling `progress` after each step; the result
/// takes readings as recorded (see the module docs).
pub fn train_with_plan(
    model_config: NcaConfig,
    plan: &TrainPlan,
    data: &TrainingData,
    progress: impl FnMut(&StepReport),
) -> Result<Trained, TrainError> {
    data.validate()?;
    let divisor = match plan.reading_scale_target {
        None => 1.0,
        Some(t) if t.is_finite() && t > 0.0 => reading_scale(data) / t,
        Some(t) => {
            return Err(TrainError::Setting {
                name: "reading_scale_target",
                value: t.to_string(),
                range: "a finite number > 0",
            })
        }
    };
    let scaled;
    let used = if divisor == 1.0 {
        data
    } else {
        let inv = 1.0 / divisor;
        scaled = TrainingData {
            readings: data.readings.iter().map(|v| v * inv).collect(),
            targets: data.targets.clone(),
            ..*data
        };
        &scaled
    };
    let mut trainer = PoolTrainer::new(model_config, plan.config, used)?;
    trainer.run(progress)?;
    let mut model = trainer.averaged_model();
    if divisor != 1.0 {
        fold_reading_divisor(&mut model, divisor);
    }
    Ok(Trained { model, curve: trainer.curve().clone(), plan: *plan, reading_divisor: divisor })
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    use super::*;
    use crate::schedule::LrSchedule;
    use crate::synthetic::{disc_press, DiscPressConfig};
    use ncasense_engine::{BoardShape, Engine, ForwardOptions};
    use ncasense_model::StepRange;

    fn small(plan: TrainPlan) -> TrainPlan {
        let config = TrainConfig {
            pool_size: 40,
            batch_size: 4,
            steps: 12,
            nca_steps: Some(StepRange { min: 3, max: 5 }),
            ..plan.config
        };
        TrainPlan { config, ..plan }
    }

    /// Mean estimates of `model` on `readings` (fire rate 1, 6 steps).
    fn means(model: &NcaModel, readings: &[f32]) -> Vec<[f32; 2]> {
        let engine = Engine::new(model).unwrap();
        let shape = BoardShape::new(readings.len() / 16, 4, 4);
        let mut states = engine.initial_states(shape, readings).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        engine.forward(shape, &mut states, 6, &ForwardOptions::rate(1.0), &mut rng).unwrap();
        engine.mean_estimates(shape, &states, None).unwrap().into_iter().map(|m| m.unwrap()).collect()
    }

    #[test]
    fn the_paper_protocol_is_the_trainer_as_it_was() {
        let plan = TrainProtocol::Paper.plan(7);
        assert_eq!(plan.config, TrainConfig { seed: 7, ..TrainConfig::default() });
        assert_eq!(plan.reading_scale_target, None);
        let data = disc_press(&DiscPressConfig { samples: 30, ..Default::default() });
        let plan = small(plan);
        let trained = train_with_plan(NcaConfig::paper_absolute(), &plan, &data, |_| {}).unwrap();
        let mut t = PoolTrainer::new(NcaConfig::paper_absolute(), plan.config, &data).unwrap();
        t.run(|_| {}).unwrap();
        assert_eq!(trained.model, t.into_model(), "bit for bit");
        assert_eq!(trained.reading_divisor, 1.0);
        assert_eq!(trained.metadata()["ncasense_protocol"], "paper");
    }

    #[test]
    fn a_folded_divisor_takes_raw_readings_to_the_same_estimates() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let model = NcaModel::random(NcaConfig::paper_absolute(), 0.3, &mut rng);
        let data = disc_press(&DiscPressConfig { samples: 8, ..Default::default() });
        let divisor = 250.0;
        let raw: Vec<f32> = data.readings.iter().map(|v| v * divisor).collect();
        let mut folded = model.clone();
        fold_reading_divisor(&mut folded, divisor);
        assert_ne!(folded.w1, model.w1);
        let (a, b) = (means(&model, &data.readings), means(&folded, &raw));
        for (x, y) in a.iter().zip(&b) {
            assert!((x[0] - y[0]).abs() < 1e-3 && (x[1] - y[1]).abs() < 1e-3, "{x:?} vs {y:?}");
        }
        // Without the fold the raw readings give other estimates.
        let c = means(&model, &raw);
        assert!(a.iter().zip(&c).any(|(x, y)| (x[0] - y[0]).abs() > 1e-2), "{a:?} {c:?}");
    }

    #[test]
    fn a_scaled_plan_schedules_averages_and_says_so() {
        let mut data = disc_press(&DiscPressConfig { samples: 30, ..Default::default() });
        data.readings.iter_mut().for_each(|v| *v *= 300.0);
        let scale = reading_scale(&data);
        assert!(scale > 1.0, "{scale}");
        let improved = TrainProtocol::Improved.plan(2);
        let paper = TrainConfig { seed: 2, ..TrainConfig::default() };
        // The five departures are the only differences: undone, the plan is the paper's.
        let c = improved.config;
        assert_eq!(
            (c.ema_decay, c.loss, c.adam.learning_rate, c.reset_fraction, c.faults.dead),
            (
                Some(IMPROVED_EMA_DECAY),
                LossKind::MeanDistance,
                IMPROVED_LEARNING_RATE,
                IMPROVED_RESET_FRACTION,
                IMPROVED_DEAD_RATE
            )
        );
        let undone = TrainConfig {
            ema_decay: None,
            loss: paper.loss,
            adam: paper.adam,
            reset_fraction: paper.reset_fraction,
            faults: FaultRates::none(),
            ..c
        };
        assert_eq!(undone, paper);
        assert_eq!(improved.reading_scale_target, None);
        let schedule = LrSchedule::WarmupCosine { warmup_steps: 3, final_fraction: 0.1 };
        let mut plan = TrainPlan { reading_scale_target: Some(1.0), ..small(improved) };
        plan.config.schedule = schedule;
        let trained = train_with_plan(NcaConfig::paper_absolute(), &plan, &data, |_| {}).unwrap();
        assert_eq!(trained.reading_divisor, scale);
        let meta = trained.metadata();
        assert_eq!(meta["ncasense_protocol"], "improved");
        assert_eq!(meta["ncasense_reading_divisor"], scale.to_string());
        assert!(meta["ncasense_training"].contains("ema_decay"), "{meta:?}");
        let paper = train_with_plan(NcaConfig::paper_absolute(), &small(TrainProtocol::Paper.plan(2)), &data, |_| {});
        assert_ne!(trained.model.w1, paper.unwrap().model.w1);
        let bad = TrainPlan { reading_scale_target: Some(0.0), ..plan };
        let e = train_with_plan(NcaConfig::paper_absolute(), &bad, &data, |_| {}).unwrap_err();
        assert!(e.to_string().contains("reading_scale_target = 0"), "{e}");
    }

    #[test]
    fn the_reading_scale_is_the_95th_percentile_of_the_positive_readings() {
        let mut readings = vec![0.0; 16];
        readings.extend((1..=16).map(|v| v as f32));
        readings.extend([-5.0; 16]);
        let data = TrainingData::new(4, 4, readings, vec![[0.0; 2]; 3]).unwrap();
        // 16 positive values 1..=16: index round(15 * 0.95) = 14, the value 15.
        assert_eq!(reading_scale(&data), 15.0);
        let none = TrainingData::new(4, 4, vec![0.0; 16], vec![[0.0; 2]]).unwrap();
        assert_eq!(reading_scale(&none), 1.0);
    }

    #[test]
    fn the_averaged_model_is_the_last_one_without_averaging() {
        let data = disc_press(&DiscPressConfig { samples: 30, ..Default::default() });
        let plan = small(TrainProtocol::Paper.plan(1));
        let mut t = PoolTrainer::new(NcaConfig::paper_absolute(), plan.config, &data).unwrap();
        t.run(|_| {}).unwrap();
        assert_eq!(&t.averaged_model(), t.model());
        let config = TrainConfig { ema_decay: Some(0.9), ..plan.config };
        let mut t = PoolTrainer::new(NcaConfig::paper_absolute(), config, &data).unwrap();
        t.run(|_| {}).unwrap();
        assert_ne!(t.averaged_model().w1, t.model().w1);
        let bad = TrainConfig { ema_decay: Some(1.0), ..plan.config };
        let e = PoolTrainer::new(NcaConfig::paper_absolute(), bad, &data).err().unwrap();
        assert!(e.to_string().contains("ema_decay = 1"), "{e}");
    }
}
