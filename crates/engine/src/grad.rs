//! Backward through time: a recorded forward run, the loss over every frame, and the analytic
//! gradient of the two trained layers, reusing the forward's perception vectors and hidden
//! activations (nothing is recomputed).
//!
//! With `s_{t+1} = s_t + m_t ⊙ D(P(s_t))` (`m_t` the firing cells, `D` the MLP, `P` the fixed
//! perception), the adjoint `g_t = ∂L/∂s_t` is `g_{t+1}` plus the perception's transpose applied
//! to `∂L/∂P_t`, plus the loss's direct term on frame `t`. Only the estimate and hidden channels'
//! adjoints ever reach the weights; the others are carried but never read.
//!
//! Dropped neighbour messages (*silent* cells, per step): a silent cell's state is seen as zeros
//! by its neighbours for that step, while its own update still sees its own state. The step
//! perceives from a copy of the state with the silent cells zeroed and gives each silent firing
//! cell back its centre tap; the backward mirrors it: the adjoint through the perception of the
//! zeroed copy drops a silent cell's neighbour terms and keeps its centre tap.

use rand::Rng;

use super::driver::{Core, FireStep, StepRecord};
use super::ops::Ops;
use super::packed::{AlignedBuf, GradBuffers};
use super::portable::{Epilogue, Mat, MatMut};
use super::real::Real;
use super::{Fire, LossKind};

/// Buffers reused from one training step to the next (no allocation once warm).
#[derive(Clone, Debug)]
pub(crate) struct Workspace<T: Copy + Default> {
    records: Vec<StepRecord<T>>,
    cur: Vec<T>,
    next: Vec<T>,
    /// Per cell: its row in the step's records, or `u32::MAX` when it did not fire.
    slot: Vec<u32>,
    /// The estimate (first two channels) of every frame, `[steps][cells][2]`.
    est: Vec<T>,
    g: Vec<T>,
    gprev: Vec<T>,
    d: AlignedBuf<T>,
    dz: AlignedBuf<T>,
    dp: AlignedBuf<T>,
    /// The state as the neighbours see it on a step with silent cells (those zeroed).
    quiet: Vec<T>,
    /// The adjoint through the perception on a step with silent cells, before it is added.
    gq: Vec<T>,
    /// Per-cell target `[cells][2]` and weight (`1 / counted cells of its sample`, or 0).
    target: Vec<T>,
    weight: Vec<T>,
    /// The gradient of the batch loss (mean over samples) after a pass.
    pub grads: GradBuffers<T>,
}

impl<T: Ops> Workspace<T> {
    pub(crate) fn new(core: &Core<T>) -> Self {
        Workspace {
            records: Vec::new(),
            cur: Vec::new(),
            next: Vec::new(),
            slot: Vec::new(),
            est: Vec::new(),
            g: Vec::new(),
            gprev: Vec::new(),
            d: AlignedBuf::zeros(0),
            dz: AlignedBuf::zeros(0),
            dp: AlignedBuf::zeros(0),
            quiet: Vec::new(),
            gq: Vec::new(),
            target: Vec::new(),
            weight: Vec::new(),
            grads: GradBuffers::zeros(&core.dims),
        }
    }
}

/// What a training pass scores: the frames of a run, each `steps_per_frame` steps long, with
/// the true centre of every sample in every frame and, for a sequence, the readings written into
/// the sensor channels before each frame's first step.
#[derive(Clone, Copy, Debug)]
pub(crate) struct PassFrames<'a, T> {
    /// Frames of the run (at least 1).
    pub frames: usize,
    /// Steps of each frame (a run of a still object is one frame of all its steps).
    pub steps_per_frame: usize,
    /// `[frames][batch]` centres.
    pub centres: &'a [[T; 2]],
    /// `[frames][batch * cells * sensor]` readings, or `None`: the sensor channels keep the
    /// initial state's readings.
    pub readings: Option<&'a [T]>,
}

impl<'a, T> PassFrames<'a, T> {
    /// One frame of `steps` steps with the sensor channels as the states hold them.
    pub(crate) fn still(centres: &'a [[T; 2]], steps: usize) -> Self {
        PassFrames { frames: 1, steps_per_frame: steps, centres, readings: None }
    }

