//! Running a session to its end for a plain consumer: one JSON line per frame (`ncasense live
//! --json`, `ncasense replay --json`; on boards bigger than 4x4 with `"objects"`, one estimate
//! per contact region), until the stream ends, a frame limit is reached or the
//! process is asked to stop (Ctrl-C's SIGINT, or SIGTERM). Stopping on a signal is a clean end:
//! the loop returns, so the session and its sinks (recording, MCAP file, ROS 2 bridge) are
//! dropped and closed normally instead of the process dying between two writes.

use std::io::Write;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, OnceLock};
use std::time::Duration;

use super::{FrameUpdate, LiveSession, SessionError, StreamStats, Update};

/// How long one wait for the next update lasts before the stop flag is looked at again.
pub const POLL: Duration = Duration::from_millis(100);

/// Set once SIGINT or SIGTERM arrived (after [`catch_interrupts`]).
#[derive(Clone, Debug)]
pub struct StopFlag(Arc<AtomicBool>);

impl StopFlag {
    /// A flag no signal sets (for tests, and for callers that stop the loop themselves).
    pub fn manual() -> Self {
        StopFlag(Arc::new(AtomicBool::new(false)))
    }

    /// Whether a stop was asked for.
    pub fn is_set(&self) -> bool {
        self.0.load(Ordering::SeqCst)
    }

    /// Ask for a stop.
    pub fn set(&self) {
        self.0.store(true, Ordering::SeqCst);
    }
}

/// Why the process's signals could not be caught.
#[derive(Debug, thiserror::Error)]
#[error("cannot catch SIGINT/SIGTERM: {0}")]
pub struct InterruptError(#[from] std::io::Error);

static FLAG: OnceLock<StopFlag> = OnceLock::new();

/// Catch SIGINT (Ctrl-C) and SIGTERM from now on: the first one sets the returned flag (the
/// same flag for every call), a second SIGINT or SIGTERM while the flag is set ends the process
/// at once (exit status 1), for a loop that does not stop.
pub fn catch_interrupts() -> Result<StopFlag, InterruptError> {
    if let Some(flag) = FLAG.get() {
        return Ok(flag.clone());
    }
    let flag = StopFlag::manual();
    for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        // Order matters: the shutdown check runs before the flag is set by the first signal.
        signal_hook::flag::register_conditional_shutdown(signal, 1, flag.0.clone())?;
        signal_hook::flag::register(signal, flag.0.clone())?;
    }
    Ok(FLAG.get_or_init(|| flag).clone())
}

/// Why [`json_lines`] stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RunEnd {
    /// The stream ended.
    Ended,
    /// The frame limit was reached.
    FrameLimit,
    /// The stop flag was set (a signal).
    Interrupted,
}

/// Why [`json_lines`] failed.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The session failed (link, agents, recording, a sink).
    #[error(transparent)]
    Session(#[from] SessionError),
    /// The output could not be written.
    #[error("writing a JSON line: {0}")]
    Output(#[from] std::io::Error),
}

/// One JSON line: the frame's fields, and on boards bigger than 4x4 `"objects"`, one estimate
/// per connected contact region ([`LiveSession::objects`]).
#[derive(serde::Serialize)]
struct FrameLine<'a> {
    #[serde(flatten)]
    frame: &'a FrameUpdate,
    #[serde(skip_serializing_if = "Option::is_none")]
    objects: Option<Vec<[f32; 2]>>,
}

/// Write one JSON line per frame of `session` to `out` (flushed per line) until the stream
/// ends, `frames` lines were written or `stop` is set; `notice` hears the link's news
/// ("connected to ...", why it was lost). Returns why it stopped and the stream's counters.
pub fn json_lines(
    session: &mut LiveSession,
    out: &mut dyn Write,
    frames: Option<u64>,
    stop: &StopFlag,
    notice: &mut dyn FnMut(&str),
) -> Result<(RunEnd, StreamStats), RunError> {
    let mut done = 0u64;
    let end = loop {
        if stop.is_set() {
            break RunEnd::Interrupted;
        }
        if frames.is_some_and(|n| done >= n) {
            break RunEnd::FrameLimit;
        }
        match session.next_update(POLL)? {
            None => {}
            Some(Update::Frame(report)) => {
                let objects = session.objects(&report);
                let line = FrameLine { frame: &report, objects };
                serde_json::to_writer(&mut *out, &line).map_err(std::io::Error::from)?;
                out.write_all(b"\n")?;
                out.flush()?;
                done += 1;
            }
            Some(Update::Connected(p)) => notice(&format!("connected to {p}")),
            Some(Update::Lost(why)) => notice(&why),
            Some(Update::Ended) => break RunEnd::Ended,
        }
    };
    Ok((end, session.stats().stream))
}

/// The counters of a stream as the end of a run prints them.
pub fn stats_line(s: &StreamStats) -> String {
    format!(
        "{} frames; dropped {}, CRC errors {}, malformed {}, resyncs {}, flagged readings {}",
        s.frames, s.dropped, s.crc_errors, s.malformed, s.resyncs, s.flagged
    )
}
