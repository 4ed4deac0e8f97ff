//! Running a model on readings of a whole board: the initial state, the steps with their fire
//! masks, and the estimate read back from the agents. What `ncasense infer` does.
//!
//! Before anything runs, [`Inference::new`] checks that the model's layout fits a board of
//! readings: one sensor channel (one number per cell), two estimate channels (x, y), and
//! constants that the board can fill (the cell's own x, y: 2 channels for the absolute variant
//! or none; the relative variant takes none, its estimate being an offset from the cell).
//!
//! The estimate: for the absolute variant each agent's `E` is a position in the board frame
//! (SPEC §1) and the global estimate is the mean over all agents. For the relative variant an
//! agent's position estimate is its cell's position plus its `E` (an offset in the estimate's
//! units), and the global estimate is the mean over contact cells (reading `> 0`) only; with no
//! contact it is `None`. `E` is read in the model's
//! [`EstimateOrder`](ncasense_model::EstimateOrder): `(x, y)` as SPEC §3 says, or `(Δrow, Δcol)`, the
//! order of the reference kit's `Scalability` model (see `tests/fixtures/kit/README.md`), which
//! the loader gives the kit's relative files; either way the estimates come out as `(x, y)`.
//!
//! Randomness ([`RunOptions`]): one ChaCha8 generator seeded with `seed` serves the readings
//! in order. For each reading, unless `steps` is fixed, the step count is drawn from the
//! model's step range ([`StepRange::sample`](ncasense_model::StepRange::sample)), the same draw as
//! training; then for each step each cell, row-major, fires when a uniform `f32` in `[0, 1)` is
//! below the fire rate. With a fire rate of 1 no numbers are drawn and every cell fires, so
//! with fixed steps the result is deterministic whatever the seed.
//!
//! The steps run on the batched [`Engine`](crate::Engine) (fused tiles, AVX-512 where
//! the CPU has it), fed the fire masks drawn as above, so large boards (1000x1000) run fast;
//! [`Inference::run_masked_reference`] runs the same steps through the cell-by-cell
//! [`ncasense_agent::step_board`], the reference the engine is tested against.
//!
//! [`regions`]: one estimate per connected contact region of a board (its objects).

pub mod regions;

use ncasense_agent::{initial_board, step_board, RuleError, UpdateRule, Variant};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::{BoardShape, Engine, EngineError, Fire};
use ncasense_model::NcaModel;

/// Why a model cannot run on a board or a reading.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum InferenceError {
    /// The board has no cells.
    #[error("board {rows}x{cols}: rows and cols must each be at least 1")]
    EmptyBoard {
        /// Rows asked for.
        rows: usize,
        /// Columns asked for.
        cols: usize,
    },
    /// The model expects another number of sensor values per cell.
    #[error("the model has {found} sensor channels, but a board reading gives one number per cell (accepted: 1)")]
    SensorChannels {
        /// Sensor channels of the model.
        found: usize,
    },
    /// The model's estimate is not a 2-d position.
    #[error("the model has {found} estimate channels; inference reads an (x, y) estimate (accepted: 2)")]
    EstimateChannels {
        /// Estimate channels of the model.
        found: usize,
    },
    /// The relative variant was given position constants.
    #[error(
        "the relative variant takes no position constants (its estimate is an offset from the cell), but the layout \
         has {found} constant channels: the file's layout or variant is wrong"
    )]
    RelativeWithConstants {
        /// Constant channels of the model.
        found: usize,
    },
    /// The absolute variant has constants the board cannot fill.
    #[error("the absolute variant's constants are the cell's (x, y): {found} constant channels (accepted: 0 or 2)")]
    AbsoluteConstants {
        /// Constant channels of the model.
        found: usize,
    },
    /// The absolute variant was given the row-col estimate order.
    #[error("estimate order row-col is accepted only with the relative variant (an absolute estimate starts at the cell's (x, y)); accepted here: x-y")]
    AbsoluteRowCol,
    /// The board is past [`ncasense_model::MAX_BOARD_CELLS`] (or `rows * cols` overflows).
    #[error("{0}")]
    BoardTooLarge(ncasense_model::BoardSizeError),
    /// A reading's state left the finite range while the steps ran (huge readings or weights).
    #[error(
        "reading {reading}: the board state is no longer finite after step {step} of {steps} (readings or weights too \
         large for f32)"
    )]
    NonFiniteState {
        /// 0-based index of the reading.
        reading: usize,
        /// 1-based step after which a state number was NaN or infinite.
        step: usize,
        /// Steps asked for.
        steps: usize,
    },
    /// The estimate read back from finite states is not finite (its mean overflowed `f32`).
    #[error("reading {reading}: the estimate is not finite (agents' estimates too large for f32)")]
    NonFiniteEstimate {
        /// 0-based index of the reading.
        reading: usize,
    },
    /// The weights do not form a rule.
    #[error("{0}")]
    Rule(String),
    /// The batched engine refused the run.
    #[error("engine: {0}")]
    Engine(String),
    /// A reading has the wrong number of values.
    #[error("reading {reading}: {found} values, the {rows}x{cols} board needs {expected}")]
    ReadingLength {
        /// 0-based index of the reading.
        reading: usize,
        /// Values given.
        found: usize,
        /// Cells on the board.
        expected: usize,
        /// Board rows.
        rows: usize,
        /// Board columns.
        cols: usize,
    },
    /// A reading holds NaN or infinity.
    #[error("reading {reading}, cell {cell}: {value} is not finite")]
    NonFiniteReading {
        /// 0-based index of the reading.
        reading: usize,
        /// Row-major cell index.
        cell: usize,
        /// The value.
        value: f32,
    },
    /// The fire rate is out of range.
    #[error("fire rate {0}: accepted range is 0 < rate <= 1")]
    FireRate(f32),
    /// The step count is out of range.
    #[error("steps {found}: accepted range is 1..={max}")]
    Steps {
        /// Steps asked for.
        found: usize,
        /// The most accepted.
        max: usize,
    },
}

