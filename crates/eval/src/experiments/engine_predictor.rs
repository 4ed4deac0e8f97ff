//! The NCA as a [`Predictor`] on the batched [`Engine`]: the protocols' batches of perturbed
//! maps run together, in chunks, with one step count drawn per map as in the paper's
//! evaluation.

use rand::RngCore;

use super::predictor::{map_steps, Predictor};
use ncasense_engine::{BoardShape, Engine, EngineError, Fire, ForwardOptions};
use ncasense_model::NcaModel;

/// Default maps per engine batch (bounds memory; large enough to amortise the per-step
/// overhead).
pub const DEFAULT_CHUNK: usize = 256;

/// The NCA on the batched engine, for a fixed board.
///
/// Each map gets its own step count from the model's range; a chunk runs for its largest
/// count and each map's estimate is read after its own count (a map's state after `t` steps
/// does not depend on later steps, so this is the same as running it alone).
#[derive(Clone, Debug)]
pub struct EngineNca<'m> {
    model: &'m NcaModel,
    engine: Engine,
    rows: usize,
    cols: usize,
    /// Fixed step count instead of the model's range.
    pub steps: Option<usize>,
    /// Fire rate instead of the model's.
    pub fire_rate: Option<f32>,
    /// Maps per engine batch ([`DEFAULT_CHUNK`]). The fire masks of a batch are drawn from
    /// the random stream together, so the chunking is part of what a seed reproduces.
    pub chunk: usize,
}

impl<'m> EngineNca<'m> {
    /// An engine-backed predictor for `model` on a `rows x cols` board.
    pub fn new(model: &'m NcaModel, rows: usize, cols: usize) -> Result<Self, EngineError> {
        Ok(EngineNca {
            model,
            engine: Engine::new(model)?,
            rows,
            cols,
            steps: None,
            fire_rate: None,
            chunk: DEFAULT_CHUNK,
        })
    }

    /// The model.
    pub fn model(&self) -> &NcaModel {
        self.model
    }

    fn run_chunk(
        &self,
        readings: &[f32],
        alive: Option<&[bool]>,
        steps: &[usize],
        rng: &mut dyn RngCore,
    ) -> Result<Vec<Option<[f32; 2]>>, EngineError> {
        let shape = BoardShape::new(steps.len(), self.rows, self.cols);
        let mut states = self.engine.initial_states(shape, readings)?;
        // A map run for 0 steps is read from its initial state (dead agents left out).
        let initial = self.engine.mean_estimates(shape, &states, alive)?;
        let max = steps.iter().copied().max().unwrap_or(0);
        if max == 0 {
            return Ok(initial);
        }
        let fire = Fire::Rate(self.fire_rate.unwrap_or(self.model.config.fire_rate));
        let options = ForwardOptions { fire, alive, record_frames: false, record_means: true };
        let out = self.engine.forward(shape, &mut states, max, &options, rng)?;
        let b = steps.len();
        Ok(steps
            .iter()
            .enumerate()
            .map(|(s, &t)| if t == 0 { initial[s] } else { out.means[(t - 1) * b + s] })
            .collect())
    }
}

