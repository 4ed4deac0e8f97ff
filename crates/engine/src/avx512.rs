//! AVX-512F kernels for `f32`: one register-blocked GEMM micro-kernel for the MLP layers and
//! their gradients, and the perception stencil and its adjoint with one 16-lane vector per
//! cell state. Every entry point checks the CPU feature once per call (a cheap cached test) and
//! otherwise runs the portable kernel, and checks the bounds it will touch in every build (the
//! matrix operands through the [`Mat`] views, the board buffers through [`Geo`]), so the safe
//! signatures are sound.
//!
//! Register blocking: the micro-kernel keeps an `MR x NV` block of 16-lane accumulators in
//! registers (24 of the 32 zmm registers) while it walks the shared dimension, loading `NV`
//! vectors of `B` and broadcasting `MR` numbers of `A` per step. The product (`C = A·B` with
//! an epilogue) and the weight gradient (`C += Aᵀ·B`) are the same loop over a [`RawGemm`];
//! they differ only in how `A` is read and how the block starts and ends.

use std::arch::x86_64::*;

use super::packed::{Tap, LANES};
use super::portable::{self, Epilogue, Geo, Mat, MatMut};

#[cfg(test)]
mod tests;

#[inline(always)]
fn has_avx512() -> bool {
    std::arch::is_x86_feature_detected!("avx512f")
}

/// How a block's accumulators start.
#[derive(Clone, Copy)]
enum Start {
    /// At zero.
    Zero,
    /// At the bias row (one number per column of `C`).
    Bias(*const f32),
    /// At the block's current contents of `C` (the kernel accumulates).
    Accumulate,
}

/// What happens to a block's sums before they are stored into `C`.
#[derive(Clone, Copy)]
enum Finish {
    /// Store them.
    Store,
    /// Store `max(0, sum)`.
    Relu,
    /// Store the sum where `h[row * ldh + col] > 0`, else zero.
    ReluMask { h: *const f32, ldh: usize },
}

/// One GEMM as the micro-kernel sees it: for `row < rows`, `col < 16 nv`,
/// `C[row][col] = finish(start + Σ_{l < depth} A(row, l) · B[l][col])`, where `A(row, l)` is
/// `a[row * lda + l]`, or `a[l * lda + row]` when the kernel's `TRANSPOSED_A` is set; `B` and
/// `C` are row-major with strides `ldb` and `ldc`.
///
/// Invariant, established by [`gemm`] and [`gemm_tn_acc`] from checked [`Mat`] views: every
/// element these sizes name (of `A`, `B`, `C`, the bias row and the ReLU mask) lies inside the
/// buffer its pointer points into, and `C` does not overlap the others.
#[derive(Clone, Copy)]
struct RawGemm {
    rows: usize,
    nv: usize,
    depth: usize,
    a: *const f32,
    lda: usize,
    b: *const f32,
    ldb: usize,
    c: *mut f32,
    ldc: usize,
    start: Start,
    finish: Finish,
}

impl RawGemm {
    /// The raw form of `C = op(A)·B` with `rows` rows of `C` and inner dimension `depth` (for
    /// `C += Aᵀ·B` the caller passes `A`'s columns as `rows` and its rows as `depth`).
    fn new(
        rows: usize,
        depth: usize,
        a: &Mat<'_, f32>,
        b: &Mat<'_, f32>,
        c: &mut MatMut<'_, f32>,
        start: Start,
        finish: Finish,
    ) -> Self {
        RawGemm {
            rows,
            nv: b.cols() / LANES,
            depth,
            a: a.data().as_ptr(),
            lda: a.ld(),
            b: b.data().as_ptr(),
            ldb: b.ld(),
            c: c.data_mut().as_mut_ptr(),
            ldc: c.ld(),
            start,
            finish,
        }
    }
}

