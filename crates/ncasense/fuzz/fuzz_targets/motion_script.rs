//! Fuzz a motion script (`MotionScript::from_json_str`, what `device simulate --script` reads); the checks are `checks::check_motion_script`, shared with the corpus replay test
//! (`tests/fuzz_corpus.rs`). Run from `crates/ncasense`: `cargo +nightly fuzz run motion_script`.
#![no_main]

#[path = "../checks.rs"]
mod checks;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    checks::check_motion_script(data);
});
