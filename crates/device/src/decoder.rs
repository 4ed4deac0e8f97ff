//! The streaming frame decoder: push the bytes as they arrive from the port, pull whole
//! frames. It never fails and never panics: every byte that is not part of a good frame is
//! counted ([`DecoderStats`]) and skipped, and decoding resumes at the next delimiter (0x00 for
//! binary frames, `\n` for CSV lines). Its memory is bounded: a block is held up to
//! [`MAX_BINARY_BLOCK`] bytes and a line up to [`MAX_CSV_LINE`]; past that it is dropped and
//! counted as malformed the moment it passes the limit, delimiter or not.
//!
//! In [`WireMode::Auto`] both parsers read the stream until one of them yields a good frame;
//! the decoder then locks to that form and adopts that parser's error counts.

use std::collections::VecDeque;

use super::protocol::{self, Frame, FrameError};

/// Which form the decoder expects.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum WireMode {
    /// Detect it from the first good frame.
    Auto,
    /// COBS-stuffed binary frames delimited by 0x00.
    Binary,
    /// One CSV text line per frame.
    Csv,
}

impl WireMode {
    /// Parse a CLI name: `auto`, `binary` or `csv`.
    pub fn from_name(name: &str) -> Option<WireMode> {
        match name {
            "auto" => Some(WireMode::Auto),
            "binary" => Some(WireMode::Binary),
            "csv" => Some(WireMode::Csv),
            _ => None,
        }
    }

    /// The CLI name.
    pub fn name(self) -> &'static str {
        match self {
            WireMode::Auto => "auto",
            WireMode::Binary => "binary",
            WireMode::Csv => "csv",
        }
    }
}

/// What the decoder has seen so far.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct DecoderStats {
    /// Bytes pushed.
    pub bytes: u64,
    /// Good frames delivered.
    pub frames: u64,
    /// Well-formed frames whose CRC did not match (binary mode).
    pub crc_errors: u64,
    /// Blocks or lines that were not frames (bad stuffing, length, version, channel count,
    /// unparsable CSV, over-long runs without a delimiter).
    pub malformed: u64,
    /// Times a good frame arrived after one or more bad blocks: the decoder regained sync.
    pub resyncs: u64,
    /// Times the sequence number jumped forward by more than one.
    pub sequence_gaps: u64,
    /// Frames missing according to those jumps (the "dropped frames").
    pub frames_missed: u64,
    /// Times the sequence number went backwards, repeated, or jumped by more than
    /// [`MAX_SEQUENCE_GAP`] (a restarted sender): counted, not treated as loss.
    pub sequence_restarts: u64,
}

/// The largest forward jump of the sequence number counted as lost frames.
pub const MAX_SEQUENCE_GAP: u32 = 1 << 16;
/// The longest binary block (COBS-stuffed, without its 0x00 delimiter) the decoder holds: the
/// encoding of a frame of [`MAX_CHANNELS`](protocol::MAX_CHANNELS) channels, 1,039 bytes
/// (`protocol::max_encoded_len()`). A block that grows past it cannot be a frame: the decoder
/// drops it at that byte, counts it once as malformed ([`FrameError::TooLong`]), skips to the
/// next 0x00 and counts a resync at the next good frame.
pub const MAX_BINARY_BLOCK: usize = {
    let payload = protocol::payload_len(protocol::MAX_CHANNELS);
    payload + payload / 254 + 1
};
/// The longest CSV line (without its `\n`) the decoder holds, 8 KiB: a frame of 255 channels
/// is at most 2,826 characters. A longer line is dropped when it passes the limit, counted
/// once as malformed ([`FrameError::TooLong`]), and skipped to the next `\n`.
pub const MAX_CSV_LINE: usize = 8192;

#[derive(Default)]
struct Counters {
    crc_errors: u64,
    malformed: u64,
}

impl Counters {
    fn count(&mut self, e: &FrameError) {
        if e.is_crc() {
            self.crc_errors += 1;
        } else {
            self.malformed += 1;
        }
    }
}

enum Event {
    Frame(Frame),
    Error(FrameError),
}

/// What the splitter makes of one byte.
enum Split<'a> {
    /// Nothing to report yet.
    Pending,
    /// A delimiter ended this block (possibly empty).
    Block(&'a [u8]),
    /// The block in progress just passed the limit: it is dropped, and its remaining bytes
    /// up to the next delimiter are skipped.
    Overflow(FrameError),
}

