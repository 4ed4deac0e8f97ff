//! `ncasense bench`: the engine's speed and memory in the paper's setting and on large boards,
//! with the machine's FMA peak for scale.
//!
//! Figures: median milliseconds per training step (batch 10, 4 x 4, 15..30 NCA steps,
//! forward + backward + Adam, pool 1000, built-in stand-in data); seconds for a whole
//! 5000-step training; forward cell-updates per second on 100 x 100 and 1000 x 1000 boards
//! (fire rate 1, every cell computed; and at the paper's 0.8, where only firing cells compute);
//! the peak memory of the 1000 x 1000 forward; and the share of the FMA peak the 1000 x 1000
//! forward reaches, counting the model's multiply-adds per cell update (7,296 for the paper).

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use anyhow::Result;
use clap::Args;
use ncasense::engine::speed;
use ncasense::engine::{BoardShape, Engine, ForwardOptions};
use ncasense::model::{NcaConfig, NcaModel};
use ncasense::train::synthetic::{disc_press, DiscPressConfig};
use ncasense::train::{PoolTrainer, TrainConfig};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde_json::json;

/// Heap accounting: current and peak bytes allocated through the global allocator.
struct CountingAlloc;

static CURRENT: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);

// SAFETY: defers to the system allocator; only counts.
unsafe impl GlobalAlloc for CountingAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let p = System.alloc(layout);
        if !p.is_null() {
            let now = CURRENT.fetch_add(layout.size(), Ordering::Relaxed) + layout.size();
            PEAK.fetch_max(now, Ordering::Relaxed);
        }
        p
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        System.dealloc(ptr, layout);
        CURRENT.fetch_sub(layout.size(), Ordering::Relaxed);
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let p = System.realloc(ptr, layout, new_size);
        if !p.is_null() {
            if new_size >= layout.size() {
                let now = CURRENT.fetch_add(new_size - layout.size(), Ordering::Relaxed) + new_size - layout.size();
                PEAK.fetch_max(now, Ordering::Relaxed);
            } else {
                CURRENT.fetch_sub(layout.size() - new_size, Ordering::Relaxed);
            }
        }
        p
    }
}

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

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n == 0 {
        f64::NAN
    } else if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    }
}

/// Wall-clock and CPU-time seconds of `f` (the process's CPU time: all its threads).
fn timed<T>(f: impl FnOnce() -> T) -> (T, f64, f64) {
    let cpu = speed::process_cpu_seconds();
    let t = Instant::now();
    let r = f();
    let wall = t.elapsed().as_secs_f64();
    let cpu = match (cpu, speed::process_cpu_seconds()) {
        (Some(a), Some(b)) => b - a,
        _ => wall,
    };
    (r, wall, cpu)
}

/// Cell updates per second of `repeats` forward runs of `steps` steps on one `size x size`
/// board: (median by wall clock, median per core-second of the process's CPU time).
fn forward_rate(
    engine: &Engine,
    start: &[f32],
    size: usize,
    steps: usize,
    fire: f32,
    repeats: usize,
) -> Result<(f64, f64)> {
    let shape = BoardShape::new(1, size, size);
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut walls = Vec::new();
    let mut cpus = Vec::new();
    let mut s = start.to_vec();
    for _ in 0..repeats.max(1) {
        s.copy_from_slice(start);
        let (r, wall, cpu) = timed(|| engine.forward(shape, &mut s, steps, &ForwardOptions::rate(fire), &mut rng));
        r?;
        walls.push(wall);
        cpus.push(cpu);
    }
    let n = (size * size * steps) as f64;
    Ok((n / median(&mut walls), n / median(&mut cpus)))
}

