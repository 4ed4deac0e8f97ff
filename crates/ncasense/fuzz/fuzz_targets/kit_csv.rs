//! Fuzz the reference kit's placement CSVs (`ncasense::dataset::import_kit`); the checks are `checks::check_kit_csv`, shared with the corpus replay test
//! (`tests/fuzz_corpus.rs`). Run from `crates/ncasense`: `cargo +nightly fuzz run kit_csv`.
#![no_main]

#[path = "../checks.rs"]
mod checks;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    checks::check_kit_csv(data);
});
