//! Reading the board position out of the agents: the one definition of an agent's estimate,
//! of which agents count, and of the board's estimate. The batched engine, inference,
//! quantization, the experiments and the swarm all call these (or are tested against them).
//!
//! # The definitions
//!
//! * **Estimate order** ([`EstimateOrder`]): the two estimate channels `E[0], E[1]` are
//!   `(x, y)` (SPEC §3) or, for the reference kit's relative models, `(Δrow, Δcol)`; either way
//!   they are read as `(x, y)` in the board frame.
//! * **One agent's estimate** ([`Readout::agent_estimate`]): for the absolute variant `E` itself
//!   (a position in the board frame); for the relative variant the cell's position plus `E`.
//!   `E` is *not* scaled by the pitch: the pitch is given in the estimate's units (37.5 mm for
//!   the absolute model, 1 tile for the relative one, as the model's configuration and weight
//!   files state it), so a relative `E` in tiles and a cell position at pitch 1 add up in tiles,
//!   the units SPEC §3 scores the scalability experiment in.
//! * **Activity** ([`is_active`]): an absolute-variant agent always updates and counts; a
//!   relative-variant agent only at contact, first sensor channel `> 0`.
//! * **Board estimate** ([`Readout::board_estimate`]): the mean of the estimates of the agents
//!   that count: alive and active. Dead agents never count. When no agent counts (a relative
//!   board without contact, or every agent dead) there is no estimate: `None`, never NaN and
//!   never a fall-back to other agents.
//! * **Spread** ([`Readout::board_estimate_with_spread`], [`EstimateMean::spread`]): the
//!   root-mean-square distance of the counted agents' estimates from the board estimate,
//!   `sqrt(mean |e_i - mean|²)`, in the estimate's units: how far the agents disagree, the
//!   input of the stated uncertainty ([`crate::uncertainty`]).

use crate::geometry::BoardGeometry;
use crate::layout::{StateLayout, Variant};

/// The order of a model's two estimate channels `E[0], E[1]`.
///
/// SPEC §3 orders them `(x, y)` in the board frame (`x` along the columns, `y` along the rows,
/// growing with the row index). The reference kit's relative (`Scalability`) model instead
/// outputs `(Δrow, Δcol)`: the offset along the row index first, then along the column index,
/// in tiles. Since the board frame's `y` grows with the row index and `x` with the column index,
/// such an estimate reads as `(x, y) = (E[1], E[0])`. Only the relative variant may be `RowCol`:
/// an absolute estimate starts at the cell's `(x, y)`, so its order is fixed.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum EstimateOrder {
    /// `E = (x, y)` (SPEC §3).
    #[default]
    XY,
    /// `E = (Δrow, Δcol)`, the reference kit's relative models.
    RowCol,
}

impl EstimateOrder {
    /// Every order with its name, for error messages.
    pub const NAMES: &'static str = "x-y, row-col";

    /// The name used in metadata and on the command line: `x-y` or `row-col`.
    pub const fn name(self) -> &'static str {
        match self {
            EstimateOrder::XY => "x-y",
            EstimateOrder::RowCol => "row-col",
        }
    }

    /// Parse a name (`x-y` or `row-col`; `xy` and `rowcol` are accepted too).
    pub fn from_name(name: &str) -> Option<Self> {
        match name.trim() {
            "x-y" | "xy" => Some(EstimateOrder::XY),
            "row-col" | "rowcol" => Some(EstimateOrder::RowCol),
            _ => None,
        }
    }

    /// The estimate channels `e = [E[0], E[1]]` as `(x, y)` (an offset for the relative
    /// variant).
    pub fn to_xy<T>(self, e: [T; 2]) -> [T; 2] {
        let [a, b] = e;
        match self {
            EstimateOrder::XY => [a, b],
            EstimateOrder::RowCol => [b, a],
        }
    }

    /// An `(x, y)` pair (a training target) in this order, as the estimate channels hold it:
    /// the inverse of [`EstimateOrder::to_xy`] (the swap is its own inverse).
    pub fn from_xy<T>(self, xy: [T; 2]) -> [T; 2] {
        self.to_xy(xy)
    }
}

