//! The C header: layout macros, weights as `static const` arrays and a reference `nca_step`
//! that mirrors the Rust agent crate operation for operation.

use std::fmt::Write;

use ncasense_agent::{Neighbourhood, Variant};

use super::{float_literal, write_items, FirmwareError, FirmwareWeights};

fn c_float(v: &f32) -> String {
    format!("{}f", float_literal(*v))
}

fn float_array(out: &mut String, name: &str, len_macro: &str, values: &[f32]) {
    let _ = writeln!(out, "static const float {name}[{len_macro}] = {{");
    write_items(out, values, 8, 4, c_float);
    out.push_str("};\n");
}

fn int8_array(out: &mut String, name: &str, len_macro: &str, values: &[i8]) {
    let _ = writeln!(out, "static const int8_t {name}[{len_macro}] = {{");
    write_items(out, values, 16, 4, |v| v.to_string());
    out.push_str("};\n");
}

/// The perception and the shared helpers (identical for both precisions).
const PERCEIVE: &str = r#"
/* Output k of the MLP is added to state channel NCA_UPDATE_TARGET(k): outputs 0..E to the
   estimate, the rest to the hidden channels. */
#define NCA_UPDATE_TARGET(k) \
    ((k) < NCA_ESTIMATE ? (k) : NCA_ESTIMATE + NCA_CONSTANTS + NCA_SENSOR + ((k) - NCA_ESTIMATE))

/* Perception: block is the 3x3 neighbourhood, row-major over (dy, dx) in -1..1, each cell
   NCA_CHANNELS floats (zeros for absent neighbours); out[3c + f] is filter f (identity,
   Sobel-x, Sobel-y) applied to channel c. */
static inline void nca_perceive(const float *block, float *out) {
    int i, dy, dx, c;
    for (i = 0; i < NCA_PERCEPTION_WIDTH; i++) out[i] = 0.0f;
    for (dy = 0; dy < 3; dy++) {
        for (dx = 0; dx < 3; dx++) {
            const float ki = nca_kernels[0][dy][dx], kx = nca_kernels[1][dy][dx], ky = nca_kernels[2][dy][dx];
            const float *cell = block + (dy * 3 + dx) * NCA_CHANNELS;
            if (ki == 0.0f && kx == 0.0f && ky == 0.0f) continue;
            for (c = 0; c < NCA_CHANNELS; c++) {
                const float s = cell[c];
                out[3 * c] += ki * s;
                out[3 * c + 1] += kx * s;
                out[3 * c + 2] += ky * s;
            }
        }
    }
}

/* Whether the centre cell updates when it fires (the relative variant needs contact). */
static inline int nca_is_active(const float *centre) {
#if NCA_VARIANT_RELATIVE
    return centre[NCA_ESTIMATE + NCA_CONSTANTS] > 0.0f;
#else
    (void)centre;
    return 1;
#endif
}
"#;

const STEP_F32: &str = r#"
/* One firing: out (NCA_CHANNELS floats) becomes the centre state of block plus the residual
   on the estimate and hidden channels. */
static inline void nca_step(const float *block, float *out) {
    float features[NCA_PERCEPTION_WIDTH];
    float hidden[NCA_HIDDEN_UNITS];
    const float *centre = block + 4 * NCA_CHANNELS;
    int i, j, k;
    for (i = 0; i < NCA_CHANNELS; i++) out[i] = centre[i];
    if (!nca_is_active(centre)) return;
    nca_perceive(block, features);
    for (j = 0; j < NCA_HIDDEN_UNITS; j++) {
        const float *row = nca_w1 + j * NCA_PERCEPTION_WIDTH;
        float acc = nca_b1[j];
        for (i = 0; i < NCA_PERCEPTION_WIDTH; i++) acc += row[i] * features[i];
        hidden[j] = acc > 0.0f ? acc : 0.0f;
    }
    for (k = 0; k < NCA_UPDATE_WIDTH; k++) {
        const float *row = nca_w2 + k * NCA_HIDDEN_UNITS;
        float acc = nca_b2[k];
        for (j = 0; j < NCA_HIDDEN_UNITS; j++) acc += row[j] * hidden[j];
        out[NCA_UPDATE_TARGET(k)] += acc;
    }
}
"#;

