//! Moving objects from the board twin: sequences of frames at the board's frame rate, each
//! frame a sample whose centre is the true centre at that moment (format version 2, see
//! [`crate::format`]).
//!
//! [`generate_motion`] puts each object of a [`GenerateOptions`] on the twin `sequences` times
//! and moves it along a path ([`ncasense_board::paths`]: a straight line, a circle or a
//! wandering walk, at a speed and rotation rate) or as a JSON motion script says
//! ([`ncasense_board::motion::MotionScript`], the file `device simulate` plays). One sequence
//! is one placement (its object and starting pose) whose samples are the frames; a script that
//! changes the object starts a new placement within the same sequence, and frames with nothing
//! on the board are not stored. [`Dataset::sequences`] lists each sequence's samples in frame
//! order, which is what tracking experiments run through.

use std::path::PathBuf;

use ncasense_board::motion::MotionScript;
use ncasense_board::objects::Placement;
use ncasense_board::paths::{free_region, PathShape, PathSpec};
use ncasense_board::ObjectShape;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::generate::{calibrated_twin, check_generated_size, mix, twin_info, TwinReading};
use super::load::find_object;
use super::{
    Dataset, DatasetError, GenerateOptions, Generated, PlacementInfo, SequenceFrame, SequenceInfo, SequenceMotion,
};

/// The most frames of one sequence (an hour at 20 Hz is 72,000).
pub const MAX_FRAMES: usize = 1_000_000;

/// What moves the object: `line`, `circle`, `walk` or `script:FILE`.
#[derive(Clone, Debug, PartialEq)]
pub enum MotionKind {
    /// A straight line (reflected at the edges).
    Line,
    /// A circle of `--radius`.
    Circle,
    /// A walk at constant speed, the heading wandering by `--turn`.
    Walk,
    /// A JSON motion script (objects and poses over time).
    Script(PathBuf),
}

/// Why a `--motion` value is not one of the kinds.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("--motion {0:?}: expected line, circle, walk or script:FILE")]
pub struct MotionKindError(pub String);

impl std::str::FromStr for MotionKind {
    type Err = MotionKindError;
    fn from_str(s: &str) -> Result<Self, MotionKindError> {
        match s {
            "line" => Ok(MotionKind::Line),
            "circle" => Ok(MotionKind::Circle),
            "walk" => Ok(MotionKind::Walk),
            _ => match s.strip_prefix("script:") {
                Some(file) if !file.is_empty() => Ok(MotionKind::Script(file.into())),
                _ => Err(MotionKindError(s.into())),
            },
        }
    }
}

/// How moving-object sequences are generated (the `--motion` flags of `data generate`).
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "clap", derive(clap::Args))]
pub struct MotionSettings {
    /// Generate moving objects instead of placements: line, circle, walk or script:FILE (a
    /// JSON motion script as `device simulate --script` takes; its objects replace --objects).
    #[cfg_attr(feature = "clap", arg(long = "motion"))]
    pub kind: Option<MotionKind>,
    /// Speed of the object's centre along the path, mm/s (0..=5000).
    #[cfg_attr(feature = "clap", arg(long = "speed", default_value_t = 50.0))]
    pub speed_mm_s: f64,
    /// Rotation rate of the object, degrees per second (-3600..=3600; scripts give their own angles).
    #[cfg_attr(feature = "clap", arg(long = "rotation-rate", default_value_t = 0.0, allow_negative_numbers = true))]
    pub rotation_deg_s: f64,
    /// Radius of a circle path, mm (shrunk to fit the board when larger).
    #[cfg_attr(feature = "clap", arg(long = "radius", default_value_t = 30.0))]
    pub radius_mm: f64,
    /// How fast a walk's heading wanders, rad per square-root second (0..=100).
    #[cfg_attr(feature = "clap", arg(long = "turn", default_value_t = 2.0))]
    pub turn_rad_per_sqrt_s: f64,
    /// Frames per sequence (1..=1000000).
    #[cfg_attr(feature = "clap", arg(long = "frames", default_value_t = 100))]
    pub frames: usize,
    /// Sequences per object (1..=1000000).
    #[cfg_attr(feature = "clap", arg(long = "sequences", default_value_t = 2))]
    pub sequences: usize,
    /// Frame rate, Hz (the twin's sample rate; 0.1..=10000).
    #[cfg_attr(feature = "clap", arg(long = "frame-rate", default_value_t = 20.0))]
    pub frame_rate_hz: f64,
}

