//! The centralized CNN baseline of SPEC §4: one network that sees all readings at once.
//!
//! The paper compares its decentralized agents against a small convolutional network that
//! takes the whole `rows x cols` reading map as one input channel: conv 3x3 (1→16, pad 1) +
//! ReLU, conv 3x3 (16→16, pad 1) + ReLU, flatten (channel, row, column), linear 256→128 + ReLU,
//! 128→128 + ReLU, 128→2. It is trained with MSE against the centre, Adam (lr 1e-3), batch 10,
//! 5000 steps.
//!
//! The forward and backward passes are written by hand in [`net`] (the network is tiny, and a
//! framework would cost more compile time than the maths); they are generic over the float type
//! so the gradient can be checked against finite differences in `f64`. Training lives in
//! [`train`], weight files (safetensors with the reference kit's PyTorch names) in [`io`].
//!
//! [`fcn`] is a second baseline, a departure from the paper: a fully convolutional network
//! with global pooling whose same weights run on a board of any size, so that a centralized
//! model can enter the scalability experiment too.
#![forbid(unsafe_code)]
#![deny(missing_docs)]

use rand::Rng;
use serde::{Deserialize, Serialize};

pub mod fcn;
pub mod io;
pub mod net;
pub mod train;
pub mod weight_file;

pub use fcn::io::FcnFileError;
pub use fcn::train::{train_fcn, FcnTrainError, FcnTrainReport, FcnTrainSettings};
pub use fcn::{FcnConfig, FcnModel};
pub use io::CnnFileError;
pub use train::{cnn_train_step_ms, train_cnn, CnnStepTiming, CnnTrainError, CnnTrainReport, CnnTrainSettings};
pub use weight_file::WeightFileError;

/// Number of trainable tensors of the network.
pub const TENSOR_COUNT: usize = 10;

/// The PyTorch `state_dict` names of the kit's centralized model, in the order the tensors are
/// kept here: each layer's weight then its bias.
pub const TENSOR_NAMES: [&str; TENSOR_COUNT] = [
    "conv.0.weight",
    "conv.0.bias",
    "conv.2.weight",
    "conv.2.bias",
    "update.0.weight",
    "update.0.bias",
    "update.2.weight",
    "update.2.bias",
    "update.4.weight",
    "update.4.bias",
];

/// Shape of the centralized network: board size, convolution channels and hidden width.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct CnnConfig {
    /// Rows of the reading map.
    pub rows: usize,
    /// Columns of the reading map.
    pub cols: usize,
    /// Output channels of both convolutions (16 in the paper).
    pub conv_channels: usize,
    /// Width of the two hidden linear layers (128 in the paper).
    pub hidden_units: usize,
}

impl CnnConfig {
    /// The paper's network for the 4x4 board: 16 convolution channels, 128 hidden units.
    pub fn paper() -> Self {
        CnnConfig { rows: 4, cols: 4, conv_channels: 16, hidden_units: 128 }
    }

    /// Cells of the reading map (`rows * cols`).
    pub fn cells(&self) -> usize {
        self.rows * self.cols
    }

    /// Length of the flattened feature vector after the convolutions (`conv_channels * cells`).
    pub fn flat_width(&self) -> usize {
        self.conv_channels * self.cells()
    }

    /// The PyTorch shape of every tensor, in [`TENSOR_NAMES`] order.
    pub fn tensor_shapes(&self) -> [Vec<usize>; TENSOR_COUNT] {
        let k = self.conv_channels;
        let h = self.hidden_units;
        [
            vec![k, 1, 3, 3],
            vec![k],
            vec![k, k, 3, 3],
            vec![k],
            vec![h, self.flat_width()],
            vec![h],
            vec![h, h],
            vec![h],
            vec![2, h],
            vec![2],
        ]
    }

    /// Fan-in of the layer that tensor `index` belongs to (what PyTorch's default init uses).
    pub fn fan_in(&self, index: usize) -> usize {
        match index / 2 {
            0 => 9,
            1 => 9 * self.conv_channels,
            2 => self.flat_width(),
            _ => self.hidden_units,
        }
    }

    /// Number of trainable numbers (74,146 for the paper's network).
    pub fn parameter_count(&self) -> usize {
        self.tensor_shapes().iter().map(|s| s.iter().product::<usize>()).sum()
    }

