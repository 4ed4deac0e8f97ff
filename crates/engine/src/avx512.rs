//! AVX-512F kernels for `f32`: register-blocked GEMM micro-kernels for the MLP layers and
//! their gradients, and the perception stencil and its adjoint with one 16-lane vector per
//! cell state. Every entry point checks the CPU feature once per call (a cheap cached test) and
//! otherwise runs the portable kernel, and checks the slice bounds it will touch, so the safe
//! signatures are sound.
//!
//! Register blocking: a micro-kernel keeps an `MR x NV` block of 16-lane accumulators in
//! registers (24 of the 32 zmm registers) while it walks the shared dimension, loading `NV`
//! vectors of `B` and broadcasting `MR` numbers of `A` per step.

use std::arch::x86_64::*;

use super::packed::{Tap, LANES};
use super::portable::{self, Epilogue, Geo};

#[inline(always)]
fn has_avx512() -> bool {
    std::arch::is_x86_feature_detected!("avx512f")
}

/// The epilogue as raw parts.
#[derive(Clone, Copy)]
struct Epi {
    kind: u8,
    bias: *const f32,
    h: *const f32,
    ldh: usize,
}

const PLAIN: u8 = 0;
const BIAS: u8 = 1;
const BIAS_RELU: u8 = 2;
const RELU_MASK: u8 = 3;

/// See [`portable::gemm`]; `n` must be a multiple of 16 (else the portable kernel runs).
#[allow(clippy::too_many_arguments)]
pub(crate) fn gemm(
    m: usize,
    n: usize,
    k: usize,
    a: &[f32],
    lda: usize,
    b: &[f32],
    ldb: usize,
    c: &mut [f32],
    ldc: usize,
    epi: Epilogue<'_, f32>,
) {
    if m == 0 {
        return;
    }
    if !has_avx512() || n % LANES != 0 {
        return portable::gemm(m, n, k, a, lda, b, ldb, c, ldc, epi);
    }
    assert!(a.len() >= (m - 1) * lda + k && lda >= k, "gemm: A too short");
    assert!(k == 0 || (b.len() >= (k - 1) * ldb + n && ldb >= n), "gemm: B too short");
    assert!(c.len() >= (m - 1) * ldc + n && ldc >= n, "gemm: C too short");
    let e = match epi {
        Epilogue::Plain => Epi { kind: PLAIN, bias: std::ptr::null(), h: std::ptr::null(), ldh: 0 },
        Epilogue::Bias(bias) => {
            assert!(bias.len() >= n);
            Epi { kind: BIAS, bias: bias.as_ptr(), h: std::ptr::null(), ldh: 0 }
        }
        Epilogue::BiasRelu(bias) => {
            assert!(bias.len() >= n);
            Epi { kind: BIAS_RELU, bias: bias.as_ptr(), h: std::ptr::null(), ldh: 0 }
        }
        Epilogue::ReluMask { h, ldh } => {
            assert!(h.len() >= (m - 1) * ldh + n && ldh >= n);
            Epi { kind: RELU_MASK, bias: std::ptr::null(), h: h.as_ptr(), ldh }
        }
    };
    // SAFETY: the feature is present and every access below stays within the bounds checked.
    unsafe { gemm_blocked(m, n, k, a.as_ptr(), lda, b.as_ptr(), ldb, c.as_mut_ptr(), ldc, e) }
}

#[target_feature(enable = "avx512f")]
#[allow(clippy::too_many_arguments)]
unsafe fn gemm_blocked(
    m: usize,
    n: usize,
    k: usize,
    a: *const f32,
    lda: usize,
    b: *const f32,
    ldb: usize,
    c: *mut f32,
    ldc: usize,
    e: Epi,
) {
    let nv = n / LANES;
    macro_rules! run {
        ($mr:literal, $nv:literal) => {{
            let mut j = 0;
            while j + $nv <= nv {
                let col = j * LANES;
                let mut i = 0;
                while i + $mr <= m {
                    micro::<$mr, $nv>(k, a.add(i * lda), lda, b.add(col), ldb, c.add(i * ldc + col), ldc, e, i, col);
                    i += $mr;
                }
                while i < m {
                    micro::<1, $nv>(k, a.add(i * lda), lda, b.add(col), ldb, c.add(i * ldc + col), ldc, e, i, col);
                    i += 1;
                }
                j += $nv;
            }
            j
        }};
    }
    if nv % 8 == 0 {
        run!(3, 8);
    } else if nv == 3 {
        run!(8, 3);
    } else {
        run!(12, 1);
    }
}

