//! Portable scalar kernels, generic over the number type. They are the engine's fallback on
//! CPUs without AVX-512 and, in `f64`, the subject of the finite-difference gradient check;
//! the AVX-512 kernels are tested against them.

use core::cmp::Ordering;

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

    /// Check, overflow-safe, that a buffer of `len` numbers (`C` per cell) holds whole boards
    /// of this geometry: the kernels' in-board tests (by row and column) then keep every
    /// neighbour inside the buffer. Panics naming `what` otherwise (an engine bug: the public
    /// API refuses such shapes with an error first).
    pub(crate) fn assert_whole_boards(&self, what: &str, len: usize) {
        let board = self.rows.checked_mul(self.cols).and_then(|cells| cells.checked_mul(self.c));
        match board {
            Some(board) if board > 0 && len.is_multiple_of(board) => {}
            _ => panic!(
                "{what}: {len} numbers are not whole boards of {} x {} cells x {} channels",
                self.rows, self.cols, self.c
            ),
        }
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

/// Numbers a row-major `rows x cols` matrix with row stride `ld` spans, `(rows - 1) * ld +
/// cols` (0 without rows), or `None` when `ld < cols` or the product overflows `usize`.
fn matrix_span(rows: usize, cols: usize, ld: usize) -> Option<usize> {
    if ld < cols {
        return None;
    }
    match rows {
        0 => Some(0),
        _ => (rows - 1).checked_mul(ld)?.checked_add(cols),
    }
}

/// Panic unless `len` numbers hold a `rows x cols` matrix with row stride `ld`.
#[track_caller]
fn assert_matrix(len: usize, rows: usize, cols: usize, ld: usize) {
    match matrix_span(rows, cols, ld) {
        Some(span) if span <= len => {}
        _ => panic!("matrix {rows} x {cols} with row stride {ld} does not fit a buffer of {len} numbers"),
    }
}

/// Panic unless a buffer of `len` numbers holds `rows` rows of stride `stride` (overflow-safe).
#[track_caller]
pub(crate) fn assert_rows_fit(what: &str, len: usize, rows: usize, stride: usize) {
    assert!(
        rows.checked_mul(stride).is_some_and(|need| need <= len),
        "{what} has {len} numbers; {rows} rows x stride {stride} needed"
    );
}

/// A kernel's read-only matrix operand: `rows x cols` numbers, row-major, row `i` starting at
/// `data[i * ld]`. [`Mat::new`] checks (overflow-safe, in every build) that `data` holds every
/// element the shape names, so the kernels may rely on it.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Mat<'a, T> {
    data: &'a [T],
    rows: usize,
    cols: usize,
    ld: usize,
}

impl<'a, T> Mat<'a, T> {
    /// A `rows x cols` view of `data` with row stride `ld`. Panics if `ld < cols` or `data` is
    /// too short for the shape.
    #[track_caller]
    pub(crate) fn new(data: &'a [T], rows: usize, cols: usize, ld: usize) -> Self {
        assert_matrix(data.len(), rows, cols, ld);
        Mat { data, rows, cols, ld }
    }

    /// A `rows x cols` view of `data` with rows back to back (`ld = cols`).
    #[track_caller]
    pub(crate) fn dense(data: &'a [T], rows: usize, cols: usize) -> Self {
        Self::new(data, rows, cols, cols)
    }

    /// Rows.
    pub(crate) fn rows(&self) -> usize {
        self.rows
    }

    /// Columns.
    pub(crate) fn cols(&self) -> usize {
        self.cols
    }

    /// Row stride.
    pub(crate) fn ld(&self) -> usize {
        self.ld
    }

    /// The underlying numbers (at least the span of the shape).
    pub(crate) fn data(&self) -> &'a [T] {
        self.data
    }

    /// Row `i` (`cols` numbers); panics if `i >= rows`.
    pub(crate) fn row(&self, i: usize) -> &'a [T] {
        assert!(i < self.rows, "row {i} of a matrix of {} rows", self.rows);
        &self.data[i * self.ld..i * self.ld + self.cols]
    }
}

