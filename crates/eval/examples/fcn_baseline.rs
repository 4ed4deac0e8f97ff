//! The size-independent centralized baseline (FCN, a departure from the paper) beside the NCA
//! and the CNN: a lean `reproduce` run (the full twin data set, every model trained once with
//! 5000 steps, the accuracy and scalability protocols as the report runs them; fewer fault
//! and noise trials), then the time and peak heap of one whole-board FCN estimate at
//! 1000x1000.
//!
//!     cargo run --release -p ncasense-eval --example fcn_baseline -- [--quick] [--seed N] [--out DIR]
//!
//! With `--out DIR` the report (`report.md`, `results.json`, figures, models) is written there.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use ncasense_baseline::fcn::stream::stream_buffer_bytes;
use ncasense_eval::experiments::reproduce::{reproduce, Silent};
use ncasense_eval::experiments::results::ReproduceSettings;
use ncasense_eval::report::write_run;

/// Counts the heap in use and its peak, so the 1000x1000 estimate's peak can be stated.
struct Counting;

static IN_USE: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let p = unsafe { System.alloc(layout) };
        if !p.is_null() {
            let now = IN_USE.fetch_add(layout.size(), Ordering::Relaxed) + layout.size();
            PEAK.fetch_max(now, Ordering::Relaxed);
        }
        p
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) };
        IN_USE.fetch_sub(layout.size(), Ordering::Relaxed);
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let flag = |name: &str| args.iter().position(|a| a == name).and_then(|i| args.get(i + 1)).cloned();
    let seed: u64 = flag("--seed").map_or(0, |s| s.parse().expect("--seed N"));
    let quick = args.iter().any(|a| a == "--quick");
    let mut settings = if quick { ReproduceSettings::quick(seed) } else { ReproduceSettings::full(seed) };
    // Lean: one training run per model, few fault and noise trials (they are not what this
    // example measures); the accuracy and scalability protocols as the report runs them.
    settings.restarts = 1;
    settings.trials = 5;
    settings.noise_levels = vec![0.0, 0.5];
    settings.additive_noise_fractions = vec![0.0, 0.1];
    settings.convergence_samples = 10;
    let t0 = Instant::now();
    let run = reproduce(&settings, &mut Silent).expect("reproduce");
    let r = &run.results;
    println!("lean reproduce (seed {seed}, quick {quick}) in {:.1} s", t0.elapsed().as_secs_f64());
    println!("\naccuracy on {} test samples of the twin (mm):", settings.accuracy_samples);
    println!("| model | mean | median | sd | training s |\n|---|---|---|---|---|");
    for a in &r.accuracy {
        let s = &a.accuracy.summary;
        let secs = r.training.iter().find(|t| t.model == a.model.label()).map_or(f64::NAN, |t| t.seconds);
        println!("| {} | {:.2} | {:.2} | {:.2} | {secs:.1} |", a.model.label(), s.mean, s.median, s.sd);
    }
    let fcn = r.fcn.as_ref().expect("the FCN stage ran");
    for (a, t) in fcn.accuracy.iter().zip(&fcn.training) {
        let s = &a.accuracy.summary;
        println!("| FCN {} | {:.2} | {:.2} | {:.2} | {:.1} |", a.data.name(), s.mean, s.median, s.sd, t.seconds);
    }
    println!("\nscalability (error in tiles, mean ± sd over {} samples; times per estimate):", settings.scale_samples);
    println!("| N | NCA | FCN | FCN on | FCN s | FCN whole board s | NCA s |\n|---|---|---|---|---|---|---|");
    for p in &fcn.scalability {
        let nca = r.scalability.iter().find(|q| q.size == p.size);
        println!(
            "| {} | {} | {:.3} ± {:.3} | {:?} | {:.2e} | {:.3e} | {} |",
            p.size,
            nca.map_or("–".into(), |q| format!("{:.3} ± {:.3}", q.error_tiles.mean, q.error_tiles.sd)),
            p.error_tiles.mean,
            p.error_tiles.sd,
            p.mode,
            p.seconds_per_board,
            p.whole_board_seconds,
            nca.map_or("–".into(), |q| format!("{:.2e}", q.seconds_per_board)),
        );
    }
    // One whole 1000x1000 board, streamed: time (median of 5) and the heap it adds at peak.
    let (_, model) = run.fcns.iter().find(|(f, _)| f.contains("scalability")).expect("scalability FCN");
    let n = 1000;
    let mut board = vec![0.0f32; n * n];
    for (r, c) in [(500, 500), (500, 501), (501, 500), (502, 500)] {
        board[r * n + c] = 1.0;
    }
    let mut times = Vec::new();
    let base = IN_USE.load(Ordering::Relaxed);
    PEAK.store(base, Ordering::Relaxed);
    let mut estimate = None;
    for _ in 0..5 {
        let t = Instant::now();
        estimate = model.predict(n, n, &board);
        times.push(t.elapsed().as_secs_f64());
    }
    let peak = PEAK.load(Ordering::Relaxed) - base;
    times.sort_by(f64::total_cmp);
    let macs = model.config.multiply_adds_per_cell() as f64 * (n * n) as f64;
    println!(
        "\n1000x1000 whole board, streamed: {:.3} s per estimate (median of 5, {:.2} G multiply-adds/s); \
         heap added at peak {} bytes (buffers {} bytes; the board's readings, {} bytes, are the caller's); estimate {:?}",
        times[2],
        macs / times[2] / 1e9,
        peak,
        stream_buffer_bytes(model, n),
        4 * n * n,
        estimate
    );
    if let Some(dir) = flag("--out") {
        write_run(&run, std::path::Path::new(&dir)).expect("writing the report");
        println!("report written to {dir}");
    }
}
