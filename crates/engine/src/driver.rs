//! The engine's driver, generic over the number type: which cells fire, the forward step over a
//! list of firing cells in cache-sized tiles, and the agents' mean estimate.
//!
//! Only cells that fire (and, for the relative variant, touch the object; and are alive) run
//! the MLP at all: the others copy their state, so the fire rate and the contact mask save work
//! instead of multiplying results by zero.

use ncasense_agent::cell_position;
use rand::Rng;

use super::ops::Ops;
use super::packed::{taps, AlignedBuf, Dims, Packed, Tap};
use super::portable::{Epilogue, Geo, Mat, MatMut};
use super::Backend;
use ncasense_model::{NcaConfig, NcaModel};

/// Cells per tile of the inference forward (a multiple of the micro-kernels' row blocks).
pub(crate) const TILE: usize = 96;

/// Firing cells per step from which the forward step runs on rayon's threads (below it, one
/// thread: the split costs more than it gives on small boards).
pub const PARALLEL_MIN_CELLS: usize = 16 * 1024;

/// Which cells fire on one step.
#[derive(Clone, Copy, Debug)]
pub(crate) enum FireStep<'a> {
    /// Each cell fires with this probability, drawn from the run's RNG cell by cell.
    Rate(f32),
    /// The cells whose entry is `true` fire (`batch * rows * cols` long).
    Mask(&'a [bool]),
}

/// Per-tile scratch of the inference forward.
#[derive(Clone, Debug, Default)]
pub(crate) struct Scratch<T: Copy + Default> {
    p: AlignedBuf<T>,
    h: AlignedBuf<T>,
    d: AlignedBuf<T>,
}

/// What the backward pass needs of one forward step: the firing cells and their perception
/// vectors and hidden activations.
#[derive(Clone, Debug, Default)]
pub(crate) struct StepRecord<T: Copy + Default> {
    /// Flat indices of the cells that fired.
    pub fired: Vec<u32>,
    /// Their perception vectors, `[fired][kp]`.
    pub p: AlignedBuf<T>,
    /// Their post-ReLU hidden activations, `[fired][hu]`.
    pub h: AlignedBuf<T>,
}

/// The generic engine: configuration, packed weights, perception taps, kernel backend.
#[derive(Clone, Debug)]
pub(crate) struct Core<T: Copy + Default + Send + Sync> {
    pub config: NcaConfig,
    pub dims: Dims,
    pub taps: Vec<Tap<T>>,
    pub packed: Packed<T>,
    pub backend: Backend,
    /// State channel of each residual output.
    pub targets: Vec<usize>,
    /// The first sensor channel (contact test of the relative variant).
    pub sensor: usize,
    /// Run large forward steps on rayon's threads.
    pub parallel: bool,
}

impl<T: Ops> Core<T> {
    /// Build from a model whose lengths are already checked.
    pub(crate) fn new(model: &NcaModel, backend: Backend) -> Self {
        let layout = model.config.layout;
        Core {
            config: model.config,
            dims: Dims::new(&layout, model.config.hidden_units),
            taps: taps(model.config.neighbourhood),
            packed: Packed::from_model(model),
            backend,
            targets: (0..layout.update_width()).map(|k| layout.update_target(k)).collect(),
            sensor: layout.sensor_range().start,
            parallel: false,
        }
    }

    /// Replace the weights (same configuration).
    pub(crate) fn set_weights(&mut self, model: &NcaModel) {
        self.packed = Packed::from_model(model);
    }

    pub(crate) fn geo(&self, rows: usize, cols: usize) -> Geo {
        Geo { rows, cols, c: self.dims.c }
    }

    /// The flat indices of the cells that fire on this step, in increasing order. A random
    /// fire rate draws one number per cell (alive or not, active or not), so the random stream
    /// does not depend on the state.
    pub(crate) fn fired_cells<R: Rng + ?Sized>(
        &self,
        state: &[T],
        fire: FireStep<'_>,
        alive: Option<&[bool]>,
        rng: &mut R,
        out: &mut Vec<u32>,
    ) {
        let c = self.dims.c;
        let n = state.len() / c;
        out.clear();
        // Alive and active by the agent crate's rule (in contact, for the relative variant).
        let active = |g: usize| self.counts(state, alive, g);
        match fire {
            FireStep::Rate(rate) if rate >= 1.0 => out.extend((0..n).filter(|&g| active(g)).map(|g| g as u32)),
            FireStep::Rate(rate) => {
                // Compare the raw 32-bit draw with rate * 2^32: one draw per cell.
                let threshold = (rate.max(0.0) as f64 * 4_294_967_296.0) as u64;
                for g in 0..n {
                    let fires = (rng.next_u32() as u64) < threshold;
                    if fires && active(g) {
                        out.push(g as u32);
                    }
                }
            }
            FireStep::Mask(mask) => out.extend((0..n).filter(|&g| mask[g] && active(g)).map(|g| g as u32)),
        }
    }

