//! A moving object recorded on the simulated board and imported with its script: `device
//! simulate --script` plays a circle, `live --record` records it (with a calibration), and
//! `data import --recording ... --script ...` makes a motion data set whose centres are the
//! script's at each frame's time and whose readings are those live gave the agents.

mod common;

use std::f64::consts::PI;
use std::path::Path;

use common::{ncasense, temp_dir};
use ncasense::dataset::Dataset;
use serde_json::Value;

fn cell_centre(k: usize) -> [f64; 2] {
    [-56.25 + (k % 4) as f64 * 37.5, -56.25 + (k / 4) as f64 * 37.5]
}

/// The reading-weighted mean of the centres of the coils reading above 5 g.
fn reading_centroid(readings: &[f32]) -> [f64; 2] {
    let w = |r: f32| if r > 5.0 { r as f64 } else { 0.0 };
    let total: f64 = readings.iter().map(|&r| w(r)).sum::<f64>().max(1e-9);
    let mut c = [0.0; 2];
    for (k, &r) in readings.iter().enumerate() {
        c[0] += w(r) * cell_centre(k)[0] / total;
        c[1] += w(r) * cell_centre(k)[1] / total;
    }
    c
}

/// Import `rec` with `script`, the script's t = 0 at sender time `start_us`.
fn import(rec: &Path, script: &Path, cal: &Path, out: &Path, start_us: &str) -> Dataset {
    let s = |p: &Path| p.to_str().unwrap().to_string();
    let (rec, script, cal, out_s) = (s(rec), s(script), s(cal), s(out));
    let args = ["data", "import", "--recording", &rec, "--script", &script, "--script-start-us", start_us];
    let (ok, stdout, err) =
        ncasense(&[&args[..], &["--recording-calibration", &cal, "--out", &out_s, "--force"]].concat());
    assert!(ok, "{err}");
    assert!(stdout.contains("true centre per frame from the script"), "{stdout}");
    Dataset::load(out).unwrap()
}

/// Mean distance of each sample's centre from its readings' centroid, mm.
fn centroid_error(d: &Dataset) -> f64 {
    let e: f64 = d
        .samples
        .iter()
        .map(|s| {
            let c = reading_centroid(&s.calibrated);
            (c[0] - s.centre[0] as f64).hypot(c[1] - s.centre[1] as f64)
        })
        .sum();
    e / d.samples.len() as f64
}

#[test]
fn a_recorded_moving_object_imports_with_its_script_as_truth() {
    let dir = temp_dir("circle");
    let cal = dir.join("calibration.json");
    let (ok, _, err) = ncasense(&["board", "calibrate", "--out", cal.to_str().unwrap()]);
    assert!(ok, "{err}");
    // Empty for 1 s (the baseline), then A on a circle of 30 mm once every 2 s (94 mm/s), an
    // entry between every two frames of 20 Hz.
    let mut entries = vec![r#"{"t": 0, "object": null}"#.to_string()];
    for k in 20..100 {
        let t = (k as f64 + 0.5) * 0.05;
        let (x, y) = (30.0 * (PI * t).cos(), 30.0 * (PI * t).sin());
        entries.push(format!(r#"{{"t": {t}, "object": "A", "x": {x:.3}, "y": {y:.3}}}"#));
    }
    let script = dir.join("circle.json");
    std::fs::write(&script, format!("[{}]", entries.join(",\n"))).unwrap();
    let capture = dir.join("capture.bin");
    common::simulate_to_file(&capture, Some(&script), &["--frames", "100", "--rate", "20", "--seed", "5"]);
    let rec = dir.join("rec");
    let live = common::live_json(&[
        &"--baseline-frames",
        &"10",
        &"--calibration",
        &cal,
        &"--record",
        &rec,
        &"--port",
        &capture,
    ]);
    assert_eq!(live.len(), 100);

    // The simulator's clock is the script's: t = 0 at sender time 0.
    let d = import(&rec, &script, &cal, &dir.join("set"), "0");
    assert_eq!((d.info.format_version, d.info.sequences.len(), d.sequences()[0].samples.len()), (2, 1, 79));
    assert!((d.info.sequences[0].frame_rate_hz - 20.0).abs() < 0.01);
    // Frames 10.. are live; A lies there from seq 21 (t = 1.025 s is the first entry with A).
    let by_seq = |seq: u64| live.iter().find(|l| l["seq"] == seq).unwrap();
    for s in &d.samples {
        let seq = 10 + s.frame.unwrap().frame as u64;
        let t = seq as f64 * 0.05;
        let e = (t / 0.05 - 0.5).floor() * 0.05 + 0.025; // the entry in force
        let truth = [30.0 * (PI * e).cos(), 30.0 * (PI * e).sin()];
        assert!(
            (s.centre[0] as f64 - truth[0]).abs() < 1e-3 && (s.centre[1] as f64 - truth[1]).abs() < 1e-3,
            "seq {seq}"
        );
        // The readings are those live gave the agents (calibrated grams).
        let given: Vec<f64> =
            by_seq(seq)["readings"].as_array().unwrap().iter().map(Value::as_f64).map(Option::unwrap).collect();
        for (a, b) in s.calibrated.iter().zip(&given) {
            assert!((*a as f64 - b).abs() < 1e-3 * (1.0 + b.abs()), "seq {seq}: {a} vs {b}");
        }
    }
    // The readings put the load where the centres say (within the board's spread of a few
    // mm); a clock off by 1 s puts the truth on the other side of the circle.
    let right = centroid_error(&d);
    assert!(right < 12.0, "centroid vs centre {right} mm");
    let shifted = import(&rec, &script, &cal, &dir.join("shifted"), "1000000");
    let wrong = centroid_error(&shifted);
    assert!(wrong > 2.0 * right + 10.0, "a shifted clock: {wrong} mm against {right} mm");
    let _ = std::fs::remove_dir_all(&dir);
}