const STEP_INT8: &str = r#"
/* Clamp v to lo..hi (NaN becomes lo) and round half away from zero. */
static inline int32_t nca_round_clamped(float v, float lo, float hi) {
    if (v >= lo) {
        if (v > hi) v = hi;
    } else {
        v = lo;
    }
    return v >= 0.0f ? (int32_t)(v + 0.5f) : (int32_t)(v - 0.5f);
}

/* One firing with the int8 MLP: perception in float, features to int8 with one scale per
   feature, layer 1 in int32, hidden activations to uint8, layer 2 in int32, residual added in
   float. */
static inline void nca_step(const float *block, float *out) {
    float features[NCA_PERCEPTION_WIDTH];
    int8_t q[NCA_PERCEPTION_WIDTH];
    uint8_t hidden[NCA_HIDDEN_UNITS];
    const float *centre = block + 4 * NCA_CHANNELS;
    int i, j, k;
    for (i = 0; i < NCA_CHANNELS; i++) out[i] = centre[i];
    if (!nca_is_active(centre)) return;
    nca_perceive(block, features);
    for (i = 0; i < NCA_PERCEPTION_WIDTH; i++) {
        q[i] = (int8_t)nca_round_clamped(features[i] * nca_input_inv_scale[i], -127.0f, 127.0f);
    }
    for (j = 0; j < NCA_HIDDEN_UNITS; j++) {
        const int8_t *row = nca_w1 + j * NCA_PERCEPTION_WIDTH;
        int32_t acc = 0;
        float h;
        for (i = 0; i < NCA_PERCEPTION_WIDTH; i++) acc += (int32_t)row[i] * (int32_t)q[i];
        h = (float)acc * nca_w1_scale[j] + nca_b1[j];
        h = h > 0.0f ? h : 0.0f;
        hidden[j] = (uint8_t)nca_round_clamped(h * NCA_HIDDEN_INV_SCALE, 0.0f, 255.0f);
    }
    for (k = 0; k < NCA_UPDATE_WIDTH; k++) {
        const int8_t *row = nca_w2 + k * NCA_HIDDEN_UNITS;
        int32_t acc = 0;
        for (j = 0; j < NCA_HIDDEN_UNITS; j++) acc += (int32_t)row[j] * (int32_t)hidden[j];
        out[NCA_UPDATE_TARGET(k)] += (float)acc * nca_w2_scale[k] + nca_b2[k];
    }
}
"#;