/// Whether a cell with this state updates when it fires, and counts for the board estimate:
/// always for the absolute variant; only at contact (first sensor channel `> 0`) for the
/// relative one.
///
/// # Panics
/// If `state` is shorter than the layout's first sensor channel.
pub fn is_active(layout: &StateLayout, variant: Variant, state: &[f32]) -> bool {
    is_active_reading(variant, state[layout.sensor_range().start])
}

/// [`is_active`] for a cell whose first sensor channel reads `reading`.
pub fn is_active_reading(variant: Variant, reading: f32) -> bool {
    match variant {
        Variant::Absolute => true,
        Variant::Relative => reading > 0.0,
    }
}

/// What the readout of a model needs: its layout, variant and estimate order.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Readout {
    /// Where the estimate and sensor channels are.
    pub layout: StateLayout,
    /// Absolute (`E` is a position) or relative (`E` is an offset from the cell).
    pub variant: Variant,
    /// How the estimate channels are ordered.
    pub order: EstimateOrder,
}

impl Readout {
    /// The estimate channels of `state` as `(x, y)`, unscaled: `E[0]`, `E[1]` in the
    /// [`EstimateOrder`], zero for a channel the layout does not have.
    ///
    /// # Panics
    /// If `state` is shorter than the layout's estimate channels.
    pub fn estimate_xy(&self, state: &[f32]) -> [f32; 2] {
        let mut e = [0.0f32; 2];
        for (dst, ch) in e.iter_mut().zip(self.layout.estimate_range()) {
            *dst = state[ch];
        }
        self.order.to_xy(e)
    }

    /// One agent's estimate of the centre in the board frame, for the cell at `position`
    /// ([`crate::cell_position`] with the model's pitch): `E` for the absolute variant, the
    /// position plus `E` for the relative one (see the [module docs](self)). Given whether or
    /// not the agent counts ([`Readout::counts`]).
    ///
    /// # Panics
    /// If `state` is shorter than the layout's estimate channels.
    pub fn agent_estimate(&self, position: [f32; 2], state: &[f32]) -> [f32; 2] {
        let e = self.estimate_xy(state);
        match self.variant {
            Variant::Absolute => e,
            Variant::Relative => [position[0] + e[0], position[1] + e[1]],
        }
    }

    /// Whether an agent with this state counts for the board estimate when alive
    /// ([`is_active`]).
    pub fn counts(&self, state: &[f32]) -> bool {
        is_active(&self.layout, self.variant, state)
    }

    /// The board estimate of one board's states (`[rows][cols][channels]`, row-major):
    /// the mean of the estimates of the agents that are alive (`alive[cell]`, all when
    /// `None`) and [active](is_active); `None` when no agent counts.
    ///
    /// # Panics
    /// If `states` is shorter than `geometry.cells() * channels` or `alive` shorter than
    /// `geometry.cells()`.
    pub fn board_estimate(&self, geometry: &BoardGeometry, states: &[f32], alive: Option<&[bool]>) -> Option<[f32; 2]> {
        self.counted(geometry, states, alive).mean()
    }

    /// [`Readout::board_estimate`] with the spread of the counted agents' estimates around it
    /// (see the [module docs](self)), in one pass over the board; `None` when no agent counts.
    ///
    /// # Panics
    /// As [`Readout::board_estimate`].
    pub fn board_estimate_with_spread(
        &self,
        geometry: &BoardGeometry,
        states: &[f32],
        alive: Option<&[bool]>,
    ) -> Option<SpreadEstimate> {
        self.counted(geometry, states, alive).with_spread()
    }

