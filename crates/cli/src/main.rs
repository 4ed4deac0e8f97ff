//! The `ncasense` command-line tool: argument parsing and wiring only; the work is done by the
//! `ncasense` library.

use anyhow::Result;
use clap::{Parser, Subcommand};

mod board;
mod data;
mod infer;
mod swarm;
mod vision;

/// Decentralized sensing with Neural Cellular Automata on sensor arrays.
#[derive(Parser)]
#[command(name = "ncasense", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Print the model configuration of the paper as JSON.
    Config,
    /// Run a weight file on board readings (one per line) and print the estimates as JSON.
    Infer(infer::InferArgs),
    /// The sensor board twin: simulate, calibrate, characterize.
    #[command(subcommand)]
    Board(board::BoardCommand),
    /// Data sets: generate, import the kit, split, threshold, stats.
    #[command(subcommand)]
    Data(data::DataCommand),
    /// Camera ground truth: locate an object in a photo, label placement folders, render test photos.
    Vision(vision::VisionArgs),
    /// Truly decentralized runs: every agent a node with its own clock (in-process or zenoh).
    Swarm(swarm::SwarmArgs),
}

fn main() -> Result<()> {
    let cli = Cli::parse();
    match cli.command {
        Command::Config => {
            println!("{}", serde_json::to_string_pretty(&ncasense::model::NcaConfig::paper_absolute())?);
        }
        Command::Infer(args) => infer::run(args)?,
        Command::Board(cmd) => board::run(cmd)?,
        Command::Data(cmd) => data::run(cmd)?,
        Command::Vision(args) => vision::run(args)?,
        Command::Swarm(args) => swarm::run(args)?,
    }
    Ok(())
}
