//! The batched engine equals the agent crate run agent by agent: a whole batch of boards,
//! random weights and states, fire rate 1, every step compared at every cell (within 1e-5,
//! relative to the value's size where it exceeds 1), for both neighbourhoods, both variants
//! and every backend this CPU runs. And every runner reads the estimate out as the agent
//! crate's [`Readout`](ncasense::agent::Readout) defines it: the engine, inference and both
//! experiment predictors, for the relative variant in both estimate orders, at 0 steps and
//! after some.

use ncasense::agent::{initial_board, step_board, Neighbourhood, Variant};
use ncasense::engine::inference::Inference;
use ncasense::engine::{Backend, BoardShape, Engine, Fire};
use ncasense::experiments::{EngineNca, NcaPredictor, Predictor};
use ncasense::model::{EstimateOrder, NcaConfig, NcaModel};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn check(variant: Variant, neighbourhood: Neighbourhood, seed: u64) {
    let base = match variant {
        Variant::Absolute => NcaConfig::paper_absolute(),
        Variant::Relative => NcaConfig::paper_relative(),
    };
    let config = NcaConfig { neighbourhood, ..base };
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let model = NcaModel::random(config, 0.1, &mut rng);
    let rule = model.rule().unwrap();
    let c = config.layout.channels();
    let shape = BoardShape::new(3, 5, 6);
    let cells = shape.board_cells() * c;
    for backend in [Backend::Portable, Backend::Avx512, Backend::Avx2] {
        let engine = Engine::with_backend(&model, backend).unwrap();
        if backend.is_available() {
            assert_eq!(engine.backend(), backend, "the paper's sizes suit every backend this CPU has");
        }
        // Random states: in the relative variant about a third of the cells lack contact.
        let states: Vec<f32> = (0..shape.cells() * c).map(|_| rng.gen_range(-1.0..2.0)).collect();
        let mut sim = engine.simulation(shape, states).unwrap();
        let mut active = 0;
        for step in 0..8 {
            let before = sim.states().to_vec();
            sim.step(Fire::Rate(1.0), &mut rng).unwrap();
            for b in 0..shape.batch {
                let mut want = vec![0.0f32; cells];
                step_board(&rule, shape.rows, shape.cols, &before[b * cells..(b + 1) * cells], |_, _| true, &mut want);
                let got = &sim.states()[b * cells..(b + 1) * cells];
                for (i, (g, w)) in got.iter().zip(&want).enumerate() {
                    assert!(
                        (g - w).abs() <= 1e-5 * w.abs().max(1.0),
                        "{variant:?} {neighbourhood:?} {} step {step} board {b} cell {} channel {}: engine {g}, agent {w}",
                        engine.backend().name(),
                        i / c,
                        i % c
                    );
                }
                active += want.iter().zip(&before[b * cells..(b + 1) * cells]).filter(|(a, b)| a != b).count();
            }
        }
        assert!(active > 0, "the steps changed the states");
    }
}

#[test]
fn engine_equals_agents_absolute_chebyshev() {
    check(Variant::Absolute, Neighbourhood::Chebyshev, 1);
}

#[test]
fn engine_equals_agents_absolute_manhattan() {
    check(Variant::Absolute, Neighbourhood::Manhattan, 2);
}

#[test]
fn engine_equals_agents_relative_chebyshev() {
    check(Variant::Relative, Neighbourhood::Chebyshev, 3);
}

#[test]
fn engine_equals_agents_relative_manhattan() {
    check(Variant::Relative, Neighbourhood::Manhattan, 4);
}

fn close(a: [f32; 2], b: [f32; 2]) -> bool {
    (0..2).all(|k| (a[k] - b[k]).abs() <= 1e-5 * b[k].abs().max(1.0))
}

