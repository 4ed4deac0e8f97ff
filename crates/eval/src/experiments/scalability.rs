//! The scalability protocol: the relative-variant NCA, trained on 8x8 boards, run on N x N
//! boards with a random tetromino's binary contact mask; error in tiles, and the number of
//! steps the agents need to agree.
//!
//! In the relative variant only cells in contact (`V > 0`) ever update, and every other cell
//! keeps its initial all-zero state, which is exactly what the zero padding beyond the board
//! edge looks like. So a run on an N x N board equals a run on the window around the contact
//! cells (one cell of margin, clipped to the board), whatever N is: [`ScaleMode::Window`] uses
//! that to evaluate 1000 x 1000 boards in microseconds, [`ScaleMode::Dense`] steps every cell
//! of the whole board; a test shows both give the same estimates.

use std::time::Instant;

use rand::{Rng, RngCore};
use serde::{Deserialize, Serialize};

use super::predictor::NcaPredictor;
use super::protocols::spread;
use super::stats::Summary;
use ncasense_baseline::fcn::stream::{estimate, Window};
use ncasense_baseline::FcnModel;
use ncasense_model::NcaModel;

/// One binary contact sample on an N x N board.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ContactSample {
    /// Board side.
    pub size: usize,
    /// Contact cells as (row, col).
    pub cells: Vec<(usize, usize)>,
    /// True centre in tiles, in the board frame (`cell_position` with pitch 1).
    pub centre: [f32; 2],
}

impl ContactSample {
    /// The `size * size` binary mask, row-major.
    pub fn mask(&self) -> Vec<f32> {
        let mut m = vec![0.0; self.size * self.size];
        for &(r, c) in &self.cells {
            m[r * self.size + c] = 1.0;
        }
        m
    }
}

/// How a scalability run steps the board.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ScaleMode {
    /// Every cell of the N x N board.
    Dense,
    /// Only the window around the contact cells (exact for the relative variant).
    Window,
}

/// The result at one board size.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ScalePoint {
    /// Board side N.
    pub size: usize,
    /// How the board was stepped.
    pub mode: ScaleMode,
    /// Errors in tiles, at the drawn step count.
    pub error_tiles: Summary,
    /// Mean individual agent errors in tiles (one value per sample), at the drawn step count.
    pub agent_error_tiles: Summary,
    /// Steps until the agents' spread stays under the threshold (samples that agreed).
    pub steps_to_agree: Summary,
    /// Samples whose agents agreed within the step budget.
    pub agreed: usize,
    /// Samples run.
    pub samples: usize,
    /// Mean wall-clock seconds of one sample's run as stepped (`mode`), for the agreement
    /// search's `max_steps` steps.
    #[serde(default)]
    pub seconds_per_board: f64,
}

/// Settings of the scalability protocol.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ScaleSettings {
    /// Board sides.
    pub sizes: Vec<usize>,
    /// Samples per size (50 in the paper).
    pub samples: usize,
    /// Spread (mean distance of contact agents' estimates from their mean, in tiles) under
    /// which the agents agree.
    pub agree_threshold: f32,
    /// Steps run to look for agreement (at least the model's step range).
    pub max_steps: usize,
    /// Sizes up to this are stepped densely, larger ones by the exact window.
    pub dense_up_to: usize,
}

impl ScaleSettings {
    /// The paper's sizes (4, 8, 10, 15, 20, 30, ..., 100) plus 200, 500, 1000; 50 samples; a
    /// 0.2-tile agreement threshold; 100 steps; dense up to 100.
    pub fn paper() -> Self {
        let mut sizes = vec![4, 8, 10, 15, 20];
        sizes.extend((30..=100).step_by(10));
        sizes.extend([200, 500, 1000]);
        ScaleSettings { sizes, samples: 50, agree_threshold: 0.2, max_steps: 100, dense_up_to: 100 }
    }
}

/// What one contact sample's run gave.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ContactRun {
    /// Error of the global estimate (mean over contact agents of cell + E) at the evaluation
    /// step, in tiles; `None` when no agent counts (a sample without contact cells).
    pub error: Option<f64>,
    /// Mean over contact agents of each agent's own error (|cell + E - centre|) at the
    /// evaluation step, in tiles (`None` without contact cells). Unlike the global error, this
    /// is not 0 for an agent that learned nothing (E = 0 puts every agent's estimate at its
    /// own cell).
    pub agent_error: Option<f64>,
    /// First step from which the agents' spread stays under the threshold, if it does.
    pub agreed_from: Option<usize>,
}

