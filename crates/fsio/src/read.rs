//! Bounded reads: at most `max_bytes + 1` bytes are ever taken from a file, so a file past its
//! limit is refused after reading no more than the limit, whatever it is (a regular file, a
//! FIFO, a character device such as `/dev/zero`, standard input).

use std::io::Read;
use std::path::{Path, PathBuf};

use crate::human_bytes;

/// Why a file could not be read whole.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    /// The file could not be opened or read.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What the operating system said.
        source: std::io::Error,
    },
    /// The file is larger than the limit for its kind; nothing past the limit was read.
    #[error(
        "{}: larger than the {} limit for {} (reading stopped there); this limit guards against a wrong path or a \
         runaway input and is not adjustable: see docs/limits.md",
        path.display(),
        human_bytes(*max_bytes),
        what.unwrap_or("this file")
    )]
    TooLarge {
        /// The file.
        path: PathBuf,
        /// The limit, bytes.
        max_bytes: u64,
        /// The kind of file, when the reader named one.
        what: Option<&'static str>,
    },
    /// The file was to be text but is not UTF-8.
    #[error("{}: not UTF-8 text (invalid byte at offset {offset})", path.display())]
    NotUtf8 {
        /// The file.
        path: PathBuf,
        /// Byte offset of the first invalid byte.
        offset: usize,
    },
}

impl ReadError {
    /// The file the error is about.
    pub fn path(&self) -> &Path {
        match self {
            ReadError::Io { path, .. } | ReadError::TooLarge { path, .. } | ReadError::NotUtf8 { path, .. } => path,
        }
    }
}

/// Read the file at `path` whole, refusing it with [`ReadError::TooLarge`] when it holds more
/// than `max_bytes` bytes (at most `max_bytes + 1` bytes are read, and memory grows to at most
/// `max_bytes + 1`, whatever the file is).
pub fn read_limited(path: impl AsRef<Path>, max_bytes: u64) -> Result<Vec<u8>, ReadError> {
    read_limited_as(path.as_ref(), max_bytes, None)
}

/// [`read_limited`] as UTF-8 text.
pub fn read_to_string_limited(path: impl AsRef<Path>, max_bytes: u64) -> Result<String, ReadError> {
    read_to_string_limited_as(path.as_ref(), max_bytes, None)
}

pub(crate) fn read_limited_as(path: &Path, max_bytes: u64, what: Option<&'static str>) -> Result<Vec<u8>, ReadError> {
    let io = |source| ReadError::Io { path: path.to_path_buf(), source };
    let file = std::fs::File::open(path).map_err(io)?;
    let meta = file.metadata().map_err(io)?;
    if meta.is_dir() {
        return Err(io(std::io::Error::new(std::io::ErrorKind::IsADirectory, "is a folder, not a file")));
    }
    // A regular file's size is known up front: refuse it without reading.
    let known = meta.is_file().then_some(meta.len());
    if known.is_some_and(|len| len > max_bytes) {
        return Err(ReadError::TooLarge { path: path.to_path_buf(), max_bytes, what });
    }
    read_stream_limited(file, path, max_bytes, what, known.unwrap_or(0))
}

pub(crate) fn read_to_string_limited_as(
    path: &Path,
    max_bytes: u64,
    what: Option<&'static str>,
) -> Result<String, ReadError> {
    into_text(read_limited_as(path, max_bytes, what)?, path)
}

/// Read `reader` (standard input, a socket) to its end as UTF-8 text, refusing more than
/// `max_bytes`; `name` is what errors call it (e.g. `-` for standard input).
pub fn read_stream_to_string_limited(
    reader: impl Read,
    name: &Path,
    limit: crate::FileLimit,
) -> Result<String, ReadError> {
    into_text(read_stream_limited(reader, name, limit.max_bytes, Some(limit.what), 0)?, name)
}

fn into_text(bytes: Vec<u8>, path: &Path) -> Result<String, ReadError> {
    String::from_utf8(bytes)
        .map_err(|e| ReadError::NotUtf8 { path: path.to_path_buf(), offset: e.utf8_error().valid_up_to() })
}

