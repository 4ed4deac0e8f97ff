//! Hostile links end to end through the binary: a pseudo-terminal that never sends a frame
//! delimiter, paths that can never be ports, ports that do not exist, random bytes and an
//! endless CSV line in a capture, and nonsense numbers on the simulator's and live's flags.
//! Every command here must end by itself (or be ended by the test after a bounded time), never
//! grow without bound, and report what it dropped.

mod common;

use std::io::{BufRead, BufReader, Read};
use std::process::{Child, Output, Stdio};
use std::time::{Duration, Instant};

use common::{command, kit_arg, scratch};
use ncasense::device::link::PtySender;
use serde_json::Value;

/// A child process killed when the test ends, however it ends.
struct Killed(Child);
impl Drop for Killed {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Run the binary with `args`; `None` when it is still running after `limit` (it is then
/// killed): a command that should stop by itself but retries for ever.
fn run_within(args: &[&str], limit: Duration) -> Option<Output> {
    let mut child = command()
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("run ncasense");
    let deadline = Instant::now() + limit;
    while child.try_wait().expect("poll the child").is_none() {
        if Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            return None;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    Some(child.wait_with_output().expect("collect the child's output"))
}

/// Run the binary and require that it fails within `limit` with `why` in its message.
fn refused(args: &[&str], limit: Duration, why: &str) -> String {
    let out = run_within(args, limit).unwrap_or_else(|| panic!("{args:?} still runs after {limit:?}"));
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(!out.status.success(), "{args:?} succeeded: {err}");
    assert!(err.contains(why), "{args:?}: expected {why:?} in: {err}");
    err
}

/// A `/proc/<pid>/status` field in KiB.
fn status_kib(pid: u32, field: &str) -> u64 {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).expect("read /proc/<pid>/status");
    let line = status.lines().find(|l| l.starts_with(field)).unwrap_or_else(|| panic!("no {field} in {status}"));
    line.split_whitespace().nth(1).and_then(|v| v.parse().ok()).unwrap_or_else(|| panic!("{line}"))
}

/// Bytes the process has read so far (`rchar` of `/proc/<pid>/io`).
fn bytes_read(pid: u32) -> u64 {
    let io = std::fs::read_to_string(format!("/proc/{pid}/io")).expect("read /proc/<pid>/io");
    io.lines().find_map(|l| l.strip_prefix("rchar: ")).and_then(|v| v.trim().parse().ok()).expect("rchar")
}

/// `n` bytes of a fixed pseudo-random stream (xorshift), delimiters included.
fn random_bytes(n: usize) -> Vec<u8> {
    let mut s = 0x9e37_79b9_7f4a_7c15u64;
    (0..n)
        .map(|_| {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 32) as u8
        })
        .collect()
}

#[test]
fn live_json_stays_small_on_a_pty_that_never_sends_a_delimiter() {
    const LIMIT_KIB: u64 = 64 * 1024;
    let mut pty = PtySender::open().expect("open a pseudo-terminal");
    let mut live = Killed(
        command()
            .args(["live", "--json", "--port", pty.path()])
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    );
    let pid = live.0.id();
    let mut stderr = BufReader::new(live.0.stderr.take().unwrap());
    let mut first = String::new();
    stderr.read_line(&mut first).unwrap();
    assert!(first.contains("connected to"), "{first}");
    // 20 s of bytes that are neither 0x00 nor `\n`, as fast as the terminal takes them (a
    // line at the wrong baud rate, a sender without delimiters).
    let chunk: Vec<u8> = (0..65_536u32).map(|i| [0x55, 0xaa, 0x31, 0xfe][i as usize % 4]).collect();
    let start = Instant::now();
    let mut peak_rss = 0;
    while start.elapsed() < Duration::from_secs(20) {
        pty.send(&chunk).expect("write to the pseudo-terminal");
        peak_rss = peak_rss.max(status_kib(pid, "VmRSS:"));
    }
    let (rss, hwm, read) = (status_kib(pid, "VmRSS:"), status_kib(pid, "VmHWM:"), bytes_read(pid));
    eprintln!("live --json after 20 s: {rss} KiB resident, peak {hwm} KiB, {read} bytes read");
    assert!(live.0.try_wait().unwrap().is_none(), "live stopped while reading the flood");
    assert!(read > 20_000_000, "the flood did not reach live: {read} bytes read");
    assert!(
        rss < LIMIT_KIB && hwm < LIMIT_KIB && peak_rss < LIMIT_KIB,
        "live --json grew to {rss} KiB resident (peak {hwm} KiB) after reading {} MB without a delimiter",
        read / 1_000_000
    );
}

#[test]
fn live_refuses_paths_that_can_never_be_ports() {
    let dir = scratch("a-directory");
    std::fs::create_dir_all(&dir).unwrap();
    let dir = dir.display().to_string();
    let limit = Duration::from_secs(20);
    refused(&["live", "--json", "--port", "/dev/null"], limit, "/dev/null is a device that is not a terminal");
    refused(&["live", "--json", "--port", &dir], limit, &format!("{dir} is a directory"));
    let file = scratch("a-file");
    std::fs::write(&file, b"not a folder").unwrap();
    let below_a_file = format!("{}/ttyACM0", file.display());
    refused(&["live", "--json", "--port", &below_a_file], limit, &format!("cannot open {below_a_file}"));
}

#[test]
fn live_waits_for_a_missing_port_and_says_so() {
    let mut live = Killed(
        command()
            .args(["live", "--json", "--port", "/dev/ncasense-unplugged-board"])
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    );
    let mut stderr = BufReader::new(live.0.stderr.take().unwrap());
    let mut line = String::new();
    stderr.read_line(&mut line).unwrap();
    assert!(line.contains("/dev/ncasense-unplugged-board does not exist (yet); waiting for it to appear"), "{line}");
    std::thread::sleep(Duration::from_millis(1500));
    assert!(live.0.try_wait().unwrap().is_none(), "live gave up on a port that may still be plugged in");
    // Said once, not once a second.
    live.0.kill().unwrap();
    let mut rest = String::new();
    stderr.read_to_string(&mut rest).unwrap();
    assert!(!rest.contains("waiting for it"), "repeated: {rest}");
}

#[test]
fn live_refuses_nonsense_numbers() {
    let limit = Duration::from_secs(20);
    fn live<'a>(extra: &[&'a str]) -> Vec<&'a str> {
        [&["live", "--json", "--port", "/dev/ncasense-no-port"], extra].concat()
    }
    refused(&live(&["--baseline-frames", "0"]), limit, "--baseline-frames 0");
    refused(&live(&["--threshold", "NaN"]), limit, "threshold NaN: accepted range is a finite number");
    refused(&live(&["--baud", "0"]), limit, "--baud 0");
    refused(&live(&["--codes-per-unit", "inf"]), limit, "--codes-per-unit inf");
}