/// Run one sample for `max(max_steps, eval_step)` steps.
pub fn run_contact_sample(
    model: &NcaModel,
    sample: &ContactSample,
    mode: ScaleMode,
    eval_step: usize,
    max_steps: usize,
    threshold: f32,
    rng: &mut dyn RngCore,
) -> ContactRun {
    let n = sample.size;
    // The board (or window) to step, and the offset of its (0, 0) cell on the full board.
    let (r0, c0, rows, cols) = match mode {
        ScaleMode::Dense => (0, 0, n, n),
        ScaleMode::Window => {
            let rmin = sample.cells.iter().map(|c| c.0).min().unwrap_or(0).saturating_sub(1);
            let cmin = sample.cells.iter().map(|c| c.1).min().unwrap_or(0).saturating_sub(1);
            let rmax = (sample.cells.iter().map(|c| c.0).max().unwrap_or(0) + 1).min(n - 1);
            let cmax = (sample.cells.iter().map(|c| c.1).max().unwrap_or(0) + 1).min(n - 1);
            (rmin, cmin, rmax - rmin + 1, cmax - cmin + 1)
        }
    };
    let mut reading = vec![0.0f32; rows * cols];
    for &(r, c) in &sample.cells {
        reading[(r - r0) * cols + (c - c0)] = 1.0;
    }
    let nca = NcaPredictor::new(model, rows, cols);
    let steps = max_steps.max(eval_step);
    let frames = nca.trajectory(&reading, None, steps, rng);
    // Estimates are in the stepped board's frame; shift the truth into it. Cell (r, c) of the
    // full board sits at x = c - n/2 + 0.5; in the window at x = (c - c0) - cols/2 + 0.5.
    let pitch = model.config.pitch;
    let shift = [
        (c0 as f32 + cols as f32 / 2.0 - n as f32 / 2.0) * pitch,
        (r0 as f32 + rows as f32 / 2.0 - n as f32 / 2.0) * pitch,
    ];
    let truth = [sample.centre[0] - shift[0], sample.centre[1] - shift[1]];
    let contact = |i: usize| reading[i] > 0.0;
    let mut agreed_from = None;
    let mut errors = Vec::with_capacity(frames.len());
    for (t, frame) in frames.iter().enumerate() {
        // Without a contact cell no agent counts: no error, and no agreement at this step.
        let Some(g) = nca.global_estimate(frame, &reading, None) else {
            errors.push(None);
            agreed_from = None;
            continue;
        };
        let dx = (g[0] - truth[0]) as f64 / pitch as f64;
        let dy = (g[1] - truth[1]) as f64 / pitch as f64;
        errors.push(Some((dx * dx + dy * dy).sqrt()));
        let s = spread(frame, g, contact) / pitch as f64;
        if s < threshold as f64 {
            agreed_from.get_or_insert(t);
        } else {
            agreed_from = None;
        }
    }
    let frame = &frames[eval_step];
    let mut agent_sum = 0.0;
    let mut agents = 0usize;
    for (_, e) in frame.iter().enumerate().filter(|(i, _)| contact(*i)) {
        let dx = (e[0] - truth[0]) as f64 / pitch as f64;
        let dy = (e[1] - truth[1]) as f64 / pitch as f64;
        agent_sum += (dx * dx + dy * dy).sqrt();
        agents += 1;
    }
    let agent_error = (agents > 0).then(|| agent_sum / agents as f64);
    ContactRun { error: errors[eval_step], agent_error, agreed_from }
}

