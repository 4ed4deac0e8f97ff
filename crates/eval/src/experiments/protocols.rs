//! The paper's protocols on a fixed board (SPEC §5): accuracy, fault tolerance, noise
//! tolerance and convergence, for any [`Predictor`].
//!
//! Each trial of a curve draws a random test sample and, for faults, a new random choice of
//! faulty coils; all trials of one curve point are handed to the predictor as one batch.

use rand::{Rng, RngCore};
use serde::{Deserialize, Serialize};
use thiserror::Error;

use super::faults::{apply_fault, apply_noise, choose_coils, FaultKind, NoiseKind};
use super::predictor::{NcaPredictor, Predictor};
use super::stats::{self, Summary};
use ncasense_train::{DataError, TrainingData};

/// Reading maps with their true centres: the input of every protocol. The same arrays as the
/// trainer's input (`[n][rows*cols]` readings, row-major, and `[n]` centres in the board frame),
/// checked by the same [`TrainingData::validate`].
pub type SampleSet = TrainingData;

/// Check the set (sizes, finite numbers; see [`TrainingData::validate`]) and that it is for
/// the predictor's board.
pub fn check_for(set: &SampleSet, predictor: &dyn Predictor) -> Result<(), ExperimentError> {
    set.validate()?;
    if predictor.board() != (set.rows, set.cols) {
        return Err(ExperimentError::Board { model: predictor.board(), data: (set.rows, set.cols) });
    }
    Ok(())
}

/// Why a protocol cannot run.
#[derive(Debug, Error, PartialEq)]
pub enum ExperimentError {
    /// No samples to draw from.
    #[error("the sample set is empty; a protocol needs at least 1 sample")]
    Empty,
    /// Readings and targets disagree.
    #[error("sample set has {readings} reading values for {targets} targets; expected {cells} per target")]
    Lengths {
        /// Reading values.
        readings: usize,
        /// Targets.
        targets: usize,
        /// Cells per map.
        cells: usize,
    },
    /// Any other reason [`TrainingData::validate`] refuses the set (an empty board, a
    /// non-finite reading or target).
    #[error("sample set refused: {0}")]
    Data(DataError),
    /// The model expects another board.
    #[error("the model runs on a {}x{} board but the data is {}x{}", model.0, model.1, data.0, data.1)]
    Board {
        /// Model rows, cols.
        model: (usize, usize),
        /// Data rows, cols.
        data: (usize, usize),
    },
}

impl From<DataError> for ExperimentError {
    /// The validation's reasons, in the protocols' words where they have their own.
    fn from(e: DataError) -> Self {
        match e {
            DataError::NoSamples => ExperimentError::Empty,
            DataError::ReadingsLength { samples, rows, cols, found, .. } => {
                ExperimentError::Lengths { readings: found, targets: samples, cells: rows * cols }
            }
            other => ExperimentError::Data(other),
        }
    }
}

/// `count` sample indices out of `n`: distinct when `count <= n`, otherwise drawn with
/// replacement.
pub fn pick_samples<R: Rng + ?Sized>(n: usize, count: usize, rng: &mut R) -> Vec<usize> {
    if count <= n {
        rand::seq::index::sample(rng, n, count).into_vec()
    } else {
        (0..count).map(|_| rng.gen_range(0..n)).collect()
    }
}

fn distance(a: [f32; 2], b: [f32; 2]) -> f64 {
    let dx = a[0] as f64 - b[0] as f64;
    let dy = a[1] as f64 - b[1] as f64;
    (dx * dx + dy * dy).sqrt()
}

/// The distances of the estimates that exist from their truths (in order), and the positions
/// of the maps without an estimate (left out of the figures, never a `NaN` in them).
fn errors_of(estimates: &[Option<[f32; 2]>], truths: impl IntoIterator<Item = [f32; 2]>) -> (Vec<f64>, Vec<usize>) {
    let mut errors = Vec::with_capacity(estimates.len());
    let mut missing = Vec::new();
    for (k, (e, t)) in estimates.iter().zip(truths).enumerate() {
        match e {
            Some(e) => errors.push(distance(*e, t)),
            None => missing.push(k),
        }
    }
    (errors, missing)
}