impl From<EngineError> for InferenceError {
    fn from(e: EngineError) -> Self {
        InferenceError::Engine(e.to_string())
    }
}

impl From<RuleError> for InferenceError {
    fn from(e: RuleError) -> Self {
        InferenceError::Rule(e.to_string())
    }
}

/// How to run: fixed or drawn steps, fire rate, seed (see the module docs).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RunOptions {
    /// Steps per reading; `None` draws from the model's step range.
    pub steps: Option<usize>,
    /// Fire rate; `None` uses the model's.
    pub fire_rate: Option<f32>,
    /// Seed of the generator for step counts and fire masks.
    pub seed: u64,
}

/// What the agents concluded about one reading.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BoardEstimate {
    /// Each agent's position estimate, row-major over the cells.
    pub agents: Vec<[f32; 2]>,
    /// The global estimate (mean over agents; for the relative variant over contact cells, `None`
    /// without contact).
    pub mean: Option<[f32; 2]>,
    /// RMS distance of the counted agents' estimates from `mean`
    /// ([`Readout::board_estimate_with_spread`](ncasense_agent::Readout::board_estimate_with_spread));
    /// `None` with `mean`.
    pub spread: Option<f32>,
    /// The radius around `mean` that holds the true centre for 90 % of estimates, from the
    /// spread by the model's calibration ([`ncasense_model::CalibratedUncertainty`]); `None`
    /// (JSON `null`) for an uncalibrated model or without `mean`.
    pub radius90: Option<f32>,
    /// Steps run.
    #[serde(skip)]
    pub steps: usize,
}

/// A model bound to a board size, checked to fit it.
#[derive(Clone, Debug)]
pub struct Inference<'m> {
    model: &'m NcaModel,
    rule: UpdateRule<'m>,
    engine: Engine,
    rows: usize,
    cols: usize,
}

