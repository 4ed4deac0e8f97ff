//! The engine's internal weight layouts ("packed" for the kernels) and gradient buffers.
//!
//! Inside the engine a cell's perception vector is ordered filter-major, `k = f * C + c`
//! (filter `f` of channel `c`), so the three filters of all channels come out of the stencil as
//! three contiguous runs of `C` numbers. PyTorch (and [`ncasense_model::NcaModel`]) order it
//! channel-major, `3 c + f`; [`Packed::from_model`] and [`GradBuffers::to_model_order`] convert.
//! Widths that the vector kernels write are padded to multiples of [`LANES`] with zeros.

use ncasense_agent::{Neighbourhood, StateLayout};

use super::real::Real;
use ncasense_model::NcaModel;

/// Lanes of one AVX-512 `f32` vector; padded widths are multiples of this.
pub(crate) const LANES: usize = 16;

/// Round `n` up to a multiple of [`LANES`].
pub(crate) const fn round_lanes(n: usize) -> usize {
    n.div_ceil(LANES) * LANES
}

/// The sizes every kernel needs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Dims {
    /// State channels `C`.
    pub c: usize,
    /// Perception width `3C`.
    pub pw: usize,
    /// Perception row stride (`3C` rounded up to [`LANES`]).
    pub kp: usize,
    /// Hidden units.
    pub hu: usize,
    /// Residual outputs (estimate + hidden channels).
    pub uw: usize,
    /// Residual row stride (`uw` rounded up to [`LANES`]).
    pub up: usize,
}

impl Dims {
    pub(crate) fn new(layout: &StateLayout, hidden_units: usize) -> Self {
        let c = layout.channels();
        let uw = layout.update_width();
        Dims { c, pw: 3 * c, kp: round_lanes(3 * c), hu: hidden_units, uw, up: round_lanes(uw) }
    }

    /// Internal (filter-major) perception index of PyTorch's channel-major index `3c + f`.
    pub(crate) fn internal_feature(&self, torch_index: usize) -> usize {
        let (c, f) = (torch_index / 3, torch_index % 3);
        f * self.c + c
    }
}

/// One stencil tap of the perception: the offset and the weights of the three filters there.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Tap<T> {
    /// Row offset, -1..=1.
    pub dy: isize,
    /// Column offset, -1..=1.
    pub dx: isize,
    /// Identity, Sobel-x and Sobel-y weight at this offset.
    pub k: [T; 3],
}

/// The taps of a neighbourhood whose three weights are not all zero (zero work is skipped).
pub(crate) fn taps<T: Real>(neighbourhood: Neighbourhood) -> Vec<Tap<T>> {
    let kernels = neighbourhood.kernels();
    let mut out = Vec::new();
    for (dy, dx) in (0..3).flat_map(|dy| (0..3).map(move |dx| (dy, dx))) {
        let k = [0, 1, 2].map(|f| kernels[f][dy][dx]);
        if k.iter().all(|&v| v == 0.0) {
            continue;
        }
        out.push(Tap { dy: dy as isize - 1, dx: dx as isize - 1, k: k.map(T::from_f32) });
    }
    out
}

/// The MLP weights in the layouts the kernels read.
#[derive(Clone, Debug)]
pub(crate) struct Packed<T: Copy + Default> {
    /// Layer 1 transposed, `[pw][hu]`, rows in internal feature order (forward).
    pub w1t: AlignedBuf<T>,
    /// Layer 1, `[hu][kp]`, columns in internal feature order, zero padded (backward).
    pub w1: AlignedBuf<T>,
    /// Layer 1 bias, `[hu]`.
    pub b1: AlignedBuf<T>,
    /// Layer 2 transposed, `[hu][up]`, zero padded (forward).
    pub w2t: AlignedBuf<T>,
    /// Layer 2, `[uw][hu]` (backward).
    pub w2: AlignedBuf<T>,
    /// Layer 2 bias, `[up]`, zero padded.
    pub b2: AlignedBuf<T>,
}

impl<T: Real> Packed<T> {
    /// Pack a model's weights (lengths must already be checked, e.g. by `NcaModel::rule`).
    pub(crate) fn from_model(model: &NcaModel) -> Self {
        let dims = Dims::new(&model.config.layout, model.config.hidden_units);
        let cv = |v: &[f32]| v.iter().map(|&x| T::from_f32(x)).collect::<Vec<T>>();
        Self::from_torch(&dims, &cv(&model.w1), &cv(&model.b1), &cv(&model.w2), &cv(&model.b2))
    }

