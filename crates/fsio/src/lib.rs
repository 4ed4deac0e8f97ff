//! The file system, used safely: every loader of a user's file reads it through
//! [`read_limited`] (or a [`FileLimit`]), which stops one byte past a documented maximum, so a
//! huge file, a FIFO or `/dev/zero` ends in an error naming the path and the limit instead of
//! growing memory without bound; every writer of a user's output goes through [`AtomicDir`]
//! or [`write_atomically`] (outputs overwritten by design, a saved model or calibration:
//! [`replace_file_atomically`]), which refuse to write onto an input, replace an existing output
//! only when asked (`force`), and write into a temporary sibling that is renamed into place,
//! so an interrupted command leaves the old output or the new one, never half of each.
//!
//! The limits of each kind of file are the constants in [`limits`]; `docs/limits.md` lists
//! them with where they are enforced.
#![forbid(unsafe_code)]
#![deny(missing_docs)]

pub mod limits;
mod read;
mod write;

pub use limits::FileLimit;
pub use read::{read_limited, read_stream_to_string_limited, read_to_string_limited, ReadError};
pub use write::{check_output, replace_file_atomically, write_atomically, AtomicDir, WriteError};

/// `bytes` in words: `256 MiB`, `16 KiB`, `17 bytes`.
pub fn human_bytes(bytes: u64) -> String {
    const UNITS: [(&str, u64); 3] = [("GiB", 1 << 30), ("MiB", 1 << 20), ("KiB", 1 << 10)];
    for (unit, size) in UNITS {
        if bytes >= size && bytes.is_multiple_of(size) {
            return format!("{} {unit}", bytes / size);
        }
    }
    format!("{bytes} bytes")
}

#[cfg(test)]
mod tests {
    #[test]
    fn human_bytes_uses_the_largest_exact_unit() {
        assert_eq!(super::human_bytes(256 << 20), "256 MiB");
        assert_eq!(super::human_bytes(1 << 30), "1 GiB");
        assert_eq!(super::human_bytes(3 << 10), "3 KiB");
        assert_eq!(super::human_bytes(1025), "1025 bytes");
    }
}