    /// Steps of the whole run.
    pub(crate) fn steps(&self) -> usize {
        self.frames * self.steps_per_frame
    }
}

impl<T: Ops> Core<T> {
    /// Write one frame's readings (`batch * cells * sensor`) into the sensor channels.
    fn write_readings(&self, states: &mut [T], readings: &[T], alive: Option<&[bool]>) {
        let c = self.dims.c;
        let s = self.config.layout.sensor;
        for (cell, r) in states.chunks_exact_mut(c).zip(readings.chunks_exact(s)) {
            cell[self.sensor..self.sensor + s].copy_from_slice(r);
        }
        if let Some(a) = alive {
            zero_dead(states, a, c);
        }
    }

    /// Per-cell targets and weights of one frame (`[cells][2]` and `[cells]`), from the frame's
    /// centres and the states holding its readings (which cells count depends on them).
    fn frame_targets(
        &self,
        geo: &super::portable::Geo,
        states: &[T],
        centres: &[[T; 2]],
        alive: Option<&[bool]>,
        target: &mut [T],
        weight: &mut [T],
    ) {
        let cells = geo.cells();
        for (b, &centre) in centres.iter().enumerate() {
            let counted = (b * cells..(b + 1) * cells).filter(|&g| self.counts(states, alive, g)).count();
            for g in b * cells..(b + 1) * cells {
                let tgt = match self.config.variant {
                    ncasense_agent::Variant::Absolute => centre,
                    ncasense_agent::Variant::Relative => {
                        let p = self.position(geo, g - b * cells);
                        [centre[0] - T::from_f64(p[0]), centre[1] - T::from_f64(p[1])]
                    }
                };
                // The target in the model's estimate order (a row-col model's E is (Δy, Δx)).
                let tgt = self.config.estimate_order.from_xy(tgt);
                target[2 * g] = tgt[0];
                target[2 * g + 1] = tgt[1];
                weight[g] = if counted > 0 && self.counts(states, alive, g) {
                    T::ONE / T::from_f64(counted as f64)
                } else {
                    T::ZERO
                };
            }
        }
    }

