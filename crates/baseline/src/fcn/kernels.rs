//! Hand-written forward and backward passes of the FCN over whole boards (training), generic
//! over the float type (`f32` to train, `f64` for the finite-difference gradient check).
//!
//! Activations are laid out `[row][channel][col]`, so one board row of every channel is one
//! contiguous slice: a 3x3 convolution of output row `r` reads input rows `r-1, r, r+1`
//! ([`conv_row`]) and the row-streaming forward of [`super::stream`] uses the same kernel on
//! three buffered rows. PyTorch's `Conv2d` is a cross-correlation: tap `(ky, kx)` of output
//! cell `(r, c)` reads input cell `(r + ky - 1, c + kx - 1)`, zeros beyond the edge.

use num_traits::Float;

use super::{cell_centre, FcnConfig, HEAD_OUTPUTS};

use crate::net::{axpy, dot};

/// One output row of a 3x3 convolution: `out[o][c] += Σ_i Σ_ky Σ_kx w[o][i][ky][kx] *
/// in_ky[i][c + kx - 1]`, where `inputs[ky]` is input row `r + ky - 1` (`[cin][cols]`, `None`
/// beyond the board: zeros). `out` is `[cout][cols]` and already holds the bias.
pub(crate) fn conv_row<T: Float>(cin: usize, cols: usize, w: &[T], inputs: [Option<&[T]>; 3], out: &mut [T]) {
    let cout = out.len() / cols;
    let last = cols - 1;
    for o in 0..cout {
        let orow = &mut out[o * cols..(o + 1) * cols];
        for (ky, input) in inputs.iter().enumerate() {
            let Some(input) = input else { continue };
            for i in 0..cin {
                let irow = &input[i * cols..(i + 1) * cols];
                let k = &w[((o * cin + i) * 3 + ky) * 3..][..3];
                axpy(k[0], &irow[..last], &mut orow[1..]);
                axpy(k[1], irow, orow);
                axpy(k[2], &irow[1..], &mut orow[..last]);
            }
        }
    }
}

/// `out[o][c] = b[o] + Σ_i w[o][i] in[i][c]` (the 1x1 head over one row).
pub(crate) fn head_row<T: Float>(w: &[T], b: &[T], cols: usize, input: &[T], out: &mut [T]) {
    let cin = input.len() / cols;
    for (o, orow) in out.chunks_exact_mut(cols).enumerate() {
        orow.fill(b[o]);
        for i in 0..cin {
            axpy(w[o * cin + i], &input[i * cols..(i + 1) * cols], orow);
        }
    }
}

/// `bias` into each channel's row, the convolution, then ReLU: output row `r` of a layer.
pub(crate) fn layer_row<T: Float>(cin: usize, cols: usize, w: &[T], b: &[T], inputs: [Option<&[T]>; 3], out: &mut [T]) {
    for (o, orow) in out.chunks_exact_mut(cols).enumerate() {
        orow.fill(b[o]);
    }
    conv_row(cin, cols, w, inputs, out);
    for v in out.iter_mut() {
        *v = v.max(T::zero());
    }
}

/// The rows `r - 1, r, r + 1` of a `[rows][width]` buffer (`None` beyond the board).
fn rows_around<T>(buf: &[T], rows: usize, width: usize, r: usize) -> [Option<&[T]>; 3] {
    std::array::from_fn(|k| {
        let rr = (r + k).checked_sub(1)?;
        (rr < rows).then(|| &buf[rr * width..(rr + 1) * width])
    })
}

/// The activations of one batch of `rows x cols` boards, kept for the backward pass.
#[derive(Clone, Debug)]
pub struct Workspace<T> {
    batch: usize,
    rows: usize,
    cols: usize,
    /// Scaled inputs, `[batch][rows][cols]`.
    x: Vec<T>,
    /// Every 3x3 layer's output after ReLU, `[layer][batch][rows][channels][cols]`.
    acts: Vec<Vec<T>>,
    /// The head, `[batch][rows][3][cols]`.
    head: Vec<T>,
    /// Pooling weights, `[batch][rows*cols]` (0 for cells that do not count).
    weights: Vec<T>,
    /// Estimates, `[batch][2]`.
    est: Vec<T>,
}

