//! `ncasense device ...`: the simulated board, port listing and decoding of captured streams.

use std::path::PathBuf;

use anyhow::Result;
use clap::{Args, Subcommand};
use ncasense::device::capture::DecodedCapture;
use ncasense::device::link::available_ports;
use ncasense::device::simulate::{SimulateSettings, TwinBoard};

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

/// Options of `device simulate`: the twin board's flags and the playback settings.
#[derive(Args)]
pub struct SimulateArgs {
    #[command(flatten)]
    twin: TwinArgs,
    #[command(flatten)]
    settings: SimulateSettings,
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
    let build = &args.twin.build;
    let board = TwinBoard {
        geometry: build.board.geometry(),
        params: build.parameters()?,
        twin_seed: args.twin.twin_seed,
        faults: build.fault_specs()?,
    };
    Ok(args.settings.run(board, &mut std::io::stdout(), &mut std::io::stderr())?)
}

fn decode(args: DecodeArgs) -> Result<()> {
    let capture = DecodedCapture::read(&args.file, args.wire)?;
    capture.write_json_lines(&mut std::io::stdout().lock(), args.frames)?;
    if let Some(e) = &capture.last_error {
        eprintln!("last rejected block: {e}");
    }
    Ok(())
}
