//! What the protocols measure: anything that maps reading maps to centre estimates.
//!
//! [`Predictor`] is implemented by the NCA ([`NcaPredictor`]: the agents run their rule for a
//! drawn number of steps with the paper's asynchrony, and the estimate is the agent crate's
//! board estimate, [`ncasense_agent::Readout::board_estimate`], over the live agents) and by
//! the centralized CNN ([`CnnModel`]). A protocol hands a whole batch of
//! perturbed maps to [`Predictor::predict`] at once, so a batched engine can run them together.

use ncasense_agent::{gather_block, initial_board, is_active_reading, EstimateMean, BLOCK_CELLS, MAX_CHANNELS};
use rand::{Rng, RngCore};

use ncasense_baseline::CnnModel;
use ncasense_model::NcaModel;

/// A model whose estimates the protocols measure.
pub trait Predictor {
    /// The board the model expects: (rows, columns).
    fn board(&self) -> (usize, usize);
    /// Estimates for `readings` (`[n][rows*cols]`, row-major maps), one per map: `[x, y]`, or
    /// `None` for a map without a finite estimate (no agent counts, the model refused the map,
    /// or its answer is not a finite number). The protocols leave such maps out of their
    /// figures and count them (`no_estimate`).
    ///
    /// `alive`, when given, is `[n][rows*cols]`: `false` marks a dead agent, which neither
    /// updates nor passes on a state (its neighbours see zeros) and is left out of the mean.
    /// A model without agents treats a dead cell as a zero reading.
    fn predict(&self, readings: &[f32], alive: Option<&[bool]>, rng: &mut dyn RngCore) -> Vec<Option<[f32; 2]>>;
}

/// `estimate` when both its numbers are finite.
fn finite(estimate: [f32; 2]) -> Option<[f32; 2]> {
    estimate.iter().all(|v| v.is_finite()).then_some(estimate)
}

impl Predictor for CnnModel {
    fn board(&self) -> (usize, usize) {
        (self.config.rows, self.config.cols)
    }
    fn predict(&self, readings: &[f32], alive: Option<&[bool]>, _rng: &mut dyn RngCore) -> Vec<Option<[f32; 2]>> {
        let estimates = match alive {
            None => self.predict_batch(readings),
            Some(alive) => {
                let masked: Vec<f32> = readings.iter().zip(alive).map(|(r, a)| if *a { *r } else { 0.0 }).collect();
                self.predict_batch(&masked)
            }
        };
        estimates.into_iter().map(finite).collect()
    }
}

/// The same estimate for every map, whatever it reads: the floor a model has to beat (the
/// board centre, `[0, 0]` in the board frame, for the "guess the centre" baseline).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ConstantGuess {
    /// Board rows.
    pub rows: usize,
    /// Board columns.
    pub cols: usize,
    /// The estimate given for every map.
    pub estimate: [f32; 2],
}

impl ConstantGuess {
    /// The board centre (the origin of the board frame) on a `rows x cols` board.
    pub fn board_centre(rows: usize, cols: usize) -> Self {
        ConstantGuess { rows, cols, estimate: [0.0, 0.0] }
    }
}

impl Predictor for ConstantGuess {
    fn board(&self) -> (usize, usize) {
        (self.rows, self.cols)
    }
    fn predict(&self, readings: &[f32], _alive: Option<&[bool]>, _rng: &mut dyn RngCore) -> Vec<Option<[f32; 2]>> {
        let maps = readings.len().checked_div(self.rows * self.cols).unwrap_or(0);
        vec![finite(self.estimate); maps]
    }
}

/// The NCA as a predictor on a fixed board, stepped cell by cell with the agent crate's rule.
///
/// Each map gets its own step count drawn from the model's step range and a fresh fire mask
/// per step (probability `fire_rate`), as in the paper's evaluation. `steps` and `fire_rate`
/// can be overridden (e.g. fixed steps and fire rate 1 for deterministic runs).
#[derive(Clone, Debug)]
pub struct NcaPredictor<'m> {
    /// The model.
    pub model: &'m NcaModel,
    /// Board rows.
    pub rows: usize,
    /// Board columns.
    pub cols: usize,
    /// Fixed step count instead of the model's range.
    pub steps: Option<usize>,
    /// Fire rate instead of the model's.
    pub fire_rate: Option<f32>,
}

impl<'m> NcaPredictor<'m> {
    /// A predictor for `model` on a `rows x cols` board with the model's own step range and
    /// fire rate.
    pub fn new(model: &'m NcaModel, rows: usize, cols: usize) -> Self {
        NcaPredictor { model, rows, cols, steps: None, fire_rate: None }
    }

