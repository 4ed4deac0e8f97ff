//! The wire protocol from the board's micro-controller to the host (docs/wire-protocol.md is
//! the full specification, written for firmware authors).
//!
//! A [`Frame`] is one scan of the board: a sequence number, a time stamp, and per channel the
//! LDC1614's 32-bit data word (4 error flags and the 28-bit code). It travels in one of two
//! forms:
//!
//! - **binary**: a little-endian payload (`version, sequence, timestamp_us, channel count,
//!   words..., CRC-32`) byte-stuffed with COBS and terminated by 0x00, so a receiver
//!   resynchronises at the next 0x00 after any garbage ([`encode_frame`], [`parse_payload`]);
//! - **CSV**: one text line `seq,timestamp_us,word0,...,wordN-1` in decimal, for quick
//!   sketches ([`encode_csv_line`], [`parse_csv_line`]).

use ldc1614::ChannelReading;

use super::cobs::{self, CobsError};
use super::crc::crc32;

/// The protocol version carried in the first payload byte.
pub const PROTOCOL_VERSION: u8 = 1;
/// Bytes before the channel words: version (1), sequence (4), timestamp (4), channel count (1).
pub const HEADER_LEN: usize = 10;
/// Bytes per channel word.
pub const WORD_LEN: usize = 4;
/// Bytes of the trailing CRC-32.
pub const CRC_LEN: usize = 4;
/// The most channels a frame can carry (the count is one byte; zero is not allowed).
pub const MAX_CHANNELS: usize = 255;
/// The board's channel count (4 x 4 coils, 4 LDC1614s).
pub const BOARD_CHANNELS: usize = 16;

/// The payload length of a frame with `channels` channels.
pub const fn payload_len(channels: usize) -> usize {
    HEADER_LEN + WORD_LEN * channels + CRC_LEN
}

/// The longest COBS block a valid frame can produce (without delimiter).
pub fn max_encoded_len() -> usize {
    cobs::max_encoded_len(payload_len(MAX_CHANNELS))
}

/// One scan of the board as it travels on the wire.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Frame {
    /// Incremented by one per frame by the sender (wraps at 2^32); gaps reveal lost frames.
    pub sequence: u32,
    /// The sender's clock at the scan, microseconds (wraps at 2^32, about 71.6 minutes).
    pub timestamp_us: u32,
    /// One reading per channel, board coils in row-major order.
    pub channels: Vec<ChannelReading>,
}

/// Why bytes are not a valid frame.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum FrameError {
    /// The COBS block is malformed.
    #[error("bad byte stuffing: {0}")]
    Cobs(#[from] CobsError),
    /// The block exceeds the longest valid frame; the rest up to the next 0x00 was dropped.
    #[error("frame longer than {max} bytes without a delimiter")]
    TooLong {
        /// The accepted maximum.
        max: usize,
    },
    /// Fewer bytes than a header and a CRC.
    #[error("payload of {len} bytes is shorter than the {min} of an empty frame")]
    TooShort {
        /// The payload length.
        len: usize,
        /// The minimum.
        min: usize,
    },
    /// An unknown protocol version.
    #[error("protocol version {found}; accepted: {PROTOCOL_VERSION}")]
    Version {
        /// The version byte.
        found: u8,
    },
    /// The channel count is zero, or the payload length does not match it.
    #[error("channel count {channels} needs a {expected}-byte payload, got {len}")]
    Length {
        /// The channel count byte.
        channels: usize,
        /// The length it implies.
        expected: usize,
        /// The actual length.
        len: usize,
    },
    /// The channel count differs from the one the receiver expects.
    #[error("frame has {found} channels; expected {expected}")]
    ChannelCount {
        /// Channels in the frame.
        found: usize,
        /// Channels expected.
        expected: usize,
    },
    /// The CRC does not match: the frame was corrupted in transit.
    #[error("CRC mismatch: received {received:#010x}, computed {computed:#010x}")]
    Crc {
        /// The CRC in the frame.
        received: u32,
        /// The CRC of the bytes received.
        computed: u32,
    },
    /// A CSV line that does not parse.
    #[error("CSV line: field {field}: {reason}")]
    Csv {
        /// 0-based field index (0 = sequence, 1 = timestamp, 2.. = channel words).
        field: usize,
        /// What is wrong.
        reason: String,
    },
}

impl FrameError {
    /// Whether this is a CRC mismatch (counted apart from other malformed frames).
    pub fn is_crc(&self) -> bool {
        matches!(self, FrameError::Crc { .. })
    }
}

