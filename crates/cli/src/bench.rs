//! `ncasense bench`: the engine's speed and memory (`ncasense::experiments::bench`), with the
//! heap counted by the binary's global allocator.

use anyhow::Result;
use clap::Args;
use ncasense::engine::speed::CountingAlloc;
use ncasense::experiments::bench::{bench, BenchSettings};

/// Counts the heap for the bench's peak-memory figure.
#[global_allocator]
static GLOBAL: CountingAlloc = CountingAlloc;

/// Arguments of `ncasense bench`.
#[derive(Args, Debug)]
pub struct BenchArgs {
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
    /// Timed training steps for the per-step median (after 20 warm-up steps).
    #[arg(long, default_value_t = 300)]
    pub train_steps: usize,
    /// Skip the whole 5000-step training (its figure is then null).
    #[arg(long)]
    pub skip_full_training: bool,
    /// NCA steps per forward run on the large boards.
    #[arg(long, default_value_t = 10)]
    pub forward_steps: usize,
    /// Repeats of each forward measurement (the median is reported).
    #[arg(long, default_value_t = 3)]
    pub repeats: usize,
}

/// Run `ncasense bench`.
pub fn run(args: BenchArgs) -> Result<()> {
    let settings = BenchSettings {
        train_steps: args.train_steps,
        skip_full_training: args.skip_full_training,
        forward_steps: args.forward_steps,
        repeats: args.repeats,
    };
    let report = bench(&settings, &mut |line| {
        if !args.json {
            eprintln!("{line}");
        }
    })?;
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
    }
    Ok(())
}
