//! Kernel timings (ignored by default; run with
//! `cargo test --release -p ncasense kernel_timings -- --ignored --nocapture`). Times are this
//! thread's CPU time (from /proc/thread-self/schedstat), so other processes' load matters less.

use super::driver::TILE;
use super::ops::Ops;
use super::packed::taps;
use super::portable::{Epilogue, Geo, Mat, MatMut};
use super::Backend;

/// The kernel operands of one timing: perception, W1ᵀ, hidden, W2ᵀ, output.
type Operands<'a> = (&'a [f32], &'a [f32], &'a mut [f32], &'a [f32], &'a mut [f32]);

fn cpu_ns() -> f64 {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").unwrap();
    s.split_whitespace().next().unwrap().parse().unwrap()
}

fn time<F: FnMut()>(reps: usize, mut f: F) -> f64 {
    let t = cpu_ns();
    for _ in 0..reps {
        f();
    }
    (cpu_ns() - t) / reps as f64
}

/// A slice of `v` starting at a 64-byte boundary, `n` long.
fn aligned(v: &mut Vec<f32>, n: usize) -> &mut [f32] {
    v.resize(n + 16, 0.0);
    let off = v.as_ptr().align_offset(64);
    &mut v[off..off + n]
}

#[test]
#[ignore]
fn kernel_timings() {
    let align = std::env::var("ALIGN").is_ok();
    let be = Backend::detect();
    let (m, hu, pw, kp, up) = (TILE, 128, 45, 48, 16);
    let p: Vec<f32> = (0..m * kp).map(|i| (i % 7) as f32 * 0.1).collect();
    let w1t: Vec<f32> = (0..pw * hu).map(|i| (i % 5) as f32 * 0.01).collect();
    let b1 = vec![0.1f32; hu];
    let mut h = vec![0.0f32; m * hu];
    let w2t: Vec<f32> = (0..hu * up).map(|i| (i % 3) as f32 * 0.01).collect();
    let b2 = vec![0.0f32; up];
    let mut d = vec![0.0f32; m * up];
    let geo = Geo { rows: 100, cols: 100, c: 15 };
    let state: Vec<f32> = (0..10000 * 15).map(|i| (i % 11) as f32).collect();
    let cells: Vec<u32> = (5000..5000 + m as u32).collect();
    let tp = taps::<f32>(ncasense_agent::Neighbourhood::Chebyshev);
    let mut pp = vec![0.0f32; m * kp];
    let (mut pa, mut w1a, mut ha, mut w2a, mut da) = (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let (p, w1t, h, w2t, d): Operands<'_> = if align {
        let x = aligned(&mut pa, p.len());
        x.copy_from_slice(&p);
        let y = aligned(&mut w1a, w1t.len());
        y.copy_from_slice(&w1t);
        let z = aligned(&mut w2a, w2t.len());
        z.copy_from_slice(&w2t);
        (x, y, aligned(&mut ha, h.len()), z, aligned(&mut da, d.len()))
    } else {
        (&p, &w1t, &mut h, &w2t, &mut d)
    };
    println!(
        "alignment mod 64: p {} w1t {} h {}",
        p.as_ptr() as usize % 64,
        w1t.as_ptr() as usize % 64,
        h.as_ptr() as usize % 64
    );
    for round in 0..3 {
        let peak = (5_000_000 * 24 * 16) as f64
            / time(1, || {
                std::hint::black_box(super::speed::fma_rate_one_thread(5_000_000));
            });
        let l1 = time(20000, || {
            let (a, b) = (Mat::new(p, m, pw, kp), Mat::dense(w1t, pw, hu));
            f32::gemm(be, a, b, MatMut::dense(h, m, hu), Epilogue::BiasRelu(&b1))
        });
        let l2 = time(20000, || {
            let (a, b) = (Mat::dense(h, m, hu), Mat::dense(w2t, hu, up));
            f32::gemm(be, a, b, MatMut::dense(d, m, up), Epilogue::Bias(&b2))
        });
        let pe = time(20000, || f32::perceive(be, &geo, &tp, &state, &cells, &mut pp, kp));
        println!(
            "round {round}: FMA peak {:.1} G/s; layer1 {:.1} G MAC/s ({:.0} ns/cell); layer2 {:.1} G MAC/s ({:.0} ns/cell); perceive {:.0} ns/cell",
            peak,
            (m * hu * pw) as f64 / l1,
            l1 / m as f64,
            (m * up * hu) as f64 / l2,
            l2 / m as f64,
            pe / m as f64
        );
    }
}

#[test]
#[ignore]
fn training_kernel_timings() {
    use super::packed::AlignedBuf;
    let be = Backend::detect();
    let (m, hu, kp, up, uw) = (128, 128, 48, 16, 12);
    let fill = |n: usize, s: f32| {
        let mut b = AlignedBuf::<f32>::zeros(n);
        for (i, v) in b.iter_mut().enumerate() {
            *v = ((i * 7) % 13) as f32 * s - 0.3;
        }
        b
    };
    let p = fill(m * kp, 0.05);
    let h = fill(m * hu, 0.05);
    let w1 = fill(hu * kp, 0.01);
    let w2 = fill(uw * hu, 0.01);
    let d = fill(m * up, 0.01);
    let mut dz = fill(m * hu, 0.0);
    let mut dp = fill(m * kp, 0.0);
    let mut gw1 = fill(hu * kp, 0.0);
    let mut gw2 = fill(uw * hu, 0.0);
    let reps = 5000;
    for round in 0..2 {
        let peak = (5_000_000 * 24 * 16) as f64
            / time(1, || {
                std::hint::black_box(super::speed::fma_rate_one_thread(5_000_000));
            });
        let (dd, hh) = (Mat::new(&d, m, uw, up), Mat::dense(&h, m, hu));
        let a = time(reps, || {
            f32::gemm(be, dd, Mat::dense(&w2, uw, hu), MatMut::dense(&mut dz, m, hu), Epilogue::ReluMask(hh))
        });
        let b = time(reps, || {
            f32::gemm(
                be,
                Mat::dense(&dz, m, hu),
                Mat::dense(&w1, hu, kp),
                MatMut::dense(&mut dp, m, kp),
                Epilogue::Plain,
            )
        });
        let c = time(reps, || f32::gemm_tn_acc(be, dd, hh, MatMut::dense(&mut gw2, uw, hu)));
        let e = time(reps, || {
            f32::gemm_tn_acc(be, Mat::dense(&dz, m, hu), Mat::dense(&p, m, kp), MatMut::dense(&mut gw1, hu, kp))
        });
        let g = |ns: f64, macs: usize| (m * macs) as f64 / ns;
        println!(
            "round {round}: peak {peak:.0} G/s; dZ {:.0} G/s ({a:.0} ns); dP {:.0} G/s ({b:.0} ns); dW2 {:.0} G/s ({c:.0} ns); dW1 {:.0} G/s ({e:.0} ns)",
            g(a, hu * uw),
            g(b, kp * hu),
            g(c, uw * hu),
            g(e, hu * kp)
        );
    }
}
