//! The analytic gradient against central finite differences (in `f64`, through the very same
//! generic driver and portable kernels), and the `f32` kernels against the `f64` gradient.

use ncasense_agent::{Neighbourhood, Variant};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::driver::Core;
use super::grad::Workspace;
use super::packed::Packed;
use super::tests_forward::{backends, config, random_states};
use super::{Backend, BoardShape, Engine, Fire, LossAndGradients, LossKind};
use ncasense_model::NcaModel;

struct Problem {
    model: NcaModel,
    shape: BoardShape,
    states: Vec<f32>,
    centres: Vec<[f32; 2]>,
    masks: Vec<bool>,
    alive: Option<Vec<bool>>,
    steps: usize,
}

fn problem(variant: Variant, nb: Neighbourhood, seed: u64, with_dead: bool) -> Problem {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let model = NcaModel::random(config(variant, nb), 0.25, &mut rng);
    let engine = Engine::with_backend(&model, Backend::Portable).unwrap();
    let shape = BoardShape::new(2, 3, 4);
    let states = random_states(&engine, shape, &mut rng);
    let centres = (0..shape.batch).map(|_| [rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0)]).collect();
    let steps = 5;
    let masks = (0..steps * shape.cells()).map(|_| rng.gen_bool(0.75)).collect();
    let alive = with_dead.then(|| (0..shape.cells()).map(|_| rng.gen_bool(0.8)).collect());
    Problem { model, shape, states, centres, masks, alive, steps }
}

/// Loss and (when `grad`) gradient in `f64` with the given PyTorch-order weights.
fn loss_f64(p: &Problem, loss: LossKind, weights: &[Vec<f64>; 4]) -> (f64, [Vec<f64>; 4]) {
    let mut core: Core<f64> = Core::new(&p.model, Backend::Portable);
    core.packed = Packed::from_torch(&core.dims, &weights[0], &weights[1], &weights[2], &weights[3]);
    let mut ws = Workspace::new(&core);
    let mut states: Vec<f64> = p.states.iter().map(|&v| v as f64).collect();
    let centres: Vec<[f64; 2]> = p.centres.iter().map(|c| [c[0] as f64, c[1] as f64]).collect();
    let per = core.loss_and_grad(
        p.shape.rows,
        p.shape.cols,
        &mut states,
        super::grad::PassFrames::still(&centres, p.steps),
        Fire::Masks(&p.masks),
        p.alive.as_deref(),
        None,
        loss,
        &mut ChaCha8Rng::seed_from_u64(0),
        &mut ws,
    );
    (per.iter().sum::<f64>() / per.len() as f64, ws.grads.to_model_order(&core.dims))
}

fn check_finite_differences(variant: Variant, nb: Neighbourhood, loss: LossKind, with_dead: bool) {
    let p = problem(variant, nb, 21, with_dead);
    let weights: [Vec<f64>; 4] =
        [&p.model.w1, &p.model.b1, &p.model.w2, &p.model.b2].map(|t| t.iter().map(|&v| v as f64).collect());
    let (_, analytic) = loss_f64(&p, loss, &weights);
    let mut rng = ChaCha8Rng::seed_from_u64(99);
    let h = 1e-6;
    let mut worst = 0.0f64;
    for (tensor, name) in ["w1", "b1", "w2", "b2"].iter().enumerate() {
        let len = weights[tensor].len();
        for _ in 0..12 {
            let i = rng.gen_range(0..len);
            let mut plus = weights.clone();
            plus[tensor][i] += h;
            let mut minus = weights.clone();
            minus[tensor][i] -= h;
            let fd = (loss_f64(&p, loss, &plus).0 - loss_f64(&p, loss, &minus).0) / (2.0 * h);
            let an = analytic[tensor][i];
            let rel = (fd - an).abs() / (fd.abs().max(an.abs())).max(1e-7);
            worst = worst.max(rel);
            assert!(
                rel < 1e-3,
                "{variant:?} {nb:?} {loss:?}: d loss / d {name}[{i}]: analytic {an:e}, finite differences {fd:e}"
            );
        }
    }
    assert!(worst.is_finite());
    // The gradient is not trivially zero.
    assert!(analytic.iter().any(|t| t.iter().any(|&v| v.abs() > 1e-6)));
}

