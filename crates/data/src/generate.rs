//! The paper's data set from the board twin: calibrate the twin by simulated indentation,
//! then put each object down at random placements (50 to 150 per object, more for smaller
//! objects), 50 samples per placement at 20 Hz, recording the raw codes, the uncalibrated
//! readings and the calibrated grams.
//!
//! Placements per object: `clamp(round(150 * A_min / A), 50, 150) * scale`, where `A` is the
//! object's face area and `A_min` the smallest of the set; a smaller object covers less of the
//! board per placement and gets more placements (paper: "between 50-150 positions ...
//! depending on object size relative to sensor area"). For the nine objects that is
//! H 150, A 124, J L S T Z 97, X 78, B 50: 887 placements, 44,350 samples.

use super::format::FORMAT_VERSION;
use super::{Dataset, DatasetError, DatasetInfo, DatasetSource, ObjectInfo, PlacementInfo, Sample, SequenceFrame};
use ncasense_board::calibration::simulate_indentation;
use ncasense_board::objects::paper_objects;
use ncasense_board::{
    BoardGeometry, BoardTwin, Calibration, FaultSpec, IndentationProtocol, ObjectShape, Placement, TwinParameters,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Everything that decides a generated data set.
#[derive(Clone, Debug)]
pub struct GenerateOptions {
    /// Board layout.
    pub geometry: BoardGeometry,
    /// Twin physics.
    pub params: TwinParameters,
    /// Seed of the twin (manufacturing spread), the calibration run and the placements.
    pub seed: u64,
    /// Objects to place.
    pub objects: Vec<ObjectShape>,
    /// Multiplier on the paper's placement counts (1 = 50 to 150; at least 1 placement each).
    pub placements_scale: f64,
    /// A fixed number of placements per object instead of the size rule.
    pub placements_per_object: Option<usize>,
    /// Samples per placement (paper: 50).
    pub samples_per_placement: usize,
    /// Calibration polynomial degree.
    pub calibration_degree: usize,
    /// The indentation run the calibration is fitted to.
    pub protocol: IndentationProtocol,
    /// Faulty channels while recording (the calibration is run on the healthy board).
    pub faults: Vec<FaultSpec>,
}

impl GenerateOptions {
    /// The paper's data set: 9 objects, 50–150 placements, 50 samples, degree-2 calibration.
    pub fn paper(seed: u64) -> Self {
        GenerateOptions {
            geometry: BoardGeometry::PAPER,
            params: TwinParameters::default(),
            seed,
            objects: paper_objects(),
            placements_scale: 1.0,
            placements_per_object: None,
            samples_per_placement: 50,
            calibration_degree: 2,
            protocol: IndentationProtocol { seed, ..IndentationProtocol::paper() },
            faults: Vec::new(),
        }
    }

    /// A small, fast set for CI and smoke tests: a tenth of the placements, 10 samples each,
    /// a lighter calibration run.
    pub fn quick(seed: u64) -> Self {
        GenerateOptions {
            placements_scale: 0.1,
            samples_per_placement: 10,
            protocol: IndentationProtocol {
                repetitions: 2,
                samples_per_level: 4,
                seed,
                ..IndentationProtocol::paper()
            },
            ..Self::paper(seed)
        }
    }
}

/// A generated data set with the twin and calibration that made it.
#[derive(Clone, Debug)]
pub struct Generated {
    /// The data set.
    pub dataset: Dataset,
    /// The calibration fitted on the twin (applied to give the calibrated readings).
    pub calibration: Calibration,
    /// The twin (with the faults).
    pub twin: BoardTwin,
}

/// Placements per object by the size rule (see the module docs), times `scale`.
pub fn placements_for(objects: &[ObjectShape], scale: f64) -> Vec<usize> {
    let a_min = objects.iter().map(|o| o.area()).fold(f64::INFINITY, f64::min);
    objects
        .iter()
        .map(|o| {
            let n = (150.0 * a_min / o.area()).round().clamp(50.0, 150.0);
            ((n * scale).round() as usize).max(1)
        })
        .collect()
}

pub(crate) fn mix(seed: u64, k: u64) -> u64 {
    let mut z = seed ^ k.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// How [`check_generated_size`] names a static data set's groups and their samples.
pub(crate) const PLACEMENT_NAMES: (&str, &str) = ("samples per placement (--samples)", "placements");

/// The most samples [`generate`] makes in one data set (1,000,000: 22 times the paper's 44,350).
pub const MAX_GENERATED_SAMPLES: usize = 1_000_000;

/// The most readings (samples x coils) [`generate`] makes in one data set (2^25 = 33,554,432,
/// about 440 MB in memory; the paper's set has 709,600).
pub const MAX_GENERATED_READINGS: usize = 1 << 25;

/// The samples `counts` placements (or motion sequences) of `samples_per_placement` samples
/// (or frames) make, checked (without overflow) against [`MAX_GENERATED_SAMPLES`] and, with
/// `coils` per sample, against [`MAX_GENERATED_READINGS`]. `names` words the refusal: what
/// one group's samples are and their flag, and what the groups are (`("samples per placement
/// (--samples)", "placements")`, or the frames and sequences of a motion set).
pub fn check_generated_size(
    counts: &[usize],
    samples_per_placement: usize,
    coils: usize,
    names: (&str, &str),
) -> Result<usize, DatasetError> {
    let placements = counts.iter().try_fold(0usize, |a, &n| a.checked_add(n));
    let samples = placements.and_then(|p| p.checked_mul(samples_per_placement));
    let too_many = |what: String| {
        DatasetError::Invalid(format!(
            "{what} ({} {samples_per_placement}, {} {}); the limits are \
             {MAX_GENERATED_SAMPLES} samples (MAX_GENERATED_SAMPLES) and {MAX_GENERATED_READINGS} readings \
             (MAX_GENERATED_READINGS)",
            names.0,
            names.1,
            placements.map_or_else(|| "more than usize".to_string(), |p| p.to_string())
        ))
    };
    match samples {
        Some(n) if n <= MAX_GENERATED_SAMPLES => match n.checked_mul(coils) {
            Some(r) if r <= MAX_GENERATED_READINGS => Ok(n),
            _ => Err(too_many(format!("{n} samples of {coils} coils are too many readings"))),
        },
        Some(n) => Err(too_many(format!("{n} samples are too many"))),
        None => Err(too_many("the sample count overflows".to_string())),
    }
}

/// The twin of `opts` (seed, geometry, parameters), calibrated by its indentation run on the
/// healthy board, then given the faults.
pub(crate) fn calibrated_twin(opts: &GenerateOptions) -> Result<(BoardTwin, Calibration), DatasetError> {
    let healthy = BoardTwin::new(opts.geometry, opts.params.clone(), opts.seed)?;
    let records = simulate_indentation(&healthy, &opts.protocol)?;
    let calibration = Calibration::fit(&records, opts.geometry.rows, opts.geometry.cols, opts.calibration_degree)?;
    Ok((healthy.with_faults(opts.faults.clone())?, calibration))
}

/// One twin sample's codes with what turns them into readings.
pub(crate) struct TwinReading<'a> {
    /// The codes and flags, row-major coils.
    pub readings: &'a [ncasense_board::LdcReading],
    /// The pre-placement baseline per coil.
    pub baseline: &'a [f64],
    /// The calibration giving grams.
    pub calibration: &'a Calibration,
    /// Codes per uncalibrated unit.
    pub unit: f64,
}

impl TwinReading<'_> {
    /// The sample: flagged coils read 0 in both readings.
    pub fn sample(&self, placement: u32, index: u32, centre: [f32; 2], frame: Option<SequenceFrame>) -> Sample {
        let flags: Vec<u8> = self.readings.iter().map(|r| r.flags).collect();
        let uncalibrated = self
            .readings
            .iter()
            .zip(self.baseline)
            .map(|(r, b)| if r.flags != 0 { 0.0 } else { ((b - r.code as f64) / self.unit) as f32 })
            .collect();
        Sample {
            placement,
            index,
            centre,
            raw: Some(self.readings.iter().map(|r| r.code).collect()),
            uncalibrated,
            calibrated: self.calibration.apply(self.readings, self.baseline),
            flags,
            frame,
        }
    }
}

