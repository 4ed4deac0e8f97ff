//! CRC-32/ISO-HDLC (the CRC of Ethernet, zlib and PNG), which guards every binary frame.
//!
//! Parameters (Rocksoft model): width 32, polynomial 0x04C11DB7 (reflected: 0xEDB88320),
//! init 0xFFFFFFFF, input and output reflected, xorout 0xFFFFFFFF, check value (the CRC of the
//! ASCII bytes "123456789") 0xCBF43926. The `crc` crate computes it from its catalogue entry
//! `CRC_32_ISO_HDLC`, with the table built at compile time; firmware may use its own
//! implementation or a hardware CRC unit configured with these parameters.

/// The frame CRC: CRC-32/ISO-HDLC from the `crc` crate's catalogue.
const FRAME_CRC: ::crc::Crc<u32> = ::crc::Crc::<u32>::new(&::crc::CRC_32_ISO_HDLC);

/// The CRC-32/ISO-HDLC check value: `crc32(b"123456789")`.
pub const CHECK: u32 = 0xCBF4_3926;

/// CRC-32/ISO-HDLC of `data`.
pub fn crc32(data: &[u8]) -> u32 {
    FRAME_CRC.checksum(data)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn check_value() {
        assert_eq!(crc32(b"123456789"), CHECK);
        assert_eq!(::crc::CRC_32_ISO_HDLC.check, CHECK);
        assert_eq!(crc32(b""), 0);
        assert_eq!(crc32(b"The quick brown fox jumps over the lazy dog"), 0x414F_A339);
    }
}
