//! Fuzz indentation records CSV (`board::calibration::read_records_csv`); the checks are `checks::check_calibration_records`, shared with the corpus replay test
//! (`tests/fuzz_corpus.rs`). Run from `crates/ncasense`: `cargo +nightly fuzz run calibration_records`.
#![no_main]

#[path = "../checks.rs"]
mod checks;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    checks::check_calibration_records(data);
});