impl Default for MotionSettings {
    fn default() -> Self {
        MotionSettings {
            kind: None,
            speed_mm_s: 50.0,
            rotation_deg_s: 0.0,
            radius_mm: 30.0,
            turn_rad_per_sqrt_s: 2.0,
            frames: 100,
            sequences: 2,
            frame_rate_hz: 20.0,
        }
    }
}

impl MotionSettings {
    /// The path of a path kind (`None` for a script or no motion).
    pub fn path(&self) -> Option<PathSpec> {
        let shape = match self.kind.as_ref()? {
            MotionKind::Line => PathShape::Line,
            MotionKind::Circle => PathShape::Circle { radius_mm: self.radius_mm },
            MotionKind::Walk => PathShape::Walk { turn_rad_per_sqrt_s: self.turn_rad_per_sqrt_s },
            MotionKind::Script(_) => return None,
        };
        Some(PathSpec { shape, speed_mm_s: self.speed_mm_s, rotation_deg_s: self.rotation_deg_s })
    }
}

/// One sequence's samples.
#[derive(Clone, Debug, PartialEq)]
pub struct SequenceSamples {
    /// The sequence id.
    pub id: u32,
    /// Indices into [`Dataset::samples`], in frame order.
    pub samples: Vec<usize>,
}

impl Dataset {
    /// Each sequence's samples in frame order (sequences in id order; sequences without a
    /// stored sample are left out).
    pub fn sequences(&self) -> Vec<SequenceSamples> {
        let mut out: Vec<SequenceSamples> =
            self.info.sequences.iter().map(|q| SequenceSamples { id: q.id, samples: Vec::new() }).collect();
        for (i, s) in self.samples.iter().enumerate() {
            if let Some(q) = s.frame.and_then(|f| out.get_mut(f.sequence as usize)) {
                q.samples.push(i);
            }
        }
        for q in &mut out {
            q.samples.sort_by_key(|&i| self.samples[i].frame.map(|f| f.frame));
        }
        out.retain(|q| !q.samples.is_empty());
        out
    }
}

/// What lies on the board at each frame of one sequence.
type Frames = Vec<Option<(ObjectShape, Placement)>>;

