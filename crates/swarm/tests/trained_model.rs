//! The weights `ncasense`'s own trainer produces, run by decentralized agent nodes, against the
//! batched engine on the same samples: a model is trained here with [`PoolTrainer`] on the
//! board twin's data (the default job of `ncasense train`, shortened), then each held-out
//! sample is run
//!
//! - by the batched engine ([`Inference::run_masked`]): one board-wide step per tick, each
//!   cell firing with the model's fire rate, the paper's simulated asynchrony;
//! - by 16 agent nodes in virtual time, each on its own drifting, jittered clock, hearing its
//!   neighbours only through messages.
//!
//! With nothing failing the two final errors agree within 10 %; with a quarter of the agents
//! killed mid-run the survivors stay within twice the no-fault error.

mod common;

use std::time::Duration;

use common::{fixed_feed, mean, TwinSample};
use ncasense::dataset::{generate, GenerateOptions, ReadingKind};
use ncasense::engine::inference::Inference;
use ncasense::model::{NcaConfig, NcaModel};
use ncasense::train::{PoolTrainer, TrainConfig, TrainingData};
use ncasense_swarm::observe::distance;
use ncasense_swarm::{simulate, BoardSpec, ClockSpec, FaultPlan, GroupConfig, SimConfig};
use rand::{Rng, SeedableRng};

const RATE_HZ: f64 = 20.0;
const SECONDS: f64 = 2.0;

/// Train on the twin's quick data set (training half of a split by placement) and return the
/// model with `n` samples of the held-out half (one per placement, objects interleaved).
fn trained(n: usize) -> (NcaModel, Vec<TwinSample>) {
    let generated = generate(&GenerateOptions::quick(7)).unwrap();
    let (train, test) = generated.dataset.split_by_placement(0.5, 7).unwrap();
    let data = TrainingData::from(train.training_arrays(ReadingKind::Calibrated, None));
    let cfg = TrainConfig { steps: 800, seed: 3, ..TrainConfig::default() };
    let mut trainer = PoolTrainer::new(NcaConfig::paper_absolute(), cfg, &data).unwrap();
    trainer.run(|_| {}).unwrap();
    // One sample per held-out placement, spread over the objects (placements are grouped by
    // object).
    let firsts: Vec<_> = test.samples.iter().filter(|s| s.index == 0).collect();
    let held = (0..n)
        .map(|k| {
            let s = firsts[k * firsts.len() / n];
            TwinSample { readings: s.calibrated.clone(), centre: s.centre }
        })
        .collect();
    (trainer.into_model(), held)
}

fn decentralized(model: &NcaModel, s: &TwinSample, faults: FaultPlan, seed: u64) -> f32 {
    let board = BoardSpec::for_model(model, 4, 4).unwrap();
    let clock = ClockSpec::new(RATE_HZ);
    let timeout = clock.period() * 5;
    let feed = fixed_feed(s);
    let sim = SimConfig {
        group: GroupConfig { board, clock, timeout, faults, seed },
        duration: Duration::from_secs_f64(SECONDS),
        report_every: Duration::ZERO,
    };
    simulate(model, &feed, &sim).unwrap().last().error.expect("agents heard, truth known")
}

#[test]
fn the_trainers_weights_run_decentralized_as_on_the_batched_engine() {
    let (model, held) = trained(24);
    let inference = Inference::new(&model, 4, 4).unwrap();
    let fire_rate = model.config.fire_rate as f64;
    let steps = (SECONDS * RATE_HZ) as usize;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(21);
    let engine: Vec<f32> = held
        .iter()
        .map(|s| {
            let state = inference.run_masked(&s.readings, steps, |_, _, _| rng.gen::<f64>() < fire_rate).unwrap();
            let est = inference.estimate(&state, steps).mean.expect("a 4x4 board has agents");
            distance(est, s.centre)
        })
        .collect();
    let dec: Vec<f32> =
        held.iter().enumerate().map(|(k, s)| decentralized(&model, s, FaultPlan::none(), 50 + k as u64)).collect();
    let (e, d) = (mean(&engine), mean(&dec));
    let centre_guess = mean(&held.iter().map(|s| distance([0.0, 0.0], s.centre)).collect::<Vec<_>>());
    eprintln!(
        "trainer's model, {} held-out twin samples: batched engine {e:.2} mm, decentralized {d:.2} mm, board-centre guess {centre_guess:.2} mm",
        held.len()
    );
    // The model learned something: well under the error of answering the board centre.
    assert!(e < 0.75 * centre_guess, "engine error {e:.2} mm vs board-centre guess {centre_guess:.2} mm");
    assert!((d - e).abs() <= 0.10 * e, "decentralized {d:.3} mm vs batched engine {e:.3} mm: more than 10 % apart");

    // A quarter of the agents killed halfway: the survivors stay within twice the clean error.
    let board = BoardSpec::for_model(&model, 4, 4).unwrap();
    let killed: Vec<f32> = held
        .iter()
        .enumerate()
        .map(|(k, s)| {
            let mut plan = FaultPlan::none();
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(300 + k as u64);
            plan.kill_random(&board, 4, Duration::from_secs_f64(SECONDS / 2.0), &mut rng).unwrap();
            decentralized(&model, s, plan, 50 + k as u64)
        })
        .collect();
    let k = mean(&killed);
    eprintln!("4 of 16 agents killed at {:.1} s: {k:.2} mm ({:.2}x the no-fault run)", SECONDS / 2.0, k / d);
    assert!(k <= 2.0 * d, "with 25 % killed the error is {k:.2} mm, more than twice {d:.2} mm");
}
