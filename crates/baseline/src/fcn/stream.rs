//! The FCN's inference on a board of any size, row by row, in memory linear in the board's
//! width: each 3x3 layer keeps the three input rows its next output row reads, the head's
//! row is pooled as it comes out (an online softmax), and nothing else is stored. A
//! 1000x1000 board with the default network needs [`stream_buffer_bytes`] = about 0.5 MB
//! besides its readings, and `multiply_adds_per_cell` x 10^6 multiply-adds.
//!
//! A [`Window`] runs a part of a larger board as if it were the whole of it, with the cell
//! centres of the larger board. For a board whose only contact is inside the window, a
//! window with [`Window::around_contact`]'s margin of `conv_layers - 1` cells gives exactly
//! the whole board's estimate: only contact cells are pooled, a contact cell's output
//! depends on the cells within `conv_layers` of it, and beyond the window the readings are 0
//! as the padding is (a test checks it against the whole board).

use super::kernels::{head_row, layer_row};
use super::{cell_centre, FcnModel, HEAD_OUTPUTS};

/// A rectangle of a larger board: its size, its first cell on the board, and the board's size
/// (for the cells' centres).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Window {
    /// Rows of the whole board.
    pub board_rows: usize,
    /// Columns of the whole board.
    pub board_cols: usize,
    /// The window's first row on the board.
    pub row0: usize,
    /// The window's first column on the board.
    pub col0: usize,
    /// Rows of the window.
    pub rows: usize,
    /// Columns of the window.
    pub cols: usize,
}

impl Window {
    /// The whole `rows x cols` board.
    pub fn whole(rows: usize, cols: usize) -> Self {
        Window { board_rows: rows, board_cols: cols, row0: 0, col0: 0, rows, cols }
    }

    /// The bounding box of `cells` (row, col) with `margin` cells around it, clipped to the
    /// `rows x cols` board (the whole board when `cells` is empty).
    pub fn around(rows: usize, cols: usize, cells: &[(usize, usize)], margin: usize) -> Self {
        if cells.is_empty() {
            return Self::whole(rows, cols);
        }
        let r0 = cells.iter().map(|c| c.0).min().unwrap_or(0).saturating_sub(margin);
        let c0 = cells.iter().map(|c| c.1).min().unwrap_or(0).saturating_sub(margin);
        let r1 = (cells.iter().map(|c| c.0).max().unwrap_or(0) + margin).min(rows.saturating_sub(1));
        let c1 = (cells.iter().map(|c| c.1).max().unwrap_or(0) + margin).min(cols.saturating_sub(1));
        Window { board_rows: rows, board_cols: cols, row0: r0, col0: c0, rows: r1 + 1 - r0, cols: c1 + 1 - c0 }
    }

    /// [`Self::around`] with the margin that makes the window's estimate the whole board's
    /// for `model` (its `conv_layers - 1`), when `cells` are all the board's contact cells.
    pub fn around_contact(model: &FcnModel, rows: usize, cols: usize, cells: &[(usize, usize)]) -> Self {
        Self::around(rows, cols, cells, model.config.conv_layers.saturating_sub(1))
    }

    /// Cells of the window.
    pub fn cells(&self) -> usize {
        self.rows * self.cols
    }
}

/// An online softmax-weighted mean: the running maximum logit keeps the exponentials in
/// range, whatever the number of cells.
#[derive(Clone, Copy, Debug)]
struct OnlineMean {
    max: f64,
    total: f64,
    sum: [f64; 2],
    cells: usize,
}

impl OnlineMean {
    fn new() -> Self {
        OnlineMean { max: f64::NEG_INFINITY, total: 0.0, sum: [0.0; 2], cells: 0 }
    }

    fn add(&mut self, logit: f64, q: [f64; 2]) {
        if logit > self.max {
            let s = (self.max - logit).exp();
            self.total *= s;
            self.sum = [self.sum[0] * s, self.sum[1] * s];
            self.max = logit;
        }
        let e = (logit - self.max).exp();
        self.total += e;
        self.sum = [self.sum[0] + e * q[0], self.sum[1] + e * q[1]];
        self.cells += 1;
    }

