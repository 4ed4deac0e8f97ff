//! Hand-written forward and backward passes of the centralized CNN, generic over the float
//! type (`f32` for use, `f64` for the finite-difference gradient check).
//!
//! Convolutions are done as im2col + small matrix products: for each sample the 3x3 patches
//! of the input (zeros off the map) are laid out as `[in_channels * 9][cells]`, and the
//! output is `W [out][in*9] x col + b`. PyTorch's `Conv2d` is a cross-correlation, so tap
//! `(ky, kx)` of output cell `(r, c)` reads input cell `(r + ky - 1, c + kx - 1)`.

use num_traits::Float;

use super::{CnnConfig, TENSOR_COUNT};

/// The activations of one batch, kept for the backward pass.
#[derive(Clone, Debug)]
pub struct Workspace<T> {
    batch: usize,
    /// im2col of the input, `[batch][9][cells]`.
    col0: Vec<T>,
    /// First convolution after ReLU, `[batch][k][cells]`.
    a1: Vec<T>,
    /// im2col of `a1`, `[batch][k*9][cells]`.
    col1: Vec<T>,
    /// Second convolution after ReLU, `[batch][k*cells]` (already flat in channel, row, column order).
    a2: Vec<T>,
    /// First hidden layer after ReLU, `[batch][h]`.
    h1: Vec<T>,
    /// Second hidden layer after ReLU, `[batch][h]`.
    h2: Vec<T>,
    /// Outputs, `[batch][2]`.
    y: Vec<T>,
}

impl<T: Float> Workspace<T> {
    /// Buffers for a batch of `batch` samples.
    pub fn new(config: &CnnConfig, batch: usize) -> Self {
        let p = config.cells();
        let k = config.conv_channels;
        let h = config.hidden_units;
        let z = T::zero();
        Workspace {
            batch,
            col0: vec![z; batch * 9 * p],
            a1: vec![z; batch * k * p],
            col1: vec![z; batch * k * 9 * p],
            a2: vec![z; batch * k * p],
            h1: vec![z; batch * h],
            h2: vec![z; batch * h],
            y: vec![z; batch * 2],
        }
    }

    /// Samples the buffers hold.
    pub fn batch(&self) -> usize {
        self.batch
    }

    /// The outputs of the last [`forward`], `[batch][2]`.
    pub fn outputs(&self) -> &[T] {
        &self.y
    }
}

/// Dot product with eight independent accumulators (so it vectorises without fast-math).
#[inline]
pub(crate) fn dot<T: Float>(a: &[T], b: &[T]) -> T {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut acc = [T::zero(); 8];
    let mut ca = a.chunks_exact(8);
    let mut cb = b.chunks_exact(8);
    for (x, y) in (&mut ca).zip(&mut cb) {
        for i in 0..8 {
            acc[i] = acc[i] + x[i] * y[i];
        }
    }
    let mut tail = T::zero();
    for (x, y) in ca.remainder().iter().zip(cb.remainder()) {
        tail = tail + *x * *y;
    }
    ((acc[0] + acc[1]) + (acc[2] + acc[3])) + ((acc[4] + acc[5]) + (acc[6] + acc[7])) + tail
}

/// `y += alpha * x`.
#[inline]
pub(crate) fn axpy<T: Float>(alpha: T, x: &[T], y: &mut [T]) {
    for (yi, xi) in y.iter_mut().zip(x) {
        *yi = *yi + alpha * *xi;
    }
}

/// im2col of `input [channels][rows*cols]` into `col [channels*9][rows*cols]`.
fn im2col<T: Float>(rows: usize, cols: usize, channels: usize, input: &[T], col: &mut [T]) {
    let p = rows * cols;
    for i in 0..channels {
        let plane = &input[i * p..(i + 1) * p];
        for k in 0..9 {
            let (dy, dx) = (k / 3, k % 3);
            let dst = &mut col[(i * 9 + k) * p..(i * 9 + k + 1) * p];
            for r in 0..rows {
                for c in 0..cols {
                    let (sr, sc) = (r + dy, c + dx);
                    dst[r * cols + c] = if sr >= 1 && sc >= 1 && sr <= rows && sc <= cols {
                        plane[(sr - 1) * cols + (sc - 1)]
                    } else {
                        T::zero()
                    };
                }
            }
        }
    }
}

