//! Firmware export: a trained model as code for the board's micro-controllers, and what it
//! costs there.
//!
//! The paper's point is that every coil computes on its own; this module hands a model to the
//! code that does. It writes
//!
//! - a self-contained **C header** ([`c_header`]): the weights as `static const` arrays, the
//!   layout as macros, and a reference implementation of one agent's update step
//!   (`nca_step`), f32 or int8, that computes exactly what the Rust agent crate computes
//!   (bit for bit when compiled without FMA contraction, e.g. `-ffp-contract=off`);
//! - a **Rust module** ([`rust_module`]) with the weights as `static` arrays and a
//!   `static WEIGHTS` of [`ncasense_agent::MlpWeights`] or [`ncasense_agent::QuantizedWeights`],
//!   ready for the `no_std` agent crate;
//! - the **footprint** ([`footprint`]): flash, RAM per agent, multiply-adds and an estimate of
//!   the time per step on a 600 MHz Cortex-M7.
#![forbid(unsafe_code)]
#![deny(missing_docs)]

use std::fmt::Write;

use ncasense_model::quantize::QuantizedModel;
use ncasense_model::{NcaConfig, NcaModel};

mod c_header;
pub mod compat;
pub mod footprint;
pub mod footprint_table;
mod rust_module;

pub use c_header::c_header;
pub use footprint::{footprint, CortexM7Timing, Footprint};
pub use footprint_table::footprint_report;
pub use rust_module::rust_module;

/// Numeric precision of exported weights.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum Precision {
    /// 32-bit floats, as trained.
    F32,
    /// int8 weights with f32 scales (see [`ncasense_agent::quant`]).
    Int8,
}

impl Precision {
    /// Lower-case name used on the command line.
    pub const fn name(self) -> &'static str {
        match self {
            Precision::F32 => "f32",
            Precision::Int8 => "int8",
        }
    }
}

/// What an export writes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum ExportFormat {
    /// A self-contained C header: weights, layout macros and a reference `nca_step`.
    CHeader,
    /// A Rust module with `static` weights for the `no_std` agent crate.
    Rust,
}

impl ExportFormat {
    /// The code of `weights` in this format; `source` names the model in its comments.
    pub fn write(self, weights: &FirmwareWeights<'_>, source: &str) -> Result<String, FirmwareError> {
        match self {
            ExportFormat::CHeader => c_header(weights, source),
            ExportFormat::Rust => rust_module(weights, source),
        }
    }
}

/// The weights to export: an f32 model or its int8 quantization.
#[derive(Clone, Copy, Debug)]
pub enum FirmwareWeights<'a> {
    /// The model as trained.
    F32(&'a NcaModel),
    /// The quantized model.
    Int8(&'a QuantizedModel),
}

impl FirmwareWeights<'_> {
    /// The model configuration.
    pub fn config(&self) -> &NcaConfig {
        match self {
            FirmwareWeights::F32(m) => &m.config,
            FirmwareWeights::Int8(q) => &q.config,
        }
    }

    /// The precision.
    pub fn precision(&self) -> Precision {
        match self {
            FirmwareWeights::F32(_) => Precision::F32,
            FirmwareWeights::Int8(_) => Precision::Int8,
        }
    }

    /// Check that the weights form a valid rule and every float is finite (a literal for NaN
    /// or infinity would not compile).
    fn check(&self) -> Result<(), FirmwareError> {
        let floats: Vec<(&'static str, &[f32])> = match self {
            FirmwareWeights::F32(m) => {
                m.rule().map_err(|e| FirmwareError::InvalidModel(e.to_string()))?;
                vec![("w1", &m.w1), ("b1", &m.b1), ("w2", &m.w2), ("b2", &m.b2)]
            }
            FirmwareWeights::Int8(q) => {
                q.rule().map_err(|e| FirmwareError::InvalidModel(e.to_string()))?;
                vec![
                    ("input_inv_scale", &q.input_inv_scale),
                    ("w1_scale", &q.w1_scale),
                    ("b1", &q.b1),
                    ("w2_scale", &q.w2_scale),
                    ("b2", &q.b2),
                ]
            }
        };
        for (tensor, values) in floats {
            if let Some((index, &value)) = values.iter().enumerate().find(|(_, v)| !v.is_finite()) {
                return Err(FirmwareError::NotFinite { tensor, index, value });
            }
        }
        if !self.config().pitch.is_finite() || !self.config().fire_rate.is_finite() {
            return Err(FirmwareError::InvalidModel("pitch and fire rate must be finite".into()));
        }
        Ok(())
    }
}

/// Why a model could not be exported.
#[derive(Debug, thiserror::Error)]
pub enum FirmwareError {
    /// The weights do not form a valid update rule.
    #[error("model cannot be exported: {0}")]
    InvalidModel(String),
    /// A weight is NaN or infinite.
    #[error("{tensor}[{index}] is {value}; exported weights must be finite")]
    NotFinite {
        /// Which tensor.
        tensor: &'static str,
        /// Index of the entry.
        index: usize,
        /// Its value.
        value: f32,
    },
}

/// An f32 literal that parses back to exactly `v` (the shortest round-trip form), without a
/// suffix; valid in Rust as is and in C with an `f` appended.
fn float_literal(v: f32) -> String {
    format!("{v:?}")
}

/// Write `values` as comma-separated items, `per_line` to a line, each line indented by
/// `indent` spaces.
fn write_items<T>(out: &mut String, values: &[T], per_line: usize, indent: usize, item: impl Fn(&T) -> String) {
    for line in values.chunks(per_line) {
        out.push_str(&" ".repeat(indent));
        let items: Vec<String> = line.iter().map(&item).collect();
        let _ = writeln!(out, "{},", items.join(", "));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn float_literals_round_trip() {
        for v in [0.1f32, -1.0e-7, 1.0, 3.0e20, -0.0, 37.5, f32::MIN_POSITIVE, 123456.79] {
            let s = float_literal(v);
            assert_eq!(s.parse::<f32>().unwrap().to_bits(), v.to_bits(), "{s}");
            assert!(s.contains('.') || s.contains('e'), "{s} reads as a float literal");
        }
    }
}
