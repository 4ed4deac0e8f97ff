//! From frames to the readings a model was trained on.
//!
//! [`ReadingPipeline`] follows the data-set conventions of [`ncasense_board`]: a reading starts
//! as the baseline-relative code `baseline - code` (positive under load; the baseline is the
//! mean of the first frames, taken with the board empty), then is either divided by a fixed
//! number of codes per unit (*uncalibrated*) or mapped through each coil's fitted curve to
//! grams (*calibrated*). A channel whose frame carries error flags reads 0, the paper's model of
//! a faulty sensor, and is counted.

use ldc1614::ChannelReading;

/// Maps one coil's baseline-relative code to grams.
pub trait CoilCurve {
    /// Grams on coil `coil` for a baseline-relative code `delta`.
    fn grams(&self, coil: usize, delta: f64) -> f64;
    /// Coils the curve covers.
    fn coils(&self) -> usize;
}

impl CoilCurve for ncasense_board::Calibration {
    fn grams(&self, coil: usize, delta: f64) -> f64 {
        ncasense_board::Calibration::grams(self, coil, delta)
    }
    fn coils(&self) -> usize {
        self.coils.len()
    }
}

/// From frames to model readings; see the module docs.
pub struct ReadingPipeline {
    channels: usize,
    codes_per_unit: f64,
    curve: Option<Box<dyn CoilCurve + Send>>,
    threshold: Option<f64>,
    baseline_frames: usize,
    sum: Vec<f64>,
    counted: Vec<usize>,
    seen: usize,
    baseline: Option<Vec<f64>>,
    flagged: u64,
}

/// One frame's readings, in both of the data sets' kinds.
#[derive(Clone, Debug, PartialEq)]
pub struct FrameReadings {
    /// What the agents get: calibrated when a curve is set, else uncalibrated; below the
    /// threshold set to 0.
    pub agents: Vec<f32>,
    /// `(baseline - code) / codes_per_unit` (0 for flagged channels).
    pub uncalibrated: Vec<f32>,
    /// Grams through the curve (0 for flagged channels), when a curve is set.
    pub calibrated: Option<Vec<f32>>,
    /// Which channels carried error flags.
    pub flagged: Vec<bool>,
}

/// The outcome of one frame through the pipeline.
#[derive(Clone, Debug, PartialEq)]
pub enum Processed {
    /// Still averaging the baseline: `seen` of `needed` frames.
    Baseline {
        /// Frames averaged so far.
        seen: usize,
        /// Frames needed.
        needed: usize,
    },
    /// Readings for the agents.
    Readings(FrameReadings),
}

impl ReadingPipeline {
    /// A pipeline for `channels` channels that averages `baseline_frames` frames (at least 1)
    /// before producing readings. Uncalibrated readings divide by `codes_per_unit`; with a
    /// `curve` the agents get grams. Agent readings below `threshold` are set to 0.
    pub fn new(
        channels: usize,
        codes_per_unit: f64,
        curve: Option<Box<dyn CoilCurve + Send>>,
        baseline_frames: usize,
        threshold: Option<f64>,
    ) -> Self {
        ReadingPipeline {
            channels,
            codes_per_unit,
            curve,
            threshold,
            baseline_frames: baseline_frames.max(1),
            sum: vec![0.0; channels],
            counted: vec![0; channels],
            seen: 0,
            baseline: None,
            flagged: 0,
        }
    }

    /// Frames averaged for a baseline before readings flow.
    pub fn baseline_needed(&self) -> usize {
        self.baseline_frames
    }

    /// Whether the agents get calibrated readings.
    pub fn is_calibrated(&self) -> bool {
        self.curve.is_some()
    }

    /// Start a new baseline (the board must be empty for the next frames).
    pub fn rezero(&mut self) {
        self.sum.iter_mut().for_each(|s| *s = 0.0);
        self.counted.iter_mut().for_each(|c| *c = 0);
        self.seen = 0;
        self.baseline = None;
    }

    /// The baseline in use, once taken.
    pub fn baseline(&self) -> Option<&[f64]> {
        self.baseline.as_deref()
    }

