//! Real-time runs: each group of nodes gets one OS thread that sleeps until the next event of
//! its priority queue (a node's tick, a delayed delivery, a fault) or until a frame arrives on
//! its transport. Nodes tick on their own jittered, drifting timers; nothing is synchronised.
//! One agent per group gives one thread (or process) per agent; a 1,024-agent board runs on a
//! handful of threads.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use ncasense_model::NcaModel;

use crate::cpu::{process_cpu_time, thread_cpu_time};
use crate::group::{GroupConfig, GroupStats, NodeGroup};
use crate::message::{CellId, StateMessage, MAX_FRAME_BYTES};
use crate::observe::Observation;
use crate::sensor::SensorFeed;
use crate::transport::inproc::inproc_network;
use crate::transport::{Transport, TransportError, TransportGroup};
use crate::view::BoardView;
use crate::SwarmError;

/// Longest a worker sleeps before looking at its stop flag.
const IDLE: Duration = Duration::from_millis(20);

/// Counters and resource use of a finished run.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RunStats {
    /// Counters summed over the groups.
    pub stats: GroupStats,
    /// Wall time from start to stop.
    pub wall: Duration,
    /// CPU time of the whole process over the run (transport threads included).
    pub process_cpu: Option<Duration>,
    /// CPU time of the worker threads alone.
    pub worker_cpu: Option<Duration>,
}

impl RunStats {
    /// Messages published per agent per second.
    pub fn messages_per_agent_per_second(&self) -> f64 {
        self.stats.published as f64 / self.stats.agents.max(1) as f64 / self.wall.as_secs_f64().max(1e-9)
    }

    /// Messages delivered into a mailbox per agent per second.
    pub fn deliveries_per_agent_per_second(&self) -> f64 {
        self.stats.delivered as f64 / self.stats.agents.max(1) as f64 / self.wall.as_secs_f64().max(1e-9)
    }

    /// Share of one CPU core used per agent (process CPU time / wall time / agents).
    pub fn cpu_per_agent(&self) -> Option<f64> {
        self.process_cpu.map(|c| c.as_secs_f64() / self.wall.as_secs_f64().max(1e-9) / self.stats.agents.max(1) as f64)
    }

    /// Worker-thread CPU per agent (the update rule and the runtime, without transport threads).
    pub fn worker_cpu_per_agent(&self) -> Option<f64> {
        self.worker_cpu.map(|c| c.as_secs_f64() / self.wall.as_secs_f64().max(1e-9) / self.stats.agents.max(1) as f64)
    }
}

struct WorkerResult {
    stats: GroupStats,
    cpu: Option<Duration>,
}

/// A running swarm.
pub struct Swarm {
    stop: Arc<AtomicBool>,
    workers: Vec<JoinHandle<Result<WorkerResult, SwarmError>>>,
    view: Arc<BoardView>,
    feed: Arc<dyn SensorFeed>,
    start: Instant,
    cpu_at_start: Option<Duration>,
    timeout: Duration,
}

impl Swarm {
    /// Start one worker thread per group, each driving its cells over its transport.
    /// Fault times count from this call.
    pub fn start(
        model: Arc<NcaModel>,
        feed: Arc<dyn SensorFeed>,
        config: GroupConfig,
        groups: Vec<TransportGroup>,
    ) -> Result<Swarm, SwarmError> {
        crate::check_run(&model, &config.board, &config.clock, &config.faults)?;
        model.rule()?;
        let mut seen = vec![false; config.board.cells()];
        for (cells, _) in &groups {
            for &c in cells {
                if !config.board.contains(c) {
                    return Err(SwarmError::Transport(TransportError::Config(format!("cell {c} is off the board"))));
                }
                let i = config.board.index(c);
                if std::mem::replace(&mut seen[i], true) {
                    return Err(SwarmError::Transport(TransportError::Config(format!("cell {c} is in two groups"))));
                }
            }
        }
        let stop = Arc::new(AtomicBool::new(false));
        let view = Arc::new(BoardView::new(config.board));
        let cpu_at_start = process_cpu_time();
        let start = Instant::now();
        let mut workers = Vec::with_capacity(groups.len());
        for (k, (cells, transport)) in groups.into_iter().enumerate() {
            let mut cfg = config.clone();
            cfg.seed = config.seed.wrapping_add(0x9E37_79B9_7F4A_7C15u64.wrapping_mul(k as u64 + 1));
            let (model, feed, view, stop) = (model.clone(), feed.clone(), view.clone(), stop.clone());
            let handle = std::thread::Builder::new()
                .name(format!("swarm-{k}"))
                .spawn(move || worker(model, feed, cfg, cells, transport, view, stop, start))
                .map_err(|e| SwarmError::Transport(TransportError::Config(format!("cannot start a thread: {e}"))))?;
            workers.push(handle);
        }
        Ok(Swarm { stop, workers, view, feed, start, cpu_at_start, timeout: config.timeout })
    }