impl<T: Float> Workspace<T> {
    /// Buffers for `batch` boards of `rows x cols`.
    pub fn new(config: &FcnConfig, batch: usize, rows: usize, cols: usize) -> Self {
        let p = rows * cols;
        let z = T::zero();
        Workspace {
            batch,
            rows,
            cols,
            x: vec![z; batch * p],
            acts: (0..config.conv_layers).map(|_| vec![z; batch * p * config.channels]).collect(),
            head: vec![z; batch * p * HEAD_OUTPUTS],
            weights: vec![z; batch * p],
            est: vec![z; batch * 2],
        }
    }

    /// The estimates of the last [`forward`], `[batch][2]`.
    pub fn estimates(&self) -> &[T] {
        &self.est
    }
}

/// Forward pass of a batch of raw reading maps (`[batch][rows*cols]`, row-major, as the
/// workspace was made for); the estimates are then in [`Workspace::estimates`].
///
/// # Panics
/// If `readings` or `params` do not match the workspace and `config`.
pub fn forward<T: Float>(config: &FcnConfig, params: &[Vec<T>], readings: &[T], ws: &mut Workspace<T>) {
    let (rows, cols, k) = (ws.rows, ws.cols, config.channels);
    let p = rows * cols;
    assert_eq!(readings.len(), ws.batch * p, "FCN input length");
    let inv_scale = T::one() / T::from(config.input_scale).unwrap_or_else(T::one);
    for (x, r) in ws.x.iter_mut().zip(readings) {
        *x = *r * inv_scale;
    }
    let head_at = 2 * config.conv_layers;
    for b in 0..ws.batch {
        for l in 0..config.conv_layers {
            let cin = config.layer_inputs(l);
            let (before, rest) = ws.acts.split_at_mut(l);
            let input = if l == 0 { &ws.x[b * p..(b + 1) * p] } else { &before[l - 1][b * p * k..(b + 1) * p * k] };
            let out = &mut rest[0][b * p * k..(b + 1) * p * k];
            for r in 0..rows {
                let inputs = rows_around(input, rows, cin * cols, r);
                layer_row(
                    cin,
                    cols,
                    &params[2 * l],
                    &params[2 * l + 1],
                    inputs,
                    &mut out[r * k * cols..(r + 1) * k * cols],
                );
            }
        }
        let last = &ws.acts[config.conv_layers - 1][b * p * k..(b + 1) * p * k];
        let head = &mut ws.head[b * p * HEAD_OUTPUTS..(b + 1) * p * HEAD_OUTPUTS];
        for r in 0..rows {
            head_row(
                &params[head_at],
                &params[head_at + 1],
                cols,
                &last[r * k * cols..(r + 1) * k * cols],
                &mut head[r * HEAD_OUTPUTS * cols..(r + 1) * HEAD_OUTPUTS * cols],
            );
        }
        let reading = &readings[b * p..(b + 1) * p];
        let weights = &mut ws.weights[b * p..(b + 1) * p];
        let est = pool(config, rows, cols, reading, head, weights);
        ws.est[b * 2..b * 2 + 2].copy_from_slice(&est);
    }
}

/// Whether cell `i` counts in the pooling: in contact (reading above 0), or every cell when
/// none is.
fn counts<T: Float>(reading: &[T], any_contact: bool, i: usize) -> bool {
    !any_contact || reading[i] > T::zero()
}

/// The softmax weights over the counting cells (into `weights`) and the estimate.
fn pool<T: Float>(
    config: &FcnConfig,
    rows: usize,
    cols: usize,
    reading: &[T],
    head: &[T],
    weights: &mut [T],
) -> [T; 2] {
    let any = reading.iter().any(|v| *v > T::zero());
    let logit = |i: usize| head[(i / cols) * HEAD_OUTPUTS * cols + i % cols];
    let max = (0..rows * cols).filter(|&i| counts(reading, any, i)).map(logit).fold(T::neg_infinity(), T::max);
    let mut total = T::zero();
    for (i, w) in weights.iter_mut().enumerate() {
        *w = if counts(reading, any, i) { (logit(i) - max).exp() } else { T::zero() };
        total = total + *w;
    }
    let mut est = [T::zero(); 2];
    for (i, w) in weights.iter_mut().enumerate() {
        *w = *w / total;
        let q = target_of(config, rows, cols, head, i);
        est[0] = est[0] + *w * q[0];
        est[1] = est[1] + *w * q[1];
    }
    est
}