impl<'m> Inference<'m> {
    /// Check that `model` can run on a `rows x cols` board of single readings.
    pub fn new(model: &'m NcaModel, rows: usize, cols: usize) -> Result<Self, InferenceError> {
        if rows == 0 || cols == 0 {
            return Err(InferenceError::EmptyBoard { rows, cols });
        }
        // Overflow-safe, before any buffer is sized from `rows * cols`.
        ncasense_model::board_cells(rows, cols).map_err(InferenceError::BoardTooLarge)?;
        let l = model.config.layout;
        if l.sensor != 1 {
            return Err(InferenceError::SensorChannels { found: l.sensor });
        }
        if l.estimate != 2 {
            return Err(InferenceError::EstimateChannels { found: l.estimate });
        }
        match model.config.variant {
            Variant::Relative if l.constants != 0 => {
                return Err(InferenceError::RelativeWithConstants { found: l.constants })
            }
            Variant::Absolute if l.constants != 0 && l.constants != 2 => {
                return Err(InferenceError::AbsoluteConstants { found: l.constants })
            }
            _ => {}
        }
        if model.config.variant == Variant::Absolute && model.config.estimate_order != ncasense_model::EstimateOrder::XY
        {
            return Err(InferenceError::AbsoluteRowCol);
        }
        let rule = model.rule()?;
        let engine = Engine::new(model)?;
        Ok(Inference { model, rule, engine, rows, cols })
    }

    /// Board rows.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Board columns.
    pub fn cols(&self) -> usize {
        self.cols
    }

    /// The board's initial state for one reading, `[rows][cols][channels]` (SPEC §3).
    pub fn initial_state(&self, reading: &[f32]) -> Result<Vec<f32>, InferenceError> {
        self.check_reading(0, reading)?;
        Ok(self.initial_state_unchecked(reading))
    }

    fn initial_state_unchecked(&self, reading: &[f32]) -> Vec<f32> {
        let cfg = &self.model.config;
        let mut state = vec![0.0; self.rows * self.cols * cfg.layout.channels()];
        initial_board(&cfg.layout, cfg.variant, &cfg.board(self.rows, self.cols), reading, &mut state);
        state
    }

