//! AVX2 + FMA kernels for `f32`, for x86-64 CPUs without AVX-512 (many AMD servers and
//! laptops, and this project's development machine). The MLP layers and their weight
//! gradients run through a register-blocked GEMM micro-kernel with 8-lane vectors, the same
//! loop as the AVX-512 one at half the width and with half the registers (16 ymm). The
//! perception stencil, its adjoint and the bias gradient are the portable kernels compiled for
//! AVX2 (their inner loops run over channels or columns, which the compiler vectorizes; the
//! results are bit-identical to the portable kernels').
//!
//! Every entry point checks the CPU features once per call (a cheap cached test) and
//! otherwise runs the portable kernel, and checks the bounds it will touch in every build (the
//! matrix operands through the [`Mat`] views), so the safe signatures are sound.

use std::arch::x86_64::*;

use super::packed::Tap;
use super::portable::{self, Epilogue, Geo, Mat, MatMut};

#[cfg(test)]
mod tests;

/// Lanes of one `__m256` vector.
const WIDTH: usize = 8;

/// Whether this CPU has AVX2 and FMA (both are needed).
#[inline(always)]
pub(crate) fn has_avx2_fma() -> bool {
    std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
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
    /// Store `max(0, sum)` (zero for NaN, as the portable kernel).
    Relu,
    /// Store the sum where `h[row * ldh + col] > 0`, else zero.
    ReluMask { h: *const f32, ldh: usize },
}

/// One GEMM as the micro-kernel sees it: for `row < rows`, `col < 8 nv`,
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
            nv: b.cols() / WIDTH,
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