/// The side-car of a data set generated by the twin of `opts`.
pub(crate) fn twin_info(
    opts: &GenerateOptions,
    placements: Vec<PlacementInfo>,
    notes: Vec<String>,
    sequences: Vec<super::SequenceInfo>,
) -> DatasetInfo {
    let unit = opts.params.uncalibrated_codes_per_unit;
    DatasetInfo {
        format_version: FORMAT_VERSION,
        geometry: opts.geometry,
        source: DatasetSource::Twin {
            seed: opts.seed,
            params: opts.params.clone(),
            calibration_degree: opts.calibration_degree,
        },
        objects: opts
            .objects
            .iter()
            .map(|o| ObjectInfo { name: o.name.clone(), mass_g: Some(o.mass_g), face: Some(o.face.clone()) })
            .collect(),
        placements,
        calibrated_unit: "g".into(),
        uncalibrated_unit: format!(
            "LDC1614 codes relative to the pre-placement baseline (baseline - code), divided by {unit}"
        ),
        threshold: None,
        notes,
        sequences,
    }
}

/// Generate a data set (see the module docs).
pub fn generate(opts: &GenerateOptions) -> Result<Generated, DatasetError> {
    if opts.objects.is_empty() {
        return Err(DatasetError::Invalid("no objects to place".into()));
    }
    if opts.samples_per_placement == 0 {
        return Err(DatasetError::Invalid("samples per placement must be at least 1".into()));
    }
    if !(opts.placements_scale.is_finite() && opts.placements_scale > 0.0) {
        return Err(DatasetError::Invalid(format!("placements scale must be > 0, got {}", opts.placements_scale)));
    }
    let counts = match opts.placements_per_object {
        Some(n) if n > 0 => vec![n; opts.objects.len()],
        Some(_) => return Err(DatasetError::Invalid("placements per object must be at least 1".into())),
        None => placements_for(&opts.objects, opts.placements_scale),
    };
    let total = check_generated_size(&counts, opts.samples_per_placement, opts.geometry.coils(), PLACEMENT_NAMES)?;
    let (twin, calibration) = calibrated_twin(opts)?;
    let n = opts.geometry.coils();
    let unit = opts.params.uncalibrated_codes_per_unit;
    let extent = opts.geometry.extent();
    let mut rng = ChaCha8Rng::seed_from_u64(mix(opts.seed, 0xD47A));
    let mut placements = Vec::new();
    let mut samples = Vec::new();
    samples.try_reserve_exact(total).map_err(|_| {
        DatasetError::Invalid(format!(
            "{total} samples: not enough memory to hold them (try fewer --samples or placements)"
        ))
    })?;
    for (object, &count) in opts.objects.iter().zip(&counts) {
        for _ in 0..count {
            let id = placements.len() as u32;
            let pl = Placement::random(object, extent, &mut rng);
            let rec = twin.record_placement(object, &pl, opts.samples_per_placement, mix(opts.seed, id as u64 + 1));
            let centre = [pl.x_mm as f32, pl.y_mm as f32];
            for (index, readings) in rec.samples.iter().enumerate() {
                let read = TwinReading { readings, baseline: &rec.baseline, calibration: &calibration, unit };
                samples.push(read.sample(id, index as u32, centre, None));
            }
            placements.push(PlacementInfo {
                id,
                object: object.name.clone(),
                x_mm: centre[0],
                y_mm: centre[1],
                rotation_deg: Some(pl.rotation_deg as f32),
                source: None,
                parent_id: None,
            });
        }
    }
    debug_assert!(samples.iter().all(|s| s.calibrated.len() == n));
    let notes = vec![format!(
        "board twin, seed {}, {} samples per placement; flagged coils read 0 in both readings",
        opts.seed, opts.samples_per_placement
    )];
    let info = twin_info(opts, placements, notes, Vec::new());
    Ok(Generated { dataset: Dataset { info, samples }, calibration, twin })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ReadingKind;
    use ncasense_board::twin::CoilFault;

    #[test]
    fn paper_counts() {
        let c = placements_for(&paper_objects(), 1.0);
        assert_eq!(c, vec![124, 50, 150, 97, 97, 97, 97, 97, 78]);
        assert_eq!(c.iter().sum::<usize>() * 50, 44_350);
        assert!(placements_for(&paper_objects(), 0.001).iter().all(|&n| n == 1));
    }

    #[test]
    fn quick_set_is_consistent() {
        let g = generate(&GenerateOptions::quick(3)).unwrap();
        let d = &g.dataset;
        d.validate().unwrap();
        assert_eq!(d.info.placements.len(), placements_for(&paper_objects(), 0.1).iter().sum::<usize>());
        assert_eq!(d.samples.len(), d.info.placements.len() * 10);
        // Calibrated sums are near the object's weight share on the coils (never more than the
        // mass plus noise), and a loaded board reads something.
        for s in d.samples.iter().step_by(7) {
            let mass = d.info.objects.iter().find(|o| o.name == d.object_of(s)).unwrap().mass_g.unwrap() as f32;
            let total: f32 = s.calibrated.iter().sum();
            assert!(total < mass * 1.15 + 20.0, "{total} g for {mass} g");
        }
        let arrays = d.training_arrays(ReadingKind::Calibrated, Some(25.0));
        assert_eq!((arrays.rows, arrays.cols, arrays.targets.len()), (4, 4, d.samples.len()));
        let (r, t) = d.readings_and_targets(ReadingKind::Uncalibrated, None);
        assert_eq!(r.len(), d.samples.len() * 16);
        assert_eq!(t.len(), d.samples.len());
        assert!(r.iter().any(|v| *v > 10.0));
        // Same seed, same data.
        assert_eq!(generate(&GenerateOptions::quick(3)).unwrap().dataset, g.dataset);
    }

    #[test]
    fn faults_show_in_flags_and_zero_readings() {
        let opts = GenerateOptions {
            placements_per_object: Some(1),
            faults: vec![FaultSpec { coil: 5, fault: CoilFault::Dead }],
            ..GenerateOptions::quick(2)
        };
        let g = generate(&opts).unwrap();
        for s in &g.dataset.samples {
            assert_ne!(s.flags[5], 0);
            assert_eq!(s.calibrated[5], 0.0);
            assert_eq!(s.uncalibrated[5], 0.0);
            assert_eq!(s.raw.as_ref().unwrap()[5], 0);
        }
    }

    #[test]
    fn sizes_past_the_limits_are_refused_before_the_twin_runs() {
        let huge = GenerateOptions { samples_per_placement: 1_000_000_000, ..GenerateOptions::quick(2) };
        let e = generate(&huge).unwrap_err().to_string();
        assert!(e.contains("--samples") && e.contains("1000000000") && e.contains("MAX_GENERATED_SAMPLES"), "{e}");
        let overflow = GenerateOptions { placements_scale: 1e300, ..GenerateOptions::quick(2) };
        assert!(generate(&overflow).unwrap_err().to_string().contains("overflows"));
        assert_eq!(check_generated_size(&[2, 3], 10, 16, PLACEMENT_NAMES).unwrap(), 50);
        assert!(check_generated_size(&[MAX_GENERATED_SAMPLES], 1, 16, PLACEMENT_NAMES).is_ok());
        assert!(check_generated_size(&[MAX_GENERATED_SAMPLES + 1], 1, 1, PLACEMENT_NAMES).is_err());
        assert!(check_generated_size(&[MAX_GENERATED_SAMPLES], 1, 64, PLACEMENT_NAMES).is_err(), "too many readings");
        assert!(check_generated_size(&[usize::MAX, 1], 1, 1, PLACEMENT_NAMES).is_err());
    }
}