/// Cell `i`'s own estimate: its centre plus its offset in pitches.
fn target_of<T: Float>(config: &FcnConfig, rows: usize, cols: usize, head: &[T], i: usize) -> [T; 2] {
    let (r, c) = (i / cols, i % cols);
    let centre = cell_centre(rows, cols, config.pitch, r, c);
    let pitch = T::from(config.pitch).unwrap_or_else(T::one);
    let at = r * HEAD_OUTPUTS * cols + c;
    [
        T::from(centre[0]).unwrap_or_else(T::zero) + pitch * head[at + cols],
        T::from(centre[1]).unwrap_or_else(T::zero) + pitch * head[at + 2 * cols],
    ]
}

/// Mean squared error in pitches (mean over the `batch * 2` numbers, as PyTorch's `MSELoss`
/// of the estimates divided by the pitch) against `targets` (`[batch][2]`, the estimates'
/// unit); writes `dL/d estimate` into `d_est`.
pub fn mse_loss<T: Float>(config: &FcnConfig, ws: &Workspace<T>, targets: &[T], d_est: &mut [T]) -> T {
    let pitch = T::from(config.pitch).unwrap_or_else(T::one);
    let n = T::from(ws.est.len()).unwrap_or_else(T::one);
    let mut sum = T::zero();
    for ((d, y), t) in d_est.iter_mut().zip(&ws.est).zip(targets) {
        let e = (*y - *t) / pitch;
        sum = sum + e * e;
        *d = (e + e) / (n * pitch);
    }
    sum / n
}

/// Scratch buffers of the backward pass for one board.
#[derive(Clone, Debug)]
pub struct BackwardScratch<T> {
    d_head: Vec<T>,
    d_act: Vec<T>,
    d_below: Vec<T>,
}

impl<T: Float> BackwardScratch<T> {
    /// Buffers for one `rows x cols` board of `config`'s network.
    pub fn new(config: &FcnConfig, rows: usize, cols: usize) -> Self {
        let p = rows * cols;
        let z = T::zero();
        BackwardScratch {
            d_head: vec![z; p * HEAD_OUTPUTS],
            d_act: vec![z; p * config.channels],
            d_below: vec![z; p * config.channels],
        }
    }
}