    /// One forward step of the listed cells: `next = cur` and the firing cells get their
    /// residual. Tiles of [`TILE`] cells keep the perception and hidden activations in cache.
    /// With `parallel` set, steps of at least [`PARALLEL_MIN_CELLS`] firing cells are split
    /// into bands of whole cells run on rayon's threads (each band writes only its own cells,
    /// so the result does not depend on the thread count).
    pub(crate) fn step(&self, geo: &Geo, cur: &[T], next: &mut [T], fired: &[u32], scratch: &mut Scratch<T>) {
        let threads = rayon::current_num_threads();
        if !self.parallel || fired.len() < PARALLEL_MIN_CELLS || threads < 2 {
            return self.step_band(geo, cur, next, 0, fired, scratch);
        }
        let c = self.dims.c;
        let n = cur.len() / c;
        let bands = threads * 4;
        let per = n.div_ceil(bands);
        use rayon::prelude::*;
        next.par_chunks_mut(per * c).enumerate().for_each(|(b, band)| {
            let (lo, hi) = ((b * per) as u32, ((b * per + band.len() / c) as u32));
            let from = fired.partition_point(|&g| g < lo);
            let to = fired.partition_point(|&g| g < hi);
            let mut scratch = Scratch::default();
            self.step_band(geo, cur, band, lo as usize, &fired[from..to], &mut scratch);
        });
    }

    /// [`Core::step`] for the cells `first..first + band.len() / C` (whose next states are
    /// `band`); `fired` lists the firing cells among them.
    fn step_band(&self, geo: &Geo, cur: &[T], band: &mut [T], first: usize, fired: &[u32], scratch: &mut Scratch<T>) {
        let d = &self.dims;
        let c = d.c;
        let own = &cur[first * c..first * c + band.len()];
        scratch.p.resize(TILE * d.kp);
        scratch.h.resize(TILE * d.hu);
        scratch.d.resize(TILE * d.up);
        // Copy the state tile by tile, just before the tile's residuals are added, so the
        // rows are in cache when they are updated.
        let mut copied = 0usize;
        for cells in fired.chunks(TILE) {
            let end = (*cells.last().expect("chunks are not empty") as usize + 1 - first) * c;
            band[copied..end].copy_from_slice(&own[copied..end]);
            copied = end;
            self.mlp(geo, cur, cells, &mut scratch.p, &mut scratch.h, &mut scratch.d);
            self.apply(band, first, cells, &scratch.d);
        }
        band[copied..].copy_from_slice(&own[copied..]);
    }

    /// One forward step that keeps what the backward pass needs in `rec` (`rec.fired` must be
    /// filled already); `d` is scratch.
    pub(crate) fn step_recorded(
        &self,
        geo: &Geo,
        cur: &[T],
        next: &mut [T],
        rec: &mut StepRecord<T>,
        d: &mut AlignedBuf<T>,
    ) {
        let dims = &self.dims;
        let m = rec.fired.len();
        next.copy_from_slice(cur);
        rec.p.resize(m * dims.kp);
        rec.h.resize(m * dims.hu);
        d.resize(m * dims.up);
        self.mlp(geo, cur, &rec.fired, &mut rec.p, &mut rec.h, d);
        self.apply(next, 0, &rec.fired, d);
    }

