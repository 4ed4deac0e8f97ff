//! What one agent costs on a micro-controller: flash for the weights, RAM per agent,
//! multiply-adds per step and an estimated time per step on a Cortex-M7 (the Teensy 4.x's
//! i.MX RT1062 runs one at 600 MHz).
//!
//! Sizes are exact for the generated C reference (`nca_step`); the Rust agent crate uses
//! stack buffers sized for the largest layout it accepts, so its scratch is larger (see
//! [`Footprint::rust_scratch_bytes`]). The time is an *estimate* from a cycle model, not a
//! measurement; [`CortexM7Timing`] states every assumption.

use ncasense_agent::{MultiplyAdds, BLOCK_CELLS, FILTERS_PER_CHANNEL, MAX_CHANNELS, MAX_HIDDEN_UNITS};

use super::Precision;
use ncasense_model::NcaConfig;

/// The cycle model of a Cortex-M7 used for [`Footprint::cycles`].
///
/// Assumptions (weights and states in tightly-coupled memory or the data cache, so loads take
/// one cycle; no wait states):
/// - **f32**: the FPv5 single-precision unit issues one `VFMA.F32` per cycle; each
///   multiply-add also needs its weight loaded (the feature is reused or loaded on the second
///   issue slot of the dual-issue pipeline), so about 2 cycles per multiply-add. This needs the
///   dense loops interleaved over a few output rows to hide the FMA latency; the
///   straightforward single-accumulator loop is latency-bound and about twice as slow.
/// - **int8**: `SMLAD` does two 16-bit multiply-adds per cycle; weights are loaded four to a
///   word and widened with `SXTB16` (two instructions per four weights) and the activations are
///   widened once per call, so about 1 cycle per multiply-add (the CMSIS-NN approach).
///   The perception stays f32 (2 cycles per multiply-add).
/// - Per-value work: quantizing a perception feature (multiply, clamp, round, convert) and
///   finishing a hidden unit (dequantize, bias, ReLU, requantize) about 8 cycles each in int8;
///   bias + ReLU of an f32 hidden unit 3 cycles; adding an output to the state 4 cycles.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CortexM7Timing {
    /// Core clock in Hz.
    pub clock_hz: f64,
    /// Cycles per f32 multiply-add (perception, and both layers in f32).
    pub f32_cycles_per_mac: f64,
    /// Cycles per int8 multiply-add (both layers in int8).
    pub int8_cycles_per_mac: f64,
    /// Cycles to quantize one perception feature (int8).
    pub quantize_feature_cycles: f64,
    /// Cycles to finish one hidden unit: int8 (dequantize, bias, ReLU, requantize).
    pub int8_hidden_cycles: f64,
    /// Cycles to finish one hidden unit: f32 (bias, ReLU).
    pub f32_hidden_cycles: f64,
    /// Cycles to finish one output (dequantize or bias, add to the state).
    pub output_cycles: f64,
}

impl CortexM7Timing {
    /// The 600 MHz model described on the type.
    pub const M7_600MHZ: CortexM7Timing = CortexM7Timing {
        clock_hz: 600e6,
        f32_cycles_per_mac: 2.0,
        int8_cycles_per_mac: 1.0,
        quantize_feature_cycles: 8.0,
        int8_hidden_cycles: 8.0,
        f32_hidden_cycles: 3.0,
        output_cycles: 4.0,
    };
}

/// Cost of one agent of a model at one precision.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Footprint {
    /// The precision.
    pub precision: Precision,
    /// Flash bytes of the trained numbers (weights, biases, scales); the 27 perception filter
    /// taps (108 bytes) come on top.
    pub flash_bytes: usize,
    /// RAM for the agent's own state.
    pub state_bytes: usize,
    /// RAM for the 3x3 neighbourhood the agent steps from (its own state and the 8 neighbours'
    /// last states as received), `9 * channels` floats.
    pub block_bytes: usize,
    /// Scratch of one step in the C reference (perception, hidden activations, residuals).
    pub scratch_bytes: usize,
    /// Stack scratch of one step in the Rust agent crate (buffers sized for
    /// `MAX_CHANNELS` / `MAX_HIDDEN_UNITS`).
    pub rust_scratch_bytes: usize,
    /// Multiply-adds of the perception (f32 in both precisions), the agent crate's
    /// [`MultiplyAdds::perception`].
    pub perception_macs: usize,
    /// Multiply-adds of the two dense layers, the agent crate's [`MultiplyAdds::dense`].
    pub dense_macs: usize,
    /// Estimated cycles of one step under the cycle model.
    pub cycles: f64,
    /// Estimated microseconds of one step.
    pub micros_per_step: f64,
}

impl Footprint {
    /// RAM per agent: state, neighbourhood block and the C reference's scratch.
    pub fn ram_bytes(&self) -> usize {
        self.state_bytes + self.block_bytes + self.scratch_bytes
    }

