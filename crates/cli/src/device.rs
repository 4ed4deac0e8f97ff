//! `ncasense device ...`: the simulated board, port listing and decoding of captured streams.

use std::io::Write;
use std::path::PathBuf;

use anyhow::{bail, Result};
use clap::{Args, Subcommand, ValueEnum};
use ncasense::device::capture::DecodedCapture;
use ncasense::device::link::{available_ports, PtySender};
use ncasense::device::playback::{check_settings, motion_for, sender_form, stream_paced, write_capture};
use ncasense::device::simulator::{Impairments, Simulator};
use ncasense::device::source::{OverlapModel, ReadingSource};
use ncasense::device::twin_source::TwinSource;

use crate::args::TwinArgs;
use ncasense::device::WireMode;

/// Hardware link commands.
#[derive(Subcommand)]
pub enum DeviceCommand {
    /// Stream frames from a simulated board over a pseudo-terminal (prints its path first).
    Simulate(Box<SimulateArgs>),
    /// List the serial ports the system knows.
    Ports,
    /// Decode a captured byte stream (a file) and print its frames and error counts.
    Decode(DecodeArgs),
}

/// Which board model produces the simulated readings.
#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum SourceArg {
    /// The physics twin of `ncasense board` (the data sets' model).
    Twin,
    /// The small stand-in overlap model of `device::source` (faster, simpler).
    Overlap,
}

/// Options of `device simulate`.
#[derive(Args)]
pub struct SimulateArgs {
    /// Board model.
    #[arg(long, value_enum, default_value_t = SourceArg::Twin)]
    source: SourceArg,
    #[command(flatten)]
    twin: TwinArgs,
    /// JSON file of extra objects the script or walk may name (twin source).
    #[arg(long)]
    objects: Option<PathBuf>,
    /// A JSON list of placements over time (see the `device::motion` docs); without it the
    /// object of --walk wanders at random.
    #[arg(long)]
    script: Option<PathBuf>,
    /// Start the script over after its last entry.
    #[arg(long = "loop")]
    looped: bool,
    /// The object of the random walk (catalogue name).
    #[arg(long, default_value = "A")]
    walk: String,
    /// Typical speed of the random walk, mm/s.
    #[arg(long, default_value_t = 30.0)]
    walk_speed: f64,
    /// Frames per second.
    #[arg(long, default_value_t = 20.0)]
    rate: f64,
    /// Stop after this many frames (default: run until stopped).
    #[arg(long)]
    frames: Option<u64>,
    /// Wire form to send.
    #[arg(long, value_enum, default_value_t = WireMode::Binary)]
    wire: WireMode,
    /// Standard deviation of the sample noise, in codes (default: the twin's parameters; 40
    /// for the overlap model).
    #[arg(long)]
    noise: Option<f64>,
    /// Coils that are dead (code 0, watchdog flag), comma-separated row-major indices.
    #[arg(long, value_delimiter = ',')]
    dead_coils: Vec<usize>,
    /// Chance per channel and frame of a spurious error flag.
    #[arg(long, default_value_t = 0.0)]
    flag_rate: f64,
    /// Chance per frame of flipped bits on the wire.
    #[arg(long, default_value_t = 0.0)]
    corrupt_rate: f64,
    /// Chance per frame of random bytes injected before it.
    #[arg(long, default_value_t = 0.0)]
    garbage_rate: f64,
    /// Chance per frame that it is not sent (the sequence number still advances).
    #[arg(long, default_value_t = 0.0)]
    drop_rate: f64,
    /// Seed of the board's spread, the noise, the walk and the impairments.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Print the true placement of each frame as one JSON line on stdout.
    #[arg(long)]
    truth: bool,
    /// Write the stream to this file as fast as possible instead of a pseudo-terminal.
    #[arg(long)]
    to_file: Option<PathBuf>,
}

