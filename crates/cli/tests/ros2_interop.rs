//! ROS 2 interop without ROS (feature `ros2`): `ncasense live --ros2` publishes a simulated
//! board's estimates, and an independent DDS implementation (Eclipse Cyclone DDS's Python
//! binding, the ROS 2 IDL types declared in `crates/ros2/tests/interop/subscribe_contact.py`)
//! receives `/ncasense/contact`: every point equals `live --json`'s mean estimate / 1000 for the
//! same frames, none missing after the first. The `recording.mcap` written beside `--record`
//! is read back by the Python `mcap` + `mcap-ros2-support` readers and its messages equal the
//! recording's `frames.csv`.
//!
//! The Python interpreter comes from `NCASENSE_ROS2_PYTHON` (`.ci/run` makes the virtual
//! environment); without it, or without its modules, the test fails. DDS finds peers by
//! multicast: the test runs itself again inside a network namespace of its own (`unshare
//! --net`, needs root) with only the loopback up, so no packet leaves the machine.
#![cfg(feature = "ros2")]

mod common;

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;

use common::{temp_dir, BIN};

const IN_NETNS: &str = "NCASENSE_ROS2_IN_NETNS";
/// A domain of its own, away from the default 0 (the namespace is private anyway).
const DOMAIN: &str = "37";

struct Killed(Child);
impl Drop for Killed {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn interop_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../ros2/tests/interop")
}

fn python() -> String {
    let python = std::env::var("NCASENSE_ROS2_PYTHON").unwrap_or_else(|_| {
        panic!("NCASENSE_ROS2_PYTHON is not set: point it at a Python with cyclonedds, mcap and mcap-ros2-support (.ci/run makes target/ros2-venv)")
    });
    let check = Command::new(&python)
        .args(["-c", "import cyclonedds.domain, mcap.reader, mcap_ros2.decoder"])
        .output()
        .unwrap_or_else(|e| panic!("NCASENSE_ROS2_PYTHON={python}: cannot run it: {e}"));
    assert!(
        check.status.success(),
        "NCASENSE_ROS2_PYTHON={python} lacks a module (pip install cyclonedds==11.0.1 mcap mcap-ros2-support): {}",
        String::from_utf8_lossy(&check.stderr)
    );
    python
}

/// Outside the namespace: run the test `name` again inside a network namespace of its own,
/// with only the loopback (multicast routed to it), assert that it passed there, and return
/// true. Inside it: false (the test goes on).
fn ran_in_netns(name: &str) -> bool {
    if std::env::var_os(IN_NETNS).is_some() {
        return false;
    }
    let exe = std::env::current_exe().unwrap();
    let out = Command::new("unshare")
        .args(["--net", "--", "sh", "-c"])
        .arg("ip link set lo up multicast on && ip route add 224.0.0.0/4 dev lo && exec \"$0\" \"$@\"")
        .arg(&exe)
        .args(["--exact", name, "--nocapture", "--test-threads=1"])
        .env(IN_NETNS, "1")
        .output()
        .expect("run unshare (util-linux)");
    let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "inside the network namespace (needs root):\n{text}");
    assert!(text.contains("1 passed"), "the test did not run inside the namespace:\n{text}");
    true
}

/// Cyclone DDS subscribed to `topic` (PointStamped) on [`DOMAIN`], ready: the process and
/// the thread that collects its samples (it exits 3 s after the last one).
fn subscriber(python: &str, topic: &str) -> (Killed, std::thread::JoinHandle<Vec<Value>>) {
    let mut sub = Killed(
        Command::new(python)
            .arg(interop_dir().join("subscribe_contact.py"))
            .args([DOMAIN, topic, "3", "60"])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    );
    let mut sub_out = BufReader::new(sub.0.stdout.take().unwrap());
    let mut ready = String::new();
    sub_out.read_line(&mut ready).unwrap();
    assert_eq!(ready.trim(), "ready", "subscriber: {}", {
        let mut e = String::new();
        let _ = std::io::Read::read_to_string(&mut sub.0.stderr.take().unwrap(), &mut e);
        e
    });
    let received = std::thread::spawn(move || {
        sub_out.lines().map(|l| serde_json::from_str::<Value>(&l.unwrap()).unwrap()).collect::<Vec<Value>>()
    });
    (sub, received)
}

