//! What the engine's gradient tests share (`tests_grad`, `tests_silent`, `tests_sequence`): a
//! small random training problem (a model, a batch of boards and their states, centres, fire
//! masks, optionally dead agents), its training pass in `f64` with given weights, and one
//! check of an analytic gradient against central finite differences, so that each test file
//! says only what it varies: the loss, the silent cells, the frames.

use ncasense_agent::{Neighbourhood, Variant};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::driver::Core;
use super::grad::{PassFrames, Workspace};
use super::packed::Packed;
use super::tests_forward::{config, random_states};
use super::{Backend, BoardShape, Engine, Fire, LossKind};
use ncasense_model::NcaModel;

/// A random training problem on a batch of 2 boards of 3 x 4 cells.
pub(super) struct Problem {
    /// The model (weights at scale 0.25).
    pub(super) model: NcaModel,
    /// The batch.
    pub(super) shape: BoardShape,
    /// Initial states.
    pub(super) states: Vec<f32>,
    /// `frames x batch` target centres.
    pub(super) centres: Vec<[f32; 2]>,
    /// `steps x cells` fire masks.
    pub(super) masks: Vec<bool>,
    /// Per cell, alive (`None`: every agent alive).
    pub(super) alive: Option<Vec<bool>>,
    /// NCA steps.
    pub(super) steps: usize,
}

/// A problem of `steps` NCA steps and `frames` centres per board, drawn from `seed` in the
/// order model, states, centres, fire masks, dead agents; the generator is handed back for the
/// caller's own draws.
pub(super) fn problem(
    variant: Variant,
    nb: Neighbourhood,
    seed: u64,
    steps: usize,
    frames: usize,
    with_dead: bool,
) -> (Problem, ChaCha8Rng) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let model = NcaModel::random(config(variant, nb), 0.25, &mut rng);
    let engine = Engine::with_backend(&model, Backend::Portable).unwrap();
    let shape = BoardShape::new(2, 3, 4);
    let states = random_states(&engine, shape, &mut rng);
    let centres = (0..frames * shape.batch).map(|_| [rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0)]).collect();
    let masks = (0..steps * shape.cells()).map(|_| rng.gen_bool(0.75)).collect();
    let alive = with_dead.then(|| (0..shape.cells()).map(|_| rng.gen_bool(0.8)).collect());
    (Problem { model, shape, states, centres, masks, alive, steps }, rng)
}

/// What an `f64` pass of a [`Problem`] takes besides the weights.
#[derive(Clone, Copy)]
pub(super) struct PassInputs<'a> {
    /// The loss.
    pub(super) loss: LossKind,
    /// `steps x cells` silent flags (dropped messages).
    pub(super) silent: Option<&'a [bool]>,
    /// A sequence's `frames x cells` readings and its steps per frame (`None`: a still target,
    /// one centre per board).
    pub(super) frames: Option<(&'a [f32], usize)>,
}

impl PassInputs<'_> {
    /// A still target, no silent cell.
    pub(super) fn still(loss: LossKind) -> Self {
        PassInputs { loss, silent: None, frames: None }
    }
}

impl Problem {
    /// The model's weights in `f64`, PyTorch order (`w1`, `b1`, `w2`, `b2`).
    pub(super) fn weights_f64(&self) -> [Vec<f64>; 4] {
        [&self.model.w1, &self.model.b1, &self.model.w2, &self.model.b2].map(|t| t.iter().map(|&v| v as f64).collect())
    }

    /// The mean loss and its gradient (model order) of the generic driver's pass in `f64` with
    /// `weights`, through the portable kernels.
    pub(super) fn loss_f64(&self, weights: &[Vec<f64>; 4], inputs: PassInputs<'_>) -> (f64, [Vec<f64>; 4]) {
        let mut core: Core<f64> = Core::new(&self.model, Backend::Portable);
        core.packed = Packed::from_torch(&core.dims, &weights[0], &weights[1], &weights[2], &weights[3]);
        let mut ws = Workspace::new(&core);
        let mut states: Vec<f64> = self.states.iter().map(|&v| v as f64).collect();
        let centres: Vec<[f64; 2]> = self.centres.iter().map(|c| [c[0] as f64, c[1] as f64]).collect();
        let readings: Option<Vec<f64>> = inputs.frames.map(|(r, _)| r.iter().map(|&v| v as f64).collect());
        let frames = match (inputs.frames, &readings) {
            (Some((_, steps_per_frame)), Some(r)) => PassFrames {
                frames: self.steps / steps_per_frame,
                steps_per_frame,
                centres: &centres,
                readings: Some(r),
            },
            _ => PassFrames::still(&centres, self.steps),
        };
        let per = core.loss_and_grad(
            self.shape.rows,
            self.shape.cols,
            &mut states,
            frames,
            Fire::Masks(&self.masks),
            self.alive.as_deref(),
            inputs.silent,
            inputs.loss,
            &mut ChaCha8Rng::seed_from_u64(0),
            &mut ws,
        );
        (per.iter().sum::<f64>() / per.len() as f64, ws.grads.to_model_order(&core.dims))
    }

    /// The analytic gradient of [`Problem::loss_f64`] against central finite differences
    /// (step 1e-6, relative error below 1e-3) at `samples` entries of each tensor drawn with
    /// `seed`; the gradient must not be zero. `what` names the case in a failure.
    pub(super) fn check_finite_differences(&self, what: &str, inputs: PassInputs<'_>, samples: usize, seed: u64) {
        let weights = self.weights_f64();
        let (_, analytic) = self.loss_f64(&weights, inputs);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let h = 1e-6;
        for (tensor, name) in ["w1", "b1", "w2", "b2"].iter().enumerate() {
            for _ in 0..samples {
                let i = rng.gen_range(0..weights[tensor].len());
                let (mut plus, mut minus) = (weights.clone(), weights.clone());
                plus[tensor][i] += h;
                minus[tensor][i] -= h;
                let fd = (self.loss_f64(&plus, inputs).0 - self.loss_f64(&minus, inputs).0) / (2.0 * h);
                let an = analytic[tensor][i];
                let rel = (fd - an).abs() / (fd.abs().max(an.abs())).max(1e-7);
                assert!(rel < 1e-3, "{what}: d loss / d {name}[{i}]: analytic {an:e}, finite differences {fd:e}");
            }
        }
        assert!(analytic.iter().any(|t| t.iter().any(|&v| v.abs() > 1e-6)), "{what}: the gradient is zero");
    }
}
