//! The NCA model: its configuration (state layout, variant, neighbourhood, fire rate, step
//! range, board pitch) and its trainable numbers, with the paper's initialisation.
//!
//! The maths of one agent lives in [`ncasense_agent`]; a model here owns the weights and lends
//! them to an [`UpdateRule`]. Weight files (safetensors with PyTorch names) are read and written
//! by the [`io`] submodule; [`notation`] reads settings given as text; [`readings`] parses board
//! readings as text (the `ncasense-engine` crate runs a model on them); [`precision`] and
//! [`precision_report`] measure and print what int8 costs; [`uncertainty`] is the stated
//! radius's calibration a model carries.
#![forbid(unsafe_code)]
#![deny(missing_docs)]

use ncasense_agent::{BoardGeometry, MlpWeights, Neighbourhood, Readout, RuleError, StateLayout, UpdateRule, Variant};
use rand::Rng;
use serde::{Deserialize, Serialize};

pub mod io;
pub mod notation;
pub mod precision;
pub mod precision_report;
pub mod quantize;
pub mod readings;
pub mod uncertainty;

pub use uncertainty::{CalibratedUncertainty, CalibrationMethod};

/// The most cells a board may have (`rows * cols`, 4,194,304 = 2048 x 2048), wherever a board
/// size comes from a flag or a file: a board state of the paper's 15 channels is then at most
/// 252 MB of `f32`. Checked by [`board_cells`] before any buffer is sized.
pub const MAX_BOARD_CELLS: usize = 1 << 22;

/// A board size outside `1 <= rows, cols` and `rows * cols <= MAX_BOARD_CELLS`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[error(
    "board {rows} x {cols}: accepted: rows, cols >= 1 and rows * cols <= {max} (MAX_BOARD_CELLS, e.g. 2048 x 2048)",
    max = MAX_BOARD_CELLS
)]
pub struct BoardSizeError {
    /// Rows asked for.
    pub rows: usize,
    /// Columns asked for.
    pub cols: usize,
}

/// The cells of a `rows x cols` board, checked without overflow against [`MAX_BOARD_CELLS`].
pub fn board_cells(rows: usize, cols: usize) -> Result<usize, BoardSizeError> {
    match rows.checked_mul(cols) {
        Some(cells) if rows >= 1 && cols >= 1 && cells <= MAX_BOARD_CELLS => Ok(cells),
        _ => Err(BoardSizeError { rows, cols }),
    }
}

/// Half-open range `[min, max)` of the number of NCA steps per run, drawn uniformly.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct StepRange {
    /// Fewest steps (inclusive).
    pub min: usize,
    /// Most steps (exclusive).
    pub max: usize,
}

impl StepRange {
    /// The paper's range, 15..30.
    pub const PAPER: StepRange = StepRange { min: 15, max: 30 };

    /// Draw a step count uniformly from the range (`min` when the range is empty or a single
    /// value).
    pub fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> usize {
        if self.max <= self.min + 1 {
            self.min
        } else {
            rng.gen_range(self.min..self.max)
        }
    }
}

/// The order of a model's two estimate channels (defined in the agent crate, with the swap
/// [`EstimateOrder::to_xy`]); in configurations and metadata it is written `x-y` or `row-col`.
/// SPEC §3 orders them `(x, y)` and every model this crate trains does; the reference kit's
/// relative models write `(Δrow, Δcol)` (see `tests/fixtures/kit/README.md`).
pub use ncasense_agent::EstimateOrder;

/// Everything about a model except its trained numbers.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct NcaConfig {
    /// Channel groups of a cell's state.
    #[serde(with = "layout_serde")]
    pub layout: StateLayout,
    /// Absolute (real data, mm) or relative (scalability, tiles).
    #[serde(with = "variant_serde")]
    pub variant: Variant,
    /// Which neighbours an agent sees.
    #[serde(with = "neighbourhood_serde")]
    pub neighbourhood: Neighbourhood,
    /// Width of the MLP's hidden layer (128 in the paper).
    pub hidden_units: usize,
    /// Probability that a cell fires on a step (0.8 in the paper).
    pub fire_rate: f32,
    /// Steps per run.
    pub steps: StepRange,
    /// Board pitch in the estimate's units (37.5 mm for the absolute variant, 1 tile for the
    /// relative one).
    pub pitch: f32,
    /// How the two estimate channels are ordered ([`EstimateOrder::XY`] unless the model came
    /// from the reference kit's relative models); read wherever an estimate is read out.
    #[serde(default, with = "estimate_order_serde")]
    pub estimate_order: EstimateOrder,
    /// The calibration of the stated 90 % radius from the agents' spread ([`uncertainty`]);
    /// `None`: uncalibrated, no radius is stated. Metadata key `ncasense_uncertainty`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub uncertainty: Option<CalibratedUncertainty>,
}