impl Predictor for EngineNca<'_> {
    fn board(&self) -> (usize, usize) {
        (self.rows, self.cols)
    }
    fn predict(&self, readings: &[f32], alive: Option<&[bool]>, rng: &mut dyn RngCore) -> Vec<Option<[f32; 2]>> {
        let cells = self.rows * self.cols;
        let n = readings.len() / cells;
        let steps: Vec<usize> = (0..n).map(|_| map_steps(self.steps, self.model, rng)).collect();
        let mut out = Vec::with_capacity(n);
        let chunk = self.chunk.max(1);
        for start in (0..n).step_by(chunk) {
            let end = (start + chunk).min(n);
            let r = &readings[start * cells..end * cells];
            let a = alive.map(|a| &a[start * cells..end * cells]);
            match self.run_chunk(r, a, &steps[start..end], rng) {
                Ok(v) => out.extend(v.into_iter().map(|e| e.filter(|e| e.iter().all(|v| v.is_finite())))),
                // A map the engine refuses (non-finite readings, e.g. from noise on an
                // infinite value) has no estimate; the protocols count it (`no_estimate`).
                Err(_) => out.extend(std::iter::repeat_n(None, end - start)),
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::experiments::predictor::seeded_paper_absolute_model;
    use crate::experiments::NcaPredictor;
    use ncasense_model::NcaConfig;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    /// With fire rate 1 and fixed steps both predictors are deterministic and must agree.
    #[test]
    fn engine_predictor_matches_the_reference_stepping() {
        let (model, mut rng) = seeded_paper_absolute_model(7, 0.05);
        let readings: Vec<f32> = (0..5 * 16).map(|i| ((i * 13) % 9) as f32).collect();
        let mut alive = [true; 5 * 16];
        alive[3] = false;
        alive[16 + 7] = false;
        let e = EngineNca { steps: Some(6), fire_rate: Some(1.0), ..EngineNca::new(&model, 4, 4).unwrap() };
        let r = NcaPredictor { steps: Some(6), fire_rate: Some(1.0), ..NcaPredictor::new(&model, 4, 4) };
        for alive in [None, Some(&alive[..])] {
            let a = e.predict(&readings, alive, &mut rng);
            let b = r.predict(&readings, alive, &mut rng);
            for (x, y) in a.iter().zip(&b) {
                let (x, y) = (x.unwrap(), y.unwrap());
                assert!((x[0] - y[0]).abs() < 1e-3 && (x[1] - y[1]).abs() < 1e-3, "{x:?} vs {y:?}");
            }
        }
    }

    /// At 0 steps both predictors give the initial state's estimate (absolute: the board
    /// centre, where the cell positions average; relative: the mean of the contact cells'
    /// positions), also when the other maps of the batch run for some steps.
    #[test]
    fn zero_steps_read_the_initial_state() {
        let mut rng = ChaCha8Rng::seed_from_u64(10);
        for config in [NcaConfig::paper_absolute(), NcaConfig::paper_relative()] {
            let model = NcaModel::random(config, 0.05, &mut rng);
            let mut readings = vec![0.0f32; 3 * 16];
            readings[1] = 2.0; // map 0: contact at cells 1 and 2
            readings[2] = 1.0;
            readings[16 + 15] = 1.0; // map 1: contact at cell 15
            readings[32..].fill(1.0); // map 2: contact everywhere
            let board = config.board(4, 4);
            let want = |map: usize| -> [f32; 2] {
                config
                    .readout()
                    .board_estimate(&board, &model_initial(&model, &readings[map * 16..(map + 1) * 16]), None)
                    .unwrap()
            };
            let e = EngineNca { steps: Some(0), ..EngineNca::new(&model, 4, 4).unwrap() };
            let r = NcaPredictor { steps: Some(0), ..NcaPredictor::new(&model, 4, 4) };
            let got = e.predict(&readings, None, &mut rng);
            assert_eq!(got, r.predict(&readings, None, &mut rng));
            for (map, g) in got.iter().enumerate() {
                assert_eq!(*g, Some(want(map)), "{:?} map {map}", config.variant);
            }
            if config.variant == ncasense_agent::Variant::Absolute {
                assert_eq!(got[0], Some([0.0, 0.0]));
            } else {
                assert_eq!(got[1], Some(board.position(15)));
            }
            // Mixed with maps that step: a chunk runs for 5 steps, map 1 is still read at 0.
            let mut steps = vec![5, 0, 5];
            let mixed = e.run_chunk(&readings, None, &steps, &mut rng).unwrap();
            assert_eq!(mixed[1], Some(want(1)));
            assert!(mixed.iter().all(|m| m.is_some_and(|m| m[0].is_finite())), "{mixed:?}");
            steps[1] = 5;
            assert_ne!(e.run_chunk(&readings, None, &steps, &mut rng).unwrap()[1], Some(want(1)), "the steps move it");
        }
    }

    fn model_initial(model: &NcaModel, reading: &[f32]) -> Vec<f32> {
        ncasense_model::quantize::initial_board(&model.config, 4, 4, reading)
    }

    /// One chunk for the whole batch is one engine run over it: the same fire masks from the
    /// same seed, so the same estimates as stepping the batch directly; smaller chunks draw
    /// the masks in another order (same model, different random run).
    #[test]
    fn one_chunk_is_one_engine_run_over_the_batch() {
        let (model, _) = seeded_paper_absolute_model(8, 0.05);
        let n = 7;
        let readings: Vec<f32> = (0..n * 16).map(|i| ((i * 7) % 11) as f32).collect();
        let shape = BoardShape::new(n, 4, 4);
        let engine = Engine::new(&model).unwrap();
        let mut states = engine.initial_states(shape, &readings).unwrap();
        let mut direct_rng = ChaCha8Rng::seed_from_u64(9);
        engine.forward(shape, &mut states, 5, &ForwardOptions::rate(0.8), &mut direct_rng).unwrap();
        let direct = engine.mean_estimates(shape, &states, None).unwrap();
        let whole = EngineNca { steps: Some(5), chunk: n, ..EngineNca::new(&model, 4, 4).unwrap() };
        assert_eq!(whole.predict(&readings, None, &mut ChaCha8Rng::seed_from_u64(9)), direct);
        let split = EngineNca { chunk: 3, ..whole.clone() };
        assert_ne!(split.predict(&readings, None, &mut ChaCha8Rng::seed_from_u64(9)), direct);
        // At fire rate 1 the chunking does not matter.
        let sync = EngineNca { fire_rate: Some(1.0), ..whole.clone() };
        let sync_split = EngineNca { chunk: 3, ..sync.clone() };
        let mut r = ChaCha8Rng::seed_from_u64(1);
        assert_eq!(sync.predict(&readings, None, &mut r), sync_split.predict(&readings, None, &mut r));
    }
}
