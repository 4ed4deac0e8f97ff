//! `--web [ADDR]` of `ncasense live` and `ncasense replay`: the session served to the browser
//! dashboard of `ncasense-web` (and JSON lines beside it with `--json`), until the stream
//! ends (a replay stays up), `--frames` is reached or Ctrl-C.

use std::io::Write;
use std::net::SocketAddr;
use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use clap::Args;
use ncasense::device::session::LiveSession;
use ncasense_web::{BoardDrawing, DashboardServer, DriveOptions, Hello, ReplayControl, ServerConfig};

/// The dashboard's options.
#[derive(Args)]
pub struct WebArgs {
    /// Serve the live dashboard in the browser at this address (default 127.0.0.1:8080; port 0
    /// picks a free one). Its address is printed on stderr.
    #[arg(long, num_args = 0..=1, default_missing_value = ncasense_web::DEFAULT_ADDR, value_name = "ADDR")]
    pub web: Option<SocketAddr>,
    /// Allow --web on an address other than loopback: a random access token is printed, and
    /// the page's commands need it.
    #[arg(long)]
    pub web_allow_remote: bool,
    /// With --web-allow-remote: pages without the token may watch (read-only).
    #[arg(long)]
    pub web_public_view: bool,
    /// Folder of the recordings started from the page (one subfolder each).
    #[arg(long, default_value = "recordings")]
    pub web_record_dir: PathBuf,
}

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
    web: &WebArgs,
    source: Source,
    json: bool,
    frames: Option<u64>,
    settle_frames: u64,
) -> Result<()> {
    let token = if addr.ip().is_loopback() {
        None
    } else if web.web_allow_remote {
        Some(format!("{:032x}", rand::random::<u128>()))
    } else {
        bail!("--web {addr}: not a loopback address; binding it needs --web-allow-remote (commands then need a token)");
    };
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
    let config =
        ServerConfig { addr, hello, token: token.clone(), public_view: web.web_public_view, catch_ctrl_c: true };
    let server = DashboardServer::start(config)?;
    let query = token.map(|t| format!("?token={t}")).unwrap_or_default();
    eprintln!("dashboard at http://{}/{query} (Ctrl-C stops)", server.local_addr());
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
