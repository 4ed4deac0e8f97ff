//! One saved NCA model scored on one sample set: the accuracy protocol's figures (mean, median,
//! sd, quartiles of the distance between the agents' mean estimate and the true centre), the
//! mean per object, and the same for the constant guess "board centre" for scale.
//!
//! The run is the one `ncasense train` reports after training and `ncasense eval` reports for
//! any data set: at most [`EvaluateOptions::max_samples`] samples (spread evenly over the set, so
//! a set stored object by object is scored on every object), each run for
//! the model's mean step count at its fire rate, all in one engine batch, with fire masks drawn
//! from `seed ^ 0x5eed`.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use thiserror::Error;

use super::engine_predictor::EngineNca;
use super::predictor::ConstantGuess;
use super::protocols::{accuracy, ExperimentError, SampleSet};
use super::several::{dataset_objects, scores_regions, DatasetObjects};
use super::stats::{self, Summary};
use ncasense_agent::Variant;
use ncasense_data::{Dataset, ReadingKind};
use ncasense_engine::inference::InferenceError;
use ncasense_engine::EngineError;
use ncasense_model::NcaModel;
use ncasense_train::TrainingData;

/// How [`evaluate`] runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct EvaluateOptions {
    /// Most samples scored (spread evenly over the set: every `len / max_samples`-th); at least 1.
    pub max_samples: usize,
    /// Seed of the fire masks.
    pub seed: u64,
}

impl Default for EvaluateOptions {
    /// 1000 samples, seed 0.
    fn default() -> Self {
        EvaluateOptions { max_samples: 1000, seed: 0 }
    }
}

/// One object's share of an [`Evaluation`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObjectMean {
    /// The object's name.
    pub object: String,
    /// Samples of it that were scored.
    pub samples: usize,
    /// Their mean error.
    pub mean: f64,
}

/// The figures of one model on one sample set.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Evaluation {
    /// Samples scored.
    pub samples: usize,
    /// NCA steps of every run (the mean of the model's step range).
    pub steps: usize,
    /// Unit of the errors: "mm" (absolute variant) or "tiles" (relative).
    pub unit: String,
    /// The model's error: n, mean, median, sd, min, quartiles, max.
    pub error: Summary,
    /// Mean error / the model's pitch.
    pub mean_fraction_of_pitch: f64,
    /// The error of always guessing the board centre, for scale.
    pub board_centre: Summary,
    /// Mean error per object, in order of first appearance (empty when the objects are not
    /// known).
    pub per_object: Vec<ObjectMean>,
    /// For a relative model or a board bigger than 4x4: one estimate per contact region of
    /// each scored sample and the set's centres scored against them
    /// ([`super::several::dataset_objects`]).
    #[serde(default, skip_serializing_if = "Option::is_none", flatten)]
    pub objects: Option<DatasetObjects>,
}

