//! End to end through the binary: the simulated board streams over a pseudo-terminal and
//! `ncasense live --json` reads it; a captured stream with corrupted frames is replayed from a
//! file.

mod common;

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;

use common::{temp_dir, BIN};

struct Killed(Child);
impl Drop for Killed {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn cell_centre(k: usize) -> [f64; 2] {
    [-56.25 + (k % 4) as f64 * 37.5, -56.25 + (k / 4) as f64 * 37.5]
}

/// Where the readings put the load: the reading-weighted mean of the centres of the coils
/// reading above the noise.
fn reading_centroid(readings: &[f64]) -> Option<[f64; 2]> {
    let w = |r: f64| if r > 2.0 { r } else { 0.0 };
    let total: f64 = readings.iter().map(|&r| w(r)).sum();
    if total <= 0.0 {
        return None;
    }
    let mut c = [0.0; 2];
    for (k, r) in readings.iter().enumerate() {
        let p = cell_centre(k);
        c[0] += w(*r) * p[0] / total;
        c[1] += w(*r) * p[1] / total;
    }
    Some(c)
}

#[test]
fn simulator_and_live_json_through_a_pty() {
    let dir = temp_dir("pty");
    let script = dir.join("script.json");
    // 40 Hz: empty for 1 s (the baseline), then A on the upper right, then B on the lower left.
    std::fs::write(
        &script,
        r#"[{"t": 0, "object": null},
            {"t": 1.0, "object": "A", "x": 30, "y": 25},
            {"t": 2.25, "object": "B", "x": -25, "y": -20, "angle_deg": 10}]"#,
    )
    .unwrap();
    let mut sim = Killed(
        Command::new(BIN)
            .args(["device", "simulate", "--rate", "40", "--frames", "140", "--seed", "3", "--truth"])
            .arg("--script")
            .arg(&script)
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    let mut sim_out = BufReader::new(sim.0.stdout.take().unwrap());
    let mut port = String::new();
    sim_out.read_line(&mut port).unwrap();
    let port = port.trim().to_string();
    assert!(port.starts_with("/dev/"), "first line is the pty path: {port:?}");
    let record = dir.join("rec");
    let mut live = Killed(
        Command::new(BIN)
            .args(["live", "--json", "--baseline-frames", "10", "--steps-per-frame", "2", "--port", &port])
            .arg("--record")
            .arg(&record)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    );
    // Drain live's output while it runs (a full pipe would stall it).
    let live_out = live.0.stdout.take().unwrap();
    let out_reader = std::thread::spawn(move || {
        BufReader::new(live_out).lines().map(|l| serde_json::from_str::<Value>(&l.unwrap()).unwrap()).collect()
    });
    let live_err = live.0.stderr.take().unwrap();
    let err_reader =
        std::thread::spawn(move || BufReader::new(live_err).lines().map(|l| l.unwrap() + "\n").collect::<String>());
    // The simulator's truth lines, seq -> object.
    let truth_reader = std::thread::spawn(move || {
        let mut truth = std::collections::HashMap::new();
        for line in sim_out.lines() {
            let v: Value = serde_json::from_str(&line.unwrap()).unwrap();
            truth.insert(v["seq"].as_u64().unwrap(), v["object"].clone());
        }
        truth
    });
    let deadline = Instant::now() + Duration::from_secs(20);
    while sim.0.try_wait().unwrap().is_none() {
        assert!(Instant::now() < deadline, "the simulator did not finish");
        std::thread::sleep(Duration::from_millis(50));
    }
    let truth = truth_reader.join().unwrap();
    std::thread::sleep(Duration::from_millis(500));
    live.0.kill().unwrap();
    let lines: Vec<Value> = out_reader.join().unwrap();
    let stderr = err_reader.join().unwrap();

    // Frames arrive, in order, without loss or damage.
    assert!(
        lines.len() >= 110,
        "only {} frames from seq {:?}; live said: {stderr}",
        lines.len(),
        lines.first().map(|l| l["seq"].clone())
    );
    let seqs: Vec<u64> = lines.iter().map(|l| l["seq"].as_u64().unwrap()).collect();
    assert!(seqs.windows(2).all(|w| w[1] == w[0] + 1), "{seqs:?}");
    let last = lines.last().unwrap();
    assert_eq!(last["stats"]["crc_errors"], 0);
    assert_eq!(last["dropped"], 0);
    let fps = last["fps"].as_f64().unwrap();
    assert!((30.0..50.0).contains(&fps), "frame rate {fps}");
    assert!(stderr.contains("vanished") || stderr.contains("cannot open"), "the end of the simulator is reported");

    // The readings follow the script.
    let (mut empty, mut checked_a, mut checked_b) = (0, 0, 0);
    for l in &lines {
        let Some(readings) = l["readings"].as_array() else { continue };
        let readings: Vec<f64> = readings.iter().map(|v| v.as_f64().unwrap()).collect();
        let seq = l["seq"].as_u64().unwrap();
        // Skip the frame where the scene changes (the change may fall inside it).
        let (now, before) = (&truth[&seq], truth.get(&(seq.wrapping_sub(1))).unwrap_or(&Value::Null));
        if now != before {
            continue;
        }
        let max = readings.iter().cloned().fold(f64::MIN, f64::max);
        if now.is_null() {
            assert!(max < 3.0, "seq {seq}: empty board reads {max}");
            empty += 1;
            continue;
        }
        let (x, y) = (now["x"].as_f64().unwrap(), now["y"].as_f64().unwrap());
        let c = reading_centroid(&readings).expect("a loaded board has positive readings");
        let err = ((c[0] - x).powi(2) + (c[1] - y).powi(2)).sqrt();
        assert!(err < 15.0, "seq {seq}: readings centre {c:?} vs object at ({x}, {y})");
        assert!(max > 10.0, "seq {seq}: loaded board reads only {max}");
        let heaviest = (0..16).max_by(|&a, &b| readings[a].total_cmp(&readings[b])).unwrap();
        let nearest = (0..16)
            .min_by(|&a, &b| {
                let d = |k: usize| (cell_centre(k)[0] - x).powi(2) + (cell_centre(k)[1] - y).powi(2);
                d(a).total_cmp(&d(b))
            })
            .unwrap();
        assert_eq!(heaviest, nearest, "seq {seq}");
        if now["object"] == "A" {
            checked_a += 1;
        } else {
            checked_b += 1;
        }
    }
    assert!(empty >= 5 && checked_a >= 30 && checked_b >= 30, "{empty} {checked_a} {checked_b}");

    // The agents run: estimates change from frame to frame once readings flow.
    let live_frames: Vec<&Value> = lines.iter().filter(|l| l["phase"] == "live").collect();
    let moved = live_frames.windows(2).filter(|w| w[0]["estimates"] != w[1]["estimates"]).count();
    assert!(moved + 1 >= live_frames.len(), "agent state must advance every frame");

    // Every frame was recorded, flushed.
    let csv = std::fs::read_to_string(record.join("frames.csv")).unwrap();
    assert_eq!(csv.lines().count(), lines.len() + 1, "header plus one row per frame");
    let info: Value = serde_json::from_str(&std::fs::read_to_string(record.join("recording.json")).unwrap()).unwrap();
    assert_eq!(info["baseline"].as_array().map(|b| b.len()), Some(16));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn replayed_capture_with_corrupted_frames_yields_every_good_frame() {
    let dir = temp_dir("replay");
    let capture = dir.join("capture.bin");
    let sim = Command::new(BIN)
        .args([
            "device",
            "simulate",
            "--walk",
            "L",
            "--frames",
            "200",
            "--corrupt-rate",
            "0.1",
            "--garbage-rate",
            "0.05",
        ])
        .args(["--seed", "11", "--truth", "--to-file"])
        .arg(&capture)
        .output()
        .unwrap();
    assert!(sim.status.success(), "{}", String::from_utf8_lossy(&sim.stderr));
    let truth: Vec<Value> = common::json_lines(&sim.stdout);
    assert_eq!(truth.len(), 200);
    let corrupted: Vec<u64> =
        truth.iter().filter(|t| t["damaged"] == true).map(|t| t["seq"].as_u64().unwrap()).collect();
    assert!(corrupted.len() > 10, "{}", corrupted.len());

    let lines = common::live_json(&[&"--baseline-frames", &"1", &"--port", &capture]);
    let got: Vec<u64> = lines.iter().map(|l| l["seq"].as_u64().unwrap()).collect();
    // A frame that only had garbage before it arrives intact; a bit-flipped one never does.
    let flipped: Vec<u64> = truth
        .iter()
        .filter(|t| t["damaged"] == true)
        .map(|t| t["seq"].as_u64().unwrap())
        .filter(|s| !got.contains(s))
        .collect();
    for t in &truth {
        let seq = t["seq"].as_u64().unwrap();
        if t["damaged"] == false {
            assert!(got.contains(&seq), "good frame {seq} lost");
        }
    }
    assert!(!flipped.is_empty());
    let stats = &lines.last().unwrap()["stats"];
    assert!(stats["crc_errors"].as_u64().unwrap() + stats["malformed"].as_u64().unwrap() >= flipped.len() as u64);

    let decode = Command::new(BIN).args(["device", "decode"]).arg(&capture).output().unwrap();
    let summary: Value = serde_json::from_str(String::from_utf8_lossy(&decode.stdout).lines().last().unwrap()).unwrap();
    assert_eq!(summary["wire"], "binary");
    assert_eq!(summary["stats"]["frames"].as_u64().unwrap(), got.len() as u64);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_options_are_refused_with_the_accepted_range() {
    let out = Command::new(BIN).args(["device", "simulate", "--drop-rate", "2"]).output().unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("drop rate 2: accepted range is 0..=1"));
    let out = Command::new(BIN).args(["device", "simulate", "--walk", "Q"]).output().unwrap();
    assert!(String::from_utf8_lossy(&out.stderr).contains("unknown object"));
    let dir = temp_dir("badscript");
    let script = dir.join("s.json");
    std::fs::write(&script, r#"[{"t": 1, "object": "A", "x": "left"}]"#).unwrap();
    let out = Command::new(BIN).args(["device", "simulate", "--script"]).arg(&script).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("s.json: line 1"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn calibrated_readings_weigh_the_object() {
    let dir = temp_dir("cal");
    let cal = dir.join("calibration.json");
    let out = Command::new(BIN).args(["board", "calibrate", "--out"]).arg(&cal).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let script = dir.join("script.json");
    std::fs::write(
        &script,
        r#"[{"t": 0, "object": null}, {"t": 1, "object": "A", "x": 10, "y": -5}, {"t": 2, "object": "B", "x": 0, "y": 0}]"#,
    )
    .unwrap();
    let capture = dir.join("capture.bin");
    common::simulate_to_file(&capture, Some(&script), &["--frames", "60", "--rate", "20"]);
    let lines = common::live_json(&[&"--baseline-frames", &"10", &"--calibration", &cal, &"--port", &capture]);
    assert_eq!(lines.len(), 60);
    // Coils cover (30 / 37.5)^2 = 64 % of the surface: a face spanning several coils puts
    // about that share of its weight on them (crosstalk adds a little).
    for (seq, mass) in [(15, 0.0), (35, 150.0), (55, 500.0)] {
        let r: Vec<f64> = lines[seq]["readings"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
        let total: f64 = r.iter().sum();
        let expected = 0.64 * mass;
        assert!((total - expected).abs() < 0.2 * expected + 25.0, "frame {seq}: {total} g for {expected} g");
    }

    // A labelled recording is a data set the rest of the project reads: 50 live frames after
    // the 10 baseline frames, the first 30 left out while B is put down.
    let rec = dir.join("rec");
    let out = Command::new(BIN)
        .args(["live", "--json", "--baseline-frames", "10", "--settle-frames", "30", "--label", "B@0,0"])
        .arg("--calibration")
        .arg(&cal)
        .arg("--record")
        .arg(&rec)
        .arg("--port")
        .arg(&capture)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let stats =
        Command::new(BIN).args(["data", "stats", "--json", "--data"]).arg(rec.join("dataset")).output().unwrap();
    assert!(stats.status.success(), "{}", String::from_utf8_lossy(&stats.stderr));
    let stats: Value = serde_json::from_slice(&stats.stdout).unwrap();
    assert_eq!(stats["samples"], 20);
    assert_eq!(stats["per_object"][0]["object"], "B");
    assert!(stats["calibrated"]["max"].as_f64().unwrap() > 50.0, "{stats}");
    let out = Command::new(BIN).args(["live", "--json", "--label", "B@0,0", "--port"]).arg(&capture).output().unwrap();
    assert!(String::from_utf8_lossy(&out.stderr).contains("--label needs --record DIR and --calibration FILE"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_saved_model_runs_live_exactly_as_the_agent_rule_does() {
    use ncasense::device::session::BatchedAgents;
    use ncasense::model::{NcaConfig, NcaModel};
    use rand::SeedableRng;

    let dir = temp_dir("model");
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(21);
    let mut model = NcaModel::random(NcaConfig::paper_absolute(), 0.05, &mut rng);
    // A calibrated model states its 90 % radius on every line: floor + scale * spread.
    model.config.uncertainty = Some(ncasense::model::CalibratedUncertainty {
        method: ncasense::model::CalibrationMethod::Affine,
        scale: 2.0,
        floor: 1.5,
        nominal_coverage: 0.9,
        training_coverage: 0.9,
        samples: 100,
    });
    let path = dir.join("model.safetensors");
    ncasense::model::io::save(&model, &path).unwrap();
    let capture = dir.join("capture.bin");
    common::simulate_to_file(&capture, None, &["--walk", "T", "--frames", "30", "--seed", "4"]);
    let lines = common::live_json(&[
        &"--baseline-frames",
        &"5",
        &"--steps-per-frame",
        &"3",
        &"--seed",
        &"9",
        &"--model",
        &path,
        &"--port",
        &capture,
    ]);
    assert_eq!(lines.len(), 30);
    // Replay the readings live printed through the agent rule with the same fire-mask seed.
    let mut agents = BatchedAgents::new(model, 4, 4, 9).unwrap();
    let f32s = |v: &Value| -> Vec<f32> { v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap() as f32).collect() };
    let mut compared = 0;
    for l in &lines {
        let Some(readings) = l["readings"].as_array() else { continue };
        let readings: Vec<f32> = readings.iter().map(|x| x.as_f64().unwrap() as f32).collect();
        agents.set_readings(&readings);
        agents.step(3).unwrap();
        let printed: Vec<f32> = l["estimates"].as_array().unwrap().iter().flat_map(f32s).collect();
        let expected: Vec<f32> = agents.estimates().unwrap().into_iter().flatten().collect();
        assert_eq!(printed, expected, "seq {}", l["seq"]);
        let (spread, radius) = (l["spread"].as_f64().unwrap(), l["radius90"].as_f64().unwrap());
        assert!(spread >= 0.0 && (radius - (1.5 + 2.0 * spread)).abs() < 1e-3, "seq {}: {spread} {radius}", l["seq"]);
        compared += 1;
    }
    assert_eq!(compared, 25);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn csv_lines_are_detected_and_read_like_binary_frames() {
    let dir = temp_dir("csv");
    let capture = dir.join("capture.csv");
    common::simulate_to_file(&capture, None, &["--wire", "csv", "--walk", "S", "--frames", "25", "--seed", "2"]);
    let text = std::fs::read_to_string(&capture).unwrap();
    assert_eq!(text.lines().count(), 25);
    assert!(text.lines().all(|l| l.split(',').count() == 18), "seq, timestamp and 16 words per line");
    let live = Command::new(BIN).args(["live", "--json", "--baseline-frames", "5", "--port"]).arg(&capture).output();
    let live = live.unwrap();
    let lines: Vec<Value> = common::json_lines(&live.stdout);
    assert_eq!(lines.len(), 25);
    let first: Vec<u64> = text.lines().next().unwrap().split(',').skip(2).map(|v| v.parse().unwrap()).collect();
    let codes: Vec<u64> = lines[0]["codes"].as_array().unwrap().iter().map(|v| v.as_u64().unwrap()).collect();
    assert_eq!(codes, first);
    let decode = Command::new(BIN).args(["device", "decode"]).arg(&capture).output().unwrap();
    let summary: Value = serde_json::from_slice(&decode.stdout).unwrap();
    assert_eq!(summary["wire"], "csv");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A model trained briefly on the twin's data set, run live on the simulated board: the
/// agents' mean estimate must end up nearer each scripted object than the board centre is,
/// and follow the object when it moves.
#[test]
fn a_trained_model_follows_the_scripted_object() {
    let dir = temp_dir("trained");
    let (model, cal) = common::twin_model_and_calibration(&dir);

    // The same twin (seed 0) as the data set, so the calibration fits it.
    let script = dir.join("script.json");
    let spots = [("A", 35.0, 30.0), ("H", -35.0, -30.0), ("B", 30.0, -30.0), ("T", -30.0, 35.0)];
    let mut entries = vec![r#"{"t": 0, "object": null}"#.to_string()];
    for (i, (o, x, y)) in spots.iter().enumerate() {
        entries.push(format!(r#"{{"t": {}, "object": "{o}", "x": {x}, "y": {y}}}"#, 1.0 + 2.0 * i as f64));
    }
    std::fs::write(&script, format!("[{}]", entries.join(","))).unwrap();
    let capture = dir.join("capture.bin");
    common::simulate_to_file(&capture, Some(&script), &["--twin-seed", "0", "--frames", "180"]);
    let lines = common::live_json(&[
        &"--baseline-frames",
        &"15",
        &"--steps-per-frame",
        &"2",
        &"--model",
        &model,
        &"--calibration",
        &cal,
        &"--port",
        &capture,
    ]);
    assert_eq!(lines.len(), 180);
    let mean_at = |seq: usize| {
        let m = lines[seq]["mean"].as_array().unwrap();
        [m[0].as_f64().unwrap(), m[1].as_f64().unwrap()]
    };
    let dist = |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).hypot(a[1] - b[1]);
    let mut report = Vec::new();
    let mut failures = 0;
    for (i, (o, x, y)) in spots.iter().enumerate() {
        // The last second of each 2 s placement (frames at 20 Hz).
        let start = 20 + 40 * i + 20;
        let errs: Vec<f64> = (start..start + 20).map(|s| dist(mean_at(s), [*x, *y])).collect();
        let err = errs.iter().sum::<f64>() / errs.len() as f64;
        let centre = dist([0.0, 0.0], [*x, *y]);
        report.push(format!("{o} at ({x}, {y}): mean estimate {err:.1} mm away (board centre {centre:.1})"));
        if err >= 0.75 * centre {
            failures += 1;
        }
    }
    eprintln!("{report:#?}");
    assert_eq!(failures, 0, "{report:#?}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_8x8_board_streams_calibrates_and_reads_and_a_size_mismatch_is_named() {
    let dir = temp_dir("8x8");
    let cal = dir.join("calibration-8x8.json");
    let out = Command::new(BIN).args(["board", "calibrate", "--rows", "8", "--cols", "8", "--out"]).arg(&cal).output();
    let out = out.unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let script = dir.join("script.json");
    // Empty for the baseline, then B near the board's (+x, +y) corner: 8x8 coils of 37.5 mm
    // span +-150 mm, so (100, 90) lies over coils of rows 6..7, cols 6..7.
    std::fs::write(&script, r#"[{"t": 0, "object": null}, {"t": 0.5, "object": "B", "x": 100, "y": 90}]"#).unwrap();
    let capture = dir.join("capture-8x8.bin");
    common::simulate_to_file(
        &capture,
        Some(&script),
        &["--rows", "8", "--cols", "8", "--frames", "20", "--rate", "20"],
    );
    let lines = common::live_json(&[
        &"--rows",
        &"8",
        &"--cols",
        &"8",
        &"--baseline-frames",
        &"5",
        &"--calibration",
        &cal,
        &"--port",
        &capture,
    ]);
    assert_eq!(lines.len(), 20);
    let last = &lines[19];
    assert_eq!(last["codes"].as_array().unwrap().len(), 64);
    assert_eq!(last["estimates"].as_array().unwrap().len(), 64);
    let r: Vec<f64> = last["readings"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    let heaviest = (0..64).max_by(|&a, &b| r[a].total_cmp(&r[b])).unwrap();
    assert!(
        heaviest / 8 >= 6 && heaviest % 8 >= 6,
        "the load lies on the (+x, +y) corner coils, not {heaviest}: {r:?}"
    );
    assert!(r.iter().sum::<f64>() > 200.0, "B weighs 500 g: {r:?}");

    // The default 4x4 session refuses the 64-channel stream with both sizes named.
    let live = Command::new(BIN).args(["live", "--json", "--port"]).arg(&capture).output().unwrap();
    assert!(!live.status.success());
    let err = String::from_utf8_lossy(&live.stderr);
    assert!(err.contains("frames of 64 channels") && err.contains("--rows 4 --cols 4 expects 16"), "{err}");
    // A calibration of another size is refused before reading.
    let live =
        Command::new(BIN).args(["live", "--json", "--calibration"]).arg(&cal).arg("--port").arg(&capture).output();
    let err = String::from_utf8_lossy(&live.unwrap().stderr).into_owned();
    assert!(err.contains("8 x 8 coils") && err.contains("--rows 4 --cols 4"), "{err}");
    // The wire's channel count is one byte.
    let out = Command::new(BIN).args(["device", "simulate", "--rows", "16", "--cols", "16", "--frames", "1"]).output();
    let err = String::from_utf8_lossy(&out.unwrap().stderr).into_owned();
    assert!(err.contains("rows * cols <= 255"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}
