//! `--web [ADDR]` of `ncasense live` and `ncasense replay`: the session served to the browser
//! dashboard of `ncasense-web` (and JSON lines beside it with `--json`), until the stream
//! ends (a replay stays up), `--frames` is reached or Ctrl-C.

use std::io::Write;
use std::net::SocketAddr;

use anyhow::{Context, Result};
use ncasense::device::session::LiveSession;
use ncasense_web::{BoardDrawing, DashboardServer, DriveOptions, Hello, ReplayControl, WebOptions};

/// What the page shows about the source besides the frames.
pub struct Source {
    /// Port or recording.
    pub name: String,
    /// The model in use.
    pub model: String,
    /// How readings are made.
    pub reading_scale: String,
    /// The object's true centre, when known.
    pub truth: Option<[f32; 2]>,
    /// A replay's controls.
    pub replay: Option<ReplayControl>,
}

/// Serve `session` at `addr` until it ends; JSON lines on stdout too with `json`.
pub fn serve(
    session: &mut LiveSession,
    addr: SocketAddr,
    web: &WebOptions,
    source: Source,
    json: bool,
    frames: Option<u64>,
    settle_frames: u64,
) -> Result<()> {
    let (rows, cols) = session.board();
    let unit = if session.is_calibrated() { "g".to_string() } else { source.reading_scale.clone() };
    let hello = Hello {
        board: BoardDrawing::paper(rows, cols),
        source: source.name.clone(),
        model: source.model,
        unit,
        replay: source.replay.is_some(),
        control: true,
    };
    let config = web.server_config(addr, hello)?;
    let server = DashboardServer::start(config.clone())?;
    eprintln!("{}", ncasense_web::address_line(&server, &config));
    let options = DriveOptions {
        frames,
        truth: source.truth,
        record_root: web.web_record_dir.clone(),
        source: source.name,
        reading_scale: source.reading_scale,
        settle_frames,
        stay_after_end: source.replay.is_some(),
        replay: source.replay,
    };
    let stdout = std::io::stdout();
    let mut print = |frame: &ncasense::device::session::FrameUpdate| -> std::io::Result<()> {
        if json {
            let mut out = stdout.lock();
            serde_json::to_writer(&mut out, frame)?;
            writeln!(out)?;
            out.flush()?;
        }
        Ok(())
    };
    let (end, s) = ncasense_web::drive(session, &server, &options, &mut print).context("dashboard")?;
    server.shutdown();
    eprintln!(
        "{:?}: {} frames; dropped {}, CRC errors {}, malformed {}, resyncs {}, flagged readings {}",
        end, s.frames, s.dropped, s.crc_errors, s.malformed, s.resyncs, s.flagged
    );
    Ok(())
}
