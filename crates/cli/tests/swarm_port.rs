//! `ncasense swarm run --sensor port PATH`: decentralized agents fed by a board's frame
//! stream. The simulated board (`device simulate`, the twin of the data set the model was
//! trained on) writes a captured stream: an empty board for the baseline, then one object.
//! The agents, each on its own clock, must end up nearer the object than the board centre is.

mod common;

use common::{command, temp_dir};
use serde_json::Value;

#[test]
fn agents_fed_from_a_port_stream_find_the_object() {
    let dir = temp_dir("trained");
    let (model, cal) = common::twin_model_and_calibration(&dir);

    let (x, y) = (35.0, 30.0);
    let script = dir.join("script.json");
    std::fs::write(&script, format!(r#"[{{"t": 0, "object": null}}, {{"t": 1, "object": "A", "x": {x}, "y": {y}}}]"#))
        .unwrap();
    let capture = dir.join("capture.bin");
    common::simulate_to_file(&capture, Some(&script), &["--twin-seed", "0", "--frames", "40"]);

    let run = command()
        .args(["swarm", "run", "--transport", "inproc", "--duration", "2", "--every", "0.5", "--json"])
        .args(["--baseline-frames", "15", "--truth", &format!("{x},{y}"), "--model"])
        .arg(&model)
        .arg("--calibration")
        .arg(&cal)
        .arg("--sensor")
        .arg("port")
        .arg(&capture)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{stderr}");
    let lines: Vec<Value> = common::json_lines(&run.stdout);
    // The port's counters: 40 frames, 15 for the baseline, the other 25 applied, none damaged.
    let port = lines.iter().find_map(|l| l.get("port")).expect("a port summary line");
    assert_eq!(port["frames"], 40, "{port}");
    assert_eq!(port["baseline_frames"], 15, "{port}");
    assert_eq!(port["applied"], 25, "{port}");
    assert_eq!(port["bad_blocks"], 0, "{port}");
    // The last observation: all 16 agents heard, nearer the object than the board centre is.
    let last = lines.iter().rev().find(|l| l.get("error").is_some_and(|e| e.is_number())).expect("an observation");
    assert_eq!(last["publishing"], 16, "{last}");
    let err = last["error"].as_f64().unwrap();
    let centre = f64::hypot(x, y);
    assert!(err < 0.75 * centre, "final error {err:.1} mm; the board centre is {centre:.1} mm away: {last}");

    // Bad uses are refused with a reason.
    let refuse = |extra: &[&str], why: &str| {
        let out = command().args(["swarm", "run", "--model"]).arg(&model).args(extra).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success() && err.contains(why), "{extra:?}: {err}");
    };
    refuse(&["--sensor", "port"], "needs the port's path");
    refuse(&["--sensor", "port", capture.to_str().unwrap(), "--transport", "sim"], "runs in real time");
    refuse(&["--sensor", "serial"], "accepted values are file, twin, port PATH");
    let _ = std::fs::remove_dir_all(&dir);
}
