//! The `ncasense` command-line tool: argument parsing and wiring only; the work is done by the
//! `ncasense` library.

use anyhow::Result;
use clap::{Parser, Subcommand};

mod bench;
mod train;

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
    /// Train an NCA with the pool trainer of the paper.
    Train(train::TrainArgs),
    /// Measure the engine's speed (training step, whole training, forward) and memory.
    Bench(bench::BenchArgs),
}

fn main() -> Result<()> {
    let cli = Cli::parse();
    match cli.command {
        Command::Config => {
            println!("{}", serde_json::to_string_pretty(&ncasense::model::NcaConfig::paper_absolute())?);
        }
        Command::Train(args) => train::run(args)?,
        Command::Bench(args) => bench::run(args)?,
    }
    Ok(())
}
