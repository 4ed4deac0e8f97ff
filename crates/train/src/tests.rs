//! The trainer end to end: determinism, learning, resets and settings.

use rand::SeedableRng;

use super::scalability::{scalability_data, ScalabilityConfig};
use super::synthetic::{disc_press, DiscPressConfig};
use super::*;
use ncasense_engine::{BoardShape, Engine, ForwardOptions};
use ncasense_model::{NcaConfig, StepRange};

fn small(seed: u64, steps: usize) -> TrainConfig {
    TrainConfig {
        pool_size: 50,
        batch_size: 4,
        steps,
        nca_steps: Some(StepRange { min: 3, max: 6 }),
        seed,
        ..Default::default()
    }
}

#[test]
fn same_seed_same_weights_bit_for_bit() {
    let data = disc_press(&DiscPressConfig { samples: 40, ..Default::default() });
    let run = |seed| {
        let mut t = PoolTrainer::new(NcaConfig::paper_absolute(), small(seed, 8), &data).unwrap();
        t.run(|_| {}).unwrap();
        (t.model().clone(), t.curve().clone())
    };
    let (a, ca) = run(3);
    let (b, cb) = run(3);
    assert_eq!(a.w1, b.w1);
    assert_eq!(a.w2, b.w2);
    assert_eq!(a.b1, b.b1);
    assert_eq!(a.b2, b.b2);
    assert_eq!(
        ca.points.iter().map(|p| p.loss).collect::<Vec<_>>(),
        cb.points.iter().map(|p| p.loss).collect::<Vec<_>>()
    );
    let (c, _) = run(4);
    assert_ne!(a.w1, c.w1);
}

#[test]
fn training_lowers_the_loss_on_the_stand_in_data() {
    let data = disc_press(&DiscPressConfig { samples: 200, ..Default::default() });
    let cfg = TrainConfig {
        pool_size: 100,
        steps: 400,
        nca_steps: Some(StepRange { min: 8, max: 12 }),
        ..Default::default()
    };
    let mut t = PoolTrainer::new(NcaConfig::paper_absolute(), cfg, &data).unwrap();
    let mut reports = Vec::new();
    t.run(|r| reports.push(r.clone())).unwrap();
    assert_eq!(reports.len(), 400);
    assert_eq!(reports[0].per_sample.len(), 10);
    let first = t.curve().points[..20].iter().map(|p| p.loss).sum::<f32>() / 20.0;
    let last = t.curve().tail_mean(20);
    assert!(last < 0.5 * first, "loss {first} -> {last}");
    // The trained model runs and its mean estimates are finite.
    let model = t.into_model();
    let engine = Engine::new(&model).unwrap();
    let shape = BoardShape::new(20, 4, 4);
    let mut states = engine.initial_states(shape, &data.readings[..20 * 16]).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    engine.forward(shape, &mut states, 10, &ForwardOptions::rate(0.8), &mut rng).unwrap();
    let means = engine.mean_estimates(shape, &states, None).unwrap();
    assert!(means.iter().all(|m| m.is_some_and(|m| m[0].is_finite() && m[1].is_finite())));
}

#[test]
fn relative_variant_trains_on_scalability_data() {
    let data = scalability_data(&ScalabilityConfig { samples: 100, ..Default::default() });
    let mut t = PoolTrainer::new(NcaConfig::paper_relative(), small(1, 30), &data).unwrap();
    t.run(|_| {}).unwrap();
    let c = t.curve();
    assert!(c.points.iter().all(|p| p.loss.is_finite()));
    assert!(c.tail_mean(5) < c.points[0].loss);
}