/// The accuracy of one model on chosen samples.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Accuracy {
    /// The error of every sample with an estimate (distance between the estimate and the
    /// truth), in the order of the samples.
    pub errors: Vec<f64>,
    /// Positions (in the samples asked for) of the samples without an estimate
    /// ([`Predictor::predict`]'s `None`: no agent counts, or no finite answer), left out of
    /// `errors` and the summary.
    #[serde(default)]
    pub no_estimate: Vec<usize>,
    /// Their summary.
    pub summary: Summary,
    /// Board pitch used for the fractions.
    pub pitch: f64,
    /// Mean error / pitch.
    pub mean_fraction_of_pitch: f64,
    /// Median error / pitch.
    pub median_fraction_of_pitch: f64,
}

impl Accuracy {
    /// The entries of `per_sample` (one per sample asked for, in order) of the samples that
    /// have an estimate: aligned with [`Accuracy::errors`].
    pub fn estimated<T: Copy>(&self, per_sample: &[T]) -> Vec<T> {
        let mut missing = self.no_estimate.iter().peekable();
        let mut out = Vec::with_capacity(per_sample.len());
        for (k, v) in per_sample.iter().enumerate() {
            if missing.peek() == Some(&&k) {
                missing.next();
            } else {
                out.push(*v);
            }
        }
        out
    }
}

/// Accuracy protocol: the error of `predictor` on the samples `indices` of `set`.
pub fn accuracy(
    predictor: &dyn Predictor,
    set: &SampleSet,
    indices: &[usize],
    pitch: f32,
    rng: &mut dyn RngCore,
) -> Result<Accuracy, ExperimentError> {
    check_for(set, predictor)?;
    let mut readings = Vec::with_capacity(indices.len() * set.cells());
    for &i in indices {
        readings.extend_from_slice(set.reading(i));
    }
    let estimates = predictor.predict(&readings, None, rng);
    let (errors, no_estimate) = errors_of(&estimates, indices.iter().map(|&i| set.targets[i]));
    let summary = Summary::of(&errors);
    let pitch = pitch as f64;
    Ok(Accuracy {
        errors,
        no_estimate,
        summary,
        pitch,
        mean_fraction_of_pitch: summary.mean / pitch,
        median_fraction_of_pitch: summary.median / pitch,
    })
}

/// One point of a robustness curve.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CurvePoint {
    /// The level: number of faulty coils, or the noise level.
    pub level: f64,
    /// The errors of its trials that had an estimate.
    pub summary: Summary,
    /// Trials without an estimate, left out of the summary.
    #[serde(default)]
    pub no_estimate: usize,
}

/// A robustness curve.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Curve {
    /// What was varied (`zeroed`, `stuck`, `drift`, `dead_agent`, `multiplicative`, `additive`).
    pub kind: String,
    /// The fault or noise parameters, for the record.
    pub detail: String,
    /// Trials per point.
    pub trials: usize,
    /// The points, in the order of the levels asked for.
    pub points: Vec<CurvePoint>,
}

/// Run `trials` perturbed trials per level and summarise the errors.
fn curve(
    predictor: &dyn Predictor,
    set: &SampleSet,
    levels: &[f64],
    trials: usize,
    rng: &mut dyn RngCore,
    mut perturb: impl FnMut(f64, &mut [f32], &mut [bool], &mut dyn RngCore),
) -> Result<Vec<CurvePoint>, ExperimentError> {
    check_for(set, predictor)?;
    let cells = set.cells();
    let mut points = Vec::with_capacity(levels.len());
    for &level in levels {
        let mut readings = vec![0.0f32; trials * cells];
        let mut alive = vec![true; trials * cells];
        let mut targets = Vec::with_capacity(trials);
        for t in 0..trials {
            let i = rng.gen_range(0..set.len());
            let r = &mut readings[t * cells..(t + 1) * cells];
            r.copy_from_slice(set.reading(i));
            perturb(level, r, &mut alive[t * cells..(t + 1) * cells], rng);
            targets.push(set.targets[i]);
        }
        let any_dead = alive.iter().any(|a| !a);
        let est = predictor.predict(&readings, any_dead.then_some(&alive[..]), rng);
        let (errors, no_estimate) = errors_of(&est, targets);
        points.push(CurvePoint { level, summary: Summary::of(&errors), no_estimate: no_estimate.len() });
    }
    Ok(points)
}

