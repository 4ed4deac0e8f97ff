//! `ncasense replay RECORDING_DIR`: a recording of `live --record` played back through a live
//! session gives the agents the same frames, so its `--json` lines carry the same means as the
//! live run that recorded it, with the dashboard (`--web`) or without it; `--loop` plays it
//! again as one stream going on; bad recordings and options are refused by name.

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

/// A 120-frame capture of the simulator recorded by `live --json --record`: the recording's
/// folder and the live run's means.
fn recorded(dir: &std::path::Path) -> (std::path::PathBuf, Vec<(u64, [f64; 2])>) {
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
    (record, live)
}

fn assert_same_means(live: &[(u64, [f64; 2])], replayed: &[(u64, [f64; 2])]) {
    assert_eq!(replayed.len(), live.len());
    for ((seq_a, a), (seq_b, b)) in live.iter().zip(replayed) {
        assert_eq!(seq_a, seq_b);
        assert!((a[0] - b[0]).abs() < 1e-4 && (a[1] - b[1]).abs() < 1e-4, "frame {seq_a}: live {a:?}, replay {b:?}");
    }
}

#[test]
fn a_replayed_recording_gives_the_means_of_the_live_run() {
    let dir = temp_dir("replay");
    let (record, live) = recorded(&dir);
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
    assert_same_means(&live, &means(&replayed));

    // Without the dashboard: JSON lines alone, at --rate 20, to the end of the recording.
    let (ok, replayed, err) = ncasense(&["replay", record.to_str().unwrap(), "--rate", "20", "--json"]);
    assert!(ok, "{err}");
    assert!(!err.contains("dashboard"), "{err}");
    assert!(err.contains("120 frames; dropped 0"), "{err}");
    assert_same_means(&live, &means(&replayed));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_looped_replay_goes_on_as_one_stream() {
    let dir = temp_dir("loop");
    let (record, live) = recorded(&dir);
    let (ok, replayed, err) =
        ncasense(&["replay", record.to_str().unwrap(), "--rate", "20", "--loop", "--frames", "300", "--json"]);
    assert!(ok, "{err}");
    assert!(err.contains("300 frames; dropped 0, CRC errors 0, malformed 0, resyncs 0"), "{err}");
    let replayed = means(&replayed);
    assert_eq!(replayed.len(), 300, "two laps and a half");
    // The first lap is the live run; the next laps go on with the sequence numbers.
    assert_same_means(&live, &replayed[..120]);
    for (k, w) in replayed.windows(2).enumerate() {
        assert_eq!(w[1].0, w[0].0 + 1, "line {k}: sequence numbers go on across laps");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn replay_refuses_what_it_cannot_play() {
    let dir = temp_dir("refuse");
    let (ok, _, err) = ncasense(&["replay", dir.to_str().unwrap(), "--web", "127.0.0.1:0"]);
    assert!(!ok);
    assert!(err.contains("recording.json"), "{err}");
    let (ok, _, err) = ncasense(&["replay", dir.to_str().unwrap(), "--json"]);
    assert!(!ok);
    assert!(err.contains("recording.json"), "{err}");
    let (ok, _, err) = ncasense(&["replay", dir.to_str().unwrap(), "--web", "127.0.0.1:0", "--speed", "0"]);
    assert!(!ok);
    assert!(err.contains("--speed 0"), "{err}");
    let (ok, _, err) = ncasense(&["live", "--port", "/nonexistent", "--web", "0.0.0.0:0"]);
    assert!(!ok);
    assert!(err.contains("--web-allow-remote"), "{err}");
}
