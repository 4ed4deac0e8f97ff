//! The part of one firing that every [`CellRule`](crate::CellRule) shares: copy the centre
//! state, skip an inactive cell, add the residual to the estimate and hidden channels. The
//! f32 [`UpdateRule`](crate::UpdateRule) and the int8 [`QuantizedRule`](crate::QuantizedRule)
//! differ only in how they compute the residual, which they pass in, and share the count of
//! multiply-adds of a firing ([`MultiplyAdds`]).

use crate::layout::{StateLayout, Variant};
use crate::perception::Neighbourhood;
use crate::readout::is_active;
use crate::MAX_CHANNELS;

/// One firing: `out[..channels]` becomes the centre state of `block` (`9 * channels` numbers,
/// see [`crate::perceive`]) plus, when the cell is active, the residual that `residual` writes
/// to `delta[..update_width]` for that block, added to the channels of
/// [`StateLayout::update_target`]. `residual` is not called for an inactive cell.
pub(crate) fn fire(
    layout: &StateLayout,
    variant: Variant,
    block: &[f32],
    out: &mut [f32],
    residual: impl FnOnce(&[f32], &mut [f32]),
) {
    let c = layout.channels();
    let centre = &block[4 * c..5 * c];
    out[..c].copy_from_slice(centre);
    if !is_active(layout, variant, centre) {
        return;
    }
    let mut delta = [0.0f32; MAX_CHANNELS];
    residual(block, &mut delta);
    for (k, d) in delta[..layout.update_width()].iter().enumerate() {
        out[layout.update_target(k)] += d;
    }
}

/// The multiply-adds of one firing (one cell update), by part.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct MultiplyAdds {
    /// The fixed perception: one per tap of the neighbourhood and perception feature
    /// (`taps * 3C`; 405 for the paper's Chebyshev rule).
    pub perception: usize,
    /// The two dense layers (`3C * hidden + hidden * update_width`; 7,296 for the paper).
    pub dense: usize,
}

impl MultiplyAdds {
    /// The multiply-adds of one firing of a rule with `hidden_units` hidden units.
    pub const fn of(layout: &StateLayout, neighbourhood: Neighbourhood, hidden_units: usize) -> Self {
        let pw = layout.perception_width();
        MultiplyAdds {
            perception: neighbourhood.taps() * pw,
            dense: hidden_units * pw + layout.update_width() * hidden_units,
        }
    }

    /// Perception plus both layers.
    pub const fn total(&self) -> usize {
        self.perception + self.dense
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::BLOCK_CELLS;

    /// A block whose centre cell (index 4) holds `centre` and every other number is -1.
    fn block_with_centre(layout: &StateLayout, centre: &[f32]) -> [f32; BLOCK_CELLS * MAX_CHANNELS] {
        let c = layout.channels();
        let mut block = [-1.0f32; BLOCK_CELLS * MAX_CHANNELS];
        block[4 * c..5 * c].copy_from_slice(centre);
        block
    }

    #[test]
    fn residual_goes_to_estimate_and_hidden_only() {
        // E 2, constants 1, sensor 1, hidden 2: the residual's 4 outputs land on 0, 1, 4, 5.
        let layout = StateLayout { estimate: 2, constants: 1, sensor: 1, hidden: 2 };
        let centre = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
        let block = block_with_centre(&layout, &centre);
        let mut out = [0.0f32; 6];
        let mut seen_len = 0;
        fire(&layout, Variant::Absolute, &block[..9 * 6], &mut out, |b, delta| {
            seen_len = b.len();
            for (k, d) in delta[..4].iter_mut().enumerate() {
                *d = 10.0 * (k + 1) as f32;
            }
        });
        assert_eq!(seen_len, 9 * 6, "the residual sees the whole block");
        assert_eq!(out, [11.0, 22.0, 3.0, 4.0, 35.0, 46.0]);
    }

    #[test]
    fn multiply_adds_of_the_paper_rule() {
        // 45 features, 128 hidden units, 12 residual outputs.
        let l = StateLayout::PAPER_ABSOLUTE;
        let m = MultiplyAdds::of(&l, Neighbourhood::Chebyshev, 128);
        assert_eq!((m.perception, m.dense), (405, 7296));
        assert_eq!(m.total(), 9 * 45 + 128 * 45 + 12 * 128);
        assert_eq!(MultiplyAdds::of(&l, Neighbourhood::Manhattan, 128).total(), 5 * 45 + 128 * 45 + 12 * 128);
    }

    #[test]
    fn an_inactive_relative_cell_keeps_its_state_without_computing() {
        let layout = StateLayout { estimate: 2, constants: 0, sensor: 1, hidden: 1 };
        let mut out = [9.0f32; 4];
        for (reading, expect) in [(0.0, [0.5, -0.5, 0.0, 2.0]), (3.0, [1.5, 0.5, 3.0, 3.0])] {
            let centre = [0.5, -0.5, reading, 2.0];
            let block = block_with_centre(&layout, &centre);
            let mut called = false;
            fire(&layout, Variant::Relative, &block[..9 * 4], &mut out, |_, delta| {
                called = true;
                delta[..3].fill(1.0);
            });
            assert_eq!(called, reading > 0.0);
            assert_eq!(out, expect);
            assert_eq!(is_active(&layout, Variant::Relative, &centre), reading > 0.0);
            assert!(is_active(&layout, Variant::Absolute, &centre));
        }
    }
}