/// A relative model on a 5x6 board with contact at a few cells: the agent crate's board step
/// and readout against the engine's estimates, inference's and both predictors', at 0 and 6
/// steps, fire rate 1.
fn relative_readout(order: EstimateOrder, seed: u64) {
    let config = NcaConfig { estimate_order: order, ..NcaConfig::paper_relative() };
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let model = NcaModel::random(config, 0.1, &mut rng);
    let rule = model.rule().unwrap();
    let (readout, board) = (config.readout(), config.board(5, 6));
    let (cells, c) = (board.cells(), config.layout.channels());
    let mut reading = vec![0.0f32; cells];
    for i in [7, 8, 13, 14, 20] {
        reading[i] = 1.0;
    }
    let engine = Engine::new(&model).unwrap();
    let shape = BoardShape::new(1, 5, 6);
    let inf = Inference::new(&model, 5, 6).unwrap();
    let mut reference = vec![0.0f32; cells * c];
    initial_board(&config.layout, config.variant, &board, &reading, &mut reference);
    let mut sim = engine.simulation(shape, engine.initial_states(shape, &reading).unwrap()).unwrap();
    let mut next = reference.clone();
    for steps in 0..=6 {
        if steps > 0 {
            step_board(&rule, 5, 6, &reference, |_, _| true, &mut next);
            std::mem::swap(&mut reference, &mut next);
            sim.step(Fire::Rate(1.0), &mut rng).unwrap();
        }
        if steps != 0 && steps != 6 {
            continue;
        }
        let want = readout.board_estimate(&board, &reference, None).expect("the board has contact");
        let agents: Vec<[f32; 2]> =
            (0..cells).map(|i| readout.agent_estimate(board.position(i), &reference[i * c..(i + 1) * c])).collect();
        let what = format!("{order:?} at {steps} steps");
        let engine_mean = sim.mean_estimates()[0].expect("the engine sees the contact too");
        assert!(close(engine_mean, want), "{what}: engine {engine_mean:?}, agent {want:?}");
        for (e, a) in sim.agent_estimates().iter().zip(&agents) {
            assert!(close(*e, *a), "{what}: engine agent {e:?}, agent crate {a:?}");
        }
        let e = inf.estimate(&inf.run_masked(&reading, steps, |_, _, _| true).unwrap(), steps);
        assert!(close(e.mean.unwrap(), want), "{what}: inference {:?}, agent {want:?}", e.mean);
        for (e, a) in e.agents.iter().zip(&agents) {
            assert!(close(*e, *a), "{what}: inference agent {e:?}, agent crate {a:?}");
        }
        let nca = NcaPredictor { steps: Some(steps), fire_rate: Some(1.0), ..NcaPredictor::new(&model, 5, 6) };
        let mut eng = EngineNca::new(&model, 5, 6).unwrap();
        (eng.steps, eng.fire_rate) = (Some(steps), Some(1.0));
        let (p, q) = (nca.predict(&reading, None, &mut rng)[0], eng.predict(&reading, None, &mut rng)[0]);
        let (p, q) = (p.expect("NcaPredictor estimates"), q.expect("EngineNca estimates"));
        assert!(close(p, want) && close(q, want), "{what}: NcaPredictor {p:?}, EngineNca {q:?}, agent {want:?}");
        if steps == 0 {
            // The contact cells' own positions: E starts at zero.
            let mean = [7, 8, 13, 14, 20].iter().fold([0.0f32; 2], |m, &i| {
                let p = board.position(i);
                [m[0] + p[0] / 5.0, m[1] + p[1] / 5.0]
            });
            assert!(close(want, mean), "{want:?} vs {mean:?}");
        } else {
            assert!(!close(want, agents[7]), "the agents moved off their cells");
        }
    }
}

#[test]
fn every_runner_reads_a_relative_estimate_as_the_agent_crate() {
    relative_readout(EstimateOrder::XY, 5);
}

#[test]
fn every_runner_reads_a_row_col_estimate_as_the_agent_crate() {
    relative_readout(EstimateOrder::RowCol, 6);
}
