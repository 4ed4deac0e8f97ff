//! Kernel dispatch: the same driver code runs the portable kernels (any [`Real`]) or, for
//! `f32` on CPUs that have it, the AVX-512 kernels.

use super::packed::Tap;
use super::portable::{self, Epilogue, Geo};
use super::real::Real;
use super::Backend;

/// The kernels a number type can run, chosen by [`Backend`].
pub(crate) trait Ops: Real {
    /// See [`portable::gemm`].
    #[allow(clippy::too_many_arguments)]
    fn gemm(
        be: Backend,
        m: usize,
        n: usize,
        k: usize,
        a: &[Self],
        lda: usize,
        b: &[Self],
        ldb: usize,
        c: &mut [Self],
        ldc: usize,
        epi: Epilogue<'_, Self>,
    );
    /// See [`portable::gemm_tn_acc`].
    #[allow(clippy::too_many_arguments)]
    fn gemm_tn_acc(
        be: Backend,
        m: usize,
        na: usize,
        nb: usize,
        a: &[Self],
        lda: usize,
        b: &[Self],
        ldb: usize,
        c: &mut [Self],
        ldc: usize,
    );
    /// See [`portable::perceive`].
    fn perceive(be: Backend, geo: &Geo, taps: &[Tap<Self>], state: &[Self], cells: &[u32], p: &mut [Self], kp: usize);
    /// See [`portable::col_sum_acc`].
    fn col_sum_acc(be: Backend, m: usize, n: usize, a: &[Self], lda: usize, out: &mut [Self]);
    /// See [`portable::gather_adjoint`].
    fn gather_adjoint(be: Backend, geo: &Geo, taps: &[Tap<Self>], slot: &[u32], dp: &[Self], kp: usize, g: &mut [Self]);
}

impl Ops for f64 {
    fn gemm(
        _: Backend,
        m: usize,
        n: usize,
        k: usize,
        a: &[f64],
        lda: usize,
        b: &[f64],
        ldb: usize,
        c: &mut [f64],
        ldc: usize,
        epi: Epilogue<'_, f64>,
    ) {
        portable::gemm(m, n, k, a, lda, b, ldb, c, ldc, epi)
    }
    fn gemm_tn_acc(
        _: Backend,
        m: usize,
        na: usize,
        nb: usize,
        a: &[f64],
        lda: usize,
        b: &[f64],
        ldb: usize,
        c: &mut [f64],
        ldc: usize,
    ) {
        portable::gemm_tn_acc(m, na, nb, a, lda, b, ldb, c, ldc)
    }
    fn perceive(_: Backend, geo: &Geo, taps: &[Tap<f64>], state: &[f64], cells: &[u32], p: &mut [f64], kp: usize) {
        portable::perceive(geo, taps, state, cells, p, kp)
    }
    fn col_sum_acc(_: Backend, m: usize, n: usize, a: &[f64], lda: usize, out: &mut [f64]) {
        portable::col_sum_acc(m, n, a, lda, out)
    }
    fn gather_adjoint(_: Backend, geo: &Geo, taps: &[Tap<f64>], slot: &[u32], dp: &[f64], kp: usize, g: &mut [f64]) {
        portable::gather_adjoint(geo, taps, slot, dp, kp, g)
    }
}

impl Ops for f32 {
    fn gemm(
        be: Backend,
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
        match be {
            #[cfg(target_arch = "x86_64")]
            Backend::Avx512 => super::avx512::gemm(m, n, k, a, lda, b, ldb, c, ldc, epi),
            _ => portable::gemm(m, n, k, a, lda, b, ldb, c, ldc, epi),
        }
    }
    fn gemm_tn_acc(
        be: Backend,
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
        match be {
            #[cfg(target_arch = "x86_64")]
            Backend::Avx512 => super::avx512::gemm_tn_acc(m, na, nb, a, lda, b, ldb, c, ldc),
            _ => portable::gemm_tn_acc(m, na, nb, a, lda, b, ldb, c, ldc),
        }
    }
    fn perceive(be: Backend, geo: &Geo, taps: &[Tap<f32>], state: &[f32], cells: &[u32], p: &mut [f32], kp: usize) {
        match be {
            #[cfg(target_arch = "x86_64")]
            Backend::Avx512 => super::avx512::perceive(geo, taps, state, cells, p, kp),
            _ => portable::perceive(geo, taps, state, cells, p, kp),
        }
    }
    fn col_sum_acc(be: Backend, m: usize, n: usize, a: &[f32], lda: usize, out: &mut [f32]) {
        match be {
            #[cfg(target_arch = "x86_64")]
            Backend::Avx512 => super::avx512::col_sum_acc(m, n, a, lda, out),
            _ => portable::col_sum_acc(m, n, a, lda, out),
        }
    }
    fn gather_adjoint(be: Backend, geo: &Geo, taps: &[Tap<f32>], slot: &[u32], dp: &[f32], kp: usize, g: &mut [f32]) {
        match be {
            #[cfg(target_arch = "x86_64")]
            Backend::Avx512 => super::avx512::gather_adjoint(geo, taps, slot, dp, kp, g),
            _ => portable::gather_adjoint(geo, taps, slot, dp, kp, g),
        }
    }
}
