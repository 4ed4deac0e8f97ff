//! The analytic gradient against central finite differences (in `f64`, through the very same
//! generic driver and portable kernels), and the `f32` kernels against the `f64` gradient.

use ncasense_agent::{Neighbourhood, Variant};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::tests_forward::backends;
use super::tests_problem::{problem, PassInputs, Problem};
use super::{Engine, Fire, LossAndGradients, LossKind};

/// A still problem of 5 steps.
fn still(variant: Variant, nb: Neighbourhood, seed: u64, with_dead: bool) -> Problem {
    problem(variant, nb, seed, 5, 1, with_dead).0
}

fn check_finite_differences(variant: Variant, nb: Neighbourhood, loss: LossKind, with_dead: bool) {
    let what = format!("{variant:?} {nb:?} {loss:?} dead {with_dead}");
    still(variant, nb, 21, with_dead).check_finite_differences(&what, PassInputs::still(loss), 12, 99);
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
                let p = still(variant, nb, 5, false);
                let (l64, g64) = p.loss_f64(&p.weights_f64(), PassInputs::still(LossKind::Mse));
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
