//! The AVX2 kernels against the portable ones, on shapes that exercise both register
//! blockings (`NV` = 2 and 1, with leftover rows), every epilogue, and the bounds checks. On a
//! CPU without AVX2 and FMA the entry points run the portable kernels, so the comparisons
//! still hold (and `the_machine_runs_the_avx2_kernels` says which ran).

use super::super::packed::{round_lanes, taps, Tap};
use super::super::portable::{self, Epilogue, Geo, Mat, MatMut};
use super::*;

/// Deterministic test numbers in about -1..1, some exactly zero (the ReLU masks).
fn numbers(n: usize, seed: usize) -> Vec<f32> {
    (0..n).map(|i| ((i * 37 + seed * 11) % 23) as f32 / 11.0 - 1.0).collect()
}

fn assert_close(what: &str, fast: &[f32], slow: &[f32]) {
    assert_eq!(fast.len(), slow.len(), "{what}: lengths");
    for (i, (x, y)) in fast.iter().zip(slow).enumerate() {
        assert!((x - y).abs() <= 1e-4 * (1.0 + y.abs()), "{what}: index {i}: AVX2 {x}, portable {y}");
    }
}

/// (m, n, k): NV = 2 (n = 16, 32, 48, 128), NV = 1 (n = 8, 24), rows that are and are not
/// multiples of each MR, an empty shared dimension, and no rows.
const SHAPES: [(usize, usize, usize); 9] = [
    (7, 128, 45),
    (13, 48, 128),
    (25, 16, 128),
    (5, 32, 12),
    (1, 24, 3),
    (0, 16, 4),
    (4, 16, 0),
    (26, 8, 15),
    (12, 24, 7),
];

#[test]
fn gemm_matches_portable_for_every_blocking_and_epilogue() {
    for (s, &(m, n, k)) in SHAPES.iter().enumerate() {
        let (lda, ldc) = (k + 3, n + 8);
        let a = numbers(m * lda, s);
        let b = numbers(k * n, s + 1);
        let bias = numbers(n, s + 2);
        let mut h = numbers(m * n, s + 3);
        if let Some(x) = h.get_mut(1) {
            *x = f32::NAN; // a NaN activation masks its gradient, as `> 0` is false
        }
        let epilogues = [
            Epilogue::Plain,
            Epilogue::Bias(&bias),
            Epilogue::BiasRelu(&bias),
            Epilogue::ReluMask(Mat::dense(&h, m, n)),
        ];
        for epi in epilogues {
            let mut fast = vec![9.0f32; m * ldc];
            let mut slow = fast.clone();
            let (am, bm) = (Mat::new(&a, m, k, lda), Mat::dense(&b, k, n));
            gemm(am, bm, MatMut::new(&mut fast, m, n, ldc), epi);
            portable::gemm(am, bm, MatMut::new(&mut slow, m, n, ldc), epi);
            assert_close(&format!("gemm {m} x {n} x {k}, {epi:?}"), &fast, &slow);
        }
    }
}

#[test]
fn gemm_tn_acc_and_col_sum_match_portable() {
    for (s, &(m, nb, na)) in SHAPES.iter().enumerate() {
        let (lda, ldb) = (na + 5, nb + 8);
        let a = numbers(m * lda, s);
        let b = numbers(m * ldb, s + 1);
        let start = numbers(na * nb, s + 2);
        let (mut fast, mut slow) = (start.clone(), start);
        let (am, bm) = (Mat::new(&a, m, na, lda), Mat::new(&b, m, nb, ldb));
        gemm_tn_acc(am, bm, MatMut::dense(&mut fast, na, nb));
        portable::gemm_tn_acc(am, bm, MatMut::dense(&mut slow, na, nb));
        assert_close(&format!("gemm_tn_acc {m} x {na} x {nb}"), &fast, &slow);

        let out0 = numbers(nb, s + 4);
        let (mut fast, mut slow) = (out0.clone(), out0);
        col_sum_acc(bm, &mut fast);
        portable::col_sum_acc(bm, &mut slow);
        assert_eq!(fast, slow, "col_sum_acc {m} x {nb}: the same kernel, so the same numbers");
    }
}

#[test]
fn stencil_and_adjoint_are_the_portable_kernels() {
    for (c, neighbourhood) in
        [(1, ncasense_agent::Neighbourhood::Chebyshev), (16, ncasense_agent::Neighbourhood::Manhattan)]
    {
        let tp: Vec<Tap<f32>> = taps(neighbourhood);
        let geo = Geo { rows: 5, cols: 7, c };
        let n = 3 * geo.cells();
        let kp = round_lanes(3 * c);
        let state = numbers(n * c, c);
        let cells: Vec<u32> = (0..n as u32).filter(|g| g % 3 != 1).collect();
        let mut fast = vec![7.0f32; cells.len() * kp];
        let mut slow = fast.clone();
        perceive(&geo, &tp, &state, &cells, &mut fast, kp);
        portable::perceive(&geo, &tp, &state, &cells, &mut slow, kp);
        assert_eq!(fast, slow, "perceive C = {c}");

        let mut slot = vec![u32::MAX; n];
        for (i, &g) in cells.iter().enumerate() {
            slot[g as usize] = i as u32;
        }
        let dp = numbers(cells.len() * kp, c + 1);
        let g0 = numbers(n * c, c + 2);
        let (mut fast, mut slow) = (g0.clone(), g0);
        gather_adjoint(&geo, &tp, &slot, &dp, kp, &mut fast);
        portable::gather_adjoint(&geo, &tp, &slot, &dp, kp, &mut slow);
        assert_eq!(fast, slow, "gather_adjoint C = {c}");
    }
}

#[test]
#[should_panic(expected = "gemm: A 4 x 16 times B 8 x 16")]
fn gemm_with_disagreeing_shapes_is_refused() {
    let (a, b) = (vec![0.0f32; 64], vec![0.0f32; 128]);
    let mut c = vec![0.0f32; 64];
    gemm(Mat::dense(&a, 4, 16), Mat::dense(&b, 8, 16), MatMut::dense(&mut c, 4, 16), Epilogue::Plain);
}

#[test]
#[should_panic(expected = "gemm: bias has 8 numbers")]
fn gemm_with_a_short_bias_is_refused() {
    let (a, b, bias) = (vec![0.0f32; 64], vec![0.0f32; 256], vec![0.0f32; 8]);
    let mut c = vec![0.0f32; 64];
    gemm(Mat::dense(&a, 4, 16), Mat::dense(&b, 16, 16), MatMut::dense(&mut c, 4, 16), Epilogue::Bias(&bias));
}

#[test]
#[should_panic(expected = "are not whole boards")]
fn a_perception_of_part_of_a_board_is_refused() {
    let geo = Geo { rows: 4, cols: 4, c: 2 };
    let tp: Vec<Tap<f32>> = taps(ncasense_agent::Neighbourhood::Chebyshev);
    let state = vec![0.0f32; 15 * 2];
    let mut p = vec![0.0f32; 16];
    perceive(&geo, &tp, &state, &[0], &mut p, 16);
}

/// Says which kernels the other tests compared (a CPU without AVX2 and FMA compares the
/// portable kernels with themselves); on x86-64 machines of this project's CI it is AVX2.
#[test]
fn the_machine_runs_the_avx2_kernels() {
    eprintln!("AVX2 and FMA present: {}", has_avx2_fma());
    assert_eq!(super::super::Backend::Avx2.is_available(), has_avx2_fma());
}
