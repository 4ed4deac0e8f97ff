//! What every fuzz target checks, shared by the cargo-fuzz targets (`fuzz_targets/*.rs`, each
//! `#[path = "../checks.rs"] mod checks;`) and by the stable-Rust replay of the committed corpus
//! (`crates/ncasense/tests/fuzz_corpus.rs`).
//!
//! One `check_<target>(data)` per target, named as the target and its corpus folder. Each feeds
//! the bytes to one loader of untrusted input; a refusal (an `Err`) is fine, a panic is a bug.
//! When the loader accepts the input, the check re-validates the result: every number finite,
//! sizes consistent with each other, and the result written out again loads back equal. Any
//! violated property panics with a message naming the field.
//!
//! Loaders that only take a path get the bytes written to a fresh scratch folder first
//! ([`Scratch`], removed again when the check returns). Targets that need several files split
//! the input at NUL bytes ([`split_nul`]), so corpus files stay readable text.
#![allow(dead_code)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use ncasense::board::calibration::Calibration;
use ncasense::board::{BoardGeometry, BoardTwin, TwinParameters};
use ncasense::dataset::kit_import::{
    import_kit, ImportPolicy, KitImportOptions, CALIBRATED_FILE, CENTRE_FILE, UNCALIBRATED_FILE,
};
use ncasense::dataset::{Dataset, DatasetInfo};
use ncasense::device::{FrameDecoder, WireMode};
use ncasense::model::io::{from_bytes, to_bytes, LoadOptions};
use ncasense::model::readings::parse_readings;
use ncasense_swarm::message::{StateMessage, MAX_FRAME_BYTES, WIRE_VERSION};

/// One check: the bytes of a fuzz input in, whether the loader accepted them out.
pub type Check = fn(&[u8]) -> Verdict;

/// Every target: its name (also the corpus folder's) and its check.
pub const TARGETS: &[(&str, Check)] = &[
    ("frame_decoder", check_frame_decoder),
    ("model_file", check_model_file),
    ("readings", check_readings),
    ("dataset_folder", check_dataset_folder),
    ("kit_csv", check_kit_csv),
    ("calibration_json", check_calibration_json),
    ("twin_params_json", check_twin_params_json),
    ("objects_json", check_objects_json),
    ("swarm_message", check_swarm_message),
    ("vision_image", check_vision_image),
    ("motion_script", check_motion_script),
    ("cnn_file", check_cnn_file),
    ("calibration_records", check_calibration_records),
    ("training_arrays", check_training_arrays),
];

/// What a loader made of an input that did not crash it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Verdict {
    /// Loaded, and the result passed every re-validation.
    Accepted,
    /// Refused with an error (or not even text where text is needed).
    Refused,
}

/// A folder of its own under the system's temporary folder, removed on drop.
pub struct Scratch {
    path: PathBuf,
}

impl Scratch {
    /// A fresh, empty folder whose name holds `tag`, the process id and a counter.
    pub fn new(tag: &str) -> Scratch {
        static NEXT: AtomicU64 = AtomicU64::new(0);
        let n = NEXT.fetch_add(1, Ordering::Relaxed);
        let path = std::env::temp_dir().join(format!("ncasense-fuzz-{tag}-{}-{n}", std::process::id()));
        let _ = std::fs::remove_dir_all(&path);
        std::fs::create_dir_all(&path).expect("scratch folder");
        Scratch { path }
    }

    /// The folder.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.path);
    }
}

/// The input cut at NUL bytes into exactly `n` parts (the last part takes the rest, NULs
/// included; missing parts are empty).
pub fn split_nul(data: &[u8], n: usize) -> Vec<&[u8]> {
    let mut parts = Vec::with_capacity(n);
    let mut rest = data;
    while parts.len() + 1 < n {
        match rest.iter().position(|&b| b == 0) {
            Some(at) => {
                parts.push(&rest[..at]);
                rest = &rest[at + 1..];
            }
            None => {
                parts.push(rest);
                rest = &[];
            }
        }
    }
    parts.push(rest);
    parts
}