/// Fault-tolerance protocol: for each `k` in `ks`, `trials` trials, each on a random sample
/// with a new random choice of `k` faulty coils of the given kind.
pub fn fault_curve(
    predictor: &dyn Predictor,
    set: &SampleSet,
    kind: FaultKind,
    ks: &[usize],
    trials: usize,
    rng: &mut dyn RngCore,
) -> Result<Curve, ExperimentError> {
    let cells = set.cells();
    let levels: Vec<f64> = ks.iter().map(|&k| k as f64).collect();
    let points = curve(predictor, set, &levels, trials, rng, |level, reading, alive, rng| {
        let coils = choose_coils(cells, level as usize, rng);
        apply_fault(kind, &coils, reading, alive);
    })?;
    let detail = match kind {
        FaultKind::Zeroed => "reading set to 0".to_string(),
        FaultKind::Stuck { value } => format!("reading stuck at {value}"),
        FaultKind::Drift { offset } => format!("reading offset by {offset}"),
        FaultKind::DeadAgent => "agent neither updates nor passes on a state".to_string(),
    };
    Ok(Curve { kind: kind.name().to_string(), detail, trials, points })
}

/// Noise-tolerance protocol: for each level, `trials` trials on random samples with fresh
/// noise of `kind` on every coil.
pub fn noise_curve(
    predictor: &dyn Predictor,
    set: &SampleSet,
    kind: NoiseKind,
    levels: &[f32],
    trials: usize,
    rng: &mut dyn RngCore,
) -> Result<Curve, ExperimentError> {
    let lv: Vec<f64> = levels.iter().map(|&l| l as f64).collect();
    let points = curve(predictor, set, &lv, trials, rng, |level, reading, _, rng| {
        apply_noise(kind, level as f32, reading, rng);
    })?;
    let (name, detail) = match kind {
        NoiseKind::Multiplicative => ("multiplicative", "r + N(0,1) * r * level"),
        NoiseKind::Additive => ("additive", "r + N(0,1) * level (readings' units)"),
    };
    Ok(Curve { kind: name.to_string(), detail: detail.to_string(), trials, points })
}

/// The k values of a full fault curve: 0 to all coils.
pub fn all_fault_counts(cells: usize) -> Vec<usize> {
    (0..=cells).collect()
}

/// Error and agreement of the agents at one step, over the convergence samples.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ConvergencePoint {
    /// Steps done (0 = the initial state).
    pub step: usize,
    /// Mean error of the global estimate (mean of the agents).
    pub mean_error: f64,
    /// Standard deviation of that error.
    pub sd_error: f64,
    /// Mean over samples of the agents' spread: mean distance of each agent's estimate from
    /// the agents' mean.
    pub mean_spread: f64,
}

/// Spread of a frame's estimates: mean distance from their mean (over the entries of `use_cell`).
pub fn spread(frame: &[[f32; 2]], mean: [f32; 2], use_cell: impl Fn(usize) -> bool) -> f64 {
    let mut sum = 0.0;
    let mut n = 0usize;
    for (i, e) in frame.iter().enumerate() {
        if use_cell(i) && e[0].is_finite() {
            sum += distance(*e, mean);
            n += 1;
        }
    }
    if n == 0 {
        f64::NAN
    } else {
        sum / n as f64
    }
}

