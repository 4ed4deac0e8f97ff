//! The live loop of a dashboard: the session's updates published to the pages as they
//! arrive, the pages' commands carried out between them (new baseline, restart the agents,
//! start and stop a recording, a replay's pause and speed), until the stream ends, a frame
//! limit is reached or Ctrl-C (or SIGTERM) arrives.

use std::path::PathBuf;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use ncasense_device::record::PlacementLabel;
use ncasense_device::session::run::{catch_interrupts, StopFlag};
use ncasense_device::session::{
    DatasetConfig, FrameUpdate, LiveSession, RecordingConfig, SessionError, StreamStats, Update,
};

use crate::message::{Command, Snapshot};
use crate::replay::ReplayControl;
use crate::server::{DashboardServer, PendingCommand};

/// What the loop needs besides the session and the server.
#[derive(Clone, Debug)]
pub struct DriveOptions {
    /// Stop after this many frames.
    pub frames: Option<u64>,
    /// The true centre of the object, mm, when the source knows it.
    pub truth: Option<[f32; 2]>,
    /// Folder under which the page's recordings are made (one folder each).
    pub record_root: PathBuf,
    /// Where the frames come from, for a recording's side-car.
    pub source: String,
    /// How readings are made, for a recording's side-car.
    pub reading_scale: String,
    /// Frames after the baseline left out of a labelled recording's data set.
    pub settle_frames: u64,
    /// The replay's controls, for a replay.
    pub replay: Option<ReplayControl>,
    /// Keep serving the last frame after the stream ended, until Ctrl-C.
    pub stay_after_end: bool,
}

/// Why the loop stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DriveEnd {
    /// The stream ended.
    Ended,
    /// The frame limit was reached.
    FrameLimit,
    /// Ctrl-C.
    Interrupted,
}

/// Why the loop failed.
#[derive(Debug, thiserror::Error)]
pub enum DriveError {
    /// The session failed (link, agents, recording).
    #[error(transparent)]
    Session(#[from] SessionError),
    /// The frame consumer beside the page (e.g. JSON lines on stdout) failed.
    #[error("writing a frame: {0}")]
    Output(#[from] std::io::Error),
}

/// Run `session` into `server`'s pages, handing every frame to `on_frame` as well (JSON lines,
/// say); see the module docs. Returns the session's counters at the end with the reason.
pub fn drive(
    session: &mut LiveSession,
    server: &DashboardServer,
    options: &DriveOptions,
    on_frame: &mut dyn FnMut(&FrameUpdate) -> std::io::Result<()>,
) -> Result<(DriveEnd, StreamStats), DriveError> {
    let started = Instant::now();
    let mut state = Snapshot {
        frames: 0,
        t_s: 0.0,
        frame: None,
        stats: session.stats().stream,
        truth: options.truth,
        recording: session.stats().recording,
        status: format!("opening {}", options.source),
        replay: options.replay.as_ref().map(|r| r.state()),
    };
    server.publish(&state);
    let mut ended = false;
    let mut recordings = 0u32;
    // When the newest frame was handed over (the pages measure their latency from it).
    let mut decoded_at = None;
    // SIGTERM as well as Ctrl-C ends the loop cleanly (the session's sinks then close).
    let stop = catch_interrupts().ok();
    let end = loop {
        if server.interrupted() || stop.as_ref().is_some_and(StopFlag::is_set) {
            break DriveEnd::Interrupted;
        }
        let mut changed = false;
        while let Some(pending) = server.next_command() {
            apply(session, pending, options, &mut recordings);
            changed = true;
        }
        let update = if ended {
            std::thread::sleep(Duration::from_millis(50));
            None
        } else {
            session.next_update(Duration::from_millis(50))?
        };
        match update {
            None => {}
            Some(Update::Frame(frame)) => {
                decoded_at = Some(SystemTime::now());
                on_frame(&frame)?;
                state.frames += 1;
                state.frame = Some(*frame);
                changed = true;
            }
            Some(Update::Connected(p)) => (state.status, changed) = (format!("connected to {p}"), true),
            Some(Update::Lost(why)) => (state.status, changed) = (why, true),
            Some(Update::Ended) => {
                (state.status, changed, ended) = ("end of the stream".into(), true, true);
            }
        }
        if changed {
            let stats = session.stats();
            state.t_s = started.elapsed().as_secs_f64();
            state.stats = stats.stream;
            state.recording = stats.recording;
            state.replay = options.replay.as_ref().map(|r| r.state());
            server.publish_decoded(&state, decoded_at);
        }
        if options.frames.is_some_and(|n| state.frames >= n) {
            break DriveEnd::FrameLimit;
        }
        if ended && !options.stay_after_end {
            break DriveEnd::Ended;
        }
    };
    Ok((end, session.stats().stream))
}

/// Carry out one page command on the session and answer the page.
fn apply(session: &mut LiveSession, pending: PendingCommand, options: &DriveOptions, recordings: &mut u32) {
    let result: Result<String, String> = match &pending.command {
        Command::Rebaseline => session
            .rebaseline()
            .map(|()| "taking a new baseline: keep the board empty".into())
            .map_err(|e| e.to_string()),
        Command::RestartAgents => {
            session.restart_agents().map(|()| "agents restarted".into()).map_err(|e| e.to_string())
        }
        Command::StartRecording { object, x_mm, y_mm } => {
            *recordings += 1;
            let unix_s = SystemTime::now().duration_since(UNIX_EPOCH).map(|d| d.as_secs()).unwrap_or(0);
            let name = format!("{}-{unix_s}-{recordings}", object.as_deref().unwrap_or("frames"));
            let dir = options.record_root.join(name);
            let dataset = match (object, x_mm, y_mm) {
                (Some(object), Some(x), Some(y)) => Some(DatasetConfig {
                    label: PlacementLabel {
                        object: object.clone(),
                        x_mm: *x as f32,
                        y_mm: *y as f32,
                        rotation_deg: None,
                    },
                    settle_frames: options.settle_frames,
                    note: format!("recorded live from {} from the dashboard", options.source),
                }),
                _ => None,
            };
            let config = RecordingConfig {
                dir: dir.clone(),
                source: options.source.clone(),
                reading_scale: options.reading_scale.clone(),
                dataset,
            };
            session
                .start_recording(&config)
                .map(|()| format!("recording into {}", dir.display()))
                .map_err(|e| e.to_string())
        }
        Command::StopRecording => match session.stop_recording() {
            Some(p) => Ok(format!("recording closed: {} frames in {}", p.frames, p.dir.display())),
            None => Err("no recording is open".into()),
        },
        Command::Pause | Command::Resume | Command::Speed { .. } => match &options.replay {
            None => Err("pause, resume and speed are for a replay".into()),
            Some(control) => Ok(match &pending.command {
                Command::Pause => {
                    control.set_paused(true);
                    "paused".into()
                }
                Command::Resume => {
                    control.set_paused(false);
                    "playing".into()
                }
                Command::Speed { value } => {
                    control.set_speed(*value);
                    format!("speed {value}x")
                }
                _ => unreachable!("matched above"),
            }),
        },
    };
    match result {
        Ok(message) => pending.done(message),
        Err(message) => pending.refuse(message),
    }
}
