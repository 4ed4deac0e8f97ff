//! The report directory: every figure drawn from a [`ReproduceResults`], `results.json`, and
//! `report.md` with every number beside the paper's.

use std::fmt::Write as _;
use std::path::Path;

use super::animation::{write_frame_png, write_gif, SampleAnimation};
use super::figures::{save, BoxPlot, CurvePlot, CurveSeries, Histogram};
use super::results::{paper, targets, Architecture, DataKind, ModelId, ReproduceResults};
use super::ReportError;
use crate::experiments::protocols::Curve;

const FIG: (u32, u32) = (760, 460);

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> ReportError + '_ {
    move |source| ReportError::Io { path: path.display().to_string(), source }
}

fn curve_series(name: String, c: &Curve, scale: f64) -> CurveSeries {
    CurveSeries { name, points: c.points.iter().map(|p| (p.level * scale, p.summary.mean, p.summary.sd)).collect() }
}

/// Draw every figure of `r` into `dir`; returns (figure name, file stem relative to `dir`).
pub fn write_figures(r: &ReproduceResults, dir: &Path) -> Result<Vec<(String, String)>, ReportError> {
    let mut out = Vec::new();
    let mut put = |name: &str, stem: &str| out.push((name.to_string(), stem.to_string()));
    let nca = |data| ModelId { architecture: Architecture::Nca, data };

    // Accuracy: error histogram of the two NCAs.
    let series: Vec<(String, Vec<f64>)> = [DataKind::Calibrated, DataKind::Uncalibrated]
        .iter()
        .filter_map(|&d| r.accuracy_of(nca(d)).map(|a| (nca(d).label(), a.errors.clone())))
        .collect();
    if !series.is_empty() {
        let h = Histogram {
            title: "Error distribution of the NCA (test set)".into(),
            x_label: "distance to the true centre (mm)".into(),
            series,
            bins: 30,
            x_max: None,
        };
        save(&h, &dir.join("accuracy_histogram"), FIG)?;
        put("Error distribution, calibrated vs uncalibrated NCA", "accuracy_histogram");
    }

    // NCA vs CNN box plots.
    let boxes: Vec<(String, _)> = r.accuracy.iter().map(|a| (a.model.label(), a.accuracy.summary)).collect();
    if !boxes.is_empty() {
        let b = BoxPlot { title: "NCA vs centralized CNN".into(), y_label: "error (mm)".into(), boxes };
        save(&b, &dir.join("models_boxplot"), FIG)?;
        put("Box plots of the four models (median, IQR, whiskers = range, dot = mean)", "models_boxplot");
    }

    // Fault curves: the paper's zeroed readings for every model, with the paper's points.
    let cells = (r.data.rows * r.data.cols) as f64;
    let zeroed: Vec<CurveSeries> = r
        .faults
        .iter()
        .filter(|c| c.curve.kind == "zeroed")
        .map(|c| curve_series(c.model.label(), &c.curve, 1.0))
        .collect();
    if !zeroed.is_empty() {
        let p = CurvePlot {
            title: format!("Fault tolerance: k of {cells} readings set to 0"),
            x_label: "faulty coils k".into(),
            y_label: "error (mm), mean ± sd".into(),
            series: zeroed,
            reference: vec![(
                "paper (calibrated NCA)".into(),
                paper::FAULTS_CALIBRATED.iter().map(|&(k, v)| (k as f64, v)).collect(),
            )],
            x_names: None,
            y_max: None,
        };
        save(&p, &dir.join("faults_zeroed"), FIG)?;
        put("Fault tolerance (readings set to 0)", "faults_zeroed");
    }
    for data in [DataKind::Calibrated, DataKind::Uncalibrated] {
        let kinds: Vec<CurveSeries> = r
            .faults
            .iter()
            .filter(|c| c.model == nca(data))
            .map(|c| curve_series(format!("{} ({})", c.curve.kind, c.curve.detail), &c.curve, 1.0))
            .collect();
        if kinds.len() > 1 {
            let stem = format!("faults_kinds_{}", nca(data).slug());
            let p = CurvePlot {
                title: format!("{}: kinds of fault", nca(data).label()),
                x_label: "faulty coils / dead agents k".into(),
                y_label: "error (mm), mean ± sd".into(),
                series: kinds,
                reference: vec![],
                x_names: None,
                y_max: None,
            };
            save(&p, &dir.join(&stem), FIG)?;
            put(&format!("{}: zeroed, stuck, drifting coils and dead agents", nca(data).label()), &stem);
        }
    }

    // Noise curves.
    for (kind, title, x_label, scale) in [
        ("multiplicative", "Noise tolerance: r + N(0,1) r level", "noise level (%)", 100.0),
        ("additive", "Additive noise: r + N(0,1) sigma", "sigma (% of the reading scale)", 100.0),
    ] {
        let series: Vec<CurveSeries> = r
            .noise
            .iter()
            .filter(|c| c.curve.kind == kind)
            .map(|c| curve_series(c.model.label(), &c.curve, scale))
            .collect();
        if series.is_empty() {
            continue;
        }
        let stem = format!("noise_{kind}");
        let p = CurvePlot {
            title: title.into(),
            x_label: x_label.into(),
            y_label: "error (mm), mean ± sd".into(),
            series,
            reference: vec![],
            x_names: None,
            y_max: None,
        };
        save(&p, &dir.join(&stem), FIG)?;
        put(&format!("Noise tolerance ({kind})"), &stem);
    }

    // Scalability.
    if !r.scalability.is_empty() {
        let names: Vec<String> = r.scalability.iter().map(|p| p.size.to_string()).collect();
        let idx = |i: usize| i as f64;
        let p = CurvePlot {
            title: "Scalability: trained on 8x8, tested on N x N".into(),
            x_label: "board side N".into(),
            y_label: "error (tiles), mean ± sd".into(),
            series: vec![
                CurveSeries {
                    name: "global estimate (mean of contact agents)".into(),
                    points: r
                        .scalability
                        .iter()
                        .enumerate()
                        .map(|(i, p)| (idx(i), p.error_tiles.mean, p.error_tiles.sd))
                        .collect(),
                },
                CurveSeries {
                    name: "individual agents".into(),
                    points: r
                        .scalability
                        .iter()
                        .enumerate()
                        .map(|(i, p)| (idx(i), p.agent_error_tiles.mean, p.agent_error_tiles.sd))
                        .collect(),
                },
            ],
            reference: vec![(
                "paper range".into(),
                vec![(0.0, paper::SCALABILITY_TILES[0]), (0.0, paper::SCALABILITY_TILES[1])],
            )],
            x_names: Some(names.clone()),
            y_max: None,
        };
        save(&p, &dir.join("scalability"), FIG)?;
        put("Scalability: error in tiles against board size", "scalability");
        let p = CurvePlot {
            title: format!("Steps until the agents agree (spread < {} tile)", r.settings.agree_threshold),
            x_label: "board side N".into(),
            y_label: "steps, mean ± sd".into(),
            series: vec![CurveSeries {
                name: "steps to agree".into(),
                points: r
                    .scalability
                    .iter()
                    .enumerate()
                    .map(|(i, p)| (idx(i), p.steps_to_agree.mean, p.steps_to_agree.sd))
                    .collect(),
            }],
            reference: vec![],
            x_names: Some(names),
            y_max: None,
        };
        save(&p, &dir.join("scalability_steps"), FIG)?;
        put("Scalability: steps to agree against board size", "scalability_steps");
    }

    // Convergence.
    let mut conv = Vec::new();
    for c in &r.convergence {
        conv.push(CurveSeries {
            name: format!("{}: error", c.model.label()),
            points: c.points.iter().map(|p| (p.step as f64, p.mean_error, p.sd_error)).collect(),
        });
        conv.push(CurveSeries {
            name: format!("{}: agents' spread", c.model.label()),
            points: c.points.iter().map(|p| (p.step as f64, p.mean_spread, f64::NAN)).collect(),
        });
    }
    if !conv.is_empty() {
        let p = CurvePlot {
            title: "Convergence over the NCA steps".into(),
            x_label: "step".into(),
            y_label: "mm".into(),
            series: conv,
            reference: vec![],
            x_names: None,
            y_max: None,
        };
        save(&p, &dir.join("convergence"), FIG)?;
        put("Convergence: error of the mean estimate and the agents' spread per step", "convergence");
    }
    Ok(out)
}

