//! The board twin: the geometry, the parameters, each coil's drawn constants and any faults;
//! from an object placement to the LDC1614 readings it produces over time (noise, drift,
//! faults, flags), sampled at the board's rate.

use super::geometry::BoardGeometry;
use super::ldc_codes::{frequency_to_code, quantize_code, resonance_frequency, LdcReading, FLAG_WATCHDOG};
use super::objects::{ObjectShape, Placement};
use super::physics::{
    contact_pressure, direct_loads, inductance, response, saturate, spread_loads, CoilProperties, TwinParameters,
};
use super::polygon::Polygon;
use super::BoardError;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

/// A fault of one coil's channel.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum CoilFault {
    /// No oscillation: the code reads 0 with the watchdog flag.
    Dead,
    /// The channel repeats one code whatever the load (no flag: the chip cannot tell).
    Stuck {
        /// The code it repeats.
        code: u32,
    },
    /// The channel converts normally but raises these flags (`FLAG_*` bits).
    ErrorFlags {
        /// Flags raised on every sample.
        flags: u8,
    },
}

/// A fault on a given coil (row-major index).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct FaultSpec {
    /// Row-major coil index.
    pub coil: usize,
    /// What is wrong with it.
    #[serde(flatten)]
    pub fault: CoilFault,
}

/// The digital twin of one board: fixed once built (the seed fixes the manufacturing spread).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BoardTwin {
    /// Coil layout.
    pub geometry: BoardGeometry,
    /// Physics parameters.
    pub params: TwinParameters,
    /// Each coil's drawn constants, row-major.
    pub coils: Vec<CoilProperties>,
    /// Faulty channels.
    pub faults: Vec<FaultSpec>,
}

/// The readings of one placement: the baseline taken before it and the loaded samples.
#[derive(Clone, Debug, PartialEq)]
pub struct PlacementRecording {
    /// Mean unloaded code per coil just before the object was put down.
    pub baseline: Vec<f64>,
    /// One row of coil readings per sample (row-major coils).
    pub samples: Vec<Vec<LdcReading>>,
}

/// A zero-mean normal of standard deviation `sd` (parameters are checked finite and >= 0 when the
/// twin is built; a negative `sd` is taken as 0).
pub(crate) fn normal(sd: f64) -> Normal<f64> {
    Normal::new(0.0, sd.max(0.0)).expect("sd is finite and >= 0")
}

impl BoardTwin {
    /// Build a twin: validate the geometry and parameters and draw each coil's constants
    /// (sensitivity with manufacturing spread and the edge factor, saturation, nonlinearity,
    /// hysteresis, idle inductance) from `seed`.
    pub fn new(geometry: BoardGeometry, params: TwinParameters, seed: u64) -> Result<Self, BoardError> {
        geometry.validate().map_err(|e| BoardError::InvalidParameters(e.to_string()))?;
        params.validate().map_err(|e| BoardError::InvalidParameters(e.to_string()))?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let coils = (0..geometry.coils())
            .map(|k| {
                let edge = params.edge_gain_factor.powi(geometry.edges_touched(k) as i32);
                let gain = (1.0 + normal(params.sensitivity_sd).sample(&mut rng)).max(0.2);
                CoilProperties {
                    inductance_h: params.inductance_h * (1.0 + normal(params.inductance_sd).sample(&mut rng)).max(0.5),
                    sensitivity_per_n: params.sensitivity_per_n * gain * edge,
                    saturation_n: (params.saturation_n + normal(params.saturation_sd_n).sample(&mut rng))
                        .max(0.25 * params.saturation_n),
                    nonlinearity: params.nonlinearity + normal(params.nonlinearity_sd).sample(&mut rng),
                    hysteresis: (params.hysteresis + normal(params.hysteresis_sd).sample(&mut rng)).max(0.0),
                }
            })
            .collect();
        Ok(BoardTwin { geometry, params, coils, faults: Vec::new() })
    }

    /// The same twin with `faults` (replacing any earlier ones); refuses coil indices off the
    /// board.
    pub fn with_faults(mut self, faults: Vec<FaultSpec>) -> Result<Self, BoardError> {
        if let Some(f) = faults.iter().find(|f| f.coil >= self.geometry.coils()) {
            return Err(BoardError::InvalidParameters(format!(
                "fault on coil {} but the board has coils 0..{}",
                f.coil,
                self.geometry.coils()
            )));
        }
        self.faults = faults;
        Ok(self)
    }

