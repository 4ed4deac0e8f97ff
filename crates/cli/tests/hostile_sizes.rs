//! Hostile sizes and values end to end: every size from a file or a flag past its documented
//! limit, and every nonsense number, is refused quickly with a message naming the flag (or
//! file), the value and the limit: never a panic, an abort (exit 134) or a crash (139), and
//! never invalid JSON with exit 0.

mod common;

use std::io::Write;
use std::process::{Output, Stdio};
use std::time::{Duration, Instant};

use common::{command, kit_arg, scratch, scratch_with};

/// Run `ncasense ARGS` with `stdin` on standard input.
fn run_with(args: &[&str], stdin: &str) -> Output {
    let mut child =
        command().args(args).stdin(Stdio::piped()).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap();
    // The binary may refuse before reading its input: a broken pipe is fine.
    let _ = child.stdin.take().unwrap().write_all(stdin.as_bytes());
    child.wait_with_output().unwrap()
}

/// Run `ncasense ARGS` and check it refused quickly and cleanly, its message holding every one
/// of `words`; returns standard error.
fn refused(args: &[&str], stdin: &str, words: &[&str]) -> String {
    let start = Instant::now();
    let out = run_with(args, stdin);
    let took = start.elapsed();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(!out.status.success(), "{args:?} succeeded: {}", String::from_utf8_lossy(&out.stdout));
    let code = out.status.code();
    assert!(code.is_some() && !matches!(code, Some(134 | 139)), "{args:?}: exit {:?} (abort or crash): {stderr}", code);
    assert!(!stderr.contains("panicked"), "{args:?} panicked: {stderr}");
    assert!(!stderr.contains("memory allocation"), "{args:?} ran out of memory: {stderr}");
    assert!(took < Duration::from_secs(30), "{args:?} took {took:?} to refuse");
    for w in words {
        assert!(stderr.contains(w), "{args:?}: the message does not name {w:?}: {stderr}");
    }
    stderr
}

fn model() -> String {
    kit_arg("Calibrated.safetensors")
}

fn out_model(tag: &str) -> String {
    scratch(&format!("{tag}.safetensors")).display().to_string()
}

