//! The training-protocol study (`ncasense_eval::protocol_study`): prints one line per
//! candidate as it finishes, then the Markdown table of the README; `--json FILE` also writes
//! every run.
//!
//!     cargo run --release -p ncasense-eval --example training_protocols -- \
//!         [--seeds 1,2,3,4,5] [--only paper,improved] [--steps-scale 1] [--placements-scale 1] [--json FILE]

use ncasense_eval::protocol_study::{run_study, StudySettings};

fn list<T: std::str::FromStr>(v: &str, flag: &str) -> Result<Vec<T>, String> {
    v.split(',')
        .map(|x| x.trim().parse().map_err(|_| format!("{flag} {v:?}: expected a comma-separated list")))
        .collect()
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut settings = StudySettings::default();
    let mut json = None;
    let mut args = std::env::args().skip(1);
    while let Some(flag) = args.next() {
        let value = args.next().ok_or_else(|| format!("{flag} needs a value"))?;
        match flag.as_str() {
            "--seeds" => settings.seeds = list(&value, "--seeds")?,
            "--only" => settings.only = list(&value, "--only")?,
            "--steps-scale" => settings.steps_scale = value.parse().map_err(|_| format!("--steps-scale {value:?}"))?,
            "--placements-scale" => {
                settings.placements_scale = value.parse().map_err(|_| format!("--placements-scale {value:?}"))?
            }
            "--json" => json = Some(value),
            other => {
                return Err(format!(
                    "unknown flag {other}; accepted: --seeds, --only, --steps-scale, --placements-scale, --json"
                )
                .into())
            }
        }
    }
    let results = run_study(&settings, &|line| eprintln!("{line}"))?;
    println!("{}", results.to_markdown());
    if let Some(path) = json {
        std::fs::write(&path, serde_json::to_string_pretty(&results)?)?;
    }
    Ok(())
}
