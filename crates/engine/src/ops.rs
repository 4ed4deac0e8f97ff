//! Kernel dispatch: the same driver code runs the portable kernels (any [`Real`]) or, for
//! `f32` on CPUs that have them, the AVX-512 or AVX2 kernels. The matrix kernels take their operands as
//! [`Mat`] / [`MatMut`] views, whose constructors check the bounds.

use super::packed::Tap;
use super::portable::{self, Epilogue, Geo, Mat, MatMut};
use super::real::Real;
use super::Backend;

/// The kernels a number type can run, chosen by [`Backend`].
pub(crate) trait Ops: Real {
    /// See [`portable::gemm`].
    fn gemm(be: Backend, a: Mat<'_, Self>, b: Mat<'_, Self>, c: MatMut<'_, Self>, epi: Epilogue<'_, Self>);
    /// See [`portable::gemm_tn_acc`].
    fn gemm_tn_acc(be: Backend, a: Mat<'_, Self>, b: Mat<'_, Self>, c: MatMut<'_, Self>);
    /// See [`portable::perceive`].
    fn perceive(be: Backend, geo: &Geo, taps: &[Tap<Self>], state: &[Self], cells: &[u32], p: &mut [Self], kp: usize);
    /// See [`portable::col_sum_acc`].
    fn col_sum_acc(be: Backend, a: Mat<'_, Self>, out: &mut [Self]);
    /// See [`portable::gather_adjoint`].
    fn gather_adjoint(be: Backend, geo: &Geo, taps: &[Tap<Self>], slot: &[u32], dp: &[Self], kp: usize, g: &mut [Self]);
}

impl Ops for f64 {
    fn gemm(_: Backend, a: Mat<'_, f64>, b: Mat<'_, f64>, c: MatMut<'_, f64>, epi: Epilogue<'_, f64>) {
        portable::gemm(a, b, c, epi)
    }
    fn gemm_tn_acc(_: Backend, a: Mat<'_, f64>, b: Mat<'_, f64>, c: MatMut<'_, f64>) {
        portable::gemm_tn_acc(a, b, c)
    }
    fn perceive(_: Backend, geo: &Geo, taps: &[Tap<f64>], state: &[f64], cells: &[u32], p: &mut [f64], kp: usize) {
        portable::perceive(geo, taps, state, cells, p, kp)
    }
    fn col_sum_acc(_: Backend, a: Mat<'_, f64>, out: &mut [f64]) {
        portable::col_sum_acc(a, out)
    }
    fn gather_adjoint(_: Backend, geo: &Geo, taps: &[Tap<f64>], slot: &[u32], dp: &[f64], kp: usize, g: &mut [f64]) {
        portable::gather_adjoint(geo, taps, slot, dp, kp, g)
    }
}

impl Ops for f32 {
    fn gemm(be: Backend, a: Mat<'_, f32>, b: Mat<'_, f32>, c: MatMut<'_, f32>, epi: Epilogue<'_, f32>) {
        match be {
            #[cfg(target_arch = "x86_64")]
            Backend::Avx512 => super::avx512::gemm(a, b, c, epi),
            #[cfg(target_arch = "x86_64")]
            Backend::Avx2 => super::avx2::gemm(a, b, c, epi),
            _ => portable::gemm(a, b, c, epi),
        }
    }
    fn gemm_tn_acc(be: Backend, a: Mat<'_, f32>, b: Mat<'_, f32>, c: MatMut<'_, f32>) {
        match be {
            #[cfg(target_arch = "x86_64")]
            Backend::Avx512 => super::avx512::gemm_tn_acc(a, b, c),
            #[cfg(target_arch = "x86_64")]
            Backend::Avx2 => super::avx2::gemm_tn_acc(a, b, c),
            _ => portable::gemm_tn_acc(a, b, c),
        }
    }
    fn perceive(be: Backend, geo: &Geo, taps: &[Tap<f32>], state: &[f32], cells: &[u32], p: &mut [f32], kp: usize) {
        match be {
            #[cfg(target_arch = "x86_64")]
            Backend::Avx512 => super::avx512::perceive(geo, taps, state, cells, p, kp),
            #[cfg(target_arch = "x86_64")]
            Backend::Avx2 => super::avx2::perceive(geo, taps, state, cells, p, kp),
            _ => portable::perceive(geo, taps, state, cells, p, kp),
        }
    }
    fn col_sum_acc(be: Backend, a: Mat<'_, f32>, out: &mut [f32]) {
        match be {
            #[cfg(target_arch = "x86_64")]
            Backend::Avx512 => super::avx512::col_sum_acc(a, out),
            #[cfg(target_arch = "x86_64")]
            Backend::Avx2 => super::avx2::col_sum_acc(a, out),
            _ => portable::col_sum_acc(a, out),
        }
    }
    fn gather_adjoint(be: Backend, geo: &Geo, taps: &[Tap<f32>], slot: &[u32], dp: &[f32], kp: usize, g: &mut [f32]) {
        match be {
            #[cfg(target_arch = "x86_64")]
            Backend::Avx512 => super::avx512::gather_adjoint(geo, taps, slot, dp, kp, g),
            #[cfg(target_arch = "x86_64")]
            Backend::Avx2 => super::avx2::gather_adjoint(geo, taps, slot, dp, kp, g),
            _ => portable::gather_adjoint(geo, taps, slot, dp, kp, g),
        }
    }
}
