//! Portable scalar kernels, generic over the number type. They are the engine's fallback on
//! CPUs without AVX-512 and, in `f64`, the subject of the finite-difference gradient check;
//! the AVX-512 kernels are tested against them.

use super::packed::Tap;
use super::real::Real;

/// A board batch's geometry as the kernels see it: cell `g` of the flat index space
/// `batch * rows * cols` is row `(g % cells) / cols`, column `g % cols` of sample `g / cells`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Geo {
    /// Rows of one board.
    pub rows: usize,
    /// Columns of one board.
    pub cols: usize,
    /// State channels.
    pub c: usize,
}

impl Geo {
    /// Cells of one board.
    pub(crate) fn cells(&self) -> usize {
        self.rows * self.cols
    }

    /// The flat index of the neighbour of cell `g` at (`dy`, `dx`), or `None` off the board.
    #[inline(always)]
    pub(crate) fn neighbour(&self, g: usize, dy: isize, dx: isize) -> Option<usize> {
        let rc = g % self.cells();
        let (r, q) = ((rc / self.cols) as isize + dy, (rc % self.cols) as isize + dx);
        if r < 0 || q < 0 || r >= self.rows as isize || q >= self.cols as isize {
            None
        } else {
            Some((g as isize + dy * self.cols as isize + dx) as usize)
        }
    }
}

/// What a [`gemm`] does with each result before storing it.
#[derive(Clone, Copy, Debug)]
pub(crate) enum Epilogue<'a, T> {
    /// Store `A·B`.
    Plain,
    /// Store `bias + A·B` (`bias` at least `n` long).
    Bias(&'a [T]),
    /// Store `max(0, bias + A·B)`.
    BiasRelu(&'a [T]),
    /// Store `A·B` where `h[i * ldh + j] > 0`, else zero (the ReLU's backward).
    ReluMask {
        /// The layer's stored post-ReLU activations.
        h: &'a [T],
        /// Row stride of `h`.
        ldh: usize,
    },
}

/// `C[i][j] = epilogue(Σ_l A[i][l] B[l][j])` for `i < m`, `j < n`, `l < k`, row-major with the
/// given row strides.
#[allow(clippy::too_many_arguments)]
pub(crate) fn gemm<T: Real>(
    m: usize,
    n: usize,
    k: usize,
    a: &[T],
    lda: usize,
    b: &[T],
    ldb: usize,
    c: &mut [T],
    ldc: usize,
    epi: Epilogue<'_, T>,
) {
    for i in 0..m {
        let row = &mut c[i * ldc..i * ldc + n];
        match epi {
            Epilogue::Bias(bias) | Epilogue::BiasRelu(bias) => row.copy_from_slice(&bias[..n]),
            _ => row.fill(T::ZERO),
        }
        for l in 0..k {
            let x = a[i * lda + l];
            for (cj, &bj) in row.iter_mut().zip(&b[l * ldb..l * ldb + n]) {
                *cj += x * bj;
            }
        }
        match epi {
            Epilogue::BiasRelu(_) => {
                for v in row.iter_mut() {
                    if !(*v > T::ZERO) {
                        *v = T::ZERO;
                    }
                }
            }
            Epilogue::ReluMask { h, ldh } => {
                for (j, v) in row.iter_mut().enumerate() {
                    if !(h[i * ldh + j] > T::ZERO) {
                        *v = T::ZERO;
                    }
                }
            }
            _ => {}
        }
    }
}

/// `C[p][q] += Σ_i A[i][p] B[i][q]` for `i < m`, `p < na`, `q < nb` (a weight gradient).
#[allow(clippy::too_many_arguments)]
pub(crate) fn gemm_tn_acc<T: Real>(
    m: usize,
    na: usize,
    nb: usize,
    a: &[T],
    lda: usize,
    b: &[T],
    ldb: usize,
    c: &mut [T],
    ldc: usize,
) {
    for i in 0..m {
        let brow = &b[i * ldb..i * ldb + nb];
        for p in 0..na {
            let x = a[i * lda + p];
            if x == T::ZERO {
                continue;
            }
            for (cq, &bq) in c[p * ldc..p * ldc + nb].iter_mut().zip(brow) {
                *cq += x * bq;
            }
        }
    }
}

/// `out[j] += Σ_i A[i][j]` for `i < m`, `j < n` (a bias gradient).
pub(crate) fn col_sum_acc<T: Real>(m: usize, n: usize, a: &[T], lda: usize, out: &mut [T]) {
    for i in 0..m {
        for (o, &v) in out[..n].iter_mut().zip(&a[i * lda..i * lda + n]) {
            *o += v;
        }
    }
}

/// Perception of the listed cells: row `i` of `p` (stride `kp`) gets, for each filter `f` and
/// channel `ch`, `p[i][f * C + ch] = Σ_taps K_f · state[neighbour][ch]` (zeros off the board);
/// the padding `3C..kp` is zeroed.
pub(crate) fn perceive<T: Real>(geo: &Geo, taps: &[Tap<T>], state: &[T], cells: &[u32], p: &mut [T], kp: usize) {
    let c = geo.c;
    for (i, &g) in cells.iter().enumerate() {
        let row = &mut p[i * kp..(i + 1) * kp];
        row.fill(T::ZERO);
        for tap in taps {
            let Some(nb) = geo.neighbour(g as usize, tap.dy, tap.dx) else { continue };
            let s = &state[nb * c..(nb + 1) * c];
            for (f, &kf) in tap.k.iter().enumerate() {
                if kf == T::ZERO {
                    continue;
                }
                for (o, &v) in row[f * c..(f + 1) * c].iter_mut().zip(s) {
                    *o += kf * v;
                }
            }
        }
    }
}

/// The adjoint of [`perceive`], in gather form: for every cell `m` and tap `t` whose source
/// cell `m - offset(t)` fired (`slot[source]` is its row in `dp`, `u32::MAX` if it did not),
/// `g[m][ch] += Σ_f K_f(t) · dp[slot][f * C + ch]`. Each cell's adjoint is read and written
/// once.
pub(crate) fn gather_adjoint<T: Real>(geo: &Geo, taps: &[Tap<T>], slot: &[u32], dp: &[T], kp: usize, g: &mut [T]) {
    let c = geo.c;
    let n = g.len() / c;
    for m in 0..n {
        for tap in taps {
            let Some(src) = geo.neighbour(m, -tap.dy, -tap.dx) else { continue };
            let i = slot[src];
            if i == u32::MAX {
                continue;
            }
            let row = &dp[i as usize * kp..i as usize * kp + 3 * c];
            let out = &mut g[m * c..(m + 1) * c];
            for (f, &kf) in tap.k.iter().enumerate() {
                if kf == T::ZERO {
                    continue;
                }
                for (o, &v) in out.iter_mut().zip(&row[f * c..(f + 1) * c]) {
                    *o += kf * v;
                }
            }
        }
    }
}
