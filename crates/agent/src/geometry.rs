//! The board frame of SPEC §1: where each cell of a `rows x cols` board sits. Below both the
//! board helpers and the readout, which place cells by it.

/// Centre of cell (`row`, `col`) in the board frame (SPEC §1): origin at the board centre,
/// `x = -W/2 + (col + 0.5) p`, `y = -H/2 + (row + 0.5) p` with `W = cols p`, `H = rows p`.
pub fn cell_position(rows: usize, cols: usize, pitch: f32, row: usize, col: usize) -> [f32; 2] {
    let w = cols as f32 * pitch;
    let h = rows as f32 * pitch;
    [-w / 2.0 + (col as f32 + 0.5) * pitch, -h / 2.0 + (row as f32 + 0.5) * pitch]
}

/// The geometry of a board of agents: `rows x cols` cells, row-major, at `pitch` (in the
/// estimate's units: mm for the absolute variant, tiles for the relative one).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BoardGeometry {
    /// Rows of cells.
    pub rows: usize,
    /// Columns of cells.
    pub cols: usize,
    /// Centre-to-centre distance of neighbouring cells.
    pub pitch: f32,
}

impl BoardGeometry {
    /// Number of cells, `rows * cols`.
    pub const fn cells(&self) -> usize {
        self.rows * self.cols
    }

    /// The board-frame centre of row-major cell `cell` ([`cell_position`]).
    pub fn position(&self, cell: usize) -> [f32; 2] {
        let cols = self.cols.max(1);
        cell_position(self.rows, self.cols, self.pitch, cell / cols, cell % cols)
    }
}