    /// Run one map from its initial state for `steps` steps and hand every frame's states
    /// (`[rows*cols][channels]`) to `frame`: first the initial state, then the state after each
    /// step. Dead agents' states are zeros. Each step draws one number per cell, row-major.
    ///
    /// # Panics
    /// If the model's weights do not fit its layout (a model from [`NcaModel::new`] or a
    /// checked file always fits) or `reading` is shorter than the board.
    fn run(
        &self,
        reading: &[f32],
        alive: Option<&[bool]>,
        steps: usize,
        rng: &mut dyn RngCore,
        mut frame: impl FnMut(&[f32]),
    ) {
        let rule = self.model.rule().expect("model weights fit their layout");
        let config = &self.model.config;
        let fire_rate = self.fire_rate.unwrap_or(config.fire_rate);
        let (rows, cols) = (self.rows, self.cols);
        let c = config.layout.channels();
        let n = rows * cols;
        let is_alive = |i: usize| alive.is_none_or(|a| a[i]);
        let mut state = vec![0.0f32; n * c];
        initial_board(&config.layout, config.variant, &config.board(rows, cols), reading, &mut state);
        for i in (0..n).filter(|&i| !is_alive(i)) {
            state[i * c..(i + 1) * c].fill(0.0);
        }
        let mut next = state.clone();
        let mut block = [0.0f32; BLOCK_CELLS * MAX_CHANNELS];
        frame(&state);
        for _ in 0..steps {
            for i in 0..n {
                let fires = rng.gen::<f32>() < fire_rate;
                let at = i * c;
                // A cell that does not fire, is dead, or (relative variant) is not in contact
                // keeps its state; skipping the gather for those is exact.
                if !fires || !is_alive(i) || !rule.is_active(&state[at..at + c]) {
                    next[at..at + c].copy_from_slice(&state[at..at + c]);
                    continue;
                }
                gather_block(&state, rows, cols, c, i / cols, i % cols, &mut block);
                rule.step(&block[..BLOCK_CELLS * c], &mut next[at..at + c]);
            }
            std::mem::swap(&mut state, &mut next);
            frame(&state);
        }
    }

    /// Run one map and return every frame's agent estimates: `frames[0]` is the initial state,
    /// `frames[t]` the state after `t` steps; each frame is `[rows*cols]` estimates in the
    /// board frame, the agent crate's
    /// [`Readout::agent_estimate`](ncasense_agent::Readout::agent_estimate) (absolute variant:
    /// `E`; relative variant: the cell's position plus its offset, both in the estimate's
    /// units). Dead agents' entries are `NaN`.
    ///
    /// # Panics
    /// If the model's weights do not fit its layout (a model from [`NcaModel::new`] or a
    /// checked file always fits) or `reading` is shorter than the board.
    pub fn trajectory(
        &self,
        reading: &[f32],
        alive: Option<&[bool]>,
        steps: usize,
        rng: &mut dyn RngCore,
    ) -> Vec<Vec<[f32; 2]>> {
        let (readout, board) = (self.model.config.readout(), self.model.config.board(self.rows, self.cols));
        let c = self.model.config.layout.channels();
        let mut frames = Vec::with_capacity(steps + 1);
        self.run(reading, alive, steps, rng, |state| {
            frames.push(
                (0..board.cells())
                    .map(|i| {
                        if alive.is_none_or(|a| a[i]) {
                            readout.agent_estimate(board.position(i), &state[i * c..(i + 1) * c])
                        } else {
                            [f32::NAN; 2]
                        }
                    })
                    .collect(),
            )
        });
        frames
    }

    /// The global estimate of a frame of agent estimates (from [`NcaPredictor::trajectory`]):
    /// the mean over the agents that count by the agent crate's rules (alive, and for the
    /// relative variant in contact, `reading > 0`, [`ncasense_agent::is_active_reading`]);
    /// `None` when none counts (the agent crate's `None`).
    pub fn global_estimate(&self, frame: &[[f32; 2]], reading: &[f32], alive: Option<&[bool]>) -> Option<[f32; 2]> {
        let variant = self.model.config.variant;
        let mut mean = EstimateMean::new();
        for (i, e) in frame.iter().enumerate() {
            if alive.is_none_or(|a| a[i]) && is_active_reading(variant, reading[i]) {
                mean.add(*e);
            }
        }
        mean.mean()
    }