/// A kernel's output matrix: as [`Mat`], writable.
#[derive(Debug)]
pub(crate) struct MatMut<'a, T> {
    data: &'a mut [T],
    rows: usize,
    cols: usize,
    ld: usize,
}

impl<'a, T> MatMut<'a, T> {
    /// A `rows x cols` view of `data` with row stride `ld`. Panics if `ld < cols` or `data` is
    /// too short for the shape.
    #[track_caller]
    pub(crate) fn new(data: &'a mut [T], rows: usize, cols: usize, ld: usize) -> Self {
        assert_matrix(data.len(), rows, cols, ld);
        MatMut { data, rows, cols, ld }
    }

    /// A `rows x cols` view of `data` with rows back to back (`ld = cols`).
    #[track_caller]
    pub(crate) fn dense(data: &'a mut [T], rows: usize, cols: usize) -> Self {
        Self::new(data, rows, cols, cols)
    }

    /// Row stride.
    pub(crate) fn ld(&self) -> usize {
        self.ld
    }

    /// The underlying numbers (at least the span of the shape).
    pub(crate) fn data_mut(&mut self) -> &mut [T] {
        self.data
    }

    /// Row `i` (`cols` numbers), writable; panics if `i >= rows`.
    pub(crate) fn row_mut(&mut self, i: usize) -> &mut [T] {
        assert!(i < self.rows, "row {i} of a matrix of {} rows", self.rows);
        &mut self.data[i * self.ld..i * self.ld + self.cols]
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
    /// Store `A·B` where the layer's stored post-ReLU activation (same shape as `C`) is
    /// positive, else zero (the ReLU's backward).
    ReluMask(Mat<'a, T>),
}

/// Panic unless `C[m x n] = A[m x k] · B[k x n]` with epilogue `epi` is well formed: the
/// inner dimensions agree, `C` has `A`'s rows and `B`'s columns, a bias holds `n` numbers and
/// a ReLU mask has `C`'s shape. With the [`Mat`] invariants every access of a GEMM kernel is
/// then in bounds.
#[track_caller]
pub(crate) fn assert_gemm<T>(a: &Mat<'_, T>, b: &Mat<'_, T>, c: &MatMut<'_, T>, epi: &Epilogue<'_, T>) {
    let (m, n, k) = (a.rows, b.cols, a.cols);
    assert!(
        b.rows == k && c.rows == m && c.cols == n,
        "gemm: A {m} x {k} times B {} x {n} does not make C {} x {}",
        b.rows,
        c.rows,
        c.cols
    );
    match epi {
        Epilogue::Bias(bias) | Epilogue::BiasRelu(bias) => {
            assert!(bias.len() >= n, "gemm: bias has {} numbers, C has {n} columns", bias.len())
        }
        Epilogue::ReluMask(h) => {
            assert!(h.rows == m && h.cols == n, "gemm: ReLU mask {} x {} for C {m} x {n}", h.rows, h.cols)
        }
        Epilogue::Plain => {}
    }
}

/// Panic unless `C[na x nb] += A[m x na]ᵀ · B[m x nb]` is well formed (see [`assert_gemm`]).
#[track_caller]
pub(crate) fn assert_gemm_tn<T>(a: &Mat<'_, T>, b: &Mat<'_, T>, c: &MatMut<'_, T>) {
    assert!(
        b.rows == a.rows && c.rows == a.cols && c.cols == b.cols,
        "gemm_tn: A {} x {} transposed times B {} x {} does not make C {} x {}",
        a.rows,
        a.cols,
        b.rows,
        b.cols,
        c.rows,
        c.cols
    );
}

/// `C[i][j] = epilogue(Σ_l A[i][l] B[l][j])` for `i < m`, `j < n`, `l < k`, with `A` `m x k`,
/// `B` `k x n` and `C` `m x n`.
pub(crate) fn gemm<T: Real>(a: Mat<'_, T>, b: Mat<'_, T>, mut c: MatMut<'_, T>, epi: Epilogue<'_, T>) {
    assert_gemm(&a, &b, &c, &epi);
    let (n, k) = (b.cols, a.cols);
    for i in 0..a.rows {
        let arow = a.row(i);
        let row = c.row_mut(i);
        match epi {
            Epilogue::Bias(bias) | Epilogue::BiasRelu(bias) => row.copy_from_slice(&bias[..n]),
            _ => row.fill(T::ZERO),
        }
        for (l, &x) in arow.iter().enumerate().take(k) {
            for (cj, &bj) in row.iter_mut().zip(b.row(l)) {
                *cj += x * bj;
            }
        }
        match epi {
            Epilogue::BiasRelu(_) => {
                for v in row.iter_mut() {
                    if (*v).partial_cmp(&T::ZERO) != Some(Ordering::Greater) {
                        *v = T::ZERO;
                    }
                }
            }
            Epilogue::ReluMask(h) => {
                for (v, &hj) in row.iter_mut().zip(h.row(i)) {
                    if hj.partial_cmp(&T::ZERO) != Some(Ordering::Greater) {
                        *v = T::ZERO;
                    }
                }
            }
            _ => {}
        }
    }
}

/// `C[p][q] += Σ_i A[i][p] B[i][q]` for `i < m`, `p < na`, `q < nb` (a weight gradient), with
/// `A` `m x na`, `B` `m x nb` and `C` `na x nb`.
pub(crate) fn gemm_tn_acc<T: Real>(a: Mat<'_, T>, b: Mat<'_, T>, mut c: MatMut<'_, T>) {
    assert_gemm_tn(&a, &b, &c);
    for i in 0..a.rows {
        let brow = b.row(i);
        for (p, &x) in a.row(i).iter().enumerate() {
            if x == T::ZERO {
                continue;
            }
            for (cq, &bq) in c.row_mut(p).iter_mut().zip(brow) {
                *cq += x * bq;
            }
        }
    }
}

/// `out[j] += Σ_i A[i][j]` for `i < m`, `j < n` (a bias gradient); `out` holds at least `n`.
#[inline(always)] // so the AVX2 wrappers compile it for AVX2
pub(crate) fn col_sum_acc<T: Real>(a: Mat<'_, T>, out: &mut [T]) {
    assert!(out.len() >= a.cols, "col_sum_acc: out has {} numbers, A has {} columns", out.len(), a.cols);
    for i in 0..a.rows {
        for (o, &v) in out.iter_mut().zip(a.row(i)) {
            *o += v;
        }
    }
}

/// Perception of the listed cells: row `i` of `p` (stride `kp`) gets, for each filter `f` and
/// channel `ch`, `p[i][f * C + ch] = Σ_taps K_f · state[neighbour][ch]` (zeros off the board);
/// the padding `3C..kp` is zeroed.
#[inline(always)] // so the AVX2 wrappers compile it for AVX2
pub(crate) fn perceive<T: Real>(geo: &Geo, taps: &[Tap<T>], state: &[T], cells: &[u32], p: &mut [T], kp: usize) {
    let c = geo.c;
    geo.assert_whole_boards("perceive: state", state.len());
    assert_rows_fit("perceive: P", p.len(), cells.len(), kp);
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
#[inline(always)] // so the AVX2 wrappers compile it for AVX2
pub(crate) fn gather_adjoint<T: Real>(geo: &Geo, taps: &[Tap<T>], slot: &[u32], dp: &[T], kp: usize, g: &mut [T]) {
    let c = geo.c;
    geo.assert_whole_boards("gather_adjoint: adjoint", g.len());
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
