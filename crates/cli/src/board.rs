//! `ncasense board ...`: the board twin from the command line: simulate one placement,
//! calibrate by (simulated or recorded) indentation, characterize, list objects.

use crate::args::{Seed, TwinArgs};
use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};
use ncasense::board::calibration::write_records_csv;
use ncasense::board::objects::all_catalogue;
use ncasense::board::report::{
    characterize_twin, fit_rmse_g, indentation_records, paper_calibration, OverloadSweep, PlacementReadout,
};
use ncasense::board::{BoardTwin, Calibration, IndentationProtocol, IndentationRecord, ObjectShape, Placement};
use ncasense::dataset::load::find_object;
use std::path::PathBuf;

/// The indentation settings.
#[derive(Args, Clone, Debug)]
pub struct ProtocolArgs {
    /// Load levels in g, comma-separated (default: 5,10,25,50,100,150,...,600).
    #[arg(long, value_delimiter = ',', conflicts_with = "step", value_parser = crate::args::positive::<f64>(MAX_LOAD_G))]
    pub loads: Option<Vec<f64>>,
    /// Even steps instead: from --min to --max every --step grams.
    #[arg(long, value_parser = crate::args::positive::<f64>(MAX_LOAD_G))]
    pub step: Option<f64>,
    /// Smallest load with --step, g.
    #[arg(long, default_value_t = 5.0, value_parser = crate::args::positive::<f64>(MAX_LOAD_G))]
    pub min: f64,
    /// Largest load with --step, g.
    #[arg(long, default_value_t = 600.0, value_parser = crate::args::positive::<f64>(MAX_LOAD_G))]
    pub max: f64,
    /// Repetitions of the sweep (1..=1000).
    #[arg(long, default_value_t = 3, value_parser = crate::args::count(1, 1000))]
    pub repetitions: usize,
    /// Samples averaged per level (1..=10000).
    #[arg(long, default_value_t = 10, value_parser = crate::args::count(1, 10_000))]
    pub samples: usize,
    #[command(flatten)]
    pub seed: Seed,
}

impl ProtocolArgs {
    fn protocol(&self) -> Result<IndentationProtocol> {
        let base = match (&self.loads, self.step) {
            (Some(l), _) => IndentationProtocol { loads_g: l.clone(), ..IndentationProtocol::paper() },
            (None, Some(s)) => IndentationProtocol::stepped(self.min, self.max, s)?,
            (None, None) => IndentationProtocol::paper(),
        };
        Ok(IndentationProtocol {
            repetitions: self.repetitions,
            samples_per_level: self.samples,
            seed: self.seed.seed,
            ..base
        })
    }
}

/// The heaviest load a flag may ask for, g (100 kg: far past any coil's saturation).
const MAX_LOAD_G: f64 = 100_000.0;

/// The farthest a placement's centre may be from the board centre, mm (1 km).
const MAX_POSITION_MM: f64 = 1_000_000.0;

/// `ncasense board` subcommands.
#[derive(Subcommand, Debug)]
pub enum BoardCommand {
    /// Put one object on the twin and print what each coil reads (a rows x cols table).
    Simulate(SimulateArgs),
    /// Calibrate: run (or read) the indentation procedure, fit a polynomial per coil, save JSON.
    Calibrate(CalibrateArgs),
    /// Characterize: sensitivity, range, crosstalk, RMSE, hysteresis, repeatability.
    Characterize(CharacterizeArgs),
    /// List the catalogue objects (name, area, mass).
    Objects,
}

/// `board simulate`.
#[derive(Args, Debug)]
pub struct SimulateArgs {
    #[command(flatten)]
    twin: TwinArgs,
    /// Object name (catalogue, or one from --objects-file).
    #[arg(long, default_value = "T")]
    object: String,
    /// JSON file of user objects (`{"name","mass_g","outer":[[x,y],...],"holes":[...]}` or an array).
    #[arg(long)]
    objects_file: Option<PathBuf>,
    /// Centre x, mm, within ±1000000 (omit x and y for a random placement).
    #[arg(long, allow_hyphen_values = true, value_parser = crate::args::real::<f64>(-MAX_POSITION_MM, MAX_POSITION_MM))]
    x: Option<f64>,
    /// Centre y, mm, within ±1000000.
    #[arg(long, allow_hyphen_values = true, value_parser = crate::args::real::<f64>(-MAX_POSITION_MM, MAX_POSITION_MM))]
    y: Option<f64>,
    /// Rotation, degrees (a finite number).
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true, value_parser = crate::args::finite_f64)]
    rotation: f64,
    #[command(flatten)]
    seed: Seed,
    /// Samples to average (1..=10000).
    #[arg(long, default_value_t = 50, value_parser = crate::args::count(1, 10_000))]
    samples: usize,
    /// Calibration JSON for the grams (default: calibrate the twin now).
    #[arg(long)]
    calibration: Option<PathBuf>,
    /// Print JSON instead of tables.
    #[arg(long)]
    json: bool,
}

/// Where indentation records come from: the twin pressed with the protocol, or a CSV file.
#[derive(Args, Debug)]
pub struct IndentationArgs {
    #[command(flatten)]
    twin: TwinArgs,
    #[command(flatten)]
    protocol: ProtocolArgs,
    /// Use these recorded indentation records (CSV) instead of simulating.
    #[arg(long)]
    from_records: Option<PathBuf>,
}

