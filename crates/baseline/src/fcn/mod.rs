//! A size-independent centralized baseline: a fully convolutional network with global
//! pooling (FCN), a departure from the paper, whose CNN ends in a dense layer over 256
//! features and so only runs on the 4x4 board it was trained on.
//!
//! The FCN sees all readings at once, like the paper's CNN, but every one of its layers is a
//! convolution, so the same weights run on a board of any size:
//!
//! - the readings, divided by the model's `input_scale` (a constant of the training split, so
//!   that grams, raw counts and 0/1 contact masks all reach the network at about 1);
//! - `conv_layers` 3x3 convolutions (same padding: zeros beyond the board edge) with
//!   `channels` outputs each, every one followed by ReLU;
//! - a 1x1 convolution to three numbers per cell: a logit `l` and an offset `(ox, oy)` in
//!   pitches from the cell's centre to the object's centre;
//! - global pooling: the estimate is `Σ w_i (p_i + pitch · o_i)` with `p_i` the cell's centre
//!   in the board frame (SPEC §1) and `w = softmax(l)` over the cells in contact (reading
//!   above 0; all cells when none is), the relative NCA's rule for which cells count.
//!
//! Every cell does the same thing wherever it is (translation equivariance), the offsets are
//! in pitches, and the pooling is a weighted mean, so a model trained on 4x4 boards in mm
//! (pitch 37.5) or on 8x8 boards in tiles (pitch 1) means the same on any board. The cost is
//! linear in cells; [`stream`] runs a board row by row in memory linear in its *width*, so a
//! 1000x1000 board needs about a megabyte besides its readings.
//!
//! [`kernels`] holds the hand-written forward and backward passes (generic over the float
//! type so the gradient is checked against finite differences in `f64`), [`train`] the Adam
//! trainer, [`io`] the safetensors files (metadata `model = ncasense-fcn`).

use rand::Rng;
use serde::{Deserialize, Serialize};

pub mod io;
pub mod kernels;
pub mod stream;
pub mod train;

/// Outputs per cell of the head: the pooling logit and the offset `(ox, oy)` in pitches.
pub const HEAD_OUTPUTS: usize = 3;

/// The most channels per layer a file or configuration may ask for.
pub const MAX_CHANNELS: usize = 256;

/// The most 3x3 convolution layers a file or configuration may ask for.
pub const MAX_CONV_LAYERS: usize = 16;

/// Shape and units of an FCN. There is no board size: the same weights run on any board.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct FcnConfig {
    /// Output channels of every 3x3 convolution (16).
    pub channels: usize,
    /// 3x3 convolution layers (3: a 7x7 receptive field, the whole 4x4 board and any
    /// tetromino with a cell to spare).
    pub conv_layers: usize,
    /// Distance between neighbouring cell centres in the estimate's unit (37.5 for the
    /// paper's board in mm, 1 for boards in tiles).
    pub pitch: f32,
    /// Readings are divided by this before the first layer (the 95th percentile of the
    /// training split's positive readings, [`input_scale_of`]).
    pub input_scale: f32,
}

impl FcnConfig {
    /// The default network (16 channels, 3 layers) for readings of scale `input_scale` on a
    /// board of pitch `pitch`.
    pub fn new(pitch: f32, input_scale: f32) -> Self {
        FcnConfig { channels: 16, conv_layers: 3, pitch, input_scale }
    }

    /// The default network for training `readings` (any board size) at `pitch`: the input
    /// scale is [`input_scale_of`] the readings.
    pub fn for_readings(pitch: f32, readings: &[f32]) -> Self {
        Self::new(pitch, input_scale_of(readings))
    }

    /// Number of tensors (a weight and a bias per layer, the head's two).
    pub fn tensor_count(&self) -> usize {
        2 * self.conv_layers + 2
    }

    /// The name of tensor `index` (`conv.{l}.weight`, `conv.{l}.bias`, `head.weight`,
    /// `head.bias`: PyTorch's `Conv2d` names in an `nn.Sequential` called `conv`).
    pub fn tensor_name(&self, index: usize) -> String {
        let kind = if index.is_multiple_of(2) { "weight" } else { "bias" };
        if index / 2 < self.conv_layers {
            format!("conv.{}.{kind}", index / 2)
        } else {
            format!("head.{kind}")
        }
    }

