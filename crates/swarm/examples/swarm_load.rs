//! Message rate and CPU per agent of a real-time swarm, the numbers the README quotes.
//!
//! `cargo run --release -p ncasense-swarm --example swarm_load -- [inproc|zenoh] ROWS COLS SECONDS RATE_HZ [THREADS|GROUP_SIZE]`
//!
//! The weights are random (the cost of one update does not depend on their values); the
//! readings are a fixed blob in the middle of the board.

use std::sync::Arc;
use std::time::Duration;

use ncasense::model::{NcaConfig, NcaModel};
use ncasense_swarm::{BoardSpec, ClockSpec, FaultPlan, Frame, FrameSchedule, GroupConfig, Swarm};
use rand::SeedableRng;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let get = |k: usize, d: &str| args.get(k).cloned().unwrap_or_else(|| d.to_string());
    let transport = get(0, "inproc");
    let rows: usize = get(1, "32").parse()?;
    let cols: usize = get(2, "32").parse()?;
    let seconds: f64 = get(3, "10").parse()?;
    let rate: f64 = get(4, "20").parse()?;
    let split: usize = get(5, "2").parse()?;
    let model = NcaModel::random(NcaConfig::paper_absolute(), 0.05, &mut rand_chacha::ChaCha8Rng::seed_from_u64(1));
    let board = BoardSpec::for_model(&model, rows, cols)?;
    let readings: Vec<f32> = board
        .all_cells()
        .map(|c| {
            let d = ((c.row as f32 - rows as f32 / 2.0).powi(2) + (c.col as f32 - cols as f32 / 2.0).powi(2)).sqrt();
            (100.0 - 30.0 * d).max(0.0)
        })
        .collect();
    let feed = FrameSchedule::fixed(board.rows, board.cols, 1, Frame { readings, truth: None })?;
    let clock = ClockSpec::new(rate);
    let config = GroupConfig { board, clock, timeout: clock.period() * 5, faults: FaultPlan::none(), seed: 7 };
    let swarm = match transport.as_str() {
        "inproc" => Swarm::start_inproc(Arc::new(model), Arc::new(feed), config, split)?,
        #[cfg(feature = "zenoh")]
        "zenoh" => {
            use ncasense_swarm::transport::zenoh::{free_loopback_ports, loopback_mesh, open_groups};
            let cells: Vec<_> = board.all_cells().collect();
            let groups = ncasense_swarm::runtime::split_cells(&cells, cells.len().div_ceil(split.max(1)));
            let ports = free_loopback_ports(groups.len())?;
            let options = loopback_mesh("load", &ports)?;
            let transports = open_groups(&board, groups, &options)?;
            Swarm::start(Arc::new(model), Arc::new(feed), config, transports)?
        }
        other => return Err(format!("transport {other:?}; accepted: inproc, zenoh (with --features zenoh)").into()),
    };
    std::thread::sleep(Duration::from_secs_f64(seconds));
    let o = swarm.observe();
    let s = swarm.stop()?;
    println!(
        "{transport} {rows}x{cols} ({} agents) at {rate} Hz for {:.1} s: published {:.2} msg/agent/s, delivered {:.2}/agent/s, \
         CPU {:.4} % of a core per agent (process), {:.4} % (agent threads); decode errors {}, publish errors {}; agents heard {}",
        s.stats.agents,
        s.wall.as_secs_f64(),
        s.messages_per_agent_per_second(),
        s.deliveries_per_agent_per_second(),
        s.cpu_per_agent().unwrap_or(f64::NAN) * 100.0,
        s.worker_cpu_per_agent().unwrap_or(f64::NAN) * 100.0,
        s.stats.decode_errors,
        s.stats.publish_errors,
        o.publishing
    );
    Ok(())
}