/// Options of `device decode`.
#[derive(Args)]
pub struct DecodeArgs {
    /// The captured bytes.
    file: PathBuf,
    /// Wire form.
    #[arg(long, value_enum, default_value_t = WireMode::Auto)]
    wire: WireMode,
    /// Print every frame as a JSON line (otherwise only the counts).
    #[arg(long)]
    frames: bool,
}

/// Run a device subcommand.
pub fn run(command: DeviceCommand) -> Result<()> {
    match command {
        DeviceCommand::Simulate(args) => simulate(*args),
        DeviceCommand::Ports => {
            let ports = available_ports();
            if ports.is_empty() {
                eprintln!("no serial ports found (a pseudo-terminal from `device simulate` is not listed)");
            }
            for p in ports {
                println!("{p}");
            }
            Ok(())
        }
        DeviceCommand::Decode(args) => decode(args),
    }
}

fn simulate(args: SimulateArgs) -> Result<()> {
    let (rows, cols) = (args.twin.build.board.rows, args.twin.build.board.cols);
    check_settings(args.rate, args.noise, rows, cols)?;
    match args.source {
        SourceArg::Overlap => {
            if (rows, cols) != (4, 4) {
                bail!("--source overlap models the paper's 4 x 4 board; use --source twin for --rows {rows} --cols {cols}");
            }
            if !args.twin.build.faults.is_empty() || args.objects.is_some() {
                bail!("--fault and --objects need --source twin (use --dead-coils with the overlap model)");
            }
            let source = OverlapModel::paper(args.seed, args.noise.unwrap_or(40.0));
            stream(source, &args)
        }
        SourceArg::Twin => {
            let mut params = args.twin.build.parameters()?;
            if let Some(noise) = args.noise {
                params.noise_codes = noise;
            }
            params.sample_rate_hz = args.rate;
            let twin = ncasense::board::BoardTwin::new(args.twin.build.board.geometry(), params, args.twin.twin_seed)?
                .with_faults(args.twin.build.fault_specs()?)?;
            let extra = match &args.objects {
                Some(p) => ncasense::board::ObjectShape::from_json_file(p)?,
                None => Vec::new(),
            };
            stream(TwinSource::new(&twin, extra, args.seed), &args)
        }
    }
}

fn stream<S: ReadingSource>(source: S, args: &SimulateArgs) -> Result<()> {
    let impairments = Impairments {
        dead_coils: args.dead_coils.clone(),
        flag_rate: args.flag_rate,
        corrupt_rate: args.corrupt_rate,
        garbage_rate: args.garbage_rate,
        drop_rate: args.drop_rate,
    };
    impairments.validate(source.channels())?;
    let motion = motion_for(&source, args.script.as_deref(), args.looped, &args.walk, args.walk_speed, args.seed)?;
    let wire = sender_form(args.wire)?;
    let mut sim = Simulator::new(source, motion, args.rate, wire, impairments, args.seed);
    let mut stdout = std::io::stdout();
    let truth = args.truth.then_some(&mut stdout as &mut dyn Write);
    if let Some(path) = &args.to_file {
        let Some(frames) = args.frames else { bail!("--to-file needs --frames N") };
        return Ok(write_capture(&mut sim, path, frames, truth)?);
    }
    let mut pty = PtySender::open()?;
    {
        let mut out = std::io::stdout().lock();
        writeln!(out, "{}", pty.path())?;
        out.flush()?;
    }
    eprintln!("simulated board on {} at {} Hz; stop with Ctrl-C", pty.path(), args.rate);
    stream_paced(&mut sim, &mut pty, args.frames, truth, &mut std::io::stderr())?;
    Ok(())
}

fn decode(args: DecodeArgs) -> Result<()> {
    let capture = DecodedCapture::read(&args.file, args.wire)?;
    capture.write_json_lines(&mut std::io::stdout().lock(), args.frames)?;
    if let Some(e) = &capture.last_error {
        eprintln!("last rejected block: {e}");
    }
    Ok(())
}