    /// Pack weights given in PyTorch order (`w1 [hu][3C]` channel-major, `b1`, `w2 [uw][hu]`, `b2`).
    pub(crate) fn from_torch(dims: &Dims, tw1: &[T], tb1: &[T], tw2: &[T], tb2: &[T]) -> Self {
        let Dims { pw, kp, hu, uw, up, .. } = *dims;
        let mut w1t = vec![T::ZERO; pw * hu];
        let mut w1 = vec![T::ZERO; hu * kp];
        for j in 0..hu {
            for i in 0..pw {
                let v = tw1[j * pw + i];
                let k = dims.internal_feature(i);
                w1t[k * hu + j] = v;
                w1[j * kp + k] = v;
            }
        }
        let mut w2t = vec![T::ZERO; hu * up];
        let mut w2 = vec![T::ZERO; uw * hu];
        for o in 0..uw {
            for j in 0..hu {
                let v = tw2[o * hu + j];
                w2t[j * up + o] = v;
                w2[o * hu + j] = v;
            }
        }
        let mut b2 = vec![T::ZERO; up];
        b2[..uw].copy_from_slice(&tb2[..uw]);
        Packed {
            w1t: AlignedBuf::from_slice(&w1t),
            w1: AlignedBuf::from_slice(&w1),
            b1: AlignedBuf::from_slice(tb1),
            w2t: AlignedBuf::from_slice(&w2t),
            w2: AlignedBuf::from_slice(&w2),
            b2: AlignedBuf::from_slice(&b2),
        }
    }
}

/// Gradient accumulators in the kernels' layouts.
#[derive(Clone, Debug)]
pub(crate) struct GradBuffers<T: Copy + Default> {
    /// `[hu][kp]`, internal feature order.
    pub w1: AlignedBuf<T>,
    /// `[hu]`.
    pub b1: AlignedBuf<T>,
    /// `[uw][hu]`.
    pub w2: AlignedBuf<T>,
    /// `[up]`.
    pub b2: AlignedBuf<T>,
}

impl<T: Real> GradBuffers<T> {
    pub(crate) fn zeros(d: &Dims) -> Self {
        GradBuffers {
            w1: AlignedBuf::zeros(d.hu * d.kp),
            b1: AlignedBuf::zeros(d.hu),
            w2: AlignedBuf::zeros(d.uw * d.hu),
            b2: AlignedBuf::zeros(d.up),
        }
    }

    pub(crate) fn clear(&mut self) {
        for v in [&mut self.w1, &mut self.b1, &mut self.w2, &mut self.b2] {
            v.fill(T::ZERO);
        }
    }

    /// The gradients in PyTorch order: `w1 [hu][3C]` channel-major, `b1`, `w2 [uw][hu]`, `b2 [uw]`.
    pub(crate) fn to_model_order(&self, d: &Dims) -> [Vec<T>; 4] {
        let mut w1 = vec![T::ZERO; d.hu * d.pw];
        for j in 0..d.hu {
            for i in 0..d.pw {
                w1[j * d.pw + i] = self.w1[j * d.kp + d.internal_feature(i)];
            }
        }
        [w1, self.b1.to_vec(), self.w2.to_vec(), self.b2[..d.uw].to_vec()]
    }
}

/// A buffer whose data start on a 64-byte (cache line, one AVX-512 vector) boundary, so the
/// kernels' vector loads of padded rows never straddle two cache lines.
#[derive(Debug, Default)]
pub(crate) struct AlignedBuf<T> {
    raw: Vec<T>,
    off: usize,
    len: usize,
}

impl<T: Copy + Default> AlignedBuf<T> {
    /// `n` zeros (`T::default()`).
    pub(crate) fn zeros(n: usize) -> Self {
        let mut b = AlignedBuf { raw: Vec::new(), off: 0, len: 0 };
        b.resize(n);
        b.fill(T::default());
        b
    }

    /// A copy of `s`.
    pub(crate) fn from_slice(s: &[T]) -> Self {
        let mut b = Self::zeros(s.len());
        b.copy_from_slice(s);
        b
    }

    /// Make the buffer `n` long. The contents after a resize are unspecified (but initialised);
    /// callers overwrite what they read.
    pub(crate) fn resize(&mut self, n: usize) {
        let slack = 64 / core::mem::size_of::<T>().max(1);
        if self.raw.len() < n + slack {
            self.raw = vec![T::default(); n + slack];
        }
        self.off = self.raw.as_ptr().align_offset(64).min(slack);
        self.len = n;
    }
}

impl<T: Copy + Default> Clone for AlignedBuf<T> {
    fn clone(&self) -> Self {
        Self::from_slice(self)
    }
}

impl<T> core::ops::Deref for AlignedBuf<T> {
    type Target = [T];
    fn deref(&self) -> &[T] {
        &self.raw[self.off..self.off + self.len]
    }
}

impl<T> core::ops::DerefMut for AlignedBuf<T> {
    fn deref_mut(&mut self) -> &mut [T] {
        &mut self.raw[self.off..self.off + self.len]
    }
}