/// Generate moving-object sequences (see the module docs) with the twin, objects, seed,
/// calibration and faults of `opts` and the frame rate of `motion` (which replaces the
/// twin's sample rate).
pub fn generate_motion(opts: &GenerateOptions, motion: &MotionSettings) -> Result<Generated, DatasetError> {
    let kind = motion.kind.as_ref().ok_or_else(|| DatasetError::Invalid("no --motion kind given".into()))?;
    if !(1..=MAX_FRAMES).contains(&motion.frames) {
        return Err(DatasetError::Invalid(format!("--frames {}: accepted range is 1..={MAX_FRAMES}", motion.frames)));
    }
    if !(1..=1_000_000).contains(&motion.sequences) {
        return Err(DatasetError::Invalid(format!("--sequences {}: accepted range is 1..=1000000", motion.sequences)));
    }
    let (lo, hi) = (ncasense_board::paths::MIN_FRAME_RATE_HZ, ncasense_board::paths::MAX_FRAME_RATE_HZ);
    if !(lo..=hi).contains(&motion.frame_rate_hz) {
        return Err(DatasetError::Invalid(format!(
            "--frame-rate {} Hz: accepted range is {lo}..={hi} Hz",
            motion.frame_rate_hz
        )));
    }
    let script = match kind {
        MotionKind::Script(file) => Some((
            file.display().to_string(),
            MotionScript::load(file, |n| find_object(n, &opts.objects).is_ok())
                .map_err(|e| DatasetError::Invalid(e.to_string()))?,
        )),
        _ => None,
    };
    let objects: Vec<ObjectShape> = match &script {
        Some(_) => Vec::new(),
        None if opts.objects.is_empty() => return Err(DatasetError::Invalid("no objects to move".into())),
        None => opts.objects.clone(),
    };
    let per_object = if script.is_some() { 1 } else { objects.len() };
    check_generated_size(
        &vec![motion.sequences; per_object],
        motion.frames,
        opts.geometry.coils(),
        ("frames per sequence (--frames)", "sequences (--sequences x objects)"),
    )?;
    let path = motion.path();
    if let Some(p) = &path {
        p.validate().map_err(|e| DatasetError::Invalid(e.to_string()))?;
    }
    let mut opts = opts.clone();
    opts.params.sample_rate_hz = motion.frame_rate_hz;
    let (twin, calibration) = calibrated_twin(&opts)?;
    let rate = motion.frame_rate_hz;
    let mut rng = ChaCha8Rng::seed_from_u64(mix(opts.seed, 0x5E9));
    let mut scenes: Vec<(Frames, SequenceMotion)> = Vec::new();
    match (&script, &path) {
        (Some((file, script)), _) => {
            for _ in 0..motion.sequences {
                let frames = (0..motion.frames)
                    .map(|k| {
                        script.at(k as f64 / rate).map(|o| {
                            let shape = find_object(&o.object, &opts.objects)?;
                            Ok((shape, Placement::new(o.x, o.y, o.angle_deg)))
                        })
                    })
                    .map(Option::transpose)
                    .collect::<Result<Frames, DatasetError>>()?;
                scenes.push((frames, SequenceMotion::Script { file: file.clone() }));
            }
        }
        (None, Some(p)) => {
            for object in &objects {
                for _ in 0..motion.sequences {
                    let region = free_region(object, &opts.geometry);
                    let poses = p
                        .poses(region, motion.frames, rate, &mut rng)
                        .map_err(|e| DatasetError::Invalid(e.to_string()))?;
                    let frames = poses.into_iter().map(|q| Some((object.clone(), q))).collect();
                    scenes.push((frames, SequenceMotion::Path { path: *p }));
                }
            }
        }
        (None, None) => unreachable!("a kind is a script or a path"),
    }
    let unit = opts.params.uncalibrated_codes_per_unit;
    let mut placements: Vec<PlacementInfo> = Vec::new();
    let mut sequences = Vec::new();
    let mut samples = Vec::new();
    for (id, (frames, how)) in scenes.into_iter().enumerate() {
        let borrowed: Vec<_> = frames.iter().map(|f| f.as_ref().map(|(o, p)| (o, *p))).collect();
        let rec = twin.record_motion(&borrowed, mix(opts.seed, 0x10_0000 + id as u64));
        let mut current: Option<(u32, String)> = None;
        let mut index = 0u32;
        for (k, (frame, readings)) in frames.iter().zip(&rec.samples).enumerate() {
            let Some((object, pose)) = frame else {
                current = None;
                continue;
            };
            if current.as_ref().is_none_or(|(_, name)| *name != object.name) {
                let pid = placements.len() as u32;
                placements.push(PlacementInfo {
                    id: pid,
                    object: object.name.clone(),
                    x_mm: pose.x_mm as f32,
                    y_mm: pose.y_mm as f32,
                    rotation_deg: Some(pose.rotation_deg as f32),
                    source: Some(format!("sequence {id}, from frame {k}")),
                    parent_id: None,
                });
                current = Some((pid, object.name.clone()));
                index = 0;
            }
            let pid = current.as_ref().map_or(0, |c| c.0);
            let read = TwinReading { readings, baseline: &rec.baseline, calibration: &calibration, unit };
            let frame = Some(SequenceFrame { sequence: id as u32, frame: k as u32 });
            samples.push(read.sample(pid, index, [pose.x_mm as f32, pose.y_mm as f32], frame));
            index += 1;
        }
        sequences.push(SequenceInfo {
            id: id as u32,
            frame_rate_hz: rate,
            frames: motion.frames as u32,
            motion: how,
            parent_id: None,
        });
    }
    if placements.is_empty() {
        return Err(DatasetError::Invalid(
            "the script leaves the board empty in every frame: nothing to record".into(),
        ));
    }
    // The objects listed are those that occur (a script's may come from the catalogue).
    let mut listed = opts.clone();
    listed.objects.clear();
    for p in &placements {
        if !listed.objects.iter().any(|o| o.name == p.object) {
            listed.objects.push(find_object(&p.object, &opts.objects)?);
        }
    }
    let notes = vec![format!(
        "board twin, seed {}, moving objects: {} sequences of {} frames at {rate} Hz; true centre per frame; \
         flagged coils read 0 in both readings",
        opts.seed,
        sequences.len(),
        motion.frames
    )];
    let info = twin_info(&listed, placements, notes, sequences);
    let dataset = Dataset { info, samples };
    dataset.validate()?;
    Ok(Generated { dataset, calibration, twin })
}