/// See [`portable::gemm`]; `n` must be a multiple of 16 (else the portable kernel runs).
pub(crate) fn gemm(a: Mat<'_, f32>, b: Mat<'_, f32>, mut c: MatMut<'_, f32>, epi: Epilogue<'_, f32>) {
    if !has_avx512() || !b.cols().is_multiple_of(LANES) {
        return portable::gemm(a, b, c, epi);
    }
    portable::assert_gemm(&a, &b, &c, &epi);
    let (start, finish) = match epi {
        Epilogue::Plain => (Start::Zero, Finish::Store),
        Epilogue::Bias(bias) => (Start::Bias(bias.as_ptr()), Finish::Store),
        Epilogue::BiasRelu(bias) => (Start::Bias(bias.as_ptr()), Finish::Relu),
        Epilogue::ReluMask(h) => (Start::Zero, Finish::ReluMask { h: h.data().as_ptr(), ldh: h.ld() }),
    };
    let g = RawGemm::new(a.rows(), a.cols(), &a, &b, &mut c, start, finish);
    // SAFETY: AVX-512F is present (checked above); `assert_gemm` checked that the shapes
    // agree, and the `Mat` views that their buffers hold them, which is `RawGemm`'s invariant
    // (`C` is borrowed mutably, so it overlaps nothing).
    unsafe { run_gemm::<false>(&g) }
}

/// See [`portable::gemm_tn_acc`]; `nb` must be a multiple of 16 (else the portable kernel runs).
pub(crate) fn gemm_tn_acc(a: Mat<'_, f32>, b: Mat<'_, f32>, mut c: MatMut<'_, f32>) {
    if !has_avx512() || !b.cols().is_multiple_of(LANES) {
        return portable::gemm_tn_acc(a, b, c);
    }
    portable::assert_gemm_tn(&a, &b, &c);
    let g = RawGemm::new(a.cols(), a.rows(), &a, &b, &mut c, Start::Accumulate, Finish::Store);
    // SAFETY: as in `gemm`, with `A` read transposed: `A(row, l) = a[l * lda + row]` for
    // `row < na = a.cols()`, `l < m = a.rows()`, inside the checked view.
    unsafe { run_gemm::<true>(&g) }
}

/// Run a GEMM with the register blocking that suits its width.
///
/// # Safety
/// AVX-512F must be present and `g` must hold [`RawGemm`]'s invariant.
#[target_feature(enable = "avx512f")]
unsafe fn run_gemm<const TRANSPOSED_A: bool>(g: &RawGemm) {
    // SAFETY (all three): the caller's contract, passed on.
    if g.nv.is_multiple_of(8) {
        unsafe { tiles::<TRANSPOSED_A, 3, 8>(g) }
    } else if g.nv == 3 {
        unsafe { tiles::<TRANSPOSED_A, 8, 3>(g) }
    } else {
        unsafe { tiles::<TRANSPOSED_A, 12, 1>(g) }
    }
}

/// Cover `C` with `MR x NV` blocks, and `1 x NV` blocks for the rows left over; `NV` must
/// divide `g.nv`.
///
/// # Safety
/// As [`run_gemm`].
#[target_feature(enable = "avx512f")]
#[inline]
unsafe fn tiles<const TRANSPOSED_A: bool, const MR: usize, const NV: usize>(g: &RawGemm) {
    let mut j = 0;
    while j + NV <= g.nv {
        let col = j * LANES;
        let mut i = 0;
        while i + MR <= g.rows {
            // SAFETY: rows `i..i + MR` and columns `col..col + 16 NV` are inside `C`.
            unsafe { micro::<TRANSPOSED_A, MR, NV>(g, i, col) };
            i += MR;
        }
        while i < g.rows {
            // SAFETY: row `i` and columns `col..col + 16 NV` are inside `C`.
            unsafe { micro::<TRANSPOSED_A, 1, NV>(g, i, col) };
            i += 1;
        }
        j += NV;
    }
}