    /// Check that the network can be built: every size at least 1.
    pub fn check(&self) -> Result<(), CnnConfigError> {
        for (name, v) in [
            ("rows", self.rows),
            ("cols", self.cols),
            ("conv_channels", self.conv_channels),
            ("hidden_units", self.hidden_units),
        ] {
            if v == 0 {
                return Err(CnnConfigError::ZeroSize { name });
            }
        }
        Ok(())
    }
}

/// Why a [`CnnConfig`] cannot be built.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum CnnConfigError {
    /// A size is 0.
    #[error("CNN {name} is 0; accepted range is 1 or more")]
    ZeroSize {
        /// The size's field name.
        name: &'static str,
    },
}

/// A centralized CNN: its configuration and its ten tensors (PyTorch row-major layout:
/// convolution weights `[out][in][ky][kx]`, linear weights `[out][in]`).
#[derive(Clone, Debug, PartialEq)]
pub struct CnnModel {
    /// The configuration.
    pub config: CnnConfig,
    /// The tensors in [`TENSOR_NAMES`] order.
    pub tensors: [Vec<f32>; TENSOR_COUNT],
}

impl CnnModel {
    /// A fresh network with PyTorch's default initialisation for `Conv2d` and `Linear`
    /// (Kaiming-uniform with `a = √5`, which is `U(±1/√fan_in)`, for weights and biases).
    pub fn new<R: Rng + ?Sized>(config: CnnConfig, rng: &mut R) -> Self {
        let shapes = config.tensor_shapes();
        let tensors = std::array::from_fn(|i| {
            let bound = 1.0 / (config.fan_in(i) as f32).sqrt();
            let n: usize = shapes[i].iter().product();
            (0..n).map(|_| rng.gen_range(-bound..bound)).collect()
        });
        CnnModel { config, tensors }
    }

    /// The network's estimates for a batch of reading maps (`readings.len()` a multiple of
    /// `rows * cols`; each map row-major), one `[x, y]` per map.
    pub fn predict_batch(&self, readings: &[f32]) -> Vec<[f32; 2]> {
        let cells = self.config.cells();
        let batch = readings.len() / cells;
        let mut ws = net::Workspace::new(&self.config, batch);
        net::forward(&self.config, &self.tensors, &readings[..batch * cells], &mut ws);
        ws.outputs().chunks_exact(2).map(|y| [y[0], y[1]]).collect()
    }

    /// The network's estimate for one reading map (`rows * cols` values, row-major).
    pub fn predict(&self, reading: &[f32]) -> [f32; 2] {
        let out = self.predict_batch(&reading[..self.config.cells()]);
        out[0]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn paper_shapes_and_init_bounds() {
        let c = CnnConfig::paper();
        let shapes = c.tensor_shapes();
        assert_eq!(shapes[4], vec![128, 256]);
        assert_eq!(shapes[2], vec![16, 16, 3, 3]);
        assert_eq!(c.parameter_count(), 16 * 9 + 16 + 16 * 144 + 16 + 256 * 128 + 128 + 128 * 128 + 128 + 256 + 2);
        let m = CnnModel::new(c, &mut rand_chacha::ChaCha8Rng::seed_from_u64(3));
        for (i, t) in m.tensors.iter().enumerate() {
            let bound = 1.0 / (c.fan_in(i) as f32).sqrt();
            assert!(t.iter().all(|v| v.abs() <= bound), "tensor {} out of ±{bound}", TENSOR_NAMES[i]);
            // Roughly uniform: the largest magnitude is near the bound for the big tensors.
            if t.len() > 100 {
                let max = t.iter().fold(0.0f32, |a, v| a.max(v.abs()));
                assert!(max > 0.9 * bound);
            }
        }
        let same = CnnModel::new(c, &mut rand_chacha::ChaCha8Rng::seed_from_u64(3));
        assert_eq!(m, same, "seeded init is reproducible");
    }

    #[test]
    fn zero_sized_configs_are_refused() {
        let mut c = CnnConfig::paper();
        c.hidden_units = 0;
        assert_eq!(c.check().unwrap_err().to_string(), "CNN hidden_units is 0; accepted range is 1 or more");
    }
}