/// Convergence protocol: run each sample for `steps` steps and record, at every step, the
/// global estimate's error and the agents' spread.
pub fn convergence(
    nca: &NcaPredictor<'_>,
    set: &SampleSet,
    indices: &[usize],
    steps: usize,
    rng: &mut dyn RngCore,
) -> Result<Vec<ConvergencePoint>, ExperimentError> {
    check_for(set, nca)?;
    let mut errors = vec![Vec::with_capacity(indices.len()); steps + 1];
    let mut spreads = vec![Vec::with_capacity(indices.len()); steps + 1];
    for &i in indices {
        let reading = set.reading(i);
        let frames = nca.trajectory(reading, None, steps, rng);
        for (t, frame) in frames.iter().enumerate() {
            // A frame without an estimate (relative variant, no contact) has no error or
            // spread: the step's figures are over the samples that have one.
            if let Some(g) = nca.global_estimate(frame, reading, None) {
                errors[t].push(distance(g, set.targets[i]));
                spreads[t].push(spread(frame, g, |_| true));
            }
        }
    }
    Ok((0..=steps)
        .map(|t| ConvergencePoint {
            step: t,
            mean_error: stats::mean(&errors[t]),
            sd_error: stats::sd(&errors[t]),
            mean_spread: stats::mean(&spreads[t]),
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use ncasense_baseline::{CnnConfig, CnnModel};
    use ncasense_model::{NcaConfig, NcaModel};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    /// A predictor that reports the weighted centroid of the readings on the 4x4 board (a
    /// real, simple estimator; exact when the truth is that centroid).
    struct Centroid;
    impl Predictor for Centroid {
        fn board(&self) -> (usize, usize) {
            (4, 4)
        }
        fn predict(&self, readings: &[f32], alive: Option<&[bool]>, _rng: &mut dyn RngCore) -> Vec<Option<[f32; 2]>> {
            readings
                .chunks_exact(16)
                .enumerate()
                .map(|(s, r)| {
                    let mut c = [0.0f32; 2];
                    let mut w = 0.0;
                    for (i, v) in r.iter().enumerate() {
                        if alive.is_some_and(|a| !a[s * 16 + i]) {
                            continue;
                        }
                        let p = ncasense_agent::cell_position(4, 4, 37.5, i / 4, i % 4);
                        c[0] += v * p[0];
                        c[1] += v * p[1];
                        w += v;
                    }
                    Some(if w > 0.0 { [c[0] / w, c[1] / w] } else { [0.0, 0.0] })
                })
                .collect()
        }
    }

    fn centroid_set(n: usize, rng: &mut ChaCha8Rng) -> SampleSet {
        let mut readings = Vec::new();
        let mut targets = Vec::new();
        for _ in 0..n {
            let r: Vec<f32> = (0..16).map(|_| rng.gen_range(1.0..10.0)).collect();
            targets.push(Centroid.predict(&r, None, rng)[0].unwrap());
            readings.extend(r);
        }
        SampleSet { rows: 4, cols: 4, readings, targets }
    }

    #[test]
    fn accuracy_of_an_exact_estimator_is_zero() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let set = centroid_set(50, &mut rng);
        let idx = pick_samples(set.len(), 20, &mut rng);
        let mut sorted = idx.clone();
        sorted.sort_unstable();
        sorted.dedup();
        assert_eq!(sorted.len(), 20, "distinct samples");
        let acc = accuracy(&Centroid, &set, &idx, 37.5, &mut rng).unwrap();
        assert!(acc.summary.max < 1e-4);
        assert_eq!((acc.errors.len(), acc.no_estimate.len()), (20, 0));
    }

    /// A predictor with no estimate for some maps: those are counted and left out, so every
    /// figure stays a finite number (they were NaN errors that made the mean NaN).
    #[test]
    fn maps_without_an_estimate_are_counted_not_averaged() {
        struct EveryOther;
        impl Predictor for EveryOther {
            fn board(&self) -> (usize, usize) {
                (4, 4)
            }
            fn predict(&self, readings: &[f32], _: Option<&[bool]>, _: &mut dyn RngCore) -> Vec<Option<[f32; 2]>> {
                (0..readings.len() / 16).map(|k| (k % 2 == 0).then_some([0.0, 0.0])).collect()
            }
        }
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let set = centroid_set(10, &mut rng);
        let idx: Vec<usize> = (0..10).collect();
        let acc = accuracy(&EveryOther, &set, &idx, 37.5, &mut rng).unwrap();
        assert_eq!((acc.errors.len(), acc.no_estimate.clone(), acc.summary.n), (5, vec![1, 3, 5, 7, 9], 5));
        let names: Vec<usize> = (0..10).map(|k| 100 + k).collect();
        assert_eq!(acc.estimated(&names), vec![100, 102, 104, 106, 108], "aligned with the errors");
        assert!(acc.summary.mean.is_finite() && acc.mean_fraction_of_pitch.is_finite(), "{acc:?}");
        let c = fault_curve(&EveryOther, &set, FaultKind::Zeroed, &[1], 10, &mut rng).unwrap();
        assert_eq!((c.points[0].summary.n, c.points[0].no_estimate), (5, 5));
        assert!(c.points[0].summary.mean.is_finite());
        // Results written before the count existed still load (no estimate missing then).
        let mut json = serde_json::to_value(&acc).unwrap();
        json.as_object_mut().unwrap().remove("no_estimate");
        assert!(serde_json::from_value::<Accuracy>(json).unwrap().no_estimate.is_empty());
    }

    #[test]
    fn fault_curve_grows_with_k_and_zero_faults_is_exact() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let set = centroid_set(50, &mut rng);
        let c = fault_curve(&Centroid, &set, FaultKind::Zeroed, &[0, 4, 12], 100, &mut rng).unwrap();
        assert_eq!(c.points.len(), 3);
        assert!(c.points[0].summary.max < 1e-4);
        assert!(c.points[1].summary.mean > 1.0);
        assert!(c.points[2].summary.mean > c.points[1].summary.mean);
        assert_eq!(c.points[1].summary.n, 100);
        // Dead agents in the centroid are left out, which equals zeroing their weight.
        let d =
            fault_curve(&Centroid, &set, FaultKind::DeadAgent, &[4], 100, &mut ChaCha8Rng::seed_from_u64(9)).unwrap();
        let z = fault_curve(&Centroid, &set, FaultKind::Zeroed, &[4], 100, &mut ChaCha8Rng::seed_from_u64(9)).unwrap();
        assert!((d.points[0].summary.mean - z.points[0].summary.mean).abs() < 1e-4);
    }

    #[test]
    fn noise_curve_is_exact_at_zero_noise() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let set = centroid_set(30, &mut rng);
        let levels: Vec<f32> = (0..=10).map(|i| i as f32 / 10.0).collect();
        let c = noise_curve(&Centroid, &set, NoiseKind::Multiplicative, &levels, 100, &mut rng).unwrap();
        assert_eq!(c.points.len(), 11);
        assert!(c.points[0].summary.max < 1e-4);
        assert!(c.points[10].summary.mean > c.points[1].summary.mean);
    }

    #[test]
    fn board_mismatch_and_empty_sets_are_refused() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let cnn = CnnModel::new(CnnConfig { rows: 5, cols: 5, ..CnnConfig::paper() }, &mut rng);
        let set = centroid_set(3, &mut rng);
        let err = accuracy(&cnn, &set, &[0], 37.5, &mut rng).unwrap_err();
        assert_eq!(err.to_string(), "the model runs on a 5x5 board but the data is 4x4");
        let empty = SampleSet { rows: 4, cols: 4, readings: vec![], targets: vec![] };
        assert_eq!(accuracy(&Centroid, &empty, &[], 37.5, &mut rng), Err(ExperimentError::Empty));
        let short = SampleSet { readings: set.readings[..40].to_vec(), ..set.clone() };
        let err = accuracy(&Centroid, &short, &[0], 37.5, &mut rng).unwrap_err();
        assert_eq!(err, ExperimentError::Lengths { readings: 40, targets: 3, cells: 16 });
        // The trainer's validation also catches what the protocols did not check before.
        let mut nan = set.clone();
        nan.readings[17] = f32::NAN;
        let err = accuracy(&Centroid, &nan, &[0], 37.5, &mut rng).unwrap_err().to_string();
        assert!(err.starts_with("sample set refused: ") && err.contains("sample 1, cell 1"), "{err}");
    }

    #[test]
    fn convergence_starts_at_the_cell_positions() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let model = NcaModel::new(NcaConfig::paper_absolute(), &mut rng);
        let nca = NcaPredictor::new(&model, 4, 4);
        let set = centroid_set(5, &mut rng);
        let c = convergence(&nca, &set, &[0, 1, 2], 6, &mut rng).unwrap();
        assert_eq!(c.len(), 7);
        // At step 0 every agent is at its own cell: the mean is the board centre and the
        // spread is the mean distance of the 16 cell centres from it.
        let want: f64 = (0..16)
            .map(|i| {
                let p = ncasense_agent::cell_position(4, 4, 37.5, i / 4, i % 4);
                ((p[0] * p[0] + p[1] * p[1]) as f64).sqrt()
            })
            .sum::<f64>()
            / 16.0;
        assert!((c[0].mean_spread - want).abs() < 1e-4);
    }
}