/// Splits a byte stream at `delimiter`, with a length limit: never holds more than `max`
/// bytes.
struct Splitter {
    delimiter: u8,
    max: usize,
    buf: Vec<u8>,
    overflow: bool,
}

impl Splitter {
    fn new(delimiter: u8, max: usize) -> Self {
        Splitter { delimiter, max, buf: Vec::new(), overflow: false }
    }

    /// Feed one byte. An over-long block is reported once, at the byte that passes the limit
    /// (so a run that never ends is counted too), not again at its delimiter.
    fn push(&mut self, b: u8) -> Split<'_> {
        if b == self.delimiter {
            if std::mem::take(&mut self.overflow) {
                return Split::Pending;
            }
            return Split::Block(&self.buf);
        }
        if self.overflow {
            return Split::Pending;
        }
        if self.buf.len() >= self.max {
            self.overflow = true;
            self.buf.clear();
            return Split::Overflow(FrameError::TooLong { max: self.max });
        }
        self.buf.push(b);
        Split::Pending
    }

    fn clear(&mut self) {
        self.buf.clear();
    }

    fn reset(&mut self) {
        self.buf.clear();
        self.overflow = false;
    }
}

struct BinaryParser {
    split: Splitter,
    counters: Counters,
}

impl BinaryParser {
    fn push(&mut self, b: u8) -> Option<Event> {
        let ev = match self.split.push(b) {
            Split::Pending => return None,
            Split::Block([]) => return None, // consecutive delimiters: allowed padding
            Split::Block(block) => match protocol::decode_block(block) {
                Ok(f) => Event::Frame(f),
                Err(e) => Event::Error(e),
            },
            Split::Overflow(e) => Event::Error(e),
        };
        self.split.clear();
        if let Event::Error(e) = &ev {
            self.counters.count(e);
        }
        Some(ev)
    }
}

struct CsvParser {
    split: Splitter,
    counters: Counters,
}

impl CsvParser {
    fn push(&mut self, b: u8) -> Option<Event> {
        let ev = match self.split.push(b) {
            Split::Pending => return None,
            Split::Block(line) => match std::str::from_utf8(line) {
                Ok(text) => match protocol::parse_csv_line(text) {
                    Ok(Some(f)) => Some(Event::Frame(f)),
                    Ok(None) => None,
                    Err(e) => Some(Event::Error(e)),
                },
                Err(e) => Some(Event::Error(FrameError::Csv {
                    field: 0,
                    reason: format!("line is not UTF-8 text (byte {})", e.valid_up_to()),
                })),
            },
            Split::Overflow(e) => Some(Event::Error(e)),
        };
        self.split.clear();
        if let Some(Event::Error(e)) = &ev {
            self.counters.count(e);
        }
        ev
    }
}

/// The streaming decoder; see the module docs.
pub struct FrameDecoder {
    requested: WireMode,
    locked: Option<WireMode>,
    binary: BinaryParser,
    csv: CsvParser,
    expected_channels: Option<usize>,
    ready: VecDeque<Frame>,
    stats: DecoderStats,
    last_sequence: Option<u32>,
    errors_since_frame: bool,
    last_error: Option<FrameError>,
    wrong_count_run: u64,
    last_wrong_count: Option<usize>,
}

impl FrameDecoder {
    /// A decoder for `mode`, accepting frames of any channel count.
    pub fn new(mode: WireMode) -> Self {
        FrameDecoder {
            requested: mode,
            locked: if mode == WireMode::Auto { None } else { Some(mode) },
            binary: BinaryParser { split: Splitter::new(0, MAX_BINARY_BLOCK), counters: Counters::default() },
            csv: CsvParser { split: Splitter::new(b'\n', MAX_CSV_LINE), counters: Counters::default() },
            expected_channels: None,
            ready: VecDeque::new(),
            stats: DecoderStats::default(),
            last_sequence: None,
            errors_since_frame: false,
            last_error: None,
            wrong_count_run: 0,
            last_wrong_count: None,
        }
    }

    /// Reject (count as malformed) frames whose channel count is not `channels`.
    pub fn expect_channels(mut self, channels: usize) -> Self {
        self.expected_channels = Some(channels);
        self
    }

    /// The mode asked for.
    pub fn requested_mode(&self) -> WireMode {
        self.requested
    }

