//! Fuzz a training arrays JSON file (`dataset::load::load_training_arrays`, what `train --data FILE` reads); the checks are `checks::check_training_arrays`, shared with the corpus replay test
//! (`tests/fuzz_corpus.rs`). Run from `crates/ncasense`: `cargo +nightly fuzz run training_arrays`.
#![no_main]

#[path = "../checks.rs"]
mod checks;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    checks::check_training_arrays(data);
});