/// See [`portable::gemm`]; `n` must be a multiple of 8 (else the portable kernel runs).
pub(crate) fn gemm(a: Mat<'_, f32>, b: Mat<'_, f32>, mut c: MatMut<'_, f32>, epi: Epilogue<'_, f32>) {
    if !has_avx2_fma() || !b.cols().is_multiple_of(WIDTH) {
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
    // SAFETY: AVX2 and FMA are present (checked above); `assert_gemm` checked that the shapes
    // agree, and the `Mat` views that their buffers hold them, which is `RawGemm`'s invariant
    // (`C` is borrowed mutably, so it overlaps nothing).
    unsafe { run_gemm::<false>(&g) }
}

/// See [`portable::gemm_tn_acc`]; `nb` must be a multiple of 8 (else the portable kernel runs).
pub(crate) fn gemm_tn_acc(a: Mat<'_, f32>, b: Mat<'_, f32>, mut c: MatMut<'_, f32>) {
    if !has_avx2_fma() || !b.cols().is_multiple_of(WIDTH) {
        return portable::gemm_tn_acc(a, b, c);
    }
    portable::assert_gemm_tn(&a, &b, &c);
    let g = RawGemm::new(a.cols(), a.rows(), &a, &b, &mut c, Start::Accumulate, Finish::Store);
    // SAFETY: as in `gemm`, with `A` read transposed: `A(row, l) = a[l * lda + row]` for
    // `row < na = a.cols()`, `l < m = a.rows()`, inside the checked view.
    unsafe { run_gemm::<true>(&g) }
}

/// Run a GEMM with the register blocking that suits its width: `6 x 2` vectors (12
/// accumulators, 2 of `B`, 1 broadcast) where the width is an even number of vectors, else
/// `12 x 1`; both fit the 16 ymm registers.
///
/// # Safety
/// AVX2 and FMA must be present and `g` must hold [`RawGemm`]'s invariant.
#[target_feature(enable = "avx2,fma")]
unsafe fn run_gemm<const TRANSPOSED_A: bool>(g: &RawGemm) {
    // SAFETY (both): the caller's contract, passed on.
    if g.nv.is_multiple_of(2) {
        unsafe { tiles::<TRANSPOSED_A, 6, 2>(g) }
    } else {
        unsafe { tiles::<TRANSPOSED_A, 12, 1>(g) }
    }
}

/// Cover `C` with `MR x NV` blocks, and `1 x NV` blocks for the rows left over; `NV` must
/// divide `g.nv`.
///
/// # Safety
/// As [`run_gemm`].
#[target_feature(enable = "avx2,fma")]
#[inline]
unsafe fn tiles<const TRANSPOSED_A: bool, const MR: usize, const NV: usize>(g: &RawGemm) {
    let mut j = 0;
    while j + NV <= g.nv {
        let col = j * WIDTH;
        let mut i = 0;
        while i + MR <= g.rows {
            // SAFETY: rows `i..i + MR` and columns `col..col + 8 NV` are inside `C`.
            unsafe { micro::<TRANSPOSED_A, MR, NV>(g, i, col) };
            i += MR;
        }
        while i < g.rows {
            // SAFETY: row `i` and columns `col..col + 8 NV` are inside `C`.
            unsafe { micro::<TRANSPOSED_A, 1, NV>(g, i, col) };
            i += 1;
        }
        j += NV;
    }
}

/// The register-blocked micro-kernel: the `MR x 8 NV` block of `C` at rows `row0..`, columns
/// `col0..`.
///
/// # Safety
/// As [`run_gemm`], and `row0 + MR <= g.rows`, `col0 + 8 NV <= 8 g.nv`, so that every element
/// below is inside its operand by [`RawGemm`]'s invariant.
#[target_feature(enable = "avx2,fma")]
#[inline]
unsafe fn micro<const TRANSPOSED_A: bool, const MR: usize, const NV: usize>(g: &RawGemm, row0: usize, col0: usize) {
    let g = *g;
    let mut acc = [[_mm256_setzero_ps(); NV]; MR];
    match g.start {
        Start::Zero => {}
        Start::Bias(bias) => {
            for v in 0..NV {
                // SAFETY: the bias row has one number per column of `C`.
                let bv = unsafe { _mm256_loadu_ps(bias.add(col0 + v * WIDTH)) };
                for r in acc.iter_mut() {
                    r[v] = bv;
                }
            }
        }
        Start::Accumulate => {
            for (r, row) in acc.iter_mut().enumerate() {
                for (v, x) in row.iter_mut().enumerate() {
                    // SAFETY: element (row0 + r, col0 + 8 v) and the 7 after it are in `C`.
                    *x = unsafe { _mm256_loadu_ps(g.c.add((row0 + r) * g.ldc + col0 + v * WIDTH)) };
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
        let mut bv = [_mm256_setzero_ps(); NV];
        for (v, x) in bv.iter_mut().enumerate() {
            // SAFETY: columns `col0 + 8 v ..+8` of row `l` are inside `B`.
            *x = unsafe { _mm256_loadu_ps(bp.add(v * WIDTH)) };
        }
        for (r, row) in acc.iter_mut().enumerate() {
            let ar = _mm256_set1_ps(a_at(r, l));
            for (x, &b) in row.iter_mut().zip(&bv) {
                *x = _mm256_fmadd_ps(ar, b, *x);
            }
        }
    }
    let zero = _mm256_setzero_ps();
    for (r, row) in acc.iter().enumerate() {
        for (v, &x) in row.iter().enumerate() {
            let col = col0 + v * WIDTH;
            let out = match g.finish {
                Finish::Store => x,
                // `max` returns its second operand when the first is NaN: zero, as portable.
                Finish::Relu => _mm256_max_ps(x, zero),
                Finish::ReluMask { h, ldh } => {
                    // SAFETY: the mask has `C`'s shape; this is its element (row0 + r, col).
                    let hv = unsafe { _mm256_loadu_ps(h.add((row0 + r) * ldh + col)) };
                    _mm256_and_ps(_mm256_cmp_ps::<_CMP_GT_OQ>(hv, zero), x)
                }
            };
            // SAFETY: element (row0 + r, col) and the 7 after it are in `C`.
            unsafe { _mm256_storeu_ps(g.c.add((row0 + r) * g.ldc + col), out) };
        }
    }
}

/// See [`portable::perceive`]: the same kernel compiled for AVX2 (identical results).
pub(crate) fn perceive(geo: &Geo, taps: &[Tap<f32>], state: &[f32], cells: &[u32], p: &mut [f32], kp: usize) {
    if !has_avx2_fma() {
        return portable::perceive(geo, taps, state, cells, p, kp);
    }
    // SAFETY: AVX2 and FMA are present; the portable kernel checks its own bounds.
    unsafe { perceive_avx2(geo, taps, state, cells, p, kp) }
}

/// # Safety
/// AVX2 and FMA present.
#[target_feature(enable = "avx2,fma")]
unsafe fn perceive_avx2(geo: &Geo, taps: &[Tap<f32>], state: &[f32], cells: &[u32], p: &mut [f32], kp: usize) {
    portable::perceive(geo, taps, state, cells, p, kp)
}

/// See [`portable::gather_adjoint`]: the same kernel compiled for AVX2 (identical results).
pub(crate) fn gather_adjoint(geo: &Geo, taps: &[Tap<f32>], slot: &[u32], dp: &[f32], kp: usize, g: &mut [f32]) {
    if !has_avx2_fma() {
        return portable::gather_adjoint(geo, taps, slot, dp, kp, g);
    }
    // SAFETY: AVX2 and FMA are present; the portable kernel checks its own bounds.
    unsafe { gather_adjoint_avx2(geo, taps, slot, dp, kp, g) }
}

/// # Safety
/// AVX2 and FMA present.
#[target_feature(enable = "avx2,fma")]
unsafe fn gather_adjoint_avx2(geo: &Geo, taps: &[Tap<f32>], slot: &[u32], dp: &[f32], kp: usize, g: &mut [f32]) {
    portable::gather_adjoint(geo, taps, slot, dp, kp, g)
}

/// See [`portable::col_sum_acc`]: the same kernel compiled for AVX2 (identical results).
pub(crate) fn col_sum_acc(a: Mat<'_, f32>, out: &mut [f32]) {
    if !has_avx2_fma() {
        return portable::col_sum_acc(a, out);
    }
    // SAFETY: AVX2 and FMA are present; the portable kernel checks its own bounds.
    unsafe { col_sum_avx2(a, out) }
}

/// # Safety
/// AVX2 and FMA present.
#[target_feature(enable = "avx2,fma")]
unsafe fn col_sum_avx2(a: Mat<'_, f32>, out: &mut [f32]) {
    portable::col_sum_acc(a, out)
}