/// Write the unstuffed payload of `frame` (header, words, CRC) to `out`.
///
/// # Errors
/// [`FrameError::Length`] when the frame has no channel or more than [`MAX_CHANNELS`].
pub fn encode_payload(frame: &Frame, out: &mut Vec<u8>) -> Result<(), FrameError> {
    let n = frame.channels.len();
    if n == 0 || n > MAX_CHANNELS {
        return Err(FrameError::Length { channels: n, expected: payload_len(n), len: 0 });
    }
    let start = out.len();
    out.push(PROTOCOL_VERSION);
    out.extend_from_slice(&frame.sequence.to_le_bytes());
    out.extend_from_slice(&frame.timestamp_us.to_le_bytes());
    out.push(n as u8);
    for r in &frame.channels {
        out.extend_from_slice(&r.to_word().to_le_bytes());
    }
    let crc = crc32(&out[start..]);
    out.extend_from_slice(&crc.to_le_bytes());
    Ok(())
}

/// Append the complete wire form of `frame` to `out`: the COBS-stuffed payload and the 0x00
/// delimiter.
pub fn encode_frame(frame: &Frame, out: &mut Vec<u8>) -> Result<(), FrameError> {
    let mut payload = Vec::with_capacity(payload_len(frame.channels.len()));
    encode_payload(frame, &mut payload)?;
    cobs::encode_into(&payload, out);
    out.push(0);
    Ok(())
}

fn le32(b: &[u8]) -> u32 {
    u32::from_le_bytes([b[0], b[1], b[2], b[3]])
}

/// Parse an unstuffed payload (what COBS decoding of one block yields). The CRC is checked
/// last, after the structure, so a CRC error means "well formed but corrupted".
pub fn parse_payload(payload: &[u8]) -> Result<Frame, FrameError> {
    let min = payload_len(0);
    if payload.len() < min {
        return Err(FrameError::TooShort { len: payload.len(), min });
    }
    if payload[0] != PROTOCOL_VERSION {
        return Err(FrameError::Version { found: payload[0] });
    }
    let n = payload[HEADER_LEN - 1] as usize;
    if n == 0 || payload.len() != payload_len(n) {
        return Err(FrameError::Length { channels: n, expected: payload_len(n), len: payload.len() });
    }
    let body = payload.len() - CRC_LEN;
    let received = le32(&payload[body..]);
    let computed = crc32(&payload[..body]);
    if received != computed {
        return Err(FrameError::Crc { received, computed });
    }
    let channels =
        payload[HEADER_LEN..body].chunks_exact(WORD_LEN).map(|w| ChannelReading::from_word(le32(w))).collect();
    Ok(Frame { sequence: le32(&payload[1..5]), timestamp_us: le32(&payload[5..9]), channels })
}

/// Decode one COBS block (without its delimiter) into a frame.
pub fn decode_block(block: &[u8]) -> Result<Frame, FrameError> {
    let payload = cobs::decode(block)?;
    parse_payload(&payload)
}

/// The CSV form of a frame: `seq,timestamp_us,word0,...` in decimal, ending in `\n`. Each word
/// is the LDC1614 data word (flags in bits 31..28, code in bits 27..0), so a sketch that prints
/// plain codes writes flag-free words.
pub fn encode_csv_line(frame: &Frame) -> String {
    let mut s = format!("{},{}", frame.sequence, frame.timestamp_us);
    for r in &frame.channels {
        s.push(',');
        s.push_str(&r.to_word().to_string());
    }
    s.push('\n');
    s
}

/// The header line a CSV sender may print first: `seq,timestamp_us,code0,...`.
pub fn csv_header(channels: usize) -> String {
    let mut s = String::from("seq,timestamp_us");
    for i in 0..channels {
        s.push_str(&format!(",code{i}"));
    }
    s.push('\n');
    s
}

/// Parse one CSV line (without or with its `\r\n`/`\n`). Returns `Ok(None)` for lines that
/// carry no frame: empty lines, comments starting with `#`, and header lines (every field
/// starts with a letter).
pub fn parse_csv_line(line: &str) -> Result<Option<Frame>, FrameError> {
    let line = line.trim_end_matches(['\r', '\n']).trim();
    if line.is_empty() || line.starts_with('#') {
        return Ok(None);
    }
    let fields: Vec<&str> = line.split(',').map(str::trim).collect();
    if fields.iter().all(|f| f.starts_with(|c: char| c.is_ascii_alphabetic())) {
        return Ok(None);
    }
    if fields.len() < 3 {
        return Err(FrameError::Csv {
            field: fields.len(),
            reason: format!("{} fields; need seq, timestamp and at least one channel", fields.len()),
        });
    }
    if fields.len() - 2 > MAX_CHANNELS {
        return Err(FrameError::Csv {
            field: fields.len() - 1,
            reason: format!("{} channels; accepted range is 1..={MAX_CHANNELS}", fields.len() - 2),
        });
    }
    let num = |i: usize| -> Result<u32, FrameError> {
        fields[i].parse::<u32>().map_err(|_| FrameError::Csv {
            field: i,
            reason: format!("{:?} is not an integer in 0..=4294967295", truncate(fields[i])),
        })
    };
    let sequence = num(0)?;
    let timestamp_us = num(1)?;
    let channels = (2..fields.len()).map(|i| num(i).map(ChannelReading::from_word)).collect::<Result<_, _>>()?;
    Ok(Some(Frame { sequence, timestamp_us, channels }))
}