    /// Exact overlap of a face with each coil's square, mm², row-major.
    pub fn overlaps(&self, face: &Polygon) -> Vec<f64> {
        self.geometry.coil_list().iter().map(|c| face.overlap_with_rect(c.rect())).collect()
    }

    /// Steps 1–3 of [`super::physics`]: the load each coil senses, N, row-major.
    pub fn coil_loads(&self, object: &ObjectShape, placement: &Placement) -> Vec<f64> {
        let face = object.placed(placement);
        let p = contact_pressure(object.mass_g, object.area(), self.params.gravity);
        let direct = direct_loads(p, &self.overlaps(&face));
        spread_loads(&self.geometry, &direct, self.params.crosstalk_edge, self.params.crosstalk_diagonal)
    }

    /// Steps 4–6 and the code conversion, noise-free: the ideal code of each coil under
    /// `loads` (N), on the way down from `peaks` (N; `None` when loading).
    pub fn ideal_codes(&self, loads: &[f64], peaks: Option<&[f64]>) -> Vec<f64> {
        let p = &self.params;
        self.coils
            .iter()
            .enumerate()
            .map(|(k, c)| {
                let f_eff = saturate(loads[k], c.saturation_n, p.knee_sharpness);
                let peak_eff =
                    peaks.map_or(f_eff, |pk| saturate(pk[k].max(loads[k]), c.saturation_n, p.knee_sharpness));
                let l = inductance(c, response(c, f_eff, peak_eff));
                frequency_to_code(resonance_frequency(l, p.capacitance_f), p.f_ref_hz)
            })
            .collect()
    }

    /// Ideal codes with no load.
    pub fn idle_codes(&self) -> Vec<f64> {
        self.ideal_codes(&vec![0.0; self.geometry.coils()], None)
    }

    /// How an object seats this time: each loaded coil's load scaled by `1 + N(0, gain_sd)`
    /// plus `N(0, offset_sd)` N, never below 0.
    pub fn seated_loads<R: Rng + ?Sized>(&self, loads: &[f64], rng: &mut R) -> Vec<f64> {
        let (g, o) = (normal(self.params.seating_gain_sd), normal(self.params.seating_offset_sd_n));
        loads
            .iter()
            .map(|&l| if l > 0.0 { (l * (1.0 + g.sample(rng)) + o.sample(rng)).max(0.0) } else { 0.0 })
            .collect()
    }

    /// Start a recording session: drift starts at zero, time at zero.
    pub fn session(&self, seed: u64) -> TwinSession<'_> {
        TwinSession {
            twin: self,
            rng: ChaCha8Rng::seed_from_u64(seed),
            drift: vec![0.0; self.geometry.coils()],
            noise: normal(self.params.noise_codes),
            drift_step: normal(self.params.drift_codes_per_sqrt_s / self.params.sample_rate_hz.sqrt()),
            samples_taken: 0,
        }
    }

    /// Record one placement as the kit did: a baseline of unloaded samples, then the object
    /// put down (seating drawn once) and `samples` loaded samples at the sampling rate.
    pub fn record_placement(
        &self,
        object: &ObjectShape,
        placement: &Placement,
        samples: usize,
        seed: u64,
    ) -> PlacementRecording {
        let mut session = self.session(seed);
        let baseline = session.baseline();
        let loads = self.coil_loads(object, placement);
        let seated = self.seated_loads(&loads, &mut session.rng);
        let ideal = self.ideal_codes(&seated, None);
        let samples = (0..samples).map(|_| session.sample_ideal(&ideal)).collect();
        PlacementRecording { baseline, samples }
    }

    fn fault_of(&self, k: usize) -> Option<CoilFault> {
        self.faults.iter().rev().find(|f| f.coil == k).map(|f| f.fault)
    }
}

/// A run of consecutive samples from one twin: carries the drift and the random stream.
pub struct TwinSession<'a> {
    twin: &'a BoardTwin,
    /// The session's random stream (seating draws use it too).
    pub rng: ChaCha8Rng,
    drift: Vec<f64>,
    noise: Normal<f64>,
    drift_step: Normal<f64>,
    samples_taken: u64,
}

