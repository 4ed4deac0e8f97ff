//! `ncasense board ...`: the board twin from the command line: simulate one placement,
//! calibrate by (simulated or recorded) indentation, characterize, list objects.

use crate::args::{Seed, TwinArgs};
use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};
use ncasense::board::calibration::{read_records_csv, simulate_indentation, write_records_csv};
use ncasense::board::ldc_codes::flag_names;
use ncasense::board::objects::all_catalogue;
use ncasense::board::{characterize, BoardTwin, Calibration, IndentationProtocol, ObjectShape, Placement};
use ncasense::dataset::load::find_object;
use std::path::PathBuf;

/// The indentation settings.
#[derive(Args, Clone, Debug)]
pub struct ProtocolArgs {
    /// Load levels in g, comma-separated (default: 5,10,25,50,100,150,...,600).
    #[arg(long, value_delimiter = ',', conflicts_with = "step")]
    pub loads: Option<Vec<f64>>,
    /// Even steps instead: from --min to --max every --step grams.
    #[arg(long)]
    pub step: Option<f64>,
    /// Smallest load with --step, g.
    #[arg(long, default_value_t = 5.0)]
    pub min: f64,
    /// Largest load with --step, g.
    #[arg(long, default_value_t = 600.0)]
    pub max: f64,
    /// Repetitions of the sweep.
    #[arg(long, default_value_t = 3)]
    pub repetitions: usize,
    /// Samples averaged per level.
    #[arg(long, default_value_t = 10)]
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
    /// Centre x, mm (omit x and y for a random placement).
    #[arg(long, allow_hyphen_values = true)]
    x: Option<f64>,
    /// Centre y, mm.
    #[arg(long, allow_hyphen_values = true)]
    y: Option<f64>,
    /// Rotation, degrees.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    rotation: f64,
    #[command(flatten)]
    seed: Seed,
    /// Samples to average.
    #[arg(long, default_value_t = 50)]
    samples: usize,
    /// Calibration JSON for the grams (default: calibrate the twin now).
    #[arg(long)]
    calibration: Option<PathBuf>,
    /// Print JSON instead of tables.
    #[arg(long)]
    json: bool,
}

/// `board calibrate`.
#[derive(Args, Debug)]
pub struct CalibrateArgs {
    #[command(flatten)]
    twin: TwinArgs,
    #[command(flatten)]
    protocol: ProtocolArgs,
    /// Polynomial degree (1 to 6).
    #[arg(long, default_value_t = 2)]
    degree: usize,
    /// Fit to these recorded indentation records (CSV) instead of simulating.
    #[arg(long)]
    from_records: Option<PathBuf>,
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
    twin: TwinArgs,
    #[command(flatten)]
    protocol: ProtocolArgs,
    /// Polynomial degree of the fit whose RMSE is reported.
    #[arg(long, default_value_t = 2)]
    degree: usize,
    /// Use these recorded indentation records (CSV) instead of simulating.
    #[arg(long)]
    from_records: Option<PathBuf>,
    /// Largest load of the simulated overload sweep that measures the range, g (0: none).
    #[arg(long, default_value_t = 1400.0)]
    overload_g: f64,
    /// Write the Markdown report here (default: print it).
    #[arg(long)]
    markdown: Option<PathBuf>,
    /// Write the JSON report here.
    #[arg(long)]
    json: Option<PathBuf>,
}

