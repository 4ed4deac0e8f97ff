//! Property tests of the wire protocol: encode then decode is the identity, no byte string makes
//! the decoder panic, and a stream with 10 % corrupted frames still yields every good frame.

use ldc1614::ChannelReading;
use ncasense::device::protocol::{encode_csv_line, encode_frame, Frame};
use ncasense::device::{FrameDecoder, WireMode};
use proptest::prelude::*;
use rand::{Rng, SeedableRng};

fn frame_strategy() -> impl Strategy<Value = Frame> {
    (any::<u32>(), any::<u32>(), prop::collection::vec(any::<u32>(), 1..=40)).prop_map(|(sequence, t, words)| Frame {
        sequence,
        timestamp_us: t,
        channels: words.into_iter().map(ChannelReading::from_word).collect(),
    })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    #[test]
    fn binary_encode_decode_is_identity(frames in prop::collection::vec(frame_strategy(), 1..8)) {
        let mut bytes = Vec::new();
        for f in &frames {
            encode_frame(f, &mut bytes).unwrap();
        }
        let mut d = FrameDecoder::new(WireMode::Binary);
        prop_assert_eq!(d.decode(&bytes), frames.clone());
        let s = d.stats();
        prop_assert_eq!(s.crc_errors + s.malformed, 0);
        // The same through auto-detection, fed in arbitrary chunk sizes.
        let mut d = FrameDecoder::new(WireMode::Auto);
        let mut got = Vec::new();
        for chunk in bytes.chunks(7) {
            got.extend(d.decode(chunk));
        }
        prop_assert_eq!(got, frames);
    }

    #[test]
    fn csv_encode_decode_is_identity(frames in prop::collection::vec(frame_strategy(), 1..8)) {
        let text: String = frames.iter().map(encode_csv_line).collect();
        let mut d = FrameDecoder::new(WireMode::Auto);
        prop_assert_eq!(d.decode(text.as_bytes()), frames);
        prop_assert_eq!(d.detected_mode(), Some(WireMode::Csv));
    }

    #[test]
    fn arbitrary_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..4096), mode in 0usize..3) {
        let mode = [WireMode::Auto, WireMode::Binary, WireMode::Csv][mode];
        let mut d = FrameDecoder::new(mode).expect_channels(16);
        let frames = d.decode(&bytes);
        let s = d.stats();
        prop_assert_eq!(s.frames, frames.len() as u64);
        prop_assert_eq!(s.bytes, bytes.len() as u64);
    }

    #[test]
    fn garbage_between_frames_loses_no_good_frame(
        frames in prop::collection::vec(frame_strategy(), 1..6),
        garbage in prop::collection::vec(prop::collection::vec(any::<u8>(), 0..64), 6),
    ) {
        let mut bytes = Vec::new();
        for (f, g) in frames.iter().zip(&garbage) {
            bytes.extend_from_slice(g);
            bytes.push(0); // garbage ends at a delimiter the sender writes before each frame
            encode_frame(f, &mut bytes).unwrap();
        }
        let mut d = FrameDecoder::new(WireMode::Binary);
        let got = d.decode(&bytes);
        // A garbage run can by chance be a valid frame only with a matching CRC-32: require
        // that every sent frame arrives, in order.
        let mut it = got.iter();
        for f in &frames {
            prop_assert!(it.any(|g| g == f), "frame {} lost", f.sequence);
        }
    }
}

fn board_frame(seq: u32, rng: &mut impl Rng) -> Frame {
    Frame {
        sequence: seq,
        timestamp_us: seq.wrapping_mul(50_000),
        channels: (0..16).map(|_| ChannelReading::from_word(rng.gen_range(0x0100_0000..0x0200_0000))).collect(),
    }
}

#[test]
fn ten_percent_corrupted_frames_still_yield_every_good_frame() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let n = 2000;
    let mut bytes = Vec::new();
    let mut good = Vec::new();
    let mut corrupted = 0u64;
    for seq in 0..n {
        let f = board_frame(seq, &mut rng);
        let mut wire = Vec::new();
        encode_frame(&f, &mut wire).unwrap();
        if seq > 0 && seq < n - 1 && rng.gen_bool(0.1) {
            corrupted += 1;
            // One of: flip bits, drop bytes, insert bytes (zeros included), truncate.
            let body = wire.len() - 1;
            match rng.gen_range(0..4) {
                0 => {
                    for _ in 0..rng.gen_range(1..4) {
                        let i = rng.gen_range(0..body);
                        wire[i] ^= 1 << rng.gen_range(0..8);
                    }
                }
                1 => {
                    let i = rng.gen_range(0..body);
                    wire.drain(i..(i + rng.gen_range(1..5)).min(body));
                }
                2 => {
                    let i = rng.gen_range(0..body);
                    let junk: Vec<u8> = (0..rng.gen_range(1..8)).map(|_| rng.gen()).collect();
                    wire.splice(i..i, junk);
                }
                _ => {
                    wire.truncate(rng.gen_range(1..body));
                    wire.push(0);
                }
            }
        } else {
            good.push(f);
        }
        bytes.extend(wire);
    }
    let mut d = FrameDecoder::new(WireMode::Auto).expect_channels(16);
    let mut got = Vec::new();
    for chunk in bytes.chunks(61) {
        got.extend(d.decode(chunk));
    }
    assert_eq!(got, good, "every uncorrupted frame, in order, and nothing else");
    let s = d.stats();
    assert!(corrupted > 150 && corrupted < 250, "{corrupted}");
    // A corrupted frame can split into several bad blocks (an inserted zero) but never
    // vanishes without a count.
    assert!(s.crc_errors + s.malformed >= corrupted, "{s:?}");
    assert!(s.crc_errors > 0 && s.malformed > 0, "{s:?}");
    assert_eq!(s.frames_missed, corrupted, "{s:?}");
    assert!(s.resyncs > 0 && s.resyncs <= corrupted);
}
