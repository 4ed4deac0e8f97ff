//! Option groups that several commands share (flattened into each with `#[command(flatten)]`),
//! so that one flag name has one meaning: the board size, the twin, a data set's readings, the
//! seed.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use clap::builder::RangedU64ValueParser;
use clap::Args;
use ncasense::board::{BoardGeometry, BoardTwin, CoilFault, FaultSpec, TwinParameters};
use ncasense::dataset::ReadingKind;

/// `--rows`, `--cols`: the board's coil grid (the paper's pitch, 37.5 mm).
#[derive(Args, Clone, Copy, Debug)]
pub struct BoardSize {
    /// Coil rows (rows * cols at most 4194304, MAX_BOARD_CELLS).
    #[arg(long, default_value_t = 4, value_parser = board_side)]
    pub rows: usize,
    /// Coil columns.
    #[arg(long, default_value_t = 4, value_parser = board_side)]
    pub cols: usize,
}

impl BoardSize {
    /// The geometry: this grid at the paper's pitch and coil size.
    pub fn geometry(&self) -> BoardGeometry {
        BoardGeometry { rows: self.rows, cols: self.cols, ..BoardGeometry::PAPER }
    }
}

/// `--seed`: the seed of every random choice of a command (default 0).
#[derive(Args, Clone, Copy, Debug)]
pub struct Seed {
    /// Seed of every random choice (placements, shuffles, step counts, fire masks).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

/// `--readings`, `--threshold`: which readings of a data-set folder a model sees.
#[derive(Args, Clone, Copy, Debug)]
pub struct ReadingsArgs {
    /// Which readings of the data set feed the model.
    #[arg(long, visible_alias = "reading", value_enum, default_value = "calibrated")]
    pub readings: ReadingKind,
    /// Readings below this value are set to 0 (the kit's 25 g / 40 g copies; as for a model
    /// trained on thresholded data); a finite number.
    #[arg(long, value_parser = finite_f32)]
    pub threshold: Option<f32>,
}

impl ReadingsArgs {
    /// The data set's reading kind.
    pub fn kind(&self) -> ReadingKind {
        self.readings
    }
}

/// The twin's build: board size, parameters and faults (its seed is the command's).
#[derive(Args, Clone, Debug)]
pub struct TwinBuild {
    #[command(flatten)]
    pub board: BoardSize,
    /// JSON file of twin parameters (any subset of the `TwinParameters` fields).
    #[arg(long)]
    pub params: Option<PathBuf>,
    /// Faulty coil: `K:dead`, `K:stuck=CODE` or `K:flags=HEX` (repeatable).
    #[arg(long = "fault")]
    pub faults: Vec<String>,
}

impl TwinBuild {
    /// The parameters (defaults, or the file's).
    pub fn parameters(&self) -> Result<TwinParameters> {
        let Some(p) = &self.params else { return Ok(TwinParameters::default()) };
        Ok(TwinParameters::from_json_file(p)?)
    }

