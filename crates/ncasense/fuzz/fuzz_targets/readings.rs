//! Fuzz readings text (`ncasense::model::readings::parse_readings`); the checks are `checks::check_readings`, shared with the corpus replay test
//! (`tests/fuzz_corpus.rs`). Run from `crates/ncasense`: `cargo +nightly fuzz run readings`.
#![no_main]

#[path = "../checks.rs"]
mod checks;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    checks::check_readings(data);
});
