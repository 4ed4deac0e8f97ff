//! Board geometry: where the coils are, in the board frame of SPEC §1 (origin at the board
//! centre, x growing with the column, y growing with the row, millimetres).
//!
//! Cell centres come from [`ncasense_agent::cell_position`], so the twin, the engine and the
//! data sets agree on where each agent sits.

use serde::{Deserialize, Serialize};

/// The most coils a [`BoardGeometry`] may have (`rows * cols`): 4,194,304 (2048 x 2048), the
/// same bound as the engine's `ncasense_model::MAX_BOARD_CELLS`, so every board the engine can
/// run (the scalability experiment's largest is 1000 x 1000) is a valid geometry, and a
/// `dataset.json` cannot make a loader size per-coil buffers (a `samples.csv` header of
/// `3 * coils` columns) past about 100 MB.
pub const MAX_COILS: usize = 1 << 22;

/// One coil's footprint: an axis-aligned square of side `size` mm centred on its cell.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CoilGeometry {
    /// Row of the coil's cell (0 = smallest y).
    pub row: usize,
    /// Column of the coil's cell (0 = smallest x).
    pub col: usize,
    /// Centre of the coil in the board frame, mm.
    pub centre: [f64; 2],
    /// Side of the coil's square, mm.
    pub size: f64,
}

impl CoilGeometry {
    /// The square as `[x_min, y_min, x_max, y_max]`, mm.
    pub fn rect(&self) -> [f64; 4] {
        let h = self.size / 2.0;
        [self.centre[0] - h, self.centre[1] - h, self.centre[0] + h, self.centre[1] + h]
    }

    /// Area of the coil's square, mm².
    pub fn area(&self) -> f64 {
        self.size * self.size
    }
}

/// Why a [`BoardGeometry`] is not a board.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum GeometryError {
    /// No row or no column.
    #[error("board needs at least 1 row and 1 column, got {rows} x {cols}")]
    NoCoils {
        /// Rows given.
        rows: usize,
        /// Columns given.
        cols: usize,
    },
    /// The pitch is not a positive number.
    #[error("pitch must be a positive number of mm, got {0}")]
    Pitch(f64),
    /// More coils than [`MAX_COILS`] (or `rows * cols` past `usize`).
    #[error("board {rows} x {cols}: accepted: rows * cols <= {max} coils (MAX_COILS, e.g. 2048 x 2048)", max = MAX_COILS)]
    TooManyCoils {
        /// Rows given.
        rows: usize,
        /// Columns given.
        cols: usize,
    },
    /// The coil side is not in (0, pitch].
    #[error("coil size must be in (0, pitch = {pitch}] mm, got {coil_size}")]
    CoilSize {
        /// The pitch, mm.
        pitch: f64,
        /// The coil side given, mm.
        coil_size: f64,
    },
}

/// The grid of coils: rows, columns, coil side and pitch.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct BoardGeometry {
    /// Number of coil rows.
    pub rows: usize,
    /// Number of coil columns.
    pub cols: usize,
    /// Side of each square coil, mm (30 on the paper's board).
    pub coil_size: f64,
    /// Centre-to-centre distance of neighbouring coils, mm (37.5 on the paper's board).
    pub pitch: f64,
}

impl Default for BoardGeometry {
    fn default() -> Self {
        Self::PAPER
    }
}

impl BoardGeometry {
    /// The paper's board: 4 x 4 coils of 30 mm at 37.5 mm pitch.
    pub const PAPER: BoardGeometry = BoardGeometry { rows: 4, cols: 4, coil_size: 30.0, pitch: 37.5 };

    /// Check the numbers: at least one row and column, at most [`MAX_COILS`] coils (computed
    /// without overflow), a positive coil size no larger than the pitch (coils must not
    /// overlap).
    pub fn validate(&self) -> Result<(), GeometryError> {
        if self.rows == 0 || self.cols == 0 {
            return Err(GeometryError::NoCoils { rows: self.rows, cols: self.cols });
        }
        if !matches!(self.rows.checked_mul(self.cols), Some(n) if n <= MAX_COILS) {
            return Err(GeometryError::TooManyCoils { rows: self.rows, cols: self.cols });
        }
        if !(self.pitch.is_finite() && self.pitch > 0.0) {
            return Err(GeometryError::Pitch(self.pitch));
        }
        if !(self.coil_size.is_finite() && self.coil_size > 0.0 && self.coil_size <= self.pitch) {
            return Err(GeometryError::CoilSize { pitch: self.pitch, coil_size: self.coil_size });
        }
        Ok(())
    }

    /// Number of coils (`rows * cols`; saturating at `usize::MAX` for a geometry that does not
    /// [`validate`](Self::validate), so asking never panics).
    pub fn coils(&self) -> usize {
        self.rows.saturating_mul(self.cols)
    }

    /// Board width (`cols * pitch`), mm.
    pub fn width(&self) -> f64 {
        self.cols as f64 * self.pitch
    }

    /// Board height (`rows * pitch`), mm.
    pub fn height(&self) -> f64 {
        self.rows as f64 * self.pitch
    }