fn truncate(s: &str) -> &str {
    match s.char_indices().nth(24) {
        Some((i, _)) => &s[..i],
        None => s,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ldc1614::ErrorFlags;

    fn example() -> Frame {
        Frame {
            sequence: 7,
            timestamp_us: 350_000,
            channels: vec![
                ChannelReading { code: 0x0123_4567, flags: ErrorFlags::NONE },
                ChannelReading { code: 0x0FFF_FFFF, flags: ErrorFlags::OVER_RANGE },
            ],
        }
    }

    #[test]
    fn binary_round_trip_and_layout() {
        let f = example();
        let mut p = Vec::new();
        encode_payload(&f, &mut p).unwrap();
        assert_eq!(p.len(), payload_len(2));
        assert_eq!(&p[..10], &[1, 7, 0, 0, 0, 0x30, 0x57, 0x05, 0x00, 2]);
        assert_eq!(&p[10..14], &[0x67, 0x45, 0x23, 0x01]);
        assert_eq!(&p[14..18], &[0xFF, 0xFF, 0xFF, 0x4F]);
        assert_eq!(parse_payload(&p).unwrap(), f);
        let mut wire = Vec::new();
        encode_frame(&f, &mut wire).unwrap();
        assert_eq!(wire.last(), Some(&0));
        assert!(!wire[..wire.len() - 1].contains(&0));
        assert_eq!(decode_block(&wire[..wire.len() - 1]).unwrap(), f);
    }

    #[test]
    fn the_example_of_docs_wire_protocol_md() {
        let words = [0x0123_4567, 0x00AB_CDEF, 0x4FFF_FFFF, 0x2000_0000];
        let f = Frame { sequence: 1, timestamp_us: 50_000, channels: words.map(ChannelReading::from_word).to_vec() };
        let mut wire = Vec::new();
        encode_frame(&f, &mut wire).unwrap();
        let hex: Vec<String> = wire.iter().map(|b| format!("{b:02x}")).collect();
        assert_eq!(
            hex.join(" "),
            "03 01 01 01 01 03 50 c3 01 09 04 67 45 23 01 ef cd ab 05 ff ff ff 4f 01 01 06 20 89 6d 70 31 00"
        );
    }

    #[test]
    fn structural_errors() {
        let mut p = Vec::new();
        encode_payload(&example(), &mut p).unwrap();
        assert!(matches!(parse_payload(&p[..5]), Err(FrameError::TooShort { .. })));
        let mut v = p.clone();
        v[0] = 2;
        assert_eq!(parse_payload(&v), Err(FrameError::Version { found: 2 }));
        let mut v = p.clone();
        v[9] = 3;
        assert!(matches!(parse_payload(&v), Err(FrameError::Length { channels: 3, .. })));
        let mut v = p.clone();
        v[12] ^= 0x10;
        assert!(parse_payload(&v).unwrap_err().is_crc());
        let empty = Frame { channels: vec![], ..example() };
        assert!(encode_frame(&empty, &mut Vec::new()).is_err());
    }

    #[test]
    fn csv_round_trip_and_errors() {
        let f = example();
        let line = encode_csv_line(&f);
        assert_eq!(line, format!("7,350000,{},{}\n", 0x0123_4567, 0x4FFF_FFFFu32));
        assert_eq!(parse_csv_line(&line).unwrap(), Some(f));
        assert_eq!(parse_csv_line(&csv_header(2)).unwrap(), None);
        assert_eq!(parse_csv_line("# board v2\r\n").unwrap(), None);
        assert_eq!(parse_csv_line("  \n").unwrap(), None);
        let e = parse_csv_line("1,2,3,x4\n").unwrap_err();
        assert!(matches!(e, FrameError::Csv { field: 3, .. }), "{e}");
        assert!(matches!(parse_csv_line("1,2"), Err(FrameError::Csv { field: 2, .. })));
        assert!(parse_csv_line("1,2,99999999999").is_err());
    }
}