    /// The board estimate after `steps` steps: the agent crate's
    /// [`Readout::board_estimate`](ncasense_agent::Readout::board_estimate) of the final
    /// state, `None` when no agent counts. Draws the same numbers from `rng` as
    /// [`NcaPredictor::trajectory`].
    ///
    /// # Panics
    /// As [`NcaPredictor::trajectory`].
    pub fn board_estimate(
        &self,
        reading: &[f32],
        alive: Option<&[bool]>,
        steps: usize,
        rng: &mut dyn RngCore,
    ) -> Option<[f32; 2]> {
        let (readout, board) = (self.model.config.readout(), self.model.config.board(self.rows, self.cols));
        let mut last = None;
        let mut t = 0;
        self.run(reading, alive, steps, rng, |state| {
            if t == steps {
                last = readout.board_estimate(&board, state, alive);
            }
            t += 1;
        });
        last
    }
}

/// The step count of one map: `fixed` when given, else one drawn from `model`'s step range.
pub(crate) fn map_steps(fixed: Option<usize>, model: &NcaModel, rng: &mut dyn RngCore) -> usize {
    fixed.unwrap_or_else(|| model.config.steps.sample(rng))
}

impl Predictor for NcaPredictor<'_> {
    fn board(&self) -> (usize, usize) {
        (self.rows, self.cols)
    }
    fn predict(&self, readings: &[f32], alive: Option<&[bool]>, rng: &mut dyn RngCore) -> Vec<Option<[f32; 2]>> {
        let cells = self.rows * self.cols;
        readings
            .chunks_exact(cells)
            .enumerate()
            .map(|(s, reading)| {
                let steps = map_steps(self.steps, self.model, rng);
                let alive = alive.map(|a| &a[s * cells..(s + 1) * cells]);
                self.board_estimate(reading, alive, steps, rng).and_then(finite)
            })
            .collect()
    }
}

/// The start of the predictor tests: a generator seeded with `seed` and a random model of the
/// paper's absolute configuration (weights of scale `scale`) drawn from it.
#[cfg(test)]
pub(crate) fn seeded_paper_absolute_model(seed: u64, scale: f32) -> (NcaModel, rand_chacha::ChaCha8Rng) {
    use rand::SeedableRng;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let model = NcaModel::random(ncasense_model::NcaConfig::paper_absolute(), scale, &mut rng);
    (model, rng)
}

#[cfg(test)]
mod tests {
    use super::*;
    use ncasense_agent::{cell_position, initial_state, step_board, Variant};
    use ncasense_model::{EstimateOrder, NcaConfig};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn trajectory_matches_the_agent_crates_board_step() {
        let (model, mut rng) = seeded_paper_absolute_model(4, 0.1);
        let p = NcaPredictor { fire_rate: Some(1.0), ..NcaPredictor::new(&model, 4, 4) };
        let reading: Vec<f32> = (0..16).map(|i| (i % 5) as f32 * 10.0).collect();
        let frames = p.trajectory(&reading, None, 3, &mut rng);
        // Reference: the crate's whole-board step, synchronous.
        let rule = model.rule().unwrap();
        let c = 15;
        let mut s = vec![0.0; 16 * c];
        for i in 0..16 {
            let pos = cell_position(4, 4, 37.5, i / 4, i % 4);
            initial_state(&model.config.layout, Variant::Absolute, pos, &reading[i..i + 1], &mut s[i * c..(i + 1) * c]);
        }
        let mut n = s.clone();
        for _ in 0..3 {
            step_board(&rule, 4, 4, &s, |_, _| true, &mut n);
            std::mem::swap(&mut s, &mut n);
        }
        for i in 0..16 {
            assert_eq!(frames[3][i], [s[i * c], s[i * c + 1]]);
        }
        // Frame 0 is every agent at its own cell.
        assert_eq!(frames[0][0], [-56.25, -56.25]);
    }

    #[test]
    fn dead_agents_pass_on_zeros_and_are_left_out() {
        let (model, mut rng) = seeded_paper_absolute_model(5, 0.1);
        let p = NcaPredictor { fire_rate: Some(1.0), steps: Some(4), ..NcaPredictor::new(&model, 4, 4) };
        let reading = vec![5.0f32; 16];
        let mut alive = vec![true; 16];
        alive[5] = false;
        let frames = p.trajectory(&reading, Some(&alive), 4, &mut rng);
        assert!(frames[4][5][0].is_nan());
        // Same run with the dead cell's reading zeroed but the agent alive differs: a dead agent
        // is not the same as a zero reading (its neighbours see a zero state, not its position).
        let mut zero = reading.clone();
        zero[5] = 0.0;
        let other = p.trajectory(&zero, None, 4, &mut rng);
        assert_ne!(frames[4][0], other[4][0]);
        let est = p.global_estimate(&frames[4], &reading, Some(&alive)).unwrap();
        let mut sum = [0.0f32; 2];
        for (_, e) in frames[4].iter().enumerate().filter(|(i, _)| *i != 5) {
            sum[0] += e[0];
            sum[1] += e[1];
        }
        assert!((est[0] - sum[0] / 15.0).abs() < 1e-3);
    }

