//! The live session end to end over in-memory link events.

use std::sync::mpsc;
use std::time::Duration;

use ldc1614::ChannelReading;
use ncasense_model::{NcaConfig, NcaModel};
use rand::SeedableRng;

use super::*;
use crate::protocol::{encode_frame, Frame};

fn untrained() -> NcaModel {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    NcaModel::new(NcaConfig::paper_absolute(), &mut rng)
}

fn config(rows: usize, cols: usize) -> SessionConfig {
    let mut stream = StreamConfig::new("in memory", rows, cols);
    stream.baseline_frames = 1;
    SessionConfig { steps_per_frame: 1, ..SessionConfig::new(stream, untrained()) }
}

/// A frame of `n` channels at the empty-board code, coil `pressed` lowered by `by` codes.
fn frame_bytes(seq: u32, n: usize, pressed: usize, by: u32) -> Vec<u8> {
    let channels = (0..n)
        .map(|k| ChannelReading::from_word(if seq > 0 && k == pressed { 25_000_000 - by } else { 25_000_000 }))
        .collect();
    let mut bytes = Vec::new();
    encode_frame(&Frame { sequence: seq, timestamp_us: seq * 50_000, channels }, &mut bytes).unwrap();
    bytes
}

/// Open a session over `chunks` of bytes (the link then ends).
fn session_over(config: SessionConfig, chunks: Vec<Vec<u8>>) -> LiveSession {
    let (tx, rx) = mpsc::channel();
    for c in chunks {
        tx.send(LinkEvent::Data(c)).unwrap();
    }
    LiveSession::from_events(rx, config).unwrap()
}

/// Every update until the stream ends or fails.
fn drain(session: &mut LiveSession) -> (Vec<FrameUpdate>, Option<SessionError>) {
    let mut frames = Vec::new();
    loop {
        match session.next_update(Duration::from_millis(100)) {
            Ok(Some(Update::Frame(f))) => frames.push(*f),
            Ok(Some(Update::Ended)) => return (frames, None),
            Ok(_) => {}
            Err(e) => return (frames, Some(e)),
        }
    }
}

#[test]
fn frames_become_readings_estimates_and_link_counters() {
    let bytes: Vec<u8> = [0u32, 1, 3].into_iter().flat_map(|seq| frame_bytes(seq, 16, 6, 25_600)).collect();
    let mut session = session_over(config(4, 4), vec![bytes]);
    let (frames, failure) = drain(&mut session);
    assert!(failure.is_none(), "{failure:?}");
    assert_eq!(frames.len(), 3);
    assert_eq!(frames[0].phase, Phase::Baseline);
    assert!(frames[0].readings.is_none());
    assert_eq!(frames[2].readings.as_ref().unwrap()[6], 100.0, "25,600 codes / 256");
    assert_eq!(frames[2].dropped, 1, "one frame missing by sequence");
    assert_eq!(frames[2].estimates.len(), 16);
    let s = session.stats();
    assert_eq!((s.stream.frames, s.stream.baseline_frames, s.stream.reading_frames), (3, 1, 2));
    assert_eq!(s.stream.dropped, 1);
    assert_eq!(s.agent_steps, 2);
    // After the end, nothing more comes.
    assert!(session.next_update(Duration::from_millis(1)).unwrap().is_none());
    // The JSON form keeps the names `ncasense live --json` prints.
    let json = serde_json::to_value(&frames[2]).unwrap();
    assert_eq!(json["phase"], "live");
    assert_eq!(json["stats"]["frames"], 3);
}

