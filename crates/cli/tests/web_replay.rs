//! `ncasense replay RECORDING_DIR --web`: a recording of `live --record` played back through the
//! dashboard's session gives the agents the same frames, so its `--json` lines carry the same
//! means as the live run that recorded it; bad recordings and options are refused by name.

mod common;

use serde_json::Value;

use common::{ncasense, temp_dir};

fn means(json_lines: &str) -> Vec<(u64, [f64; 2])> {
    json_lines
        .lines()
        .map(|l| serde_json::from_str::<Value>(l).unwrap())
        .map(|v| (v["seq"].as_u64().unwrap(), [v["mean"][0].as_f64().unwrap(), v["mean"][1].as_f64().unwrap()]))
        .collect()
}

#[test]
fn a_replayed_recording_gives_the_means_of_the_live_run() {
    let dir = temp_dir("replay");
    let capture = dir.join("capture.bin");
    let record = dir.join("rec");
    let (ok, _, err) = ncasense(&[
        "device",
        "simulate",
        "--rate",
        "20",
        "--frames",
        "120",
        "--seed",
        "4",
        "--to-file",
        capture.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    let (ok, live, err) =
        ncasense(&["live", "--port", capture.to_str().unwrap(), "--json", "--record", record.to_str().unwrap()]);
    assert!(ok, "{err}");
    let live = means(&live);
    assert_eq!(live.len(), 120);
    let (ok, replayed, err) = ncasense(&[
        "replay",
        record.to_str().unwrap(),
        "--web",
        "127.0.0.1:0",
        "--speed",
        "20",
        "--frames",
        "120",
        "--json",
    ]);
    assert!(ok, "{err}");
    assert!(err.contains("dashboard at http://127.0.0.1:"), "{err}");
    assert!(err.contains("FrameLimit: 120 frames"), "{err}");
    let replayed = means(&replayed);
    assert_eq!(replayed.len(), live.len());
    for ((seq_a, a), (seq_b, b)) in live.iter().zip(&replayed) {
        assert_eq!(seq_a, seq_b);
        assert!((a[0] - b[0]).abs() < 1e-4 && (a[1] - b[1]).abs() < 1e-4, "frame {seq_a}: live {a:?}, replay {b:?}");
    }
}

#[test]
fn replay_refuses_what_it_cannot_play() {
    let dir = temp_dir("refuse");
    let (ok, _, err) = ncasense(&["replay", dir.to_str().unwrap(), "--web", "127.0.0.1:0"]);
    assert!(!ok);
    assert!(err.contains("recording.json"), "{err}");
    let (ok, _, err) = ncasense(&["replay", dir.to_str().unwrap()]);
    assert!(!ok);
    assert!(err.contains("--web"), "{err}");
    let (ok, _, err) = ncasense(&["replay", dir.to_str().unwrap(), "--web", "127.0.0.1:0", "--speed", "0"]);
    assert!(!ok);
    assert!(err.contains("--speed 0"), "{err}");
    let (ok, _, err) = ncasense(&["live", "--port", "/nonexistent", "--web", "0.0.0.0:0"]);
    assert!(!ok);
    assert!(err.contains("--web-allow-remote"), "{err}");
}
