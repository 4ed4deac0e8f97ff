//! The simulated board's micro-controller: at each tick it scans a [`ReadingSource`] with the
//! scene a [`Motion`] gives, numbers and stamps the frame, and writes it in the wire form, with
//! optional faults on the channels and damage on the wire (to exercise receivers).

use ldc1614::{ChannelReading, ErrorFlags};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::motion::Motion;
use super::protocol::{encode_csv_line, encode_frame, Frame};
use super::source::{PlacedObject, ReadingSource};

/// The two wire forms a sender can write.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WireForm {
    /// COBS-stuffed binary frames.
    Binary,
    /// CSV lines.
    Csv,
}

/// Faults and wire damage, each a probability per frame (0 = never).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Impairments {
    /// Row-major coils that never oscillate: code 0 with the watchdog flag.
    pub dead_coils: Vec<usize>,
    /// Chance per channel and frame of a spurious error flag (UR, OR or AE).
    pub flag_rate: f64,
    /// Chance per frame that a few bits of the frame are flipped on the wire.
    pub corrupt_rate: f64,
    /// Chance per frame that random bytes are sent before it.
    pub garbage_rate: f64,
    /// Chance per frame that it is not sent at all (the sequence number still advances).
    pub drop_rate: f64,
}

/// Which impairment is out of range, and what the range is.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum ImpairmentError {
    /// A probability outside 0..=1.
    #[error("{name} {rate}: accepted range is 0..=1")]
    Rate {
        /// Which rate ("flag rate", "drop rate", ...).
        name: &'static str,
        /// Its value.
        rate: f64,
    },
    /// A dead coil past the board's coils.
    #[error("dead coil {coil}: accepted range is 0..={}", channels.saturating_sub(1))]
    DeadCoil {
        /// The coil index given.
        coil: usize,
        /// Coils of the board.
        channels: usize,
    },
}

impl Impairments {
    /// Check the probabilities (0..=1) and coil indices (< `channels`).
    pub fn validate(&self, channels: usize) -> Result<(), ImpairmentError> {
        for (name, p) in [
            ("flag rate", self.flag_rate),
            ("corrupt rate", self.corrupt_rate),
            ("garbage rate", self.garbage_rate),
            ("drop rate", self.drop_rate),
        ] {
            if !(0.0..=1.0).contains(&p) {
                return Err(ImpairmentError::Rate { name, rate: p });
            }
        }
        if let Some(&c) = self.dead_coils.iter().find(|&&c| c >= channels) {
            return Err(ImpairmentError::DeadCoil { coil: c, channels });
        }
        Ok(())
    }
}

/// One tick's output.
#[derive(Clone, Debug, PartialEq)]
pub struct Tick {
    /// The frame as scanned (before wire damage).
    pub frame: Frame,
    /// What lay on the board.
    pub truth: Option<PlacedObject>,
    /// The bytes to send (empty when the frame was dropped).
    pub bytes: Vec<u8>,
    /// Whether the bytes were deliberately damaged.
    pub damaged: bool,
}

/// The simulated micro-controller.
pub struct Simulator<S> {
    source: S,
    motion: Motion,
    rate_hz: f64,
    wire: WireForm,
    impairments: Impairments,
    sequence: u32,
    rng: ChaCha8Rng,
}

impl<S: ReadingSource> Simulator<S> {
    /// A simulator scanning at `rate_hz`.
    pub fn new(source: S, motion: Motion, rate_hz: f64, wire: WireForm, impairments: Impairments, seed: u64) -> Self {
        Simulator { source, motion, rate_hz, wire, impairments, sequence: 0, rng: ChaCha8Rng::seed_from_u64(seed) }
    }

    /// Frames per second.
    pub fn rate_hz(&self) -> f64 {
        self.rate_hz
    }

    /// The source.
    pub fn source(&self) -> &S {
        &self.source
    }

