//! A simulated board played out as `ncasense device simulate` does (its flags are
//! [`SimulateSettings`], a clap group under the `clap` feature): the board model (the physics
//! twin or the overlap stand-in), its motion, impairments and wire form, and where the frames
//! go (a pseudo-terminal at the frame rate, or a capture file as fast as possible). Every
//! setting is checked before anything is sent.

use std::io::Write;
use std::path::PathBuf;

use ncasense_board::{BoardError, BoardGeometry, BoardTwin, FaultSpec, ObjectShape, TwinParameters};

use crate::decoder::WireMode;
use crate::link::{LinkError, PtySender};
use crate::playback::{check_settings, motion_for, sender_form, stream_paced, write_capture, PlaybackError};
use crate::simulator::{ImpairmentError, Impairments, Simulator};
use crate::source::{OverlapModel, ReadingSource};
use crate::twin_source::TwinSource;

/// Which board model produces the simulated readings.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum SourceKind {
    /// The physics twin of `ncasense board` (the data sets' model).
    Twin,
    /// The small stand-in overlap model of `device::source` (faster, simpler).
    Overlap,
}

/// How a simulated board is played out.
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "clap", derive(clap::Args))]
pub struct SimulateSettings {
    /// Board model.
    #[cfg_attr(feature = "clap", arg(long, value_enum, default_value_t = SourceKind::Twin))]
    pub source: SourceKind,
    /// JSON file of extra objects the script or walk may name (twin source).
    #[cfg_attr(feature = "clap", arg(long))]
    pub objects: Option<PathBuf>,
    /// A JSON list of placements over time (see the `device::motion` docs); without it the
    /// object of --walk wanders at random.
    #[cfg_attr(feature = "clap", arg(long))]
    pub script: Option<PathBuf>,
    /// Start the script over after its last entry.
    #[cfg_attr(feature = "clap", arg(long = "loop"))]
    pub looped: bool,
    /// The object of the random walk (catalogue name).
    #[cfg_attr(feature = "clap", arg(long, default_value = "A"))]
    pub walk: String,
    /// Typical speed of the random walk, mm/s.
    #[cfg_attr(feature = "clap", arg(long, default_value_t = 30.0))]
    pub walk_speed: f64,
    /// Frames per second.
    #[cfg_attr(feature = "clap", arg(long, default_value_t = 20.0))]
    pub rate: f64,
    /// Stop after this many frames (default: run until stopped).
    #[cfg_attr(feature = "clap", arg(long))]
    pub frames: Option<u64>,
    /// Wire form to send.
    #[cfg_attr(feature = "clap", arg(long, value_enum, default_value_t = WireMode::Binary))]
    pub wire: WireMode,
    /// Standard deviation of the sample noise, in codes (default: the twin's parameters; 40
    /// for the overlap model).
    #[cfg_attr(feature = "clap", arg(long))]
    pub noise: Option<f64>,
    /// Coils that are dead (code 0, watchdog flag), comma-separated row-major indices.
    #[cfg_attr(feature = "clap", arg(long, value_delimiter = ','))]
    pub dead_coils: Vec<usize>,
    /// Chance per channel and frame of a spurious error flag.
    #[cfg_attr(feature = "clap", arg(long, default_value_t = 0.0))]
    pub flag_rate: f64,
    /// Chance per frame of flipped bits on the wire.
    #[cfg_attr(feature = "clap", arg(long, default_value_t = 0.0))]
    pub corrupt_rate: f64,
    /// Chance per frame of random bytes injected before it.
    #[cfg_attr(feature = "clap", arg(long, default_value_t = 0.0))]
    pub garbage_rate: f64,
    /// Chance per frame that it is not sent (the sequence number still advances).
    #[cfg_attr(feature = "clap", arg(long, default_value_t = 0.0))]
    pub drop_rate: f64,
    /// Seed of the board's spread, the noise, the walk and the impairments.
    #[cfg_attr(feature = "clap", arg(long, default_value_t = 1))]
    pub seed: u64,
    /// Print the true placement of each frame as one JSON line on stdout.
    #[cfg_attr(feature = "clap", arg(long))]
    pub truth: bool,
    /// Write the stream to this file as fast as possible instead of a pseudo-terminal.
    #[cfg_attr(feature = "clap", arg(long))]
    pub to_file: Option<PathBuf>,
}