/// The bytes of `reader`, at most `max_bytes` of them; the buffer never grows past
/// `max_bytes + 1`.
fn read_stream_limited(
    reader: impl Read,
    path: &Path,
    max_bytes: u64,
    what: Option<&'static str>,
    size_hint: u64,
) -> Result<Vec<u8>, ReadError> {
    let cap = usize::try_from(max_bytes.saturating_add(1)).unwrap_or(usize::MAX);
    let mut taken = reader.take(max_bytes.saturating_add(1));
    let mut out: Vec<u8> = Vec::with_capacity(usize::try_from(size_hint).unwrap_or(0).min(cap));
    let mut chunk = vec![0u8; 64 * 1024];
    loop {
        let n = match taken.read(&mut chunk) {
            Ok(0) => break,
            Ok(n) => n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(source) => return Err(ReadError::Io { path: path.to_path_buf(), source }),
        };
        if out.len() + n > out.capacity() {
            // Double as `Vec` would, but never past the cap.
            let want = (out.capacity() * 2).max(out.len() + n).max(64 * 1024).min(cap);
            out.reserve_exact(want - out.len());
        }
        out.extend_from_slice(&chunk[..n]);
        if out.len() as u64 > max_bytes {
            return Err(ReadError::TooLarge { path: path.to_path_buf(), max_bytes, what });
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::FileLimit;

    fn temp(name: &str) -> PathBuf {
        std::env::temp_dir().join(format!("ncasense-fsio-read-{name}-{}", std::process::id()))
    }

    #[test]
    fn a_file_within_the_limit_is_read_whole() {
        let p = temp("within");
        std::fs::write(&p, b"0123456789").unwrap();
        assert_eq!(read_limited(&p, 10).unwrap(), b"0123456789");
        assert_eq!(read_to_string_limited(&p, 100).unwrap(), "0123456789");
        std::fs::remove_file(&p).ok();
    }

    #[test]
    fn a_file_one_byte_past_the_limit_is_refused_naming_path_and_limit() {
        let p = temp("past");
        std::fs::write(&p, vec![b'x'; 2049]).unwrap();
        let e = FileLimit { what: "test file", max_bytes: 2048 }.read(&p).unwrap_err();
        assert!(matches!(e, ReadError::TooLarge { max_bytes: 2048, .. }), "{e:?}");
        let m = e.to_string();
        assert!(m.contains("ncasense-fsio-read-past") && m.contains("2 KiB") && m.contains("test file"), "{m}");
        assert_eq!(e.path(), p.as_path());
        std::fs::remove_file(&p).ok();
    }

    #[test]
    fn dev_zero_stops_at_the_limit() {
        let t = std::time::Instant::now();
        let e = read_limited("/dev/zero", 8 << 20).unwrap_err();
        assert!(matches!(e, ReadError::TooLarge { max_bytes, .. } if max_bytes == 8 << 20), "{e:?}");
        assert!(t.elapsed().as_secs() < 5);
    }

    #[test]
    fn a_stream_past_the_limit_is_refused_and_the_buffer_stays_bounded() {
        let limit = FileLimit { what: "stream", max_bytes: 100_000 };
        let e = read_stream_to_string_limited(std::io::repeat(b'a'), Path::new("-"), limit).unwrap_err();
        assert!(matches!(e, ReadError::TooLarge { .. }), "{e:?}");
        let ok = read_stream_limited(std::io::repeat(b'a').take(100_000), Path::new("-"), 100_000, None, 0).unwrap();
        assert_eq!(ok.len(), 100_000);
        assert!(ok.capacity() <= 100_001, "capacity {}", ok.capacity());
    }

    #[test]
    fn missing_folder_and_non_text_are_errors_naming_the_path() {
        let e = read_limited(temp("missing"), 10).unwrap_err();
        assert!(matches!(e, ReadError::Io { .. }) && e.to_string().contains("missing"), "{e}");
        let e = read_limited(std::env::temp_dir(), 10).unwrap_err();
        assert!(e.to_string().contains("folder"), "{e}");
        let p = temp("binary");
        std::fs::write(&p, [b'a', 0xff, b'b']).unwrap();
        let e = read_to_string_limited(&p, 10).unwrap_err();
        assert!(matches!(e, ReadError::NotUtf8 { offset: 1, .. }), "{e:?}");
        std::fs::remove_file(&p).ok();
    }
}