    /// Perception and both layers for the listed cells: `p`, `h`, `d` rows per cell.
    fn mlp(&self, geo: &Geo, cur: &[T], cells: &[u32], p: &mut [T], h: &mut [T], d: &mut [T]) {
        let dims = &self.dims;
        let w = &self.packed;
        let m = cells.len();
        let be = self.backend;
        T::perceive(be, geo, &self.taps, cur, cells, p, dims.kp);
        let (a1, w1t) = (Mat::new(p, m, dims.pw, dims.kp), Mat::dense(&w.w1t, dims.pw, dims.hu));
        T::gemm(be, a1, w1t, MatMut::dense(h, m, dims.hu), Epilogue::BiasRelu(&w.b1));
        let (a2, w2t) = (Mat::dense(h, m, dims.hu), Mat::dense(&w.w2t, dims.hu, dims.up));
        T::gemm(be, a2, w2t, MatMut::dense(d, m, dims.up), Epilogue::Bias(&w.b2));
    }

    /// Add the residual rows `d` to the listed cells of `next`, whose first cell is `first`.
    fn apply(&self, next: &mut [T], first: usize, cells: &[u32], d: &[T]) {
        let (c, up) = (self.dims.c, self.dims.up);
        for (i, &g) in cells.iter().enumerate() {
            let g = g as usize - first;
            let s = &mut next[g * c..(g + 1) * c];
            for (o, &t) in self.targets.iter().enumerate() {
                s[t] += d[i * up + o];
            }
        }
    }

    /// Whether flat cell `g` counts for the estimate: alive, and active by the agent crate's
    /// rule ([`ncasense_agent::is_active_reading`]: in contact for the relative variant).
    pub(crate) fn counts(&self, state: &[T], alive: Option<&[bool]>, g: usize) -> bool {
        // The sensor channel holds readings given as f32, so the conversion is exact.
        alive.is_none_or(|a| a[g])
            && ncasense_agent::is_active_reading(
                self.config.variant,
                state[g * self.dims.c + self.sensor].to_f64() as f32,
            )
    }

    /// The position of a board cell in the estimate's units (board frame, the model's pitch).
    pub(crate) fn position(&self, geo: &Geo, rc: usize) -> [f64; 2] {
        let p = cell_position(geo.rows, geo.cols, self.config.pitch, rc / geo.cols, rc % geo.cols);
        [p[0] as f64, p[1] as f64]
    }
}

impl Core<f32> {
    /// One agent's estimate of the centre in the board frame, flat cell `g` of a batch: the
    /// agent crate's [`Readout::agent_estimate`](ncasense_agent::Readout::agent_estimate).
    pub(crate) fn agent_estimate(&self, geo: &Geo, state: &[f32], g: usize) -> [f32; 2] {
        let c = self.dims.c;
        let board = self.config.board(geo.rows, geo.cols);
        self.config.readout().agent_estimate(board.position(g % geo.cells()), &state[g * c..(g + 1) * c])
    }

    /// The board estimate of each sample: the agent crate's
    /// [`Readout::board_estimate`](ncasense_agent::Readout::board_estimate), `None` where no
    /// agent counts.
    pub(crate) fn mean_estimates(
        &self,
        geo: &Geo,
        state: &[f32],
        alive: Option<&[bool]>,
        out: &mut Vec<Option<[f32; 2]>>,
    ) {
        let cells = geo.cells();
        let c = self.dims.c;
        let batch = state.len() / (cells * c);
        let (readout, board) = (self.config.readout(), self.config.board(geo.rows, geo.cols));
        out.clear();
        for b in 0..batch {
            let states = &state[b * cells * c..(b + 1) * cells * c];
            let alive = alive.map(|a| &a[b * cells..(b + 1) * cells]);
            out.push(readout.board_estimate(&board, states, alive));
        }
    }

    /// [`Core::mean_estimates`] with the agents' spread: the agent crate's
    /// [`Readout::board_estimate_with_spread`](ncasense_agent::Readout::board_estimate_with_spread).
    pub(crate) fn spread_estimates(
        &self,
        geo: &Geo,
        state: &[f32],
        alive: Option<&[bool]>,
    ) -> Vec<Option<ncasense_agent::SpreadEstimate>> {
        let (cells, c) = (geo.cells(), self.dims.c);
        let (readout, board) = (self.config.readout(), self.config.board(geo.rows, geo.cols));
        (0..state.len() / (cells * c))
            .map(|b| {
                let alive = alive.map(|a| &a[b * cells..(b + 1) * cells]);
                readout.board_estimate_with_spread(&board, &state[b * cells * c..(b + 1) * cells * c], alive)
            })
            .collect()
    }
}
