//! Numeric flags are range-checked up front, end to end: for a representative flag of every
//! command, a zero, a NaN, an infinity or a huge value is refused with a message naming the flag
//! (and the value), never a panic, and before any work is done.

mod common;

use std::time::{Duration, Instant};

use common::{command, kit_arg, scratch};

/// Run `ncasense ARGS`; check it failed quickly, without a panic, naming `flag` and `value`.
fn refused(args: &[&str], flag: &str, value: &str) {
    let start = Instant::now();
    let out = command().args(args).output().expect("run ncasense");
    let took = start.elapsed();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{args:?} was accepted: {}", String::from_utf8_lossy(&out.stdout));
    assert!(!matches!(out.status.code(), None | Some(101 | 134 | 139)), "{args:?}: {:?}: {err}", out.status);
    assert!(!err.contains("panicked"), "{args:?} panicked: {err}");
    assert!(err.contains(flag), "{args:?}: the message does not name {flag}: {err}");
    assert!(err.contains(value), "{args:?}: the message does not name the value {value}: {err}");
    assert!(took < Duration::from_secs(30), "{args:?} took {took:?} to refuse");
}

/// Each flag of `prefix ... FLAG VALUE` refused for every one of `values`.
fn refused_all(prefix: &[&str], flag: &str, values: &[&str]) {
    for v in values {
        let arg = format!("{flag}={v}");
        refused(&[prefix, &[arg.as_str()]].concat(), flag, v);
    }
}

#[test]
fn eval_export_bench_and_reproduce() {
    let m = kit_arg("Calibrated.safetensors");
    let missing = scratch("no-such-data").display().to_string();
    refused_all(&["eval", "--model", &m, "--data", &missing], "--threshold", &["NaN", "inf", "1e39"]);
    refused_all(&["export", "--footprint"], "--calibration-samples", &["0", "99999999999"]);
    refused_all(&["int8-report", "--model", &m, "--data", &missing], "--samples", &["0", "1e30"]);
    refused_all(&["bench"], "--repeats", &["0", "100000000"]);
    refused_all(&["bench"], "--forward-steps", &["0", "NaN"]);
    refused_all(&["bench"], "--train-steps", &["18446744073709551616"]);
    refused_all(&["reproduce", "--quick"], "--nca-steps", &["0", "100000000"]);
    refused_all(&["reproduce", "--quick"], "--cnn-steps", &["0"]);
    refused_all(&["reproduce", "--quick"], "--reading-scale", &["NaN", "inf", "0"]);
}

#[test]
fn every_data_subcommand() {
    let out = scratch("flag-ranges-out").display().to_string();
    let data = scratch("flag-ranges-data").display().to_string();
    let generate = ["data", "generate", "--out", &out];
    refused_all(&generate, "--degree", &["0", "7"]);
    refused_all(&generate, "--placements-scale", &["0", "NaN", "inf", "1e300"]);
    refused_all(&generate, "--placements", &["0", "10000000"]);
    refused_all(&generate, "--samples", &["0"]);
    refused_all(&generate, "--rows", &["0", "1152921504606846977"]);
    refused_all(
        &["data", "split", "--data", &data, "--train-out", "a", "--test-out", "b"],
        "--test-fraction",
        &["0", "1", "NaN", "-inf"],
    );
    refused_all(&["data", "threshold", "--data", &data, "--out", &out], "--value", &["NaN", "inf"]);
    refused_all(&["data", "stats", "--data", &data], "--bin-mm", &["0", "NaN", "1e30"]);
}

#[test]
fn swarm_run_agent_and_watch() {
    let m = kit_arg("Calibrated.safetensors");
    let run = ["swarm", "run", "--model", &m, "--transport", "sim"];
    refused_all(&run, "--duration", &["NaN", "inf", "-1"]);
    refused_all(&run, "--threads", &["0", "100000"]);
    refused_all(&run, "--placements", &["0"]);
    refused_all(&run, "--group-size", &["0", "100000"]);
    refused_all(&["swarm", "agent", "--model", &m, "--row", "0", "--col", "0"], "--placements", &["0"]);
    refused_all(&["swarm", "watch", "--model", &m], "--timeout-ms", &["0", "NaN", "inf"]);
    refused_all(&["swarm", "watch", "--model", &m], "--rows", &["0", "65536"]);
}

#[test]
fn vision_infer_and_train() {
    let m = kit_arg("Calibrated.safetensors");
    let photo = scratch("flag-ranges.png").display().to_string();
    let locate = ["vision", "locate", &photo, "--board-points", "kit-markers"];
    refused_all(&locate, "--min-contrast", &["NaN", "256", "-1"]);
    refused_all(&locate, "--expect-area", &["0", "inf"]);
    refused_all(&locate, "--area-tolerance", &["0", "NaN"]);
    let label = ["vision", "label", &photo, "--board-points", "kit-markers"];
    refused_all(&label, "--min-region-px", &["0", "100000000000"]);
    let infer = ["infer", "--model", &m, "--readings", "-"];
    refused_all(&infer, "--steps", &["0", "10000000"]);
    refused_all(&infer, "--pitch", &["0", "NaN", "inf"]);
    refused_all(&infer, "--fire-rate", &["0", "NaN", "1.5"]);
    let o = scratch("flag-ranges.safetensors").display().to_string();
    let train = ["train", "--builtin", "disc", "--quiet", "--out", &o];
    refused_all(&train, "--pool", &["0", "100000000"]);
    refused_all(&train, "--batch", &["0"]);
    refused_all(&train, "--steps", &["0", "100000000"]);
    refused_all(&train, "--lr", &["0", "NaN", "inf"]);
    refused_all(&train, "--samples", &["0", "1000000000"]);
    refused_all(&train, "--max-steps", &["0", "1000000"]);
}
