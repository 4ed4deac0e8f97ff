//! Consistent Overhead Byte Stuffing (Cheshire and Baker, 1999): rewrites a packet so that it
//! contains no zero byte, at a cost of at most one byte per 254, so that 0x00 can delimit
//! packets on a byte stream and a receiver resynchronises at the next 0x00 after any error.
//!
//! Encoding: the packet is cut at each zero byte (and after each run of 254 non-zero bytes);
//! each block is written as one *code* byte (the block's length plus one, 0x01..=0xFF)
//! followed by the block's non-zero bytes. A code of 0xFF means "254 bytes, no zero follows";
//! any other code means "these bytes, then a zero", except for the last block, whose implied
//! zero is dropped.

/// COBS-encode `data` and append the result to `out` (no delimiter is written).
pub fn encode_into(data: &[u8], out: &mut Vec<u8>) {
    let start = out.len();
    out.resize(start + max_encoded_len(data.len()), 0);
    let written = ::cobs::encode(data, &mut out[start..]);
    out.truncate(start + written);
    // The crate leaves out the closing code byte (0x01, an empty last block) after a final run
    // of 254 non-zero bytes; this protocol has always sent it, so the wire bytes stay the same
    // (both forms decode to the same packet).
    let final_run = data.iter().rev().take_while(|&&b| b != 0).count();
    if final_run > 0 && final_run % 254 == 0 {
        out.push(0x01);
    }
}

/// COBS-encode `data` into a new vector.
pub fn encode(data: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(max_encoded_len(data.len()));
    encode_into(data, &mut out);
    out
}

/// The longest encoding of a packet of `len` bytes (without delimiter). A run of exactly 254
/// non-zero bytes at the end still gets its closing code byte, so this is one more than
/// `cobs::max_encoding_length` for such lengths.
pub fn max_encoded_len(len: usize) -> usize {
    len + len / 254 + 1
}

/// Why a byte string is not a COBS encoding.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum CobsError {
    /// A zero byte inside the encoded block (zeros only delimit).
    #[error("COBS block holds a zero byte at offset {0}")]
    ZeroByte(usize),
    /// A code byte points past the end of the block.
    #[error("COBS code at offset {at} announces {announced} bytes but only {left} remain")]
    Truncated {
        /// Offset of the code byte.
        at: usize,
        /// Bytes the code announces.
        announced: usize,
        /// Bytes left in the block.
        left: usize,
    },
    /// A block whose codes all fit but that the decoder still refused.
    #[error("COBS block refused by the decoder")]
    Rejected,
    /// An empty block (two delimiters in a row are not a packet).
    #[error("empty COBS block")]
    Empty,
}

/// Decode one COBS block (the bytes between two 0x00 delimiters) into `out` (cleared first).
///
/// The `cobs` crate decodes; a block it rejects is walked code by code only to say where it
/// went wrong.
pub fn decode_into(encoded: &[u8], out: &mut Vec<u8>) -> Result<(), CobsError> {
    out.clear();
    if encoded.is_empty() {
        return Err(CobsError::Empty);
    }
    // The crate treats a zero as the end of the frame; inside one block it is an error.
    if let Some(z) = encoded.iter().position(|&b| b == 0) {
        return Err(CobsError::ZeroByte(z));
    }
    out.resize(encoded.len(), 0);
    match ::cobs::decode(encoded, out) {
        Ok(report) => {
            out.truncate(report.frame_size());
            Ok(())
        }
        Err(_) => {
            out.clear();
            Err(locate_truncation(encoded))
        }
    }
}

/// The code byte of a zero-free block that announces more bytes than remain.
fn locate_truncation(encoded: &[u8]) -> CobsError {
    let mut at = 0;
    while at < encoded.len() {
        let announced = encoded[at] as usize - 1;
        let left = encoded.len() - at - 1;
        if announced > left {
            return CobsError::Truncated { at, announced, left };
        }
        at += 1 + announced;
    }
    // Every code fits, yet the crate refused the block: say so rather than guess an offset.
    CobsError::Rejected
}

/// Decode one COBS block into a new vector.
pub fn decode(encoded: &[u8]) -> Result<Vec<u8>, CobsError> {
    let mut out = Vec::with_capacity(encoded.len());
    decode_into(encoded, &mut out)?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn examples_of_the_paper() {
        assert_eq!(encode(&[0x00]), [0x01, 0x01]);
        assert_eq!(encode(&[0x00, 0x00]), [0x01, 0x01, 0x01]);
        assert_eq!(encode(&[0x11, 0x22, 0x00, 0x33]), [0x03, 0x11, 0x22, 0x02, 0x33]);
        assert_eq!(encode(&[0x11, 0x22, 0x33, 0x44]), [0x05, 0x11, 0x22, 0x33, 0x44]);
        assert_eq!(encode(&[0x11, 0x00, 0x00, 0x00]), [0x02, 0x11, 0x01, 0x01, 0x01]);
        assert_eq!(encode(&[]), [0x01]);
    }

    #[test]
    fn long_runs_split_at_254() {
        let data: Vec<u8> = (0..600).map(|i| (i % 255 + 1) as u8).collect();
        let enc = encode(&data);
        assert!(!enc.contains(&0));
        assert_eq!(enc[0], 0xFF);
        assert!(enc.len() <= max_encoded_len(data.len()));
        assert_eq!(decode(&enc).unwrap(), data);
        let exact: Vec<u8> = vec![7; 254];
        assert_eq!(decode(&encode(&exact)).unwrap(), exact);
    }

    #[test]
    fn malformed_blocks() {
        assert_eq!(decode(&[]), Err(CobsError::Empty));
        assert_eq!(decode(&[0x05, 0x11]), Err(CobsError::Truncated { at: 0, announced: 4, left: 1 }));
        assert_eq!(decode(&[0x03, 0x00, 0x11]), Err(CobsError::ZeroByte(1)));
        assert_eq!(decode(&[0x02, 0x11, 0x04, 0x22]), Err(CobsError::Truncated { at: 2, announced: 3, left: 1 }));
    }

    #[test]
    fn exact_254_run_keeps_its_closing_code() {
        let run = vec![9u8; 254];
        let enc = encode(&run);
        assert_eq!(enc.len(), 256);
        assert_eq!((enc[0], enc[255]), (0xFF, 0x01));
        assert_eq!(decode(&enc).unwrap(), run);
        let long: Vec<u8> = (0..508).map(|i| (i % 200 + 1) as u8).collect();
        let enc = encode(&long);
        assert_eq!((enc.len(), enc[255], enc[510]), (511, 0xFF, 0x01));
        assert_eq!(decode(&enc).unwrap(), long);
        let mut both = vec![0xAA, 0x01];
        encode_into(&[0x00], &mut both);
        assert_eq!(both, [0xAA, 0x01, 0x01, 0x01]);
    }
}
