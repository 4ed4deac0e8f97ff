//! `ncasense replay RECORDING_DIR --web`: a recording of `ncasense live --record` played into a
//! live session at its recorded pace (pause and speed on the page), the agents running on it,
//! shown by the dashboard; a labelled recording's placement is the truth on the page.

use std::path::PathBuf;

use anyhow::{bail, Result};
use clap::Args;
use ncasense::device::link::link_channel;
use ncasense::device::session::{LiveSession, SessionConfig};
use ncasense_web::{spawn_player, Recording, ReplayControl, SPEED_RANGE};

use crate::web::{serve, Source, WebArgs};
use ncasense::device::session::{BoardOptions, PortOptions};

/// Options of `ncasense replay`.
#[derive(Args)]
pub struct ReplayArgs {
    /// Folder of a recording (`frames.csv`, `recording.json`).
    pub dir: PathBuf,
    /// Times real time at the start (0.1..=20).
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
    #[command(flatten)]
    pub board: BoardOptions,
    #[command(flatten)]
    pub readings: PortOptions,
    /// Trained model (safetensors); default: untrained with the paper's initialisation.
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// NCA steps per frame.
    #[arg(long, default_value_t = 2)]
    pub steps_per_frame: usize,
    /// Seed of the agents' fire mask (and of the untrained model).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// One JSON line per frame on stdout too.
    #[arg(long)]
    pub json: bool,
    /// Stop after this many frames (default: serve until Ctrl-C).
    #[arg(long)]
    pub frames: Option<u64>,
    #[command(flatten)]
    pub web: WebArgs,
    #[cfg(feature = "ros2")]
    #[command(flatten)]
    pub ros: crate::ros::RosArgs,
}

/// Run `ncasense replay`.
pub fn run(args: ReplayArgs) -> Result<()> {
    let Some(addr) = args.web.web else {
        bail!("ncasense replay shows the recording in the browser: give --web [ADDR]")
    };
    if !SPEED_RANGE.contains(&args.speed) {
        bail!("--speed {}: accepted range is 0.1..=20 times real time", args.speed);
    }
    let recording = Recording::read(&args.dir)?;
    let coils = args.board.rows * args.board.cols;
    if recording.info.channels != coils {
        bail!(
            "{}: {} channels per frame, but --rows {} --cols {} is {coils} coils",
            args.dir.display(),
            recording.info.channels,
            args.board.rows,
            args.board.cols
        );
    }
    let name = args.dir.display().to_string();
    let (stream, scale) = args.readings.stream(&name, &args.board)?;
    let (model, model_name) = crate::live::load_model(args.model.as_deref(), args.seed)?;
    let config = SessionConfig {
        stream,
        model,
        steps_per_frame: args.steps_per_frame,
        seed: args.seed,
        flip_rows: args.board.flip_rows,
        recording: None,
    };
    let (events, link) = link_channel();
    let mut session = LiveSession::from_events(link, config)?;
    #[cfg(feature = "ros2")]
    let bridge = args.ros.attach(&mut session, None, &name, args.readings.codes_per_unit)?;
    let control = ReplayControl::new(args.speed);
    let truth = recording.truth;
    let player = spawn_player(recording, control.clone(), events);
    let source = Source { name, model: model_name, reading_scale: scale, truth, replay: Some(control.clone()) };
    let result = serve(&mut session, addr, &args.web, source, args.json, args.frames, 0);
    control.stop();
    #[cfg(feature = "ros2")]
    crate::ros::report(bridge);
    drop(session);
    let _ = player.join();
    result
}