/// Scalability protocol: for each size, `samples` random contact samples drawn by `sample`
/// (board side, rng); the error at a step count drawn from the model's range, and the steps
/// to agree within `max_steps`.
pub fn scalability(
    model: &NcaModel,
    settings: &ScaleSettings,
    mut sample: impl FnMut(usize, &mut dyn RngCore) -> ContactSample,
    rng: &mut dyn RngCore,
    mut progress: impl FnMut(usize),
) -> Vec<ScalePoint> {
    settings
        .sizes
        .iter()
        .map(|&size| {
            let mode = if size <= settings.dense_up_to { ScaleMode::Dense } else { ScaleMode::Window };
            let mut errors = Vec::with_capacity(settings.samples);
            let mut agent_errors = Vec::with_capacity(settings.samples);
            let mut agree = Vec::new();
            let mut seconds = 0.0;
            for _ in 0..settings.samples {
                let s = sample(size, rng);
                let eval_step = model.config.steps.sample(rng);
                let t0 = Instant::now();
                let run =
                    run_contact_sample(model, &s, mode, eval_step, settings.max_steps, settings.agree_threshold, rng);
                seconds += t0.elapsed().as_secs_f64();
                // A sample without an estimate is left out of the error figures.
                errors.extend(run.error);
                agent_errors.extend(run.agent_error);
                if let Some(a) = run.agreed_from {
                    agree.push(a as f64);
                }
            }
            progress(size);
            ScalePoint {
                size,
                mode,
                error_tiles: Summary::of(&errors),
                agent_error_tiles: Summary::of(&agent_errors),
                steps_to_agree: Summary::of(&agree),
                agreed: agree.len(),
                samples: settings.samples,
                seconds_per_board: seconds / settings.samples.max(1) as f64,
            }
        })
        .collect()
}

/// The FCN's result at one board size.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FcnScalePoint {
    /// Board side N.
    pub size: usize,
    /// How the errors were measured: the whole board streamed row by row, or the exact
    /// window around the contact ([`Window::around_contact`]).
    pub mode: ScaleMode,
    /// Errors in tiles.
    pub error_tiles: Summary,
    /// Mean wall-clock seconds of one estimate as measured (`mode`).
    pub seconds_per_board: f64,
    /// Mean wall-clock seconds of one estimate of the whole board (every cell, streamed),
    /// over [`FCN_TIMED_BOARDS`] boards at most.
    pub whole_board_seconds: f64,
    /// Largest distance, in tiles, between the window's and the whole board's estimate on
    /// the timed boards (0 when the errors were measured on the whole board).
    pub window_vs_whole_tiles: f64,
    /// Samples run.
    pub samples: usize,
}

/// Boards per size whose whole-board estimate is timed when the errors use the window.
pub const FCN_TIMED_BOARDS: usize = 3;

/// The FCN's estimate of `sample` (in the board frame of its N x N board, in the model's
/// unit) on the whole board or on the window around its contact.
pub fn fcn_estimate(model: &FcnModel, sample: &ContactSample, mode: ScaleMode) -> Option<[f32; 2]> {
    let n = sample.size;
    let window = match mode {
        ScaleMode::Dense => Window::whole(n, n),
        ScaleMode::Window => Window::around_contact(model, n, n, &sample.cells),
    };
    let mut reading = vec![0.0f32; window.cells()];
    for &(r, c) in &sample.cells {
        reading[(r - window.row0) * window.cols + (c - window.col0)] = 1.0;
    }
    estimate(model, &reading, &window)
}

/// The scalability protocol for the FCN: for each size, `samples` contact samples drawn by
/// `sample`; the error in tiles (whole board up to `dense_up_to`, the exact window beyond)
/// and the time of a whole-board estimate (every sample up to `dense_up_to`, the first
/// [`FCN_TIMED_BOARDS`] beyond). `model.config.pitch` is the tile.
pub fn fcn_scalability(
    model: &FcnModel,
    settings: &ScaleSettings,
    mut sample: impl FnMut(usize, &mut dyn RngCore) -> ContactSample,
    rng: &mut dyn RngCore,
    mut progress: impl FnMut(usize),
) -> Vec<FcnScalePoint> {
    let pitch = model.config.pitch as f64;
    let distance = |a: [f32; 2], b: [f32; 2]| ((a[0] - b[0]) as f64).hypot((a[1] - b[1]) as f64) / pitch;
    settings
        .sizes
        .iter()
        .map(|&size| {
            let mode = if size <= settings.dense_up_to { ScaleMode::Dense } else { ScaleMode::Window };
            let (mut errors, mut seconds, mut whole_seconds, mut timed, mut gap) = (Vec::new(), 0.0, 0.0, 0, 0.0f64);
            for i in 0..settings.samples {
                let s = sample(size, rng);
                let t0 = Instant::now();
                let e = fcn_estimate(model, &s, mode);
                seconds += t0.elapsed().as_secs_f64();
                if mode == ScaleMode::Window && i < FCN_TIMED_BOARDS {
                    let t0 = Instant::now();
                    let whole = fcn_estimate(model, &s, ScaleMode::Dense);
                    whole_seconds += t0.elapsed().as_secs_f64();
                    timed += 1;
                    if let (Some(a), Some(b)) = (e, whole) {
                        gap = gap.max(distance(a, b));
                    }
                }
                let truth = [s.centre[0] * model.config.pitch, s.centre[1] * model.config.pitch];
                errors.extend(e.map(|e| distance(e, truth)));
            }
            progress(size);
            let per_board = seconds / settings.samples.max(1) as f64;
            FcnScalePoint {
                size,
                mode,
                error_tiles: Summary::of(&errors),
                seconds_per_board: per_board,
                whole_board_seconds: if timed > 0 { whole_seconds / timed as f64 } else { per_board },
                window_vs_whole_tiles: gap,
                samples: settings.samples,
            }
        })
        .collect()
}

