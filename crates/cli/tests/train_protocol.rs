//! `ncasense train --protocol`: the improved protocol is the default, `paper` is the paper's,
//! and the model file records which one trained it (with the trainer's settings).

mod common;

use common::{ncasense, temp_dir};

#[test]
fn train_records_its_protocol_and_defaults_to_the_improved_one() {
    let dir = temp_dir("train-protocol");
    let small = ["--builtin", "disc", "--steps", "3", "--pool", "20", "--samples", "20", "--min-steps", "2"];
    let small = [&small[..], &["--max-steps", "4", "--quiet"]].concat();
    let meta = |protocol: Option<&str>| {
        let out = dir.join(format!("{}.safetensors", protocol.unwrap_or("default")));
        let mut args = vec!["train", "--out", out.to_str().unwrap()];
        args.extend(&small);
        if let Some(p) = protocol {
            args.extend(["--protocol", p]);
        }
        let (ok, _, err) = ncasense(&args);
        assert!(ok, "{err}");
        ncasense::model::io::load(&out, &Default::default()).unwrap().info.metadata
    };
    let default = meta(None);
    assert_eq!(default["ncasense_protocol"], "improved");
    assert!(default["ncasense_training"].contains("\"ema_decay\":0.999"), "{default:?}");
    let paper = meta(Some("paper"));
    assert_eq!(paper["ncasense_protocol"], "paper");
    assert!(paper["ncasense_training"].contains("\"ema_decay\":null"), "{paper:?}");
    assert_eq!(paper["ncasense_reading_divisor"], "1");
    let (ok, _, err) = ncasense(&[&["train", "--protocol", "fast"][..], &small].concat());
    assert!(!ok && err.contains("paper") && err.contains("improved"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}