fn assert_finite(what: &str, values: impl IntoIterator<Item = f64>) {
    for (i, v) in values.into_iter().enumerate() {
        assert!(v.is_finite(), "{what}[{i}] = {v} is not finite");
    }
}

/// The streaming frame decoder: any bytes, fed in chunks whose size the first byte picks, in
/// every wire mode, never panic, and the counters agree with what came out (accepted: at least
/// one frame decoded).
pub fn check_frame_decoder(data: &[u8]) -> Verdict {
    let Some((&selector, bytes)) = data.split_first() else { return Verdict::Refused };
    let mode = [WireMode::Auto, WireMode::Binary, WireMode::Csv][selector as usize % 3];
    let chunk = 1 + (selector as usize >> 2);
    let mut decoder = FrameDecoder::new(mode);
    if selector & 0x80 != 0 {
        decoder = decoder.expect_channels(16);
    }
    let mut frames = 0u64;
    for piece in bytes.chunks(chunk) {
        frames += decoder.decode(piece).len() as u64;
    }
    let stats = decoder.stats();
    assert_eq!(stats.frames, frames);
    assert_eq!(stats.bytes, bytes.len() as u64);
    for frame in decoder.decode(&[0, b'\n']) {
        assert!(!frame.channels.is_empty());
    }
    if frames > 0 {
        Verdict::Accepted
    } else {
        Verdict::Refused
    }
}

/// A safetensors weight file: a loaded model has finite weights of the sizes its layout
/// implies, a rule that runs, and written out again it loads back equal.
pub fn check_model_file(data: &[u8]) -> Verdict {
    let origin = Path::new("<fuzz>");
    let Ok(loaded) = from_bytes(data, origin, &LoadOptions::default()) else { return Verdict::Refused };
    let m = &loaded.model;
    let c = &m.config;
    let (pw, uw, hu) = (c.layout.perception_width(), c.layout.update_width(), c.hidden_units);
    assert_eq!(m.w1.len(), hu * pw, "w1 is not hidden_units x perception_width");
    assert_eq!(m.b1.len(), hu, "b1 is not hidden_units long");
    assert_eq!(m.w2.len(), uw * hu, "w2 is not update_width x hidden_units");
    assert_eq!(m.b2.len(), uw, "b2 is not update_width long");
    for (name, w) in [("w1", &m.w1), ("b1", &m.b1), ("w2", &m.w2), ("b2", &m.b2)] {
        assert_finite(name, w.iter().map(|&v| v as f64));
    }
    assert!(c.fire_rate > 0.0 && c.fire_rate <= 1.0, "fire rate {} not in (0, 1]", c.fire_rate);
    assert!(c.pitch.is_finite() && c.pitch > 0.0, "pitch {} not positive", c.pitch);
    assert!(c.steps.min <= c.steps.max, "steps {}..{}", c.steps.min, c.steps.max);
    assert!(m.rule().is_ok(), "a loaded model's rule is refused: {:?}", m.rule().err());
    let bytes = to_bytes(m, &BTreeMap::new()).expect("a loaded model writes");
    let again = from_bytes(&bytes, origin, &LoadOptions::default()).expect("a written model loads");
    assert_eq!(&again.model, m, "the model written out loads back different");
    Verdict::Accepted
}