    /// The running mean of the estimates of the agents that count (alive and active).
    fn counted(&self, geometry: &BoardGeometry, states: &[f32], alive: Option<&[bool]>) -> EstimateMean {
        let c = self.layout.channels();
        let mut mean = EstimateMean::new();
        for cell in 0..geometry.cells() {
            let state = &states[cell * c..(cell + 1) * c];
            if alive.is_none_or(|a| a[cell]) && self.counts(state) {
                mean.add(self.agent_estimate(geometry.position(cell), state));
            }
        }
        mean
    }
}

/// A board estimate with the spread of the agents' estimates around it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SpreadEstimate {
    /// The mean of the counted agents' estimates ([`Readout::board_estimate`]).
    pub mean: [f32; 2],
    /// Root-mean-square distance of the counted agents' estimates from `mean` (the estimate's
    /// units; 0 for one agent).
    pub spread: f32,
    /// Agents counted.
    pub agents: usize,
}

/// The running mean of the estimates of the agents that count (sums in `f64`), for callers
/// that hold their agents some other way than as one board array (the swarm's per-cell
/// states, the engine's batches).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct EstimateMean {
    sum: [f64; 2],
    /// Sum of `x² + y²` of the estimates, for the spread.
    sum_squares: f64,
    count: usize,
}

impl EstimateMean {
    /// No agent yet.
    pub const fn new() -> Self {
        EstimateMean { sum: [0.0; 2], sum_squares: 0.0, count: 0 }
    }

    /// Count one agent's estimate.
    pub fn add(&mut self, estimate: [f32; 2]) {
        self.sum[0] += f64::from(estimate[0]);
        self.sum[1] += f64::from(estimate[1]);
        let (x, y) = (f64::from(estimate[0]), f64::from(estimate[1]));
        self.sum_squares += x * x + y * y;
        self.count += 1;
    }

    /// Agents counted.
    pub const fn count(&self) -> usize {
        self.count
    }

    /// The mean, `None` when no agent was counted.
    pub fn mean(&self) -> Option<[f32; 2]> {
        (self.count > 0).then(|| {
            let n = self.count as f64;
            [(self.sum[0] / n) as f32, (self.sum[1] / n) as f32]
        })
    }

    /// The root-mean-square distance of the counted estimates from their mean,
    /// `sqrt(mean(x² + y²) - |mean|²)` in `f64` (never negative), `None` when no agent was
    /// counted. In `f64` the one-pass form loses nothing that matters: for estimates within
    /// 10⁴ of the origin its rounding is below 10⁻⁵ of the units.
    pub fn spread(&self) -> Option<f32> {
        (self.count > 0).then(|| {
            let n = self.count as f64;
            let (mx, my) = (self.sum[0] / n, self.sum[1] / n);
            // Rounding may leave a tiny negative variance for agents that agree; NaN stays NaN.
            let variance = self.sum_squares / n - (mx * mx + my * my);
            sqrt(if variance < 0.0 { 0.0 } else { variance }) as f32
        })
    }

    /// The mean, the spread and the count together, `None` when no agent was counted.
    pub fn with_spread(&self) -> Option<SpreadEstimate> {
        Some(SpreadEstimate { mean: self.mean()?, spread: self.spread()?, agents: self.count })
    }
}