/// `C[MR][NV*16]` block at rows `row0..`, columns `col0..` of the whole product.
#[target_feature(enable = "avx512f")]
#[inline]
#[allow(clippy::too_many_arguments)]
unsafe fn micro<const MR: usize, const NV: usize>(
    k: usize,
    a: *const f32,
    lda: usize,
    b: *const f32,
    ldb: usize,
    c: *mut f32,
    ldc: usize,
    e: Epi,
    row0: usize,
    col0: usize,
) {
    let mut acc = [[_mm512_setzero_ps(); NV]; MR];
    if e.kind == BIAS || e.kind == BIAS_RELU {
        for v in 0..NV {
            let bv = _mm512_loadu_ps(e.bias.add(col0 + v * LANES));
            for r in acc.iter_mut() {
                r[v] = bv;
            }
        }
    }
    for l in 0..k {
        let bp = b.add(l * ldb);
        // Hold the smaller operand set in registers (MR broadcasts or NV vectors of B) so
        // that it and the MR x NV accumulators fit the 32 zmm registers without spilling.
        if MR <= NV {
            let mut av = [_mm512_setzero_ps(); MR];
            for (r, x) in av.iter_mut().enumerate() {
                *x = _mm512_set1_ps(*a.add(r * lda + l));
            }
            for v in 0..NV {
                let bv = _mm512_loadu_ps(bp.add(v * LANES));
                for r in 0..MR {
                    acc[r][v] = _mm512_fmadd_ps(av[r], bv, acc[r][v]);
                }
            }
        } else {
            let mut bv = [_mm512_setzero_ps(); NV];
            for (v, x) in bv.iter_mut().enumerate() {
                *x = _mm512_loadu_ps(bp.add(v * LANES));
            }
            for r in 0..MR {
                let av = _mm512_set1_ps(*a.add(r * lda + l));
                for v in 0..NV {
                    acc[r][v] = _mm512_fmadd_ps(av, bv[v], acc[r][v]);
                }
            }
        }
    }
    let zero = _mm512_setzero_ps();
    for (r, row) in acc.iter().enumerate() {
        for (v, &x) in row.iter().enumerate() {
            let out = match e.kind {
                BIAS_RELU => _mm512_max_ps(x, zero),
                RELU_MASK => {
                    let h = _mm512_loadu_ps(e.h.add((row0 + r) * e.ldh + col0 + v * LANES));
                    let keep = _mm512_cmp_ps_mask::<_CMP_GT_OQ>(h, zero);
                    _mm512_maskz_mov_ps(keep, x)
                }
                _ => x,
            };
            _mm512_storeu_ps(c.add(r * ldc + v * LANES), out);
        }
    }
}

/// See [`portable::gemm_tn_acc`]; `nb` must be a multiple of 16 (else the portable kernel runs).
#[allow(clippy::too_many_arguments)]
pub(crate) fn gemm_tn_acc(
    m: usize,
    na: usize,
    nb: usize,
    a: &[f32],
    lda: usize,
    b: &[f32],
    ldb: usize,
    c: &mut [f32],
    ldc: usize,
) {
    if m == 0 || na == 0 {
        return;
    }
    if !has_avx512() || nb % LANES != 0 {
        return portable::gemm_tn_acc(m, na, nb, a, lda, b, ldb, c, ldc);
    }
    assert!(a.len() >= (m - 1) * lda + na && lda >= na, "gemm_tn: A too short");
    assert!(b.len() >= (m - 1) * ldb + nb && ldb >= nb, "gemm_tn: B too short");
    assert!(c.len() >= (na - 1) * ldc + nb && ldc >= nb, "gemm_tn: C too short");
    // SAFETY: the feature is present and the bounds are checked.
    unsafe { gemm_tn_blocked(m, na, nb, a.as_ptr(), lda, b.as_ptr(), ldb, c.as_mut_ptr(), ldc) }
}