#[test]
fn an_8x8_board_is_read_and_other_sizes_are_refused() {
    let chunks = vec![frame_bytes(0, 64, 45, 12_800), frame_bytes(1, 64, 45, 12_800)];
    let mut session = session_over(config(8, 8), chunks);
    assert_eq!(session.board(), (8, 8));
    let (frames, failure) = drain(&mut session);
    assert!(failure.is_none(), "{failure:?}");
    let r = &frames[1];
    assert_eq!(r.readings.as_ref().unwrap().len(), 64);
    assert_eq!(r.readings.as_ref().unwrap()[45], 50.0, "coil (5, 5) of the 8x8 board");
    assert_eq!(r.estimates.len(), 64);
    // The untrained agents start at their cells: the 8x8 board's corners are at +-131.25 mm.
    assert_eq!(frames[0].estimates[0], [-131.25, -131.25]);

    // A 4x4 sender to an 8x8 session: skipped, and after a few frames a clear error, after
    // the good frames before them.
    let mut chunks = vec![frame_bytes(0, 64, 0, 0)];
    chunks.extend((1..1 + WRONG_SIZE_FRAMES as u32).map(|seq| frame_bytes(seq, 16, 0, 0)));
    let mut session = session_over(config(8, 8), vec![chunks.concat()]);
    let (frames, failure) = drain(&mut session);
    assert_eq!(frames.len(), 1);
    let e = failure.expect("a size mismatch").to_string();
    assert!(e.contains("frames of 16 channels") && e.contains("8 x 8 board expects 64"), "{e}");
    assert_eq!(session.stats().stream.wrong_size, WRONG_SIZE_FRAMES);

    // One odd frame between good ones is only counted.
    let mixed = [frame_bytes(0, 64, 0, 0), frame_bytes(1, 16, 0, 0), frame_bytes(2, 64, 0, 0)].concat();
    let mut session = session_over(config(8, 8), vec![mixed]);
    let (frames, failure) = drain(&mut session);
    assert!(failure.is_none(), "{failure:?}");
    assert_eq!(frames.len(), 2);
    let s = session.stats().stream;
    assert_eq!((s.malformed, s.wrong_size), (1, 1));

    for (rows, cols) in [(0, 4), (16, 16)] {
        let (_tx, rx) = mpsc::channel();
        let e = LiveSession::from_events(rx, config(rows, cols)).err().unwrap().to_string();
        assert!(e.contains("rows * cols <= 255"), "{e}");
    }
    let (_tx, rx) = mpsc::channel();
    let e = LiveSession::from_events(rx, SessionConfig { steps_per_frame: 1001, ..config(4, 4) }).err().unwrap();
    assert!(e.to_string().contains("accepted range is 0..=1000"), "{e}");
}

#[test]
fn a_diverging_model_stops_the_session_with_an_error_and_a_restart_recovers() {
    let model = agents::tests::diverging_model();
    let chunks: Vec<Vec<u8>> = (0..60).map(|seq| frame_bytes(seq, 16, 5, 40_000)).collect();
    let mut session = session_over(SessionConfig { steps_per_frame: 2, model, ..config(4, 4) }, chunks);
    let (frames, failure) = drain(&mut session);
    match failure {
        Some(SessionError::Agents(AgentsError::Diverged { steps, .. })) => assert!(steps >= 2),
        other => panic!("expected a divergence after {} frames, got {other:?}", frames.len()),
    }
    session.restart_agents().unwrap();
    assert!(session.agents().state().iter().all(|v| v.is_finite()));
}

