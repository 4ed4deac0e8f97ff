//! The hardware link between the sensor board and the host: the wire protocol the board's
//! micro-controller speaks, its streaming decoder, and (in later submodules) the serial port,
//! the simulated board and live sensing.
//!
//! - [`protocol`]: frames (sequence, time stamp, 16 LDC1614 data words), their COBS-stuffed
//!   binary form with a CRC-32, and the CSV line form; specified for firmware authors in
//!   `docs/wire-protocol.md`;
//! - [`decoder`]: push bytes, pull frames, with counts of CRC failures, malformed blocks,
//!   resyncs and sequence gaps;
//! - [`source`], [`motion`], [`simulator`]: the simulated board: a [`source::ReadingSource`]
//!   scanned while a script or a random walk moves the object, framed and sent with optional
//!   faults and wire damage; [`twin_source::TwinSource`] scans the board twin of
//!   [`ncasense_board`];
//! - [`link`]: serial ports and pseudo-terminals, read on a thread that survives unplugging;
//! - [`session`]: the live session: one frame-stream reader (link, decoder, readings with
//!   baseline, calibration and faults) and the agents run continuously on it;
//! - [`record`]: frames written to disk as they arrive; [`append`]: a labelled recording's
//!   placement added to an existing data set, atomically; [`import`]: a recording of a moving
//!   object made into a motion data set (the truth from its script or camera key frames);
//! - [`playback`]: a simulated board played out to a capture file or, paced, to a terminal;
//!   [`simulate`]: `device simulate` as settings checked up front and run;
//!   [`capture`]: a captured byte stream decoded back into frames and counts;
//! - [`estimates`]: the agents' estimates as an onlooker of separate agent nodes hears them;
//! - [`cobs`] and [`crc`]: the byte stuffing and the checksum.
#![forbid(unsafe_code)]
#![deny(missing_docs)]

pub mod append;
pub mod capture;
pub mod cobs;
pub mod crc;
pub mod decoder;
pub mod estimates;
pub mod import;
pub mod link;
pub mod motion;
pub mod playback;
pub mod protocol;
pub mod record;
pub mod session;
pub mod simulate;
pub mod simulator;
pub mod source;
pub mod twin_source;

pub use decoder::{DecoderStats, FrameDecoder, WireMode};
pub use protocol::{encode_csv_line, encode_frame, Frame, FrameError, BOARD_CHANNELS};