/// The register-blocked micro-kernel: the `MR x 16 NV` block of `C` at rows `row0..`,
/// columns `col0..`.
///
/// # Safety
/// As [`run_gemm`], and `row0 + MR <= g.rows`, `col0 + 16 NV <= 16 g.nv`, so that every
/// element below is inside its operand by [`RawGemm`]'s invariant.
#[target_feature(enable = "avx512f")]
#[inline]
unsafe fn micro<const TRANSPOSED_A: bool, const MR: usize, const NV: usize>(g: &RawGemm, row0: usize, col0: usize) {
    let g = *g;
    let mut acc = [[_mm512_setzero_ps(); NV]; MR];
    match g.start {
        Start::Zero => {}
        Start::Bias(bias) => {
            for v in 0..NV {
                // SAFETY: the bias row has one number per column of `C`.
                let bv = unsafe { _mm512_loadu_ps(bias.add(col0 + v * LANES)) };
                for r in acc.iter_mut() {
                    r[v] = bv;
                }
            }
        }
        Start::Accumulate => {
            for (r, row) in acc.iter_mut().enumerate() {
                for (v, x) in row.iter_mut().enumerate() {
                    // SAFETY: element (row0 + r, col0 + 16 v) and the 15 after it are in `C`.
                    *x = unsafe { _mm512_loadu_ps(g.c.add((row0 + r) * g.ldc + col0 + v * LANES)) };
                }
            }
        }
    }
    // `A`'s block: element (r, l) of the block is `a0[r * lda + l]`, or `a0[l * lda + r]`
    // transposed.
    let a0 = if TRANSPOSED_A { g.a.wrapping_add(row0) } else { g.a.wrapping_add(row0 * g.lda) };
    let a_at = |r: usize, l: usize| -> f32 {
        let at = if TRANSPOSED_A { l * g.lda + r } else { r * g.lda + l };
        // SAFETY: `r < MR` and `l < depth`, so this is element (row0 + r, l) of `A`, inside it.
        unsafe { *a0.add(at) }
    };
    for l in 0..g.depth {
        // SAFETY: row `l < depth` of `B`, columns from `col0`, is inside `B`.
        let bp = unsafe { g.b.add(l * g.ldb + col0) };
        // Hold the smaller operand set in registers (MR broadcasts or NV vectors of B) so
        // that it and the MR x NV accumulators fit the 32 zmm registers without spilling.
        if MR <= NV {
            let mut av = [_mm512_setzero_ps(); MR];
            for (r, x) in av.iter_mut().enumerate() {
                *x = _mm512_set1_ps(a_at(r, l));
            }
            for v in 0..NV {
                // SAFETY: columns `col0 + 16 v ..+16` of row `l` are inside `B`.
                let bv = unsafe { _mm512_loadu_ps(bp.add(v * LANES)) };
                for (row, &ar) in acc.iter_mut().zip(&av) {
                    row[v] = _mm512_fmadd_ps(ar, bv, row[v]);
                }
            }
        } else {
            let mut bv = [_mm512_setzero_ps(); NV];
            for (v, x) in bv.iter_mut().enumerate() {
                // SAFETY: columns `col0 + 16 v ..+16` of row `l` are inside `B`.
                *x = unsafe { _mm512_loadu_ps(bp.add(v * LANES)) };
            }
            for (r, row) in acc.iter_mut().enumerate() {
                let ar = _mm512_set1_ps(a_at(r, l));
                for (x, &b) in row.iter_mut().zip(&bv) {
                    *x = _mm512_fmadd_ps(ar, b, *x);
                }
            }
        }
    }
    let zero = _mm512_setzero_ps();
    for (r, row) in acc.iter().enumerate() {
        for (v, &x) in row.iter().enumerate() {
            let col = col0 + v * LANES;
            let out = match g.finish {
                Finish::Store => x,
                Finish::Relu => _mm512_max_ps(x, zero),
                Finish::ReluMask { h, ldh } => {
                    // SAFETY: the mask has `C`'s shape; this is its element (row0 + r, col).
                    let hv = unsafe { _mm512_loadu_ps(h.add((row0 + r) * ldh + col)) };
                    let keep = _mm512_cmp_ps_mask::<_CMP_GT_OQ>(hv, zero);
                    _mm512_maskz_mov_ps(keep, x)
                }
            };
            // SAFETY: element (row0 + r, col) and the 15 after it are in `C`.
            unsafe { _mm512_storeu_ps(g.c.add((row0 + r) * g.ldc + col), out) };
        }
    }
}

/// Panic unless every tap is a neighbour offset within one row and one column (the stencil's
/// interior test relies on it).
fn assert_unit_taps(taps: &[Tap<f32>]) {
    assert!(
        taps.iter().all(|t| t.dy.abs() <= 1 && t.dx.abs() <= 1),
        "perception taps must be offsets in -1..=1 (rows and columns)"
    );
}