    /// Start a whole board over the in-process transport on `threads` worker threads
    /// (contiguous row-major blocks of cells).
    pub fn start_inproc(
        model: Arc<NcaModel>,
        feed: Arc<dyn SensorFeed>,
        config: GroupConfig,
        threads: usize,
    ) -> Result<Swarm, SwarmError> {
        let groups = split_cells(&config.board.all_cells().collect::<Vec<_>>(), threads);
        let endpoints = inproc_network(&config.board, &groups)?;
        let groups = groups.into_iter().zip(endpoints).map(|(c, e)| (c, Box::new(e) as Box<dyn Transport>)).collect();
        Self::start(model, feed, config, groups)
    }

    /// Time since the start.
    pub fn elapsed(&self) -> Duration {
        self.start.elapsed()
    }

    /// The onlooker's view (latest published states).
    pub fn view(&self) -> &Arc<BoardView> {
        &self.view
    }

    /// The estimate of the agents heard from within the timeout, now.
    pub fn observe(&self) -> Observation {
        let at = self.elapsed();
        self.view.observe(at, self.timeout, self.feed.truth(at))
    }

    /// Observe every `every` until `duration` has passed since the start, calling `on` with
    /// each observation; returns the last one.
    pub fn watch(&self, duration: Duration, every: Duration, mut on: impl FnMut(&Observation)) -> Observation {
        let every = every.max(Duration::from_millis(1));
        let mut next = every.min(duration);
        loop {
            let now = self.elapsed();
            if now < next {
                std::thread::sleep(next - now);
            }
            let o = self.observe();
            on(&o);
            if next >= duration {
                return o;
            }
            next = (next + every).min(duration);
        }
    }

    /// Stop every worker and collect the counters.
    pub fn stop(self) -> Result<RunStats, SwarmError> {
        self.stop.store(true, Ordering::SeqCst);
        let mut stats = GroupStats::default();
        let mut worker_cpu = Some(Duration::ZERO);
        let mut first_error = None;
        for w in self.workers {
            match w.join() {
                Ok(Ok(r)) => {
                    stats.add(&r.stats);
                    worker_cpu = worker_cpu.zip(r.cpu).map(|(a, b)| a + b);
                }
                Ok(Err(e)) => {
                    first_error.get_or_insert(e);
                }
                Err(_) => {
                    first_error.get_or_insert(SwarmError::WorkerPanicked);
                }
            }
        }
        let wall = self.start.elapsed();
        if let Some(e) = first_error {
            return Err(e);
        }
        let process_cpu = process_cpu_time().zip(self.cpu_at_start).map(|(b, a)| b.saturating_sub(a));
        Ok(RunStats { stats, wall, process_cpu, worker_cpu })
    }
}

/// Split `cells` into `parts` contiguous chunks of near-equal size (at least one cell each).
pub fn split_cells(cells: &[CellId], parts: usize) -> Vec<Vec<CellId>> {
    let parts = parts.clamp(1, cells.len().max(1));
    let base = cells.len() / parts;
    let extra = cells.len() % parts;
    let mut out = Vec::with_capacity(parts);
    let mut at = 0;
    for k in 0..parts {
        let n = base + usize::from(k < extra);
        out.push(cells[at..at + n].to_vec());
        at += n;
    }
    out
}

#[allow(clippy::too_many_arguments)]
fn worker(
    model: Arc<NcaModel>,
    feed: Arc<dyn SensorFeed>,
    config: GroupConfig,
    cells: Vec<CellId>,
    mut transport: Box<dyn Transport>,
    view: Arc<BoardView>,
    stop: Arc<AtomicBool>,
    t0: Instant,
) -> Result<WorkerResult, SwarmError> {
    let cpu0 = thread_cpu_time();
    let rule = model.rule()?;
    let mut group = NodeGroup::new(&config, &cells, &*feed, t0.elapsed());
    let mut buf = [0u8; MAX_FRAME_BYTES];
    while !stop.load(Ordering::Relaxed) {
        let now = t0.elapsed();
        group.run_due(now, &rule, &*feed, &mut |m: &StateMessage| {
            let n = m.encode_into(&mut buf);
            view.record(m, now);
            transport.publish(m.cell, &buf[..n]).is_ok()
        });
        let now = t0.elapsed();
        let next = group.next_event_at().map_or(now + IDLE, |t| t.min(now + IDLE));
        match transport.poll(t0 + next, &mut |f| group.on_frame(f, t0.elapsed())) {
            Ok(_) => {}
            Err(TransportError::Closed) => break,
            Err(e) => return Err(e.into()),
        }
    }
    let cpu = thread_cpu_time().zip(cpu0).map(|(b, a)| b.saturating_sub(a));
    Ok(WorkerResult { stats: group.stats(), cpu })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cells_split_evenly() {
        let cells: Vec<CellId> = (0..10).map(|k| CellId::new(0, k)).collect();
        let parts = split_cells(&cells, 3);
        assert_eq!(parts.iter().map(Vec::len).collect::<Vec<_>>(), vec![4, 3, 3]);
        assert_eq!(parts.concat(), cells);
        assert_eq!(split_cells(&cells, 50).len(), 10);
        assert_eq!(split_cells(&cells, 0).len(), 1);
    }
}