#[test]
fn a_training_file_whose_geometry_overflows_is_refused() {
    // rows * cols wraps to 16 in release arithmetic: it reached the AVX-512 adjoint gather.
    let w = scratch_with(
        "overflow.json",
        r#"{"rows": 1152921504606846977, "cols": 16, "readings": [1,2,3,4,5,6,7,8,9,10,11,12,13,14,15,16], "targets": [[0, 0]]}"#,
    );
    let o = out_model("overflow");
    refused(
        &["train", "--data", w.to_str().unwrap(), "--steps", "1", "--quiet", "--out", &o],
        "",
        &["overflow.json", "1152921504606846977 x 16", "4194304"],
    );
    let empty = scratch_with("empty.json", r#"{"rows": 4, "cols": 0, "readings": [], "targets": [[0, 0]]}"#);
    refused(&["train", "--data", empty.to_str().unwrap(), "--steps", "1", "--quiet", "--out", &o], "", &["4 x 0"]);
}

#[test]
fn infer_board_sizes_are_checked_before_anything_is_read() {
    refused(
        &["infer", "--model", &model(), "--readings", "-", "--rows", "1152921504606846977", "--cols", "16"],
        "",
        &["--rows", "1152921504606846977", "4194304"],
    );
    // 40 GB of state before the first line: refused up front.
    refused(
        &["infer", "--model", &model(), "--readings", "-", "--rows", "100000", "--cols", "100000"],
        &"0 ".repeat(16),
        &["--rows 100000 --cols 100000", "4194304"],
    );
    refused(&["infer", "--model", &model(), "--readings", "-", "--steps", "10000000"], "", &["--steps", "100000"]);
    refused(
        &["infer", "--model", &model(), "--readings", "-", "--fire-rate", "NaN"],
        "",
        &["--fire-rate", "0 < rate <= 1"],
    );
}

#[test]
fn infer_output_is_always_valid_json_or_an_error_naming_the_line() {
    let huge = vec!["3.4e38"; 16].join(",");
    let out = run_with(
        &["infer", "--model", &model(), "--readings", "-", "--fire-rate", "1", "--steps", "20"],
        &format!("# huge\n{huge}\n"),
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
    if out.status.success() {
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("valid JSON");
        let text = v.to_string();
        assert!(!text.contains("null"), "a non-finite estimate printed as null: {text}");
    } else {
        assert!(stderr.contains("line 2") && stderr.contains("no longer finite after step"), "{stderr}");
        assert!(out.stdout.is_empty());
    }
}

#[test]
fn training_sizes_past_their_limits_are_refused_up_front() {
    let o = out_model("limits");
    let base = ["train", "--builtin", "disc", "--samples", "10", "--steps", "1", "--quiet", "--out", &o];
    let with = |extra: &[&'static str]| [&base[..], extra].concat();
    refused(&with(&["--pool", "100000000"]), "", &["--pool", "100000000", "MAX_POOL"]);
    refused(&with(&["--min-steps", "9999999", "--max-steps", "10000000"]), "", &["--min-steps", "9999999", "100000"]);
    refused(
        &with(&["--min-steps", "99999", "--max-steps", "100000", "--pool", "20"]),
        "",
        &["--min-steps/--max-steps", "MAX_RECORDED_CELL_STEPS"],
    );
    refused(
        &["train", "--builtin", "disc", "--steps", "100000000", "--out", &o],
        "",
        &["--steps", "100000000", "MAX_TRAIN_STEPS"],
    );
    refused(&with(&["--fire-rate", "0"]), "", &["--fire-rate", "0 < rate <= 1"]);
    refused(&with(&["--threshold", "NaN"]), "", &["--threshold", "NaN", "finite"]);
    refused(&with(&["--lr", "inf"]), "", &["--lr", "finite"]);
    refused(
        &["train", "--builtin", "disc", "--samples", "1000000000", "--out", &o],
        "",
        &["--samples", "1000000000", "1000000"],
    );
}

#[test]
fn data_generate_refuses_a_billion_samples_before_running_the_twin() {
    let out = scratch("billion");
    refused(
        &["data", "generate", "--samples", "1000000000", "--out", out.to_str().unwrap()],
        "",
        &["--samples", "1000000000", "MAX_GENERATED_SAMPLES"],
    );
    assert!(!out.join("samples.csv").exists());
}

#[test]
fn board_and_vision_numbers_are_range_checked() {
    refused(&["board", "characterize", "--overload-g", "NaN"], "", &["--overload-g", "NaN", "finite"]);
    refused(&["board", "characterize", "--overload-g", "1e30"], "", &["--overload-g", "100000"]);
    refused(&["board", "simulate", "--x", "NaN", "--y", "0"], "", &["--x", "NaN", "finite"]);
    refused(&["board", "simulate", "--x", "1e30", "--y", "0"], "", &["--x", "1000000"]);
    refused(&["board", "calibrate", "--repetitions", "1000000000"], "", &["--repetitions", "1..=1000"]);
    let png = scratch("render.png");
    let p = png.to_str().unwrap();
    refused(&["vision", "render", p, "--at=1e30,15"], "", &["--at", "10000 mm"]);
    refused(
        &["vision", "render", p, "--width", "65535", "--height", "65535"],
        "",
        &["65535x65535", "MAX_RENDER_PIXELS"],
    );
    refused(&["vision", "render", p, "--tilt", "NaN"], "", &["--tilt", "finite"]);
    assert!(!png.exists());
}

#[test]
fn a_65535_square_swarm_is_refused() {
    let readings = scratch_with("swarm-readings.txt", &"0 ".repeat(16));
    let r = readings.to_str().unwrap();
    let m = model();
    let args = ["swarm", "run", "--model", &m, "--readings", r, "--transport", "sim", "--duration", "1"];
    refused(&[&args[..], &["--rows", "65535", "--cols", "65535"]].concat(), "", &["65535", "65536"]);
}