#[test]
fn simulate_refuses_a_walk_speed_that_is_not_a_number() {
    let limit = Duration::from_secs(20);
    for speed in ["NaN", "inf", "1e9"] {
        let shown = speed.replace("1e9", "1000000000");
        refused(
            &["device", "simulate", "--walk-speed", speed, "--frames", "5"],
            limit,
            &format!("random walk speed {shown} mm/s: accepted range is 0..=10000 mm/s"),
        );
    }
}

#[test]
fn swarm_on_a_port_that_does_not_exist_is_an_error() {
    let model = kit_arg("Calibrated.safetensors");
    let args = ["swarm", "run", "--transport", "inproc", "--duration", "1", "--model", &model, "--sensor", "port"];
    let missing = [&args[..], &["/dev/ncasense-no-board"]].concat();
    refused(&missing, Duration::from_secs(30), "/dev/ncasense-no-board does not exist");
    refused(&[&args[..], &["/dev/null"]].concat(), Duration::from_secs(30), "/dev/null is a device");
}

#[test]
fn swarm_on_a_port_without_frames_does_not_pretend_success() {
    let capture = scratch("garbage-capture.bin");
    std::fs::write(&capture, random_bytes(100_000)).unwrap();
    let model = kit_arg("Calibrated.safetensors");
    let capture = capture.display().to_string();
    let args = ["swarm", "run", "--transport", "inproc", "--duration", "1", "--every", "0.5", "--json"];
    let err = refused(
        &[&args[..], &["--model", &model, "--sensor", "port", &capture]].concat(),
        Duration::from_secs(60),
        "no frame's readings reached the agents (0 good frames",
    );
    assert!(err.contains("100000 bytes"), "{err}");
}

/// `live` on a replayed file that holds no frame (or none past the baseline) fails naming
/// the counts, as swarm does, instead of exiting 0 with the estimate of an empty board.
#[test]
fn live_on_a_file_without_frames_does_not_pretend_success() {
    let limit = Duration::from_secs(60);
    let empty = scratch("live-empty-capture.bin");
    std::fs::write(&empty, b"").unwrap();
    let garbage = scratch("live-garbage-capture.bin");
    std::fs::write(&garbage, random_bytes(50_000)).unwrap();
    for (file, bytes) in [(&empty, "0 bytes"), (&garbage, "50000 bytes")] {
        let file = file.display().to_string();
        let err = refused(
            &["live", "--json", "--port", &file],
            limit,
            "no frame's readings reached the agents (0 good frames of the",
        );
        assert!(err.contains(bytes), "{err}");
    }
}

/// `device decode`'s summary line for `file` read as `wire`.
fn decode_stats(file: &std::path::Path, wire: &str) -> Value {
    let out = run_within(&["device", "decode", "--wire", wire, file.to_str().unwrap()], Duration::from_secs(60))
        .expect("device decode ends");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let summary: Value = serde_json::from_slice(&out.stdout).expect("one JSON summary line");
    summary["stats"].clone()
}

#[test]
fn decode_counts_random_bytes_in_auto_mode() {
    let file = scratch("random-5mb.bin");
    std::fs::write(&file, random_bytes(5_000_000)).unwrap();
    let (auto, binary) = (decode_stats(&file, "auto"), decode_stats(&file, "binary"));
    let bad = |s: &Value| s["malformed"].as_u64().unwrap() + s["crc_errors"].as_u64().unwrap();
    assert!(bad(&binary) > 10_000, "{binary}");
    assert!(bad(&auto) >= bad(&binary), "auto mode hides the garbage: auto {auto}, binary {binary}");
    assert_eq!(auto["bytes"], 5_000_000);
}

#[test]
fn decode_counts_an_endless_csv_line() {
    let file = scratch("line-50mb.csv");
    std::fs::write(&file, vec![b'7'; 50_000_000]).unwrap();
    for wire in ["csv", "auto"] {
        let s = decode_stats(&file, wire);
        assert_eq!((s["malformed"].as_u64(), s["frames"].as_u64()), (Some(1), Some(0)), "{wire}: {s}");
    }
    let _ = std::fs::remove_file(file);
}