fn table(rows: usize, cols: usize, values: &[String]) -> String {
    let w = values.iter().map(|v| v.len()).max().unwrap_or(1).max(6);
    let mut s = String::new();
    // Print the highest row first so the table looks like the board seen from above (y up).
    for r in (0..rows).rev() {
        let line: Vec<String> = (0..cols).map(|c| format!("{:>w$}", values[r * cols + c])).collect();
        s.push_str(&format!("  row {r}: {}\n", line.join(" ")));
    }
    s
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
    if a.samples == 0 {
        bail!("--samples must be at least 1");
    }
    let calibration = match &a.calibration {
        Some(p) => Calibration::load(p)?,
        None => {
            let recs = simulate_indentation(&healthy, &IndentationProtocol::paper())?;
            Calibration::fit(&recs, healthy.geometry.rows, healthy.geometry.cols, 2)?
        }
    };
    if calibration.coils.len() != healthy.geometry.coils() {
        bail!("the calibration has {} coils, the board {}", calibration.coils.len(), healthy.geometry.coils());
    }
    let twin = healthy.with_faults(a.twin.build.fault_specs()?)?;
    let loads = twin.coil_loads(&object, &placement);
    let rec = twin.record_placement(&object, &placement, a.samples, a.seed.seed);
    let n = twin.geometry.coils();
    let mean = |f: &dyn Fn(&[ncasense::board::LdcReading], usize) -> f64| -> Vec<f64> {
        (0..n).map(|k| rec.samples.iter().map(|s| f(s, k)).sum::<f64>() / rec.samples.len() as f64).collect()
    };
    let codes = mean(&|s, k| s[k].code as f64);
    let grams = mean(&|s, k| calibration.apply(s, &rec.baseline)[k] as f64);
    let unit = twin.params.uncalibrated_codes_per_unit;
    let unc: Vec<f64> = (0..n).map(|k| (rec.baseline[k] - codes[k]) / unit).collect();
    let flags: Vec<u8> = (0..n).map(|k| rec.samples.iter().fold(0, |f, s| f | s[k].flags)).collect();
    let centre = object.placed(&placement).centroid();
    if a.json {
        let v = serde_json::json!({
            "object": object.name, "placement": placement, "centre_mm": centre,
            "load_n": loads, "mean_code": codes, "baseline_code": rec.baseline,
            "uncalibrated": unc, "calibrated_g": grams, "flags": flags,
        });
        println!("{}", serde_json::to_string_pretty(&v)?);
        return Ok(());
    }
    let (r, c) = (twin.geometry.rows, twin.geometry.cols);
    println!(
        "object {} ({} g, {:.0} mm²) at ({:.2}, {:.2}) mm, rotated {:.1}°; true centre ({:.2}, {:.2}) mm; mean of {} samples\n",
        object.name,
        object.mass_g,
        object.area(),
        placement.x_mm,
        placement.y_mm,
        placement.rotation_deg,
        centre[0],
        centre[1],
        a.samples
    );
    let fmt = |v: &[f64], p: usize| v.iter().map(|x| format!("{x:.p$}")).collect::<Vec<_>>();
    println!("sensed load (N):\n{}", table(r, c, &fmt(&loads, 3)));
    println!("calibrated (g):\n{}", table(r, c, &fmt(&grams, 1)));
    println!("uncalibrated (baseline - code) / {unit}:\n{}", table(r, c, &fmt(&unc, 1)));
    println!("mean raw code:\n{}", table(r, c, &fmt(&codes, 0)));
    if flags.iter().any(|f| *f != 0) {
        let names: Vec<String> = flags.iter().map(|f| if *f == 0 { "-".into() } else { flag_names(*f) }).collect();
        println!("error flags:\n{}", table(r, c, &names));
    }
    Ok(())
}

fn records(
    twin: &BoardTwin,
    protocol: &ProtocolArgs,
    from: &Option<PathBuf>,
) -> Result<Vec<ncasense::board::IndentationRecord>> {
    Ok(match from {
        Some(p) => read_records_csv(p, twin.geometry.coils())?,
        None => simulate_indentation(twin, &protocol.protocol()?)?,
    })
}

fn calibrate(a: CalibrateArgs) -> Result<()> {
    let twin = a.twin.twin()?.with_faults(a.twin.build.fault_specs()?)?;
    let recs = records(&twin, &a.protocol, &a.from_records)?;
    if let Some(p) = &a.records_out {
        write_records_csv(p, &recs)?;
        println!("wrote {} indentation records to {}", recs.len(), p.display());
    }
    let cal = Calibration::fit(&recs, twin.geometry.rows, twin.geometry.cols, a.degree)?;
    cal.save(&a.out)?;
    let worst = cal.coils.iter().map(|c| c.rmse_g).fold(0.0, f64::max);
    let mean = cal.coils.iter().map(|c| c.rmse_g).sum::<f64>() / cal.coils.len() as f64;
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
    let twin = a.twin.twin()?;
    let recs = records(&twin, &a.protocol, &a.from_records)?;
    let cal = Calibration::fit(&recs, twin.geometry.rows, twin.geometry.cols, a.degree)?;
    let over = if a.from_records.is_none() && a.overload_g > 0.0 {
        let p = IndentationProtocol {
            repetitions: 1,
            unloading: false,
            samples_per_level: a.protocol.samples,
            seed: a.protocol.seed.seed ^ 0x5EED,
            ..IndentationProtocol::stepped(25.0, a.overload_g, 25.0)?
        };
        Some(simulate_indentation(&twin, &p)?)
    } else {
        None
    };
    let g = twin.geometry;
    let report = characterize(&recs, over.as_deref(), &cal, |k| g.edge_neighbours(k), twin.params.gravity);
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