/// Backward pass: adds the gradient of the loss to `grads`, given `d_est` (`[batch][2]`,
/// from [`mse_loss`]) and the activations of the matching [`forward`].
pub fn backward<T: Float>(
    config: &FcnConfig,
    params: &[Vec<T>],
    ws: &Workspace<T>,
    d_est: &[T],
    scratch: &mut BackwardScratch<T>,
    grads: &mut [Vec<T>],
) {
    let (rows, cols, k) = (ws.rows, ws.cols, config.channels);
    let p = rows * cols;
    let pitch = T::from(config.pitch).unwrap_or_else(T::one);
    let head_at = 2 * config.conv_layers;
    let zero = T::zero();
    for b in 0..ws.batch {
        let head = &ws.head[b * p * HEAD_OUTPUTS..(b + 1) * p * HEAD_OUTPUTS];
        let weights = &ws.weights[b * p..(b + 1) * p];
        let (est, g) = (&ws.est[b * 2..b * 2 + 2], &d_est[b * 2..b * 2 + 2]);
        // Pooling: est = Σ w_i q_i, w = softmax(l) over the counting cells.
        let dh = scratch.d_head.as_mut_slice();
        dh.fill(zero);
        for (i, &w) in weights.iter().enumerate() {
            if w == zero {
                continue;
            }
            let q = target_of(config, rows, cols, head, i);
            let at = (i / cols) * HEAD_OUTPUTS * cols + i % cols;
            dh[at] = w * (g[0] * (q[0] - est[0]) + g[1] * (q[1] - est[1]));
            dh[at + cols] = w * pitch * g[0];
            dh[at + 2 * cols] = w * pitch * g[1];
        }
        // Head: h = Wh a + bh per cell.
        let last = &ws.acts[config.conv_layers - 1][b * p * k..(b + 1) * p * k];
        let da = scratch.d_act.as_mut_slice();
        da.fill(zero);
        for r in 0..rows {
            let a = &last[r * k * cols..(r + 1) * k * cols];
            let d_row = &mut da[r * k * cols..(r + 1) * k * cols];
            for o in 0..HEAD_OUTPUTS {
                let dho = &dh[(r * HEAD_OUTPUTS + o) * cols..(r * HEAD_OUTPUTS + o + 1) * cols];
                grads[head_at + 1][o] = grads[head_at + 1][o] + dho.iter().fold(zero, |s, v| s + *v);
                for c in 0..k {
                    let ac = &a[c * cols..(c + 1) * cols];
                    grads[head_at][o * k + c] = grads[head_at][o * k + c] + dot(dho, ac);
                    axpy(params[head_at][o * k + c], dho, &mut d_row[c * cols..(c + 1) * cols]);
                }
            }
        }
        for l in (0..config.conv_layers).rev() {
            let cin = config.layer_inputs(l);
            let out = &ws.acts[l][b * p * k..(b + 1) * p * k];
            let input = if l == 0 { &ws.x[b * p..(b + 1) * p] } else { &ws.acts[l - 1][b * p * k..(b + 1) * p * k] };
            let dz = scratch.d_act.as_mut_slice();
            for (d, a) in dz.iter_mut().zip(out) {
                if *a <= zero {
                    *d = zero;
                }
            }
            let din = scratch.d_below.as_mut_slice();
            din.fill(zero);
            let (w, width) = (&params[2 * l], cin * cols);
            let last = cols - 1;
            for r in 0..rows {
                let dz_row = &dz[r * k * cols..(r + 1) * k * cols];
                for o in 0..k {
                    let dzo = &dz_row[o * cols..(o + 1) * cols];
                    grads[2 * l + 1][o] = grads[2 * l + 1][o] + dzo.iter().fold(zero, |s, v| s + *v);
                    for ky in 0..3 {
                        let Some(rr) = (r + ky).checked_sub(1).filter(|rr| *rr < rows) else { continue };
                        for i in 0..cin {
                            let at = ((o * cin + i) * 3 + ky) * 3;
                            let irow = &input[rr * width + i * cols..rr * width + (i + 1) * cols];
                            let gw = &mut grads[2 * l][at..at + 3];
                            gw[0] = gw[0] + dot(&dzo[1..], &irow[..last]);
                            gw[1] = gw[1] + dot(dzo, irow);
                            gw[2] = gw[2] + dot(&dzo[..last], &irow[1..]);
                            if l > 0 {
                                let drow = &mut din[rr * width + i * cols..rr * width + (i + 1) * cols];
                                axpy(w[at], &dzo[1..], &mut drow[..last]);
                                axpy(w[at + 1], dzo, drow);
                                axpy(w[at + 2], &dzo[..last], &mut drow[1..]);
                            }
                        }
                    }
                }
            }
            std::mem::swap(&mut scratch.d_act, &mut scratch.d_below);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    fn random_params(c: &FcnConfig, rng: &mut impl Rng) -> Vec<Vec<f64>> {
        c.tensor_shapes()
            .iter()
            .enumerate()
            .map(|(i, s)| {
                let bound = 1.5 / (c.fan_in(i) as f64).sqrt();
                (0..s.iter().product::<usize>()).map(|_| rng.gen_range(-bound..bound)).collect()
            })
            .collect()
    }

    fn loss(c: &FcnConfig, params: &[Vec<f64>], x: &[f64], t: &[f64], rows: usize, cols: usize) -> f64 {
        let mut ws = Workspace::new(c, t.len() / 2, rows, cols);
        forward(c, params, x, &mut ws);
        let mut d = vec![0.0; t.len()];
        mse_loss(c, &ws, t, &mut d)
    }

    /// Central differences against the analytic gradient for every tensor (a sample of the
    /// big ones' entries), in f64, on a non-square board with some cells out of contact and
    /// one board with none in contact (every cell counts), so the pooling's mask, the
    /// padding and row/column mix-ups all show.
    #[test]
    fn gradient_matches_finite_differences() {
        let c = FcnConfig { channels: 3, conv_layers: 3, pitch: 2.5, input_scale: 1.7 };
        let (rows, cols, batch) = (3, 5, 3);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let params = random_params(&c, &mut rng);
        let mut x: Vec<f64> =
            (0..batch * rows * cols).map(|_| if rng.gen_bool(0.6) { rng.gen_range(0.1..2.0) } else { 0.0 }).collect();
        x[..rows * cols].fill(0.0);
        let t: Vec<f64> = (0..batch * 2).map(|_| rng.gen_range(-4.0..4.0)).collect();
        let mut ws = Workspace::new(&c, batch, rows, cols);
        forward(&c, &params, &x, &mut ws);
        let mut d = vec![0.0; batch * 2];
        mse_loss(&c, &ws, &t, &mut d);
        let mut grads: Vec<Vec<f64>> = params.iter().map(|p| vec![0.0; p.len()]).collect();
        let mut scratch = BackwardScratch::new(&c, rows, cols);
        backward(&c, &params, &ws, &d, &mut scratch, &mut grads);
        let eps = 1e-6;
        let mut checked = 0;
        for ti in 0..params.len() {
            let n = params[ti].len();
            for e in (0..n).step_by((n / 30).max(1)) {
                let mut q = params.to_vec();
                q[ti][e] += eps;
                let up = loss(&c, &q, &x, &t, rows, cols);
                q[ti][e] -= 2.0 * eps;
                let down = loss(&c, &q, &x, &t, rows, cols);
                let fd = (up - down) / (2.0 * eps);
                let an = grads[ti][e];
                let tol = 1e-7 + 1e-5 * fd.abs().max(an.abs());
                assert!(
                    (fd - an).abs() <= tol,
                    "{}[{e}]: analytic {an:e} vs finite difference {fd:e}",
                    c.tensor_name(ti)
                );
                checked += 1;
            }
        }
        assert!(checked > 100, "{checked}");
        assert!(grads.iter().all(|g| g.iter().any(|v| *v != 0.0)), "every tensor gets a gradient");
    }

    /// One layer, one channel, chosen weights: the estimate by hand.
    #[test]
    fn hand_computed_estimate() {
        let c = FcnConfig { channels: 1, conv_layers: 1, pitch: 2.0, input_scale: 2.0 };
        // conv: centre tap 1, bias 0 -> a = reading / 2. Head: logit = a * ln(3), ox = 0.5, oy = -a.
        let params: Vec<Vec<f64>> = vec![
            vec![0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0],
            vec![0.0],
            vec![3f64.ln(), 0.0, -1.0],
            vec![0.0, 0.5, 0.0],
        ];
        // 1x2 board, readings 0 and 2: only the second cell is in contact.
        let mut ws = Workspace::new(&c, 1, 1, 2);
        forward(&c, &params, &[0.0, 2.0], &mut ws);
        // Cell (0,1) sits at (1, 0); its estimate (1 + 2*0.5, 0 + 2*(-1)) = (2, -2).
        assert_eq!(ws.estimates(), &[2.0, -2.0]);
        // Both in contact, readings 2 and 2: equal logits; cells at x = -1 and 1, each +1.
        forward(&c, &params, &[2.0, 2.0], &mut ws);
        assert_eq!(ws.estimates(), &[1.0, -2.0]);
        // Readings 0 and 0: no contact, every cell counts with equal weight (logit 0).
        forward(&c, &params, &[0.0, 0.0], &mut ws);
        assert_eq!(ws.estimates(), &[1.0, 0.0]);
    }
}
