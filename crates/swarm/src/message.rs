//! The wire message an agent publishes after each tick: its cell, who it is this life, a
//! sequence number, its own clock and its state. Compact little-endian binary with a version
//! byte first, so a node on a micro-controller can speak it without a serialisation library.
//!
//! Layout of version 1 (all integers and floats little-endian):
//!
//! | bytes | field |
//! |---|---|
//! | 0 | version (1) |
//! | 1 | channel count `n` (1..=[`MAX_CHANNELS`]) |
//! | 2..4 | row (u16) |
//! | 4..6 | column (u16) |
//! | 6..10 | incarnation (u32): chosen afresh when the node (re)starts |
//! | 10..14 | sequence (u32): counts this incarnation's messages |
//! | 14..22 | timestamp (u64): microseconds on the sender's own clock since it started |
//! | 22..22+4n | the state, `n` f32 |
//!
//! Decoding never panics: every malformed frame is a [`DecodeError`] the receiver counts.

use ncasense_agent::MAX_CHANNELS;

/// The wire format version this crate writes and reads.
pub const WIRE_VERSION: u8 = 1;
/// Bytes before the channels.
pub const HEADER_BYTES: usize = 22;
/// The longest frame: the header plus [`MAX_CHANNELS`] floats.
pub const MAX_FRAME_BYTES: usize = HEADER_BYTES + 4 * MAX_CHANNELS;

/// A cell of the board: row and column, both counted from 0 at the top left.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize, serde::Deserialize)]
pub struct CellId {
    /// Row, growing downward.
    pub row: u16,
    /// Column, growing rightward.
    pub col: u16,
}

impl CellId {
    /// The cell at (`row`, `col`).
    pub const fn new(row: u16, col: u16) -> Self {
        CellId { row, col }
    }
}

impl core::fmt::Display for CellId {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "({}, {})", self.row, self.col)
    }
}

/// One published state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StateMessage {
    /// The sender's cell.
    pub cell: CellId,
    /// The sender's life: a fresh number each time it starts or restarts.
    pub incarnation: u32,
    /// Counts the messages of this incarnation, from 0.
    pub sequence: u32,
    /// Microseconds since the sender (re)started, on its own clock (no shared clock).
    pub timestamp_us: u64,
    len: u8,
    channels: [f32; MAX_CHANNELS],
}

/// Why a frame could not be decoded.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    /// The frame has no bytes.
    #[error("empty frame")]
    Empty,
    /// The version byte is not one this build reads.
    #[error("wire version {found}; this build reads version {expected}")]
    Version {
        /// The version byte found.
        found: u8,
        /// The version this build reads.
        expected: u8,
    },
    /// The channel count is 0 or larger than [`MAX_CHANNELS`].
    #[error("frame declares {found} channels; accepted range is 1..={max}")]
    Channels {
        /// The count found.
        found: u8,
        /// The largest count accepted.
        max: usize,
    },
    /// The frame is shorter or longer than its header says.
    #[error("frame is {found} bytes; its header implies {expected}")]
    Length {
        /// The length the header implies.
        expected: usize,
        /// The length received.
        found: usize,
    },
    /// A channel holds NaN or an infinity.
    #[error("channel {channel} is not a finite number")]
    NonFinite {
        /// Index of the offending channel.
        channel: usize,
    },
}

impl StateMessage {
    /// A message carrying `state` (at most [`MAX_CHANNELS`] numbers; the rest is cut off).
    pub fn new(cell: CellId, incarnation: u32, sequence: u32, timestamp_us: u64, state: &[f32]) -> Self {
        let n = state.len().min(MAX_CHANNELS);
        let mut channels = [0.0; MAX_CHANNELS];
        channels[..n].copy_from_slice(&state[..n]);
        StateMessage { cell, incarnation, sequence, timestamp_us, len: n as u8, channels }
    }

    /// The state carried.
    pub fn state(&self) -> &[f32] {
        &self.channels[..self.len as usize]
    }

    /// Length of the encoded frame in bytes.
    pub fn encoded_len(&self) -> usize {
        HEADER_BYTES + 4 * self.len as usize
    }

    /// Encode into `buf` (at least [`MAX_FRAME_BYTES`] long); returns the frame's length.
    ///
    /// # Panics
    /// If `buf` is shorter than [`StateMessage::encoded_len`].
    pub fn encode_into(&self, buf: &mut [u8]) -> usize {
        let n = self.encoded_len();
        let buf = &mut buf[..n];
        buf[0] = WIRE_VERSION;
        buf[1] = self.len;
        buf[2..4].copy_from_slice(&self.cell.row.to_le_bytes());
        buf[4..6].copy_from_slice(&self.cell.col.to_le_bytes());
        buf[6..10].copy_from_slice(&self.incarnation.to_le_bytes());
        buf[10..14].copy_from_slice(&self.sequence.to_le_bytes());
        buf[14..22].copy_from_slice(&self.timestamp_us.to_le_bytes());
        for (k, v) in self.state().iter().enumerate() {
            buf[HEADER_BYTES + 4 * k..HEADER_BYTES + 4 * k + 4].copy_from_slice(&v.to_le_bytes());
        }
        n
    }

