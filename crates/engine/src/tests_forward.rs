//! The engine's forward pass against the agent crate's cell-by-cell reference
//! ([`ncasense_agent::step_board`]), and the alive mask.

use ncasense_agent::{step_board, Neighbourhood, Variant};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::{Backend, BoardShape, Engine, EngineError, Fire, ForwardOptions, LossAndGradients, LossKind};
use ncasense_model::{NcaConfig, NcaModel};

pub(crate) fn config(variant: Variant, neighbourhood: Neighbourhood) -> NcaConfig {
    let mut c = match variant {
        Variant::Absolute => NcaConfig::paper_absolute(),
        Variant::Relative => NcaConfig::paper_relative(),
    };
    c.neighbourhood = neighbourhood;
    c
}

/// Random states in ±1; for the relative variant the sensor channel is a 0/1 contact map.
pub(crate) fn random_states(engine: &Engine, shape: BoardShape, rng: &mut ChaCha8Rng) -> Vec<f32> {
    let layout = engine.config().layout;
    let c = layout.channels();
    let mut s: Vec<f32> = (0..shape.cells() * c).map(|_| rng.gen_range(-1.0..1.0)).collect();
    if engine.config().variant == Variant::Relative {
        let v = layout.sensor_range().start;
        for g in 0..shape.cells() {
            s[g * c + v] = if rng.gen_bool(0.5) { 1.0 } else { 0.0 };
        }
    }
    s
}

pub(crate) fn backends() -> Vec<Backend> {
    [Backend::Portable, Backend::Avx512, Backend::Avx2].into_iter().filter(|b| b.is_available()).collect()
}

fn close(a: f32, b: f32) -> bool {
    (a - b).abs() <= 1e-5 * b.abs().max(1.0)
}

/// Run `steps` steps with the engine and with `step_board`, comparing every cell of every frame.
fn compare(variant: Variant, nb: Neighbourhood, backend: Backend, masks: Option<&[bool]>, alive: Option<&[bool]>) {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let model = NcaModel::random(config(variant, nb), 0.3, &mut rng);
    let engine = Engine::with_backend(&model, backend).unwrap();
    assert_eq!(engine.backend(), backend);
    let rule = model.rule().unwrap();
    let shape = BoardShape::new(2, 3, 5);
    let c = model.config.layout.channels();
    let steps = 4;
    let mut states = random_states(&engine, shape, &mut rng);
    if let Some(a) = alive {
        for (cell, &ok) in states.chunks_exact_mut(c).zip(a) {
            if !ok {
                cell.fill(0.0);
            }
        }
    }
    let fire = match masks {
        Some(m) => Fire::Masks(m),
        None => Fire::Rate(1.0),
    };
    let opts = ForwardOptions { fire, alive, record_frames: true, record_means: false };
    let mut engine_states = states.clone();
    let out = engine.forward(shape, &mut engine_states, steps, &opts, &mut rng).unwrap();
    assert_eq!(out.frames.len(), steps * states.len());
    let n = shape.cells();
    let cells = shape.board_cells();
    let per = cells * c;
    let mut reference = states;
    for t in 0..steps {
        let mut next = vec![0.0f32; reference.len()];
        for b in 0..shape.batch {
            let fires = |r: usize, q: usize| {
                let g = b * cells + r * shape.cols + q;
                masks.is_none_or(|m| m[t * n + g]) && alive.is_none_or(|a| a[g])
            };
            step_board(
                &rule,
                shape.rows,
                shape.cols,
                &reference[b * per..(b + 1) * per],
                fires,
                &mut next[b * per..(b + 1) * per],
            );
        }
        reference = next;
        let frame = &out.frames[t * reference.len()..(t + 1) * reference.len()];
        for (i, (&e, &r)) in frame.iter().zip(&reference).enumerate() {
            assert!(
                close(e, r),
                "{variant:?} {nb:?} {backend:?}: step {t}, cell {}, channel {}: engine {e}, reference {r}",
                i / c,
                i % c
            );
        }
    }
    assert_eq!(engine_states, &out.frames[(steps - 1) * reference.len()..]);
}

