//! What travels on the dashboard's WebSocket, as JSON objects tagged by `type`.
//!
//! Server to page: one [`Hello`] when the page connects (the board's geometry and what the
//! source is), then [`Snapshot`]s (the newest frame, coalesced to the page's pace: the page
//! sends `{"type":"ready"}` after drawing one, and only the newest is sent then), and a
//! [`Reply`] to each command. Page to server: `ready`, and [`ClientMessage::Command`] with an
//! `id` the reply carries back.

use ncasense_device::session::{FrameUpdate, RecordingProgress, StreamStats};
use serde::{Deserialize, Serialize};

/// The longest object label a recording accepts, characters.
pub const MAX_LABEL_CHARS: usize = 32;
/// The slowest and fastest replay speed, times real time.
pub const SPEED_RANGE: std::ops::RangeInclusive<f64> = 0.1..=20.0;

/// The board as the page draws it, mm, board frame of SPEC §1 (origin at the centre, +y up).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BoardDrawing {
    /// Coil rows (row 0 at y < 0, the bottom of the drawing).
    pub rows: usize,
    /// Coil columns.
    pub cols: usize,
    /// Centre-to-centre distance of the coils, mm.
    pub pitch_mm: f64,
    /// Side of a coil, mm.
    pub coil_mm: f64,
}

impl BoardDrawing {
    /// The paper's coil pitch and size on a `rows x cols` board.
    pub fn paper(rows: usize, cols: usize) -> Self {
        let g = ncasense_board::BoardGeometry::PAPER;
        BoardDrawing { rows, cols, pitch_mm: g.pitch, coil_mm: g.coil_size }
    }

    /// Half the board's width and height, mm: a position is on the board when
    /// `|x| <= half_width` and `|y| <= half_height`.
    pub fn half_extent(&self) -> (f64, f64) {
        (self.cols as f64 * self.pitch_mm / 2.0, self.rows as f64 * self.pitch_mm / 2.0)
    }
}

/// What the page is told once, when it connects.
#[derive(Clone, Debug, Serialize)]
pub struct Hello {
    /// The board.
    pub board: BoardDrawing,
    /// Where the frames come from (a port, a recording).
    pub source: String,
    /// The model the agents run.
    pub model: String,
    /// The unit of the readings the agents get (the colour bar's unit).
    pub unit: String,
    /// Whether the source is a replay (the page then shows pause and speed).
    pub replay: bool,
    /// Whether the page may send commands (buttons shown).
    pub control: bool,
}

/// A replay's state, in each snapshot of one.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct ReplayState {
    /// Paused.
    pub paused: bool,
    /// Times real time.
    pub speed: f64,
}

/// The newest frame and the session's state around it.
#[derive(Clone, Debug, Serialize)]
pub struct Snapshot {
    /// Frames processed since the start.
    pub frames: u64,
    /// Seconds since the session started (the x axis of the page's plot).
    pub t_s: f64,
    /// The frame (absent before the first one).
    pub frame: Option<FrameUpdate>,
    /// The stream's counters.
    pub stats: StreamStats,
    /// The true centre of the object, mm, when the source knows it.
    pub truth: Option<[f32; 2]>,
    /// The open recording.
    pub recording: Option<RecordingProgress>,
    /// The link's latest status line.
    pub status: String,
    /// The replay's state, for a replay.
    pub replay: Option<ReplayState>,
}

/// A [`Snapshot`] as it goes on the socket: its fields and, when it brings a new frame, the
/// wall-clock time at which the session handed that frame over.
#[derive(Clone, Debug, Serialize)]
pub struct StampedSnapshot<'a> {
    /// The snapshot.
    #[serde(flatten)]
    pub snapshot: &'a Snapshot,
    /// Milliseconds since the Unix epoch at which the session handed the frame over (decoded,
    /// turned into readings, the agents stepped); the page keeps the distribution of its
    /// drawing time minus this (the dashboard's latency, shown on the page).
    pub decoded_unix_ms: Option<f64>,
}

/// Server to page.
#[derive(Clone, Debug, Serialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum ServerMessage<'a> {
    /// See [`Hello`].
    Hello(&'a Hello),
    /// See [`StampedSnapshot`].
    Snapshot(StampedSnapshot<'a>),
    /// See [`Reply`].
    Reply(&'a Reply),
}

/// The answer to one command.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Reply {
    /// The command's `id`.
    pub id: u64,
    /// Whether it was carried out.
    pub ok: bool,
    /// What happened, or why not (shown on the page).
    pub message: String,
}

/// What the page's buttons ask of the session.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "action", rename_all = "snake_case")]
pub enum Command {
    /// Take a new baseline (the board must be empty) and restart the agents.
    Rebaseline,
    /// Restart the agents from their initial state.
    RestartAgents,
    /// Start recording; with an object, also a one-placement data set labelled with it at
    /// (`x_mm`, `y_mm`).
    StartRecording {
        /// Object name (catalogue name or any label), `1..=MAX_LABEL_CHARS` of `A-Z a-z 0-9 _ -`.
        object: Option<String>,
        /// The object's centre, mm, board frame.
        x_mm: Option<f64>,
        /// The object's centre, mm, board frame.
        y_mm: Option<f64>,
    },
    /// Close the recording.
    StopRecording,
    /// Pause a replay.
    Pause,
    /// Go on with a paused replay.
    Resume,
    /// Set a replay's speed, times real time, within [`SPEED_RANGE`].
    Speed {
        /// Times real time.
        value: f64,
    },
}

/// Page to server.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum ClientMessage {
    /// The page has drawn the last snapshot and takes the next.
    Ready,
    /// A button.
    Command {
        /// Sent back in the reply.
        id: u64,
        /// What to do.
        command: Command,
    },
}