/// See [`portable::perceive`]; needs `C <= 16` and `kp >= 16` (else the portable kernel runs).
pub(crate) fn perceive(geo: &Geo, taps: &[Tap<f32>], state: &[f32], cells: &[u32], p: &mut [f32], kp: usize) {
    geo.assert_whole_boards("perceive: state", state.len());
    let c = geo.c;
    if !has_avx512() || c > LANES || kp < 3 * c || kp < LANES {
        return portable::perceive(geo, taps, state, cells, p, kp);
    }
    assert_unit_taps(taps);
    let n = state.len() / c;
    assert!(cells.iter().all(|&g| (g as usize) < n), "perceive: a cell is not among the {n} of the state");
    portable::assert_rows_fit("perceive: P", p.len(), cells.len(), kp);
    // SAFETY: feature present; the state is whole boards of `geo` and every listed cell is in
    // it, so a neighbour that is on the board (checked per tap; taps are within one row and
    // column) is inside `state`; rows of `p` are within the checked length.
    unsafe { perceive_avx512(geo, taps, state.as_ptr(), cells, p.as_mut_ptr(), kp) }
}

/// Walks a sorted list of flat cell indices, keeping (row, column) without a division per
/// cell when the next cell follows the last one.
struct CellWalker {
    rows: usize,
    cols: usize,
    cells: usize,
    last: usize,
    r: usize,
    q: usize,
}

impl CellWalker {
    fn new(geo: &Geo) -> Self {
        CellWalker { rows: geo.rows, cols: geo.cols, cells: geo.cells(), last: usize::MAX, r: 0, q: 0 }
    }

    /// Row and column of flat cell `g`.
    #[inline(always)]
    fn at(&mut self, g: usize) -> (usize, usize) {
        if self.last != usize::MAX && g == self.last + 1 {
            self.q += 1;
            if self.q == self.cols {
                self.q = 0;
                self.r += 1;
                if self.r == self.rows {
                    self.r = 0;
                }
            }
        } else {
            let rc = g % self.cells;
            self.r = rc / self.cols;
            self.q = rc % self.cols;
        }
        self.last = g;
        (self.r, self.q)
    }
}

/// One filter's non-zero taps: (row offset, column offset, weight), at most 9.
struct FilterTaps {
    n: usize,
    dy: [isize; 9],
    dx: [isize; 9],
    w: [f32; 9],
    /// Element offset of each tap in the state buffer.
    off: [isize; 9],
}

impl FilterTaps {
    fn new(taps: &[Tap<f32>], f: usize, cols: isize, c: isize) -> Self {
        let mut t = FilterTaps { n: 0, dy: [0; 9], dx: [0; 9], w: [0.0; 9], off: [0; 9] };
        for tap in taps.iter().filter(|tap| tap.k[f] != 0.0) {
            t.dy[t.n] = tap.dy;
            t.dx[t.n] = tap.dx;
            t.w[t.n] = tap.k[f];
            t.off[t.n] = (tap.dy * cols + tap.dx) * c;
            t.n += 1;
        }
        t
    }

    /// `Σ w · state[cell + offset]` over the taps (interior cell: no bounds checks).
    ///
    /// # Safety
    /// AVX-512F present; `base` is a cell's state inside a whole board whose every neighbour
    /// (within one row and column) is on the board, with the lanes of `mask` inside the buffer.
    #[target_feature(enable = "avx512f")]
    #[inline]
    unsafe fn interior(&self, base: *const f32, mask: __mmask16) -> __m512 {
        let mut acc = _mm512_setzero_ps();
        for j in 0..self.n {
            // SAFETY: the neighbour at this tap is on the board (caller), so in the buffer.
            let s = unsafe { _mm512_maskz_loadu_ps(mask, base.offset(self.off[j])) };
            acc = _mm512_fmadd_ps(_mm512_set1_ps(self.w[j]), s, acc);
        }
        acc
    }

    /// The same for a cell at (`r`, `q`) near the edge: taps off the board are skipped.
    ///
    /// # Safety
    /// AVX-512F present; `base` is the state of the cell at (`r`, `q`) of a whole
    /// `rows x cols` board inside the buffer.
    #[target_feature(enable = "avx512f")]
    #[inline]
    unsafe fn edge(&self, base: *const f32, mask: __mmask16, r: isize, q: isize, rows: isize, cols: isize) -> __m512 {
        let mut acc = _mm512_setzero_ps();
        for j in 0..self.n {
            let (rr, qq) = (r + self.dy[j], q + self.dx[j]);
            if rr < 0 || qq < 0 || rr >= rows || qq >= cols {
                continue;
            }
            // SAFETY: the neighbour (rr, qq) is on the same board, so in the buffer.
            let s = unsafe { _mm512_maskz_loadu_ps(mask, base.offset(self.off[j])) };
            acc = _mm512_fmadd_ps(_mm512_set1_ps(self.w[j]), s, acc);
        }
        acc
    }
}