    /// The board's extent as `[x_min, y_min, x_max, y_max]`, mm (the sensing surface).
    pub fn extent(&self) -> [f64; 4] {
        [-self.width() / 2.0, -self.height() / 2.0, self.width() / 2.0, self.height() / 2.0]
    }

    /// Centre of cell (`row`, `col`) in the board frame (through
    /// [`ncasense_agent::cell_position`]).
    pub fn cell_centre(&self, row: usize, col: usize) -> [f64; 2] {
        let p = ncasense_agent::cell_position(self.rows, self.cols, self.pitch as f32, row, col);
        [p[0] as f64, p[1] as f64]
    }

    /// The coil at row-major index `k`.
    pub fn coil(&self, k: usize) -> CoilGeometry {
        let (row, col) = (k / self.cols, k % self.cols);
        CoilGeometry { row, col, centre: self.cell_centre(row, col), size: self.coil_size }
    }

    /// All coils in row-major order.
    pub fn coil_list(&self) -> Vec<CoilGeometry> {
        (0..self.coils()).map(|k| self.coil(k)).collect()
    }

    /// Row-major indices of the coils that share an edge with coil `k` (up to 4).
    pub fn edge_neighbours(&self, k: usize) -> Vec<usize> {
        let (r, c) = ((k / self.cols) as isize, (k % self.cols) as isize);
        self.offsets(r, c, &[(-1, 0), (1, 0), (0, -1), (0, 1)])
    }

    /// Row-major indices of the coils diagonal to coil `k` (up to 4).
    pub fn diagonal_neighbours(&self, k: usize) -> Vec<usize> {
        let (r, c) = ((k / self.cols) as isize, (k % self.cols) as isize);
        self.offsets(r, c, &[(-1, -1), (-1, 1), (1, -1), (1, 1)])
    }

    /// How many of the board's four edges coil `k` touches (0 inside, 1 on an edge, 2 in a
    /// corner; more on a board one coil wide).
    pub fn edges_touched(&self, k: usize) -> usize {
        let (r, c) = (k / self.cols, k % self.cols);
        usize::from(r == 0) + usize::from(r + 1 == self.rows) + usize::from(c == 0) + usize::from(c + 1 == self.cols)
    }

    fn offsets(&self, r: isize, c: isize, deltas: &[(isize, isize)]) -> Vec<usize> {
        deltas
            .iter()
            .filter_map(|&(dr, dc)| {
                let (nr, nc) = (r + dr, c + dc);
                (nr >= 0 && nc >= 0 && (nr as usize) < self.rows && (nc as usize) < self.cols)
                    .then(|| nr as usize * self.cols + nc as usize)
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_board_frame() {
        let b = BoardGeometry::PAPER;
        assert_eq!(b.coils(), 16);
        assert_eq!(b.coil(0).centre, [-56.25, -56.25]);
        assert_eq!(b.coil(3).centre, [56.25, -56.25]);
        assert_eq!(b.coil(15).centre, [56.25, 56.25]);
        assert_eq!(b.coil(5).rect(), [-33.75, -33.75, -3.75, -3.75]);
        assert_eq!(b.extent(), [-75.0, -75.0, 75.0, 75.0]);
    }

    #[test]
    fn neighbours_and_edges() {
        let b = BoardGeometry::PAPER;
        assert_eq!(b.edge_neighbours(0), vec![4, 1]);
        assert_eq!(b.edge_neighbours(5).len(), 4);
        assert_eq!(b.diagonal_neighbours(5), vec![0, 2, 8, 10]);
        assert_eq!(b.edges_touched(0), 2);
        assert_eq!(b.edges_touched(1), 1);
        assert_eq!(b.edges_touched(5), 0);
    }

    #[test]
    fn validation() {
        assert!(BoardGeometry::PAPER.validate().is_ok());
        assert!(BoardGeometry { rows: 0, ..BoardGeometry::PAPER }.validate().is_err());
        assert_eq!(
            BoardGeometry { coil_size: 40.0, ..BoardGeometry::PAPER }.validate().unwrap_err().to_string(),
            "coil size must be in (0, pitch = 37.5] mm, got 40"
        );
    }

    #[test]
    fn the_coil_count_is_bounded_without_overflow() {
        let board = |rows, cols| BoardGeometry { rows, cols, ..BoardGeometry::PAPER };
        assert!(board(2048, 2048).validate().is_ok());
        assert!(board(1000, 1000).validate().is_ok(), "the scalability experiment's largest board");
        assert_eq!(board(2048, 2049).validate(), Err(GeometryError::TooManyCoils { rows: 2048, cols: 2049 }));
        assert_eq!(
            board(MAX_COILS + 1, 1).validate(),
            Err(GeometryError::TooManyCoils { rows: MAX_COILS + 1, cols: 1 })
        );
        let overflow = board(usize::MAX, 3);
        assert_eq!(
            overflow.validate().unwrap_err().to_string(),
            format!("board {} x 3: accepted: rows * cols <= 4194304 coils (MAX_COILS, e.g. 2048 x 2048)", usize::MAX)
        );
        assert_eq!(overflow.coils(), usize::MAX, "counting never panics");
    }
}