#[cfg(test)]
mod tests {
    use super::*;
    use ncasense_board::objects::catalogue_object;
    use ncasense_board::testdir::TestDir;

    fn quick(objects: &[&str]) -> GenerateOptions {
        GenerateOptions {
            objects: objects.iter().map(|n| catalogue_object(n).unwrap()).collect(),
            ..GenerateOptions::quick(5)
        }
    }

    #[test]
    fn motion_kinds_parse() {
        assert_eq!("line".parse::<MotionKind>().unwrap(), MotionKind::Line);
        assert_eq!("script:a.json".parse::<MotionKind>().unwrap(), MotionKind::Script("a.json".into()));
        let e = "script:".parse::<MotionKind>().unwrap_err().to_string();
        assert_eq!(e, "--motion \"script:\": expected line, circle, walk or script:FILE");
        assert!("spiral".parse::<MotionKind>().is_err());
    }

    #[test]
    fn line_sequences_move_at_the_speed_and_save_and_load() {
        let motion =
            MotionSettings { kind: Some(MotionKind::Line), frames: 40, sequences: 2, ..MotionSettings::default() };
        let g = generate_motion(&quick(&["A", "T"]), &motion).unwrap();
        let d = &g.dataset;
        assert_eq!((d.info.sequences.len(), d.info.placements.len(), d.samples.len()), (4, 4, 160));
        let seqs = d.sequences();
        assert_eq!(seqs.len(), 4);
        for q in &seqs {
            let c: Vec<[f32; 2]> = q.samples.iter().map(|&i| d.samples[i].centre).collect();
            let frames: Vec<u32> = q.samples.iter().map(|&i| d.samples[i].frame.unwrap().frame).collect();
            assert_eq!(frames, (0..40).collect::<Vec<_>>());
            let step = |a: [f32; 2], b: [f32; 2]| ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt();
            let mean = c.windows(2).map(|w| step(w[0], w[1])).sum::<f32>() / 39.0;
            assert!((mean - 2.5).abs() < 0.1, "50 mm/s at 20 Hz is 2.5 mm a frame: {mean}");
        }
        // The loads follow the object: the most loaded coil changes along a sequence.
        let top = |i: usize| {
            let r = &d.samples[i].calibrated;
            (0..r.len()).max_by(|&a, &b| r[a].total_cmp(&r[b])).unwrap()
        };
        assert!(seqs.iter().any(|q| top(q.samples[0]) != top(*q.samples.last().unwrap())));
        let dir = TestDir::new("motion_rt");
        d.save(dir.path()).unwrap();
        assert_eq!(&Dataset::load(dir.path()).unwrap(), d);
        assert_eq!(generate_motion(&quick(&["A", "T"]), &motion).unwrap().dataset, *d, "a seed fixes the data");
    }

