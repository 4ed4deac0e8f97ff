//! Helpers to run a whole board of agents, one cell at a time, with nothing but this crate:
//! the board frame ([`BoardGeometry`]), the initial state of a cell and of a board, and a
//! reference step. The batched engine of the
//! `ncasense` library is checked against [`step_board`].

use crate::layout::{StateLayout, Variant};
use crate::rule::UpdateRule;
use crate::state::CellRule;
use crate::{BLOCK_CELLS, MAX_CHANNELS};

pub use crate::geometry::{cell_position, BoardGeometry};

/// Write a whole board's initial state (SPEC §3) into `out` (`[rows][cols][channels]`,
/// row-major): every cell as [`initial_state`] writes it at its [`BoardGeometry::position`],
/// with its `layout.sensor` readings from `readings` (`cells * sensor` numbers, row-major).
///
/// # Panics
/// If `readings` is shorter than `cells * sensor` or `out` shorter than `cells * channels`.
pub fn initial_board(
    layout: &StateLayout,
    variant: Variant,
    geometry: &BoardGeometry,
    readings: &[f32],
    out: &mut [f32],
) {
    let (c, s) = (layout.channels(), layout.sensor);
    for cell in 0..geometry.cells() {
        initial_state(
            layout,
            variant,
            geometry.position(cell),
            &readings[cell * s..(cell + 1) * s],
            &mut out[cell * c..(cell + 1) * c],
        );
    }
}

/// Write a cell's initial state into `out` (`channels` long): for the absolute variant the
/// estimate and the constants are the cell's `position` (the estimate gets `position[k]` for
/// its first two channels, zeros beyond); for the relative variant the estimate is zero. The
/// sensor channels get `reading`, the hidden channels zero.
pub fn initial_state(layout: &StateLayout, variant: Variant, position: [f32; 2], reading: &[f32], out: &mut [f32]) {
    let out = &mut out[..layout.channels()];
    out.fill(0.0);
    if variant == Variant::Absolute {
        for (k, ch) in layout.estimate_range().enumerate().take(2) {
            out[ch] = position[k];
        }
        for (k, ch) in layout.constants_range().enumerate().take(2) {
            out[ch] = position[k];
        }
    }
    for (ch, v) in layout.sensor_range().zip(reading) {
        out[ch] = *v;
    }
}

/// One synchronous-or-masked step of a whole `rows x cols` board, cell by cell.
///
/// `state` and `next` are row-major `[rows][cols][channels]`. A cell fires when
/// `fires(row, col)` is true; otherwise its state is copied unchanged. Cells off the board are
/// zeros. This is the reference the batched engine is tested against; it is not fast.
///
/// # Panics
/// If `state` or `next` is shorter than `rows * cols * channels`.
pub fn step_board(
    rule: &UpdateRule<'_>,
    rows: usize,
    cols: usize,
    state: &[f32],
    fires: impl FnMut(usize, usize) -> bool,
    next: &mut [f32],
) {
    step_board_with(rule, rows, cols, state, fires, next)
}

/// [`step_board`] for any [`CellRule`]: the f32 [`UpdateRule`] or the int8
/// [`QuantizedRule`](crate::QuantizedRule).
///
/// # Panics
/// If `state` or `next` is shorter than `rows * cols * channels`.
pub fn step_board_with<R: CellRule + ?Sized>(
    rule: &R,
    rows: usize,
    cols: usize,
    state: &[f32],
    mut fires: impl FnMut(usize, usize) -> bool,
    next: &mut [f32],
) {
    let c = rule.layout().channels();
    let mut block = [0.0f32; BLOCK_CELLS * MAX_CHANNELS];
    for row in 0..rows {
        for col in 0..cols {
            let at = (row * cols + col) * c;
            if !fires(row, col) {
                next[at..at + c].copy_from_slice(&state[at..at + c]);
                continue;
            }
            gather_block(state, rows, cols, c, row, col, &mut block);
            rule.step(&block[..BLOCK_CELLS * c], &mut next[at..at + c]);
        }
    }
}

/// Copy the 3x3 neighbourhood of (`row`, `col`) into `block` (zeros off the board).
pub fn gather_block(
    state: &[f32],
    rows: usize,
    cols: usize,
    channels: usize,
    row: usize,
    col: usize,
    block: &mut [f32],
) {
    for dy in 0..3 {
        for dx in 0..3 {
            let dst = &mut block[(dy * 3 + dx) * channels..(dy * 3 + dx + 1) * channels];
            let (r, q) = (row as isize + dy as isize - 1, col as isize + dx as isize - 1);
            if r < 0 || q < 0 || r >= rows as isize || q >= cols as isize {
                dst.fill(0.0);
            } else {
                let at = (r as usize * cols + q as usize) * channels;
                dst.copy_from_slice(&state[at..at + channels]);
            }
        }
    }
}

/// Reverse the order of the rows of a row-major grid of `cols` columns in place (row `r` trades
/// places with row `rows - 1 - r`): SPEC §1's row order (row 0 at −y) to the reference kit's
/// (row 0 at +y) and back. A `values` length that is not a multiple of `cols` (or `cols == 0`)
/// leaves `values` as it is and returns `false`.
pub fn flip_rows<T>(values: &mut [T], cols: usize) -> bool {
    if cols == 0 || !values.len().is_multiple_of(cols) {
        return false;
    }
    let rows = values.len() / cols;
    for r in 0..rows / 2 {
        let (top, bottom) = values.split_at_mut((rows - 1 - r) * cols);
        top[r * cols..(r + 1) * cols].swap_with_slice(&mut bottom[..cols]);
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn board_frame_of_the_paper() {
        let p = cell_position(4, 4, 37.5, 0, 0);
        assert_eq!(p, [-56.25, -56.25]);
        let p = cell_position(4, 4, 37.5, 3, 2);
        assert_eq!(p, [18.75, 56.25]);
    }

    #[test]
    fn initial_states() {
        let l = StateLayout::PAPER_ABSOLUTE;
        let mut s = [9.0f32; 15];
        initial_state(&l, Variant::Absolute, [1.0, 2.0], &[3.0], &mut s);
        assert_eq!(&s[..5], &[1.0, 2.0, 1.0, 2.0, 3.0]);
        assert!(s[5..].iter().all(|&v| v == 0.0));
        let l = StateLayout::PAPER_RELATIVE;
        initial_state(&l, Variant::Relative, [1.0, 2.0], &[1.0], &mut s);
        assert_eq!(&s[..3], &[0.0, 0.0, 1.0]);
    }

    #[test]
    fn initial_boards_put_each_cell_at_its_position() {
        let g = BoardGeometry { rows: 2, cols: 3, pitch: 37.5 };
        assert_eq!(g.cells(), 6);
        assert_eq!(g.position(4), cell_position(2, 3, 37.5, 1, 1));
        let l = StateLayout::PAPER_ABSOLUTE;
        let readings = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
        let mut board = [9.0f32; 6 * 15];
        initial_board(&l, Variant::Absolute, &g, &readings, &mut board);
        for cell in 0..6 {
            let mut one = [0.0f32; 15];
            initial_state(&l, Variant::Absolute, g.position(cell), &readings[cell..cell + 1], &mut one);
            assert_eq!(&board[cell * 15..(cell + 1) * 15], &one);
        }
        assert_eq!(&board[5 * 15..5 * 15 + 5], &[37.5, 18.75, 37.5, 18.75, 6.0]);
    }
}