#[test]
fn gradient_matches_finite_differences_absolute() {
    for nb in [Neighbourhood::Chebyshev, Neighbourhood::Manhattan] {
        check_finite_differences(Variant::Absolute, nb, LossKind::Mse, false);
    }
    check_finite_differences(Variant::Absolute, Neighbourhood::Chebyshev, LossKind::MeanDistance, false);
}

#[test]
fn gradient_matches_finite_differences_relative() {
    for nb in [Neighbourhood::Chebyshev, Neighbourhood::Manhattan] {
        check_finite_differences(Variant::Relative, nb, LossKind::Mse, false);
    }
    check_finite_differences(Variant::Relative, Neighbourhood::Manhattan, LossKind::MeanDistance, false);
}

#[test]
fn gradient_matches_finite_differences_with_dead_agents() {
    check_finite_differences(Variant::Absolute, Neighbourhood::Chebyshev, LossKind::Mse, true);
    check_finite_differences(Variant::Relative, Neighbourhood::Chebyshev, LossKind::Mse, true);
}

/// The public `f32` pass (every backend) agrees with the `f64` gradient to `f32` accuracy:
/// per tensor, `|g32 - g64| / |g64| < 1e-4` in the L2 norm.
#[test]
fn f32_kernels_match_the_f64_gradient() {
    for backend in backends() {
        for variant in [Variant::Absolute, Variant::Relative] {
            for nb in [Neighbourhood::Chebyshev, Neighbourhood::Manhattan] {
                let p = problem(variant, nb, 5, false);
                let weights: [Vec<f64>; 4] =
                    [&p.model.w1, &p.model.b1, &p.model.w2, &p.model.b2].map(|t| t.iter().map(|&v| v as f64).collect());
                let (l64, g64) = loss_f64(&p, LossKind::Mse, &weights);
                let engine = Engine::with_backend(&p.model, backend).unwrap();
                let mut ws = engine.workspace();
                let mut states = p.states.clone();
                let mut out = LossAndGradients::default();
                engine
                    .loss_and_gradients_into(
                        p.shape,
                        &mut states,
                        &p.centres,
                        p.steps,
                        Fire::Masks(&p.masks),
                        LossKind::Mse,
                        &mut ChaCha8Rng::seed_from_u64(0),
                        &mut ws,
                        &mut out,
                    )
                    .unwrap();
                assert!(((out.loss as f64 - l64) / l64).abs() < 1e-5, "loss {} vs {l64}", out.loss);
                for (t, (g32, g64)) in out.gradients.tensors().iter().zip(&g64).enumerate() {
                    let diff: f64 = g32.iter().zip(g64).map(|(&a, &b)| (a as f64 - b).powi(2)).sum::<f64>().sqrt();
                    let norm: f64 = g64.iter().map(|b| b * b).sum::<f64>().sqrt();
                    assert!(
                        diff / norm < 1e-4,
                        "{backend:?} {variant:?} {nb:?} tensor {t}: relative error {}",
                        diff / norm
                    );
                }
                // The final states are the forward's.
                let mut fwd = p.states.clone();
                let mut r = ChaCha8Rng::seed_from_u64(0);
                let opts = super::ForwardOptions {
                    fire: Fire::Masks(&p.masks),
                    alive: None,
                    record_frames: false,
                    record_means: false,
                };
                engine.forward(p.shape, &mut fwd, p.steps, &opts, &mut r).unwrap();
                assert_eq!(fwd, states);
            }
        }
    }
}