    /// Scan, frame and encode the next tick.
    pub fn tick(&mut self) -> Tick {
        let seq = self.sequence;
        self.sequence = self.sequence.wrapping_add(1);
        let dt = 1.0 / self.rate_hz;
        let t = seq as f64 * dt;
        let truth = self.motion.scene(t, dt);
        let mut channels = self.source.scan(truth.as_ref());
        self.impair_channels(&mut channels);
        let frame = Frame { sequence: seq, timestamp_us: (t * 1e6) as u64 as u32, channels };
        let imp = &self.impairments;
        if imp.drop_rate > 0.0 && self.rng.gen_bool(imp.drop_rate) {
            return Tick { frame, truth, bytes: Vec::new(), damaged: true };
        }
        let mut bytes = Vec::new();
        let mut damaged = false;
        if imp.garbage_rate > 0.0 && self.rng.gen_bool(imp.garbage_rate) {
            let n = self.rng.gen_range(1..40);
            bytes.extend((0..n).map(|_| self.rng.gen::<u8>()));
            damaged = true;
        }
        let start = bytes.len();
        match self.wire {
            WireForm::Binary => encode_frame(&frame, &mut bytes).expect("the source gives 1..=255 channels"),
            WireForm::Csv => bytes.extend_from_slice(encode_csv_line(&frame).as_bytes()),
        }
        if imp.corrupt_rate > 0.0 && self.rng.gen_bool(imp.corrupt_rate) {
            // Flip bits inside the frame body (never its final delimiter).
            let body = start..bytes.len() - 1;
            for _ in 0..self.rng.gen_range(1..4) {
                let i = self.rng.gen_range(body.clone());
                bytes[i] ^= 1 << self.rng.gen_range(0..8);
            }
            damaged = true;
        }
        Tick { frame, truth, bytes, damaged }
    }

    fn impair_channels(&mut self, channels: &mut [ChannelReading]) {
        for &c in &self.impairments.dead_coils {
            channels[c] = ChannelReading { code: 0, flags: ErrorFlags::WATCHDOG };
        }
        if self.impairments.flag_rate > 0.0 {
            for ch in channels.iter_mut() {
                if self.rng.gen_bool(self.impairments.flag_rate) {
                    let f = [ErrorFlags::UNDER_RANGE, ErrorFlags::OVER_RANGE, ErrorFlags::AMPLITUDE]
                        [self.rng.gen_range(0..3)];
                    ch.flags = ch.flags.union(f);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::motion::MotionScript;
    use crate::source::OverlapModel;
    use crate::{FrameDecoder, WireMode};

    fn script() -> Motion {
        let s = MotionScript::from_json_str(r#"[{"t": 0, "object": "A", "x": 18.75, "y": 18.75}]"#, "s", |_| true);
        Motion::Script(s.unwrap())
    }

    #[test]
    fn clean_stream_decodes_to_the_scanned_frames() {
        for (form, mode) in [(WireForm::Binary, WireMode::Binary), (WireForm::Csv, WireMode::Csv)] {
            let mut sim = Simulator::new(OverlapModel::paper(1, 30.0), script(), 20.0, form, Impairments::default(), 1);
            let mut dec = FrameDecoder::new(mode).expect_channels(16);
            for i in 0..30u32 {
                let tick = sim.tick();
                assert_eq!(tick.frame.sequence, i);
                assert_eq!(tick.frame.timestamp_us, i * 50_000);
                assert_eq!(dec.decode(&tick.bytes), vec![tick.frame.clone()]);
                assert_eq!(tick.truth.as_ref().unwrap().object, "A");
            }
        }
    }

    #[test]
    fn impairments_are_counted_by_the_decoder() {
        let imp =
            Impairments { dead_coils: vec![3], flag_rate: 0.05, corrupt_rate: 0.1, garbage_rate: 0.1, drop_rate: 0.05 };
        assert!(imp.validate(16).is_ok());
        let mut sim = Simulator::new(OverlapModel::paper(1, 30.0), script(), 20.0, WireForm::Binary, imp, 9);
        let mut dec = FrameDecoder::new(WireMode::Auto);
        let (mut clean, mut got) = (0, 0);
        for _ in 0..400 {
            let tick = sim.tick();
            clean += usize::from(!tick.damaged);
            for f in dec.decode(&tick.bytes) {
                got += 1;
                assert_eq!(f.channels[3].code, 0);
                assert!(f.channels[3].flags.contains(ErrorFlags::WATCHDOG));
            }
        }
        let s = dec.stats();
        assert!(got >= clean, "{got} < {clean}");
        assert!(s.crc_errors + s.malformed > 20 && s.frames_missed > 10, "{s:?}");
        assert!(Impairments { drop_rate: 1.5, ..Default::default() }.validate(16).is_err());
        assert_eq!(
            Impairments { dead_coils: vec![16], ..Default::default() }.validate(16).unwrap_err().to_string(),
            "dead coil 16: accepted range is 0..=15"
        );
    }
}