fn f2(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.2}")
    } else {
        "–".into()
    }
}

fn p3(v: f64) -> String {
    if v.is_finite() {
        if v < 0.001 {
            format!("{v:.2e}")
        } else {
            format!("{v:.3}")
        }
    } else {
        "–".into()
    }
}

fn paper_accuracy(m: ModelId) -> String {
    match (m.architecture, m.data) {
        (Architecture::Nca, DataKind::Calibrated) => format!(
            "{} (kit: {} / {} / {})",
            paper::NCA_CALIBRATED_MEAN_MM,
            paper::NCA_CALIBRATED_KIT[0],
            paper::NCA_CALIBRATED_KIT[1],
            paper::NCA_CALIBRATED_KIT[2]
        ),
        (Architecture::Nca, DataKind::Uncalibrated) => format!(
            "{} (kit: {} / {} / {})",
            paper::NCA_UNCALIBRATED_MEAN_MM,
            paper::NCA_UNCALIBRATED_KIT[0],
            paper::NCA_UNCALIBRATED_KIT[1],
            paper::NCA_UNCALIBRATED_KIT[2]
        ),
        (Architecture::Cnn, DataKind::Calibrated) => {
            format!("{} / {} / –", paper::CNN_CALIBRATED[0], paper::CNN_CALIBRATED[1])
        }
        (Architecture::Cnn, DataKind::Uncalibrated) => {
            format!("{} / {} / {}", paper::CNN_UNCALIBRATED[0], paper::CNN_UNCALIBRATED[1], paper::CNN_UNCALIBRATED[2])
        }
    }
}