/// The C header for `weights`; `source` (e.g. the model file's name) is recorded in its
/// opening comment.
pub fn c_header(weights: &FirmwareWeights<'_>, source: &str) -> Result<String, FirmwareError> {
    weights.check()?;
    let config = weights.config();
    let layout = config.layout;
    let precision = weights.precision().name();
    let mut out = String::new();
    let source = source.replace("*/", "* /");
    let _ = write!(
        out,
        "/* Generated by `ncasense export --format c-header --precision {precision}` from {source}.
 * The NCA agent's update rule (ncasense, SPEC section 3) for one sensing cell. Do not edit.
 *
 * State of one agent: NCA_CHANNELS floats, in this order: estimate (NCA_ESTIMATE), constants
 * (NCA_CONSTANTS: the cell's own position), sensor reading (NCA_SENSOR), hidden (NCA_HIDDEN).
 * Call nca_step(block, out) when the agent fires; block is its 3x3 neighbourhood (9 states,
 * row-major, its own in the middle, zeros for absent neighbours).
 *
 * Weights are row-major [out][in] as PyTorch stores them. Compile with -ffp-contract=off
 * (no fused multiply-add) to match the Rust agent crate bit for bit.
 */
#ifndef NCA_MODEL_H
#define NCA_MODEL_H

#include <stdint.h>

#define NCA_PRECISION_{upper} 1
#define NCA_ESTIMATE {e}
#define NCA_CONSTANTS {k}
#define NCA_SENSOR {s}
#define NCA_HIDDEN {h}
#define NCA_CHANNELS {c}
#define NCA_PERCEPTION_WIDTH {pw}
#define NCA_UPDATE_WIDTH {uw}
#define NCA_HIDDEN_UNITS {hu}
#define NCA_NEIGHBOURHOOD_CHEBYSHEV {cheb}
#define NCA_NEIGHBOURHOOD_MANHATTAN {manh}
#define NCA_VARIANT_ABSOLUTE {abs}
#define NCA_VARIANT_RELATIVE {rel}
/* Board pitch in the estimate's units (mm for the absolute variant, tiles for the relative). */
#define NCA_PITCH {pitch}f
/* Probability that an agent fires on a step, and steps per run [min, max). */
#define NCA_FIRE_RATE {fire}f
#define NCA_STEPS_MIN {smin}
#define NCA_STEPS_MAX {smax}
",
        upper = precision.to_uppercase(),
        e = layout.estimate,
        k = layout.constants,
        s = layout.sensor,
        h = layout.hidden,
        c = layout.channels(),
        pw = layout.perception_width(),
        uw = layout.update_width(),
        hu = config.hidden_units,
        cheb = u8::from(config.neighbourhood == Neighbourhood::Chebyshev),
        manh = u8::from(config.neighbourhood == Neighbourhood::Manhattan),
        abs = u8::from(config.variant == Variant::Absolute),
        rel = u8::from(config.variant == Variant::Relative),
        pitch = float_literal(config.pitch),
        fire = float_literal(config.fire_rate),
        smin = config.steps.min,
        smax = config.steps.max,
    );
    if let FirmwareWeights::Int8(q) = weights {
        let _ = writeln!(
            out,
            "/* int8 scheme: q_i = round(x_i * nca_input_inv_scale[i]) in -127..127; hidden activations
   p_j = round(h_j * NCA_HIDDEN_INV_SCALE) in 0..255; sums in int32. */
#define NCA_HIDDEN_INV_SCALE {}f",
            float_literal(q.hidden_inv_scale)
        );
    }
    out.push_str("\n/* The fixed perception filters [identity, Sobel-x, Sobel-y][dy + 1][dx + 1], masked by the neighbourhood. */\nstatic const float nca_kernels[3][3][3] = {\n");
    for k in config.neighbourhood.kernels() {
        let rows: Vec<String> =
            k.iter().map(|r| format!("{{{}}}", r.iter().map(c_float).collect::<Vec<_>>().join(", "))).collect();
        let _ = writeln!(out, "    {{{}}},", rows.join(", "));
    }
    out.push_str("};\n\n");
    match weights {
        FirmwareWeights::F32(m) => {
            float_array(&mut out, "nca_w1", "NCA_HIDDEN_UNITS * NCA_PERCEPTION_WIDTH", &m.w1);
            float_array(&mut out, "nca_b1", "NCA_HIDDEN_UNITS", &m.b1);
            float_array(&mut out, "nca_w2", "NCA_UPDATE_WIDTH * NCA_HIDDEN_UNITS", &m.w2);
            float_array(&mut out, "nca_b2", "NCA_UPDATE_WIDTH", &m.b2);
            out.push_str(PERCEIVE);
            out.push_str(STEP_F32);
        }
        FirmwareWeights::Int8(q) => {
            float_array(&mut out, "nca_input_inv_scale", "NCA_PERCEPTION_WIDTH", &q.input_inv_scale);
            int8_array(&mut out, "nca_w1", "NCA_HIDDEN_UNITS * NCA_PERCEPTION_WIDTH", &q.w1);
            float_array(&mut out, "nca_w1_scale", "NCA_HIDDEN_UNITS", &q.w1_scale);
            float_array(&mut out, "nca_b1", "NCA_HIDDEN_UNITS", &q.b1);
            int8_array(&mut out, "nca_w2", "NCA_UPDATE_WIDTH * NCA_HIDDEN_UNITS", &q.w2);
            float_array(&mut out, "nca_w2_scale", "NCA_UPDATE_WIDTH", &q.w2_scale);
            float_array(&mut out, "nca_b2", "NCA_UPDATE_WIDTH", &q.b2);
            out.push_str(PERCEIVE);
            out.push_str(STEP_INT8);
        }
    }
    out.push_str("\n#endif /* NCA_MODEL_H */\n");
    Ok(out)
}