/// A readings text for a board of `1 + data[0] % 16` cells: every accepted line holds one
/// finite value per cell, and the values written as `a,b,...` lines parse back equal.
pub fn check_readings(data: &[u8]) -> Verdict {
    let Some((&selector, bytes)) = data.split_first() else { return Verdict::Refused };
    let cells = 1 + selector as usize % 16;
    let Ok(text) = std::str::from_utf8(bytes) else { return Verdict::Refused };
    let Ok(lines) = parse_readings(text, cells) else { return Verdict::Refused };
    assert!(!lines.is_empty(), "accepted readings hold no line");
    let mut previous = 0;
    for l in &lines {
        assert_eq!(l.values.len(), cells, "line {} has {} values", l.line, l.values.len());
        assert_finite(&format!("line {}", l.line), l.values.iter().map(|&v| v as f64));
        assert!(l.line > previous, "line numbers do not grow: {} after {previous}", l.line);
        previous = l.line;
    }
    let written: String =
        lines.iter().map(|l| l.values.iter().map(|v| v.to_string()).collect::<Vec<_>>().join(",") + "\n").collect();
    let again = parse_readings(&written, cells).expect("written readings parse");
    let values =
        |ls: &[ncasense::model::readings::ReadingLine]| ls.iter().map(|l| l.values.clone()).collect::<Vec<_>>();
    assert_eq!(values(&again), values(&lines), "readings written out parse back different");
    Verdict::Accepted
}

/// Every number of a data set is finite, it is consistent with itself, and saved and loaded
/// again it is equal.
fn revalidate_dataset(d: &Dataset, scratch: &Scratch) {
    d.validate().expect("a loaded data set validates");
    assert_dataset_finite(&d.info, d);
    let out = scratch.path().join("saved");
    d.save(&out).expect("a loaded data set saves");
    let again = Dataset::load(&out).expect("a saved data set loads");
    assert_eq!(&again, d, "the data set saved and loaded again differs");
}

fn assert_dataset_finite(info: &DatasetInfo, d: &Dataset) {
    assert_finite("geometry", [info.geometry.coil_size, info.geometry.pitch]);
    for o in &info.objects {
        assert_finite(&format!("object {:?} mass_g", o.name), o.mass_g);
        if let Some(face) = &o.face {
            let points = face.outer.iter().chain(face.holes.iter().flatten());
            assert_finite(&format!("object {:?} face", o.name), points.flat_map(|p| [p[0], p[1]]));
        }
    }
    for p in &info.placements {
        let values = [p.x_mm, p.y_mm].into_iter().chain(p.rotation_deg).map(|v| v as f64);
        assert_finite(&format!("placement {} x_mm/y_mm/rotation_deg", p.id), values);
    }
    if let Some(t) = &info.threshold {
        assert_finite("threshold", [t.value as f64]);
    }
    for (i, s) in d.samples.iter().enumerate() {
        assert_finite(&format!("sample {i} centre"), s.centre.iter().map(|&v| v as f64));
        assert_finite(&format!("sample {i} uncalibrated"), s.uncalibrated.iter().map(|&v| v as f64));
        assert_finite(&format!("sample {i} calibrated"), s.calibrated.iter().map(|&v| v as f64));
    }
}

/// A data-set folder: `dataset.json`, a NUL byte, then `samples.csv`.
pub fn check_dataset_folder(data: &[u8]) -> Verdict {
    let parts = split_nul(data, 2);
    let scratch = Scratch::new("dataset");
    let dir = scratch.path().join("input");
    std::fs::create_dir_all(&dir).expect("input folder");
    std::fs::write(dir.join("dataset.json"), parts[0]).expect("write dataset.json");
    std::fs::write(dir.join("samples.csv"), parts[1]).expect("write samples.csv");
    let Ok(d) = Dataset::load(&dir) else { return Verdict::Refused };
    revalidate_dataset(&d, &scratch);
    Verdict::Accepted
}

