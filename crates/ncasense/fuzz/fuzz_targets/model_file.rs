//! Fuzz safetensors weight files (`ncasense::model::io::from_bytes`); the checks are `checks::check_model_file`, shared with the corpus replay test
//! (`tests/fuzz_corpus.rs`). Run from `crates/ncasense`: `cargo +nightly fuzz run model_file`.
#![no_main]

#[path = "../checks.rs"]
mod checks;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    checks::check_model_file(data);
});