/// The twin board a simulation scans: its geometry, physics, manufacturing seed and faults.
#[derive(Clone, Debug)]
pub struct TwinBoard {
    /// The coil grid.
    pub geometry: BoardGeometry,
    /// The physics (`noise_codes` and `sample_rate_hz` are set from the settings).
    pub params: TwinParameters,
    /// Seed of the manufacturing spread.
    pub twin_seed: u64,
    /// Faulty coils.
    pub faults: Vec<FaultSpec>,
}

/// Why a simulated board cannot be played out.
#[derive(Debug, thiserror::Error)]
pub enum SimulateError {
    /// The overlap model on a board that is not 4 x 4.
    #[error("--source overlap models the paper's 4 x 4 board; use --source twin for --rows {rows} --cols {cols}")]
    OverlapSize {
        /// Rows asked for.
        rows: usize,
        /// Columns asked for.
        cols: usize,
    },
    /// Twin-only options with the overlap model.
    #[error("--fault and --objects need --source twin (use --dead-coils with the overlap model)")]
    OverlapTwinOptions,
    /// A capture file without a frame count.
    #[error("--to-file needs --frames N")]
    ToFileWithoutFrames,
    /// The frame rate, noise, board size, wire form, motion or the output.
    #[error(transparent)]
    Playback(#[from] PlaybackError),
    /// An impairment is out of range.
    #[error(transparent)]
    Impairment(#[from] ImpairmentError),
    /// The twin or its objects.
    #[error(transparent)]
    Board(#[from] BoardError),
    /// The pseudo-terminal cannot be opened.
    #[error(transparent)]
    Link(#[from] LinkError),
    /// Printing the terminal's path or a note failed.
    #[error("writing to standard output: {0}")]
    Output(std::io::Error),
}

impl SimulateSettings {
    /// Play the board out: to the capture file of `to_file`, or to a new pseudo-terminal whose
    /// path is the first line on `out`. Truth lines (with `truth`) go to `out`, notes to
    /// `notes`. `faults` and `objects` need the twin source.
    pub fn run(&self, board: TwinBoard, out: &mut dyn Write, notes: &mut dyn Write) -> Result<(), SimulateError> {
        let (rows, cols) = (board.geometry.rows, board.geometry.cols);
        check_settings(self.rate, self.noise, rows, cols)?;
        match self.source {
            SourceKind::Overlap => {
                if (rows, cols) != (4, 4) {
                    return Err(SimulateError::OverlapSize { rows, cols });
                }
                if !board.faults.is_empty() || self.objects.is_some() {
                    return Err(SimulateError::OverlapTwinOptions);
                }
                self.stream(OverlapModel::paper(self.seed, self.noise.unwrap_or(40.0)), out, notes)
            }
            SourceKind::Twin => {
                let mut params = board.params;
                if let Some(noise) = self.noise {
                    params.noise_codes = noise;
                }
                params.sample_rate_hz = self.rate;
                let twin = BoardTwin::new(board.geometry, params, board.twin_seed)?.with_faults(board.faults)?;
                let extra = match &self.objects {
                    Some(p) => ObjectShape::from_json_file(p)?,
                    None => Vec::new(),
                };
                self.stream(TwinSource::new(&twin, extra, self.seed), out, notes)
            }
        }
    }

    fn stream<S: ReadingSource>(
        &self,
        source: S,
        out: &mut dyn Write,
        notes: &mut dyn Write,
    ) -> Result<(), SimulateError> {
        let impairments = Impairments {
            dead_coils: self.dead_coils.clone(),
            flag_rate: self.flag_rate,
            corrupt_rate: self.corrupt_rate,
            garbage_rate: self.garbage_rate,
            drop_rate: self.drop_rate,
        };
        impairments.validate(source.channels())?;
        let motion = motion_for(&source, self.script.as_deref(), self.looped, &self.walk, self.walk_speed, self.seed)?;
        let wire = sender_form(self.wire)?;
        let mut sim = Simulator::new(source, motion, self.rate, wire, impairments, self.seed);
        if let Some(path) = &self.to_file {
            let Some(frames) = self.frames else { return Err(SimulateError::ToFileWithoutFrames) };
            return Ok(write_capture(&mut sim, path, frames, self.truth.then_some(out))?);
        }
        let mut pty = PtySender::open()?;
        writeln!(out, "{}", pty.path()).and_then(|()| out.flush()).map_err(SimulateError::Output)?;
        writeln!(notes, "simulated board on {} at {} Hz; stop with Ctrl-C", pty.path(), self.rate)
            .map_err(SimulateError::Output)?;
        stream_paced(&mut sim, &mut pty, self.frames, self.truth.then_some(out), notes)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn settings() -> SimulateSettings {
        SimulateSettings {
            source: SourceKind::Twin,
            objects: None,
            script: None,
            looped: false,
            walk: "A".into(),
            walk_speed: 30.0,
            rate: 20.0,
            frames: Some(5),
            wire: WireMode::Binary,
            noise: None,
            dead_coils: vec![],
            flag_rate: 0.0,
            corrupt_rate: 0.0,
            garbage_rate: 0.0,
            drop_rate: 0.0,
            seed: 1,
            truth: true,
            to_file: None,
        }
    }

    fn board(rows: usize, cols: usize) -> TwinBoard {
        let geometry = BoardGeometry { rows, cols, ..BoardGeometry::PAPER };
        TwinBoard { geometry, params: TwinParameters::default(), twin_seed: 0, faults: vec![] }
    }

    fn refused(s: SimulateSettings, b: TwinBoard) -> String {
        s.run(b, &mut Vec::new(), &mut Vec::new()).unwrap_err().to_string()
    }

    #[test]
    fn settings_are_refused_by_flag() {
        let overlap = SimulateSettings { source: SourceKind::Overlap, ..settings() };
        assert!(refused(overlap.clone(), board(2, 8)).starts_with("--source overlap models the paper's 4 x 4"));
        let dead = vec![FaultSpec { coil: 1, fault: ncasense_board::CoilFault::Dead }];
        assert!(refused(overlap, TwinBoard { faults: dead, ..board(4, 4) }).starts_with("--fault and --objects"));
        let dir = ncasense_board::testdir::TestDir::new("simulate-settings");
        let to_file = Some(dir.path().join("capture.bin"));
        let unbounded = SimulateSettings { frames: None, to_file: to_file.clone(), ..settings() };
        assert_eq!(refused(unbounded, board(4, 4)), "--to-file needs --frames N");
        assert!(refused(SimulateSettings { rate: 0.0, ..settings() }, board(4, 4)).contains("frame rate 0"));
        let flags = SimulateSettings { flag_rate: 2.0, to_file: to_file.clone(), ..settings() };
        assert!(matches!(flags.run(board(4, 4), &mut Vec::new(), &mut Vec::new()), Err(SimulateError::Impairment(_))));
        assert!(matches!(
            SimulateSettings { wire: WireMode::Auto, to_file, ..settings() }.run(
                board(4, 4),
                &mut Vec::new(),
                &mut Vec::new()
            ),
            Err(SimulateError::Playback(PlaybackError::SenderWire))
        ));
    }

    #[test]
    fn a_capture_file_holds_the_frames_and_their_truth() {
        let dir = ncasense_board::testdir::TestDir::new("simulate-capture");
        let path = dir.path().join("capture.bin");
        let mut truth = Vec::new();
        let s = SimulateSettings { to_file: Some(path.clone()), ..settings() };
        s.run(board(4, 4), &mut truth, &mut Vec::new()).unwrap();
        assert_eq!(String::from_utf8(truth).unwrap().lines().count(), 5, "one truth line per frame");
        let capture = crate::capture::DecodedCapture::read(&path, WireMode::Auto).unwrap();
        assert_eq!(capture.frames.len(), 5);
    }
}
