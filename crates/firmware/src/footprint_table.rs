//! The footprint table of `ncasense export --footprint`: flash, RAM per agent, multiply-adds
//! and the estimated time per step on a Cortex-M7, for f32 and int8, with the cycle model's
//! assumptions spelled out.

use ncasense_model::NcaConfig;

use crate::{footprint, CortexM7Timing, Footprint, Precision};

fn bytes(n: usize) -> String {
    format!("{n} B")
}

/// The footprint table for f32 and int8 with the cycle model's assumptions.
pub fn footprint_report(config: &NcaConfig, what: &str) -> String {
    let t = CortexM7Timing::M7_600MHZ;
    let f = footprint(config, Precision::F32, &t);
    let q = footprint(config, Precision::Int8, &t);
    let l = config.layout;
    let mut s = format!(
        "Footprint of one agent: {what}\n  layout E{} / constants {} / sensor {} / hidden {} ({} channels), {} hidden units, {}, {}\n\n",
        l.estimate,
        l.constants,
        l.sensor,
        l.hidden,
        l.channels(),
        config.hidden_units,
        config.neighbourhood.name(),
        config.variant.name()
    );
    type Row = (&'static str, fn(&Footprint) -> String);
    let rows: [Row; 11] = [
        ("flash: weights, biases, scales", |x| bytes(x.flash_bytes)),
        ("RAM per agent (C reference)", |x| bytes(x.ram_bytes())),
        ("  own state", |x| bytes(x.state_bytes)),
        ("  3x3 neighbourhood block", |x| bytes(x.block_bytes)),
        ("  scratch of one step", |x| bytes(x.scratch_bytes)),
        ("  (Rust agent crate stack scratch)", |x| bytes(x.rust_scratch_bytes)),
        ("multiply-adds per step", |x| x.multiply_adds().to_string()),
        ("  perception (f32)", |x| x.perception_macs.to_string()),
        ("  dense layers", |x| x.dense_macs.to_string()),
        ("est. cycles per step", |x| format!("{:.0}", x.cycles)),
        ("est. time per step, 600 MHz M7", |x| format!("{:.1} us", x.micros_per_step)),
    ];
    s.push_str(&format!("  {:<38} {:>10} {:>10}\n", "", "f32", "int8"));
    for (name, value) in rows {
        s.push_str(&format!("  {:<38} {:>10} {:>10}\n", name, value(&f), value(&q)));
    }
    let steps = config.steps.max.saturating_sub(1).max(config.steps.min);
    s.push_str(&format!(
        "  {:<38} {:>10} {:>10}\n",
        format!("est. time per estimate ({steps} steps)"),
        format!("{:.2} ms", f.micros_per_step * steps as f64 / 1e3),
        format!("{:.2} ms", q.micros_per_step * steps as f64 / 1e3)
    ));
    s.push_str(&format!(
        "\nCycle model (an estimate, not a measurement): Cortex-M7 at {:.0} MHz, weights in TCM or cache (1-cycle loads).\n\
         f32: one VFMA.F32 per cycle plus the weight load, {} cycles per multiply-add (dense loops interleaved over\n\
         several rows to hide the FMA latency; a naive single-accumulator loop is about 2x slower).\n\
         int8: SMLAD does two 16-bit multiply-adds per cycle; unpacking int8 weights with SXTB16 and the loads bring it\n\
         to {} cycle per multiply-add; perception stays f32; {} cycles to quantize each feature, {} to finish each\n\
         hidden unit, {} per output.\n",
        t.clock_hz / 1e6,
        t.f32_cycles_per_mac,
        t.int8_cycles_per_mac,
        t.quantize_feature_cycles,
        t.int8_hidden_cycles,
        t.output_cycles
    ));
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_paper_table_states_both_precisions_and_the_model() {
        let t = footprint_report(&NcaConfig::paper_absolute(), "the paper's configuration");
        assert!(t.starts_with("Footprint of one agent: the paper's configuration\n"), "{t}");
        let f = footprint(&NcaConfig::paper_absolute(), Precision::F32, &CortexM7Timing::M7_600MHZ);
        let flash = t.lines().find(|l| l.contains("flash: weights")).unwrap();
        assert!(flash.contains(&format!("{} B", f.flash_bytes)), "{flash}");
        assert!(t.contains("est. time per estimate (29 steps)"), "{t}");
        assert!(t.contains("an estimate, not a measurement"), "{t}");
    }
}
