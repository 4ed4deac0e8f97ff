//! Helpers shared by the end-to-end tests: the binary, temporary folders and the reference
//! kit's fixtures. Each test file includes it with `mod common;` and uses what it needs.
#![allow(dead_code)] // every test binary uses a different subset

use std::path::{Path, PathBuf};
use std::process::Command;

/// The `ncasense` binary Cargo built for these tests.
pub const BIN: &str = env!("CARGO_BIN_EXE_ncasense");

/// A command running the binary, with backtraces off so that a refusal prints only its message.
pub fn command() -> Command {
    let mut c = Command::new(BIN);
    c.env_remove("RUST_BACKTRACE").env_remove("RUST_LIB_BACKTRACE");
    c
}

/// Run the binary with `args`: (succeeded, stdout, stderr).
pub fn ncasense(args: &[&str]) -> (bool, String, String) {
    let out = command().args(args).output().expect("run ncasense");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// A fresh, empty folder for one test: `ncasense-<test file>-<tag>-<pid>` in the system's
/// temporary folder (removed first if an earlier run left it). `tag` must be unique within the
/// test file, as the tests of one file run in parallel.
pub fn temp_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ncasense-{}-{tag}-{}", env!("CARGO_CRATE_NAME"), std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("create the test's temporary folder");
    d
}

/// A path `name` in this test file's folder under Cargo's target temporary folder
/// (`<test file>-tests`, created, shared by the file's tests and kept between runs).
pub fn scratch(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("{}-tests", env!("CARGO_CRATE_NAME")));
    std::fs::create_dir_all(&dir).expect("create the tests' scratch folder");
    dir.join(name)
}

/// [`scratch`] with `text` written to it.
pub fn scratch_with(name: &str, text: &str) -> PathBuf {
    let p = scratch(name);
    std::fs::write(&p, text).expect("write a scratch file");
    p
}

/// A file of the reference kit's fixtures (`crates/ncasense/tests/fixtures/kit`).
pub fn kit(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../ncasense/tests/fixtures/kit").join(name)
}

/// [`kit`] as a command-line argument.
pub fn kit_arg(name: &str) -> String {
    kit(name).display().to_string()
}

/// `p` as a command-line argument (test paths are UTF-8).
pub fn path(p: &Path) -> String {
    p.to_str().expect("test paths are UTF-8").to_string()
}

/// The board twin's quick data set (seed 0) written into `dir` and split by placement with
/// `data split`: `(all, train, test)` folders.
pub fn quick_twin_split(dir: &Path) -> (PathBuf, PathBuf, PathBuf) {
    let (all, train, test) = (dir.join("all"), dir.join("train"), dir.join("test"));
    let (ok, _, err) = ncasense(&["data", "generate", "--quick", "--seed", "0", "--out", &path(&all)]);
    assert!(ok, "{err}");
    let (ok, _, err) =
        ncasense(&["data", "split", "--data", &path(&all), "--train-out", &path(&train), "--test-out", &path(&test)]);
    assert!(ok, "{err}");
    (all, train, test)
}

/// A model trained briefly (500 steps, pool 200) on the board twin's quick data set (seed 0),
/// and that twin's calibration, written into `dir`: `(model.safetensors, calibration.json)`.
/// `device simulate --twin-seed 0` then streams the board the model and the calibration fit.
pub fn twin_model_and_calibration(dir: &Path) -> (PathBuf, PathBuf) {
    use ncasense::dataset::{Dataset, ReadingKind};
    use ncasense::model::NcaConfig;
    use ncasense::train::{PoolTrainer, TrainConfig, TrainingData};

    let (data_dir, cal) = (dir.join("data"), dir.join("calibration.json"));
    let out = command()
        .args(["data", "generate", "--quick", "--seed", "0", "--out"])
        .arg(&data_dir)
        .arg("--calibration-out")
        .arg(&cal)
        .output()
        .expect("run ncasense data generate");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let set = Dataset::load(&data_dir).expect("the generated data set loads");
    let data = TrainingData::from(set.training_arrays(ReadingKind::Calibrated, None));
    let train = TrainConfig { steps: 500, pool_size: 200, seed: 1, ..TrainConfig::default() };
    let mut trainer = PoolTrainer::new(NcaConfig::paper_absolute(), train, &data).expect("the trainer starts");
    trainer.run(|_| {}).expect("training runs");
    let model = dir.join("model.safetensors");
    ncasense::model::io::save(&trainer.into_model(), &model).expect("the model saves");
    (model, cal)
}

/// Run `ncasense device simulate ARGS --to-file CAPTURE [--script SCRIPT]` and check it
/// succeeded: a captured stream of the simulated board, for `live` or `swarm --sensor port`.
pub fn simulate_to_file(capture: &Path, script: Option<&Path>, args: &[&str]) {
    let mut c = command();
    c.args(["device", "simulate"]).args(args).arg("--to-file").arg(capture);
    if let Some(s) = script {
        c.arg("--script").arg(s);
    }
    let out = c.output().expect("run ncasense device simulate");
    assert!(out.status.success(), "device simulate {args:?}: {}", String::from_utf8_lossy(&out.stderr));
}

/// The JSON lines a command printed on standard output.
pub fn json_lines(stdout: &[u8]) -> Vec<serde_json::Value> {
    String::from_utf8_lossy(stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("not a JSON line ({e}): {l}")))
        .collect()
}

/// `ncasense live --json ARGS...`, which must succeed: the JSON lines it printed.
pub fn live_json(args: &[&dyn AsRef<std::ffi::OsStr>]) -> Vec<serde_json::Value> {
    let out =
        command().args(["live", "--json"]).args(args.iter().map(|a| a.as_ref())).output().expect("run ncasense live");
    assert!(out.status.success(), "live --json: {}", String::from_utf8_lossy(&out.stderr));
    json_lines(&out.stdout)
}
