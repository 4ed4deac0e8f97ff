//! Fuzz user object JSON (`ObjectShape::from_json_str`, what `--objects` reads); the checks are `checks::check_objects_json`, shared with the corpus replay test
//! (`tests/fuzz_corpus.rs`). Run from `crates/ncasense`: `cargo +nightly fuzz run objects_json`.
#![no_main]

#[path = "../checks.rs"]
mod checks;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    checks::check_objects_json(data);
});