/// # Safety
/// AVX-512F present; `state` is whole boards of `geo` holding every cell of `cells`; `taps`
/// are within one row and column; `p` holds `cells.len()` rows of stride `kp`, with
/// `3C <= kp`, `16 <= kp` and `C <= 16`.
#[target_feature(enable = "avx512f")]
unsafe fn perceive_avx512(geo: &Geo, taps: &[Tap<f32>], state: *const f32, cells: &[u32], p: *mut f32, kp: usize) {
    let c = geo.c;
    let mask: __mmask16 = ((1u32 << c) - 1) as __mmask16;
    let (rows, cols) = (geo.rows as isize, geo.cols as isize);
    let filters = [0, 1, 2].map(|f| FilterTaps::new(taps, f, cols, c as isize));
    let mut walk = CellWalker::new(geo);
    for (i, &g) in cells.iter().enumerate() {
        let (r, q) = walk.at(g as usize);
        let (r, q) = (r as isize, q as isize);
        // SAFETY: cell `g` is in the state.
        let base = unsafe { state.add(g as usize * c) };
        let [fid, fx, fy] = if r > 0 && q > 0 && r + 1 < rows && q + 1 < cols {
            // SAFETY: an interior cell: every neighbour is on its board.
            unsafe {
                [filters[0].interior(base, mask), filters[1].interior(base, mask), filters[2].interior(base, mask)]
            }
        } else {
            // SAFETY: `base` is the cell at (r, q) of its board.
            unsafe {
                [
                    filters[0].edge(base, mask, r, q, rows, cols),
                    filters[1].edge(base, mask, r, q, rows, cols),
                    filters[2].edge(base, mask, r, q, rows, cols),
                ]
            }
        };
        // SAFETY: row `i < cells.len()` of `p`.
        let row = unsafe { p.add(i * kp) };
        // Zero the padding first (the rows' last vector), then the three filter runs.
        // SAFETY (the four stores): `kp - 16 .. kp` and `0 .. 3C` are inside the row.
        unsafe { _mm512_storeu_ps(row.add(kp - LANES), _mm512_setzero_ps()) };
        unsafe { _mm512_mask_storeu_ps(row, mask, fid) };
        unsafe { _mm512_mask_storeu_ps(row.add(c), mask, fx) };
        unsafe { _mm512_mask_storeu_ps(row.add(2 * c), mask, fy) };
    }
}

/// See [`portable::gather_adjoint`]; needs `C <= 16` (else the portable kernel runs).
pub(crate) fn gather_adjoint(geo: &Geo, taps: &[Tap<f32>], slot: &[u32], dp: &[f32], kp: usize, g: &mut [f32]) {
    geo.assert_whole_boards("gather_adjoint: adjoint", g.len());
    let c = geo.c;
    if !has_avx512() || c > LANES || kp < 3 * c {
        return portable::gather_adjoint(geo, taps, slot, dp, kp, g);
    }
    let n = g.len() / c;
    assert!(slot.len() >= n, "gather_adjoint: slot map has {} cells, the adjoint {n}", slot.len());
    let rows = slot[..n].iter().filter(|&&i| i != u32::MAX).map(|&i| i as usize + 1).max().unwrap_or(0);
    portable::assert_rows_fit("gather_adjoint: dP", dp.len(), rows, kp);
    // SAFETY: feature present; the adjoint is whole boards of `geo`, so a source cell that is
    // on the board (checked per tap) is one of its `n` cells, inside `slot`; the rows the slot
    // map names are inside `dp`.
    unsafe { gather_adjoint_avx512(geo, taps, slot, dp.as_ptr(), kp, g.as_mut_ptr(), n) }
}

