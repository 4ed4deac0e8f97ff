//! Fuzz the streaming frame decoder of the wire protocol (any bytes, chunked, every wire mode); the checks are `checks::check_frame_decoder`, shared with the corpus replay test
//! (`tests/fuzz_corpus.rs`). Run from `crates/ncasense`: `cargo +nightly fuzz run frame_decoder`.
#![no_main]

#[path = "../checks.rs"]
mod checks;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    checks::check_frame_decoder(data);
});