/// A simulated board at its own 20 Hz on a pseudo-terminal, an object wandering over it:
/// the process and the port's path.
fn simulator(frames: u32) -> (Killed, String) {
    let mut sim = Killed(
        Command::new(BIN)
            .args(["device", "simulate", "--rate", "20", "--frames", &frames.to_string()])
            .args(["--walk", "L", "--seed", "5", "--truth"])
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    let mut sim_out = BufReader::new(sim.0.stdout.take().unwrap());
    let mut port = String::new();
    sim_out.read_line(&mut port).unwrap();
    std::thread::spawn(move || for _ in sim_out.lines() {});
    (sim, port.trim().to_string())
}

#[test]
fn live_ros2_reaches_cyclone_dds_and_its_mcap_reads_back() {
    let python = python();
    if ran_in_netns("live_ros2_reaches_cyclone_dds_and_its_mcap_reads_back") {
        return;
    }
    let dir = temp_dir("ros2");
    let record = dir.join("rec");

    // The independent subscriber first, so that it hears the first frames.
    let (mut sub, received) = subscriber(&python, "rt/ncasense/contact");
    let (sim, port) = simulator(400);

    let started = Instant::now();
    let live = Command::new(BIN)
        .args(["live", "--json", "--baseline-frames", "10", "--frames", "70", "--port", &port])
        .args(["--ros2", "--ros-domain", DOMAIN, "--record"])
        .arg(&record)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&live.stderr);
    assert!(live.status.success(), "{stderr}");
    assert!(started.elapsed() > Duration::from_secs(3), "70 frames at 20 Hz take 3.5 s");
    drop(sim);
    assert!(stderr.contains("ros2: 60 frames published, 0 dropped"), "{stderr}");
    let lines = common::json_lines(&live.stdout);
    assert_eq!(lines.len(), 70);
    // The points the bridge should have sent: the live frames' mean estimates, in metres.
    let expected: Vec<[f64; 2]> = lines
        .iter()
        .filter(|l| l["phase"] == "live")
        .map(|l| {
            let c = |k: usize| f64::from(l["mean"][k].as_f64().unwrap() as f32) / 1000.0;
            [c(0), c(1)]
        })
        .collect();
    assert_eq!(expected.len(), 60, "70 frames, 10 of them the baseline");

    let got = received.join().unwrap();
    let _ = sub.0.wait();
    assert!(got.len() >= 30, "the subscriber heard {} of 60 points", got.len());
    eprintln!("Cyclone DDS heard {} of the 60 points; bridge: {}", got.len(), stderr.lines().last().unwrap_or(""));
    let got_points: Vec<[f64; 2]> = got.iter().map(|g| [g["x"].as_f64().unwrap(), g["y"].as_f64().unwrap()]).collect();
    // None missing after the first: what arrived is the tail of what was sent, in order.
    assert_eq!(got_points[..], expected[expected.len() - got.len()..], "received points vs live --json / 1000");
    for g in &got {
        assert_eq!(g["frame_id"], "ncasense_board");
        assert_eq!(g["z"], 0.0);
        assert!(g["sec"].as_i64().unwrap() > 1_600_000_000, "stamped on the host clock: {g}");
    }

    check_mcap(&python, &record, 60);
    let _ = std::fs::remove_dir_all(&dir);
}

/// The MCAP file through the Python readers, against `frames.csv` (`live` frames past the
/// baseline): closed (its summary counts every message) and every frame in it.
fn check_mcap(python: &str, record: &Path, live: usize) {
    let out = Command::new(python)
        .arg(interop_dir().join("read_mcap.py"))
        .arg(record.join("recording.mcap"))
        .output()
        .unwrap();
    assert!(out.status.success(), "read_mcap.py: {}", String::from_utf8_lossy(&out.stderr));
    let messages = common::json_lines(&out.stdout);
    assert_eq!(messages[0]["profile"], "ros2");
    assert_eq!(messages[0]["summary_messages"].as_u64(), Some(messages.len() as u64 - 1), "closed: {}", messages[0]);
    let on = |topic: &str| messages.iter().filter(|m| m["topic"] == topic).collect::<Vec<_>>();
    for m in &messages[1..] {
        assert_eq!((m["schema_encoding"].as_str(), m["message_encoding"].as_str()), (Some("ros2msg"), Some("cdr")));
    }

    let csv = std::fs::read_to_string(record.join("frames.csv")).unwrap();
    let mut rows = csv.lines();
    let header: Vec<&str> = rows.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (mean_x, mean_y, reading_0) = (col("mean_x_mm"), col("mean_y_mm"), col("reading_0"));
    let live_rows: Vec<Vec<&str>> =
        rows.map(|r| r.split(',').collect::<Vec<_>>()).filter(|r| !r[mean_x].is_empty()).collect();
    assert_eq!(live_rows.len(), live);

    let (contact, readings, present, agents) =
        (on("/ncasense/contact"), on("/ncasense/readings"), on("/ncasense/contact_present"), on("/ncasense/agents"));
    assert_eq!((contact.len(), readings.len(), present.len(), agents.len()), (live, live, live, live));
    assert!(!on("/diagnostics").is_empty());
    for (row, (c, r)) in live_rows.iter().zip(contact.iter().zip(&readings)) {
        let mm = |k: usize| f64::from(row[k].parse::<f32>().unwrap()) / 1000.0;
        let f = &c["fields"];
        assert_eq!([f["x"].as_f64().unwrap(), f["y"].as_f64().unwrap()], [mm(mean_x), mm(mean_y)], "row {row:?}");
        assert_eq!(f["frame_id"], "ncasense_board");
        assert_eq!(c["log_time"].as_u64(), f["stamp_ns"].as_u64(), "logged at the frame's stamp");
        let data: Vec<f32> =
            r["fields"]["data"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap() as f32).collect();
        let csv_data: Vec<f32> = (0..16).map(|k| row[reading_0 + k].parse::<f32>().unwrap()).collect();
        assert_eq!(data, csv_data);
        assert_eq!(r["fields"]["dims"][0][1], 4);
        assert_eq!(r["fields"]["dims"][1][2], 4);
        assert!(r["fields"]["dims"][0][0].as_str().unwrap().starts_with("rows ["));
    }
    assert_eq!(agents[0]["fields"]["poses"].as_array().unwrap().len(), 16);
}