    /// The faults.
    pub fn fault_specs(&self) -> Result<Vec<FaultSpec>> {
        self.faults.iter().map(|f| parse_fault(f)).collect()
    }
}

/// The twin every board command builds: `--twin-seed` and its build.
#[derive(Args, Clone, Debug)]
pub struct TwinArgs {
    /// Seed of the twin's manufacturing spread.
    #[arg(long, default_value_t = 0)]
    pub twin_seed: u64,
    #[command(flatten)]
    pub build: TwinBuild,
}

impl TwinArgs {
    /// The healthy twin.
    pub fn twin(&self) -> Result<BoardTwin> {
        Ok(BoardTwin::new(self.build.board.geometry(), self.build.parameters()?, self.twin_seed)?)
    }
}

/// A number flag: parsed as `T`, finite (as `T`: `1e39` is not a finite f32) and inside
/// `accepted` (described as `range` in the refusal, which clap prefixes with the flag and value).
fn number<T: std::str::FromStr + Into<f64> + Copy>(
    s: &str,
    accepted: impl Fn(f64) -> bool,
    range: &str,
) -> Result<T, String> {
    let v: T = s.trim().parse().map_err(|_| format!("{s:?} is not a number"))?;
    match v.into() {
        x if x.is_finite() && accepted(x) => Ok(v),
        _ => Err(format!("{s}: accepted: {range}")),
    }
}

/// A flag's value that must be a finite number (not NaN, not infinite).
pub(crate) fn finite_f32(s: &str) -> Result<f32, String> {
    number(s, |_| true, "a finite number")
}

/// [`finite_f32`] for `f64` flags.
pub(crate) fn finite_f64(s: &str) -> Result<f64, String> {
    number(s, |_| true, "a finite number")
}

/// A flag that is a finite number in `min..=max`.
pub(crate) fn real<T>(min: f64, max: f64) -> impl Fn(&str) -> Result<T, String> + Clone + Send + Sync + 'static
where
    T: std::str::FromStr + Into<f64> + Copy + Send + Sync + 'static,
{
    move |s| number(s, |x| (min..=max).contains(&x), &format!("a finite number in {min}..={max}"))
}

/// A flag that is a finite number with `0 < value <= max` (a size, a rate, a tolerance).
pub(crate) fn positive<T>(max: f64) -> impl Fn(&str) -> Result<T, String> + Clone + Send + Sync + 'static
where
    T: std::str::FromStr + Into<f64> + Copy + Send + Sync + 'static,
{
    move |s| number(s, |x| x > 0.0 && x <= max, &format!("a finite number with 0 < value <= {max}"))
}

/// A fraction strictly between 0 and 1 (a split's test side).
pub(crate) fn open_fraction(s: &str) -> Result<f64, String> {
    number(s, |x| x > 0.0 && x < 1.0, "a number with 0 < value < 1")
}

/// A count or size flag in `min..=max` (clap's refusal names the flag, the value and the range).
pub(crate) fn count(min: u64, max: u64) -> RangedU64ValueParser<usize> {
    RangedU64ValueParser::new().range(min..=max)
}

/// A finite number greater than 0 (a rate, a pitch, a size).
pub(crate) fn positive_f32(s: &str) -> Result<f32, String> {
    number(s, |x| x > 0.0, "a finite number > 0")
}

/// A fire rate: `0 < rate <= 1` (0 would never update a cell).
pub(crate) fn fire_rate(s: &str) -> Result<f32, String> {
    match s.trim().parse::<f32>() {
        Ok(v) if v > 0.0 && v <= 1.0 => Ok(v),
        _ => Err(format!("fire rate {s}: accepted range is 0 < rate <= 1")),
    }
}

/// A whole number in `min..=max`, the range named in the refusal (for sizes with a limit).
pub(crate) fn bounded_usize(s: &str, min: usize, max: usize, limit: &str) -> Result<usize, String> {
    let v: usize = s.trim().parse().map_err(|_| format!("{s:?} is not a whole number"))?;
    if (min..=max).contains(&v) {
        Ok(v)
    } else {
        Err(format!("{v}: accepted range is {min}..={max} ({limit})"))
    }
}

/// Board rows or columns: `1..=MAX_BOARD_CELLS` (their product is checked where the board is
/// built).
pub(crate) fn board_side(s: &str) -> Result<usize, String> {
    bounded_usize(s, 1, ncasense::model::MAX_BOARD_CELLS, "rows * cols <= MAX_BOARD_CELLS = 4194304")
}

/// NCA steps per run: `1..=MAX_STEPS`.
pub(crate) fn nca_steps(s: &str) -> Result<usize, String> {
    let max = ncasense::model::io::metadata::MAX_STEPS;
    bounded_usize(s, 1, max, "MAX_STEPS")
}

/// Parse `K:dead`, `K:stuck=CODE`, `K:flags=HEX`.
pub fn parse_fault(s: &str) -> Result<FaultSpec> {
    let (k, what) =
        s.split_once(':').with_context(|| format!("fault {s:?}: expected COIL:dead|stuck=CODE|flags=HEX"))?;
    let coil: usize = k.parse().with_context(|| format!("fault {s:?}: coil {k:?} is not a number"))?;
    let fault = match what.split_once('=') {
        None if what == "dead" => CoilFault::Dead,
        Some(("stuck", c)) => CoilFault::Stuck { code: c.parse().with_context(|| format!("fault {s:?}: bad code"))? },
        Some(("flags", f)) => {
            CoilFault::ErrorFlags { flags: u8::from_str_radix(f, 16).with_context(|| format!("fault {s:?}: bad hex"))? }
        }
        _ => bail!("fault {s:?}: expected COIL:dead, COIL:stuck=CODE or COIL:flags=HEX"),
    };
    Ok(FaultSpec { coil, fault })
}

/// Write `text` to `out`, or to standard output where a closed pipe (`| head`) ends quietly.
pub fn write_output(out: Option<&std::path::Path>, text: &str) -> Result<()> {
    use std::io::Write;
    if let Some(path) = out {
        return std::fs::write(path, text).with_context(|| format!("writing {}", path.display()));
    }
    match std::io::stdout().lock().write_all(text.as_bytes()) {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        other => Ok(other.context("writing to standard output")?),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numeric_flags_name_their_range() {
        assert_eq!(finite_f32("2.5"), Ok(2.5));
        assert!(finite_f32("NaN").unwrap_err().contains("finite"));
        assert!(finite_f64("inf").is_err());
        assert!(fire_rate("0").unwrap_err().contains("0 < rate <= 1"));
        assert_eq!(fire_rate("1"), Ok(1.0));
        assert!(positive_f32("-1").is_err());
        assert!(board_side("0").is_err());
        assert_eq!(real::<f64>(0.0, 1.0)("1"), Ok(1.0));
        assert!(real::<f64>(0.0, 1.0)("1.5").unwrap_err().contains("0..=1"));
        assert!(real::<f32>(0.0, 1e40)("1e39").is_err(), "finite as f32");
        assert!(positive::<f64>(10.0)("0").unwrap_err().contains("0 < value <= 10"));
        assert_eq!(positive::<f64>(10.0)("10"), Ok(10.0));
        assert!(board_side("1152921504606846977").unwrap_err().contains("4194304"));
        assert!(nca_steps("10000000").unwrap_err().contains("MAX_STEPS"));
    }

    #[test]
    fn faults_parse() {
        assert_eq!(parse_fault("3:dead").unwrap(), FaultSpec { coil: 3, fault: CoilFault::Dead });
        assert_eq!(parse_fault("1:stuck=77").unwrap().fault, CoilFault::Stuck { code: 77 });
        assert_eq!(parse_fault("2:flags=a").unwrap().fault, CoilFault::ErrorFlags { flags: 10 });
        assert!(parse_fault("x:dead").is_err());
        assert!(parse_fault("1:melted").is_err());
    }
}
