//! Fuzz calibration JSON (`ncasense::board::Calibration::load`); the checks are `checks::check_calibration_json`, shared with the corpus replay test
//! (`tests/fuzz_corpus.rs`). Run from `crates/ncasense`: `cargo +nightly fuzz run calibration_json`.
#![no_main]

#[path = "../checks.rs"]
mod checks;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    checks::check_calibration_json(data);
});
