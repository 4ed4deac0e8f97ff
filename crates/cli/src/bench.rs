//! `ncasense bench`: the engine's speed and memory (`ncasense::experiments::bench`), with the
//! heap counted by the binary's global allocator.

use anyhow::Result;
use clap::Args;
use ncasense::engine::speed::CountingAlloc;
use ncasense::experiments::bench::{bench, BenchSettings};

/// Counts the heap for the bench's peak-memory figure.
#[global_allocator]
static GLOBAL: CountingAlloc = CountingAlloc;

/// The most timed training steps and forward NCA steps of a bench (`--train-steps`,
/// `--forward-steps`; `MAX_STEPS`).
const MAX_BENCH_STEPS: u64 = 100_000;

/// The most repeats of a forward measurement (`--repeats`).
const MAX_BENCH_REPEATS: u64 = 1_000;

/// Arguments of `ncasense bench`.
#[derive(Args, Debug)]
pub struct BenchArgs {
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
    /// Timed training steps for the per-step median (after 20 warm-up steps), 1..=100000.
    #[arg(long, default_value_t = 300, value_parser = crate::args::count(1, MAX_BENCH_STEPS))]
    pub train_steps: usize,
    /// Skip the whole 5000-step training (its figure is then null).
    #[arg(long)]
    pub skip_full_training: bool,
    /// NCA steps per forward run on the large boards, 1..=100000 (MAX_STEPS).
    #[arg(long, default_value_t = 10, value_parser = crate::args::count(1, MAX_BENCH_STEPS))]
    pub forward_steps: usize,
    /// Repeats of each forward measurement (the median is reported), 1..=1000.
    #[arg(long, default_value_t = 3, value_parser = crate::args::count(1, MAX_BENCH_REPEATS))]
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