    fn check_reading(&self, index: usize, reading: &[f32]) -> Result<(), InferenceError> {
        let expected = self.rows * self.cols;
        if reading.len() != expected {
            return Err(InferenceError::ReadingLength {
                reading: index,
                found: reading.len(),
                expected,
                rows: self.rows,
                cols: self.cols,
            });
        }
        if let Some((cell, &value)) = reading.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(InferenceError::NonFiniteReading { reading: index, cell, value });
        }
        Ok(())
    }

    /// Run `steps` steps from the initial state of `reading` on the batched engine; cell
    /// (`row`, `col`) fires on step `t` (0-based) when `fires(t, row, col)`, asked once per cell
    /// and step, row-major within a step. Returns the final state.
    ///
    /// A state that leaves the finite range is refused ([`InferenceError::NonFiniteState`],
    /// naming the step).
    pub fn run_masked(
        &self,
        reading: &[f32],
        steps: usize,
        fires: impl FnMut(usize, usize, usize) -> bool,
    ) -> Result<Vec<f32>, InferenceError> {
        self.check_reading(0, reading)?;
        self.run_masked_checked(0, reading, steps, fires)
    }

    /// [`Inference::run_masked`] on reading number `index` (named in the errors), already checked.
    fn run_masked_checked(
        &self,
        index: usize,
        reading: &[f32],
        steps: usize,
        mut fires: impl FnMut(usize, usize, usize) -> bool,
    ) -> Result<Vec<f32>, InferenceError> {
        let shape = BoardShape::new(1, self.rows, self.cols);
        let mut sim = self.engine.simulation(shape, self.initial_state_unchecked(reading))?;
        let mut mask = vec![false; self.rows * self.cols];
        // Masks are given, so the engine draws nothing from this generator.
        let mut unused = ChaCha8Rng::seed_from_u64(0);
        for t in 0..steps {
            for row in 0..self.rows {
                for col in 0..self.cols {
                    mask[row * self.cols + col] = fires(t, row, col);
                }
            }
            sim.step(Fire::Masks(&mask), &mut unused)?;
            if sim.states().iter().any(|v| !v.is_finite()) {
                return Err(InferenceError::NonFiniteState { reading: index, step: t + 1, steps });
            }
        }
        Ok(sim.into_states())
    }

    /// [`Inference::run_masked`] through the slow cell-by-cell reference
    /// [`ncasense_agent::step_board`] (same masks, same order of `fires` calls): for tests.
    pub fn run_masked_reference(
        &self,
        reading: &[f32],
        steps: usize,
        mut fires: impl FnMut(usize, usize, usize) -> bool,
    ) -> Result<Vec<f32>, InferenceError> {
        self.check_reading(0, reading)?;
        let mut state = self.initial_state_unchecked(reading);
        let mut next = vec![0.0; state.len()];
        for t in 0..steps {
            step_board(&self.rule, self.rows, self.cols, &state, |r, c| fires(t, r, c), &mut next);
            std::mem::swap(&mut state, &mut next);
        }
        Ok(state)
    }

    /// Read the agents' estimates from a board state (see the module docs): every agent's by
    /// the agent crate's [`Readout::agent_estimate`](ncasense_agent::Readout::agent_estimate),
    /// the mean and the spread by its
    /// [`Readout::board_estimate_with_spread`](ncasense_agent::Readout::board_estimate_with_spread),
    /// the radius by the model's calibration.
    ///
    /// # Panics
    /// If `state` is shorter than `rows * cols * channels`.
    pub fn estimate(&self, state: &[f32], steps: usize) -> BoardEstimate {
        let cfg = &self.model.config;
        let c = cfg.layout.channels();
        let (readout, board) = (cfg.readout(), cfg.board(self.rows, self.cols));
        let agents =
            (0..board.cells()).map(|i| readout.agent_estimate(board.position(i), &state[i * c..(i + 1) * c])).collect();
        let with_spread = readout.board_estimate_with_spread(&board, state, None);
        let spread = with_spread.map(|e| e.spread);
        let radius90 = cfg.uncertainty.zip(spread).map(|(u, s)| u.radius90(s));
        BoardEstimate { agents, mean: with_spread.map(|e| e.mean), spread, radius90, steps }
    }

    /// Run every reading with seeded step counts and fire masks (see the module docs). Every
    /// estimate is finite: a state or estimate that leaves the finite range is an error naming
    /// the reading (and the step).
    pub fn run<R: AsRef<[f32]>>(
        &self,
        readings: &[R],
        options: &RunOptions,
    ) -> Result<Vec<BoardEstimate>, InferenceError> {
        let fire_rate = options.fire_rate.unwrap_or(self.model.config.fire_rate);
        if !(fire_rate > 0.0 && fire_rate <= 1.0) {
            return Err(InferenceError::FireRate(fire_rate));
        }
        let max = ncasense_model::io::metadata::MAX_STEPS;
        if let Some(s) = options.steps {
            if s == 0 || s > max {
                return Err(InferenceError::Steps { found: s, max });
            }
        }
        for (i, r) in readings.iter().enumerate() {
            self.check_reading(i, r.as_ref())?;
        }
        let mut rng = ChaCha8Rng::seed_from_u64(options.seed);
        let mut out = Vec::with_capacity(readings.len());
        for (i, r) in readings.iter().enumerate() {
            let steps = options.steps.unwrap_or_else(|| self.model.config.steps.sample(&mut rng));
            let state = if fire_rate >= 1.0 {
                self.run_masked_checked(i, r.as_ref(), steps, |_, _, _| true)?
            } else {
                self.run_masked_checked(i, r.as_ref(), steps, |_, _, _| rng.gen::<f32>() < fire_rate)?
            };
            let estimate = self.estimate(&state, steps);
            let finite = |p: &[f32; 2]| p[0].is_finite() && p[1].is_finite();
            if !estimate.agents.iter().all(finite) || !estimate.mean.as_ref().is_none_or(finite) {
                return Err(InferenceError::NonFiniteEstimate { reading: i });
            }
            out.push(estimate);
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ncasense_agent::StateLayout;
    use ncasense_model::NcaConfig;

    fn model(config: NcaConfig) -> NcaModel {
        NcaModel::random(config, 0.1, &mut ChaCha8Rng::seed_from_u64(3))
    }

    #[test]
    fn layouts_that_do_not_fit_a_board_are_refused() {
        let mut c = NcaConfig::paper_absolute();
        c.layout.sensor = 3;
        assert_eq!(Inference::new(&model(c), 4, 4).unwrap_err(), InferenceError::SensorChannels { found: 3 });
        let mut c = NcaConfig::paper_relative();
        c.layout = StateLayout::PAPER_ABSOLUTE;
        assert_eq!(Inference::new(&model(c), 4, 4).unwrap_err(), InferenceError::RelativeWithConstants { found: 2 });
        let mut c = NcaConfig::paper_absolute();
        c.layout.estimate = 3;
        assert_eq!(Inference::new(&model(c), 4, 4).unwrap_err(), InferenceError::EstimateChannels { found: 3 });
        let m = model(NcaConfig::paper_absolute());
        assert_eq!(Inference::new(&m, 0, 4).unwrap_err(), InferenceError::EmptyBoard { rows: 0, cols: 4 });
        let mut c = NcaConfig::paper_absolute();
        c.estimate_order = ncasense_model::EstimateOrder::RowCol;
        assert_eq!(Inference::new(&model(c), 4, 4).unwrap_err(), InferenceError::AbsoluteRowCol);
    }

    #[test]
    fn a_row_col_estimate_is_read_as_x_y() {
        let m = model(NcaConfig::paper_relative());
        let mut swapped = m.clone();
        swapped.config.estimate_order = ncasense_model::EstimateOrder::RowCol;
        let (a, b) = (Inference::new(&m, 3, 4).unwrap(), Inference::new(&swapped, 3, 4).unwrap());
        let reading = [0.0, 1.0, 1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        let state = a.run_masked(&reading, 4, |_, _, _| true).unwrap();
        let (xy, rc) = (a.estimate(&state, 4), b.estimate(&state, 4));
        let c = m.config.layout.channels();
        for (k, (p, q)) in xy.agents.iter().zip(&rc.agents).enumerate() {
            let cell = ncasense_agent::cell_position(3, 4, 1.0, k / 4, k % 4);
            let e = &state[k * c..k * c + 2];
            assert_eq!(*p, [cell[0] + e[0], cell[1] + e[1]]);
            assert_eq!(*q, [cell[0] + e[1], cell[1] + e[0]], "row-col: x takes E[1], y takes E[0]");
        }
        assert_ne!(xy.mean, rc.mean);
    }

    #[test]
    fn deterministic_at_full_fire_rate_and_seeded_otherwise() {
        let m = model(NcaConfig::paper_absolute());
        let inf = Inference::new(&m, 4, 4).unwrap();
        let reading: Vec<f32> = (0..16).map(|i| i as f32 * 10.0).collect();
        let fixed = RunOptions { steps: Some(5), fire_rate: Some(1.0), seed: 1 };
        let a = inf.run(&[&reading], &fixed).unwrap();
        let b = inf.run(&[&reading], &RunOptions { seed: 99, ..fixed }).unwrap();
        assert_eq!(a, b, "fire rate 1 and fixed steps ignore the seed");
        let drawn = RunOptions { steps: None, fire_rate: None, seed: 7 };
        let c = inf.run(&[&reading, &reading], &drawn).unwrap();
        assert_eq!(c, inf.run(&[&reading, &reading], &drawn).unwrap());
        assert!((15..30).contains(&c[0].steps));
        assert_ne!(c[0].agents, a[0].agents);
        let mean = a[0].mean.unwrap();
        let avg = a[0].agents.iter().map(|p| p[0]).sum::<f32>() / 16.0;
        assert!((mean[0] - avg).abs() < 1e-4);
    }

    #[test]
    fn boards_past_the_cell_limit_are_refused_before_anything_is_sized() {
        let m = model(NcaConfig::paper_absolute());
        // 2^60 + 1 rows of 16 wraps to 16 cells in release arithmetic.
        for (rows, cols) in [(1_152_921_504_606_846_977, 16), (100_000, 100_000), (2049, 2048)] {
            let e = Inference::new(&m, rows, cols).unwrap_err();
            assert!(matches!(e, InferenceError::BoardTooLarge(_)), "{e}");
            assert!(e.to_string().contains(&format!("{rows} x {cols}")) && e.to_string().contains("4194304"), "{e}");
        }
        assert!(Inference::new(&m, 2048, 2048).is_ok());
    }

    #[test]
    fn results_past_the_finite_range_are_errors_naming_the_reading_and_step() {
        let m = model(NcaConfig::paper_absolute());
        let inf = Inference::new(&m, 4, 4).unwrap();
        let options = RunOptions { steps: Some(5), fire_rate: Some(1.0), seed: 0 };
        let fine = [0.0f32; 16];
        let huge = [3.4e38f32; 16];
        // Either every number printed is finite or the run is refused, naming the reading.
        match inf.run(&[&fine[..], &huge[..]], &options) {
            Ok(out) => assert!(out.iter().all(|e| e.agents.iter().chain(&e.mean).flatten().all(|v| v.is_finite()))),
            Err(e) => assert!(
                matches!(
                    e,
                    InferenceError::NonFiniteState { reading: 1, .. }
                        | InferenceError::NonFiniteEstimate { reading: 1 }
                ),
                "{e}"
            ),
        }
        // Huge finite weights: the first update leaves the finite range.
        let mut big = m.clone();
        big.w2.iter_mut().for_each(|w| *w = 1e30);
        big.w1.iter_mut().for_each(|w| *w = 1e30);
        let inf = Inference::new(&big, 4, 4).unwrap();
        let e = inf.run(&[[10.0f32; 16]], &options).unwrap_err();
        assert!(matches!(e, InferenceError::NonFiniteState { reading: 0, .. }), "{e}");
        assert!(e.to_string().contains("after step"), "{e}");
    }

    #[test]
    fn zero_steps_is_the_initial_state_and_relative_means_use_contact_cells() {
        let m = model(NcaConfig::paper_absolute());
        let inf = Inference::new(&m, 2, 3).unwrap();
        let s = inf.run_masked(&[0.0; 6], 0, |_, _, _| true).unwrap();
        let e = inf.estimate(&s, 0);
        assert_eq!(e.agents[0], [-37.5, -18.75]);
        assert_eq!(e.mean, Some([0.0, 0.0]));

        let m = model(NcaConfig::paper_relative());
        let inf = Inference::new(&m, 2, 2).unwrap();
        let reading = [1.0, 0.0, 0.0, 0.0];
        let s = inf.run_masked(&reading, 0, |_, _, _| true).unwrap();
        let e = inf.estimate(&s, 0);
        assert_eq!(e.mean, Some([-0.5, -0.5]), "only the contact cell (0, 0) counts");
        let s = inf.run_masked(&[0.0; 4], 3, |_, _, _| true).unwrap();
        assert_eq!(inf.estimate(&s, 3).mean, None);
    }

    #[test]
    fn engine_path_matches_step_board_on_random_models() {
        for config in [NcaConfig::paper_absolute(), NcaConfig::paper_relative()] {
            let m = model(config);
            let (rows, cols) = (5, 7);
            let inf = Inference::new(&m, rows, cols).unwrap();
            let reading: Vec<f32> =
                (0..rows * cols).map(|i| if i % 3 == 0 { 0.0 } else { (i * 7 % 50) as f32 }).collect();
            let fires = |t: usize, r: usize, c: usize| !(t * 5 + r * 3 + c).is_multiple_of(4);
            for steps in [1, 2, 6] {
                let engine = inf.run_masked(&reading, steps, fires).unwrap();
                let reference = inf.run_masked_reference(&reading, steps, fires).unwrap();
                assert_eq!(engine.len(), reference.len());
                let worst =
                    engine.iter().zip(&reference).map(|(a, b)| (a - b).abs() / b.abs().max(1.0)).fold(0.0f32, f32::max);
                assert!(
                    worst <= 1e-5,
                    "{:?} step {steps}: engine and step_board differ by {worst:e}",
                    m.config.variant
                );
                let initial = inf.initial_state(&reading).unwrap();
                assert_ne!(engine, initial, "the steps changed the state");
            }
        }
    }

    #[test]
    fn bad_run_options_and_readings() {
        let m = model(NcaConfig::paper_absolute());
        let inf = Inference::new(&m, 4, 4).unwrap();
        let r = [0.0f32; 16];
        let o = RunOptions { fire_rate: Some(0.0), ..Default::default() };
        assert_eq!(inf.run(&[r], &o).unwrap_err(), InferenceError::FireRate(0.0));
        let o = RunOptions { steps: Some(0), ..Default::default() };
        assert!(matches!(inf.run(&[r], &o).unwrap_err(), InferenceError::Steps { found: 0, .. }));
        let mut bad = r;
        bad[5] = f32::NAN;
        assert!(matches!(
            inf.run(&[r, bad], &RunOptions::default()).unwrap_err(),
            InferenceError::NonFiniteReading { reading: 1, cell: 5, .. }
        ));
        assert!(matches!(inf.initial_state(&[0.0; 15]).unwrap_err(), InferenceError::ReadingLength { found: 15, .. }));
    }
}
