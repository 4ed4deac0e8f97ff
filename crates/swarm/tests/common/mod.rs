//! Shared pieces of the swarm's integration tests: the reference kit's trained models and
//! samples from the board twin.
#![allow(dead_code)]

use std::path::PathBuf;

use ncasense::dataset::generate::{generate, GenerateOptions};
use ncasense::model::io::{self, LoadOptions};
use ncasense::model::NcaModel;
use ncasense_swarm::{Frame, FrameSchedule};

/// A trained model of the reference kit, from the `ncasense` crate's fixtures.
pub fn kit_model(name: &str) -> NcaModel {
    let path: PathBuf =
        [env!("CARGO_MANIFEST_DIR"), "..", "ncasense", "tests", "fixtures", "kit", &format!("{name}.safetensors")]
            .iter()
            .collect();
    io::load(&path, &LoadOptions::default()).unwrap_or_else(|e| panic!("{}: {e}", path.display())).model
}

/// One board reading with its true centre.
#[derive(Clone, Debug)]
pub struct TwinSample {
    /// Calibrated readings (g), row-major (from [`twin_samples`]: rows in the kit's order,
    /// row 0 at +y).
    pub readings: Vec<f32>,
    /// True centre, mm, board frame.
    pub centre: [f32; 2],
}

/// `n` samples of the paper's objects at random placements, from the board twin (calibrated
/// grams). The kit's models were trained on recordings whose row 0 lies at +y (see the
/// fixtures' README), so the rows are handed over in that order.
pub fn twin_samples(n: usize, seed: u64) -> Vec<TwinSample> {
    let mut opts = GenerateOptions::quick(seed);
    opts.placements_per_object = Some(n.div_ceil(opts.objects.len()));
    opts.samples_per_placement = 1;
    let g = generate(&opts).expect("twin data set");
    let (rows, cols) = (g.dataset.info.geometry.rows, g.dataset.info.geometry.cols);
    // Interleave the objects: placement k of object 0, of object 1, ...
    let per = opts.placements_per_object.unwrap();
    let objects = opts.objects.len();
    let mut out = Vec::with_capacity(n);
    'outer: for k in 0..per {
        for o in 0..objects {
            if out.len() == n {
                break 'outer;
            }
            let s = &g.dataset.samples[o * per + k];
            let mut readings = vec![0.0f32; rows * cols];
            for r in 0..rows {
                for c in 0..cols {
                    readings[r * cols + c] = s.calibrated[(rows - 1 - r) * cols + c];
                }
            }
            out.push(TwinSample { readings, centre: s.centre });
        }
    }
    out
}

/// A feed holding one sample for the whole run.
pub fn fixed_feed(s: &TwinSample) -> FrameSchedule {
    FrameSchedule::fixed(4, 4, 1, Frame { readings: s.readings.clone(), truth: Some(s.centre) }).unwrap()
}

/// Mean of a slice.
pub fn mean(v: &[f32]) -> f32 {
    v.iter().sum::<f32>() / v.len() as f32
}