#[test]
fn forward_equals_step_board_at_fire_rate_one() {
    for backend in backends() {
        for variant in [Variant::Absolute, Variant::Relative] {
            for nb in [Neighbourhood::Chebyshev, Neighbourhood::Manhattan] {
                compare(variant, nb, backend, None, None);
            }
        }
    }
}

#[test]
fn forward_equals_step_board_with_a_fixed_mask() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let masks: Vec<bool> = (0..4 * 2 * 15).map(|_| rng.gen_bool(0.7)).collect();
    for backend in backends() {
        for variant in [Variant::Absolute, Variant::Relative] {
            for nb in [Neighbourhood::Chebyshev, Neighbourhood::Manhattan] {
                compare(variant, nb, backend, Some(&masks), None);
            }
        }
    }
}

#[test]
fn dead_agents_hold_zero_and_neighbours_see_zeros() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let alive: Vec<bool> = (0..2 * 15).map(|_| rng.gen_bool(0.7)).collect();
    let masks: Vec<bool> = (0..4 * 2 * 15).map(|_| rng.gen_bool(0.8)).collect();
    for backend in backends() {
        // Same as the reference run on zeroed dead cells that never fire.
        compare(Variant::Absolute, Neighbourhood::Chebyshev, backend, Some(&masks), Some(&alive));
        compare(Variant::Relative, Neighbourhood::Manhattan, backend, None, Some(&alive));
    }
    // Dead cells hold zero even when the input gave them a state, and their neighbours differ
    // from an all-alive run.
    let model = NcaModel::random(NcaConfig::paper_absolute(), 0.3, &mut rng);
    let engine = Engine::new(&model).unwrap();
    let shape = BoardShape::new(1, 4, 4);
    let c = 15;
    let start = random_states(&engine, shape, &mut rng);
    let mut dead_one = vec![true; 16];
    dead_one[5] = false;
    let mut with_dead = start.clone();
    let opts =
        ForwardOptions { fire: Fire::Rate(1.0), alive: Some(&dead_one), record_frames: false, record_means: false };
    engine.forward(shape, &mut with_dead, 3, &opts, &mut rng).unwrap();
    assert!(with_dead[5 * c..6 * c].iter().all(|&v| v == 0.0), "a dead agent's state is held at zero");
    let mut all_alive = start;
    engine.forward(shape, &mut all_alive, 3, &ForwardOptions::rate(1.0), &mut rng).unwrap();
    assert_ne!(&with_dead[4 * c..5 * c], &all_alive[4 * c..5 * c], "the neighbour of a dead agent sees zeros");
    // The mean counts alive agents only.
    let means = engine.mean_estimates(shape, &with_dead, Some(&dead_one)).unwrap();
    let expect_x: f32 = (0..16).filter(|&g| g != 5).map(|g| with_dead[g * c]).sum::<f32>() / 15.0;
    assert!((means[0].expect("alive agents count")[0] - expect_x).abs() < 1e-5);
}

#[test]
fn step_by_step_equals_one_call_and_readings_are_written() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let model = NcaModel::random(NcaConfig::paper_absolute(), 0.3, &mut rng);
    let engine = Engine::new(&model).unwrap();
    let shape = BoardShape::new(3, 4, 6);
    let start = random_states(&engine, shape, &mut rng);
    let mut once = start.clone();
    let out = engine
        .forward(
            shape,
            &mut once,
            6,
            &ForwardOptions { fire: Fire::Rate(0.8), alive: None, record_frames: false, record_means: true },
            &mut ChaCha8Rng::seed_from_u64(1),
        )
        .unwrap();
    assert_eq!(out.means.len(), 6 * 3);
    let mut sim = engine.simulation(shape, start).unwrap();
    let mut r = ChaCha8Rng::seed_from_u64(1);
    sim.run(2, 0.8, &mut r).unwrap();
    sim.run(4, 0.8, &mut r).unwrap();
    assert_eq!(sim.states(), &once[..]);
    assert_eq!(sim.mean_estimates(), out.means[5 * 3..].to_vec());
    let readings: Vec<f32> = (0..24).map(|i| i as f32).collect();
    sim.set_readings(1, &readings).unwrap();
    assert_eq!(sim.states()[(24 + 7) * 15 + 4], 7.0);
    assert!(sim.set_readings(3, &readings).is_err());
    assert!(sim.set_readings(0, &readings[..5]).is_err());
}

