//! `ncasense swarm` end to end: virtual-time and real-time runs on the reference kit's model,
//! their text and JSON reports, and the refusal of bad input.

mod common;

use std::process::Output;

use serde_json::Value;

// The shared helpers under this file's older names.
use common::{command, json_lines, kit_arg as kit, scratch_with as tmp};

fn swarm(args: &[&str]) -> Output {
    command().arg("swarm").args(args).output().unwrap()
}

/// `swarm run --model <the kit's calibrated model> <flags> --json`, asserted to succeed: its JSON lines.
fn run_json(flags: &[&str]) -> Vec<Value> {
    let model = kit("Calibrated.safetensors");
    let out = swarm(&[&["run", "--model", &model][..], flags, &["--json"]].concat());
    assert!(out.status.success(), "{flags:?}: {}", String::from_utf8_lossy(&out.stderr));
    json_lines(&out.stdout)
}

/// [`run_json`] with `--readings` naming a scratch file `file_name` that holds [`READING`].
fn run_json_on_reading(file_name: &str, flags: &[&str]) -> Vec<Value> {
    let readings = tmp(file_name, READING);
    run_json(&[&["--readings", readings.to_str().unwrap()][..], flags].concat())
}

/// A load of about 180 g under the two left-hand coils of the bottom rows (kit row order).
const READING: &str = "# one board per line\n0 0 0 0  0 0 0 0  60 30 0 0  120 60 0 0\n";

#[test]
fn a_simulated_run_reports_the_estimate_over_time() {
    let readings = tmp("one.txt", READING);
    let model = kit("Calibrated.safetensors");
    let args = ["run", "--model", &model, "--readings", readings.to_str().unwrap(), "--transport", "sim"];
    let out = swarm(&[&args[..], &["--duration", "2", "--every", "0.5", "--truth", "-40,-40", "--json"]].concat());
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let lines = json_lines(&out.stdout);
    assert_eq!(lines.len(), 5, "4 observations and a summary");
    for (k, l) in lines[..4].iter().enumerate() {
        assert!((l["t"].as_f64().unwrap() - 0.5 * (k + 1) as f64).abs() < 1e-9);
        assert_eq!(l["agents"], 16);
        assert!(l["error"].as_f64().unwrap() < 25.0, "{l}");
    }
    let s = &lines[4]["summary"];
    assert_eq!(s["agents"], 16);
    assert_eq!(s["decode_errors"], 0);
    assert!(s["messages_per_agent_s"].as_f64().unwrap() > 15.0);
    // Same seed, same virtual run.
    let again = swarm(&[&args[..], &["--duration", "2", "--every", "0.5", "--truth", "-40,-40", "--json"]].concat());
    assert_eq!(out.stdout, again.stdout);
    // Text output names the same numbers.
    let text = swarm(&[&args[..], &["--duration", "1", "--every", "1", "--truth", "-40,-40"]].concat());
    let text = String::from_utf8_lossy(&text.stdout);
    assert!(text.contains("agents   16/16  error"), "{text}");
    assert!(text.contains("decode errors 0"), "{text}");
}

#[test]
fn a_real_time_run_with_faults_keeps_the_survivors_talking() {
    let lines = run_json_on_reading(
        "faults.txt",
        &[
            "--duration",
            "1.5",
            "--every",
            "0.5",
            "--rate",
            "40",
            "--kill-cell",
            "0:3",
            "--kill-at",
            "0.5",
            "--freeze",
            "1:1@0.2+0.3",
            "--restart",
            "3:3@0.8",
            "--drop",
            "0.1",
            "--delay",
            "5",
            "--delay-jitter",
            "5",
        ],
    );
    let last = &lines[lines.len() - 2];
    assert_eq!(last["publishing"], 15, "one agent killed, the others publishing: {last}");
    let s = &lines[lines.len() - 1]["summary"];
    assert_eq!(s["restarts"], 1);
    assert!(s["dropped"].as_u64().unwrap() > 0);
    assert!(s["to_dead"].as_u64().unwrap() > 0);
    assert_eq!(s["decode_errors"], 0);
}