impl IndentationArgs {
    /// The records on `twin`: read from `--from-records`, or simulated with the protocol.
    fn records(&self, twin: &BoardTwin) -> Result<Vec<IndentationRecord>> {
        Ok(indentation_records(twin, &self.protocol.protocol()?, self.from_records.as_deref())?)
    }
}

/// `board calibrate`.
#[derive(Args, Debug)]
pub struct CalibrateArgs {
    #[command(flatten)]
    source: IndentationArgs,
    /// Polynomial degree (1 to 6).
    #[arg(long, default_value_t = 2)]
    degree: usize,
    /// Also write the (simulated) records as CSV.
    #[arg(long)]
    records_out: Option<PathBuf>,
    /// Where to write the calibration JSON.
    #[arg(long, default_value = "calibration.json")]
    out: PathBuf,
}

/// `board characterize`.
#[derive(Args, Debug)]
pub struct CharacterizeArgs {
    #[command(flatten)]
    source: IndentationArgs,
    /// Polynomial degree of the fit whose RMSE is reported.
    #[arg(long, default_value_t = 2)]
    degree: usize,
    /// Largest load of the simulated overload sweep that measures the range, g (0: none;
    /// at most 100000).
    #[arg(long, default_value_t = 1400.0, value_parser = crate::args::real::<f64>(0.0, MAX_LOAD_G))]
    overload_g: f64,
    /// Write the Markdown report here (default: print it).
    #[arg(long)]
    markdown: Option<PathBuf>,
    /// Write the JSON report here.
    #[arg(long)]
    json: Option<PathBuf>,
}

fn simulate(a: SimulateArgs) -> Result<()> {
    let healthy = a.twin.twin()?;
    let user = a.objects_file.as_deref().map(ObjectShape::from_json_file).transpose()?.unwrap_or_default();
    let object = find_object(&a.object, &user).context("--object (or give --objects-file)")?;
    let placement = match (a.x, a.y) {
        (Some(x), Some(y)) => Placement::new(x, y, a.rotation),
        (None, None) => Placement::random_seeded(&object, healthy.geometry.extent(), a.seed.seed),
        _ => bail!("give both --x and --y, or neither for a random placement"),
    };
    let calibration = match &a.calibration {
        Some(p) => Calibration::load(p)?,
        None => paper_calibration(&healthy)?,
    };
    let twin = healthy.with_faults(a.twin.build.fault_specs()?)?;
    let readout = PlacementReadout::measure(&twin, &object, &placement, &calibration, a.samples, a.seed.seed)?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&serde_json::to_value(&readout)?)?);
    } else {
        print!("{}", readout.to_tables());
    }
    Ok(())
}

fn calibrate(a: CalibrateArgs) -> Result<()> {
    let twin = a.source.twin.twin()?.with_faults(a.source.twin.build.fault_specs()?)?;
    let recs = a.source.records(&twin)?;
    if let Some(p) = &a.records_out {
        write_records_csv(p, &recs)?;
        println!("wrote {} indentation records to {}", recs.len(), p.display());
    }
    let cal = Calibration::fit(&recs, twin.geometry.rows, twin.geometry.cols, a.degree)?;
    cal.save(&a.out)?;
    let (mean, worst) = fit_rmse_g(&cal);
    println!(
        "fitted {} coils (degree {}) from {} records: fit RMSE mean {mean:.2} g, worst {worst:.2} g; wrote {}",
        cal.coils.len(),
        a.degree,
        recs.len(),
        a.out.display()
    );
    Ok(())
}

fn characterize_cmd(a: CharacterizeArgs) -> Result<()> {
    let twin = a.source.twin.twin()?;
    let recs = a.source.records(&twin)?;
    let (protocol, from_records) = (&a.source.protocol, &a.source.from_records);
    let overload = (from_records.is_none() && a.overload_g > 0.0).then_some(OverloadSweep {
        max_g: a.overload_g,
        samples_per_level: protocol.samples,
        seed: protocol.seed.seed ^ 0x5EED,
    });
    let report = characterize_twin(&twin, &recs, a.degree, overload)?;
    let md = report.to_markdown();
    match &a.markdown {
        Some(p) => {
            std::fs::write(p, &md).with_context(|| format!("writing {}", p.display()))?;
            println!("wrote {}", p.display());
        }
        None => print!("{md}"),
    }
    if let Some(p) = &a.json {
        std::fs::write(p, serde_json::to_string_pretty(&report)?)
            .with_context(|| format!("writing {}", p.display()))?;
        println!("wrote {}", p.display());
    }
    Ok(())
}

/// Run a `board` subcommand.
pub fn run(cmd: BoardCommand) -> Result<()> {
    match cmd {
        BoardCommand::Simulate(a) => simulate(a),
        BoardCommand::Calibrate(a) => calibrate(a),
        BoardCommand::Characterize(a) => characterize_cmd(a),
        BoardCommand::Objects => {
            println!("{:<10} {:>10} {:>9}", "name", "area mm²", "mass g");
            for o in all_catalogue() {
                println!("{:<10} {:>10.1} {:>9.1}", o.name, o.area(), o.mass_g);
            }
            Ok(())
        }
    }
}