/// Adjoint of [`im2col`]: accumulate `dcol` back into `dinput`.
fn col2im<T: Float>(rows: usize, cols: usize, channels: usize, dcol: &[T], dinput: &mut [T]) {
    let p = rows * cols;
    for i in 0..channels {
        let plane = &mut dinput[i * p..(i + 1) * p];
        for k in 0..9 {
            let (dy, dx) = (k / 3, k % 3);
            let src = &dcol[(i * 9 + k) * p..(i * 9 + k + 1) * p];
            for r in 0..rows {
                for c in 0..cols {
                    let (sr, sc) = (r + dy, c + dx);
                    if sr >= 1 && sc >= 1 && sr <= rows && sc <= cols {
                        plane[(sr - 1) * cols + (sc - 1)] = plane[(sr - 1) * cols + (sc - 1)] + src[r * cols + c];
                    }
                }
            }
        }
    }
}

/// `out[o][p] = relu(b[o] + sum_q w[o][q] col[q][p])`.
fn conv_relu<T: Float>(w: &[T], b: &[T], col: &[T], q: usize, p: usize, out: &mut [T]) {
    for (o, row) in out.chunks_exact_mut(p).enumerate() {
        row.fill(b[o]);
        for (qi, wq) in w[o * q..(o + 1) * q].iter().enumerate() {
            axpy(*wq, &col[qi * p..(qi + 1) * p], row);
        }
        for v in row.iter_mut() {
            *v = v.max(T::zero());
        }
    }
}

/// `out[o] = act(b[o] + w[o] . x)` for a `[outs][ins]` weight.
fn linear<T: Float>(w: &[T], b: &[T], x: &[T], relu: bool, out: &mut [T]) {
    let ins = x.len();
    for (o, y) in out.iter_mut().enumerate() {
        let v = b[o] + dot(&w[o * ins..(o + 1) * ins], x);
        *y = if relu { v.max(T::zero()) } else { v };
    }
}

/// Forward pass of a batch: `inputs` is `[batch][rows*cols]`; the activations are kept in
/// `ws` and the outputs can be read with [`Workspace::outputs`].
///
/// # Panics
/// If `inputs` or `ws` does not match `config` and `ws.batch()`.
pub fn forward<T: Float>(config: &CnnConfig, params: &[Vec<T>; TENSOR_COUNT], inputs: &[T], ws: &mut Workspace<T>) {
    let (rows, cols) = (config.rows, config.cols);
    let p = config.cells();
    let k = config.conv_channels;
    let h = config.hidden_units;
    assert_eq!(inputs.len(), ws.batch * p, "CNN input length");
    for b in 0..ws.batch {
        let x = &inputs[b * p..(b + 1) * p];
        let col0 = &mut ws.col0[b * 9 * p..(b + 1) * 9 * p];
        im2col(rows, cols, 1, x, col0);
        let a1 = &mut ws.a1[b * k * p..(b + 1) * k * p];
        conv_relu(&params[0], &params[1], col0, 9, p, a1);
        let col1 = &mut ws.col1[b * k * 9 * p..(b + 1) * k * 9 * p];
        im2col(rows, cols, k, a1, col1);
        let a2 = &mut ws.a2[b * k * p..(b + 1) * k * p];
        conv_relu(&params[2], &params[3], col1, 9 * k, p, a2);
        let h1 = &mut ws.h1[b * h..(b + 1) * h];
        linear(&params[4], &params[5], a2, true, h1);
        let h2 = &mut ws.h2[b * h..(b + 1) * h];
        linear(&params[6], &params[7], h1, true, h2);
        linear(&params[8], &params[9], h2, false, &mut ws.y[b * 2..(b + 1) * 2]);
    }
}

/// Mean squared error of the outputs in `ws` against `targets` (`[batch][2]`), as PyTorch's
/// `MSELoss` (mean over all `batch * 2` numbers); writes `dL/dy` into `dy`.
pub fn mse_loss<T: Float>(ws: &Workspace<T>, targets: &[T], dy: &mut [T]) -> T {
    let n = T::from(ws.y.len()).unwrap_or_else(T::one);
    let mut sum = T::zero();
    for ((d, y), t) in dy.iter_mut().zip(&ws.y).zip(targets) {
        let e = *y - *t;
        sum = sum + e * e;
        *d = (e + e) / n;
    }
    sum / n
}

/// Scratch buffers of the backward pass, sized once.
#[derive(Clone, Debug)]
pub struct BackwardScratch<T> {
    dh2: Vec<T>,
    dh1: Vec<T>,
    da2: Vec<T>,
    dcol1: Vec<T>,
    da1: Vec<T>,
}

impl<T: Float> BackwardScratch<T> {
    /// Buffers for one sample of `config`'s network.
    pub fn new(config: &CnnConfig) -> Self {
        let p = config.cells();
        let k = config.conv_channels;
        let h = config.hidden_units;
        let z = T::zero();
        BackwardScratch {
            dh2: vec![z; h],
            dh1: vec![z; h],
            da2: vec![z; k * p],
            dcol1: vec![z; k * 9 * p],
            da1: vec![z; k * p],
        }
    }
}