/// Run `ncasense bench`.
pub fn run(args: BenchArgs) -> Result<()> {
    let say = |s: String| {
        if !args.json {
            eprintln!("{s}");
        }
    };
    // The machine, timed by CPU time; the best of several runs (other processes only ever
    // slow a run down, so the fastest is the least disturbed).
    let ghz = (0..3)
        .map(|_| {
            let (_, _, cpu) = timed(|| speed::clock_ghz(500_000_000));
            0.5 / cpu // 5e8 dependent adds, one per cycle
        })
        .fold(0.0f64, f64::max);
    let fma_iters = 5_000_000usize;
    let fma1 = (0..9)
        .map(|_| {
            let (_, _, cpu) = timed(|| speed::fma_rate_one_thread(fma_iters));
            (fma_iters * 24 * 16) as f64 / cpu
        })
        .fold(0.0f64, f64::max);
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let (fma_all_wall, fma_all_cpu) = speed::fma_rate_threads(threads, fma_iters);
    let fma_units = (fma1 / 16.0 / (ghz * 1e9)).round().max(1.0);
    // Physical cores that deliver FMA throughput: hyper-thread siblings share one core's units.
    let cores = (fma_all_cpu / fma1).round().clamp(1.0, threads as f64);
    let core_peak = fma_units * 16.0 * ghz * 1e9;
    let theoretical = cores * core_peak;
    say(format!(
        "machine: {threads} hardware threads; clock {ghz:.2} GHz (dependent adds per CPU second); 512-bit FMA on one thread: {:.1} G multiply-adds/s = {fma_units} FMA units x 16 lanes x clock; {threads} threads at once: {:.1} G/s together ({:.1} G/s of wall time) = {cores} core(s) of FMA units; peak {cores} x {fma_units} x 16 x {ghz:.2} GHz = {:.1} G multiply-adds/s",
        fma1 / 1e9,
        fma_all_cpu / 1e9,
        fma_all_wall / 1e9,
        theoretical / 1e9
    ));

    // Training step, the paper's setting.
    let data = disc_press(&DiscPressConfig { samples: 1000, ..Default::default() });
    let cfg = TrainConfig { steps: usize::MAX, seed: 1, ..Default::default() };
    let mut trainer = PoolTrainer::new(NcaConfig::paper_absolute(), cfg, &data)?;
    for _ in 0..20 {
        trainer.step()?;
    }
    let (mut step_wall, mut step_cpu) = (Vec::new(), Vec::new());
    let mut nca_steps = 0usize;
    for _ in 0..args.train_steps.max(1) {
        let (r, wall, cpu) = timed(|| trainer.step());
        nca_steps += r?.nca_steps;
        step_wall.push(wall * 1e3);
        step_cpu.push(cpu * 1e3);
    }
    let train_step_ms = median(&mut step_wall);
    let train_step_cpu_ms = median(&mut step_cpu);
    let mean_nca = nca_steps as f64 / args.train_steps.max(1) as f64;
    say(format!(
        "training step (batch 10, 4x4, 15..30 steps, fwd+bwd+Adam): median {train_step_ms:.3} ms wall, {train_step_cpu_ms:.3} ms CPU (mean {mean_nca:.1} NCA steps)"
    ));

    // A whole training.
    let full = if args.skip_full_training {
        None
    } else {
        let cfg = TrainConfig { seed: 2, ..Default::default() };
        let mut trainer = PoolTrainer::new(NcaConfig::paper_absolute(), cfg, &data)?;
        let (r, wall, cpu) = timed(|| trainer.run(|_| {}));
        r?;
        say(format!(
            "whole training (5000 steps): {wall:.2} s wall, {cpu:.2} s CPU; final loss (mean of last 100) {:.1}",
            trainer.curve().tail_mean(100)
        ));
        Some((wall, cpu))
    };

    // Forward on large boards (random weights of small scale keep the values bounded).
    let model = NcaModel::random(NcaConfig::paper_absolute(), 0.05, &mut ChaCha8Rng::seed_from_u64(3));
    let engine = Engine::new(&model)?;
    let macs = engine.mlp_multiply_adds() as f64;
    let start_states = |size: usize| {
        let readings: Vec<f32> = (0..size * size).map(|i| ((i * 7919) % 101) as f32 / 100.0).collect();
        engine.initial_states(BoardShape::new(1, size, size), &readings)
    };
    let start100 = start_states(100)?;
    let (f100, f100_cpu) = forward_rate(&engine, &start100, 100, 20, 1.0, args.repeats.max(5))?;
    let (f100_08, _) = forward_rate(&engine, &start100, 100, 20, 0.8, args.repeats.max(5))?;
    say(format!(
        "forward 100x100: {:.2} M cell-updates/s wall ({:.2} M per core-second of CPU time) at fire rate 1; {:.2} M/s wall at fire rate 0.8",
        f100 / 1e6,
        f100_cpu / 1e6,
        f100_08 / 1e6
    ));

    let start1000 = start_states(1000)?;
    let heap_before = CURRENT.load(Ordering::Relaxed);
    PEAK.store(heap_before, Ordering::Relaxed);
    let rss_reset = speed::reset_peak_resident();
    let rss_before = speed::resident_mib();
    let (f1000, f1000_cpu) = forward_rate(&engine, &start1000, 1000, args.forward_steps, 1.0, args.repeats)?;
    let heap_peak_mib = (PEAK.load(Ordering::Relaxed) - heap_before) as f64 / (1024.0 * 1024.0);
    let rss_peak = if rss_reset { speed::peak_resident_mib() } else { None };
    let (f1000_08, _) = forward_rate(&engine, &start1000, 1000, args.forward_steps, 0.8, args.repeats)?;
    // The same with the forward split over rayon's threads, to show what they give.
    let mut parallel = engine.clone();
    parallel.set_parallel(true);
    let (f1000_par, _) = forward_rate(&parallel, &start1000, 1000, args.forward_steps, 1.0, args.repeats)?;
    let share_cpu = f1000_cpu * macs / core_peak;
    let share_wall = f1000 * macs / theoretical;
    say(format!(
        "forward 1000x1000: {:.2} M cell-updates/s wall ({:.2} M per core-second of CPU time) at fire rate 1; {:.2} M/s wall at fire rate 0.8",
        f1000 / 1e6,
        f1000_cpu / 1e6,
        f1000_08 / 1e6
    ));
    say(format!(
        "forward 1000x1000 on rayon's {} threads (Engine::set_parallel): {:.2} M cell-updates/s wall (one thread, the default: {:.2} M/s)",
        rayon::current_num_threads(),
        f1000_par / 1e6,
        f1000 / 1e6
    ));
    say(format!(
        "FMA share (1000x1000, {macs} MLP multiply-adds per update): {:.0} % of one core's peak per core-second of CPU time ({:.1} of {:.1} G/s); {:.0} % of the machine's peak ({:.1} G/s) in wall time",
        share_cpu * 100.0,
        f1000_cpu * macs / 1e9,
        core_peak / 1e9,
        share_wall * 100.0,
        theoretical / 1e9
    ));
    say(format!(
        "forward 1000x1000 memory: {heap_peak_mib:.1} MiB heap at peak (the run's states and the engine's second buffer, 2 x 57 MiB, plus tiles); peak resident {} of the whole process (before the run: {}, holding the 57 MiB start state)",
        rss_peak.map_or("n/a".into(), |m| format!("{m:.1} MiB")),
        rss_before.map_or("n/a".into(), |m| format!("{m:.1} MiB"))
    ));
    if args.json {
        let v = json!({
            "train_step_ms": train_step_ms,
            "train_5000_s": full.map(|f| f.0),
            "forward_100_cell_updates_per_s": f100,
            "forward_1000_cell_updates_per_s": f1000,
            "forward_1000_peak_mib": heap_peak_mib,
            "train_step_cpu_ms": train_step_cpu_ms,
            "train_5000_cpu_s": full.map(|f| f.1),
            "train_mean_nca_steps": mean_nca,
            "forward_100_cell_updates_per_cpu_s": f100_cpu,
            "forward_1000_cell_updates_per_cpu_s": f1000_cpu,
            "forward_100_cell_updates_per_s_fire_0_8": f100_08,
            "forward_1000_cell_updates_per_s_fire_0_8": f1000_08,
            "forward_1000_cell_updates_per_s_parallel": f1000_par,
            "forward_1000_peak_resident_mib": rss_peak,
            "forward_1000_fma_share_of_core_peak_cpu_time": share_cpu,
            "forward_1000_fma_share_of_peak_wall_time": share_wall,
            "fma_peak_per_s": theoretical,
            "fma_cores": cores,
            "multiply_adds_per_cell_update": macs,
            "clock_ghz": ghz,
            "fma_per_s_one_thread_cpu_time": fma1,
            "fma_per_s_all_threads_cpu_time": fma_all_cpu,
            "fma_per_s_all_threads_wall_time": fma_all_wall,
            "fma_units_per_core": fma_units,
            "hardware_threads": threads,
            "backend": engine.backend().name(),
        });
        println!("{v}");
    }
    Ok(())
}
