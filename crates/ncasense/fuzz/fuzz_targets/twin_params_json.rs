//! Fuzz twin parameter JSON (`TwinParameters`, what `--params` reads); the checks are `checks::check_twin_params_json`, shared with the corpus replay test
//! (`tests/fuzz_corpus.rs`). Run from `crates/ncasense`: `cargo +nightly fuzz run twin_params_json`.
#![no_main]

#[path = "../checks.rs"]
mod checks;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    checks::check_twin_params_json(data);
});