/// Backward pass: accumulates (adds) the gradient of the loss into `grads`, given `dy`
/// (`[batch][2]`, from [`mse_loss`]) and the activations of the matching [`forward`].
pub fn backward<T: Float>(
    config: &CnnConfig,
    params: &[Vec<T>; TENSOR_COUNT],
    ws: &Workspace<T>,
    dy: &[T],
    scratch: &mut BackwardScratch<T>,
    grads: &mut [Vec<T>; TENSOR_COUNT],
) {
    let (rows, cols) = (config.rows, config.cols);
    let p = config.cells();
    let k = config.conv_channels;
    let h = config.hidden_units;
    let f = k * p;
    let zero = T::zero();
    for b in 0..ws.batch {
        let dyb = &dy[b * 2..(b + 1) * 2];
        let h2 = &ws.h2[b * h..(b + 1) * h];
        let h1 = &ws.h1[b * h..(b + 1) * h];
        let a2 = &ws.a2[b * f..(b + 1) * f];
        let a1 = &ws.a1[b * f..(b + 1) * f];
        let col1 = &ws.col1[b * k * 9 * p..(b + 1) * k * 9 * p];
        let col0 = &ws.col0[b * 9 * p..(b + 1) * 9 * p];

        // update.4: y = W4 h2 + b4.
        let s = scratch.dh2.as_mut_slice();
        s.fill(zero);
        for (o, &d) in dyb.iter().enumerate() {
            axpy(d, h2, &mut grads[8][o * h..(o + 1) * h]);
            grads[9][o] = grads[9][o] + d;
            axpy(d, &params[8][o * h..(o + 1) * h], s);
        }
        for (d, a) in s.iter_mut().zip(h2) {
            if *a <= zero {
                *d = zero;
            }
        }
        // update.2: h2 = relu(W2 h1 + b2).
        let dh2 = &scratch.dh2;
        let dh1 = scratch.dh1.as_mut_slice();
        dh1.fill(zero);
        for (o, &d) in dh2.iter().enumerate() {
            if d == zero {
                continue;
            }
            axpy(d, h1, &mut grads[6][o * h..(o + 1) * h]);
            grads[7][o] = grads[7][o] + d;
            axpy(d, &params[6][o * h..(o + 1) * h], dh1);
        }
        for (d, a) in dh1.iter_mut().zip(h1) {
            if *a <= zero {
                *d = zero;
            }
        }
        // update.0: h1 = relu(W0 a2 + b0).
        let dh1 = &scratch.dh1;
        let da2 = scratch.da2.as_mut_slice();
        da2.fill(zero);
        for (o, &d) in dh1.iter().enumerate() {
            if d == zero {
                continue;
            }
            axpy(d, a2, &mut grads[4][o * f..(o + 1) * f]);
            grads[5][o] = grads[5][o] + d;
            axpy(d, &params[4][o * f..(o + 1) * f], da2);
        }
        for (d, a) in da2.iter_mut().zip(a2) {
            if *a <= zero {
                *d = zero;
            }
        }
        // conv.2: a2 = relu(W col1 + b), W [k][k*9].
        let da2 = &scratch.da2;
        let q = 9 * k;
        let dcol1 = scratch.dcol1.as_mut_slice();
        dcol1.fill(zero);
        for o in 0..k {
            let g = &da2[o * p..(o + 1) * p];
            let mut gb = zero;
            for v in g {
                gb = gb + *v;
            }
            grads[3][o] = grads[3][o] + gb;
            for qi in 0..q {
                let cq = &col1[qi * p..(qi + 1) * p];
                grads[2][o * q + qi] = grads[2][o * q + qi] + dot(g, cq);
                axpy(params[2][o * q + qi], g, &mut dcol1[qi * p..(qi + 1) * p]);
            }
        }
        let da1 = scratch.da1.as_mut_slice();
        da1.fill(zero);
        col2im(rows, cols, k, &scratch.dcol1, da1);
        for (d, a) in da1.iter_mut().zip(a1) {
            if *a <= zero {
                *d = zero;
            }
        }
        // conv.0: a1 = relu(W col0 + b), W [k][9]; the input needs no gradient.
        for o in 0..k {
            let g = &scratch.da1[o * p..(o + 1) * p];
            let mut gb = zero;
            for v in g {
                gb = gb + *v;
            }
            grads[1][o] = grads[1][o] + gb;
            for qi in 0..9 {
                grads[0][o * 9 + qi] = grads[0][o * 9 + qi] + dot(g, &col0[qi * p..(qi + 1) * p]);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    fn random_params(c: &CnnConfig, rng: &mut impl Rng) -> [Vec<f64>; TENSOR_COUNT] {
        let shapes = c.tensor_shapes();
        std::array::from_fn(|i| {
            let n: usize = shapes[i].iter().product();
            let bound = 1.5 / (c.fan_in(i) as f64).sqrt();
            (0..n).map(|_| rng.gen_range(-bound..bound)).collect()
        })
    }

    fn loss(c: &CnnConfig, params: &[Vec<f64>; TENSOR_COUNT], x: &[f64], t: &[f64]) -> f64 {
        let mut ws = Workspace::new(c, t.len() / 2);
        forward(c, params, x, &mut ws);
        let mut dy = vec![0.0; t.len()];
        mse_loss(&ws, t, &mut dy)
    }

    /// Central differences against the analytic gradient for every tensor (a sample of
    /// entries of the big ones), in f64, on a non-square board so row/column mix-ups show.
    #[test]
    fn gradient_matches_finite_differences() {
        let c = CnnConfig { rows: 3, cols: 4, conv_channels: 4, hidden_units: 8 };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let params = random_params(&c, &mut rng);
        let batch = 3;
        let x: Vec<f64> = (0..batch * c.cells()).map(|_| rng.gen_range(0.0..2.0)).collect();
        let t: Vec<f64> = (0..batch * 2).map(|_| rng.gen_range(-1.0..1.0)).collect();
        let mut ws = Workspace::new(&c, batch);
        forward(&c, &params, &x, &mut ws);
        let mut dy = vec![0.0; batch * 2];
        mse_loss(&ws, &t, &mut dy);
        let mut grads: [Vec<f64>; TENSOR_COUNT] = std::array::from_fn(|i| vec![0.0; params[i].len()]);
        let mut scratch = BackwardScratch::new(&c);
        backward(&c, &params, &ws, &dy, &mut scratch, &mut grads);
        let eps = 1e-6;
        let mut checked = 0;
        for ti in 0..TENSOR_COUNT {
            let n = params[ti].len();
            let step = (n / 25).max(1);
            for e in (0..n).step_by(step) {
                let mut p = params.clone();
                p[ti][e] += eps;
                let up = loss(&c, &p, &x, &t);
                p[ti][e] -= 2.0 * eps;
                let down = loss(&c, &p, &x, &t);
                let fd = (up - down) / (2.0 * eps);
                let an = grads[ti][e];
                let tol = 1e-6 + 1e-5 * fd.abs().max(an.abs());
                assert!(
                    (fd - an).abs() <= tol,
                    "{}[{e}]: analytic {an:e} vs finite difference {fd:e}",
                    super::super::TENSOR_NAMES[ti]
                );
                checked += 1;
            }
        }
        assert!(checked > 150);
    }

    /// A hand-computed case: 1x1 board, one channel, one hidden unit, all weights chosen.
    #[test]
    fn hand_computed_forward() {
        let c = CnnConfig { rows: 1, cols: 1, conv_channels: 1, hidden_units: 1 };
        let mut params: [Vec<f64>; TENSOR_COUNT] =
            std::array::from_fn(|i| vec![0.0; c.tensor_shapes()[i].iter().product()]);
        params[0][4] = 2.0; // centre tap
        params[1][0] = 1.0;
        params[2][4] = 0.5;
        params[3][0] = -1.0;
        params[4][0] = 3.0;
        params[6][0] = 1.0;
        params[7][0] = 0.25;
        params[8] = vec![1.0, -2.0];
        params[9] = vec![0.0, 1.0];
        let mut ws = Workspace::new(&c, 1);
        forward(&c, &params, &[3.0], &mut ws);
        // a1 = relu(2*3 + 1) = 7; a2 = relu(0.5*7 - 1) = 2.5; h1 = 7.5; h2 = 7.75.
        assert_eq!(ws.outputs(), &[7.75, -15.5 + 1.0]);
    }

    #[test]
    fn padding_reads_zeros_and_taps_are_cross_correlation() {
        // 2x2 board; conv.0 picks only the tap (ky=0, kx=2), i.e. the up-right neighbour.
        let rows = 2;
        let cols = 2;
        let x = [1.0f64, 2.0, 3.0, 4.0];
        let mut col = vec![0.0; 9 * 4];
        im2col(rows, cols, 1, &x, &mut col);
        let tap = &col[2 * 4..3 * 4];
        // cell (1,0) reads (0,1) = 2; every other cell is off the board on that side.
        assert_eq!(tap, &[0.0, 0.0, 2.0, 0.0]);
        let centre = &col[4 * 4..5 * 4];
        assert_eq!(centre, &x);
    }
}