#[test]
fn bad_input_is_refused() {
    let model = NcaModel::new(NcaConfig::paper_absolute(), &mut ChaCha8Rng::seed_from_u64(1));
    let engine = Engine::new(&model).unwrap();
    let shape = BoardShape::new(1, 4, 4);
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut s = vec![0.0f32; 16 * 15 - 1];
    assert!(engine.forward(shape, &mut s, 1, &ForwardOptions::rate(1.0), &mut rng).is_err());
    let mut s = vec![0.0f32; 16 * 15];
    s[3] = f32::NAN;
    let e = engine.forward(shape, &mut s, 1, &ForwardOptions::rate(1.0), &mut rng).unwrap_err();
    assert!(e.to_string().contains("index 3"), "{e}");
    s[3] = 0.0;
    assert!(engine.forward(shape, &mut s, 1, &ForwardOptions::rate(1.5), &mut rng).is_err());
    assert!(engine.forward(BoardShape::new(1, 0, 4), &mut [], 1, &ForwardOptions::rate(1.0), &mut rng).is_err());
}

#[test]
fn a_board_shape_too_large_for_the_kernels_is_an_error_not_a_crash() {
    let model = NcaModel::new(NcaConfig::paper_absolute(), &mut ChaCha8Rng::seed_from_u64(1));
    let engine = Engine::new(&model).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    // rows * cols wraps to 16 (then the kernels walked off the 16 cells' buffer), wraps to 0,
    // and (no overflow) more cells than a `u32` indexes.
    for (batch, rows, cols) in [(1, (1usize << 63) + 1, 16), (1, 1 << 33, 1 << 31), (1 << 40, 1 << 20, 1)] {
        let shape = BoardShape::new(batch, rows, cols);
        let mut s = vec![0.0f32; 16 * 15];
        let too_large = EngineError::ShapeTooLarge { batch, rows, cols, channels: 15 };
        let e = engine.forward(shape, &mut s, 1, &ForwardOptions::rate(1.0), &mut rng).unwrap_err();
        assert_eq!(e, too_large);
        assert!(e.to_string().contains("too large"), "{e}");
        let mut ws = engine.workspace();
        let centres = vec![[0.0f32; 2]; batch.min(16)];
        let fire = Fire::Rate(1.0);
        let mut out = LossAndGradients::default();
        let r = engine.loss_and_gradients_into(
            shape,
            &mut s,
            &centres,
            1,
            fire,
            LossKind::Mse,
            &mut rng,
            &mut ws,
            &mut out,
        );
        assert_eq!(r.unwrap_err(), too_large);
        assert_eq!(engine.mean_estimates(shape, &s, None).unwrap_err(), too_large);
        assert_eq!(engine.agent_estimates(shape, &s).unwrap_err(), too_large);
        assert_eq!(engine.initial_states(shape, &s[..16]).unwrap_err(), too_large);
        assert_eq!(engine.simulation(shape, s).err(), Some(too_large));
    }
}

#[test]
fn threads_do_not_change_the_result_on_large_boards() {
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let model = NcaModel::random(NcaConfig::paper_absolute(), 0.1, &mut rng);
    let mut engine = Engine::new(&model).unwrap();
    engine.set_parallel(true);
    let shape = BoardShape::new(1, 150, 120);
    assert!(shape.cells() >= super::driver::PARALLEL_MIN_CELLS);
    let start = random_states(&engine, shape, &mut rng);
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        let mut s = start.clone();
        pool.install(|| {
            engine.forward(shape, &mut s, 2, &ForwardOptions::rate(0.8), &mut ChaCha8Rng::seed_from_u64(2)).unwrap()
        });
        s
    };
    let one = run(1);
    assert_eq!(one, run(3));
    assert_ne!(one, start);
}
