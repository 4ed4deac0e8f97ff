//! Perception: the fixed (never trained) 3x3 depthwise filter bank of the paper.
//!
//! Per channel three filters are applied, in this order: identity, Sobel-x, Sobel-y, with
//! `K_sx = [[-1, 0, 1], [-2, 0, 2], [-1, 0, 1]] / 8` and `K_sy` its transpose. They are applied
//! as PyTorch's `conv2d` does (cross-correlation, no flip): `f = Σ K[dy+1][dx+1] · s[row+dy][col+dx]`
//! with the row index growing downward. A [`Neighbourhood`] mask multiplies the filters: all 9
//! cells (Chebyshev / Moore) or the centre and its 4 edge neighbours (Manhattan / von Neumann).
//! Cells beyond the board edge are zeros (zero padding).

/// A 3x3 filter, `[dy + 1][dx + 1]`.
pub type Kernel3 = [[f32; 3]; 3];

/// The three masked filters of one channel: identity, Sobel-x, Sobel-y.
pub type PerceptionKernels = [Kernel3; 3];

/// The identity filter.
pub const IDENTITY: Kernel3 = [[0.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 0.0]];
/// Sobel-x: `outer([1, 2, 1], [-1, 0, 1]) / 8`.
pub const SOBEL_X: Kernel3 = [[-0.125, 0.0, 0.125], [-0.25, 0.0, 0.25], [-0.125, 0.0, 0.125]];
/// Sobel-y: the transpose of Sobel-x.
pub const SOBEL_Y: Kernel3 = [[-0.125, -0.25, -0.125], [0.0, 0.0, 0.0], [0.125, 0.25, 0.125]];

/// Which neighbours an agent sees.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum Neighbourhood {
    /// All 8 neighbours plus the cell (Moore neighbourhood, Chebyshev distance 1). The default.
    #[default]
    Chebyshev,
    /// The 4 edge neighbours plus the cell (von Neumann neighbourhood, Manhattan distance 1).
    Manhattan,
}

impl Neighbourhood {
    /// Lower-case name used in files and on the command line.
    pub const fn name(self) -> &'static str {
        match self {
            Neighbourhood::Chebyshev => "chebyshev",
            Neighbourhood::Manhattan => "manhattan",
        }
    }

    /// Parse a name as written by [`Neighbourhood::name`] (also `moore` / `von-neumann`).
    pub fn from_name(name: &str) -> Option<Self> {
        match name {
            "chebyshev" | "moore" => Some(Neighbourhood::Chebyshev),
            "manhattan" | "von-neumann" | "vonneumann" => Some(Neighbourhood::Manhattan),
            _ => None,
        }
    }

    /// The 0/1 mask over the 3x3 block.
    pub const fn mask(self) -> Kernel3 {
        match self {
            Neighbourhood::Chebyshev => [[1.0; 3]; 3],
            Neighbourhood::Manhattan => [[0.0, 1.0, 0.0], [1.0, 1.0, 1.0], [0.0, 1.0, 0.0]],
        }
    }

    /// Number of cells of the 3x3 block this neighbourhood sees (the taps of each perception
    /// filter): 9 for Chebyshev, 5 for Manhattan.
    pub const fn taps(self) -> usize {
        match self {
            Neighbourhood::Chebyshev => crate::BLOCK_CELLS,
            Neighbourhood::Manhattan => 5,
        }
    }

    /// Whether the cell at offset (`dy`, `dx`), each in -1..=1, is seen.
    pub const fn sees(self, dy: i32, dx: i32) -> bool {
        match self {
            Neighbourhood::Chebyshev => true,
            Neighbourhood::Manhattan => dy == 0 || dx == 0,
        }
    }

    /// The identity, Sobel-x and Sobel-y filters multiplied by this neighbourhood's mask.
    pub fn kernels(self) -> PerceptionKernels {
        let m = self.mask();
        let mut out = [IDENTITY, SOBEL_X, SOBEL_Y];
        for k in out.iter_mut() {
            for (dy, row) in k.iter_mut().enumerate() {
                for (dx, v) in row.iter_mut().enumerate() {
                    *v *= m[dy][dx];
                }
            }
        }
        out
    }
}

/// Perceive one cell's neighbourhood.
///
/// `block` holds the 3x3 neighbourhood's states, row-major over (`dy`, `dx`) in -1..=1, each
/// state `channels` long (so `9 * channels` numbers), with zeros for cells off the board.
/// `out` receives `3 * channels` features, channel-major: `out[3c + f]` is filter `f`
/// (0 identity, 1 Sobel-x, 2 Sobel-y) applied to channel `c`, the order PyTorch's grouped
/// convolution produces.
///
/// # Panics
/// If `block` is shorter than `9 * channels` or `out` shorter than `3 * channels`.
pub fn perceive(kernels: &PerceptionKernels, channels: usize, block: &[f32], out: &mut [f32]) {
    let block = &block[..crate::BLOCK_CELLS * channels];
    let out = &mut out[..crate::FILTERS_PER_CHANNEL * channels];
    out.fill(0.0);
    for dy in 0..3 {
        for dx in 0..3 {
            let cell = &block[(dy * 3 + dx) * channels..(dy * 3 + dx + 1) * channels];
            let (ki, kx, ky) = (kernels[0][dy][dx], kernels[1][dy][dx], kernels[2][dy][dx]);
            if ki == 0.0 && kx == 0.0 && ky == 0.0 {
                continue;
            }
            for (c, &s) in cell.iter().enumerate() {
                out[3 * c] += ki * s;
                out[3 * c + 1] += kx * s;
                out[3 * c + 2] += ky * s;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sobel_x_sees_a_rightward_ramp() {
        // One channel whose value is the column offset: s = dx.
        let mut block = [0.0f32; 9];
        for dy in 0..3 {
            for dx in 0..3 {
                block[dy * 3 + dx] = dx as f32 - 1.0;
            }
        }
        let mut out = [0.0f32; 3];
        perceive(&Neighbourhood::Chebyshev.kernels(), 1, &block, &mut out);
        assert_eq!(out[0], 0.0); // identity at the centre
        assert!((out[1] - 1.0).abs() < 1e-7, "sobel-x of a unit ramp is 1, got {}", out[1]);
        assert_eq!(out[2], 0.0);
    }

    #[test]
    fn sobel_y_grows_downward_and_manhattan_drops_corners() {
        let mut block = [0.0f32; 9];
        for dy in 0..3 {
            for dx in 0..3 {
                block[dy * 3 + dx] = dy as f32 - 1.0;
            }
        }
        let mut out = [0.0f32; 3];
        perceive(&Neighbourhood::Chebyshev.kernels(), 1, &block, &mut out);
        assert!((out[2] - 1.0).abs() < 1e-7);
        perceive(&Neighbourhood::Manhattan.kernels(), 1, &block, &mut out);
        assert!((out[2] - 0.5).abs() < 1e-7, "only the centre column remains: got {}", out[2]);
        // A corner alone is invisible to Manhattan.
        let mut corner = [0.0f32; 9];
        corner[0] = 5.0;
        perceive(&Neighbourhood::Manhattan.kernels(), 1, &corner, &mut out);
        assert_eq!(out, [0.0; 3]);
    }
}