/// Why a command is refused before it reaches the session.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum CommandError {
    /// The object label is empty, too long or has other characters.
    #[error("object label {0:?}: accepted are 1..={MAX_LABEL_CHARS} characters of A-Z a-z 0-9 _ -")]
    Label(String),
    /// A position without an object, or an object without a position.
    #[error("a labelled recording needs the object and both x_mm and y_mm; an unlabelled one none of them")]
    Incomplete,
    /// The position is not finite or off the board.
    #[error("position ({x}, {y}) mm: accepted is a finite point on the board, |x| <= {half_w} and |y| <= {half_h}")]
    OffBoard {
        /// x given, mm.
        x: f64,
        /// y given, mm.
        y: f64,
        /// Half the board's width, mm.
        half_w: f64,
        /// Half the board's height, mm.
        half_h: f64,
    },
    /// A replay speed out of range.
    #[error("speed {0}: accepted range is 0.1..=20 times real time")]
    Speed(f64),
    /// A replay command sent to a live session.
    #[error("pause, resume and speed are for a replay; this is a live session")]
    NotAReplay,
}

impl Command {
    /// Check the command's values for `board` (labels, positions on the board, speeds);
    /// `replay` says whether the source is a replay.
    pub fn validate(&self, board: &BoardDrawing, replay: bool) -> Result<(), CommandError> {
        match self {
            Command::StartRecording { object, x_mm, y_mm } => match (object, x_mm, y_mm) {
                (None, None, None) => Ok(()),
                (Some(object), Some(x), Some(y)) => {
                    let good = |c: char| c.is_ascii_alphanumeric() || c == '_' || c == '-';
                    let chars = object.chars().count();
                    if chars == 0 || chars > MAX_LABEL_CHARS || !object.chars().all(good) {
                        return Err(CommandError::Label(object.clone()));
                    }
                    let (half_w, half_h) = board.half_extent();
                    if !(x.is_finite() && y.is_finite() && x.abs() <= half_w && y.abs() <= half_h) {
                        return Err(CommandError::OffBoard { x: *x, y: *y, half_w, half_h });
                    }
                    Ok(())
                }
                _ => Err(CommandError::Incomplete),
            },
            Command::Pause | Command::Resume if !replay => Err(CommandError::NotAReplay),
            Command::Speed { .. } if !replay => Err(CommandError::NotAReplay),
            Command::Speed { value } if !SPEED_RANGE.contains(value) => Err(CommandError::Speed(*value)),
            _ => Ok(()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn board() -> BoardDrawing {
        BoardDrawing::paper(4, 4)
    }

    fn record(object: Option<&str>, x: Option<f64>, y: Option<f64>) -> Command {
        Command::StartRecording { object: object.map(str::to_string), x_mm: x, y_mm: y }
    }

    #[test]
    fn labels_and_positions_are_checked() {
        assert_eq!(record(None, None, None).validate(&board(), false), Ok(()));
        assert_eq!(record(Some("A"), Some(10.0), Some(-75.0)).validate(&board(), false), Ok(()));
        assert_eq!(record(Some("A"), None, Some(1.0)).validate(&board(), false), Err(CommandError::Incomplete));
        for bad in ["", "a b", "<script>", &"x".repeat(MAX_LABEL_CHARS + 1)] {
            assert!(matches!(
                record(Some(bad), Some(0.0), Some(0.0)).validate(&board(), false),
                Err(CommandError::Label(_))
            ));
        }
        for (x, y) in [(75.1, 0.0), (0.0, -80.0), (f64::NAN, 0.0), (0.0, f64::INFINITY)] {
            let e = record(Some("A"), Some(x), Some(y)).validate(&board(), false).unwrap_err();
            assert!(matches!(e, CommandError::OffBoard { .. }), "{x} {y}: {e}");
        }
    }

    #[test]
    fn replay_commands_need_a_replay_and_a_speed_in_range() {
        assert_eq!(Command::Pause.validate(&board(), false), Err(CommandError::NotAReplay));
        assert_eq!(Command::Pause.validate(&board(), true), Ok(()));
        assert_eq!(Command::Speed { value: 2.0 }.validate(&board(), true), Ok(()));
        assert_eq!(Command::Speed { value: 0.0 }.validate(&board(), true), Err(CommandError::Speed(0.0)));
        assert!(Command::Speed { value: f64::NAN }.validate(&board(), true).is_err());
        assert_eq!(Command::Rebaseline.validate(&board(), false), Ok(()));
    }

    #[test]
    fn commands_parse_from_the_pages_json() {
        let m: ClientMessage = serde_json::from_str(
            r#"{"type":"command","id":7,"command":{"action":"start_recording","object":"L","x_mm":1.5,"y_mm":-2}}"#,
        )
        .unwrap();
        assert_eq!(m, ClientMessage::Command { id: 7, command: record(Some("L"), Some(1.5), Some(-2.0)) });
        let m: ClientMessage = serde_json::from_str(r#"{"type":"ready"}"#).unwrap();
        assert_eq!(m, ClientMessage::Ready);
    }
}
