//! # agent-nostd-check: proof that the agent crate builds without `std`
//!
//! A `#![no_std]` static library, as firmware would link it, that defines its own
//! `#[panic_handler]` and calls the agent crate's f32 and int8 update rules through C entry
//! points. If `ncasense-agent` or anything it depends on linked `std`, the build would fail
//! with a duplicate `panic_impl` lang item; if it used an allocator, with a missing
//! `#[global_allocator]`. CI builds it with `cargo build -p agent-nostd-check`.
#![no_std]
#![deny(missing_docs)]

use core::panic::PanicInfo;

use ncasense_agent::{
    Agent, MlpWeights, Neighbourhood, QuantizedRule, QuantizedWeights, StateBlock, StateLayout, UpdateRule, Variant,
    PAPER_ABSOLUTE_CHANNELS,
};

const C: usize = PAPER_ABSOLUTE_CHANNELS;
const LAYOUT: StateLayout = StateLayout::PAPER_ABSOLUTE;
const HIDDEN: usize = 4;
const PW: usize = LAYOUT.perception_width();
const UW: usize = LAYOUT.update_width();

static W1: [f32; HIDDEN * PW] = [0.01; HIDDEN * PW];
static B1: [f32; HIDDEN] = [0.1; HIDDEN];
static W2: [f32; UW * HIDDEN] = [0.02; UW * HIDDEN];
static B2: [f32; UW] = [0.0; UW];

static Q_INV: [f32; PW] = [1.0; PW];
static Q_W1: [i8; HIDDEN * PW] = [1; HIDDEN * PW];
static Q_W1_SCALE: [f32; HIDDEN] = [0.01; HIDDEN];
static Q_W2: [i8; UW * HIDDEN] = [2; UW * HIDDEN];
static Q_W2_SCALE: [f32; UW] = [0.01; UW];

/// One f32 agent step on `block` (`9 * 15` floats) into `out` (15 floats); returns 0 on
/// success, -1 for a null pointer or an invalid rule.
///
/// # Safety
/// `block` must point to 135 readable floats and `out` to 15 writable floats.
#[no_mangle]
pub unsafe extern "C" fn nca_check_step_f32(block: *const f32, out: *mut f32) -> i32 {
    let weights = MlpWeights { hidden_units: HIDDEN, w1: &W1, b1: &B1, w2: &W2, b2: &B2 };
    let Ok(rule) = UpdateRule::new(LAYOUT, Neighbourhood::Chebyshev, Variant::Absolute, weights) else {
        return -1;
    };
    step(rule, block, out)
}

/// One int8 agent step, as [`nca_check_step_f32`].
///
/// # Safety
/// As for [`nca_check_step_f32`].
#[no_mangle]
pub unsafe extern "C" fn nca_check_step_int8(block: *const f32, out: *mut f32) -> i32 {
    let weights = QuantizedWeights {
        hidden_units: HIDDEN,
        input_inv_scale: &Q_INV,
        w1: &Q_W1,
        w1_scale: &Q_W1_SCALE,
        b1: &B1,
        hidden_inv_scale: 10.0,
        w2: &Q_W2,
        w2_scale: &Q_W2_SCALE,
        b2: &B2,
    };
    let Ok(rule) = QuantizedRule::new(LAYOUT, Neighbourhood::Manhattan, Variant::Absolute, weights) else {
        return -1;
    };
    step(rule, block, out)
}

unsafe fn step<R: ncasense_agent::CellRule>(rule: R, block: *const f32, out: *mut f32) -> i32 {
    if block.is_null() || out.is_null() {
        return -1;
    }
    let Ok(agent) = Agent::<_, C>::new(rule) else {
        return -1;
    };
    // SAFETY: the caller guarantees 9 * C readable floats at `block`; `StateBlock<C>` is
    // `[[f32; C]; 9]`, which has the same layout.
    let block = unsafe { &*(block as *const StateBlock<C>) };
    let next = agent.update(block);
    // SAFETY: the caller guarantees C writable floats at `out`.
    unsafe { core::ptr::copy_nonoverlapping(next.as_ptr(), out, C) };
    0
}

/// Firmware has nowhere to unwind to: stop.
#[panic_handler]
fn panic(_info: &PanicInfo) -> ! {
    loop {}
}