#[target_feature(enable = "avx512f")]
#[allow(clippy::too_many_arguments)]
unsafe fn gemm_tn_blocked(
    m: usize,
    na: usize,
    nb: usize,
    a: *const f32,
    lda: usize,
    b: *const f32,
    ldb: usize,
    c: *mut f32,
    ldc: usize,
) {
    let nv = nb / LANES;
    macro_rules! run {
        ($pr:literal, $nv:literal) => {{
            let mut j = 0;
            while j + $nv <= nv {
                let col = j * LANES;
                let mut p = 0;
                while p + $pr <= na {
                    micro_tn::<$pr, $nv>(m, a.add(p), lda, b.add(col), ldb, c.add(p * ldc + col), ldc);
                    p += $pr;
                }
                while p < na {
                    micro_tn::<1, $nv>(m, a.add(p), lda, b.add(col), ldb, c.add(p * ldc + col), ldc);
                    p += 1;
                }
                j += $nv;
            }
        }};
    }
    if nv % 8 == 0 {
        run!(3, 8);
    } else if nv == 3 {
        run!(8, 3);
    } else {
        run!(12, 1);
    }
}

#[target_feature(enable = "avx512f")]
#[inline]
unsafe fn micro_tn<const PR: usize, const NV: usize>(
    m: usize,
    a: *const f32,
    lda: usize,
    b: *const f32,
    ldb: usize,
    c: *mut f32,
    ldc: usize,
) {
    let mut acc = [[_mm512_setzero_ps(); NV]; PR];
    for (r, row) in acc.iter_mut().enumerate() {
        for (v, x) in row.iter_mut().enumerate() {
            *x = _mm512_loadu_ps(c.add(r * ldc + v * LANES));
        }
    }
    for i in 0..m {
        let bp = b.add(i * ldb);
        let ap = a.add(i * lda);
        // As in `micro`: keep the smaller operand set in registers.
        if PR <= NV {
            let mut av = [_mm512_setzero_ps(); PR];
            for (r, x) in av.iter_mut().enumerate() {
                *x = _mm512_set1_ps(*ap.add(r));
            }
            for v in 0..NV {
                let bv = _mm512_loadu_ps(bp.add(v * LANES));
                for r in 0..PR {
                    acc[r][v] = _mm512_fmadd_ps(av[r], bv, acc[r][v]);
                }
            }
        } else {
            let mut bv = [_mm512_setzero_ps(); NV];
            for (v, x) in bv.iter_mut().enumerate() {
                *x = _mm512_loadu_ps(bp.add(v * LANES));
            }
            for r in 0..PR {
                let av = _mm512_set1_ps(*ap.add(r));
                for v in 0..NV {
                    acc[r][v] = _mm512_fmadd_ps(av, bv[v], acc[r][v]);
                }
            }
        }
    }
    for (r, row) in acc.iter().enumerate() {
        for (v, &x) in row.iter().enumerate() {
            _mm512_storeu_ps(c.add(r * ldc + v * LANES), x);
        }
    }
}

/// See [`portable::perceive`]; needs `C <= 16` (else the portable kernel runs).
pub(crate) fn perceive(geo: &Geo, taps: &[Tap<f32>], state: &[f32], cells: &[u32], p: &mut [f32], kp: usize) {
    let c = geo.c;
    if !has_avx512() || c > LANES || kp < 3 * c {
        return portable::perceive(geo, taps, state, cells, p, kp);
    }
    let n = state.len() / c;
    assert!(cells.iter().all(|&g| (g as usize) < n), "perceive: cell out of range");
    assert!(p.len() >= cells.len() * kp, "perceive: P too short");
    // SAFETY: feature present; every neighbour index is inside the board (checked per tap),
    // so within `state`; rows of `p` are within the checked length.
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
    #[inline(always)]
    unsafe fn interior(&self, base: *const f32, mask: __mmask16) -> __m512 {
        let mut acc = _mm512_setzero_ps();
        for j in 0..self.n {
            let s = _mm512_maskz_loadu_ps(mask, base.offset(self.off[j]));
            acc = _mm512_fmadd_ps(_mm512_set1_ps(self.w[j]), s, acc);
        }
        acc
    }

    /// The same for a cell at (`r`, `q`) near the edge: taps off the board are skipped.
    #[inline(always)]
    unsafe fn edge(&self, base: *const f32, mask: __mmask16, r: isize, q: isize, rows: isize, cols: isize) -> __m512 {
        let mut acc = _mm512_setzero_ps();
        for j in 0..self.n {
            let (rr, qq) = (r + self.dy[j], q + self.dx[j]);
            if rr < 0 || qq < 0 || rr >= rows || qq >= cols {
                continue;
            }
            let s = _mm512_maskz_loadu_ps(mask, base.offset(self.off[j]));
            acc = _mm512_fmadd_ps(_mm512_set1_ps(self.w[j]), s, acc);
        }
        acc
    }
}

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
        let base = state.offset(g as isize * c as isize);
        let [fid, fx, fy] = if r > 0 && q > 0 && r + 1 < rows && q + 1 < cols {
            [filters[0].interior(base, mask), filters[1].interior(base, mask), filters[2].interior(base, mask)]
        } else {
            [
                filters[0].edge(base, mask, r, q, rows, cols),
                filters[1].edge(base, mask, r, q, rows, cols),
                filters[2].edge(base, mask, r, q, rows, cols),
            ]
        };
        let row = p.add(i * kp);
        // Zero the padding first (the rows' last vector), then the three filter runs.
        _mm512_storeu_ps(row.add(kp - LANES), _mm512_setzero_ps());
        _mm512_mask_storeu_ps(row, mask, fid);
        _mm512_mask_storeu_ps(row.add(c), mask, fx);
        _mm512_mask_storeu_ps(row.add(2 * c), mask, fy);
    }
}

