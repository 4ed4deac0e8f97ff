//! The board twin of [`ncasense_board`] as a [`ReadingSource`]: the simulated board's readings
//! come from the same physics that generates the data sets, so a model trained on twin data
//! sees the same kind of readings live.
//!
//! Per scan: the object's exact coil overlaps and crosstalk give each coil's load
//! ([`BoardTwin::coil_loads`]); the object's seating (a per-placement gain and offset) is drawn
//! when it is put down somewhere new and kept while it slides (moves under 2 mm and 5 degrees
//! between scans); the peak load since the board was last empty drives the foam's hysteresis;
//! a [`TwinSession`] adds drift, noise, 28-bit quantisation, flags and the twin's faults.

use ldc1614::{ChannelReading, ErrorFlags};

use super::source::{PlacedObject, ReadingSource};
use ncasense_board::objects::catalogue_object;
use ncasense_board::twin::TwinSession;
use ncasense_board::{BoardTwin, ObjectShape, Placement};

/// Largest move between scans still treated as sliding (the seating is kept), mm.
pub const SLIDE_MM: f64 = 2.0;
/// Largest turn between scans still treated as sliding, degrees.
pub const SLIDE_DEG: f64 = 5.0;

/// A twin scanned scan after scan.
pub struct TwinSource<'a> {
    twin: &'a BoardTwin,
    session: TwinSession<'a>,
    shapes: Vec<ObjectShape>,
    last: Option<PlacedObject>,
    // The unseated loads of `last` (a placement held still is not recomputed).
    last_loads: Vec<f64>,
    seating: Vec<f64>,
    peaks: Vec<f64>,
}

impl<'a> TwinSource<'a> {
    /// Scan `twin`, with the catalogue objects (and `extra` user objects), noise and drift
    /// drawn from `seed`.
    pub fn new(twin: &'a BoardTwin, extra: Vec<ObjectShape>, seed: u64) -> Self {
        let n = twin.geometry.coils();
        TwinSource {
            twin,
            session: twin.session(seed),
            shapes: extra,
            last: None,
            last_loads: Vec::new(),
            seating: vec![1.0; n],
            peaks: vec![0.0; n],
        }
    }

    fn shape(&self, name: &str) -> Option<ObjectShape> {
        self.shapes.iter().find(|s| s.name == name).cloned().or_else(|| catalogue_object(name))
    }

    /// The shape named `name`, kept once looked up (building catalogue shapes is not free).
    fn cached_shape(&mut self, name: &str) -> Option<ObjectShape> {
        if let Some(s) = self.shapes.iter().find(|s| s.name == name) {
            return Some(s.clone());
        }
        let s = catalogue_object(name)?;
        self.shapes.push(s.clone());
        Some(s)
    }

    /// Each coil's load (N) for `object` with its current seating, updating the seating when
    /// the object was put down somewhere new.
    fn seated_loads(&mut self, object: &PlacedObject, shape: &ObjectShape) -> Vec<f64> {
        let loads = if self.last.as_ref() == Some(object) && !self.last_loads.is_empty() {
            self.last_loads.clone()
        } else {
            self.twin.coil_loads(shape, &Placement::new(object.x, object.y, object.angle_deg))
        };
        self.last_loads.clone_from(&loads);
        let slid = self.last.as_ref().is_some_and(|l| {
            l.object == object.object
                && (l.x - object.x).hypot(l.y - object.y) < SLIDE_MM
                && (l.angle_deg - object.angle_deg).abs() < SLIDE_DEG
        });
        if !slid {
            let seated = self.twin.seated_loads(&loads, &mut self.session.rng);
            self.seating = loads.iter().zip(&seated).map(|(&l, &s)| if l > 0.0 { s / l } else { 1.0 }).collect();
        }
        loads.iter().zip(&self.seating).map(|(l, g)| l * g).collect()
    }
}

impl ReadingSource for TwinSource<'_> {
    fn channels(&self) -> usize {
        self.twin.geometry.coils()
    }

    fn knows_object(&self, object: &str) -> bool {
        self.shape(object).is_some()
    }

    fn scan(&mut self, object: Option<&PlacedObject>) -> Vec<ChannelReading> {
        let n = self.channels();
        let loads = match object.and_then(|o| self.cached_shape(&o.object).map(|s| (o, s))) {
            Some((o, shape)) => self.seated_loads(o, &shape),
            None => {
                self.peaks.iter_mut().for_each(|p| *p = 0.0);
                vec![0.0; n]
            }
        };
        for (p, l) in self.peaks.iter_mut().zip(&loads) {
            *p = p.max(*l);
        }
        self.last = object.cloned();
        let peaks = self.peaks.clone();
        self.session
            .sample(&loads, Some(&peaks))
            .into_iter()
            .map(|r| ChannelReading { code: r.code, flags: ErrorFlags::from_bits(r.flags) })
            .collect()
    }
}