    /// Run the frames of `pass` from `states` (overwritten with the final states), compute the
    /// loss of every step against its frame's centres, and leave the gradient of the batch loss
    /// (the mean of the per-sample losses) in `ws.grads`. Returns the per-sample losses.
    ///
    /// The readings written between frames are inputs: the sensor channels are never an
    /// output of the rule, so no gradient flows through them. `silent` (`steps * cells` flags,
    /// step-major) marks the cells whose state their neighbours see as zeros on a step.
    ///
    /// Inputs are checked by the public wrapper.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn loss_and_grad<R: Rng + ?Sized>(
        &self,
        rows: usize,
        cols: usize,
        states: &mut [T],
        pass: PassFrames<'_, T>,
        fire: Fire<'_>,
        alive: Option<&[bool]>,
        silent: Option<&[bool]>,
        loss: LossKind,
        rng: &mut R,
        ws: &mut Workspace<T>,
    ) -> Vec<f64> {
        let geo = self.geo(rows, cols);
        let dims = self.dims;
        let c = dims.c;
        let cells = geo.cells();
        let n = states.len() / c;
        let batch = n / cells;
        let steps = pass.steps();
        let spf = pass.steps_per_frame.max(1);
        if let Some(a) = alive {
            zero_dead(states, a, c);
        }
        ws.target.resize(pass.frames * n * 2, T::ZERO);
        ws.weight.resize(pass.frames * n, T::ZERO);
        let frame_numbers = n * self.config.layout.sensor;

        // Forward, recording.
        if ws.records.len() < steps {
            ws.records.resize_with(steps, StepRecord::default);
        }
        ws.est.resize(steps * n * 2, T::ZERO);
        ws.cur.clear();
        ws.cur.extend_from_slice(states);
        ws.next.resize(states.len(), T::ZERO);
        for t in 0..steps {
            if t % spf == 0 {
                let f = t / spf;
                if let Some(r) = pass.readings {
                    self.write_readings(&mut ws.cur, &r[f * frame_numbers..(f + 1) * frame_numbers], alive);
                }
                self.frame_targets(
                    &geo,
                    &ws.cur,
                    &pass.centres[f * batch..(f + 1) * batch],
                    alive,
                    &mut ws.target[f * n * 2..(f + 1) * n * 2],
                    &mut ws.weight[f * n..(f + 1) * n],
                );
            }
            let step_fire = match fire {
                Fire::Rate(r) => FireStep::Rate(r),
                Fire::Masks(m) => FireStep::Mask(&m[t * n..(t + 1) * n]),
            };
            let rec = &mut ws.records[t];
            let mut fired = std::mem::take(&mut rec.fired);
            self.fired_cells(&ws.cur, step_fire, alive, rng, &mut fired);
            rec.fired = fired;
            match silent_at(silent, t, n) {
                Some(quiet_cells) => {
                    ws.quiet.clear();
                    ws.quiet.extend_from_slice(&ws.cur);
                    zero_silent(&mut ws.quiet, quiet_cells, c);
                    self.step_recorded_silent(&geo, &ws.cur, &ws.quiet, quiet_cells, &mut ws.next, rec, &mut ws.d);
                }
                None => self.step_recorded(&geo, &ws.cur, &mut ws.next, rec, &mut ws.d),
            }
            std::mem::swap(&mut ws.cur, &mut ws.next);
            let est = &mut ws.est[t * n * 2..(t + 1) * n * 2];
            for (e, s) in est.chunks_exact_mut(2).zip(ws.cur.chunks_exact(c)) {
                e[0] = s[0];
                e[1] = s[1];
            }
        }
        states.copy_from_slice(&ws.cur);

        // Loss of every frame and its direct gradient on that frame's estimate.
        let mut per_sample = vec![0.0f64; batch];
        let inv_steps = T::ONE / T::from_f64(steps.max(1) as f64);
        let inv_batch = T::ONE / T::from_f64(batch.max(1) as f64);
        let half = T::from_f64(0.5);
        let two = T::from_f64(2.0);
        // dl[t][g][e], overwriting the estimates in place once their loss is taken.
        for t in 0..steps {
            let est = &mut ws.est[t * n * 2..(t + 1) * n * 2];
            let f = t / spf;
            let (target, weight) = (&ws.target[f * n * 2..(f + 1) * n * 2], &ws.weight[f * n..(f + 1) * n]);
            for g in 0..n {
                let w = weight[g];
                let (ex, ey) = (est[2 * g] - target[2 * g], est[2 * g + 1] - target[2 * g + 1]);
                let (l, gx, gy) = if w == T::ZERO {
                    (T::ZERO, T::ZERO, T::ZERO)
                } else {
                    match loss {
                        // mean over frames, cells and both coordinates of the squared error
                        LossKind::Mse => {
                            let s = w * inv_steps * half;
                            (s * (ex * ex + ey * ey), s * two * ex, s * two * ey)
                        }
                        // mean over frames and cells of the Euclidean distance
                        LossKind::MeanDistance => {
                            let dist = (ex * ex + ey * ey).sqrt();
                            let s = w * inv_steps;
                            if dist > T::ZERO {
                                (s * dist, s * ex / dist, s * ey / dist)
                            } else {
                                (T::ZERO, T::ZERO, T::ZERO)
                            }
                        }
                    }
                };
                per_sample[g / cells] += l.to_f64();
                est[2 * g] = gx * inv_batch;
                est[2 * g + 1] = gy * inv_batch;
            }
        }

        // Backward.
        ws.grads.clear();
        ws.g.clear();
        ws.g.resize(states.len(), T::ZERO);
        ws.gprev.resize(states.len(), T::ZERO);
        if steps > 0 {
            add_direct(&mut ws.g, &ws.est[(steps - 1) * n * 2..steps * n * 2], c);
        }
        for t in (0..steps).rev() {
            let rec = &ws.records[t];
            self.backward_step(
                &geo,
                rec,
                silent_at(silent, t, n),
                &ws.g,
                &mut ws.gprev,
                &mut ws.gq,
                &mut ws.slot,
                &mut ws.d,
                &mut ws.dz,
                &mut ws.dp,
                &mut ws.grads,
            );
            if let Some(a) = alive {
                zero_dead(&mut ws.gprev, a, c);
            }
            if t >= 1 {
                add_direct(&mut ws.gprev, &ws.est[(t - 1) * n * 2..t * n * 2], c);
            }
            std::mem::swap(&mut ws.g, &mut ws.gprev);
        }
        per_sample
    }

    /// One step back: from `g` (adjoint of the step's output) to `gprev` (of its input),
    /// accumulating the weight gradients. With `silent` cells the perception's adjoint goes
    /// through `gq` first (see the module docs).
    #[allow(clippy::too_many_arguments)]
    fn backward_step(
        &self,
        geo: &super::portable::Geo,
        rec: &StepRecord<T>,
        silent: Option<&[bool]>,
        g: &[T],
        gprev: &mut [T],
        gq: &mut Vec<T>,
        slot: &mut Vec<u32>,
        d: &mut AlignedBuf<T>,
        dz: &mut AlignedBuf<T>,
        dp: &mut AlignedBuf<T>,
        grads: &mut GradBuffers<T>,
    ) {
        let dims = &self.dims;
        let (c, up, hu, kp, uw) = (dims.c, dims.up, dims.hu, dims.kp, dims.uw);
        let w = &self.packed;
        let be = self.backend;
        let m = rec.fired.len();
        gprev.copy_from_slice(g);
        if m == 0 {
            return;
        }
        d.resize(m * up);
        d.fill(T::ZERO);
        for (i, &cell) in rec.fired.iter().enumerate() {
            let s = &g[cell as usize * c..(cell as usize + 1) * c];
            for (o, &t) in self.targets.iter().enumerate() {
                d[i * up + o] = s[t];
            }
        }
        dz.resize(m * hu);
        dp.resize(m * kp);
        // dZ = (dD · W2) ⊙ [H > 0]
        let (dd, h) = (Mat::new(d, m, uw, up), Mat::dense(&rec.h, m, hu));
        T::gemm(be, dd, Mat::dense(&w.w2, uw, hu), MatMut::dense(dz, m, hu), Epilogue::ReluMask(h));
        // dP = dZ · W1
        T::gemm(be, Mat::dense(dz, m, hu), Mat::dense(&w.w1, hu, kp), MatMut::dense(dp, m, kp), Epilogue::Plain);
        // weight gradients
        let (dz, p) = (Mat::dense(dz, m, hu), Mat::dense(&rec.p, m, kp));
        T::gemm_tn_acc(be, dd, h, MatMut::dense(&mut grads.w2, uw, hu));
        T::gemm_tn_acc(be, dz, p, MatMut::dense(&mut grads.w1, hu, kp));
        T::col_sum_acc(be, Mat::dense(d, m, up), &mut grads.b2);
        T::col_sum_acc(be, dz, &mut grads.b1);
        // through the perception
        slot.clear();
        slot.resize(g.len() / c, u32::MAX);
        for (i, &cell) in rec.fired.iter().enumerate() {
            slot[cell as usize] = i as u32;
        }
        let Some(silent) = silent else {
            T::gather_adjoint(be, geo, &self.taps, slot, dp, kp, gprev);
            return;
        };
        gq.clear();
        gq.resize(g.len(), T::ZERO);
        T::gather_adjoint(be, geo, &self.taps, slot, dp, kp, gq);
        let centre = self.centre_tap();
        for (cell, (adj, &quiet)) in gq.chunks_exact_mut(c).zip(silent).enumerate() {
            if !quiet {
                continue;
            }
            // Only the cell's own centre tap saw its state.
            adj.fill(T::ZERO);
            let (Some(k), i) = (centre, slot[cell]) else { continue };
            if i == u32::MAX {
                continue;
            }
            let row = &dp[i as usize * kp..i as usize * kp + 3 * c];
            for (f, &kf) in k.iter().enumerate() {
                if kf != T::ZERO {
                    for (o, &v) in adj.iter_mut().zip(&row[f * c..(f + 1) * c]) {
                        *o += kf * v;
                    }
                }
            }
        }
        for (o, &v) in gprev.iter_mut().zip(gq.iter()) {
            *o += v;
        }
    }

    /// The three filter weights of the centre tap (offset 0, 0), if it has any.
    fn centre_tap(&self) -> Option<[T; 3]> {
        self.taps.iter().find(|t| t.dy == 0 && t.dx == 0).map(|t| t.k)
    }

    /// [`Core::step_recorded`] on a step with silent cells: the firing cells perceive `quiet`
    /// (the state with the silent cells zeroed), and a silent firing cell gets its own centre
    /// tap back, so it alone still sees its state. `next` starts as `cur`.
    #[allow(clippy::too_many_arguments)]
    fn step_recorded_silent(
        &self,
        geo: &super::portable::Geo,
        cur: &[T],
        quiet: &[T],
        silent: &[bool],
        next: &mut [T],
        rec: &mut StepRecord<T>,
        d: &mut AlignedBuf<T>,
    ) {
        let dims = &self.dims;
        let (c, kp, be) = (dims.c, dims.kp, self.backend);
        let m = rec.fired.len();
        next.copy_from_slice(cur);
        rec.p.resize(m * kp);
        rec.h.resize(m * dims.hu);
        d.resize(m * dims.up);
        T::perceive(be, geo, &self.taps, quiet, &rec.fired, &mut rec.p, kp);
        if let Some(k) = self.centre_tap() {
            for (i, &cell) in rec.fired.iter().enumerate() {
                let cell = cell as usize;
                if !silent[cell] {
                    continue;
                }
                let own = &cur[cell * c..(cell + 1) * c];
                let row = &mut rec.p[i * kp..i * kp + 3 * c];
                for (f, &kf) in k.iter().enumerate() {
                    if kf != T::ZERO {
                        for (o, &v) in row[f * c..(f + 1) * c].iter_mut().zip(own) {
                            *o += kf * v;
                        }
                    }
                }
            }
        }
        let w = &self.packed;
        let (a1, w1t) = (Mat::new(&rec.p, m, dims.pw, kp), Mat::dense(&w.w1t, dims.pw, dims.hu));
        T::gemm(be, a1, w1t, MatMut::dense(&mut rec.h, m, dims.hu), Epilogue::BiasRelu(&w.b1));
        let (a2, w2t) = (Mat::dense(&rec.h, m, dims.hu), Mat::dense(&w.w2t, dims.hu, dims.up));
        T::gemm(be, a2, w2t, MatMut::dense(d, m, dims.up), Epilogue::Bias(&w.b2));
        for (i, &cell) in rec.fired.iter().enumerate() {
            let s = &mut next[cell as usize * c..(cell as usize + 1) * c];
            for (o, &t) in self.targets.iter().enumerate() {
                s[t] += d[i * dims.up + o];
            }
        }
    }
}