    /// Input channels of 3x3 layer `layer` (1 for the first, `channels` after).
    pub fn layer_inputs(&self, layer: usize) -> usize {
        if layer == 0 {
            1
        } else {
            self.channels
        }
    }

    /// The PyTorch shape of every tensor: `[out, in, 3, 3]`, `[out]` per layer, then
    /// `[3, channels, 1, 1]`, `[3]`.
    pub fn tensor_shapes(&self) -> Vec<Vec<usize>> {
        let k = self.channels;
        let mut shapes = Vec::with_capacity(self.tensor_count());
        for l in 0..self.conv_layers {
            shapes.push(vec![k, self.layer_inputs(l), 3, 3]);
            shapes.push(vec![k]);
        }
        shapes.push(vec![HEAD_OUTPUTS, k, 1, 1]);
        shapes.push(vec![HEAD_OUTPUTS]);
        shapes
    }

    /// Fan-in of the layer that tensor `index` belongs to (PyTorch's default init uses it).
    pub fn fan_in(&self, index: usize) -> usize {
        let layer = index / 2;
        if layer < self.conv_layers {
            9 * self.layer_inputs(layer)
        } else {
            self.channels
        }
    }

    /// Trainable numbers (4,851 for the default network).
    pub fn parameter_count(&self) -> usize {
        self.tensor_shapes().iter().map(|s| s.iter().product::<usize>()).sum()
    }

    /// Multiply-adds per cell of one forward pass.
    pub fn multiply_adds_per_cell(&self) -> usize {
        (0..self.conv_layers).map(|l| 9 * self.layer_inputs(l) * self.channels).sum::<usize>()
            + HEAD_OUTPUTS * self.channels
    }

    /// Check that the network can be built and its units make sense.
    pub fn check(&self) -> Result<(), FcnConfigError> {
        if self.channels == 0 || self.channels > MAX_CHANNELS {
            return Err(FcnConfigError::Size { name: "channels", value: self.channels, max: MAX_CHANNELS });
        }
        if self.conv_layers == 0 || self.conv_layers > MAX_CONV_LAYERS {
            return Err(FcnConfigError::Size { name: "conv_layers", value: self.conv_layers, max: MAX_CONV_LAYERS });
        }
        for (name, value) in [("pitch", self.pitch), ("input_scale", self.input_scale)] {
            if !(value.is_finite() && value > 0.0) {
                return Err(FcnConfigError::Unit { name, value });
            }
        }
        Ok(())
    }
}

/// The 95th percentile of the positive readings (1 when there are none): the FCN's input
/// scale, so that the first layer sees numbers of about 1 whatever the readings' unit.
pub fn input_scale_of(readings: &[f32]) -> f32 {
    let mut positive: Vec<f32> = readings.iter().copied().filter(|v| v.is_finite() && *v > 0.0).collect();
    if positive.is_empty() {
        return 1.0;
    }
    positive.sort_by(f32::total_cmp);
    let at = ((positive.len() - 1) as f64 * 0.95).round() as usize;
    positive[at.min(positive.len() - 1)]
}

/// Why an [`FcnConfig`] cannot be built.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum FcnConfigError {
    /// A size is 0 or too large.
    #[error("FCN {name} = {value}; accepted range is 1..={max}")]
    Size {
        /// The field.
        name: &'static str,
        /// Its value.
        value: usize,
        /// The largest accepted.
        max: usize,
    },
    /// The pitch or input scale is not a positive finite number.
    #[error("FCN {name} = {value}; accepted: a finite number > 0")]
    Unit {
        /// The field.
        name: &'static str,
        /// Its value.
        value: f32,
    },
}

/// A fully convolutional baseline: its configuration and its tensors in
/// [`FcnConfig::tensor_name`] order (PyTorch layout: `[out][in][ky][kx]`).
#[derive(Clone, Debug, PartialEq)]
pub struct FcnModel {
    /// The configuration.
    pub config: FcnConfig,
    /// The tensors.
    pub tensors: Vec<Vec<f32>>,
}

