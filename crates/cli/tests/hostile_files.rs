//! Hostile input files end to end: `/dev/zero` given as each kind of input file ends quickly
//! in an error that names the file and its limit, inside a bounded address space; outputs are
//! never written onto an input; an existing data set is replaced only with `--force`; a kit
//! value that a data set cannot store is refused at import with its file and line.

mod common;

use common::{kit_arg, temp_dir, BIN};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Address space the child may use, KiB: far above what a bounded read needs (the largest
/// limit tested is 256 MiB), far below what an unbounded read of `/dev/zero` reaches.
const ADDRESS_SPACE_KIB: u64 = 3 << 20;
/// How long a refusal may take.
const DEADLINE: Duration = Duration::from_secs(30);

/// Run the binary with `args` under `ulimit -v`, killed past [`DEADLINE`]: (succeeded,
/// stdout, stderr). Panics when it runs past the deadline or dies of a signal (an
/// allocation failure under the limit aborts).
fn bounded(args: &[&str]) -> (bool, String, String) {
    let script = format!("ulimit -v {ADDRESS_SPACE_KIB} && exec \"$0\" \"$@\"");
    let mut child = Command::new("sh")
        .arg("-c")
        .arg(script)
        .arg(BIN)
        .args(args)
        .env_remove("RUST_BACKTRACE")
        .env_remove("RUST_LIB_BACKTRACE")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("run ncasense");
    let t0 = Instant::now();
    loop {
        if child.try_wait().expect("wait for ncasense").is_some() {
            break;
        }
        if t0.elapsed() > DEADLINE {
            let _ = child.kill();
            panic!("ncasense {args:?} still running after {DEADLINE:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let out = child.wait_with_output().expect("collect ncasense's output");
    assert!(out.status.code().is_some(), "ncasense {args:?} died of a signal: {:?}", out.status);
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// The command is refused naming `/dev/zero` (or `file`) and `limit`.
fn refused_with_limit(args: &[&str], file: &str, limit: &str) {
    let (ok, _, err) = bounded(args);
    assert!(!ok, "{args:?} succeeded");
    assert!(err.contains(file) && err.contains(limit) && err.contains("limit"), "{args:?}: {err}");
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn dev_zero_as_a_model_or_readings() {
    let d = temp_dir("model");
    let readings = d.join("r.txt");
    std::fs::write(&readings, format!("{}\n", vec!["0"; 16].join(" "))).unwrap();
    refused_with_limit(&["infer", "--model", "/dev/zero", "--readings", s(&readings)], "/dev/zero", "256 MiB");
    let model = kit_arg("Calibrated.safetensors");
    refused_with_limit(&["infer", "--model", &model, "--readings", "/dev/zero"], "/dev/zero", "256 MiB");
}

#[test]
fn dev_zero_as_parameters_or_calibration() {
    let d = temp_dir("params");
    let out = d.join("set");
    refused_with_limit(
        &["data", "generate", "--quick", "--params", "/dev/zero", "--out", s(&out)],
        "/dev/zero",
        "16 MiB",
    );
    assert!(!out.exists(), "nothing is written when the parameters are refused");
    let args = ["board", "simulate", "--object", "T", "--samples", "2", "--calibration", "/dev/zero"];
    refused_with_limit(&args, "/dev/zero", "16 MiB");
}

#[test]
fn dev_zero_as_a_data_set_side_car() {
    let d = temp_dir("data");
    let set = d.join("set");
    let (ok, _, err) = bounded(&["data", "generate", "--quick", "--samples", "2", "--out", s(&set)]);
    assert!(ok, "{err}");
    std::fs::remove_file(set.join("dataset.json")).unwrap();
    std::os::unix::fs::symlink("/dev/zero", set.join("dataset.json")).unwrap();
    refused_with_limit(&["data", "stats", "--data", s(&set)], "dataset.json", "64 MiB");
}

#[test]
fn unknown_parameter_keys_are_refused_by_name() {
    let d = temp_dir("keys");
    let params = d.join("p.json");
    std::fs::write(&params, r#"{"gravity": 9.8, "sensitivty": 2}"#).unwrap();
    let (ok, _, err) = bounded(&["data", "generate", "--quick", "--params", s(&params), "--out", s(&d.join("o"))]);
    assert!(!ok && err.contains("p.json") && err.contains("unknown field `sensitivty`"), "{err}");
}

/// A folder's files and their contents, sorted.
fn snapshot(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut v: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| {
            let p = e.unwrap().path();
            (p.file_name().unwrap().to_string_lossy().into_owned(), std::fs::read(&p).unwrap())
        })
        .collect();
    v.sort();
    v
}

#[test]
fn outputs_onto_inputs_are_refused_and_existing_sets_need_force() {
    let d = temp_dir("overwrite");
    let set = d.join("set");
    let gen = |out: &Path, extra: &[&str]| {
        let mut args = vec!["data", "generate", "--quick", "--samples", "2", "--out", s(out)];
        args.extend_from_slice(extra);
        bounded(&args)
    };
    let (ok, _, err) = gen(&set, &[]);
    assert!(ok, "{err}");
    let before = snapshot(&set);

    // data split --data X --train-out X
    let (ok, _, err) =
        bounded(&["data", "split", "--data", s(&set), "--train-out", s(&set), "--test-out", s(&d.join("test"))]);
    assert!(!ok && err.contains("onto the input"), "{err}");
    let (ok, _, err) = bounded(&[
        "data",
        "split",
        "--data",
        s(&set),
        "--train-out",
        &format!("{}/./", s(&set)),
        "--test-out",
        s(&d.join("test")),
        "--force",
    ]);
    assert!(!ok && err.contains("onto the input"), "the same folder spelt differently, with --force: {err}");
    assert!(!d.join("test").exists(), "refused before any work");
    // data threshold --out equal to --data
    let (ok, _, err) = bounded(&["data", "threshold", "--data", s(&set), "--out", s(&set), "--value", "5", "--force"]);
    assert!(!ok && err.contains("onto the input"), "{err}");
    // data generate --out EXISTING
    let (ok, _, err) = gen(&set, &["--seed", "9"]);
    assert!(!ok && err.contains("already exists") && err.contains("--force"), "{err}");
    assert_eq!(snapshot(&set), before, "the input is unchanged");

    // --force replaces an existing data set, and only a data set.
    let (ok, _, err) = gen(&set, &["--seed", "9", "--force"]);
    assert!(ok, "{err}");
    assert_ne!(snapshot(&set), before);
    let (ok, _, err) = bounded(&["data", "stats", "--data", s(&set)]);
    assert!(ok, "{err}");
    let mine = d.join("mine");
    std::fs::create_dir(&mine).unwrap();
    std::fs::write(mine.join("notes.txt"), "keep").unwrap();
    let (ok, _, err) = gen(&mine, &["--force"]);
    assert!(!ok && err.contains("not a data set folder"), "{err}");
    assert_eq!(std::fs::read_to_string(mine.join("notes.txt")).unwrap(), "keep");
    let left: Vec<_> = std::fs::read_dir(&d).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert!(left.iter().all(|n| !n.to_string_lossy().contains(".tmp-")), "temporary folders left: {left:?}");
}

#[test]
fn a_value_past_f32_is_refused_at_import_with_file_and_line() {
    let d = temp_dir("kit-f32");
    let place = d.join("kit/T/T_01");
    std::fs::create_dir_all(&place).unwrap();
    std::fs::write(place.join("center_of_mass_estimate.csv"), ",CAMERA\n0,3.5\n1,-7\n").unwrap();
    let header = format!(",{}\n", (0..16).map(|k| k.to_string()).collect::<Vec<_>>().join(","));
    let good = format!("{header}0,{}\n1,{}\n", vec!["1.5"; 16].join(","), vec!["2.5"; 16].join(","));
    std::fs::write(place.join("uncalibrated_sensor_data.csv"), &good).unwrap();
    let bad = good.replacen("1,2.5", "1,1e39", 1);
    std::fs::write(place.join("calibrated_sensor_data_all_recordings.csv"), bad).unwrap();
    let out = d.join("out");
    let (ok, _, err) = bounded(&["data", "import", "--kit", s(&d.join("kit")), "--out", s(&out)]);
    assert!(!ok, "imported a value a data set cannot store");
    assert!(err.contains("calibrated_sensor_data_all_recordings.csv:3") && err.contains("f32"), "{err}");
    assert!(!out.exists());
}
