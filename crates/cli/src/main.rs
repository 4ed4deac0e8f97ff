//! The `ncasense` command-line tool: argument parsing and wiring only; the work is done by the
//! `ncasense` library.

use anyhow::Result;
use clap::{Parser, Subcommand};

mod args;
mod bench;
mod board;
mod data;
mod device;
mod eval;
mod export;
mod infer;
mod live;
mod replay;
mod reproduce;
#[cfg(feature = "ros2")]
mod ros;
mod swarm;
mod train;
mod vision;
mod web;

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
    /// Train an NCA with the pool trainer of the paper.
    Train(train::TrainArgs),
    /// The accuracy protocol's figures for a saved model on a data set (mean, median, sd, quartiles, per object).
    Eval(eval::EvalArgs),
    /// Measure the engine's speed (training step, whole training, forward) and memory.
    Bench(bench::BenchArgs),
    /// The sensor board twin: simulate, calibrate, characterize.
    #[command(subcommand)]
    Board(board::BoardCommand),
    /// Data sets: generate, import the kit, split, threshold, stats.
    #[command(subcommand)]
    Data(data::DataCommand),
    /// Firmware: the model as a C header or a Rust module (f32 or int8), or its footprint on a Cortex-M7.
    Export(export::ExportArgs),
    /// What int8 costs: mean error of the f32 model and its int8 quantization on the same test samples.
    Int8Report(export::Int8ReportArgs),
    /// Camera ground truth: locate an object in a photo, label placement folders, render test photos.
    Vision(vision::VisionArgs),
    /// Run the paper's whole evaluation on the board twin's data and write the report.
    Reproduce(reproduce::ReproduceArgs),
    /// The hardware link: simulated board, serial ports, captured streams.
    #[command(subcommand)]
    Device(device::DeviceCommand),
    /// Live sensing from a board or the simulator: readings, agents, estimates.
    Live(live::LiveArgs),
    /// Play a recording of `live --record` at its pace (--rate, --loop) to --web, --json, --ros2 or the terminal view.
    Replay(replay::ReplayArgs),
    /// Truly decentralized runs: every agent a node with its own clock (in-process or zenoh).
    Swarm(Box<swarm::SwarmArgs>),
}

fn main() -> Result<()> {
    let cli = Cli::parse();
    match cli.command {
        Command::Config => {
            println!("{}", serde_json::to_string_pretty(&ncasense::model::NcaConfig::paper_absolute())?);
        }
        Command::Infer(args) => infer::run(args)?,
        Command::Train(args) => train::run(args)?,
        Command::Eval(args) => eval::run(args)?,
        Command::Bench(args) => bench::run(args)?,
        Command::Board(cmd) => board::run(cmd)?,
        Command::Data(cmd) => data::run(cmd)?,
        Command::Export(args) => export::run_export(args)?,
        Command::Int8Report(args) => export::run_int8_report(args)?,
        Command::Vision(args) => vision::run(args)?,
        Command::Reproduce(args) => reproduce::run(args)?,
        Command::Device(command) => device::run(command)?,
        Command::Live(args) => live::run(args)?,
        Command::Replay(args) => replay::run(args)?,
        Command::Swarm(args) => swarm::run(*args)?,
    }
    Ok(())
}