impl FcnModel {
    /// A fresh network with PyTorch's default initialisation (`U(±1/√fan_in)` for weights and
    /// biases), as the CNN's.
    ///
    /// # Panics
    /// If `config` does not pass [`FcnConfig::check`].
    pub fn new<R: Rng + ?Sized>(config: FcnConfig, rng: &mut R) -> Self {
        config.check().expect("a checked FCN configuration");
        let tensors = config
            .tensor_shapes()
            .iter()
            .enumerate()
            .map(|(i, shape)| {
                let bound = 1.0 / (config.fan_in(i) as f32).sqrt();
                (0..shape.iter().product::<usize>()).map(|_| rng.gen_range(-bound..bound)).collect()
            })
            .collect();
        FcnModel { config, tensors }
    }

    /// The estimate for one `rows x cols` reading map (row-major), in the board frame of that
    /// board, by the row-streaming forward pass ([`stream::estimate`]); `None` when the map is
    /// empty, shorter than `rows * cols`, or the answer is not finite.
    pub fn predict(&self, rows: usize, cols: usize, reading: &[f32]) -> Option<[f32; 2]> {
        if rows == 0 || cols == 0 || reading.len() < rows * cols {
            return None;
        }
        let window = stream::Window::whole(rows, cols);
        stream::estimate(self, &reading[..rows * cols], &window)
    }

    /// [`Self::predict`] for every map of `readings` (`[n][rows*cols]`).
    pub fn predict_batch(&self, rows: usize, cols: usize, readings: &[f32]) -> Vec<Option<[f32; 2]>> {
        let cells = rows * cols;
        if cells == 0 {
            return Vec::new();
        }
        readings.chunks_exact(cells).map(|r| self.predict(rows, cols, r)).collect()
    }
}

/// The centre of cell (`row`, `col`) of a `rows x cols` board at `pitch` (SPEC §1; the same
/// formula as `ncasense_agent::cell_position`, which this crate does not depend on).
pub fn cell_centre(rows: usize, cols: usize, pitch: f32, row: usize, col: usize) -> [f32; 2] {
    [
        -(cols as f32) * pitch / 2.0 + (col as f32 + 0.5) * pitch,
        -(rows as f32) * pitch / 2.0 + (row as f32 + 0.5) * pitch,
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn shapes_names_and_counts() {
        let c = FcnConfig::new(37.5, 10.0);
        let shapes = c.tensor_shapes();
        assert_eq!(shapes.len(), c.tensor_count());
        assert_eq!(shapes[0], vec![16, 1, 3, 3]);
        assert_eq!(shapes[2], vec![16, 16, 3, 3]);
        assert_eq!(shapes[6], vec![3, 16, 1, 1]);
        assert_eq!(c.parameter_count(), 16 * 9 + 16 + 2 * (16 * 144 + 16) + 48 + 3);
        assert_eq!(c.multiply_adds_per_cell(), 144 + 2 * 16 * 144 + 48);
        let names: Vec<String> = (0..c.tensor_count()).map(|i| c.tensor_name(i)).collect();
        assert_eq!(names[..2], ["conv.0.weight", "conv.0.bias"]);
        assert_eq!(names[6..], ["head.weight", "head.bias"]);
        let m = FcnModel::new(c, &mut rand_chacha::ChaCha8Rng::seed_from_u64(1));
        for (i, t) in m.tensors.iter().enumerate() {
            assert_eq!(t.len(), shapes[i].iter().product::<usize>());
            let bound = 1.0 / (c.fan_in(i) as f32).sqrt();
            assert!(t.iter().all(|v| v.abs() <= bound));
        }
    }

    #[test]
    fn bad_configs_and_the_input_scale() {
        let mut c = FcnConfig::new(1.0, 1.0);
        c.channels = 0;
        assert_eq!(c.check().unwrap_err().to_string(), "FCN channels = 0; accepted range is 1..=256");
        c.channels = 4;
        c.pitch = -1.0;
        assert_eq!(c.check().unwrap_err().to_string(), "FCN pitch = -1; accepted: a finite number > 0");
        assert_eq!(input_scale_of(&[0.0, 0.0]), 1.0);
        let r: Vec<f32> = (0..=100).map(|i| i as f32).collect();
        assert_eq!(input_scale_of(&r), 95.0);
        assert_eq!(cell_centre(4, 4, 37.5, 0, 3), [56.25, -56.25]);
    }
}
