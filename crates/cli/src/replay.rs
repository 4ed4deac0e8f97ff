//! `ncasense replay RECORDING_DIR`: a recording of `ncasense live --record` played into a live
//! session at its recorded pace (times `--rate`, again and again with `--loop`), the agents
//! running on it, to the consumers of `live`: the dashboard (`--web`, with pause and speed; a
//! labelled recording's placement is the truth on the page), JSON lines (`--json`), ROS 2
//! (`--ros2`) or the terminal view.

use std::path::PathBuf;

use anyhow::{bail, Result};
use clap::Args;
use ncasense::device::link::link_channel;
use ncasense::device::session::LiveSession;
use ncasense_tui::Labels;
use ncasense_web::{spawn_player, Recording, ReplayControl, SPEED_RANGE};

use crate::web::{serve, Source};

/// Options of `ncasense replay`.
#[derive(Args)]
pub struct ReplayArgs {
    /// Folder of a recording (`frames.csv`, `recording.json`).
    pub dir: PathBuf,
    /// Times real time at the start (0.1..=20).
    #[arg(long, visible_alias = "rate", default_value_t = 1.0)]
    pub speed: f64,
    /// Play the recording again from its start when it ends (until --frames or Ctrl-C).
    #[arg(long = "loop")]
    pub repeat: bool,
    #[command(flatten)]
    pub session: crate::live::SessionArgs,
    /// One JSON line per frame on stdout (beside --web; instead of the terminal view).
    #[arg(long)]
    pub json: bool,
}

/// Run `ncasense replay`.
pub fn run(args: ReplayArgs) -> Result<()> {
    if !SPEED_RANGE.contains(&args.speed) {
        bail!("--speed {}: accepted range is 0.1..=20 times real time", args.speed);
    }
    let recording = Recording::read(&args.dir)?;
    let coils = args.session.board.rows * args.session.board.cols;
    if recording.info.channels != coils {
        bail!(
            "{}: {} channels per frame, but --rows {} --cols {} is {coils} coils",
            args.dir.display(),
            recording.info.channels,
            args.session.board.rows,
            args.session.board.cols
        );
    }
    let name = args.dir.display().to_string();
    let (config, labels) = args.session.config(&name)?;
    let (events, link) = link_channel();
    let mut session = LiveSession::from_events(link, config)?;
    #[cfg(feature = "ros2")]
    let bridge = args.session.ros.attach(&mut session, None, &name, args.session.readings.codes_per_unit)?;
    let control = ReplayControl::new(args.speed).with_loop(args.repeat);
    let truth = recording.truth;
    let player = spawn_player(recording, control.clone(), events);
    let result = if let Some(addr) = args.session.web.web {
        let Labels { model, readings: reading_scale } = labels;
        let source = Source { name, model, reading_scale, truth, replay: Some(control.clone()) };
        serve(&mut session, addr, &args.session.web, source, args.json, args.session.frames, 0)
    } else if args.json {
        crate::live::run_json(&mut session, args.session.frames)
    } else {
        ncasense_tui::run_view(&mut session, &labels, &name, args.session.frames).map_err(Into::into)
    };
    control.stop();
    #[cfg(feature = "ros2")]
    crate::ros::report(bridge);
    drop(session);
    let _ = player.join();
    result
}