/// One kit placement folder: the first byte picks the board (`rows = 1 + b % 4`,
/// `cols = 1 + (b / 4) % 4`) and whether rows are flipped (`b & 16`); then the centre CSV, the
/// calibrated and the uncalibrated readings CSVs, separated by NUL bytes.
pub fn check_kit_csv(data: &[u8]) -> Verdict {
    let Some((&selector, bytes)) = data.split_first() else { return Verdict::Refused };
    let geometry = BoardGeometry {
        rows: 1 + selector as usize % 4,
        cols: 1 + (selector as usize / 4) % 4,
        ..BoardGeometry::PAPER
    };
    let options = KitImportOptions { policy: ImportPolicy::Refuse, flip_rows: selector & 16 != 0 };
    let parts = split_nul(bytes, 3);
    let scratch = Scratch::new("kit");
    let root = scratch.path().join("kit");
    let folder = root.join("A001");
    std::fs::create_dir_all(&folder).expect("kit folder");
    for (name, part) in [CENTRE_FILE, CALIBRATED_FILE, UNCALIBRATED_FILE].iter().zip(&parts) {
        std::fs::write(folder.join(name), part).expect("write kit file");
    }
    let Ok((d, report)) = import_kit(&root, geometry, options) else { return Verdict::Refused };
    assert_eq!(d.info.geometry, geometry, "the import changed the geometry");
    assert_eq!(report.placements, 1, "one folder, {} placements", report.placements);
    assert_eq!(d.info.placements.len(), 1, "one folder, {} placements", d.info.placements.len());
    assert_eq!(report.samples, d.samples.len(), "the report's sample count differs from the data set's");
    assert!(report.skipped.is_empty(), "refuse policy but skipped {:?}", report.skipped);
    revalidate_dataset(&d, &scratch);
    Verdict::Accepted
}

/// A calibration JSON: one curve per coil, finite numbers, a degree its curves have, and saved
/// and loaded again it is equal.
pub fn check_calibration_json(data: &[u8]) -> Verdict {
    let scratch = Scratch::new("calibration");
    let path = scratch.path().join("calibration.json");
    std::fs::write(&path, data).expect("write calibration.json");
    let Ok(c) = Calibration::load(&path) else { return Verdict::Refused };
    assert_eq!(Some(c.coils.len()), c.rows.checked_mul(c.cols), "curves for a {} x {} board", c.rows, c.cols);
    for (k, coil) in c.coils.iter().enumerate() {
        let p = &coil.polynomial;
        assert_finite(&format!("coil {k} coefficients"), p.coeffs.iter().copied());
        assert_finite(&format!("coil {k} x_scale/rmse_g"), [p.x_scale, coil.rmse_g]);
        assert!(p.x_scale != 0.0, "coil {k}: x_scale 0 divides by zero");
        assert_eq!(p.coeffs.len(), c.degree + 1, "coil {k}: {} coefficients for degree {}", p.coeffs.len(), c.degree);
    }
    let again_path = scratch.path().join("again.json");
    c.save(&again_path).expect("a loaded calibration saves");
    let again = Calibration::load(&again_path).expect("a saved calibration loads");
    assert_eq!(again, c, "the calibration saved and loaded again differs");
    Verdict::Accepted
}

/// Twin parameters JSON (`TwinParameters::from_json_file`, what `--params` reads): parameters
/// that validate build a twin whose idle codes are finite, and written out again they parse
/// back equal.
pub fn check_twin_params_json(data: &[u8]) -> Verdict {
    let scratch = Scratch::new("params");
    let path = scratch.path().join("params.json");
    std::fs::write(&path, data).expect("write params.json");
    let Ok(p) = TwinParameters::from_json_file(&path) else { return Verdict::Refused };
    let text = serde_json::to_string(&p).expect("parameters serialise");
    let again: TwinParameters = serde_json::from_str(&text).expect("written parameters parse");
    assert_eq!(again, p, "parameters written out parse back different");
    if p.validate().is_err() {
        return Verdict::Accepted;
    }
    let twin = BoardTwin::new(BoardGeometry::PAPER, p, 0).expect("validated parameters build a twin");
    assert_finite("idle codes", twin.idle_codes());
    Verdict::Accepted
}

