//! The batched engine equals the agent crate run agent by agent: a whole batch of boards,
//! random weights and states, fire rate 1, every step compared at every cell (within 1e-5,
//! relative to the value's size where it exceeds 1), for both neighbourhoods, both variants
//! and every backend this CPU runs.

use ncasense::agent::{step_board, Neighbourhood, Variant};
use ncasense::engine::{Backend, BoardShape, Engine, Fire};
use ncasense::model::{NcaConfig, NcaModel};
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
    for backend in [Backend::Portable, Backend::Avx512] {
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