#[test]
fn a_recording_holds_every_frame_and_the_baseline() {
    let dir = std::env::temp_dir().join(format!("ncasense-session-rec-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let recording = RecordingConfig {
        dir: dir.clone(),
        source: "in memory".into(),
        reading_scale: "uncalibrated".into(),
        dataset: None,
    };
    let chunks: Vec<Vec<u8>> = (0..5).map(|seq| frame_bytes(seq, 16, 2, 2_560)).collect();
    let mut session = session_over(SessionConfig { recording: Some(recording), ..config(4, 4) }, chunks);
    let (frames, failure) = drain(&mut session);
    assert!(failure.is_none(), "{failure:?}");
    assert_eq!(frames.len(), 5);
    let progress = session.stats().recording.unwrap();
    assert_eq!((progress.frames, progress.dataset_samples), (5, None));
    let csv = std::fs::read_to_string(dir.join(crate::record::FRAMES_FILE)).unwrap();
    assert_eq!(csv.lines().count(), 6, "header and one line per frame");
    let info = std::fs::read_to_string(dir.join(crate::record::INFO_FILE)).unwrap();
    assert!(info.contains("25000000"), "the baseline is written: {info}");
    // A data set needs calibrated readings.
    let dataset = DatasetConfig {
        label: crate::record::PlacementLabel::parse("A@0,0").unwrap(),
        settle_frames: 0,
        note: String::new(),
    };
    let recording = RecordingConfig { dir: dir.join("other"), dataset: Some(dataset), ..session_recording(&dir) };
    let (_tx, rx) = mpsc::channel();
    let e = LiveSession::from_events(rx, SessionConfig { recording: Some(recording), ..config(4, 4) }).err();
    assert!(matches!(e, Some(SessionError::DatasetNeedsCalibration)), "{e:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

fn session_recording(dir: &std::path::Path) -> RecordingConfig {
    RecordingConfig { dir: dir.to_path_buf(), source: String::new(), reading_scale: String::new(), dataset: None }
}

#[test]
fn nonsense_stream_settings_are_refused() {
    type Spoil = fn(&mut StreamConfig);
    let cases: [(Spoil, &str); 5] = [
        (|s| s.baseline_frames = 0, "baseline of 0 frames: accepted range is 1..=72000"),
        (|s| s.baseline_frames = usize::MAX, "accepted range is 1..=72000"),
        (|s| s.threshold = Some(f64::NAN), "threshold NaN: accepted range is a finite number"),
        (|s| s.threshold = Some(f64::NEG_INFINITY), "threshold -inf"),
        (|s| s.baud = 0, "baud rate 0"),
    ];
    for (spoil, why) in cases {
        let mut stream = StreamConfig::new("in memory", 4, 4);
        spoil(&mut stream);
        let e = stream.check().err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains(why), "{why}: {e}");
    }
    assert_eq!(StreamConfig::new("in memory", 4, 4).check(), Ok(()));
}

#[test]
fn a_path_that_is_no_port_fails_the_session_after_its_frames() {
    let (tx, rx) = mpsc::channel();
    tx.send(LinkEvent::Data(frame_bytes(0, 16, 0, 0))).unwrap();
    let failed = crate::link::LinkError::NotAPort { path: "/dev/null".into(), what: "a device that is not a terminal" };
    tx.send(LinkEvent::Failed(failed.clone())).unwrap();
    let mut session = LiveSession::from_events(rx, config(4, 4)).unwrap();
    let (frames, failure) = drain(&mut session);
    assert_eq!(frames.len(), 1);
    assert!(matches!(failure, Some(SessionError::Stream(StreamError::Link(ref e))) if *e == failed), "{failure:?}");
    // It stays failed: the session never pretends the stream merely went quiet.
    assert!(session.next_update(Duration::from_millis(1)).is_err());
}

#[test]
fn a_real_missing_port_is_waited_for_and_dev_null_ends_the_stream() {
    let mut stream = FrameStream::open(StreamConfig::new("/dev/ncasense-session-no-port", 4, 4)).unwrap();
    match stream.next(Duration::from_secs(5)) {
        Ok(Some(StreamEvent::Lost(why))) => assert!(why.contains("waiting for it to appear"), "{why}"),
        other => panic!("{other:?}"),
    }
    let mut stream = FrameStream::open(StreamConfig::new("/dev/null", 4, 4)).unwrap();
    let deadline = std::time::Instant::now() + Duration::from_secs(5);
    loop {
        match stream.next(Duration::from_millis(100)) {
            Err(StreamError::Link(e)) => break assert!(e.to_string().starts_with("/dev/null is a device"), "{e}"),
            Ok(None) if std::time::Instant::now() < deadline => {}
            other => panic!("{other:?}"),
        }
    }
}

/// A sink that keeps each frame's sequence number and the frame count of the counters it was
/// given, failing at `fail_at`.
struct SeqSink {
    seen: std::sync::Arc<std::sync::Mutex<Vec<(u32, u64)>>>,
    fail_at: Option<u32>,
}

impl UpdateSink for SeqSink {
    fn frame(&mut self, update: &FrameUpdate, stream: &StreamStats) -> Result<(), SinkError> {
        if self.fail_at == Some(update.seq) {
            return Err(format!("sink refused frame {}", update.seq).into());
        }
        self.seen.lock().unwrap().push((update.seq, stream.frames));
        Ok(())
    }
}

#[test]
fn sinks_get_every_frame_in_order_and_their_error_stops_the_session() {
    // One link chunk per frame, so the counters a sink is given are those of its own frame.
    let bytes: Vec<Vec<u8>> = [0u32, 1, 2, 3].into_iter().map(|seq| frame_bytes(seq, 16, 6, 25_600)).collect();
    let seen = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
    let mut session = session_over(config(4, 4), bytes.clone());
    session.add_sink(Box::new(SeqSink { seen: seen.clone(), fail_at: None }));
    let (frames, failure) = drain(&mut session);
    assert!(failure.is_none(), "{failure:?}");
    assert_eq!(frames.len(), 4);
    assert_eq!(*seen.lock().unwrap(), vec![(0, 1), (1, 2), (2, 3), (3, 4)]);

    let seen = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
    let mut session = session_over(config(4, 4), bytes);
    session.add_sink(Box::new(SeqSink { seen: seen.clone(), fail_at: Some(2) }));
    let (frames, failure) = drain(&mut session);
    assert_eq!(frames.len(), 2, "the frame the sink refused is not reported");
    assert!(matches!(&failure, Some(SessionError::Sink(e)) if e.to_string() == "sink refused frame 2"), "{failure:?}");
}

/// A stream that ends before any frame's readings reached the agents (no frame at all, or
/// only the baseline's) is an error naming the counts, never a quiet end of an empty board.
#[test]
fn a_stream_that_ends_without_readings_is_an_error() {
    let garbage = vec![0x55u8; 3000];
    let mut session = session_over(config(4, 4), vec![garbage]);
    let (frames, failure) = drain(&mut session);
    assert!(frames.is_empty());
    let e = failure.expect("no frame is an error");
    assert!(
        matches!(e, SessionError::Stream(StreamError::NoReadings { frames: 0, baseline: 1, bytes: 3000, .. })),
        "{e:?}"
    );
    assert!(e.to_string().contains("no frame's readings reached the agents (0 good frames of the 1"), "{e}");
    // Baseline frames only: still nothing estimated.
    let mut baseline_only = config(4, 4);
    baseline_only.stream.baseline_frames = 3;
    let bytes: Vec<u8> = (0..2u32).flat_map(|seq| frame_bytes(seq, 16, 0, 0)).collect();
    let (frames, failure) = drain(&mut session_over(baseline_only, vec![bytes]));
    assert_eq!(frames.len(), 2, "the baseline frames are still reported");
    let e = failure.expect("a baseline alone is an error");
    assert!(e.to_string().contains("(2 good frames of the 3 the baseline needs"), "{e}");
    // One frame past the baseline: the stream ends quietly.
    let bytes: Vec<u8> = (0..2u32).flat_map(|seq| frame_bytes(seq, 16, 0, 0)).collect();
    let (frames, failure) = drain(&mut session_over(config(4, 4), vec![bytes]));
    assert_eq!((frames.len(), failure.map(|e| e.to_string())), (2, None));
}

#[test]
fn json_lines_stop_at_the_frame_limit_the_end_or_the_stop_flag() {
    use super::run::{json_lines, RunEnd, StopFlag};
    let chunks = || (0..6).map(|seq| frame_bytes(seq, 16, 5, 40_000)).collect::<Vec<_>>();
    let seqs = |out: &[u8]| -> Vec<u64> {
        std::str::from_utf8(out)
            .unwrap()
            .lines()
            .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap()["seq"].as_u64().unwrap())
            .collect()
    };
    let (stop, mut out, mut notices) = (StopFlag::manual(), Vec::new(), 0);
    let mut session = session_over(config(4, 4), chunks());
    let (end, _) = json_lines(&mut session, &mut out, Some(3), &stop, &mut |_| notices += 1).unwrap();
    assert_eq!((end, seqs(&out)), (RunEnd::FrameLimit, vec![0, 1, 2]));
    out.clear();
    let mut session = session_over(config(4, 4), chunks());
    let (end, stats) = json_lines(&mut session, &mut out, None, &stop, &mut |_| {}).unwrap();
    assert_eq!((end, seqs(&out), stats.frames), (RunEnd::Ended, vec![0, 1, 2, 3, 4, 5], 6));
    out.clear();
    stop.set();
    let mut session = session_over(config(4, 4), chunks());
    let (end, _) = json_lines(&mut session, &mut out, None, &stop, &mut |_| {}).unwrap();
    assert_eq!((end, out.len()), (RunEnd::Interrupted, 0), "a stop asked for ends the run before the next frame");
}

/// On a board bigger than 4x4 each JSON line names one estimate per contact region (the mean
/// of its agents); the paper's board and the baseline frames have none.
#[test]
fn json_lines_give_one_object_per_contact_region_on_big_boards() {
    use super::run::{json_lines, StopFlag};
    // 6x6: coils 0 and 1 pressed (one region), coil 35 pressed (another).
    let pressed = [0usize, 1, 35];
    let chunks: Vec<Vec<u8>> = (0..4u32)
        .map(|seq| {
            let channels = (0..36)
                .map(|k| {
                    let load = if seq > 0 && pressed.contains(&k) { 25_600 } else { 0 };
                    ChannelReading::from_word(25_000_000 - load)
                })
                .collect();
            let mut bytes = Vec::new();
            encode_frame(&Frame { sequence: seq, timestamp_us: seq * 50_000, channels }, &mut bytes).unwrap();
            bytes
        })
        .collect();
    let (stop, mut out) = (StopFlag::manual(), Vec::new());
    json_lines(&mut session_over(config(6, 6), chunks), &mut out, None, &stop, &mut |_| {}).unwrap();
    let lines: Vec<serde_json::Value> =
        std::str::from_utf8(&out).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(lines.len(), 4);
    assert!(lines[0].get("objects").is_none(), "the baseline frame has no readings: {}", lines[0]);
    for l in &lines[1..] {
        let objects = l["objects"].as_array().expect("objects on a 6x6 board");
        let agent = |k: usize| -> [f64; 2] {
            let e = &l["estimates"][k];
            [e[0].as_f64().unwrap(), e[1].as_f64().unwrap()]
        };
        let (a, b, c) = (agent(0), agent(1), agent(35));
        let expected = [[(a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0], c];
        assert_eq!(objects.len(), 2, "{l}");
        for (o, e) in objects.iter().zip(expected) {
            assert!((o[0].as_f64().unwrap() - e[0]).abs() < 1e-4 && (o[1].as_f64().unwrap() - e[1]).abs() < 1e-4);
        }
    }
    let chunks = (0..3).map(|seq| frame_bytes(seq, 16, 5, 40_000)).collect::<Vec<_>>();
    out.clear();
    json_lines(&mut session_over(config(4, 4), chunks), &mut out, None, &stop, &mut |_| {}).unwrap();
    assert!(!std::str::from_utf8(&out).unwrap().contains("objects"), "none on the paper's board");
}