/// # Safety
/// AVX-512F present; `g` holds `n` cells, whole boards of `geo`; `slot` holds `n` entries
/// naming rows of `dp` (stride `kp >= 3C`) or `u32::MAX`; `C <= 16`.
#[target_feature(enable = "avx512f")]
unsafe fn gather_adjoint_avx512(
    geo: &Geo,
    taps: &[Tap<f32>],
    slot: &[u32],
    dp: *const f32,
    kp: usize,
    g: *mut f32,
    n: usize,
) {
    let c = geo.c;
    let mask: __mmask16 = ((1u32 << c) - 1) as __mmask16;
    let (rows, cols) = (geo.rows as isize, geo.cols as isize);
    let mut walk = CellWalker::new(geo);
    for m in 0..n {
        let (r, q) = walk.at(m);
        let (r, q) = (r as isize, q as isize);
        // SAFETY: cell `m < n` of the adjoint.
        let at = unsafe { g.add(m * c) };
        // Three accumulators (one per filter) keep the dependency chains short.
        // SAFETY: the lanes of `mask` are cell `m`'s `C` numbers.
        let mut acc = [unsafe { _mm512_maskz_loadu_ps(mask, at) }, _mm512_setzero_ps(), _mm512_setzero_ps()];
        for t in taps {
            let (rr, qq) = (r - t.dy, q - t.dx);
            if rr < 0 || qq < 0 || rr >= rows || qq >= cols {
                continue;
            }
            // SAFETY: the source (rr, qq) is on cell `m`'s board, so one of the `n` cells.
            let i = unsafe { *slot.get_unchecked((m as isize - t.dy * cols - t.dx) as usize) };
            if i == u32::MAX {
                continue;
            }
            // SAFETY: the slot map names rows inside `dp`.
            let row = unsafe { dp.add(i as usize * kp) };
            for (f, (acc, &k)) in acc.iter_mut().zip(&t.k).enumerate() {
                if k != 0.0 {
                    // SAFETY: filter `f`'s run `f C .. (f + 1) C` is inside the row (`3C <= kp`).
                    let v = unsafe { _mm512_maskz_loadu_ps(mask, row.add(f * c)) };
                    *acc = _mm512_fmadd_ps(_mm512_set1_ps(k), v, *acc);
                }
            }
        }
        // SAFETY: as the load of `at` above.
        unsafe { _mm512_mask_storeu_ps(at, mask, _mm512_add_ps(acc[0], _mm512_add_ps(acc[1], acc[2]))) };
    }
}

/// See [`portable::col_sum_acc`]; `n` must be a multiple of 16 (else the portable kernel runs).
pub(crate) fn col_sum_acc(a: Mat<'_, f32>, out: &mut [f32]) {
    let n = a.cols();
    if !has_avx512() || !n.is_multiple_of(LANES) {
        return portable::col_sum_acc(a, out);
    }
    assert!(out.len() >= n, "col_sum_acc: out has {} numbers, A has {n} columns", out.len());
    // SAFETY: feature present; the `Mat` view holds `A`, and `out` its `n` columns.
    unsafe { col_sum_avx512(a.rows(), n, a.data().as_ptr(), a.ld(), out.as_mut_ptr()) }
}

/// # Safety
/// AVX-512F present; `a` holds `m` rows of stride `lda` with `n` numbers each (a multiple of
/// 16), `out` holds `n` numbers.
#[target_feature(enable = "avx512f")]
unsafe fn col_sum_avx512(m: usize, n: usize, a: *const f32, lda: usize, out: *mut f32) {
    let mut col = 0;
    while col < n {
        let nv = ((n - col) / LANES).min(8);
        let mut acc = [_mm512_setzero_ps(); 8];
        for i in 0..m {
            // SAFETY: row `i < m` of `A`, from column `col < n`.
            let row = unsafe { a.add(i * lda + col) };
            for (v, x) in acc.iter_mut().enumerate().take(nv) {
                // SAFETY: columns `col + 16 v ..+16 <= n` of the row.
                *x = _mm512_add_ps(*x, unsafe { _mm512_loadu_ps(row.add(v * LANES)) });
            }
        }
        for (v, x) in acc.iter().enumerate().take(nv) {
            // SAFETY: `col + 16 v ..+16 <= n` numbers of `out`.
            let o = unsafe { out.add(col + v * LANES) };
            // SAFETY: as above.
            unsafe { _mm512_storeu_ps(o, _mm512_add_ps(_mm512_loadu_ps(o), *x)) };
        }
        col += nv * LANES;
    }
}
