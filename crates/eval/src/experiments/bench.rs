//! The engine's speed and memory in the paper's setting and on large boards, with the
//! machine's FMA peak for scale (`ncasense bench`).
//!
//! Figures: median milliseconds per training step (batch 10, 4 x 4, 15..30 NCA steps,
//! forward + backward + Adam, pool 1000, built-in stand-in data); seconds for a whole
//! 5000-step training; forward cell-updates per second on 100 x 100 and 1000 x 1000 boards
//! (fire rate 1, every cell computed; and at the paper's 0.8, where only firing cells compute);
//! the peak memory of the 1000 x 1000 forward; and the share of the FMA peak the 1000 x 1000
//! forward reaches, counting the model's multiply-adds per cell update (7,296 for the paper).
//! The timing method (wall and CPU time, medians, heap accounting) is `ncasense_engine::speed`.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use thiserror::Error;

use ncasense_engine::speed::{self, median, timed, MachinePeak};
use ncasense_engine::{BoardShape, Engine, EngineError, ForwardOptions};
use ncasense_model::{NcaConfig, NcaModel};
use ncasense_train::synthetic::{disc_press, DiscPressConfig};
use ncasense_train::{PoolTrainer, TrainConfig, TrainError};

/// What [`bench`] runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BenchSettings {
    /// Timed training steps for the per-step median (after 20 warm-up steps); at least 1.
    pub train_steps: usize,
    /// Skip the whole 5000-step training (its figures are then `None`).
    pub skip_full_training: bool,
    /// NCA steps per forward run on the 1000 x 1000 board.
    pub forward_steps: usize,
    /// Repeats of each forward measurement (the median is reported; at least 5 on 100 x 100).
    pub repeats: usize,
}

impl Default for BenchSettings {
    /// 300 training steps, the whole training, 10 forward steps, 3 repeats.
    fn default() -> Self {
        BenchSettings { train_steps: 300, skip_full_training: false, forward_steps: 10, repeats: 3 }
    }
}