/// See [`portable::gather_adjoint`]; needs `C <= 16` (else the portable kernel runs).
pub(crate) fn gather_adjoint(geo: &Geo, taps: &[Tap<f32>], slot: &[u32], dp: &[f32], kp: usize, g: &mut [f32]) {
    let c = geo.c;
    if !has_avx512() || c > LANES || kp < 3 * c {
        return portable::gather_adjoint(geo, taps, slot, dp, kp, g);
    }
    let n = g.len() / c;
    assert!(slot.len() >= n, "gather_adjoint: slot map too short");
    let rows = slot[..n].iter().filter(|&&i| i != u32::MAX).map(|&i| i as usize + 1).max().unwrap_or(0);
    assert!(dp.len() >= rows * kp, "gather_adjoint: dP too short");
    // SAFETY: feature present; sources are checked to be on the board and their rows in `dp`.
    unsafe { gather_adjoint_avx512(geo, taps, slot, dp.as_ptr(), kp, g.as_mut_ptr(), n) }
}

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
        let at = g.add(m * c);
        // Three accumulators (one per filter) keep the dependency chains short.
        let mut acc = [_mm512_maskz_loadu_ps(mask, at), _mm512_setzero_ps(), _mm512_setzero_ps()];
        for t in taps {
            let (rr, qq) = (r - t.dy, q - t.dx);
            if rr < 0 || qq < 0 || rr >= rows || qq >= cols {
                continue;
            }
            let i = *slot.get_unchecked((m as isize - t.dy * cols - t.dx) as usize);
            if i == u32::MAX {
                continue;
            }
            let row = dp.add(i as usize * kp);
            for f in 0..3 {
                if t.k[f] != 0.0 {
                    let v = _mm512_maskz_loadu_ps(mask, row.add(f * c));
                    acc[f] = _mm512_fmadd_ps(_mm512_set1_ps(t.k[f]), v, acc[f]);
                }
            }
        }
        _mm512_mask_storeu_ps(at, mask, _mm512_add_ps(acc[0], _mm512_add_ps(acc[1], acc[2])));
    }
}

/// See [`portable::col_sum_acc`]; `n` must be a multiple of 16 (else the portable kernel runs).
pub(crate) fn col_sum_acc(m: usize, n: usize, a: &[f32], lda: usize, out: &mut [f32]) {
    if m == 0 {
        return;
    }
    if !has_avx512() || n % LANES != 0 {
        return portable::col_sum_acc(m, n, a, lda, out);
    }
    assert!(a.len() >= (m - 1) * lda + n && lda >= n && out.len() >= n, "col_sum_acc: bounds");
    // SAFETY: feature present, bounds checked.
    unsafe { col_sum_avx512(m, n, a.as_ptr(), lda, out.as_mut_ptr()) }
}

#[target_feature(enable = "avx512f")]
unsafe fn col_sum_avx512(m: usize, n: usize, a: *const f32, lda: usize, out: *mut f32) {
    let mut col = 0;
    while col < n {
        let nv = ((n - col) / LANES).min(8);
        let mut acc = [_mm512_setzero_ps(); 8];
        for i in 0..m {
            let row = a.add(i * lda + col);
            for (v, x) in acc.iter_mut().enumerate().take(nv) {
                *x = _mm512_add_ps(*x, _mm512_loadu_ps(row.add(v * LANES)));
            }
        }
        for (v, x) in acc.iter().enumerate().take(nv) {
            let o = out.add(col + v * LANES);
            _mm512_storeu_ps(o, _mm512_add_ps(_mm512_loadu_ps(o), *x));
        }
        col += nv * LANES;
    }
}