    #[test]
    fn a_split_keeps_each_sequence_on_one_side() {
        let motion = MotionSettings {
            kind: Some(MotionKind::Circle),
            frames: 5,
            sequences: 5,
            speed_mm_s: 100.0,
            ..MotionSettings::default()
        };
        let mut d = generate_motion(&quick(&["A", "L"]), &motion).unwrap().dataset;
        // Join placements 0 and 1 into sequence 0, as a script changing the object would.
        for s in d.samples.iter_mut().filter(|s| s.placement == 1) {
            s.frame = Some(SequenceFrame { sequence: 0, frame: s.frame.unwrap().frame });
        }
        assert_eq!(d.split_units()[0], vec![0, 1]);
        let (train, test) = d.split_by_placement(0.5, 3).unwrap();
        assert_eq!(train.samples.len() + test.samples.len(), d.samples.len());
        let parents = |x: &Dataset| x.info.sequences.iter().map(|q| q.parent_id.unwrap()).collect::<Vec<_>>();
        let (a, b) = (parents(&train), parents(&test));
        assert!(a.iter().all(|p| !b.contains(p)), "{a:?} {b:?}");
        assert_eq!(a.len() + b.len(), 9, "sequence 1 has no samples left");
        let placement_parents =
            |x: &Dataset| x.info.placements.iter().map(|p| p.parent_id.unwrap()).collect::<Vec<_>>();
        let side_of_0 = placement_parents(&train).contains(&0);
        assert_eq!(placement_parents(&train).contains(&1), side_of_0, "placements 0 and 1 share a sequence");
        train.validate().unwrap();
        test.validate().unwrap();
        for x in [&train, &test] {
            for q in x.sequences() {
                let seq = x.samples[q.samples[0]].frame.unwrap().sequence;
                assert!(q.samples.iter().all(|&i| x.samples[i].frame.unwrap().sequence == seq));
            }
        }
    }

    #[test]
    fn a_script_changes_objects_and_skips_empty_frames() {
        let dir = TestDir::new("motion_script");
        let file = dir.path().join("s.json");
        std::fs::write(
            &file,
            r#"[{"t": 0, "object": "A", "x": -20, "y": 0}, {"t": 0.5, "object": null},
                {"t": 1.0, "object": "T", "x": 20, "y": 10, "angle_deg": 90}]"#,
        )
        .unwrap();
        let motion =
            MotionSettings { kind: Some(MotionKind::Script(file)), frames: 30, sequences: 1, ..Default::default() };
        let d = generate_motion(&quick(&["A"]), &motion).unwrap().dataset;
        // 10 frames of A, 10 empty, 10 of T: two placements, one sequence.
        assert_eq!(d.info.placements.iter().map(|p| p.object.as_str()).collect::<Vec<_>>(), ["A", "T"]);
        assert_eq!(d.samples.len(), 20);
        assert_eq!(d.samples[10].frame.unwrap().frame, 20);
        assert_eq!(d.samples[10].centre, [20.0, 10.0]);
        assert_eq!(d.split_units(), vec![vec![0, 1]]);
        let bad = MotionSettings { frames: 0, ..motion.clone() };
        assert!(generate_motion(&quick(&["A"]), &bad).unwrap_err().to_string().contains("--frames 0"));
        let bad = MotionSettings { frame_rate_hz: 0.0, ..motion.clone() };
        let e = generate_motion(&quick(&["A"]), &bad).unwrap_err().to_string();
        assert!(e.contains("--frame-rate 0 Hz: accepted range is 0.1..=10000 Hz"), "{e}");
        let fast = MotionSettings { kind: Some(MotionKind::Line), speed_mm_s: -1.0, ..motion };
        assert!(generate_motion(&quick(&["A"]), &fast).unwrap_err().to_string().contains("path speed -1"));
    }
}