    /// Channel readings with error flags so far.
    pub fn flagged(&self) -> u64 {
        self.flagged
    }

    /// Process one frame's channels (`channels` long; the caller checks the count).
    pub fn process(&mut self, readings: &[ChannelReading]) -> Processed {
        let flagged: Vec<bool> = readings.iter().map(|r| !r.flags.is_empty()).collect();
        self.flagged += flagged.iter().filter(|&&f| f).count() as u64;
        let Some(baseline) = &self.baseline else {
            // Flagged channels do not enter the baseline; a coil flagged throughout keeps 0.
            for (k, r) in readings.iter().enumerate().take(self.channels) {
                if !flagged[k] {
                    self.sum[k] += r.code as f64;
                    self.counted[k] += 1;
                }
            }
            self.seen += 1;
            if self.seen >= self.baseline_frames {
                self.baseline = Some(self.sum.iter().zip(&self.counted).map(|(s, &c)| s / c.max(1) as f64).collect());
            }
            return Processed::Baseline { seen: self.seen, needed: self.baseline_frames };
        };
        let delta = |k: usize| baseline[k] - readings[k].code as f64;
        let uncalibrated: Vec<f32> = (0..self.channels)
            .map(|k| if flagged[k] { 0.0 } else { (delta(k) / self.codes_per_unit) as f32 })
            .collect();
        let calibrated: Option<Vec<f32>> = self.curve.as_ref().map(|curve| {
            (0..self.channels).map(|k| if flagged[k] { 0.0 } else { curve.grams(k, delta(k)) as f32 }).collect()
        });
        let agents = calibrated
            .as_ref()
            .unwrap_or(&uncalibrated)
            .iter()
            .map(|&v| match self.threshold {
                Some(t) if (v as f64) < t => 0.0,
                _ => v,
            })
            .collect();
        Processed::Readings(FrameReadings { agents, uncalibrated, calibrated, flagged })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ldc1614::ErrorFlags;

    fn reading(code: u32) -> ChannelReading {
        ChannelReading { code, flags: ErrorFlags::NONE }
    }

    struct Doubling;
    impl CoilCurve for Doubling {
        fn grams(&self, coil: usize, delta: f64) -> f64 {
            2.0 * delta + coil as f64
        }
        fn coils(&self) -> usize {
            2
        }
    }

    #[test]
    fn baseline_then_scaled_readings_with_flags_zeroed() {
        let agents = |p: Processed| match p {
            Processed::Readings(r) => r,
            other => panic!("{other:?}"),
        };
        let mut p = ReadingPipeline::new(2, 10.0, None, 2, None);
        assert_eq!(p.process(&[reading(1000), reading(2000)]), Processed::Baseline { seen: 1, needed: 2 });
        p.process(&[reading(1010), reading(2010)]);
        assert_eq!(p.baseline(), Some(&[1005.0, 2005.0][..]));
        let r = agents(p.process(&[reading(905), reading(2005)]));
        assert_eq!((r.agents, r.uncalibrated, r.calibrated), (vec![10.0, 0.0], vec![10.0, 0.0], None));
        let flagged = ChannelReading { code: 5, flags: ErrorFlags::WATCHDOG };
        let r = agents(p.process(&[flagged, reading(1905)]));
        assert_eq!((r.agents, r.flagged), (vec![0.0, 10.0], vec![true, false]));
        assert_eq!(p.flagged(), 1);
        p.rezero();
        assert!(p.baseline().is_none());

        let mut p = ReadingPipeline::new(2, 10.0, Some(Box::new(Doubling)), 1, Some(25.0));
        assert!(p.is_calibrated());
        p.process(&[reading(100), reading(100)]);
        let r = agents(p.process(&[reading(90), reading(80)]));
        assert_eq!(r.agents, vec![0.0, 41.0]);
        assert_eq!(r.uncalibrated, vec![1.0, 2.0]);
        assert_eq!(r.calibrated, Some(vec![20.0, 41.0]));
    }
}