    fn mean(&self) -> [f64; 2] {
        [self.sum[0] / self.total, self.sum[1] / self.total]
    }
}

/// Bytes of the buffers [`estimate`] allocates for a board `cols` wide (three input rows per
/// layer, one output row, one head row; the readings are the caller's).
pub fn stream_buffer_bytes(model: &FcnModel, cols: usize) -> usize {
    let c = &model.config;
    let rings: usize = (0..c.conv_layers).map(|l| 3 * c.layer_inputs(l) * cols).sum();
    4 * (rings + c.channels * cols + HEAD_OUTPUTS * cols)
}

/// The estimate of the board part `window` whose readings are `reading` (`window.rows x
/// window.cols`, row-major), in the whole board's frame; `None` when the answer is not finite
/// or the window is empty.
///
/// # Panics
/// If `reading` is shorter than the window or the model's tensors do not fit its config.
pub fn estimate(model: &FcnModel, reading: &[f32], window: &Window) -> Option<[f32; 2]> {
    let c = &model.config;
    let (rows, cols, k, layers) = (window.rows, window.cols, c.channels, c.conv_layers);
    if rows == 0 || cols == 0 {
        return None;
    }
    assert!(reading.len() >= rows * cols, "FCN window readings");
    let p = &model.tensors;
    // rings[l][slot]: input row j of layer l lives in slot j % 3.
    let mut rings: Vec<[Vec<f32>; 3]> =
        (0..layers).map(|l| std::array::from_fn(|_| vec![0.0; c.layer_inputs(l) * cols])).collect();
    let mut out = vec![0.0f32; k * cols];
    let mut head = vec![0.0f32; HEAD_OUTPUTS * cols];
    let inv_scale = 1.0 / c.input_scale;
    let (mut contact, mut every) = (OnlineMean::new(), OnlineMean::new());
    let pitch = c.pitch as f64;
    for t in 0..rows + layers {
        if t < rows {
            for (x, r) in rings[0][t % 3].iter_mut().zip(&reading[t * cols..(t + 1) * cols]) {
                *x = r * inv_scale;
            }
        }
        for l in 0..layers {
            // Layer l's output row u = t - l - 1, once its input row u + 1 is in.
            let Some(u) = t.checked_sub(l + 1).filter(|u| *u < rows) else { continue };
            let cin = c.layer_inputs(l);
            let inputs: [Option<&[f32]>; 3] = std::array::from_fn(|ky| {
                let j = (u + ky).checked_sub(1)?;
                (j < rows).then(|| rings[l][j % 3].as_slice())
            });
            layer_row(cin, cols, &p[2 * l], &p[2 * l + 1], inputs, &mut out);
            if l + 1 < layers {
                rings[l + 1][u % 3].copy_from_slice(&out);
                continue;
            }
            head_row(&p[2 * layers], &p[2 * layers + 1], cols, &out, &mut head);
            let (br, bc) = (window.board_rows, window.board_cols);
            for col in 0..cols {
                let centre = cell_centre(br, bc, c.pitch, window.row0 + u, window.col0 + col);
                let q = [
                    centre[0] as f64 + pitch * head[cols + col] as f64,
                    centre[1] as f64 + pitch * head[2 * cols + col] as f64,
                ];
                let logit = head[col] as f64;
                every.add(logit, q);
                if reading[u * cols + col] > 0.0 {
                    contact.add(logit, q);
                }
            }
        }
    }
    let pooled = if contact.cells > 0 { contact } else { every };
    let m = pooled.mean();
    let e = [m[0] as f32, m[1] as f32];
    e.iter().all(|v| v.is_finite()).then_some(e)
}

#[cfg(test)]
mod tests {
    use super::super::kernels::{forward, Workspace};
    use super::super::FcnConfig;
    use super::*;
    use rand::{Rng, SeedableRng};