#[test]
fn bad_settings_are_named_and_curves_are_written() {
    let data = disc_press(&DiscPressConfig { samples: 10, ..Default::default() });
    let e = PoolTrainer::new(NcaConfig::paper_absolute(), TrainConfig { batch_size: 0, ..small(0, 1) }, &data)
        .err()
        .unwrap();
    assert!(e.to_string().contains("batch_size"), "{e}");
    let e = PoolTrainer::new(NcaConfig::paper_absolute(), TrainConfig { reset_fraction: 2.0, ..small(0, 1) }, &data)
        .err()
        .unwrap();
    assert!(e.to_string().contains("reset_fraction"), "{e}");
    let mut t = PoolTrainer::new(NcaConfig::paper_absolute(), small(0, 3), &data).unwrap();
    t.run(|_| {}).unwrap();
    let dir = std::env::temp_dir().join(format!("ncasense-curve-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    t.curve().write_csv(&dir.join("c.csv")).unwrap();
    t.curve().write_json(&dir.join("c.json")).unwrap();
    let csv = std::fs::read_to_string(dir.join("c.csv")).unwrap();
    assert_eq!(csv.lines().count(), 4);
    assert!(csv.starts_with("step,loss,nca_steps,elapsed_s"));
    let back: LossCurve = serde_json::from_str(&std::fs::read_to_string(dir.join("c.json")).unwrap()).unwrap();
    assert_eq!(back.points.len(), 3);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn sizes_past_their_limits_are_refused_before_anything_is_allocated() {
    let data = disc_press(&DiscPressConfig { samples: 10, ..Default::default() });
    let refused = |train: TrainConfig, setting: &str, limit: &str| {
        let e = PoolTrainer::new(NcaConfig::paper_absolute(), train, &data).err();
        let e = e.unwrap_or_else(|| panic!("{setting} was not refused")).to_string();
        assert!(e.contains(setting) && e.contains(limit), "{e}");
    };
    // 100,000,000 states of 16 cells would be 96 GB.
    refused(TrainConfig { pool_size: 100_000_000, ..small(0, 1) }, "pool_size = 100000000", "MAX_POOL");
    let e = check_sizes(&TrainConfig { pool_size: MAX_POOL, ..small(0, 1) }, StepRange::PAPER, 8, 8).unwrap_err();
    assert!(e.to_string().contains("pool_size = 1000000 (x 8 x 8 cells)") && e.to_string().contains("MAX_POOL_CELLS"));
    refused(TrainConfig { steps: MAX_TRAIN_STEPS + 1, ..small(0, 1) }, "steps = 10000001", "MAX_TRAIN_STEPS");
    let huge = Some(StepRange { min: 9_999_999, max: 10_000_000 });
    refused(TrainConfig { nca_steps: huge, ..small(0, 1) }, "nca_steps = 9999999..10000000", "MAX_STEPS");
    let long = Some(StepRange { min: 99_999, max: 100_000 });
    refused(TrainConfig { nca_steps: long, ..small(0, 1) }, "nca_steps", "MAX_RECORDED_CELL_STEPS");
    refused(TrainConfig { fire_rate: Some(0.0), ..small(0, 1) }, "fire_rate = 0", "0 < rate <= 1");
    refused(TrainConfig { fire_rate: Some(f32::NAN), ..small(0, 1) }, "fire_rate = NaN", "0 < rate <= 1");
    let adam = AdamConfig { learning_rate: f32::INFINITY, ..Default::default() };
    refused(TrainConfig { adam, ..small(0, 1) }, "adam", "finite learning_rate");
    // At the limits it starts.
    let at = TrainConfig { pool_size: MAX_POOL, batch_size: 1, ..small(0, 0) };
    assert!(check_sizes(&at, StepRange::PAPER, 4, 4).is_ok());
    let at = TrainConfig { nca_steps: Some(StepRange { min: 1, max: 16_385 }), ..small(0, 0) };
    assert!(check_sizes(&at, StepRange::PAPER, 4, 4).is_ok(), "4 x 16 x 16384 cell-steps is the limit");
    let past = TrainConfig { nca_steps: Some(StepRange { min: 1, max: 16_386 }), ..small(0, 0) };
    assert!(check_sizes(&past, StepRange::PAPER, 4, 4).is_err());
    assert!(check_sizes(&small(0, 0), StepRange::PAPER, usize::MAX, 2).is_err(), "rows * cols overflows");
}