/// A user objects JSON (`--objects`): every accepted object has a finite, positive mass and a
/// finite face of positive area.
pub fn check_objects_json(data: &[u8]) -> Verdict {
    let Ok(text) = std::str::from_utf8(data) else { return Verdict::Refused };
    let Ok(objects) = ncasense::board::ObjectShape::from_json_str(text) else { return Verdict::Refused };
    for o in &objects {
        assert!(o.mass_g.is_finite() && o.mass_g > 0.0, "object {:?}: mass {} g", o.name, o.mass_g);
        let points = o.face.outer.iter().chain(o.face.holes.iter().flatten());
        assert_finite(&format!("object {:?} face", o.name), points.flat_map(|p| [p[0], p[1]]));
        let area = o.area();
        assert!(area.is_finite() && area > 0.0, "object {:?}: face area {area}", o.name);
    }
    Verdict::Accepted
}

/// The swarm's state message: a decoded frame has 1 to 32 finite channels and encodes back to
/// the very same bytes.
pub fn check_swarm_message(data: &[u8]) -> Verdict {
    let Ok(m) = StateMessage::decode(data) else { return Verdict::Refused };
    assert_eq!(data[0], WIRE_VERSION);
    assert!(!m.state().is_empty() && data.len() <= MAX_FRAME_BYTES, "{} channels", m.state().len());
    assert_finite("state", m.state().iter().map(|&v| v as f64));
    assert_eq!(m.encoded_len(), data.len(), "encoded length differs from the frame's");
    assert_eq!(m.encode(), data, "the decoded message encodes to other bytes");
    Verdict::Accepted
}

/// A photo (PNG or JPEG) as the labeller reads it: a decoded image has `3 * width * height`
/// bytes, and marker detection on it (small images only, to keep the target fast) finds
/// markers with finite centres inside their boxes inside the image.
pub fn check_vision_image(data: &[u8]) -> Verdict {
    let scratch = Scratch::new("vision");
    let path = scratch.path().join("photo");
    std::fs::write(&path, data).expect("write photo");
    let Ok(img) = ncasense::vision::label::load_image(&path) else { return Verdict::Refused };
    let (w, h) = (img.width() as usize, img.height() as usize);
    assert_eq!(img.as_raw().len(), 3 * w * h, "a {w} x {h} RGB image of {} bytes", img.as_raw().len());
    if w * h > 128 * 128 {
        return Verdict::Accepted;
    }
    for m in ncasense::vision::marker_candidates(&img, &ncasense::vision::MarkerOptions::default()) {
        assert_finite("marker centre", m.centre_px);
        let [x0, y0, x1, y1] = m.bbox;
        assert!(x0 <= x1 && y0 <= y1 && (x1 as usize) < w && (y1 as usize) < h, "marker box {:?} in {w} x {h}", m.bbox);
        let [cx, cy] = m.centre_px;
        let inside = cx >= x0 as f64 - 0.5 && cx <= x1 as f64 + 0.5 && cy >= y0 as f64 - 0.5 && cy <= y1 as f64 + 0.5;
        assert!(inside, "marker centre {:?} outside its box {:?}", m.centre_px, m.bbox);
        assert!(m.hole_area_px <= m.area_px, "hole {} px larger than marker {} px", m.hole_area_px, m.area_px);
    }
    Verdict::Accepted
}

/// A motion script (`device simulate --script`), its objects named `A`, `T` or `X`: every
/// accepted entry has finite numbers, times in order, a known object, and the entries written
/// out again load back equal.
pub fn check_motion_script(data: &[u8]) -> Verdict {
    use ncasense::device::motion::MotionScript;
    let Ok(text) = std::str::from_utf8(data) else { return Verdict::Refused };
    let known = |n: &str| matches!(n, "A" | "T" | "X");
    let Ok(script) = MotionScript::from_json_str(text, "script.json", known) else { return Verdict::Refused };
    let entries = script.entries();
    for (i, e) in entries.iter().enumerate() {
        assert_finite(&format!("entry {i}"), [e.t, e.x, e.y, e.angle_deg]);
        assert!(e.object.as_deref().is_none_or(known), "entry {i}: object {:?}", e.object);
    }
    let text = serde_json::to_string(entries).expect("entries serialise");
    let again = MotionScript::from_json_str(&text, "again.json", known).expect("written entries load");
    assert_eq!(again.entries(), entries, "entries written out load back different");
    Verdict::Accepted
}