impl NcaConfig {
    /// The paper's real-data model: 15 channels, Chebyshev, 128 hidden units, fire rate 0.8,
    /// 15..30 steps, 37.5 mm pitch.
    pub fn paper_absolute() -> Self {
        NcaConfig {
            layout: StateLayout::PAPER_ABSOLUTE,
            variant: Variant::Absolute,
            neighbourhood: Neighbourhood::Chebyshev,
            hidden_units: 128,
            fire_rate: 0.8,
            steps: StepRange::PAPER,
            pitch: 37.5,
            estimate_order: EstimateOrder::XY,
            uncertainty: None,
        }
    }

    /// The paper's scalability model: 13 channels, relative estimate in tiles, pitch 1.
    pub fn paper_relative() -> Self {
        NcaConfig {
            layout: StateLayout::PAPER_RELATIVE,
            variant: Variant::Relative,
            pitch: 1.0,
            ..Self::paper_absolute()
        }
    }

    /// How the agents' estimate is read out of their states: layout, variant and estimate
    /// order, for [`ncasense_agent::Readout`].
    pub fn readout(&self) -> Readout {
        Readout { layout: self.layout, variant: self.variant, order: self.estimate_order }
    }

    /// The geometry of a `rows x cols` board of this model's agents (the model's pitch).
    pub fn board(&self, rows: usize, cols: usize) -> BoardGeometry {
        BoardGeometry { rows, cols, pitch: self.pitch }
    }

    /// Number of trainable parameters: `pw*hu + hu + hu*uw + uw` (7,436 for the paper).
    pub fn parameter_count(&self) -> usize {
        let pw = self.layout.perception_width();
        let uw = self.layout.update_width();
        pw * self.hidden_units + self.hidden_units + self.hidden_units * uw + uw
    }
}

/// A model: configuration plus the two trained layers, row-major as PyTorch stores them.
#[derive(Clone, Debug, PartialEq)]
pub struct NcaModel {
    /// The configuration.
    pub config: NcaConfig,
    /// `[hidden_units][perception_width]`.
    pub w1: Vec<f32>,
    /// `[hidden_units]`.
    pub b1: Vec<f32>,
    /// `[update_width][hidden_units]`.
    pub w2: Vec<f32>,
    /// `[update_width]`.
    pub b2: Vec<f32>,
}

impl NcaModel {
    /// A fresh model with the paper's initialisation (PyTorch's `Conv2d` default: weights and
    /// bias uniform in `±1/sqrt(fan_in)`), except that the last layer's weights are zero.
    pub fn new<R: Rng + ?Sized>(config: NcaConfig, rng: &mut R) -> Self {
        let pw = config.layout.perception_width();
        let uw = config.layout.update_width();
        let hu = config.hidden_units;
        let b1_bound = 1.0 / (pw as f32).sqrt();
        let b2_bound = 1.0 / (hu as f32).sqrt();
        let w1 = (0..hu * pw).map(|_| rng.gen_range(-b1_bound..b1_bound)).collect();
        let b1 = (0..hu).map(|_| rng.gen_range(-b1_bound..b1_bound)).collect();
        let w2 = vec![0.0; uw * hu];
        let b2 = (0..uw).map(|_| rng.gen_range(-b2_bound..b2_bound)).collect();
        NcaModel { config, w1, b1, w2, b2 }
    }

    /// A model with every weight drawn uniformly from `±scale` (last layer included), for
    /// tests of the maths: the paper's zero last layer would hide most of it.
    pub fn random<R: Rng + ?Sized>(config: NcaConfig, scale: f32, rng: &mut R) -> Self {
        let mut m = Self::new(config, rng);
        for v in m.w1.iter_mut().chain(&mut m.b1).chain(&mut m.w2).chain(&mut m.b2) {
            *v = rng.gen_range(-scale..scale);
        }
        m
    }

    /// Borrow the weights as the agent crate's update rule (checks every length).
    pub fn rule(&self) -> Result<UpdateRule<'_>, RuleError> {
        UpdateRule::new(
            self.config.layout,
            self.config.neighbourhood,
            self.config.variant,
            MlpWeights {
                hidden_units: self.config.hidden_units,
                w1: &self.w1,
                b1: &self.b1,
                w2: &self.w2,
                b2: &self.b2,
            },
        )
    }

    /// All trainable numbers, in the order w1, b1, w2, b2.
    pub fn parameters(&self) -> [&[f32]; 4] {
        [&self.w1, &self.b1, &self.w2, &self.b2]
    }

    /// All trainable numbers, mutable, in the order w1, b1, w2, b2.
    pub fn parameters_mut(&mut self) -> [&mut [f32]; 4] {
        [&mut self.w1, &mut self.b1, &mut self.w2, &mut self.b2]
    }
}