/// Why a model could not be evaluated.
#[derive(Debug, Error)]
pub enum EvaluateError {
    /// `max_samples` is 0.
    #[error("evaluation needs at least 1 sample; max_samples is 0")]
    NoSamplesAsked,
    /// The engine refused the model.
    #[error("the model cannot run: {0}")]
    Engine(#[from] EngineError),
    /// The per-region run refused the model or a reading.
    #[error("the model cannot run per contact region: {0}")]
    Inference(#[from] InferenceError),
    /// The protocol refused the set (empty, another board, non-finite numbers).
    #[error(transparent)]
    Experiment(#[from] ExperimentError),
    /// The stated radius could not be scored ([`super::uncertainty`]).
    #[error("scoring the stated uncertainty: {0}")]
    Uncertainty(#[from] ncasense_train::uncertainty::CalibrationError),
    /// The object names do not match the samples.
    #[error("{names} object names for {samples} samples; expected one per sample")]
    ObjectCount {
        /// Names given.
        names: usize,
        /// Samples in the set.
        samples: usize,
    },
}

/// The samples an evaluation scores: `options.max_samples` of `set` spread evenly over it
/// (sample `k * len / n` for `k < n`; every sample when the set is no larger), their count and
/// indices, after checking that some are asked for and that `objects` names every sample.
pub(crate) fn scored_samples(
    set: &SampleSet,
    objects: Option<&[&str]>,
    options: &EvaluateOptions,
) -> Result<(usize, Vec<usize>), EvaluateError> {
    if options.max_samples == 0 {
        return Err(EvaluateError::NoSamplesAsked);
    }
    if let Some(names) = objects {
        if names.len() != set.len() {
            return Err(EvaluateError::ObjectCount { names: names.len(), samples: set.len() });
        }
    }
    let (len, n) = (set.len(), set.len().min(options.max_samples));
    Ok((n, (0..n).map(|k| k * len / n).collect()))
}

/// Score `model` on `set`; `objects` (one name per sample of `set`, optional) gives the
/// per-object means.
pub fn evaluate(
    model: &NcaModel,
    set: &SampleSet,
    objects: Option<&[&str]>,
    options: &EvaluateOptions,
) -> Result<Evaluation, EvaluateError> {
    let (n, indices) = scored_samples(set, objects, options)?;
    let mut nca = EngineNca::new(model, set.rows, set.cols)?;
    let steps = (model.config.steps.min + model.config.steps.max) / 2;
    nca.steps = Some(steps);
    nca.chunk = n.max(1);
    let mut rng = ChaCha8Rng::seed_from_u64(options.seed ^ 0x5eed);
    let pitch = model.config.pitch;
    let nca_accuracy = accuracy(&nca, set, &indices, pitch, &mut rng)?;
    let centre = accuracy(&ConstantGuess::board_centre(set.rows, set.cols), set, &indices, pitch, &mut rng)?;
    let regions = scores_regions(model, set.rows, set.cols)
        .then(|| dataset_objects(model, set, &indices, steps, options.seed ^ 0x0b1e))
        .transpose()?;
    Ok(Evaluation {
        samples: n,
        steps,
        unit: if model.config.variant == Variant::Absolute { "mm" } else { "tiles" }.into(),
        error: nca_accuracy.summary,
        mean_fraction_of_pitch: nca_accuracy.mean_fraction_of_pitch,
        board_centre: centre.summary,
        per_object: per_object_means(
            names_at(objects, &indices).map(|o| nca_accuracy.estimated(&o)).as_deref(),
            &nca_accuracy.errors,
        ),
        objects: regions,
    })
}

/// The object names of the scored samples `indices` (`objects` names every sample of the set).
pub(crate) fn names_at<'a>(objects: Option<&[&'a str]>, indices: &[usize]) -> Option<Vec<&'a str>> {
    objects.map(|o| indices.iter().filter_map(|&i| o.get(i).copied()).collect())
}

/// The mean error per object, in order of first appearance: `objects[i]` names the object of
/// the sample whose error is `errors[i]` (empty without names).
pub(crate) fn per_object_means(objects: Option<&[&str]>, errors: &[f64]) -> Vec<ObjectMean> {
    let mut per_object: Vec<(String, Vec<f64>)> = Vec::new();
    for (name, &error) in objects.unwrap_or(&[]).iter().zip(errors) {
        match per_object.iter_mut().find(|(o, _)| o == name) {
            Some((_, errors)) => errors.push(error),
            None => per_object.push((name.to_string(), vec![error])),
        }
    }
    per_object.into_iter().map(|(object, e)| ObjectMean { object, samples: e.len(), mean: stats::mean(&e) }).collect()
}

/// [`evaluate`] on a data set's `kind` readings (below `threshold` set to 0 when given), with
/// its objects for the per-object means.
pub fn evaluate_dataset(
    model: &NcaModel,
    data: &Dataset,
    kind: ReadingKind,
    threshold: Option<f32>,
    options: &EvaluateOptions,
) -> Result<Evaluation, EvaluateError> {
    let set = TrainingData::from(data.training_arrays(kind, threshold));
    evaluate(model, &set, Some(&data.sample_objects()), options)
}

impl Evaluation {
    /// The figures as text lines: the error's summary, the board-centre guess, one line per
    /// object.
    pub fn to_text(&self) -> String {
        let u = &self.unit;
        let e = &self.error;
        // A CNN takes no steps: its one estimate, not the agents' mean.
        let estimate = match self.steps {
            0 => "the estimate".to_string(),
            n => format!("the agents' mean estimate ({n} NCA steps)"),
        };
        let mut s = format!(
            "mean distance of {estimate} from the true centre on {} samples:\n  \
             mean {:.3} {u}, median {:.3}, sd {:.3}, quartiles {:.3} .. {:.3}, min {:.3}, max {:.3} ({:.1} % of the pitch)\n  \
             guessing the board centre: mean {:.3} {u}, median {:.3}\n",
            self.samples,
            e.mean,
            e.median,
            e.sd,
            e.q1,
            e.q3,
            e.min,
            e.max,
            self.mean_fraction_of_pitch * 100.0,
            self.board_centre.mean,
            self.board_centre.median
        );
        for o in &self.per_object {
            s.push_str(&format!("  object {:<10} {:>5} samples, mean {:.3} {u}\n", o.object, o.samples, o.mean));
        }
        if let Some(o) = &self.objects {
            s.push_str(&format!(
                "  per contact region: {:.2} regions per sample; the sample's centre against the nearest region's \
                 estimate: mean {:.3} {u}, median {:.3}; found (within {} {u}) {:.1} %\n",
                o.mean_regions,
                o.nearest_error.mean,
                o.nearest_error.median,
                o.found_within,
                100.0 * o.found_share
            ));
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ncasense_model::NcaConfig;

    use crate::experiments::test_sets::spread_set as set;

    fn model() -> NcaModel {
        NcaModel::random(NcaConfig::paper_absolute(), 0.05, &mut ChaCha8Rng::seed_from_u64(3))
    }

    #[test]
    fn figures_per_object_and_the_board_centre() {
        let (model, data) = (model(), set(6));
        let names = ["A", "B", "A", "T", "B", "A"];
        let ev = evaluate(&model, &data, Some(&names), &EvaluateOptions { max_samples: 1000, seed: 4 }).unwrap();
        assert_eq!((ev.samples, ev.error.n, ev.steps, ev.unit.as_str()), (6, 6, 22, "mm"));
        assert!(ev.error.q1 <= ev.error.median && ev.error.median <= ev.error.q3);
        let objects: Vec<(&str, usize)> = ev.per_object.iter().map(|o| (o.object.as_str(), o.samples)).collect();
        assert_eq!(objects, [("A", 3), ("B", 2), ("T", 1)]);
        // The per-object means weight back to the overall mean.
        let weighted: f64 = ev.per_object.iter().map(|o| o.mean * o.samples as f64).sum::<f64>() / 6.0;
        assert!((weighted - ev.error.mean).abs() < 1e-9, "{weighted} vs {}", ev.error.mean);
        // The board centre guess is the distance of each target from (0, 0).
        let centre: f64 = data.targets.iter().map(|t| (t[0] as f64).hypot(t[1] as f64)).sum::<f64>() / 6.0;
        assert!((ev.board_centre.mean - centre).abs() < 1e-4);
        // Same seed, same figures.
        let again = evaluate(&model, &data, Some(&names), &EvaluateOptions { max_samples: 1000, seed: 4 }).unwrap();
        assert_eq!(again, ev);
        assert!(ev.to_text().contains("object T"), "{}", ev.to_text());
    }

    #[test]
    fn at_most_max_samples_and_refusals() {
        let (model, data) = (model(), set(5));
        let ev = evaluate(&model, &data, None, &EvaluateOptions { max_samples: 2, seed: 0 }).unwrap();
        assert_eq!((ev.samples, ev.error.n, ev.per_object.len()), (2, 2, 0));
        // Spread over the set, not its first samples (a set stored object by object).
        let spread = |n| scored_samples(&data, None, &EvaluateOptions { max_samples: n, seed: 0 }).unwrap();
        assert_eq!((spread(2), spread(3), spread(9)), ((2, vec![0, 2]), (3, vec![0, 1, 3]), (5, vec![0, 1, 2, 3, 4])));
        let e = evaluate(&model, &data, Some(&["A"]), &EvaluateOptions::default()).unwrap_err();
        assert!(matches!(e, EvaluateError::ObjectCount { names: 1, samples: 5 }), "{e}");
        // The per-object means name the samples scored, not the set's first ones.
        let names = ["A", "A", "A", "B", "B", "B"];
        let ev = evaluate(&model, &set(6), Some(&names), &EvaluateOptions { max_samples: 2, seed: 0 }).unwrap();
        let objects: Vec<(&str, usize)> = ev.per_object.iter().map(|o| (o.object.as_str(), o.samples)).collect();
        assert_eq!(objects, [("A", 1), ("B", 1)]);
        let e = evaluate(&model, &data, None, &EvaluateOptions { max_samples: 0, seed: 0 }).unwrap_err();
        assert!(matches!(e, EvaluateError::NoSamplesAsked), "{e}");
        let broken = TrainingData { readings: vec![f32::NAN; 16], targets: vec![[0.0, 0.0]], ..set(1) };
        let e = evaluate(&model, &broken, None, &EvaluateOptions::default()).unwrap_err();
        assert!(e.to_string().contains("not finite"), "{e}");
    }
}