#[test]
fn the_twin_sensor_feeds_placements_with_their_truth() {
    let lines = run_json(&[
        "--sensor",
        "twin",
        "--flip-rows",
        "--placements",
        "2",
        "--object",
        "B",
        "--transport",
        "sim",
        "--duration",
        "4",
        "--every",
        "1",
    ]);
    // Observations at 1.0 and 2.0 s see the first placement, 3.0 and 4.0 s the second.
    let err = |k: usize| lines[k]["error"].as_f64().unwrap();
    assert!(err(0) < 30.0 && err(3) < 30.0, "{lines:?}");
}

#[test]
fn bad_input_is_refused_with_the_range() {
    let model = kit("Calibrated.safetensors");
    let cases: [(&[&str], &str); 6] = [
        (&["--drop", "1.5"], "--drop 1.5; accepted range is [0, 1]"),
        (&["--rate", "0"], "tick rate 0 Hz; accepted range"),
        (&["--jitter", "1"], "tick jitter 1; accepted range is [0, 1)"),
        (&["--freeze", "9:9@1+1"], "outside the 4x4 board"),
        (&["--kill", "17"], "cannot kill 17 agents of a board of 16"),
        (&["--truth", "1,2", "--truth", "3,4"], "2 --truth values for 1 reading lines"),
    ];
    for (extra, message) in cases {
        let out = swarm(&[&["run", "--model", &model, "--transport", "sim", "--duration", "1"][..], extra].concat());
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{extra:?} was accepted");
        assert!(err.contains(message), "{extra:?}: {err}");
    }
    let bad = tmp("bad.txt", "1 2 3\n");
    let out = swarm(&["run", "--model", &model, "--transport", "sim", "--readings", bad.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("bad.txt") && err.contains("line 1: 3 values, expected 16"), "{err}");
    let out = swarm(&["run", "--model", "/nonexistent.safetensors", "--transport", "sim"]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent.safetensors"));
}

/// Readings too large for the agents' f32 arithmetic: the run fails naming the agent and tick
/// at which a state left the finite range, and every line it printed before is valid JSON (a
/// non-finite mean was printed as `null`, or as a bare `NaN` by the text-formatted line).
#[test]
fn a_state_that_leaves_the_finite_range_is_an_error_not_a_null() {
    let readings = tmp("huge.txt", &format!("{}\n", vec!["3.4e38"; 16].join(" ")));
    let model = kit("Calibrated.safetensors");
    let args = ["run", "--model", &model, "--readings", readings.to_str().unwrap(), "--transport", "sim"];
    let out = swarm(&[&args[..], &["--duration", "2", "--every", "0.25", "--json"]].concat());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "a non-finite estimate exited 0: {}", String::from_utf8_lossy(&out.stdout));
    assert!(err.contains("is not a finite number") && err.contains("left the finite range at its tick"), "{err}");
    let stdout = String::from_utf8_lossy(&out.stdout);
    for line in stdout.lines().filter(|l| l.starts_with("{\"t\"")) {
        let v: Value = serde_json::from_str(line).unwrap_or_else(|e| panic!("{line:?} is not JSON: {e}"));
        assert!(v["mean_x"].is_f64() || v["agents"] == 0, "a mean is a number unless no agent spoke: {line}");
    }
}

#[cfg(feature = "zenoh")]
#[test]
fn one_process_per_agent_over_zenoh() {
    let lines = run_json_on_reading(
        "procs.txt",
        &[
            "--transport",
            "zenoh",
            "--processes",
            "--duration",
            "2",
            "--every",
            "0.5",
            "--kill-cell",
            "2:0",
            "--kill-at",
            "1",
        ],
    );
    assert_eq!(lines[1]["publishing"], 16, "all 16 processes heard before the kill: {lines:?}");
    assert_eq!(lines[lines.len() - 2]["publishing"], 15, "the killed process fell silent: {lines:?}");
    let s = &lines[lines.len() - 1]["summary"];
    assert_eq!(s["processes"], 16);
    assert_eq!(s["processes_reporting"], 15, "the killed process reports nothing");
    assert_eq!(s["decode_errors"], 0);
    assert!(s["delivered"].as_u64().unwrap() > 1000, "{s}");
}