    /// The form in use: the requested one, or in auto mode the detected one (`None` until the
    /// first good frame).
    pub fn detected_mode(&self) -> Option<WireMode> {
        self.locked
    }

    /// Counters so far. In auto mode before detection both readings of the stream count its
    /// bad blocks, and `crc_errors` and `malformed` are the larger count of the two (so
    /// garbage is counted however it was meant); from detection on they are the detected
    /// form's own counts.
    pub fn stats(&self) -> DecoderStats {
        let mut s = self.stats;
        match self.locked {
            Some(WireMode::Binary) => {
                s.crc_errors = self.binary.counters.crc_errors;
                s.malformed = self.binary.counters.malformed;
            }
            Some(WireMode::Csv) => {
                s.crc_errors = self.csv.counters.crc_errors;
                s.malformed = self.csv.counters.malformed;
            }
            _ => {
                let (b, c) = (&self.binary.counters, &self.csv.counters);
                s.crc_errors = b.crc_errors.max(c.crc_errors);
                s.malformed = b.malformed.max(c.malformed);
            }
        }
        s
    }

    /// Well-formed frames in a row (since the last accepted frame) whose channel count was not
    /// the expected one, and the count the last of them carried: a sender built for another
    /// board size, rather than a damaged frame, when the run grows (see
    /// [`FrameDecoder::expect_channels`]).
    pub fn wrong_channel_count_run(&self) -> Option<(u64, usize)> {
        self.last_wrong_count.filter(|_| self.wrong_count_run > 0).map(|n| (self.wrong_count_run, n))
    }

    /// The most recent reason a block was rejected, for diagnostics.
    pub fn last_error(&self) -> Option<&FrameError> {
        self.last_error.as_ref()
    }

    /// Forget the partial block and the sequence history (after reopening a port), keeping
    /// the counters.
    pub fn reset_stream(&mut self) {
        self.binary.split.reset();
        self.csv.split.reset();
        self.last_sequence = None;
    }

    /// Feed bytes; complete frames become available from [`FrameDecoder::next_frame`].
    pub fn push(&mut self, bytes: &[u8]) {
        self.stats.bytes += bytes.len() as u64;
        for &b in bytes {
            match self.locked {
                Some(WireMode::Binary) => {
                    if let Some(ev) = self.binary.push(b) {
                        self.handle(ev);
                    }
                }
                Some(WireMode::Csv) => {
                    if let Some(ev) = self.csv.push(b) {
                        self.handle(ev);
                    }
                }
                _ => {
                    let from_binary = self.binary.push(b);
                    let from_csv = self.csv.push(b);
                    for (mode, ev) in [(WireMode::Binary, from_binary), (WireMode::Csv, from_csv)] {
                        match ev {
                            Some(Event::Frame(f)) if self.locked.is_none() => {
                                self.locked = Some(mode);
                                self.handle(Event::Frame(f));
                            }
                            Some(Event::Error(e)) => {
                                self.errors_since_frame = true;
                                self.last_error = Some(e);
                            }
                            _ => {}
                        }
                    }
                }
            }
        }
    }

    fn handle(&mut self, ev: Event) {
        let frame = match ev {
            Event::Error(e) => {
                self.errors_since_frame = true;
                self.last_error = Some(e);
                return;
            }
            Event::Frame(f) => f,
        };
        if let Some(expected) = self.expected_channels {
            if frame.channels.len() != expected {
                let e = FrameError::ChannelCount { found: frame.channels.len(), expected };
                match self.locked {
                    Some(WireMode::Csv) => self.csv.counters.count(&e),
                    _ => self.binary.counters.count(&e),
                }
                self.errors_since_frame = true;
                self.last_error = Some(e);
                self.wrong_count_run += 1;
                self.last_wrong_count = Some(frame.channels.len());
                return;
            }
        }
        self.wrong_count_run = 0;
        if std::mem::take(&mut self.errors_since_frame) {
            self.stats.resyncs += 1;
        }
        if let Some(last) = self.last_sequence {
            let step = frame.sequence.wrapping_sub(last);
            if step == 1 {
            } else if step != 0 && step <= MAX_SEQUENCE_GAP {
                self.stats.sequence_gaps += 1;
                self.stats.frames_missed += (step - 1) as u64;
            } else {
                self.stats.sequence_restarts += 1;
            }
        }
        self.last_sequence = Some(frame.sequence);
        self.stats.frames += 1;
        self.ready.push_back(frame);
    }