/// The seven tetrominoes as unit squares `(x, y)` (SPEC §2 outlines): L, J, S, Z, T, O, I.
pub const TETROMINOES: [[(usize, usize); 4]; 7] = [
    [(0, 0), (0, 1), (0, 2), (1, 0)],
    [(0, 0), (1, 0), (1, 1), (1, 2)],
    [(0, 0), (1, 0), (1, 1), (2, 1)],
    [(0, 1), (1, 1), (1, 0), (2, 0)],
    [(0, 0), (1, 0), (2, 0), (1, 1)],
    [(0, 0), (1, 0), (0, 1), (1, 1)],
    [(0, 0), (1, 0), (2, 0), (3, 0)],
];

/// A random tetromino (uniform shape, rotation by a multiple of 90°, position such that it
/// lies wholly on the board) on an `size x size` board; the centre is the mean of its four
/// squares' centres. Boards smaller than 4 may not fit an I: then a smaller-extent shape is drawn.
///
/// # Panics
/// If `size < 2` (no tetromino fits).
pub fn random_tetromino(size: usize, rng: &mut dyn RngCore) -> ContactSample {
    assert!(size >= 2, "a tetromino needs a board of at least 2x2");
    loop {
        let shape = TETROMINOES[rng.gen_range(0..TETROMINOES.len())];
        let rot = rng.gen_range(0..4);
        let mut pts: Vec<(i64, i64)> = shape
            .iter()
            .map(|&(x, y)| {
                let (x, y) = (x as i64, y as i64);
                match rot {
                    0 => (x, y),
                    1 => (-y, x),
                    2 => (-x, -y),
                    _ => (y, -x),
                }
            })
            .collect();
        let minx = pts.iter().map(|p| p.0).min().unwrap_or(0);
        let miny = pts.iter().map(|p| p.1).min().unwrap_or(0);
        for p in pts.iter_mut() {
            p.0 -= minx;
            p.1 -= miny;
        }
        let w = pts.iter().map(|p| p.0).max().unwrap_or(0) as usize + 1;
        let h = pts.iter().map(|p| p.1).max().unwrap_or(0) as usize + 1;
        if w > size || h > size {
            continue;
        }
        let ox = rng.gen_range(0..=size - w);
        let oy = rng.gen_range(0..=size - h);
        let cells: Vec<(usize, usize)> = pts.iter().map(|&(x, y)| (oy + y as usize, ox + x as usize)).collect();
        let mut centre = [0.0f32; 2];
        for &(r, c) in &cells {
            let p = ncasense_agent::cell_position(size, size, 1.0, r, c);
            centre[0] += p[0] / 4.0;
            centre[1] += p[1] / 4.0;
        }
        return ContactSample { size, cells, centre };
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ncasense_model::NcaConfig;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn tetrominoes_lie_on_the_board_with_four_cells() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        for size in [2, 3, 4, 8, 30] {
            for _ in 0..50 {
                let s = random_tetromino(size, &mut rng);
                assert_eq!(s.cells.len(), 4);
                let mut c = s.cells.clone();
                c.sort_unstable();
                c.dedup();
                assert_eq!(c.len(), 4, "distinct cells");
                assert!(s.cells.iter().all(|&(r, c)| r < size && c < size));
                assert_eq!(s.mask().iter().sum::<f32>(), 4.0);
            }
        }
    }

    #[test]
    fn window_run_equals_dense_run() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let model = NcaModel::random(NcaConfig::paper_relative(), 0.2, &mut rng);
        let mut det = model.clone();
        det.config.fire_rate = 1.0; // deterministic: no random fire mask
        for size in [5, 12] {
            for _ in 0..5 {
                let s = random_tetromino(size, &mut rng);
                let dense = run_contact_sample(&det, &s, ScaleMode::Dense, 10, 12, 0.1, &mut rng);
                let window = run_contact_sample(&det, &s, ScaleMode::Window, 10, 12, 0.1, &mut rng);
                let (d, w) = (dense.error.unwrap(), window.error.unwrap());
                assert!((d - w).abs() < 1e-4, "{size}: {dense:?} vs {window:?}");
                assert!((dense.agent_error.unwrap() - window.agent_error.unwrap()).abs() < 1e-4);
                assert_eq!(dense.agreed_from, window.agreed_from);
            }
        }
    }

    #[test]
    fn a_model_that_learned_nothing_has_zero_global_error() {
        // A model whose updates are all zero leaves E = 0: the estimate is the mean of the
        // contact cells, which *is* the tetromino's centre: error 0, and agents never agree
        // (spread is the cells' spread) unless the threshold is large.
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut model = NcaModel::new(NcaConfig::paper_relative(), &mut rng);
        model.b2.fill(0.0);
        let s = random_tetromino(10, &mut rng);
        let run = run_contact_sample(&model, &s, ScaleMode::Window, 20, 30, 0.1, &mut rng);
        assert!(run.error.unwrap() < 1e-5);
        assert!(run.agent_error.unwrap() > 0.4, "each agent still sits at its own cell");
        assert_eq!(run.agreed_from, None);
        let run = run_contact_sample(&model, &s, ScaleMode::Window, 20, 30, 5.0, &mut rng);
        assert_eq!(run.agreed_from, Some(0));
    }

    /// The FCN's scalability protocol: dense and window modes agree, errors are distances
    /// to the centre in tiles, and a model whose offsets are 0 and logits equal (all head
    /// weights 0) estimates the contact cells' mean, the tetromino's centre: error 0.
    #[test]
    fn fcn_scalability_measures_tiles_and_the_window_is_exact() {
        use ncasense_baseline::FcnConfig;
        let mut rng = ChaCha8Rng::seed_from_u64(6);
        let mut m = FcnModel::new(FcnConfig { channels: 4, conv_layers: 2, pitch: 1.0, input_scale: 1.0 }, &mut rng);
        let settings =
            ScaleSettings { sizes: vec![5, 40], samples: 4, agree_threshold: 0.2, max_steps: 30, dense_up_to: 10 };
        let points = fcn_scalability(&m, &settings, random_tetromino, &mut rng, |_| {});
        assert_eq!(
            points.iter().map(|p| (p.size, p.mode)).collect::<Vec<_>>(),
            [(5, ScaleMode::Dense), (40, ScaleMode::Window)]
        );
        assert!(points[1].window_vs_whole_tiles < 1e-4 && points[1].whole_board_seconds > 0.0, "{:?}", points[1]);
        assert!(points.iter().all(|p| p.error_tiles.n == 4 && p.error_tiles.mean > 0.0));
        let head = 2 * m.config.conv_layers;
        m.tensors[head].fill(0.0);
        m.tensors[head + 1].fill(0.0);
        let points = fcn_scalability(&m, &settings, random_tetromino, &mut rng, |_| {});
        assert!(points.iter().all(|p| p.error_tiles.max < 1e-5), "{points:?}");
    }

    /// A sample without contact cells has no estimate (relative variant): its errors are
    /// `None` and never reach a figure as NaN.
    #[test]
    fn a_sample_without_contact_has_no_error() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let model = NcaModel::random(NcaConfig::paper_relative(), 0.2, &mut rng);
        let empty = ContactSample { size: 4, cells: Vec::new(), centre: [0.0, 0.0] };
        for mode in [ScaleMode::Dense, ScaleMode::Window] {
            let run = run_contact_sample(&model, &empty, mode, 3, 5, 0.1, &mut rng);
            assert_eq!((run.error, run.agent_error, run.agreed_from), (None, None, None), "{mode:?}");
        }
    }
}
