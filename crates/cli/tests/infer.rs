//! `ncasense infer` end to end: the binary on the reference kit's models and on models written
//! here, its JSON output, determinism, and every refusal of bad input.

mod common;

use std::io::Write;
use std::process::{Output, Stdio};

use ncasense::agent::StateLayout;
use ncasense::model::{NcaConfig, NcaModel};
use rand::SeedableRng;
use serde_json::Value;

use common::{command, kit, scratch as tmp};

/// Run `ncasense infer ARGS` with `stdin` as the readings (`--readings -`).
fn infer(args: &[&str], stdin: &str) -> Output {
    let mut child = command()
        .arg("infer")
        .args(args)
        .args(["--readings", "-"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // The binary may refuse before reading its input (a bad model): a broken pipe is fine.
    let _ = child.stdin.take().unwrap().write_all(stdin.as_bytes());
    child.wait_with_output().unwrap()
}

fn ok_json(out: &Output) -> Value {
    assert!(out.status.success(), "stderr: {}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap()
}

fn refused(out: &Output) -> String {
    assert!(!out.status.success(), "expected a refusal, got {}", String::from_utf8_lossy(&out.stdout));
    assert!(out.stdout.is_empty(), "nothing on stdout when refused");
    String::from_utf8_lossy(&out.stderr).into_owned()
}

fn line(values: &[f64]) -> String {
    values.iter().map(|v| v.to_string()).collect::<Vec<_>>().join(",")
}

fn numbers(v: &Value) -> Vec<f64> {
    match v {
        Value::Array(a) => a.iter().flat_map(numbers).collect(),
        Value::Number(n) => vec![n.as_f64().unwrap()],
        other => panic!("not a number: {other}"),
    }
}

#[test]
fn kit_model_output_matches_pytorch() {
    let fixture: Value =
        serde_json::from_str(&std::fs::read_to_string(kit("../crosscheck/kit_torch.json")).expect("torch fixture"))
            .unwrap();
    let case = fixture["cases"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["name"] == "Calibrated.safetensors-all-fire")
        .expect("case");
    let reading = line(&numbers(&case["reading"]));
    let model = kit("Calibrated.safetensors");
    let out = infer(&["--model", model.to_str().unwrap(), "--fire-rate", "1", "--steps", "20"], &reading);
    let v = ok_json(&out);
    let agents = numbers(&v["agents"]);
    let expected = numbers(&case["agents"]);
    assert_eq!(agents.len(), 32, "16 agents, [x, y] each");
    for (a, b) in agents.iter().zip(&expected) {
        assert!((a - b).abs() <= 2e-4 * b.abs().max(1.0), "{a} vs PyTorch {b}");
    }
    let mean = numbers(&v["mean"]);
    let mx = agents.iter().step_by(2).sum::<f64>() / 16.0;
    assert!((mean[0] - mx).abs() < 1e-3, "mean is the agents' mean");
    // The kit file has no ncasense metadata: a note says what was defaulted.
    assert!(String::from_utf8_lossy(&out.stderr).contains("paper's defaults"));
}

#[test]
fn one_reading_gives_an_object_several_an_array() {
    let model = kit("Calibrated.safetensors");
    let m = model.to_str().unwrap();
    let r1 = line(&[0.0, 0.0, 1.5, 0.0, 0.0, 10.0, 80.0, 20.0, 0.0, 30.0, 170.0, 40.0, 0.0, 5.0, 30.0, 5.0]);
    let r2 = line(&[50.0; 16]);
    let v = ok_json(&infer(&["--model", m, "--steps", "3"], &r1));
    assert!(v.is_object() && v["agents"].as_array().unwrap().len() == 16);
    // The kit's model has no calibration: the agents' spread, but no stated radius.
    assert!(v["radius90"].is_null() && v["spread"].as_f64().is_some_and(|s| s > 0.0), "{v}");
    let text = format!("# two readings\n{r1}\n\n{r2}  # second\n");
    let v = ok_json(&infer(&["--model", m, "--steps", "3"], &text));
    assert_eq!(v.as_array().unwrap().len(), 2);
    let v = ok_json(&infer(&["--model", m, "--steps", "3", "--array"], &r1));
    assert_eq!(v.as_array().unwrap().len(), 1);
}

#[test]
fn deterministic_at_fire_rate_one_and_seeded_otherwise() {
    let model = kit("Uncalibrated.safetensors");
    let m = model.to_str().unwrap();
    let r = line(&(0..16).map(|i| (i * 7 % 5) as f64 * 20.0).collect::<Vec<_>>());
    let a = infer(&["--model", m, "--fire-rate", "1", "--steps", "12", "--seed", "1"], &r);
    let b = infer(&["--model", m, "--fire-rate", "1", "--steps", "12", "--seed", "2"], &r);
    assert_eq!(ok_json(&a), ok_json(&b));
    let c = infer(&["--model", m, "--seed", "5"], &r);
    let d = infer(&["--model", m, "--seed", "5"], &r);
    let e = infer(&["--model", m, "--seed", "6"], &r);
    assert_eq!(ok_json(&c), ok_json(&d), "same seed, same output");
    assert_ne!(ok_json(&c), ok_json(&e), "another seed draws other steps and masks");
}

#[test]
fn other_board_sizes_and_the_relative_model() {
    let model = kit("Scalability.safetensors");
    let m = model.to_str().unwrap();
    // A horizontal domino on a 3x5 board: contact at (1, 1) and (1, 2).
    let mut r = vec![0.0; 15];
    r[6] = 1.0;
    r[7] = 1.0;
    let v =
        ok_json(&infer(&["--model", m, "--rows", "3", "--cols", "5", "--fire-rate", "1", "--steps", "20"], &line(&r)));
    assert_eq!(v["agents"].as_array().unwrap().len(), 15);
    assert_eq!(numbers(&v["mean"]).len(), 2);
    // No contact: the relative model estimates nothing.
    let v = ok_json(&infer(&["--model", m, "--rows", "3", "--cols", "5", "--steps", "2"], &line(&[0.0; 15])));
    assert!(v["mean"].is_null());
}

#[test]
fn a_200x200_board_runs_on_the_engine() {
    let model = kit("Calibrated.safetensors");
    let (rows, cols) = (200usize, 200usize);
    let r: Vec<f64> = (0..rows * cols).map(|i| ((i * 37) % 180) as f64).collect();
    let (rs, cs) = (rows.to_string(), cols.to_string());
    let args = ["--model", model.to_str().unwrap(), "--rows", &rs, "--cols", &cs, "--steps", "3", "--seed", "4"];
    let v = ok_json(&infer(&args, &line(&r)));
    let agents = v["agents"].as_array().unwrap();
    assert_eq!(agents.len(), rows * cols);
    assert!(numbers(&v["agents"]).iter().all(|x| x.is_finite()));
    assert_eq!(numbers(&v["mean"]).len(), 2);
}

#[test]
fn bad_readings_name_the_line() {
    let model = kit("Calibrated.safetensors");
    let m = model.to_str().unwrap();
    let good = line(&[1.0; 16]);
    let err = refused(&infer(&["--model", m], &format!("{good}\n# c\n1,2,3\n")));
    assert!(err.contains("line 3") && err.contains("expected 16"), "{err}");
    assert!(err.contains("--rows"), "hints at the board size: {err}");
    let err = refused(&infer(&["--model", m], &format!("{good}\n1,2,x,4,5,6,7,8,9,10,11,12,13,14,15,16\n")));
    assert!(err.contains("line 2, field 3") && err.contains("not a number"), "{err}");
    let err = refused(&infer(&["--model", m], "1,2,3,4,5,6,7,8,9,10,11,12,13,14,15,NaN"));
    assert!(err.contains("line 1, field 16") && err.contains("not a finite number"), "{err}");
    let err = refused(&infer(&["--model", m], "1,2,3,4,5,6,7,8,9,10,11,12,13,14,15,inf"));
    assert!(err.contains("not a finite number"), "{err}");
    let err = refused(&infer(&["--model", m], "# nothing here\n"));
    assert!(err.contains("no readings"), "{err}");
    let err = refused(&infer(&["--model", m, "--fire-rate", "1.5"], &good));
    assert!(err.contains("fire rate 1.5"), "{err}");
}

#[test]
fn models_that_do_not_fit_the_board_are_refused_before_running() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    // A relative model whose layout carries position constants.
    let mut c = NcaConfig::paper_relative();
    c.layout = StateLayout::PAPER_ABSOLUTE;
    let path = tmp("relative-with-constants.safetensors");
    NcaModel::random(c, 0.1, &mut rng).save(&path).unwrap();
    let err = refused(&infer(&["--model", path.to_str().unwrap()], &line(&[1.0; 16])));
    assert!(err.contains("relative variant takes no position constants"), "{err}");
    // Three sensor channels: a board gives one reading per cell.
    let mut c = NcaConfig::paper_absolute();
    c.layout.sensor = 3;
    let path = tmp("three-sensors.safetensors");
    NcaModel::random(c, 0.1, &mut rng).save(&path).unwrap();
    let err = refused(&infer(&["--model", path.to_str().unwrap()], &line(&[1.0; 16])));
    assert!(err.contains("3 sensor channels"), "{err}");
    // The override makes the kit's absolute file relative: its shapes carry constants.
    let kit_model = kit("Calibrated.safetensors");
    let err = refused(&infer(&["--model", kit_model.to_str().unwrap(), "--variant", "relative"], &line(&[1.0; 16])));
    assert!(err.contains("relative variant takes no position constants"), "{err}");
    // A layout override that does not fit the shapes names the tensor.
    let err = refused(&infer(&["--model", kit_model.to_str().unwrap(), "--layout", "2/0/1/10"], &line(&[1.0; 16])));
    assert!(err.contains("update.0.weight") && err.contains("expected [39, 1, 3, 3]"), "{err}");
}

#[test]
fn files_without_metadata_take_the_layout_from_the_shapes_or_the_flags() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
    let mut c = NcaConfig::paper_absolute();
    c.layout = StateLayout { estimate: 2, constants: 2, sensor: 1, hidden: 6 };
    let m = NcaModel::random(c, 0.1, &mut rng);
    // Strip the metadata: what torch's save_file(state_dict()) writes.
    let bytes = ncasense::model::io::to_bytes(&m, &Default::default()).unwrap();
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let mut header: Value = serde_json::from_slice(&bytes[8..8 + n]).unwrap();
    header.as_object_mut().unwrap().remove("__metadata__");
    let mut json = serde_json::to_vec(&header).unwrap();
    json.resize(json.len().next_multiple_of(8), b' ');
    let mut stripped = (json.len() as u64).to_le_bytes().to_vec();
    stripped.extend(json);
    stripped.extend(&bytes[8 + n..]);
    let path = tmp("no-metadata.safetensors");
    std::fs::write(&path, stripped).unwrap();
    let p = path.to_str().unwrap();
    // 11 channels and 8 outputs: 2/2/1/6 is the paper-default reading of those shapes.
    let v = ok_json(&infer(&["--model", p, "--steps", "2"], &line(&[3.0; 16])));
    assert_eq!(v["agents"].as_array().unwrap().len(), 16);
    let err = refused(&infer(&["--model", p, "--layout", "2/2/1/7"], &line(&[3.0; 16])));
    assert!(err.contains("has shape [33, 1, 3, 3], expected [36, 1, 3, 3]"), "{err}");
    let v = ok_json(&infer(
        &["--model", p, "--layout", "2/2/1/6", "--variant", "absolute", "--steps", "2"],
        &line(&[3.0; 16]),
    ));
    assert!(v.is_object());
    let err = refused(&infer(&["--model", p, "--variant", "diagonal"], &line(&[3.0; 16])));
    assert!(err.contains("accepted: absolute, relative"), "{err}");
}

#[test]
fn missing_or_corrupt_model_files_are_named() {
    let err = refused(&infer(&["--model", "/nonexistent/model.safetensors"], &line(&[1.0; 16])));
    assert!(err.contains("/nonexistent/model.safetensors"), "{err}");
    let path = tmp("truncated.safetensors");
    let bytes = std::fs::read(kit("Calibrated.safetensors")).unwrap();
    std::fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
    let err = refused(&infer(&["--model", path.to_str().unwrap()], &line(&[1.0; 16])));
    assert!(err.contains("truncated") && err.contains("truncated.safetensors"), "{err}");
}

#[test]
fn the_kit_scalability_model_is_read_row_col_and_printed_x_y() {
    let model = kit("Scalability.safetensors");
    let m = model.to_str().unwrap();
    // A T on an 8x8 board: bar on row 2 (cols 2..=4), stem at (3, 3). Cell (row, col) sits at
    // x = col - 3.5, y = row - 3.5 tiles, so the centroid is (-0.5, -1.25).
    let cells = [(2usize, 2usize), (2, 3), (2, 4), (3, 3)];
    let mut r = vec![0.0; 64];
    for (row, col) in cells {
        r[row * 8 + col] = 1.0;
    }
    let run = |extra: &[&str]| {
        let mut args = vec!["--model", m, "--rows", "8", "--cols", "8", "--fire-rate", "1", "--steps", "20"];
        args.extend_from_slice(extra);
        infer(&args, &line(&r))
    };
    let error = |v: &Value| {
        let agents = v["agents"].as_array().unwrap();
        cells
            .iter()
            .map(|&(row, col)| {
                let p = numbers(&agents[row * 8 + col]);
                (p[0] + 0.5).hypot(p[1] + 1.25)
            })
            .sum::<f64>()
            / 4.0
    };
    let out = run(&[]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("(row, col)"), "a note names the convention");
    let detected = ok_json(&out);
    let explicit = ok_json(&run(&["--estimate-order", "row-col"]));
    let as_stored = ok_json(&run(&["--estimate-order", "x-y"]));
    assert_eq!(detected, explicit);
    let (good, bad) = (error(&detected), error(&as_stored));
    assert!(good < 0.6 && good < 0.6 * bad, "row-col {good:.3} tiles vs as stored {bad:.3}");
    let err = refused(&run(&["--estimate-order", "y-x"]));
    assert!(err.contains("accepted: x-y, row-col"), "{err}");
    let calibrated = kit("Calibrated.safetensors");
    let err =
        refused(&infer(&["--model", calibrated.to_str().unwrap(), "--estimate-order", "row-col"], &line(&[1.0; 16])));
    assert!(err.contains("only with the relative variant"), "{err}");
}

#[test]
fn flip_rows_runs_the_kit_models_on_spec_order_readings() {
    let model = kit("Calibrated.safetensors");
    let m = model.to_str().unwrap();
    // 200 g on SPEC row 0 (the board's -y edge), column 1.
    let mut r = vec![0.0; 16];
    r[1] = 200.0;
    let run = |extra: &[&str]| {
        let mut args = vec!["--model", m, "--fire-rate", "1", "--steps", "20"];
        args.extend_from_slice(extra);
        ok_json(&infer(&args, &line(&r)))
    };
    // As stored, the kit's model reads row 0 at +y; with --flip-rows it sees the load on its
    // row 3 and puts it at -y, where SPEC says row 0 lies.
    let (kit_order, flipped) = (run(&[]), run(&["--flip-rows"]));
    let (y_kit, y_flipped) = (numbers(&kit_order["mean"])[1], numbers(&flipped["mean"])[1]);
    assert!(y_kit > 15.0, "kit order: row 0 at +y, got y = {y_kit}");
    assert!(y_flipped < -15.0, "flipped: row 0 at -y, got y = {y_flipped}");
    // Flipping the reading by hand instead gives the same estimates, with the agents listed
    // in the flipped order.
    let mut by_hand = r.clone();
    ncasense::model::readings::flip_rows(&mut by_hand, 4);
    let args = ["--model", m, "--fire-rate", "1", "--steps", "20"];
    let hand = ok_json(&infer(&args, &line(&by_hand)));
    assert_eq!(hand["mean"], flipped["mean"]);
    let (hand_agents, flipped_agents) = (hand["agents"].as_array().unwrap(), flipped["agents"].as_array().unwrap());
    for (k, agent) in flipped_agents.iter().enumerate() {
        let f = (3 - k / 4) * 4 + k % 4;
        assert_eq!(*agent, hand_agents[f], "agent {k} is input cell {k}");
    }
}
