//! The engine's readout (initial states, every agent's estimate, the board estimate, the
//! multiply-add count) and inference's against the agent crate's definitions
//! ([`ncasense_agent::Readout`], [`ncasense_agent::initial_board`],
//! [`ncasense_agent::MultiplyAdds`]), for both variants and both estimate orders, at 0 steps
//! and after some, with dead agents and with a board without contact.

use ncasense_agent::{initial_board, step_board, Neighbourhood, Variant};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::inference::Inference;
use super::tests_forward::config;
use super::{BoardShape, Engine, ForwardOptions};
use ncasense_model::{EstimateOrder, NcaModel};

/// Readings for `batch` boards of `cells`: positive values with some zeros (no contact for
/// the relative variant); the last board reads zero everywhere.
fn readings(batch: usize, cells: usize, rng: &mut ChaCha8Rng) -> Vec<f32> {
    let mut r: Vec<f32> =
        (0..batch * cells).map(|_| if rng.gen_bool(0.4) { 0.0 } else { rng.gen_range(0.1..2.0) }).collect();
    r[(batch - 1) * cells..].fill(0.0);
    r
}

fn assert_same(engine: Option<[f32; 2]>, agent: Option<[f32; 2]>, what: &str) {
    match (engine, agent) {
        (None, None) => {}
        (Some(engine), Some(a)) => assert!(
            (engine[0] - a[0]).abs() <= 1e-5 * a[0].abs().max(1.0)
                && (engine[1] - a[1]).abs() <= 1e-5 * a[1].abs().max(1.0),
            "{what}: engine {engine:?}, agent {a:?}"
        ),
        (engine, agent) => panic!("{what}: engine {engine:?}, agent {agent:?}"),
    }
}

#[test]
fn engine_and_inference_read_out_as_the_agent_crate_defines() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let cases = [
        (Variant::Absolute, EstimateOrder::XY),
        (Variant::Relative, EstimateOrder::XY),
        (Variant::Relative, EstimateOrder::RowCol),
    ];
    for (variant, order) in cases {
        let mut cfg = config(variant, Neighbourhood::Chebyshev);
        cfg.estimate_order = order;
        let model = NcaModel::random(cfg, 0.2, &mut rng);
        let engine = Engine::new(&model).unwrap();
        let rule = model.rule().unwrap();
        let (readout, board) = (cfg.readout(), cfg.board(3, 4));
        let shape = BoardShape::new(3, 3, 4);
        let (cells, c) = (board.cells(), cfg.layout.channels());
        assert_eq!(
            engine.mlp_multiply_adds() + cfg.neighbourhood.taps() * cfg.layout.perception_width(),
            rule.multiply_adds()
        );

        let r = readings(shape.batch, cells, &mut rng);
        let mut states = engine.initial_states(shape, &r).unwrap();
        let mut alive = vec![true; shape.cells()];
        alive[1] = false;
        alive[cells + 5] = false;
        for steps in [0, 3] {
            if steps > 0 {
                let opts = ForwardOptions { alive: Some(&alive), ..ForwardOptions::rate(1.0) };
                engine.forward(shape, &mut states, steps, &opts, &mut rng).unwrap();
            }
            let means = engine.mean_estimates(shape, &states, None).unwrap();
            let live_means = engine.mean_estimates(shape, &states, Some(&alive)).unwrap();
            let live_spreads = engine.spread_estimates(shape, &states, Some(&alive)).unwrap();
            let agents = engine.agent_estimates(shape, &states).unwrap();
            for b in 0..shape.batch {
                let s = &states[b * cells * c..(b + 1) * cells * c];
                if steps == 0 {
                    let mut want = vec![0.0f32; cells * c];
                    initial_board(&cfg.layout, variant, &board, &r[b * cells..(b + 1) * cells], &mut want);
                    assert_eq!(s, &want[..], "{variant:?}: the engine's initial states are the agent crate's");
                }
                let what = format!("{variant:?} {order:?} {steps} steps board {b}");
                assert_same(means[b], readout.board_estimate(&board, s, None), &what);
                let a = &alive[b * cells..(b + 1) * cells];
                assert_same(live_means[b], readout.board_estimate(&board, s, Some(a)), &format!("{what}, dead agents"));
                assert_eq!(live_spreads[b], readout.board_estimate_with_spread(&board, s, Some(a)), "{what}, spread");
                assert_eq!(live_spreads[b].map(|e| e.mean), live_means[b], "{what}: the spread's mean is the estimate");
                for i in 0..cells {
                    let want = readout.agent_estimate(board.position(i), &s[i * c..(i + 1) * c]);
                    assert_same(Some(agents[b * cells + i]), Some(want), &format!("{what} agent {i}"));
                }
            }
            let contact = (0..cells).any(|i| r[i] > 0.0);
            assert!(contact && means[0].is_some_and(|m| m[0].is_finite()), "board 0 has contact");
            assert_eq!(means[2].is_none(), variant == Variant::Relative, "board 2 has none");
        }

        // Inference reads the same way, at 0 steps and after 3 (reference stepping).
        let inf = Inference::new(&model, 3, 4).unwrap();
        for b in 0..shape.batch {
            let reading = &r[b * cells..(b + 1) * cells];
            for steps in [0, 3] {
                let s = inf.run_masked_reference(reading, steps, |_, _, _| true).unwrap();
                let e = inf.estimate(&s, steps);
                assert_eq!(e.mean, readout.board_estimate(&board, &s, None));
                assert_eq!(e.spread, readout.board_estimate_with_spread(&board, &s, None).map(|x| x.spread));
                assert_eq!(e.radius90, None, "an uncalibrated model states no radius");
                let engine_s = inf.run_masked(reading, steps, |_, _, _| true).unwrap();
                let engine_mean = engine.mean_estimates(BoardShape::new(1, 3, 4), &engine_s, None).unwrap()[0];
                assert_same(
                    engine_mean,
                    e.mean,
                    &format!("{variant:?} {order:?} inference board {b} at {steps} steps"),
                );
                if steps == 0 {
                    let mut want = vec![0.0f32; cells * c];
                    initial_board(&cfg.layout, variant, &board, reading, &mut want);
                    assert_eq!(s, want);
                    assert_eq!(e.mean, readout.board_estimate(&board, &want, None), "0 steps: the initial estimate");
                }
                // And stepping with the agent crate's board step gives the same state.
                let mut reference = inf.initial_state(reading).unwrap();
                let mut next = reference.clone();
                for _ in 0..steps {
                    step_board(&rule, 3, 4, &reference, |_, _| true, &mut next);
                    std::mem::swap(&mut reference, &mut next);
                }
                assert_eq!(s, reference);
            }
        }
    }
}