/// Why the bench stopped.
#[derive(Debug, Error)]
pub enum BenchError {
    /// Training refused or failed.
    #[error("training: {0}")]
    Train(#[from] TrainError),
    /// The engine refused a run.
    #[error("forward: {0}")]
    Engine(#[from] EngineError),
}

/// The figures of one bench run (the JSON `ncasense bench --json` prints).
#[derive(Clone, Debug, PartialEq, Serialize)]
#[allow(missing_docs)] // the names say what each figure is; the module docs give the settings
pub struct BenchReport {
    pub train_step_ms: f64,
    pub train_5000_s: Option<f64>,
    pub forward_100_cell_updates_per_s: f64,
    pub forward_1000_cell_updates_per_s: f64,
    /// Heap at the peak of the 1000 x 1000 forward over the heap before it; `None` when
    /// [`speed::CountingAlloc`] is not the global allocator.
    pub forward_1000_peak_mib: Option<f64>,
    pub train_step_cpu_ms: f64,
    pub train_5000_cpu_s: Option<f64>,
    pub train_mean_nca_steps: f64,
    pub forward_100_cell_updates_per_cpu_s: f64,
    pub forward_1000_cell_updates_per_cpu_s: f64,
    pub forward_100_cell_updates_per_s_fire_0_8: f64,
    pub forward_1000_cell_updates_per_s_fire_0_8: f64,
    pub forward_1000_cell_updates_per_s_parallel: f64,
    pub forward_1000_peak_resident_mib: Option<f64>,
    pub forward_1000_fma_share_of_core_peak_cpu_time: f64,
    pub forward_1000_fma_share_of_peak_wall_time: f64,
    pub fma_peak_per_s: f64,
    pub fma_cores: f64,
    pub multiply_adds_per_cell_update: f64,
    pub clock_ghz: f64,
    pub fma_per_s_one_thread_cpu_time: f64,
    pub fma_per_s_all_threads_cpu_time: f64,
    pub fma_per_s_all_threads_wall_time: f64,
    pub fma_units_per_core: f64,
    pub hardware_threads: usize,
    pub backend: String,
}

/// Cell updates per second of `repeats` forward runs of `steps` steps on one `size x size`
/// board: (median by wall clock, median per core-second of the process's CPU time).
pub fn forward_rate(
    engine: &Engine,
    start: &[f32],
    size: usize,
    steps: usize,
    fire: f32,
    repeats: usize,
) -> Result<(f64, f64), EngineError> {
    let shape = BoardShape::new(1, size, size);
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let (mut walls, mut cpus) = (Vec::new(), Vec::new());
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

/// Run the bench; `say` gets one line of text per stage as it finishes.
pub fn bench(settings: &BenchSettings, say: &mut dyn FnMut(String)) -> Result<BenchReport, BenchError> {
    let m = MachinePeak::measure();
    say(format!(
        "machine: {} hardware threads; clock {:.2} GHz (dependent adds per CPU second); 512-bit FMA on one thread: {:.1} G multiply-adds/s = {} FMA units x 16 lanes x clock; {} threads at once: {:.1} G/s together ({:.1} G/s of wall time) = {} core(s) of FMA units; peak {} x {} x 16 x {:.2} GHz = {:.1} G multiply-adds/s",
        m.threads, m.clock_ghz, m.fma_one_thread / 1e9, m.fma_units, m.threads, m.fma_all_threads_cpu / 1e9,
        m.fma_all_threads_wall / 1e9, m.cores, m.cores, m.fma_units, m.clock_ghz, m.peak / 1e9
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
    let train_steps = settings.train_steps.max(1);
    for _ in 0..train_steps {
        let (r, wall, cpu) = timed(|| trainer.step());
        nca_steps += r?.nca_steps;
        step_wall.push(wall * 1e3);
        step_cpu.push(cpu * 1e3);
    }
    let (train_step_ms, train_step_cpu_ms) = (median(&mut step_wall), median(&mut step_cpu));
    let mean_nca = nca_steps as f64 / train_steps as f64;
    say(format!(
        "training step (batch 10, 4x4, 15..30 steps, fwd+bwd+Adam): median {train_step_ms:.3} ms wall, {train_step_cpu_ms:.3} ms CPU (mean {mean_nca:.1} NCA steps)"
    ));

    // A whole training.
    let full = if settings.skip_full_training {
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
    let (f100, f100_cpu) = forward_rate(&engine, &start100, 100, 20, 1.0, settings.repeats.max(5))?;
    let (f100_08, _) = forward_rate(&engine, &start100, 100, 20, 0.8, settings.repeats.max(5))?;
    say(format!(
        "forward 100x100: {:.2} M cell-updates/s wall ({:.2} M per core-second of CPU time) at fire rate 1; {:.2} M/s wall at fire rate 0.8",
        f100 / 1e6,
        f100_cpu / 1e6,
        f100_08 / 1e6
    ));

    let (steps, repeats) = (settings.forward_steps, settings.repeats);
    let start1000 = start_states(1000)?;
    let heap_before = speed::heap_bytes();
    speed::reset_heap_peak();
    let rss_reset = speed::reset_peak_resident();
    let rss_before = speed::resident_mib();
    let (f1000, f1000_cpu) = forward_rate(&engine, &start1000, 1000, steps, 1.0, repeats)?;
    let heap_peak_mib =
        (heap_before > 0).then(|| speed::heap_peak_bytes().saturating_sub(heap_before) as f64 / (1024.0 * 1024.0));
    let rss_peak = if rss_reset { speed::peak_resident_mib() } else { None };
    let (f1000_08, _) = forward_rate(&engine, &start1000, 1000, steps, 0.8, repeats)?;
    // The same with the forward split over rayon's threads, to show what they give.
    let mut parallel = engine.clone();
    parallel.set_parallel(true);
    let (f1000_par, _) = forward_rate(&parallel, &start1000, 1000, steps, 1.0, repeats)?;
    let share_cpu = f1000_cpu * macs / m.core_peak;
    let share_wall = f1000 * macs / m.peak;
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
        m.core_peak / 1e9,
        share_wall * 100.0,
        m.peak / 1e9
    ));
    let mib = |m: Option<f64>| m.map_or("n/a".into(), |m| format!("{m:.1} MiB"));
    say(format!(
        "forward 1000x1000 memory: {} heap at peak (the run's states and the engine's second buffer, 2 x 57 MiB, plus tiles); peak resident {} of the whole process (before the run: {}, holding the 57 MiB start state)",
        mib(heap_peak_mib),
        mib(rss_peak),
        mib(rss_before)
    ));
    Ok(BenchReport {
        train_step_ms,
        train_5000_s: full.map(|f| f.0),
        forward_100_cell_updates_per_s: f100,
        forward_1000_cell_updates_per_s: f1000,
        forward_1000_peak_mib: heap_peak_mib,
        train_step_cpu_ms,
        train_5000_cpu_s: full.map(|f| f.1),
        train_mean_nca_steps: mean_nca,
        forward_100_cell_updates_per_cpu_s: f100_cpu,
        forward_1000_cell_updates_per_cpu_s: f1000_cpu,
        forward_100_cell_updates_per_s_fire_0_8: f100_08,
        forward_1000_cell_updates_per_s_fire_0_8: f1000_08,
        forward_1000_cell_updates_per_s_parallel: f1000_par,
        forward_1000_peak_resident_mib: rss_peak,
        forward_1000_fma_share_of_core_peak_cpu_time: share_cpu,
        forward_1000_fma_share_of_peak_wall_time: share_wall,
        fma_peak_per_s: m.peak,
        fma_cores: m.cores,
        multiply_adds_per_cell_update: macs,
        clock_ghz: m.clock_ghz,
        fma_per_s_one_thread_cpu_time: m.fma_one_thread,
        fma_per_s_all_threads_cpu_time: m.fma_all_threads_cpu,
        fma_per_s_all_threads_wall_time: m.fma_all_threads_wall,
        fma_units_per_core: m.fma_units,
        hardware_threads: m.threads,
        backend: engine.backend().name().to_string(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The rate counts every cell of every step of the board: a faster machine gives a larger
    /// number, never a non-positive one; both figures are finite.
    #[test]
    fn forward_rate_is_cell_updates_per_second() {
        let model = NcaModel::random(NcaConfig::paper_absolute(), 0.05, &mut ChaCha8Rng::seed_from_u64(3));
        let engine = Engine::new(&model).unwrap();
        let start = engine.initial_states(BoardShape::new(1, 8, 8), &[0.5; 64]).unwrap();
        let (wall, cpu) = forward_rate(&engine, &start, 8, 3, 1.0, 3).unwrap();
        assert!(wall.is_finite() && wall > 0.0 && cpu.is_finite() && cpu > 0.0, "{wall} {cpu}");
        assert!(forward_rate(&engine, &start[..10], 8, 3, 1.0, 1).is_err());
    }
}