/// The text of `report.md`; `figures` are (caption, stem) as [`write_figures`] returns;
/// `gif` names the animation files (GIF, still PNG), if written.
pub fn render_markdown(r: &ReproduceResults, figures: &[(String, String)], gif: Option<(&str, &str)>) -> String {
    let mut s = String::new();
    let fig = |s: &mut String, stem: &str| {
        if let Some((cap, st)) = figures.iter().find(|f| f.1 == stem) {
            let _ = writeln!(s, "\n![{cap}]({st}.png)\n\n*{cap}* ([SVG]({st}.svg))\n");
        }
    };
    let total: f64 = r.timings.iter().map(|t| t.seconds).sum();
    let _ = writeln!(s, "# ncasense: reproduction of the paper's experiments\n");
    let _ = writeln!(
        s,
        "Generated by `ncasense reproduce{}` (seed {}) in {:.1} s. Every number of this page is also in \
         [`results.json`](results.json). Published numbers are those of SPEC §5 (the paper and the \
         reference kit's saved results, measured on the real board); ours are measured on the board \
         twin's data, so they agree in kind, not to the digit.\n",
        if r.settings.quick { " --quick" } else { "" },
        r.settings.seed,
        total
    );
    if r.settings.quick {
        let _ = writeln!(
            s,
            "> **Quick run**: fewer training steps, samples and sizes than the paper; the numbers show that the \
             pipeline works, not what the models can do. Run `ncasense reproduce` for the full protocol.\n"
        );
    }

    // Targets first: the headline.
    let _ = writeln!(s, "## Targets\n\n| target | measured | limit | met |\n|---|---|---|---|");
    for t in &r.targets {
        let _ = writeln!(
            s,
            "| {} | {} | ≤ {} | {} |",
            t.name,
            f2(t.value),
            f2(t.limit),
            if t.met { "yes" } else { "**no**" }
        );
    }
    let missed: Vec<&str> = r.targets.iter().filter(|t| !t.met).map(|t| t.name.as_str()).collect();
    if missed.is_empty() {
        let _ = writeln!(s, "\nAll targets are met.\n");
    } else if r.settings.quick {
        let _ = writeln!(s, "\nMissed: {}. This is expected of a quick run (short training).\n", missed.join("; "));
    } else {
        let _ = writeln!(s, "\nMissed: {}. Why, as far as this run shows:\n", missed.join("; "));
        let val: Vec<f64> = r
            .training
            .iter()
            .filter(|t| t.model.starts_with("NCA") && !t.model.contains("scalability"))
            .filter_map(|t| t.validation_error)
            .collect();
        if missed.iter().any(|m| m.contains("mean error (mm)")) {
            let spread = if val.len() > 1 {
                format!(
                    " The NCA's runs with different seeds reach {}–{} mm on the validation placements, so one 5000-step \
                     run lands within about a millimetre of the target either way.",
                    f2(val.iter().copied().fold(f64::INFINITY, f64::min)),
                    f2(val.iter().copied().fold(0.0, f64::max))
                )
            } else {
                String::new()
            };
            let _ = writeln!(
                s,
                "- NCA accuracy: the training loss is still falling at {} steps (see the table below).{spread} The \
                 uncalibrated readings keep each coil's own gain, which identical agents can only correct through \
                 their position channels. More steps help: `ncasense reproduce --nca-steps 15000`.",
                r.settings.nca_train_steps
            );
        }
        if let Some(c) = r.faults.iter().find(|c| c.curve.kind == "zeroed") {
            if missed.iter().any(|m| m.contains("zeroed")) {
                if let Some(p) = c.curve.points.iter().find(|p| p.level == 3.0) {
                    let _ = writeln!(
                        s,
                        "- 3 faulty coils: each point of the fault curve is the mean of {} trials, with a standard error of \
                         about {} mm (for the {}); the error without faults sets the floor the faults add to.",
                        p.summary.n,
                        f2(p.summary.sd / (p.summary.n as f64).sqrt()),
                        c.model.label()
                    );
                }
            }
        }
        if missed.iter().any(|m| m.contains("tiles")) {
            let _ = writeln!(
                s,
                "- Scalability: see the scalability section; the error is measured on 50 samples per size."
            );
        }
        let _ = writeln!(s);
    }

    // Data and settings.
    let d = &r.data;
    let _ = writeln!(s, "## Data and settings\n");
    let _ = writeln!(
        s,
        "- data: {}; {}x{} board, pitch {} mm\n- split by placement: {} training samples ({} placements; plus {} \
         validation samples from {} placements held out of the training side), {} test samples ({} placements), \
         placements in both training and test: {}",
        d.source,
        d.rows,
        d.cols,
        d.pitch_mm,
        d.train_samples,
        d.train_placements,
        d.validation_samples,
        d.validation_placements,
        d.test_samples,
        d.test_placements,
        d.shared_placements
    );
    for (k, u) in &d.units {
        let scale = d.reading_scale.iter().find(|x| x.0 == *k).map(|x| x.1).unwrap_or(f64::NAN);
        let _ = writeln!(
            s,
            "- {} readings: {u}; reading scale (95th percentile of non-zero readings) {}",
            k.name(),
            f2(scale)
        );
    }
    let st = &r.settings;
    let _ = writeln!(
        s,
        "- training steps: NCA {}, CNN {}, scalability NCA {}; batch 10, Adam lr 1e-3 (SPEC §3, §4)\n\
         - accuracy: {} test samples; robustness: {} trials per point; scalability: {} samples per size; \
         convergence: {} samples, {} steps\n- stuck coil at {} x scale, drift offset {} x scale; \
         agreement threshold {} tile",
        st.nca_train_steps,
        st.cnn_train_steps,
        st.scale_train_steps,
        st.accuracy_samples,
        st.trials,
        st.scale_samples,
        st.convergence_samples,
        st.max_steps,
        st.stuck_fraction,
        st.drift_fraction,
        st.agree_threshold
    );
    let _ = writeln!(
        s,
        "- the trained models the experiments used are written beside this page by `ncasense reproduce`, in \
         `models/` (safetensors with the PyTorch names of SPEC §6)"
    );
    let _ = writeln!(s, "\n| stage | seconds |\n|---|---|");
    for t in &r.timings {
        let _ = writeln!(s, "| {} | {:.1} |", t.stage, t.seconds);
    }
    let _ = writeln!(
        s,
        "\n### Training\n\n{} run(s) per model with different seeds; with several, the run with the lowest mean error on \
         the validation placements is the one the experiments use.\n\n| model | steps | seconds | loss, first 100 \
         steps | loss, last 100 steps | validation error (mm) | used |\n|---|---|---|---|---|---|---|",
        r.settings.restarts
    );
    for t in &r.training {
        let _ = writeln!(
            s,
            "| {} | {} | {:.1} | {} | {} | {} | {} |",
            t.model,
            t.steps,
            t.seconds,
            f2(t.first_loss),
            f2(t.final_loss),
            t.validation_error.map_or("–".into(), |v| if t.model.contains("scalability") {
                format!("{v:.3} tiles")
            } else {
                f2(v)
            }),
            if t.selected || t.validation_error.is_none() { "yes" } else { "" }
        );
    }
    let _ = writeln!(
        s,
        "\nPaper: NCA training about {} s, CNN about {} s on the authors' machine. One CNN training step here: {} ms \
         (median, paper setting).\n",
        paper::NCA_TRAIN_SECONDS,
        paper::CNN_TRAIN_SECONDS,
        f2(r.cnn_train_step_ms)
    );

    // Accuracy.
    let _ = writeln!(
        s,
        "## Accuracy and the centralized baseline\n\n| model | mean (mm) | median | sd | mean / pitch | paper: mean / median / sd |\n|---|---|---|---|---|---|"
    );
    for a in &r.accuracy {
        let m = &a.accuracy;
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} |",
            a.model.label(),
            f2(m.summary.mean),
            f2(m.summary.median),
            f2(m.summary.sd),
            f2(m.mean_fraction_of_pitch),
            paper_accuracy(a.model)
        );
    }
    let sig = &r.significance;
    let _ = writeln!(
        s,
        "\nCalibrated vs uncalibrated NCA: Mann–Whitney U = {:.0} (z = {}), P = {}; Welch's t = {} (df = {:.1}), P = {}. \
         Paper: P = {} (not significant).",
        sig.mann_whitney.statistic,
        f2(sig.mann_whitney.df_or_z),
        p3(sig.mann_whitney.p_value),
        f2(sig.welch.statistic),
        sig.welch.df_or_z,
        p3(sig.welch.p_value),
        paper::CALIBRATED_VS_UNCALIBRATED_P
    );
    fig(&mut s, "accuracy_histogram");
    let _ = writeln!(s, "| model | min | Q1 | median | Q3 | max |\n|---|---|---|---|---|---|");
    for a in &r.accuracy {
        let m = &a.accuracy.summary;
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} |",
            a.model.label(),
            f2(m.min),
            f2(m.q1),
            f2(m.median),
            f2(m.q3),
            f2(m.max)
        );
    }
    fig(&mut s, "models_boxplot");

    // Faults.
    let _ = writeln!(s, "## Fault tolerance\n");
    let _ = writeln!(
        s,
        "k of the {} readings are set to 0, a new random choice of coils and a random test sample per trial.\n",
        d.rows * d.cols
    );
    let zeroed: Vec<_> = r.faults.iter().filter(|c| c.curve.kind == "zeroed").collect();
    if let Some(first) = zeroed.first() {
        let _ = write!(s, "| k |");
        for c in &zeroed {
            let _ = write!(s, " {} |", c.model.label());
        }
        let _ = writeln!(s, " paper (calibrated NCA) |");
        let _ = writeln!(s, "|---|{}---|", "---|".repeat(zeroed.len()));
        for (i, p) in first.curve.points.iter().enumerate() {
            let k = p.level as usize;
            let _ = write!(s, "| {k} |");
            for c in &zeroed {
                let q = &c.curve.points[i].summary;
                let _ = write!(s, " {} ± {} |", f2(q.mean), f2(q.sd));
            }
            let pp = paper::FAULTS_CALIBRATED.iter().find(|x| x.0 == k).map(|x| x.1.to_string()).unwrap_or_default();
            let _ = writeln!(s, " {pp} |");
        }
    }
    fig(&mut s, "faults_zeroed");
    let _ = writeln!(
        s,
        "Faults the paper does not test: a coil **stuck** at a constant value, a coil whose baseline **drifts** (a \
         constant offset), and a **dead agent** that neither updates nor passes on a state (its neighbours see zeros; \
         it is left out of the mean; for the CNN a dead cell is a zero reading).\n"
    );
    for data in [DataKind::Calibrated, DataKind::Uncalibrated] {
        let nca = ModelId { architecture: Architecture::Nca, data };
        let kinds: Vec<_> = r.faults.iter().filter(|c| c.model == nca).collect();
        if kinds.len() < 2 {
            continue;
        }
        let _ = writeln!(s, "\n{}:\n", nca.label());
        let _ = write!(s, "| k |");
        for c in &kinds {
            let _ = write!(s, " {} |", c.curve.kind);
        }
        let _ = writeln!(s, "\n|---|{}", "---|".repeat(kinds.len()));
        for (i, p) in kinds[0].curve.points.iter().enumerate() {
            let _ = write!(s, "| {} |", p.level);
            for c in &kinds {
                let q = &c.curve.points[i].summary;
                let _ = write!(s, " {} ± {} |", f2(q.mean), f2(q.sd));
            }
            let _ = writeln!(s);
        }
        fig(&mut s, &format!("faults_kinds_{}", nca.slug()));
    }

    // Noise.
    let _ = writeln!(s, "## Noise tolerance\n");
    for (kind, what, scale) in [
        ("multiplicative", "reading + N(0,1) × reading × level (the paper's protocol); level in %", 100.0),
        ("additive", "reading + N(0,1) × sigma, sigma in % of the reading scale", 100.0),
    ] {
        let curves: Vec<_> = r.noise.iter().filter(|c| c.curve.kind == kind).collect();
        if curves.is_empty() {
            continue;
        }
        let paper_note = if kind == "multiplicative" { " Paper: about flat to 50 %, graceful beyond." } else { "" };
        let _ = writeln!(s, "{what}.{paper_note}\n");
        let _ = write!(s, "| level |");
        for c in &curves {
            let _ = write!(s, " {} |", c.model.label());
        }
        let _ = writeln!(s, "\n|---|{}", "---|".repeat(curves.len()));
        for (i, p) in curves[0].curve.points.iter().enumerate() {
            let _ = write!(s, "| {:.0} % |", p.level * scale);
            for c in &curves {
                let q = &c.curve.points[i].summary;
                let _ = write!(s, " {} ± {} |", f2(q.mean), f2(q.sd));
            }
            let _ = writeln!(s);
        }
        fig(&mut s, &format!("noise_{kind}"));
    }

    // Scalability.
    if !r.scalability.is_empty() {
        let _ = writeln!(
            s,
            "## Scalability\n\nThe relative variant, trained on 8x8 boards of random tetromino contact masks, run on N x N \
             boards; the global estimate is the mean over contact agents of (cell + E). Paper: {}–{} tiles at every size. \
             Only contact cells ever update in this variant and every other cell keeps its all-zero state, so boards \
             larger than {} are stepped on the window around the contact (exact; a test checks it against the dense \
             run). The individual agents' error is shown too: the global estimate of agents that learned nothing would be \
             exact (the mean of the contact cells is the tetromino's centre), the individual agents' would not.\n",
            paper::SCALABILITY_TILES[0],
            paper::SCALABILITY_TILES[1],
            r.settings.scale_sizes.iter().copied().filter(|&n| r.scalability.iter().any(|p| p.size == n && p.mode == crate::experiments::ScaleMode::Dense)).max().unwrap_or(0)
        );
        let _ = writeln!(s, "| N | stepped | error (tiles) | agents' error (tiles) | steps to agree | agreed |\n|---|---|---|---|---|---|");
        for p in &r.scalability {
            let _ = writeln!(
                s,
                "| {} | {} | {} ± {} | {} ± {} | {} ± {} | {}/{} |",
                p.size,
                match p.mode {
                    crate::experiments::ScaleMode::Dense => "whole board",
                    crate::experiments::ScaleMode::Window => "contact window",
                },
                f2(p.error_tiles.mean),
                f2(p.error_tiles.sd),
                f2(p.agent_error_tiles.mean),
                f2(p.agent_error_tiles.sd),
                f2(p.steps_to_agree.mean),
                f2(p.steps_to_agree.sd),
                p.agreed,
                p.samples
            );
        }
        fig(&mut s, "scalability");
        fig(&mut s, "scalability_steps");
    }

    // Convergence.
    if !r.convergence.is_empty() {
        let _ = writeln!(
            s,
            "## Convergence\n\n| step |{}",
            r.convergence.iter().map(|c| format!(" {}: error | spread |", c.model.label())).collect::<String>()
        );
        let _ = writeln!(s, "|---|{}", "---|---|".repeat(r.convergence.len()));
        let n = r.convergence[0].points.len();
        for t in (0..n).filter(|t| t % 5 == 0 || *t + 1 == n) {
            let _ = write!(s, "| {t} |");
            for c in &r.convergence {
                let p = &c.points[t];
                let _ = write!(s, " {} | {} |", f2(p.mean_error), f2(p.mean_spread));
            }
            let _ = writeln!(s);
        }
        fig(&mut s, "convergence");
    }
    if let Some((g, still)) = gif {
        let _ = writeln!(
            s,
            "One test sample, one frame per step: the readings as a heatmap, every agent's estimate (orange), their mean \
             (green) and the true centre (blue cross).\n\n![one sample's run]({g})\n\nLast frame: ![last frame]({still})\n"
        );
    }
    let _ = writeln!(
        s,
        "---\nTargets of the project for a full run: NCA mean error ≤ {} mm (0.2 pitch) on both variants, scalability \
         ≤ {} tiles at every size, 3 of 16 zeroed readings ≤ {} mm.",
        targets::NCA_MEAN_MM,
        targets::SCALABILITY_TILES,
        targets::FAULTS_3_MM
    );
    s
}

/// Write `results.json`, every figure, the animation (if given) and `report.md` into `dir`.
pub fn write_report(r: &ReproduceResults, dir: &Path, animation: Option<&SampleAnimation>) -> Result<(), ReportError> {
    std::fs::create_dir_all(dir).map_err(io_err(dir))?;
    let json_path = dir.join("results.json");
    let json = serde_json::to_string_pretty(r)
        .map_err(|e| ReportError::Encode { path: json_path.display().to_string(), message: e.to_string() })?;
    std::fs::write(&json_path, json).map_err(io_err(&json_path))?;
    let figures = write_figures(r, dir)?;
    let gif = match animation {
        Some(a) => {
            write_gif(a, &dir.join("sample_run.gif"), 420, 12)?;
            write_frame_png(a, usize::MAX, &dir.join("sample_run_last.png"), 420)?;
            Some(("sample_run.gif", "sample_run_last.png"))
        }
        None => None,
    };
    let md_path = dir.join("report.md");
    std::fs::write(&md_path, render_markdown(r, &figures, gif)).map_err(io_err(&md_path))
}
