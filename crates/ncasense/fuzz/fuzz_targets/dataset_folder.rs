//! Fuzz data-set folders (`dataset.json` + `samples.csv`, `Dataset::load`); the checks are `checks::check_dataset_folder`, shared with the corpus replay test
//! (`tests/fuzz_corpus.rs`). Run from `crates/ncasense`: `cargo +nightly fuzz run dataset_folder`.
#![no_main]

#[path = "../checks.rs"]
mod checks;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    checks::check_dataset_folder(data);
});
