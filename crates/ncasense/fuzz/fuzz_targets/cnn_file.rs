//! Fuzz a CNN baseline weight file (`baseline::io::cnn_from_bytes`); the checks are `checks::check_cnn_file`, shared with the corpus replay test
//! (`tests/fuzz_corpus.rs`). Run from `crates/ncasense`: `cargo +nightly fuzz run cnn_file`.
#![no_main]

#[path = "../checks.rs"]
mod checks;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    checks::check_cnn_file(data);
});