    fn model(seed: u64, layers: usize) -> FcnModel {
        let c = FcnConfig { channels: 5, conv_layers: layers, pitch: 1.5, input_scale: 0.8 };
        FcnModel::new(c, &mut rand_chacha::ChaCha8Rng::seed_from_u64(seed))
    }

    /// The streaming pass gives the whole-board pass's estimate (the trainer's), with and
    /// without contact cells, on boards narrower and wider than tall.
    #[test]
    fn streaming_equals_the_whole_board_pass() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for (layers, rows, cols) in [(3, 4, 4), (2, 7, 3), (4, 3, 9), (1, 1, 5)] {
            let m = model(layers as u64, layers);
            for zeros in [false, true] {
                let reading: Vec<f32> = (0..rows * cols)
                    .map(|_| if zeros || rng.gen_bool(0.5) { 0.0 } else { rng.gen_range(0.0..2.0) })
                    .collect();
                let mut ws = Workspace::new(&m.config, 1, rows, cols);
                forward(&m.config, &m.tensors, &reading, &mut ws);
                let s = m.predict(rows, cols, &reading).unwrap();
                for a in 0..2 {
                    assert!(
                        (s[a] - ws.estimates()[a]).abs() < 1e-4,
                        "{layers} {rows}x{cols}: {s:?} vs {:?}",
                        ws.estimates()
                    );
                }
            }
        }
    }

    /// A window around the contact with the model's margin gives the whole board's estimate.
    #[test]
    fn the_contact_window_is_exact() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        for layers in [1, 2, 3] {
            let m = model(10 + layers as u64, layers);
            for _ in 0..5 {
                let n = 20;
                let (r, c) = (rng.gen_range(0..n - 1), rng.gen_range(0..n - 2));
                let cells = [(r, c), (r, c + 1), (r + 1, c + 1), (r, c + 2)];
                let mut board = vec![0.0f32; n * n];
                for &(a, b) in &cells {
                    board[a * n + b] = 1.0;
                }
                let whole = m.predict(n, n, &board).unwrap();
                let w = Window::around_contact(&m, n, n, &cells);
                let part: Vec<f32> = (0..w.rows)
                    .flat_map(|i| board[(w.row0 + i) * n + w.col0..(w.row0 + i) * n + w.col0 + w.cols].to_vec())
                    .collect();
                let windowed = estimate(&m, &part, &w).unwrap();
                for a in 0..2 {
                    assert!((whole[a] - windowed[a]).abs() < 1e-4, "{layers}: {whole:?} vs {windowed:?} ({w:?})");
                }
            }
        }
        // The margin is needed: one cell less differs (for a model with 3 layers).
        let m = model(20, 3);
        let n = 12;
        let cells = [(5, 5), (5, 6), (6, 5), (6, 6)];
        let mut board = vec![0.0f32; n * n];
        cells.iter().for_each(|&(a, b)| board[a * n + b] = 1.0);
        let w = Window::around(n, n, &cells, 1);
        let part: Vec<f32> = (0..w.rows)
            .flat_map(|i| board[(w.row0 + i) * n + w.col0..(w.row0 + i) * n + w.col0 + w.cols].to_vec())
            .collect();
        let (whole, narrow) = (m.predict(n, n, &board).unwrap(), estimate(&m, &part, &w).unwrap());
        assert!((whole[0] - narrow[0]).abs() + (whole[1] - narrow[1]).abs() > 1e-5);
    }

    #[test]
    fn buffers_grow_with_the_width_only() {
        let m = model(1, 3);
        assert_eq!(stream_buffer_bytes(&m, 1000), 4 * 1000 * (3 * (1 + 5 + 5) + 5 + 3));
        assert_eq!(m.predict(0, 4, &[]), None);
        assert_eq!(
            Window::around(10, 10, &[(0, 9)], 2),
            Window { board_rows: 10, board_cols: 10, row0: 0, col0: 7, rows: 3, cols: 3 }
        );
    }
}
