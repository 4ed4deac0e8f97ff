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
const TEST_NAME: &str = "live_ros2_reaches_cyclone_dds_and_its_mcap_reads_back";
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

#[test]
fn live_ros2_reaches_cyclone_dds_and_its_mcap_reads_back() {
    let python = python();
    if std::env::var_os(IN_NETNS).is_none() {
        // Again, inside a network namespace with only the loopback (multicast routed to it).
        let exe = std::env::current_exe().unwrap();
        let out = Command::new("unshare")
            .args(["--net", "--", "sh", "-c"])
            .arg("ip link set lo up multicast on && ip route add 224.0.0.0/4 dev lo && exec \"$0\" \"$@\"")
            .arg(&exe)
            .args(["--exact", TEST_NAME, "--nocapture", "--test-threads=1"])
            .env(IN_NETNS, "1")
            .output()
            .expect("run unshare (util-linux)");
        let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
        assert!(out.status.success(), "inside the network namespace (needs root):\n{text}");
        assert!(text.contains("1 passed"), "the test did not run inside the namespace:\n{text}");
        return;
    }
    let dir = temp_dir("ros2");
    let record = dir.join("rec");

    // The independent subscriber first, so that it hears the first frames.
    let mut sub = Killed(
        Command::new(&python)
            .arg(interop_dir().join("subscribe_contact.py"))
            .args([DOMAIN, "rt/ncasense/contact", "3", "60"])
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

    // A board at its own 20 Hz on a pseudo-terminal: an object wanders over it.
    let mut sim = Killed(
        Command::new(BIN)
            .args(["device", "simulate", "--rate", "20", "--frames", "400", "--walk", "L", "--seed", "5", "--truth"])
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    let mut sim_out = BufReader::new(sim.0.stdout.take().unwrap());
    let mut port = String::new();
    sim_out.read_line(&mut port).unwrap();
    let port = port.trim().to_string();
    std::thread::spawn(move || for _ in sim_out.lines() {});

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

    check_mcap(&python, &record);
    let _ = std::fs::remove_dir_all(&dir);
}

/// The MCAP file through the Python readers, against `frames.csv`.
fn check_mcap(python: &str, record: &Path) {
    let out = Command::new(python)
        .arg(interop_dir().join("read_mcap.py"))
        .arg(record.join("recording.mcap"))
        .output()
        .unwrap();
    assert!(out.status.success(), "read_mcap.py: {}", String::from_utf8_lossy(&out.stderr));
    let messages = common::json_lines(&out.stdout);
    assert_eq!(messages[0]["profile"], "ros2");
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
    assert_eq!(live_rows.len(), 60);

    let (contact, readings, present, agents) =
        (on("/ncasense/contact"), on("/ncasense/readings"), on("/ncasense/contact_present"), on("/ncasense/agents"));
    assert_eq!((contact.len(), readings.len(), present.len(), agents.len()), (60, 60, 60, 60));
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