impl TwinSession<'_> {
    /// Seconds since the session started (samples taken / rate).
    pub fn time_s(&self) -> f64 {
        self.samples_taken as f64 / self.twin.params.sample_rate_hz
    }

    /// One sample from precomputed ideal codes: drift advances one step, noise is added, the
    /// code is quantized to 28 bits (flagging out-of-range values) and faults are applied.
    pub fn sample_ideal(&mut self, ideal: &[f64]) -> Vec<LdcReading> {
        self.samples_taken += 1;
        let mut out = Vec::with_capacity(ideal.len());
        for (k, &code) in ideal.iter().enumerate() {
            self.drift[k] += self.drift_step.sample(&mut self.rng);
            let noisy = code + self.drift[k] + self.noise.sample(&mut self.rng);
            let mut r = quantize_code(noisy);
            match self.twin.fault_of(k) {
                None => {}
                Some(CoilFault::Dead) => r = LdcReading { code: 0, flags: FLAG_WATCHDOG },
                Some(CoilFault::Stuck { code }) => r = LdcReading { code, flags: 0 },
                Some(CoilFault::ErrorFlags { flags }) => r.flags |= flags,
            }
            out.push(r);
        }
        out
    }

    /// One sample under `loads` (N), on the way down from `peaks` when given.
    pub fn sample(&mut self, loads: &[f64], peaks: Option<&[f64]>) -> Vec<LdcReading> {
        let ideal = self.twin.ideal_codes(loads, peaks);
        self.sample_ideal(&ideal)
    }

    /// The baseline: the mean code of `baseline_samples` unloaded samples, per coil.
    pub fn baseline(&mut self) -> Vec<f64> {
        let idle = self.twin.idle_codes();
        let n = self.twin.params.baseline_samples;
        let mut sum = vec![0.0; idle.len()];
        for _ in 0..n {
            for (s, r) in sum.iter_mut().zip(self.sample_ideal(&idle)) {
                *s += r.code as f64;
            }
        }
        sum.iter().map(|s| s / n as f64).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::super::objects::catalogue_object;
    use super::*;

    fn ideal_twin() -> BoardTwin {
        BoardTwin::new(BoardGeometry::PAPER, TwinParameters::ideal(), 1).unwrap()
    }

    #[test]
    fn square_exactly_over_one_coil() {
        let t = ideal_twin();
        let sq = ObjectShape::new("sq", 100.0, vec![[0., 0.], [30., 0.], [30., 30.], [0., 30.]], vec![]).unwrap();
        let c = t.geometry.coil(6).centre;
        let loads = t.coil_loads(&sq, &Placement::new(c[0], c[1], 0.0));
        // All of 0.1 kg * g on coil 6, nothing elsewhere.
        assert!((loads[6] - 0.1 * t.params.gravity).abs() < 1e-12);
        assert!(loads.iter().enumerate().all(|(k, l)| k == 6 || *l == 0.0));
        // With 1.57 % crosstalk: coil 6 keeps 1 - 4 * 0.0157, each edge neighbour 1.57 %.
        let t2 = BoardTwin::new(
            BoardGeometry::PAPER,
            TwinParameters { crosstalk_edge: 0.0157, ..TwinParameters::ideal() },
            1,
        )
        .unwrap();
        let l2 = t2.coil_loads(&sq, &Placement::new(c[0], c[1], 0.0));
        let w = 0.1 * t.params.gravity;
        assert!((l2[6] - w * (1.0 - 4.0 * 0.0157)).abs() < 1e-12);
        for j in [2, 5, 7, 10] {
            assert!((l2[j] - w * 0.0157).abs() < 1e-12);
        }
        // The code: L = 18 µH (1 + 7.5e-4 * F_eff), F_eff = F / (1 + (F/6.72)^8)^(1/8).
        let f = w;
        let f_eff = f / (1.0 + (f / 6.72f64).powi(8)).powf(0.125);
        let l = 18e-6 * (1.0 + 7.5e-4 * f_eff);
        let fr = 1.0 / (2.0 * std::f64::consts::PI * (l * 100e-12).sqrt());
        let expected = fr * 268435456.0 / 40e6;
        let codes = t.ideal_codes(&loads, None);
        assert!((codes[6] - expected).abs() < 1e-6, "{} vs {expected}", codes[6]);
        assert!(codes[6] < codes[5], "load lowers the frequency");
    }

    #[test]
    fn face_straddling_two_coils() {
        let t = ideal_twin();
        // 60 x 20 mm bar centred between coils 0 and 1 (x = -37.5, y = -56.25): each coil's
        // square overlaps it over x in [-30, -3.75] (26.25 mm) by 20 mm = 525 mm² of 1200.
        let bar = ObjectShape::new("bar", 120.0, vec![[0., 0.], [60., 0.], [60., 20.], [0., 20.]], vec![]).unwrap();
        let loads = t.coil_loads(&bar, &Placement::new(-37.5, -56.25, 0.0));
        let w = 0.12 * t.params.gravity;
        assert!((loads[0] - w * 525.0 / 1200.0).abs() < 1e-12);
        assert!((loads[1] - w * 525.0 / 1200.0).abs() < 1e-12);
        assert!(loads[2..].iter().all(|l| *l == 0.0));
    }

    #[test]
    fn object_off_the_board_reads_baseline() {
        let t = ideal_twin();
        let a = catalogue_object("A").unwrap();
        let rec = t.record_placement(&a, &Placement::new(500.0, 0.0, 0.0), 5, 9);
        for s in &rec.samples {
            for (k, r) in s.iter().enumerate() {
                assert_eq!(r.code as f64, rec.baseline[k]);
                assert_eq!(r.flags, 0);
            }
        }
    }

    #[test]
    fn faults_and_noise() {
        let t = BoardTwin::new(BoardGeometry::PAPER, TwinParameters::default(), 4)
            .unwrap()
            .with_faults(vec![
                FaultSpec { coil: 0, fault: CoilFault::Dead },
                FaultSpec { coil: 1, fault: CoilFault::Stuck { code: 1234 } },
                FaultSpec { coil: 2, fault: CoilFault::ErrorFlags { flags: 1 } },
            ])
            .unwrap();
        let a = catalogue_object("A").unwrap();
        let rec = t.record_placement(&a, &Placement::new(0.0, 0.0, 0.0), 20, 2);
        assert!(rec.samples.iter().all(|s| s[0] == LdcReading { code: 0, flags: FLAG_WATCHDOG }));
        assert!(rec.samples.iter().all(|s| s[1].code == 1234));
        assert!(rec.samples.iter().all(|s| s[2].flags == 1));
        // Noise: the codes of a loaded coil are not all equal.
        assert!(rec.samples.iter().any(|s| s[5].code != rec.samples[0][5].code));
        assert!(BoardTwin::new(BoardGeometry::PAPER, TwinParameters::default(), 4)
            .unwrap()
            .with_faults(vec![FaultSpec { coil: 16, fault: CoilFault::Dead }])
            .is_err());
    }

    #[test]
    fn codes_past_28_bits_are_flagged() {
        // 18 µH with 0.5 pF resonates at 53 MHz: 53 / 40 * 2^28 does not fit 28 bits.
        let p = TwinParameters { capacitance_f: 0.5e-12, ..TwinParameters::ideal() };
        let t = BoardTwin::new(BoardGeometry::PAPER, p, 1).unwrap();
        let a = catalogue_object("A").unwrap();
        let rec = t.record_placement(&a, &Placement::new(0.0, 0.0, 0.0), 1, 1);
        assert!(rec.samples[0].iter().all(|r| r.flags == super::super::ldc_codes::FLAG_OVER_RANGE));
    }

    #[test]
    fn seed_fixes_the_board() {
        let a = BoardTwin::new(BoardGeometry::PAPER, TwinParameters::default(), 5).unwrap();
        let b = BoardTwin::new(BoardGeometry::PAPER, TwinParameters::default(), 5).unwrap();
        let c = BoardTwin::new(BoardGeometry::PAPER, TwinParameters::default(), 6).unwrap();
        assert_eq!(a, b);
        assert_ne!(a, c);
        // Edge coils are weaker on average by construction; a corner gets 0.81 of nominal.
        assert!(a.coils.iter().all(|c| c.sensitivity_per_n > 0.0));
    }
}
