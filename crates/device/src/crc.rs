//! CRC-32/ISO-HDLC (the CRC of Ethernet, zlib and PNG), which guards every binary frame.
//!
//! Parameters (Rocksoft model): width 32, polynomial 0x04C11DB7 (reflected: 0xEDB88320),
//! init 0xFFFFFFFF, input and output reflected, xorout 0xFFFFFFFF, check value (the CRC of the
//! ASCII bytes "123456789") 0xCBF43926. A 256-entry table is built at compile time; firmware may
//! use its own implementation or a hardware CRC unit configured with these parameters.

const TABLE: [u32; 256] = {
    let mut table = [0u32; 256];
    let mut i = 0;
    while i < 256 {
        let mut c = i as u32;
        let mut k = 0;
        while k < 8 {
            c = if c & 1 != 0 { 0xEDB8_8320 ^ (c >> 1) } else { c >> 1 };
            k += 1;
        }
        table[i] = c;
        i += 1;
    }
    table
};

/// The CRC-32/ISO-HDLC check value: `crc32(b"123456789")`.
pub const CHECK: u32 = 0xCBF4_3926;

/// CRC-32/ISO-HDLC of `data`.
pub fn crc32(data: &[u8]) -> u32 {
    let mut c = 0xFFFF_FFFFu32;
    for &b in data {
        c = TABLE[((c ^ b as u32) & 0xFF) as usize] ^ (c >> 8);
    }
    c ^ 0xFFFF_FFFF
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn check_value() {
        assert_eq!(crc32(b"123456789"), CHECK);
        assert_eq!(crc32(b""), 0);
        assert_eq!(crc32(b"The quick brown fox jumps over the lazy dog"), 0x414F_A339);
    }
}
