//! The size-independent centralized baseline (FCN, a departure from the paper) from the
//! command line: `train --model fcn` on a data-set folder and on the built-in tetrominoes
//! (relative variant: a pitch of one tile), the file telling itself apart from the NCA's and
//! the CNN's, and `eval` scoring it with the figures `train` printed.

mod common;

use common::{ncasense, path, quick_twin_split, temp_dir};

#[test]
fn train_fcn_saves_its_kind_and_settings_and_scores_as_eval_does() {
    let dir = temp_dir("fcn");
    let (_, train, test) = quick_twin_split(&dir);
    let model = dir.join("fcn.safetensors");
    let args = ["--steps", "60", "--seed", "3", "--quiet", "--out", &path(&model)];
    let (ok, _, err) =
        ncasense(&[&["train", "--model", "fcn", "--data", &path(&train), "--test", &path(&test)][..], &args].concat());
    assert!(ok, "{err}");
    assert!(err.contains("FCN model") && err.contains("trained the FCN 60 steps"), "{err}");
    let bytes = std::fs::read(&model).unwrap();
    assert!(ncasense::baseline::fcn::io::is_fcn_file(&bytes));
    let m = ncasense::baseline::fcn::io::fcn_from_bytes(&bytes, "fcn").unwrap();
    assert_eq!(m.config.pitch, 37.5, "the twin board's pitch, mm");
    let s = ncasense::baseline::fcn::io::fcn_training_settings(&bytes, "fcn").unwrap().expect("settings");
    assert_eq!((s.steps, s.batch, s.seed), (60, 10, 3));

    // eval tells the kind from the file and prints the figures train printed.
    let (ok, out, e) = ncasense(&["eval", "--model", &path(&model), "--data", &path(&test), "--seed", "3"]);
    assert!(ok, "{e}");
    let mean_line = |text: &str| text.lines().find(|l| l.contains("mean ") && l.contains(" mm")).map(str::to_string);
    assert!(out.contains("FCN model") && mean_line(&out).is_some(), "{out}");
    assert_eq!(mean_line(&out), mean_line(&err), "eval: {out}\ntrain: {err}");

    // On the built-in tetrominoes (relative variant) the estimates are in tiles.
    let tiles = dir.join("tiles.safetensors");
    let (ok, _, err) = ncasense(&[
        "train",
        "--model",
        "fcn",
        "--variant",
        "relative",
        "--samples",
        "100",
        "--steps",
        "20",
        "--quiet",
        "--out",
        &path(&tiles),
    ]);
    assert!(ok, "{err}");
    let m = ncasense::baseline::fcn::io::load_fcn(&tiles).unwrap();
    assert_eq!((m.config.pitch, m.config.input_scale), (1.0, 1.0), "tiles, 0/1 contact masks");
    std::fs::remove_dir_all(&dir).ok();
}