/// A CNN baseline weight file (safetensors): an accepted model has every tensor of the size
/// its shape says, finite weights, and written out again it loads back equal.
pub fn check_cnn_file(data: &[u8]) -> Verdict {
    use ncasense::baseline::io::{cnn_from_bytes, cnn_to_bytes};
    let Ok(m) = cnn_from_bytes(data, "cnn.safetensors") else { return Verdict::Refused };
    for (k, (t, shape)) in m.tensors.iter().zip(m.config.tensor_shapes()).enumerate() {
        assert_eq!(t.len(), shape.iter().product::<usize>(), "tensor {k}: {} numbers for shape {shape:?}", t.len());
        assert_finite(&format!("tensor {k}"), t.iter().map(|&v| v as f64));
    }
    let bytes = cnn_to_bytes(&m).expect("an accepted model serialises");
    assert_eq!(cnn_from_bytes(&bytes, "again").expect("written model loads"), m, "model written out differs");
    Verdict::Accepted
}

/// Indentation records CSV (`board::calibration::read_records_csv`) for a board of `1 + b % 16`
/// coils (first byte `b`): accepted records have one finite delta per coil, a coil on the
/// board and a finite load, and written out again they read back equal.
pub fn check_calibration_records(data: &[u8]) -> Verdict {
    use ncasense::board::calibration::{read_records_csv, write_records_csv};
    let Some((&selector, text)) = data.split_first() else { return Verdict::Refused };
    let coils = 1 + usize::from(selector % 16);
    let scratch = Scratch::new("records");
    let path = scratch.path().join("records.csv");
    std::fs::write(&path, text).expect("write records.csv");
    let Ok(records) = read_records_csv(&path, coils) else { return Verdict::Refused };
    for (i, r) in records.iter().enumerate() {
        assert_eq!(r.deltas.len(), coils, "record {i}: {} deltas for {coils} coils", r.deltas.len());
        assert!(r.loaded_coil < coils, "record {i}: coil {} of {coils}", r.loaded_coil);
        assert_finite(&format!("record {i}"), r.deltas.iter().copied().chain([r.load_g]));
    }
    let again_path = scratch.path().join("again.csv");
    write_records_csv(&again_path, &records).expect("write the records again");
    let again = read_records_csv(&again_path, coils).expect("written records read back");
    assert_eq!(again, records, "records written out read back different");
    Verdict::Accepted
}

/// A training arrays JSON file (`train --data FILE`, `load_training_arrays`): what loads and
/// passes the trainer's `TrainingData::validate` has finite readings and targets, one reading
/// per cell per target.
pub fn check_training_arrays(data: &[u8]) -> Verdict {
    use ncasense::dataset::load::load_training_arrays;
    use ncasense::dataset::ReadingKind;
    use ncasense::train::TrainingData;
    let scratch = Scratch::new("arrays");
    let path = scratch.path().join("arrays.json");
    std::fs::write(&path, data).expect("write arrays.json");
    let Ok(arrays) = load_training_arrays(&path, ReadingKind::Calibrated, None) else { return Verdict::Refused };
    let set = TrainingData::from(arrays);
    if set.validate().is_err() {
        return Verdict::Refused;
    }
    let cells = set.rows.checked_mul(set.cols).expect("validated board size");
    assert_eq!(set.readings.len(), set.targets.len() * cells, "readings for {} targets", set.targets.len());
    assert_finite("readings", set.readings.iter().map(|&v| v as f64));
    assert_finite("targets", set.targets.iter().flat_map(|t| [t[0] as f64, t[1] as f64]));
    Verdict::Accepted
}
