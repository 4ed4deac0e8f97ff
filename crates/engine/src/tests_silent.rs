//! Dropped neighbour messages in the training pass (`PassOptions::silent`): the forward against
//! the agent crate's one-cell rule fed a block whose silent neighbours are zeros (its own state
//! kept at the centre), the gradient against central finite differences in `f64`, and an
//! all-quiet-free mask against no mask bit for bit.

use ncasense_agent::{gather_block, Neighbourhood, Variant, BLOCK_CELLS, MAX_CHANNELS};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::tests_forward::backends;
use super::tests_problem::{problem, PassInputs, Problem};
use super::{Backend, Engine, EngineError, Fire, LossAndGradients, LossKind, PassOptions, Targets};

/// A still problem of 4 steps and its `steps x cells` silent flags (30 % silent).
struct Silent {
    base: Problem,
    silent: Vec<bool>,
}

impl std::ops::Deref for Silent {
    type Target = Problem;
    fn deref(&self) -> &Problem {
        &self.base
    }
}

fn silent_problem(variant: Variant, nb: Neighbourhood, seed: u64, with_dead: bool) -> Silent {
    let (base, mut rng) = problem(variant, nb, seed, 4, 1, with_dead);
    let silent = (0..base.steps * base.shape.cells()).map(|_| rng.gen_bool(0.3)).collect();
    Silent { base, silent }
}

fn check_finite_differences(variant: Variant, nb: Neighbourhood, with_dead: bool) {
    let p = silent_problem(variant, nb, 41, with_dead);
    let inputs = PassInputs { silent: Some(&p.silent), ..PassInputs::still(LossKind::Mse) };
    p.check_finite_differences(&format!("{variant:?} {nb:?} dead {with_dead}"), inputs, 12, 5);
}

#[test]
fn silent_gradient_matches_finite_differences() {
    check_finite_differences(Variant::Absolute, Neighbourhood::Chebyshev, false);
    check_finite_differences(Variant::Absolute, Neighbourhood::Manhattan, true);
    check_finite_differences(Variant::Relative, Neighbourhood::Chebyshev, true);
}

/// Run the pass and return its final states and result.
fn pass(engine: &Engine, p: &Silent, silent: Option<&[bool]>) -> (Vec<f32>, LossAndGradients) {
    let options = PassOptions { fire: Fire::Masks(&p.masks), alive: p.alive.as_deref(), silent, loss: LossKind::Mse };
    let mut states = p.states.clone();
    let mut out = LossAndGradients::default();
    let targets = Targets::Still { centres: &p.centres, steps: p.steps };
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    engine
        .training_pass_into(p.shape, &mut states, targets, &options, &mut rng, &mut engine.workspace(), &mut out)
        .unwrap();
    (states, out)
}

/// Every step of the pass is the agent crate's rule on each firing cell, its block gathered
/// from the state with the step's silent cells zeroed and its own state at the centre.
#[test]
fn a_silent_cell_is_seen_as_zeros_by_its_neighbours_only() {
    for backend in backends() {
        for variant in [Variant::Absolute, Variant::Relative] {
            let p = silent_problem(variant, Neighbourhood::Chebyshev, 9, true);
            let engine = Engine::with_backend(&p.model, backend).unwrap();
            let (states, _) = pass(&engine, &p, Some(&p.silent));
            let rule = p.model.rule().unwrap();
            let c = p.model.config.layout.channels();
            let (rows, cols, cells, n) = (p.shape.rows, p.shape.cols, p.shape.board_cells(), p.shape.cells());
            let alive = p.alive.as_deref().unwrap();
            let mut reference = p.states.clone();
            for (cell, &a) in reference.chunks_exact_mut(c).zip(alive) {
                if !a {
                    cell.fill(0.0);
                }
            }
            let mut block = [0.0f32; BLOCK_CELLS * MAX_CHANNELS];
            for t in 0..p.steps {
                let mut quiet = reference.clone();
                for (cell, &q) in quiet.chunks_exact_mut(c).zip(&p.silent[t * n..(t + 1) * n]) {
                    if q {
                        cell.fill(0.0);
                    }
                }
                let mut next = reference.clone();
                for g in 0..n {
                    let fires = p.masks[t * n + g] && alive[g] && rule.is_active(&reference[g * c..(g + 1) * c]);
                    if !fires {
                        continue;
                    }
                    let (b, rc) = (g / cells, g % cells);
                    let board = &quiet[b * cells * c..(b + 1) * cells * c];
                    gather_block(board, rows, cols, c, rc / cols, rc % cols, &mut block);
                    block[4 * c..5 * c].copy_from_slice(&reference[g * c..(g + 1) * c]);
                    rule.step(&block[..BLOCK_CELLS * c], &mut next[g * c..(g + 1) * c]);
                }
                reference = next;
            }
            for (i, (a, b)) in states.iter().zip(&reference).enumerate() {
                assert!((a - b).abs() <= 1e-5 * b.abs().max(1.0), "{backend:?} {variant:?} [{i}]: {a} vs {b}");
            }
            // The silent cells made a difference.
            let (plain, _) = pass(&engine, &p, None);
            assert!(plain.iter().zip(&states).any(|(a, b)| (a - b).abs() > 1e-3));
        }
    }
}

/// A mask with no silent cell is no mask, bit for bit; a mask of the wrong length is refused.
#[test]
fn an_empty_silent_mask_changes_nothing_and_lengths_are_checked() {
    let p = silent_problem(Variant::Absolute, Neighbourhood::Chebyshev, 3, false);
    let engine = Engine::with_backend(&p.model, Backend::Portable).unwrap();
    let none = vec![false; p.silent.len()];
    assert_eq!(pass(&engine, &p, None), pass(&engine, &p, Some(&none)));
    let options = PassOptions { fire: Fire::Rate(1.0), alive: None, silent: Some(&p.silent[1..]), loss: LossKind::Mse };
    let mut states = p.states.clone();
    let targets = Targets::Still { centres: &p.centres, steps: p.steps };
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let e = engine
        .training_pass_into(
            p.shape,
            &mut states,
            targets,
            &options,
            &mut rng,
            &mut engine.workspace(),
            &mut LossAndGradients::default(),
        )
        .unwrap_err();
    assert!(matches!(e, EngineError::Length { what: "silent mask (steps x cells)", .. }), "{e}");
}