/// Step `t`'s silent flags (`n` cells), or `None` when no cell is silent on that step (the
/// step then runs exactly as without a mask).
fn silent_at(silent: Option<&[bool]>, t: usize, n: usize) -> Option<&[bool]> {
    silent.map(|s| &s[t * n..(t + 1) * n]).filter(|s| s.iter().any(|&q| q))
}

/// Zero the silent cells of a state (what their neighbours see).
fn zero_silent<T: Real>(v: &mut [T], silent: &[bool], c: usize) {
    for (cell, &q) in v.chunks_exact_mut(c).zip(silent) {
        if q {
            cell.fill(T::ZERO);
        }
    }
}

/// Add a frame's direct loss gradient (`[cells][2]`) to the estimate channels of an adjoint.
fn add_direct<T: Real>(g: &mut [T], dl: &[T], c: usize) {
    for (cell, d) in g.chunks_exact_mut(c).zip(dl.chunks_exact(2)) {
        cell[0] += d[0];
        cell[1] += d[1];
    }
}

/// Hold dead cells' states (or adjoints) at zero.
pub(crate) fn zero_dead<T: Real>(v: &mut [T], alive: &[bool], c: usize) {
    for (cell, &a) in v.chunks_exact_mut(c).zip(alive) {
        if !a {
            cell.fill(T::ZERO);
        }
    }
}