    /// The next complete frame, oldest first.
    pub fn next_frame(&mut self) -> Option<Frame> {
        self.ready.pop_front()
    }

    /// Feed bytes and collect every frame they complete.
    pub fn decode(&mut self, bytes: &[u8]) -> Vec<Frame> {
        self.push(bytes);
        self.ready.drain(..).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::protocol::{encode_csv_line, encode_frame};
    use ldc1614::ChannelReading;

    fn frame(seq: u32) -> Frame {
        Frame {
            sequence: seq,
            timestamp_us: seq * 50_000,
            channels: (0..16).map(|i| ChannelReading::from_word(0x0100_0000 + i * 1000 + seq)).collect(),
        }
    }

    fn wire(seqs: impl IntoIterator<Item = u32>) -> Vec<u8> {
        let mut out = Vec::new();
        for s in seqs {
            encode_frame(&frame(s), &mut out).unwrap();
        }
        out
    }

    #[test]
    fn byte_at_a_time_and_gaps() {
        let bytes = wire([0, 1, 2, 5, 6, 3]);
        let mut d = FrameDecoder::new(WireMode::Binary).expect_channels(16);
        let mut got = Vec::new();
        for b in bytes {
            d.push(&[b]);
            while let Some(f) = d.next_frame() {
                got.push(f.sequence);
            }
        }
        assert_eq!(got, [0, 1, 2, 5, 6, 3]);
        let s = d.stats();
        assert_eq!((s.frames, s.sequence_gaps, s.frames_missed, s.sequence_restarts), (6, 1, 2, 1));
        assert_eq!((s.crc_errors, s.malformed, s.resyncs), (0, 0, 0));
    }

    #[test]
    fn resync_after_garbage_and_mid_stream_start() {
        let full = wire([10, 11, 12]);
        let mut bytes = full[7..].to_vec(); // joined in the middle of frame 10
        bytes.extend_from_slice(&[0x42; 3000]); // a long run without delimiter
        bytes.push(0);
        bytes.extend(wire([13]));
        let mut d = FrameDecoder::new(WireMode::Auto);
        let got: Vec<u32> = d.decode(&bytes).iter().map(|f| f.sequence).collect();
        assert_eq!(got, [11, 12, 13]);
        assert_eq!(d.detected_mode(), Some(WireMode::Binary));
        let s = d.stats();
        assert_eq!(s.frames, 3);
        assert_eq!(s.crc_errors + s.malformed, 2, "{s:?}");
        assert_eq!(s.resyncs, 2);
        assert_eq!(s.bytes, bytes.len() as u64);
    }

    #[test]
    fn csv_auto_detected_with_header_and_bad_line() {
        let mut text = protocol::csv_header(16);
        text.push_str(&encode_csv_line(&frame(1)));
        text.push_str("1,2,garbage\n");
        text.push_str(&encode_csv_line(&frame(2)).replace('\n', "\r\n"));
        let mut d = FrameDecoder::new(WireMode::Auto);
        let got = d.decode(text.as_bytes());
        assert_eq!(got, vec![frame(1), frame(2)]);
        assert_eq!(d.detected_mode(), Some(WireMode::Csv));
        let s = d.stats();
        assert_eq!((s.malformed, s.resyncs, s.crc_errors), (1, 1, 0));
    }

    #[test]
    fn wrong_channel_count_is_malformed() {
        let mut bytes = Vec::new();
        let mut f = frame(1);
        f.channels.truncate(4);
        encode_frame(&f, &mut bytes).unwrap();
        bytes.extend(wire([2]));
        let mut d = FrameDecoder::new(WireMode::Binary).expect_channels(16);
        assert_eq!(d.wrong_channel_count_run(), None);
        let mut first = Vec::new();
        encode_frame(&f, &mut first).unwrap();
        assert!(d.decode(&first).is_empty());
        assert_eq!(d.wrong_channel_count_run(), Some((1, 4)));
        assert_eq!(d.decode(&bytes).len(), 1);
        assert_eq!(d.stats().malformed, 2);
        assert!(matches!(d.last_error(), Some(FrameError::ChannelCount { found: 4, expected: 16 })));
        assert_eq!(d.wrong_channel_count_run(), None, "a good frame ends the run");
        // A sender of 64 channels to a decoder of 16: the run grows frame after frame.
        let mut big = Vec::new();
        for seq in 0..3 {
            let mut g = frame(seq);
            g.channels = (0..64).map(|k| ChannelReading::from_word(1000 + k)).collect();
            encode_frame(&g, &mut big).unwrap();
        }
        assert!(d.decode(&big).is_empty());
        assert_eq!(d.wrong_channel_count_run(), Some((3, 64)));
    }

    #[test]
    fn forced_csv_ignores_binary() {
        let mut d = FrameDecoder::new(WireMode::Csv);
        assert!(d.decode(&wire([1, 2])).is_empty());
        assert_eq!(d.stats().frames, 0);
    }

    #[test]
    fn limits_are_the_largest_frame() {
        assert_eq!(MAX_BINARY_BLOCK, protocol::max_encoded_len());
        let mut f = frame(7);
        f.channels = (0..protocol::MAX_CHANNELS as u32).map(|k| ChannelReading::from_word(u32::MAX - k)).collect();
        let mut bytes = Vec::new();
        encode_frame(&f, &mut bytes).unwrap();
        assert!(bytes.len() - 1 <= MAX_BINARY_BLOCK);
        let line = encode_csv_line(&f);
        assert!(line.len() <= MAX_CSV_LINE, "{}", line.len());
        for (mode, wire) in [(WireMode::Binary, bytes), (WireMode::Csv, line.into_bytes())] {
            let mut d = FrameDecoder::new(mode);
            assert_eq!(d.decode(&wire), vec![f.clone()], "{mode:?}");
            assert_eq!(d.stats().malformed, 0);
        }
    }

    #[test]
    fn a_run_without_delimiter_is_bounded_and_counted_at_once() {
        // 1 MB that never ends a block or a line: held to the limit, counted without waiting
        // for a delimiter, in every mode.
        let run: Vec<u8> = (0..1_000_000u32).map(|i| b'1' + (i % 9) as u8).collect();
        for mode in [WireMode::Binary, WireMode::Csv, WireMode::Auto] {
            let mut d = FrameDecoder::new(mode);
            for piece in run.chunks(4096) {
                assert!(d.decode(piece).is_empty());
                assert!(d.binary.split.buf.len() <= MAX_BINARY_BLOCK, "{mode:?}");
                assert!(d.csv.split.buf.len() <= MAX_CSV_LINE, "{mode:?}");
            }
            assert!(d.binary.split.buf.capacity() <= 2 * MAX_BINARY_BLOCK, "{mode:?}");
            assert!(d.csv.split.buf.capacity() <= 2 * MAX_CSV_LINE, "{mode:?}");
            let s = d.stats();
            assert_eq!(s.malformed, 1, "{mode:?}: {s:?}");
            assert!(matches!(d.last_error(), Some(FrameError::TooLong { .. })), "{mode:?}");
            // The delimiter that finally ends the run counts nothing more; the next good frame
            // is a resync.
            let good = if mode == WireMode::Csv {
                format!("\n{}", encode_csv_line(&frame(3))).into_bytes()
            } else {
                [vec![0], wire([3])].concat()
            };
            assert_eq!(d.decode(&good), vec![frame(3)], "{mode:?}");
            let s = d.stats();
            assert_eq!((s.malformed, s.resyncs, s.frames), (1, 1, 1), "{mode:?}: {s:?}");
        }
    }

    #[test]
    fn auto_mode_counts_garbage_before_detection() {
        // Random bytes hold 0x00 and `\n` about every 256 bytes: auto mode must count the bad
        // blocks as binary mode does, not only the bytes.
        let mut rng = 0x2545_f491_4f6c_dd1du64;
        let bytes: Vec<u8> = (0..200_000)
            .map(|_| {
                rng ^= rng << 13;
                rng ^= rng >> 7;
                rng ^= rng << 17;
                (rng >> 24) as u8
            })
            .collect();
        let mut binary = FrameDecoder::new(WireMode::Binary);
        binary.push(&bytes);
        let mut auto = FrameDecoder::new(WireMode::Auto);
        auto.push(&bytes);
        assert_eq!(auto.detected_mode(), None);
        let (b, a) = (binary.stats(), auto.stats());
        assert!(b.malformed + b.crc_errors > 500, "{b:?}");
        assert!(a.malformed >= b.malformed && a.crc_errors == b.crc_errors, "auto {a:?} binary {b:?}");
        assert_eq!(a.bytes, 200_000);
    }
}