/// Why [`twin_objects`] or [`placement_samples`] cannot make a twin run's placements.
#[derive(Debug, thiserror::Error)]
pub enum TwinPlacementsError {
    /// The object is not in the catalogue.
    #[error("--object {name:?} is not in the catalogue (the paper's: {paper})")]
    UnknownObject {
        /// The name asked for.
        name: String,
        /// The paper's objects, comma-separated.
        paper: String,
    },
    /// The twin could not generate the readings.
    #[error("generating readings with the board twin")]
    Generate(#[source] ncasense_data::DatasetError),
}

/// The objects a twin run puts down: the catalogue object `name`, or the paper's nine.
pub fn twin_objects(name: Option<&str>) -> Result<Vec<ObjectShape>, TwinPlacementsError> {
    use ncasense_board::objects::paper_objects;
    match name {
        None => Ok(paper_objects()),
        Some(name) => catalogue_object(name).map(|o| vec![o]).ok_or_else(|| {
            let names: Vec<String> = paper_objects().into_iter().map(|o| o.name).collect();
            TwinPlacementsError::UnknownObject { name: name.to_string(), paper: names.join(", ") }
        }),
    }
}

/// One sample's readings (row-major) and its true centre, mm.
pub type PlacementSample = (Vec<f32>, [f32; 2]);

/// The readings (calibrated grams, or `uncalibrated`) and true centre of every sample of
/// `per_object` placements of each of `objects`, `samples_per_placement` samples each, on a
/// `rows x cols` twin of the data sets (seed `twin_seed`): object by object, placement by
/// placement, as [`ncasense_data::generate`] makes them.
pub fn placement_samples(
    (rows, cols): (usize, usize),
    objects: Vec<ObjectShape>,
    twin_seed: u64,
    (per_object, samples_per_placement): (usize, usize),
    uncalibrated: bool,
) -> Result<Vec<PlacementSample>, TwinPlacementsError> {
    use ncasense_data::{generate, GenerateOptions, ReadingKind};
    let mut opts = GenerateOptions::quick(twin_seed);
    opts.geometry = ncasense_board::BoardGeometry { rows, cols, ..ncasense_board::BoardGeometry::PAPER };
    opts.objects = objects;
    opts.placements_per_object = Some(per_object);
    opts.samples_per_placement = samples_per_placement;
    let g = generate(&opts).map_err(TwinPlacementsError::Generate)?;
    let kind = if uncalibrated { ReadingKind::Uncalibrated } else { ReadingKind::Calibrated };
    Ok(g.dataset.samples.iter().map(|s| (s.readings(kind).to_vec(), s.centre)).collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use ncasense_board::{BoardGeometry, CoilFault, FaultSpec, TwinParameters};

    fn placed(object: &str, x: f64, y: f64) -> PlacedObject {
        PlacedObject { object: object.into(), x, y, angle_deg: 0.0 }
    }

    #[test]
    fn codes_drop_under_the_object_and_faults_show() {
        let twin = BoardTwin::new(BoardGeometry::PAPER, TwinParameters::default(), 3)
            .unwrap()
            .with_faults(vec![FaultSpec { coil: 0, fault: CoilFault::Dead }])
            .unwrap();
        let mut src = TwinSource::new(&twin, vec![], 1);
        assert_eq!(src.channels(), 16);
        assert!(src.knows_object("T") && !src.knows_object("nope"));
        let idle: Vec<ChannelReading> = (0..10).map(|_| src.scan(None)[10]).collect();
        let loaded = src.scan(Some(&placed("A", 18.75, 18.75)))[10];
        let far = src.scan(Some(&placed("A", 18.75, 18.75)))[5];
        let idle_mean = idle.iter().map(|r| r.code as f64).sum::<f64>() / 10.0;
        let spread = idle.iter().map(|r| (r.code as f64 - idle_mean).abs()).fold(0.0, f64::max);
        assert!((idle_mean - loaded.code as f64).abs() > 20.0 * spread.max(1.0), "{idle_mean} {loaded:?} {spread}");
        assert!(far.flags.is_empty());
        let dead = src.scan(None)[0];
        assert_eq!((dead.code, dead.flags), (0, ErrorFlags::WATCHDOG));
    }

    #[test]
    fn sliding_keeps_the_seating_and_a_new_placement_redraws_it() {
        let twin = BoardTwin::new(BoardGeometry::PAPER, TwinParameters::default(), 3).unwrap();
        let mut src = TwinSource::new(&twin, vec![], 1);
        let shape = catalogue_object("B").unwrap();
        src.seated_loads(&placed("B", 0.0, 0.0), &shape);
        let first = src.seating.clone();
        src.last = Some(placed("B", 0.0, 0.0));
        src.seated_loads(&placed("B", 1.0, 0.5), &shape);
        assert_eq!(src.seating, first);
        src.last = Some(placed("B", 1.0, 0.5));
        src.seated_loads(&placed("B", 30.0, 0.5), &shape);
        assert_ne!(src.seating, first);
    }

    #[test]
    fn twin_placements_are_generated_object_by_object() {
        let e = twin_objects(Some("nope")).unwrap_err().to_string();
        assert!(e.starts_with("--object \"nope\" is not in the catalogue (the paper's: A, B"), "{e}");
        assert_eq!(twin_objects(None).unwrap().len(), 9);
        let objects = twin_objects(Some("A")).unwrap();
        let samples = placement_samples((4, 4), objects.clone(), 3, (2, 3), false).unwrap();
        assert_eq!(samples.len(), 2 * 3);
        assert!(samples.iter().all(|(r, _)| r.len() == 16));
        assert_eq!(samples[0].1, samples[2].1, "3 samples of one placement share its centre");
        assert_ne!(samples[0].1, samples[3].1, "the next placement is elsewhere");
        let raw = placement_samples((4, 4), objects, 3, (2, 3), true).unwrap();
        assert_ne!(raw[0].0, samples[0].0, "uncalibrated readings are not the grams");
    }
}