    /// Encode into a fresh vector.
    pub fn encode(&self) -> Vec<u8> {
        let mut buf = vec![0u8; self.encoded_len()];
        self.encode_into(&mut buf);
        buf
    }

    /// Decode a frame; any malformed input is an error, never a panic.
    pub fn decode(frame: &[u8]) -> Result<Self, DecodeError> {
        let version = *frame.first().ok_or(DecodeError::Empty)?;
        if version != WIRE_VERSION {
            return Err(DecodeError::Version { found: version, expected: WIRE_VERSION });
        }
        if frame.len() < 2 {
            return Err(DecodeError::Length { expected: HEADER_BYTES, found: frame.len() });
        }
        let len = frame[1];
        if len == 0 || len as usize > MAX_CHANNELS {
            return Err(DecodeError::Channels { found: len, max: MAX_CHANNELS });
        }
        let expected = HEADER_BYTES + 4 * len as usize;
        if frame.len() != expected {
            return Err(DecodeError::Length { expected, found: frame.len() });
        }
        let u16_at = |at: usize| u16::from_le_bytes([frame[at], frame[at + 1]]);
        let u32_at = |at: usize| u32::from_le_bytes([frame[at], frame[at + 1], frame[at + 2], frame[at + 3]]);
        let mut ts = [0u8; 8];
        ts.copy_from_slice(&frame[14..22]);
        let mut channels = [0.0f32; MAX_CHANNELS];
        for (k, ch) in channels[..len as usize].iter_mut().enumerate() {
            let v = f32::from_bits(u32_at(HEADER_BYTES + 4 * k));
            if !v.is_finite() {
                return Err(DecodeError::NonFinite { channel: k });
            }
            *ch = v;
        }
        Ok(StateMessage {
            cell: CellId::new(u16_at(2), u16_at(4)),
            incarnation: u32_at(6),
            sequence: u32_at(10),
            timestamp_us: u64::from_le_bytes(ts),
            len,
            channels,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> StateMessage {
        let state: Vec<f32> = (0..15).map(|k| k as f32 * 1.5 - 3.0).collect();
        StateMessage::new(CellId::new(3, 2), 0xDEAD_BEEF, 41, 1_234_567_890_123, &state)
    }

    #[test]
    fn round_trip_is_exact() {
        let m = sample();
        let bytes = m.encode();
        assert_eq!(bytes.len(), 22 + 60);
        assert_eq!(bytes[0], WIRE_VERSION);
        let back = StateMessage::decode(&bytes).unwrap();
        assert_eq!(back, m);
        assert_eq!(back.state().len(), 15);
    }

    #[test]
    fn little_endian_fields_at_their_offsets() {
        let bytes = sample().encode();
        assert_eq!(&bytes[2..4], &[3, 0]);
        assert_eq!(&bytes[4..6], &[2, 0]);
        assert_eq!(&bytes[6..10], &[0xEF, 0xBE, 0xAD, 0xDE]);
        assert_eq!(&bytes[10..14], &[41, 0, 0, 0]);
        assert_eq!(&bytes[22..26], &(-3.0f32).to_le_bytes());
    }

    #[test]
    fn malformed_frames_are_errors_not_panics() {
        let good = sample().encode();
        assert_eq!(StateMessage::decode(&[]), Err(DecodeError::Empty));
        assert_eq!(StateMessage::decode(&[2]), Err(DecodeError::Version { found: 2, expected: 1 }));
        assert_eq!(StateMessage::decode(&[1]), Err(DecodeError::Length { expected: HEADER_BYTES, found: 1 }));
        let mut zero = good.clone();
        zero[1] = 0;
        assert_eq!(StateMessage::decode(&zero), Err(DecodeError::Channels { found: 0, max: MAX_CHANNELS }));
        assert_eq!(
            StateMessage::decode(&good[..good.len() - 1]),
            Err(DecodeError::Length { expected: good.len(), found: good.len() - 1 })
        );
        let mut long = good.clone();
        long.push(0);
        assert!(matches!(StateMessage::decode(&long), Err(DecodeError::Length { .. })));
        let mut nan = good.clone();
        nan[22 + 4 * 5..22 + 4 * 6].copy_from_slice(&f32::NAN.to_le_bytes());
        assert_eq!(StateMessage::decode(&nan), Err(DecodeError::NonFinite { channel: 5 }));
        // Every truncation and every single-byte corruption decodes or errors, never panics.
        for cut in 0..good.len() {
            let _ = StateMessage::decode(&good[..cut]);
        }
        for at in 0..good.len() {
            for v in [0u8, 1, 0x7F, 0xFF] {
                let mut b = good.clone();
                b[at] = v;
                let _ = StateMessage::decode(&b);
            }
        }
    }
}
