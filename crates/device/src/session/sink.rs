//! Consumers that ride along with a live session, whatever drives its loop: every processed
//! frame is handed to each [`UpdateSink`] added with [`super::LiveSession::add_sink`] right
//! after the agents ran on it (a ROS 2 bridge, an MCAP recording), so the terminal view, the
//! JSON lines and a replay all feed them the same way.

use super::{FrameUpdate, StreamStats};

/// Why a sink could not take a frame (its own error type, boxed).
pub type SinkError = Box<dyn std::error::Error + Send + Sync>;

/// A consumer of a session's frames; see the module docs.
///
/// `frame` runs on the session's own loop: it must return quickly (hand slow work such as
/// network writes to a thread of its own). An error stops the session
/// ([`super::SessionError::Sink`]).
pub trait UpdateSink: Send {
    /// One processed frame, with the stream's counters after it.
    fn frame(&mut self, update: &FrameUpdate, stream: &StreamStats) -> Result<(), SinkError>;
}
