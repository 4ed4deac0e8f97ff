//! The cell state layout: which channels hold the estimate, the constants, the sensor reading
//! and the hidden memory. The layout is data, not scattered indices: every other piece asks the
//! layout where a group of channels lives.

use core::ops::Range;

use crate::MAX_CHANNELS;

/// How a cell's state vector is divided into channel groups, in this order:
/// estimate `E` (updated), constants (the cell's own position; never updated), sensor `V`
/// (written from the coil reading; never updated by the network), hidden `H` (updated).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct StateLayout {
    /// Channels of the estimate `E` (2: x and y).
    pub estimate: usize,
    /// Constant channels (2 for the absolute variant: the cell's own x, y; 0 for relative).
    pub constants: usize,
    /// Sensor channels `V` (1: the coil reading).
    pub sensor: usize,
    /// Hidden channels `H` (10 in the paper).
    pub hidden: usize,
}

/// A layout that no agent can run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LayoutError {
    /// The estimate must have at least one channel.
    NoEstimate,
    /// The sensor group must have at least one channel.
    NoSensor,
    /// More channels than [`MAX_CHANNELS`] in total.
    TooManyChannels {
        /// Channels the layout asks for.
        channels: usize,
        /// The largest supported count.
        max: usize,
    },
}

impl core::fmt::Display for LayoutError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            LayoutError::NoEstimate => write!(f, "state layout needs at least 1 estimate channel"),
            LayoutError::NoSensor => write!(f, "state layout needs at least 1 sensor channel"),
            LayoutError::TooManyChannels { channels, max } => {
                write!(f, "state layout has {channels} channels; accepted range is 1..={max}")
            }
        }
    }
}

/// The two variants of the paper's NCA (SPEC §3).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum Variant {
    /// Real-data model: `E` is an absolute position in board millimetres, initialised to the
    /// cell's own position; every cell updates (subject to the fire mask).
    Absolute,
    /// Scalability model: `E` is an offset from the cell to the centre in tile units,
    /// initialised to zero; only cells whose first sensor channel is `> 0` (contact) update.
    Relative,
}

impl Variant {
    /// Lower-case name used in files and on the command line.
    pub const fn name(self) -> &'static str {
        match self {
            Variant::Absolute => "absolute",
            Variant::Relative => "relative",
        }
    }
}

impl StateLayout {
    /// The paper's real-data layout: E 2, constants 2, sensor 1, hidden 10 (15 channels).
    pub const PAPER_ABSOLUTE: StateLayout = StateLayout { estimate: 2, constants: 2, sensor: 1, hidden: 10 };
    /// The paper's scalability layout: E 2, no constants, sensor 1, hidden 10 (13 channels).
    pub const PAPER_RELATIVE: StateLayout = StateLayout { estimate: 2, constants: 0, sensor: 1, hidden: 10 };

    /// The paper's layout for a variant.
    pub const fn paper(variant: Variant) -> StateLayout {
        match variant {
            Variant::Absolute => Self::PAPER_ABSOLUTE,
            Variant::Relative => Self::PAPER_RELATIVE,
        }
    }

    /// Total channels of one cell's state.
    pub const fn channels(&self) -> usize {
        self.estimate + self.constants + self.sensor + self.hidden
    }

    /// Channels of the estimate `E`.
    pub const fn estimate_range(&self) -> Range<usize> {
        0..self.estimate
    }

    /// Channels of the constants.
    pub const fn constants_range(&self) -> Range<usize> {
        self.estimate..self.estimate + self.constants
    }

    /// Channels of the sensor reading `V`.
    pub const fn sensor_range(&self) -> Range<usize> {
        let s = self.estimate + self.constants;
        s..s + self.sensor
    }

    /// Channels of the hidden memory `H`.
    pub const fn hidden_range(&self) -> Range<usize> {
        let s = self.estimate + self.constants + self.sensor;
        s..s + self.hidden
    }

    /// Length of the perception vector: 3 filters per channel.
    pub const fn perception_width(&self) -> usize {
        crate::FILTERS_PER_CHANNEL * self.channels()
    }

    /// Number of residual outputs of the MLP: one per estimate and hidden channel.
    pub const fn update_width(&self) -> usize {
        self.estimate + self.hidden
    }

    /// The state channel that residual output `k` (0..update_width) is added to:
    /// outputs `0..estimate` go to `E`, the rest to `H`.
    pub const fn update_target(&self, k: usize) -> usize {
        if k < self.estimate {
            k
        } else {
            self.estimate + self.constants + self.sensor + (k - self.estimate)
        }
    }

    /// Check that an agent can run this layout.
    pub const fn check(&self) -> Result<(), LayoutError> {
        if self.estimate == 0 {
            return Err(LayoutError::NoEstimate);
        }
        if self.sensor == 0 {
            return Err(LayoutError::NoSensor);
        }
        if self.channels() > MAX_CHANNELS {
            return Err(LayoutError::TooManyChannels { channels: self.channels(), max: MAX_CHANNELS });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_layout_ranges() {
        let l = StateLayout::PAPER_ABSOLUTE;
        assert_eq!(l.channels(), 15);
        assert_eq!(l.estimate_range(), 0..2);
        assert_eq!(l.constants_range(), 2..4);
        assert_eq!(l.sensor_range(), 4..5);
        assert_eq!(l.hidden_range(), 5..15);
        assert_eq!(l.perception_width(), 45);
        assert_eq!(l.update_width(), 12);
        assert_eq!(l.update_target(1), 1);
        assert_eq!(l.update_target(2), 5);
        assert_eq!(l.update_target(11), 14);
        let r = StateLayout::PAPER_RELATIVE;
        assert_eq!(r.channels(), 13);
        assert_eq!(r.update_target(2), 3);
    }

    #[test]
    fn bad_layouts_are_refused() {
        let mut l = StateLayout::PAPER_ABSOLUTE;
        l.hidden = 40;
        assert_eq!(l.check(), Err(LayoutError::TooManyChannels { channels: 45, max: MAX_CHANNELS }));
        l.hidden = 10;
        l.sensor = 0;
        assert_eq!(l.check(), Err(LayoutError::NoSensor));
    }
}