    #[test]
    fn relative_readout_is_the_agent_crates_unscaled_and_without_fallback() {
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        for order in [EstimateOrder::XY, EstimateOrder::RowCol] {
            let mut config = NcaConfig::paper_relative();
            config.pitch = 2.0; // the pitch is in the estimate's units: E is added unscaled
            config.estimate_order = order;
            let model = NcaModel::random(config, 0.2, &mut rng);
            let p = NcaPredictor { fire_rate: Some(1.0), ..NcaPredictor::new(&model, 3, 4) };
            let mut reading = vec![0.0f32; 12];
            reading[5] = 1.0;
            reading[6] = 1.0;
            let frames = p.trajectory(&reading, None, 3, &mut rng);
            // The reference: the agent crate's board step and readout.
            let (readout, board) = (config.readout(), config.board(3, 4));
            let mut s = vec![0.0f32; 12 * 13];
            ncasense_agent::initial_board(&config.layout, config.variant, &board, &reading, &mut s);
            let rule = model.rule().unwrap();
            let mut next = s.clone();
            for _ in 0..3 {
                step_board(&rule, 3, 4, &s, |_, _| true, &mut next);
                std::mem::swap(&mut s, &mut next);
            }
            for i in 0..12 {
                assert_eq!(frames[3][i], readout.agent_estimate(board.position(i), &s[i * 13..(i + 1) * 13]));
            }
            assert_ne!(frames[3][5], frames[0][5], "the contact agents moved");
            let want = readout.board_estimate(&board, &s, None).unwrap();
            let g = p.global_estimate(&frames[3], &reading, None).unwrap();
            assert!((g[0] - want[0]).abs() < 1e-6 && (g[1] - want[1]).abs() < 1e-6, "{g:?} vs {want:?}");
            assert_eq!(p.board_estimate(&reading, None, 3, &mut rng), Some(want));
            // 0 steps: the contact cells' own positions.
            let zero = p.board_estimate(&reading, None, 0, &mut rng).unwrap();
            assert_eq!(zero, [(board.position(5)[0] + board.position(6)[0]) / 2.0, board.position(5)[1]]);
            // No contact: no estimate (not the mean of every agent, the board centre).
            assert_eq!(p.board_estimate(&[0.0; 12], None, 3, &mut rng), None);
            assert_eq!(p.global_estimate(&frames[3], &[0.0; 12], None), None);
            assert_eq!(Predictor::predict(&p, &[0.0; 12], None, &mut rng), vec![None]);
        }
    }

    #[test]
    fn constant_guess_ignores_the_readings() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let g = ConstantGuess { estimate: [3.0, -4.0], ..ConstantGuess::board_centre(2, 3) };
        assert_eq!(g.predict(&[1.0; 12], None, &mut rng), vec![Some([3.0, -4.0]); 2]);
        assert_eq!(ConstantGuess::board_centre(2, 3).predict(&[], None, &mut rng), Vec::new());
        assert_eq!(ConstantGuess::board_centre(0, 3).predict(&[1.0; 6], None, &mut rng), Vec::new());
        let nowhere = ConstantGuess { estimate: [f32::NAN, 0.0], ..g };
        assert_eq!(nowhere.predict(&[1.0; 6], None, &mut rng), vec![None], "a NaN guess is no estimate");
    }

    #[test]
    fn cnn_treats_dead_cells_as_zero_readings() {
        let mut rng = ChaCha8Rng::seed_from_u64(6);
        let cnn = CnnModel::new(ncasense_baseline::CnnConfig::paper(), &mut rng);
        let reading: Vec<f32> = (0..16).map(|i| i as f32).collect();
        let mut alive = vec![true; 16];
        alive[3] = false;
        let mut zeroed = reading.clone();
        zeroed[3] = 0.0;
        let a = Predictor::predict(&cnn, &reading, Some(&alive), &mut rng);
        let b = Predictor::predict(&cnn, &zeroed, None, &mut rng);
        assert_eq!(a, b);
        assert!(a[0].is_some(), "{a:?}");
        // An answer that is not a finite number is no estimate, never a NaN figure.
        let mut broken = cnn.clone();
        broken.tensors[ncasense_baseline::TENSOR_COUNT - 1][0] = f32::NAN;
        assert_eq!(Predictor::predict(&broken, &reading, None, &mut rng), vec![None]);
    }
}