    /// All multiply-adds of one step.
    pub fn multiply_adds(&self) -> usize {
        self.perception_macs + self.dense_macs
    }
}

/// The footprint of one agent of `config` at `precision` under `timing`.
pub fn footprint(config: &NcaConfig, precision: Precision, timing: &CortexM7Timing) -> Footprint {
    let layout = config.layout;
    let (c, pw, uw, hu) = (layout.channels(), layout.perception_width(), layout.update_width(), config.hidden_units);
    let MultiplyAdds { perception: perception_macs, dense: dense_macs } =
        MultiplyAdds::of(&layout, config.neighbourhood, hu);
    let f32_bytes = std::mem::size_of::<f32>();
    let max_pw = FILTERS_PER_CHANNEL * MAX_CHANNELS;
    let (flash_bytes, scratch_bytes, rust_scratch_bytes, cycles) = match precision {
        Precision::F32 => {
            let params = config.parameter_count();
            let scratch = f32_bytes * (pw + hu + uw);
            let rust = f32_bytes * (max_pw + MAX_HIDDEN_UNITS + MAX_CHANNELS);
            let cycles = (perception_macs + dense_macs) as f64 * timing.f32_cycles_per_mac
                + hu as f64 * timing.f32_hidden_cycles
                + uw as f64 * timing.output_cycles;
            (f32_bytes * params, scratch, rust, cycles)
        }
        Precision::Int8 => {
            let int8_weights = hu * pw + uw * hu;
            let float_numbers = pw + hu + hu + 1 + uw + uw; // input scales, w1 scales, b1, hidden scale, w2 scales, b2
            let scratch = f32_bytes * pw + pw + hu + f32_bytes * uw;
            let rust = f32_bytes * max_pw + max_pw + MAX_HIDDEN_UNITS + f32_bytes * MAX_CHANNELS;
            let cycles = perception_macs as f64 * timing.f32_cycles_per_mac
                + dense_macs as f64 * timing.int8_cycles_per_mac
                + pw as f64 * timing.quantize_feature_cycles
                + hu as f64 * timing.int8_hidden_cycles
                + uw as f64 * timing.output_cycles;
            (int8_weights + f32_bytes * float_numbers, scratch, rust, cycles)
        }
    };
    Footprint {
        precision,
        flash_bytes,
        state_bytes: f32_bytes * c,
        block_bytes: f32_bytes * BLOCK_CELLS * c,
        scratch_bytes,
        rust_scratch_bytes,
        perception_macs,
        dense_macs,
        cycles,
        micros_per_step: cycles / timing.clock_hz * 1e6,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ncasense_agent::Neighbourhood;
    use ncasense_model::quantize::{calibrate, quantize};
    use ncasense_model::NcaModel;
    use rand::SeedableRng;

    #[test]
    fn paper_model_figures() {
        let config = NcaConfig::paper_absolute();
        let t = CortexM7Timing::M7_600MHZ;
        let f = footprint(&config, Precision::F32, &t);
        assert_eq!(f.flash_bytes, 4 * 7436);
        assert_eq!((f.state_bytes, f.block_bytes), (60, 540));
        assert_eq!(f.scratch_bytes, 4 * (45 + 128 + 12));
        assert_eq!((f.perception_macs, f.dense_macs), (405, 45 * 128 + 128 * 12));
        let model = NcaModel::new(config, &mut rand_chacha::ChaCha8Rng::seed_from_u64(0));
        assert_eq!(f.multiply_adds(), model.rule().unwrap().multiply_adds(), "agrees with the agent crate");
        let q = footprint(&config, Precision::Int8, &t);
        assert!(q.flash_bytes * 3 < f.flash_bytes, "int8 is at least 3x smaller in flash");
        assert!(q.micros_per_step < f.micros_per_step);
        assert!((f.micros_per_step - f.cycles / 600.0).abs() < 1e-9);
        let manhattan = NcaConfig { neighbourhood: Neighbourhood::Manhattan, ..config };
        assert_eq!(footprint(&manhattan, Precision::F32, &t).perception_macs, 5 * 45);
    }

    #[test]
    fn int8_flash_matches_a_real_quantized_model() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let mut config = NcaConfig::paper_relative();
        config.hidden_units = 24;
        let model = NcaModel::random(config, 0.1, &mut rng);
        let calib = [vec![1.0f32; 16]];
        let ranges = calibrate(&model, 4, 4, calib.iter().map(|r| r.as_slice()), &mut rng).unwrap();
        let q = quantize(&model, &ranges).unwrap();
        assert_eq!(footprint(&config, Precision::Int8, &CortexM7Timing::M7_600MHZ).flash_bytes, q.flash_bytes());
    }
}
