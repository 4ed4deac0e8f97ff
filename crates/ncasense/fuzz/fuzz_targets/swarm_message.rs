//! Fuzz the swarm's state message decoder (`ncasense_swarm::StateMessage::decode`); the checks are `checks::check_swarm_message`, shared with the corpus replay test
//! (`tests/fuzz_corpus.rs`). Run from `crates/ncasense`: `cargo +nightly fuzz run swarm_message`.
#![no_main]

#[path = "../checks.rs"]
mod checks;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    checks::check_swarm_message(data);
});
