//! Fuzz the streaming frame decoder: any byte string, fed in chunks whose sizes come from the
//! input itself, in every wire mode, must never panic, and the counters must stay consistent.
//! Run with `cargo +nightly fuzz run frame_decoder` from `crates/ncasense`.
#![no_main]

use libfuzzer_sys::fuzz_target;
use ncasense::device::{FrameDecoder, WireMode};

fuzz_target!(|data: &[u8]| {
    let Some((&selector, bytes)) = data.split_first() else { return };
    let mode = [WireMode::Auto, WireMode::Binary, WireMode::Csv][selector as usize % 3];
    let chunk = 1 + (selector as usize >> 2);
    let mut decoder = FrameDecoder::new(mode);
    if selector & 0x80 != 0 {
        decoder = decoder.expect_channels(16);
    }
    let mut frames = 0u64;
    for piece in bytes.chunks(chunk) {
        frames += decoder.decode(piece).len() as u64;
    }
    let stats = decoder.stats();
    assert_eq!(stats.frames, frames);
    assert_eq!(stats.bytes, bytes.len() as u64);
    for frame in decoder.decode(&[0, b'\n']) {
        assert!(!frame.channels.is_empty());
    }
});