#[test]
fn relative_estimates_are_not_scaled_by_the_pitch() {
    // A relative model at pitch 2: the cell positions are at pitch 2 and E is added as it is.
    let mut cfg = config(Variant::Relative, Neighbourhood::Chebyshev);
    cfg.pitch = 2.0;
    let model = NcaModel::random(cfg, 0.2, &mut ChaCha8Rng::seed_from_u64(12));
    let engine = Engine::new(&model).unwrap();
    let shape = BoardShape::new(1, 2, 2);
    let mut states = engine.initial_states(shape, &[1.0, 0.0, 0.0, 0.0]).unwrap();
    states[0] = 0.5; // E of cell (0, 0), at (-1, -1)
    assert_eq!(engine.agent_estimates(shape, &states).unwrap()[0], [-0.5, -1.0]);
    assert_eq!(engine.mean_estimates(shape, &states, None).unwrap()[0], Some([-0.5, -1.0]));
    let inf = Inference::new(&model, 2, 2).unwrap();
    assert_eq!(inf.estimate(&states, 0).mean, Some([-0.5, -1.0]));
}

#[test]
fn a_calibrated_model_states_its_radius_from_the_spread() {
    let mut cfg = config(Variant::Absolute, Neighbourhood::Chebyshev);
    cfg.uncertainty = Some(ncasense_model::CalibratedUncertainty {
        method: ncasense_model::CalibrationMethod::Affine,
        scale: 2.0,
        floor: 1.0,
        nominal_coverage: 0.9,
        training_coverage: 0.9,
        samples: 10,
    });
    let model = NcaModel::random(cfg, 0.2, &mut ChaCha8Rng::seed_from_u64(5));
    let inf = Inference::new(&model, 2, 2).unwrap();
    let state = inf.initial_state(&[1.0, 2.0, 0.0, 1.0]).unwrap();
    let e = inf.estimate(&state, 0);
    let spread = e.spread.unwrap();
    assert!(spread > 0.0, "the cells start at their own positions");
    assert_eq!(e.radius90, Some(1.0 + 2.0 * spread));
}