/// The square root of `v >= 0` without `std` (`f64::sqrt` is a `std` method): Newton's
/// iteration from a first guess within a factor 2 (the exponent halved), to within a few ulps
/// for normal numbers; 0, infinity and NaN give themselves.
pub(crate) fn sqrt(v: f64) -> f64 {
    if v == 0.0 || !v.is_finite() {
        return v;
    }
    let mut x = f64::from_bits((v.to_bits() >> 1) + (1023u64 << 51));
    for _ in 0..6 {
        x = 0.5 * (x + v / x);
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::board::initial_board;

    const ABS: Readout =
        Readout { layout: StateLayout::PAPER_ABSOLUTE, variant: Variant::Absolute, order: EstimateOrder::XY };
    const REL: Readout =
        Readout { layout: StateLayout::PAPER_RELATIVE, variant: Variant::Relative, order: EstimateOrder::XY };

    #[test]
    fn orders_read_back_as_x_y() {
        assert_eq!(EstimateOrder::XY.to_xy([1.0, 2.0]), [1.0, 2.0]);
        assert_eq!(EstimateOrder::RowCol.to_xy([1.0, 2.0]), [2.0, 1.0]);
        assert_eq!(EstimateOrder::RowCol.from_xy(EstimateOrder::RowCol.to_xy([3, 4])), [3, 4]);
        for o in [EstimateOrder::XY, EstimateOrder::RowCol] {
            assert_eq!(EstimateOrder::from_name(o.name()), Some(o));
        }
        assert_eq!(EstimateOrder::from_name("y-x"), None);
    }

    #[test]
    fn agent_estimates_of_both_variants_and_orders() {
        let mut s = [0.0f32; 15];
        s[..5].copy_from_slice(&[3.0, -4.0, 9.0, 9.0, 0.0]);
        // Absolute: E itself, whatever the position and the reading.
        assert_eq!(ABS.agent_estimate([100.0, 100.0], &s), [3.0, -4.0]);
        assert!(ABS.counts(&s));
        // Relative: the position plus E, not scaled by the pitch (the position already is).
        let mut r = [0.0f32; 13];
        r[..3].copy_from_slice(&[0.25, -0.5, 1.0]);
        assert_eq!(REL.agent_estimate([-0.5, 0.5], &r), [-0.25, 0.0]);
        let kit = Readout { order: EstimateOrder::RowCol, ..REL };
        assert_eq!(kit.agent_estimate([-0.5, 0.5], &r), [-1.0, 0.75]);
        assert!(REL.counts(&r));
        r[2] = 0.0;
        assert!(!REL.counts(&r), "no contact, no count");
        r[2] = -1.0;
        assert!(!REL.counts(&r), "a negative reading is no contact");
        // A one-channel estimate reads its missing y as zero.
        let one = Readout { layout: StateLayout { estimate: 1, constants: 0, sensor: 1, hidden: 0 }, ..REL };
        assert_eq!(one.agent_estimate([1.0, 2.0], &[0.5, 1.0]), [1.5, 2.0]);
    }

    #[test]
    fn board_estimates_count_live_active_agents_only() {
        let g = BoardGeometry { rows: 4, cols: 4, pitch: 37.5 };
        let mut states = [0.0f32; 16 * 15];
        initial_board(&ABS.layout, ABS.variant, &g, &[1.0; 16], &mut states);
        assert_eq!(ABS.board_estimate(&g, &states, None), Some([0.0, 0.0]), "cell positions average to the centre");
        states[0] += 16.0;
        assert_eq!(ABS.board_estimate(&g, &states, None), Some([1.0, 0.0]));
        let mut alive = [true; 16];
        alive[0] = false;
        // Without cell (0, 0) at (-56.25, -56.25) the other 15 average to (3.75, 3.75).
        assert_eq!(ABS.board_estimate(&g, &states, Some(&alive)), Some([3.75, 3.75]));
        assert_eq!(ABS.board_estimate(&g, &states, Some(&[false; 16])), None, "every agent dead");

        let g = BoardGeometry { rows: 4, cols: 4, pitch: 1.0 };
        let mut readings = [0.0f32; 16];
        readings[5] = 1.0; // cell (1, 1) at (-0.5, -0.5) tiles
        let mut states = [0.0f32; 16 * 13];
        initial_board(&REL.layout, REL.variant, &g, &readings, &mut states);
        assert_eq!(REL.board_estimate(&g, &states, None), Some([-0.5, -0.5]), "0 steps: the contact cell itself");
        states[5 * 13] = 0.5;
        assert_eq!(REL.board_estimate(&g, &states, None), Some([0.0, -0.5]));
        alive[5] = false;
        assert_eq!(REL.board_estimate(&g, &states, Some(&alive)), None, "the only contact cell is dead");
        initial_board(&REL.layout, REL.variant, &g, &[0.0; 16], &mut states);
        assert_eq!(REL.board_estimate(&g, &states, None), None, "no contact: no estimate, not the board centre");
    }

    #[test]
    fn spread_is_the_rms_distance_from_the_mean() {
        // Hand computation: (0, 0), (6, 0), (0, 8), (6, 8) have mean (3, 4); every point is
        // 5 from it, so the RMS distance is 5. Three of them, (0, 0), (6, 0), (0, 8): mean
        // (2, 8/3); squared distances 4 + 64/9, 16 + 64/9, 4 + 256/9, mean 8 + 128/9 = 200/9.
        let mut m = EstimateMean::new();
        assert_eq!(m.spread(), None);
        m.add([0.0, 0.0]);
        assert_eq!(m.spread(), Some(0.0), "one agent");
        m.add([6.0, 0.0]);
        m.add([0.0, 8.0]);
        let want = (200.0f64 / 9.0).sqrt() as f32;
        assert!((m.spread().unwrap() - want).abs() < 1e-6, "{:?} vs {want}", m.spread());
        m.add([6.0, 8.0]);
        let s = m.with_spread().unwrap();
        assert_eq!((s.mean, s.agents), ([3.0, 4.0], 4));
        assert!((s.spread - 5.0).abs() < 1e-6, "{}", s.spread);
        // Agents that agree far from the origin: no negative variance, no lost precision.
        let mut far = EstimateMean::new();
        far.add([1000.0, -1000.0]);
        far.add([1000.0, -1000.0]);
        assert_eq!(far.spread(), Some(0.0));
        far.add([1003.0, -996.0]);
        // Mean (1001, -998.667); squared distances 1 + 1.778 (twice) and 4 + 7.111: mean 50/9.
        assert!((far.spread().unwrap() - (50.0f64 / 9.0).sqrt() as f32).abs() < 1e-4, "{:?}", far.spread());
        let mut nan = EstimateMean::new();
        nan.add([f32::NAN, 0.0]);
        assert!(nan.spread().unwrap().is_nan(), "NaN is not hidden as 0");
        for v in [1e-300, 2.0, 1e300, 12345.678] {
            assert!((sqrt(v) / v.sqrt() - 1.0).abs() < 1e-15, "{v}");
        }
    }

    #[test]
    fn board_spread_counts_the_same_agents_as_the_estimate() {
        let g = BoardGeometry { rows: 4, cols: 4, pitch: 37.5 };
        let mut states = [0.0f32; 16 * 15];
        initial_board(&ABS.layout, ABS.variant, &g, &[1.0; 16], &mut states);
        // The 16 cell positions around (0, 0): x and y each take ±18.75, ±56.25, so the mean
        // squared distance is 2 * (18.75² + 56.25²) / 2 = 3515.625.
        let s = ABS.board_estimate_with_spread(&g, &states, None).unwrap();
        assert_eq!((s.mean, s.agents), ([0.0, 0.0], 16));
        assert!((s.spread - 3515.625f32.sqrt()).abs() < 1e-3, "{}", s.spread);
        let mut alive = [false; 16];
        alive[0] = true;
        alive[3] = true; // cells (0, 0) and (0, 3): 112.5 apart along x, each 56.25 from the mean
        let s = ABS.board_estimate_with_spread(&g, &states, Some(&alive)).unwrap();
        assert_eq!((s.mean, s.spread, s.agents), ([0.0, -56.25], 56.25, 2));
        assert_eq!(ABS.board_estimate(&g, &states, Some(&alive)), Some(s.mean));
        assert_eq!(ABS.board_estimate_with_spread(&g, &states, Some(&[false; 16])), None);
    }

    #[test]
    fn running_mean() {
        let mut m = EstimateMean::new();
        assert_eq!(m.mean(), None);
        m.add([1.0, 2.0]);
        m.add([3.0, -2.0]);
        assert_eq!((m.count(), m.mean()), (2, Some([2.0, 0.0])));
    }
}
