//! Fuzz photos, PNG or JPEG (`ncasense::vision::label::load_image`, then marker detection); the checks are `checks::check_vision_image`, shared with the corpus replay test
//! (`tests/fuzz_corpus.rs`). Run from `crates/ncasense`: `cargo +nightly fuzz run vision_image`.
#![no_main]

#[path = "../checks.rs"]
mod checks;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    checks::check_vision_image(data);
});