mod layout_serde {
    use ncasense_agent::StateLayout;
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    #[derive(Serialize, Deserialize)]
    struct Layout {
        estimate: usize,
        constants: usize,
        sensor: usize,
        hidden: usize,
    }

    pub fn serialize<S: Serializer>(l: &StateLayout, s: S) -> Result<S::Ok, S::Error> {
        Layout { estimate: l.estimate, constants: l.constants, sensor: l.sensor, hidden: l.hidden }.serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<StateLayout, D::Error> {
        let l = Layout::deserialize(d)?;
        Ok(StateLayout { estimate: l.estimate, constants: l.constants, sensor: l.sensor, hidden: l.hidden })
    }
}

mod variant_serde {
    use ncasense_agent::Variant;
    use serde::{de::Error, Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(v: &Variant, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(v.name())
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Variant, D::Error> {
        let name = String::deserialize(d)?;
        match name.as_str() {
            "absolute" => Ok(Variant::Absolute),
            "relative" => Ok(Variant::Relative),
            other => Err(D::Error::custom(format!("variant {other:?}; accepted: absolute, relative"))),
        }
    }
}

mod neighbourhood_serde {
    use ncasense_agent::Neighbourhood;
    use serde::{de::Error, Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(n: &Neighbourhood, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(n.name())
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Neighbourhood, D::Error> {
        let name = String::deserialize(d)?;
        Neighbourhood::from_name(&name)
            .ok_or_else(|| D::Error::custom(format!("neighbourhood {name:?}; accepted: chebyshev, manhattan")))
    }
}

mod estimate_order_serde {
    use ncasense_agent::EstimateOrder;
    use serde::{de::Error, Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(o: &EstimateOrder, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(o.name())
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<EstimateOrder, D::Error> {
        let name = String::deserialize(d)?;
        EstimateOrder::from_name(&name)
            .ok_or_else(|| D::Error::custom(format!("estimate order {name:?}; accepted: {}", EstimateOrder::NAMES)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn board_cells_are_checked_without_overflow() {
        assert_eq!(board_cells(4, 4), Ok(16));
        assert_eq!(board_cells(2048, 2048), Ok(MAX_BOARD_CELLS));
        assert!(board_cells(2048, 2049).is_err());
        assert!(board_cells(0, 16).is_err() && board_cells(16, 0).is_err());
        // 2^60 + 1 rows of 16 wraps to 16 in release arithmetic.
        let e = board_cells(1_152_921_504_606_846_977, 16).unwrap_err();
        assert!(e.to_string().contains("1152921504606846977 x 16") && e.to_string().contains("4194304"), "{e}");
        assert!(board_cells(100_000, 100_000).is_err());
    }

    #[test]
    fn paper_parameter_count_and_init() {
        let c = NcaConfig::paper_absolute();
        assert_eq!(c.parameter_count(), 7436);
        let m = NcaModel::new(c, &mut rand_chacha::ChaCha8Rng::seed_from_u64(1));
        assert!(m.w2.iter().all(|&w| w == 0.0), "last layer weights start at zero");
        assert!(m.b2.iter().any(|&b| b != 0.0), "last layer bias keeps the default init");
        let bound = 1.0 / 45f32.sqrt();
        assert!(m.w1.iter().all(|w| w.abs() <= bound));
        assert!(m.rule().is_ok());
    }

    #[test]
    fn config_round_trips_through_json() {
        let c = NcaConfig::paper_relative();
        let s = serde_json::to_string(&c).unwrap();
        assert!(s.contains("\"relative\""));
        let back: NcaConfig = serde_json::from_str(&s).unwrap();
        assert_eq!(back, c);
        // Configurations written before the estimate order existed read as (x, y).
        let old = s.replace(",\"estimate_order\":\"x-y\"", "");
        assert_ne!(old, s);
        assert_eq!(serde_json::from_str::<NcaConfig>(&old).unwrap(), c);
    }

    #[test]
    fn estimate_orders_are_written_by_name() {
        let mut c = NcaConfig::paper_relative();
        c.estimate_order = EstimateOrder::RowCol;
        let s = serde_json::to_string(&c).unwrap();
        assert!(s.contains("\"estimate_order\":\"row-col\""), "{s}");
        assert_eq!(serde_json::from_str::<NcaConfig>(&s).unwrap(), c);
        let bad = s.replace("row-col", "y-x");
        let err = serde_json::from_str::<NcaConfig>(&bad).unwrap_err().to_string();
        assert!(err.contains("\"y-x\"") && err.contains("accepted: x-y, row-col"), "{err}");
        assert_eq!(c.readout().order, EstimateOrder::RowCol);
        assert_eq!(c.board(4, 5).cells(), 20);
    }
}