/// The frames the bridge says it published (its `ros2: N frames published` line on stderr).
fn published(stderr: &str) -> u64 {
    stderr
        .split("ros2: ")
        .nth(1)
        .and_then(|r| r.split(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no ros2 report: {stderr}"))
}

/// Send `signal` (`INT`, `TERM`) to `child`.
fn signal(child: &Child, signal: &str) {
    let status = Command::new("kill").args([&format!("-{signal}"), &child.id().to_string()]).status().unwrap();
    assert!(status.success());
}

/// Read `n` JSON lines from `child`'s stdout, then send it `sig`; its output after that.
fn lines_then_signal(mut child: Child, n: usize, sig: &str) -> (Vec<Value>, std::process::Output) {
    let mut out = BufReader::new(child.stdout.take().unwrap());
    let mut lines = Vec::new();
    while lines.len() < n {
        let mut line = String::new();
        assert!(out.read_line(&mut line).unwrap() > 0, "the run ended after {} lines", lines.len());
        lines.push(serde_json::from_str::<Value>(&line).unwrap());
    }
    signal(&child, sig);
    let rest = child.wait_with_output().unwrap();
    let mut rest_of_out = String::new();
    let _ = std::io::Read::read_to_string(&mut out, &mut rest_of_out);
    lines.extend(rest_of_out.lines().map(|l| serde_json::from_str::<Value>(l).unwrap()));
    (lines, rest)
}

#[test]
fn ctrl_c_closes_the_mcap_with_every_frame_and_sigterm_ends_a_replay_cleanly() {
    let python = python();
    if ran_in_netns("ctrl_c_closes_the_mcap_with_every_frame_and_sigterm_ends_a_replay_cleanly") {
        return;
    }
    let dir = temp_dir("ctrl-c");
    let record = dir.join("rec");
    let (sim, port) = simulator(400);
    let live = Command::new(BIN)
        .args(["live", "--json", "--baseline-frames", "10", "--port", &port])
        .args(["--ros2", "--ros-domain", DOMAIN, "--record"])
        .arg(&record)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Ctrl-C in the middle of the stream, as a user would press it.
    let (lines, out) = lines_then_signal(live, 40, "INT");
    drop(sim);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "Ctrl-C is a clean end: {:?}\n{stderr}", out.status);
    assert!(stderr.contains("ros2: "), "the bridge was shut down and reported: {stderr}");
    let live_frames = lines.iter().filter(|l| l["phase"] == "live").count();
    assert!(live_frames >= 30, "{live_frames}");
    // The MCAP file is closed, and its last frame is the last frame printed.
    check_mcap(&python, &record, live_frames);

    // A replay with --ros2 alone (no dashboard, JSON lines), looped, ended by SIGTERM.
    let replay = Command::new(BIN)
        .args(["replay", record.to_str().unwrap(), "--rate", "4", "--loop", "--json"])
        .args(["--ros2", "--ros-domain", DOMAIN])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let (lines, out) = lines_then_signal(replay, 50, "TERM");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "SIGTERM is a clean end: {:?}\n{stderr}", out.status);
    let live_lines = lines.iter().filter(|l| l["phase"] == "live").count() as u64;
    assert!(live_lines > 0);
    assert_eq!(published(&stderr), live_lines, "every live frame printed was published: {stderr}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn swarm_run_ros2_publishes_the_agents_estimates_to_cyclone_dds() {
    let python = python();
    if ran_in_netns("swarm_run_ros2_publishes_the_agents_estimates_to_cyclone_dds") {
        return;
    }
    let dir = temp_dir("swarm");
    let readings = dir.join("reading.txt");
    std::fs::write(&readings, "0 0 0 0  0 0 0 0  60 30 0 0  120 60 0 0\n").unwrap();
    let (mut sub, received) = subscriber(&python, "rt/ncasense/contact");
    let model = common::kit_arg("Calibrated.safetensors");
    let run = Command::new(BIN)
        .args(["swarm", "run", "--model", &model, "--readings", readings.to_str().unwrap()])
        .args(["--transport", "inproc", "--duration", "3", "--every", "0.1", "--json"])
        .args(["--ros2", "--ros-domain", DOMAIN])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{stderr}");
    let observations: Vec<Value> =
        common::json_lines(&run.stdout).into_iter().filter(|l| l.get("summary").is_none()).collect();
    assert_eq!(observations.len(), 30, "{stderr}");
    // The points the bridge should have sent: the observations with a mean, in metres (the
    // lines print mm to 4 decimals).
    let expected: Vec<[f64; 2]> = observations
        .iter()
        .filter(|o| !o["mean_x"].is_null())
        .map(|o| [o["mean_x"].as_f64().unwrap() / 1000.0, o["mean_y"].as_f64().unwrap() / 1000.0])
        .collect();
    assert!(expected.len() >= 25, "{observations:?}");
    assert_eq!(published(&stderr), expected.len() as u64, "{stderr}");
    assert!(stderr.contains("0 dropped (DDS behind), 0 write errors"), "{stderr}");
    let got = received.join().unwrap();
    let _ = sub.0.wait();
    eprintln!("Cyclone DDS heard {} of the swarm's {} estimates", got.len(), expected.len());
    assert!(got.len() >= 15, "the subscriber heard {} of {}", got.len(), expected.len());
    // None missing after the first: what arrived is the tail of what was printed, in order.
    for (g, e) in got.iter().zip(&expected[expected.len() - got.len()..]) {
        let p = [g["x"].as_f64().unwrap(), g["y"].as_f64().unwrap()];
        assert!((p[0] - e[0]).abs() < 1e-7 && (p[1] - e[1]).abs() < 1e-7, "received {p:?}, printed {e:?}");
        assert_eq!(g["frame_id"], "ncasense_board");
        assert!(g["sec"].as_i64().unwrap() > 1_600_000_000, "stamped on the host clock: {g}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// `swarm watch --ros2` (features `ros2` and `zenoh`): a group of agent nodes in one process,
/// a watcher in another that hears them over zenoh (TCP on the namespace's loopback) and
/// publishes what it hears; Cyclone DDS receives the watcher's printed means.
#[cfg(feature = "zenoh")]
#[test]
fn swarm_watch_ros2_publishes_what_it_hears_to_cyclone_dds() {
    let python = python();
    if ran_in_netns("swarm_watch_ros2_publishes_what_it_hears_to_cyclone_dds") {
        return;
    }
    let dir = temp_dir("watch");
    let readings = dir.join("reading.txt");
    std::fs::write(&readings, "0 0 0 0  0 0 0 0  60 30 0 0  120 60 0 0\n").unwrap();
    let model = common::kit_arg("Calibrated.safetensors");
    let cells: Vec<String> = (0..16).map(|k| format!("{}:{}", k / 4, k % 4)).collect();
    // A port of the namespace's own loopback: nothing else listens there.
    let endpoint = "tcp/127.0.0.1:47447";
    let _agents = Killed(
        Command::new(BIN)
            .args(["swarm", "agent", "--model", &model, "--readings", readings.to_str().unwrap()])
            .args(["--cells", &cells.join(","), "--listen", endpoint, "--duration", "8", "--every", "0"])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    let (mut sub, received) = subscriber(&python, "rt/ncasense/contact");
    let watch = Command::new(BIN)
        .args(["swarm", "watch", "--model", &model, "--connect", endpoint])
        .args(["--duration", "3", "--every", "0.1", "--json", "--ros2", "--ros-domain", DOMAIN])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&watch.stderr);
    assert!(watch.status.success(), "{stderr}");
    let expected: Vec<[f64; 2]> = common::json_lines(&watch.stdout)
        .iter()
        .filter(|o| o["mean_x"].is_number())
        .map(|o| [o["mean_x"].as_f64().unwrap() / 1000.0, o["mean_y"].as_f64().unwrap() / 1000.0])
        .collect();
    assert!(expected.len() >= 20, "the watcher heard the agents in {} of 30 observations", expected.len());
    assert_eq!(published(&stderr), expected.len() as u64, "{stderr}");
    let got = received.join().unwrap();
    let _ = sub.0.wait();
    assert!(got.len() >= 10, "the subscriber heard {} of {}", got.len(), expected.len());
    for (g, e) in got.iter().zip(&expected[expected.len() - got.len()..]) {
        let p = [g["x"].as_f64().unwrap(), g["y"].as_f64().unwrap()];
        assert!((p[0] - e[0]).abs() < 1e-7 && (p[1] - e[1]).abs() < 1e-7, "received {p:?}, printed {e:?}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
