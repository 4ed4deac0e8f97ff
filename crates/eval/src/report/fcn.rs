//! The report's lines for the size-independent centralized baseline (the FCN, a departure
//! from the paper): its rows in the accuracy table beside the NCA and the CNN, its
//! scalability table beside the NCA's (error in tiles, seconds per board), and its series in
//! the scalability figure. Nothing is written for results without it.

use std::fmt::Write as _;

use super::figures::CurveSeries;
use super::markdown::{f2, f3};
use crate::experiments::results::ReproduceResults;
use crate::experiments::ScaleMode;

/// Seconds in the unit that reads best (µs, ms or s).
fn duration(seconds: f64) -> String {
    if !seconds.is_finite() {
        "–".into()
    } else if seconds < 1e-3 {
        format!("{:.1} µs", seconds * 1e6)
    } else if seconds < 1.0 {
        format!("{:.2} ms", seconds * 1e3)
    } else {
        format!("{seconds:.2} s")
    }
}

/// The FCN's rows of the accuracy table (same columns: model, mean, median, sd, mean /
/// pitch, paper).
pub(super) fn write_accuracy_rows(s: &mut String, r: &ReproduceResults) {
    let Some(f) = &r.fcn else { return };
    for a in &f.accuracy {
        let m = &a.accuracy;
        let _ = writeln!(
            s,
            "| FCN {} (departure) | {} | {} | {} | {} | – (not in the paper) |",
            a.data.name(),
            f2(m.summary.mean),
            f2(m.summary.median),
            f2(m.summary.sd),
            f2(m.mean_fraction_of_pitch)
        );
    }
}

/// What the FCN is, under the accuracy table.
pub(super) fn write_accuracy_note(s: &mut String, r: &ReproduceResults) {
    let Some(f) = &r.fcn else { return };
    let steps = f.training.first().map_or(0, |t| t.steps);
    let _ = writeln!(
        s,
        "\n**FCN** (a departure from the paper): a fully convolutional centralized baseline whose same weights run on \
         a board of any size (3x3 convolutions + ReLU, a 1x1 head giving each cell a logit and an offset in pitches, \
         the estimate the softmax-weighted mean of cell + offset over the cells in contact; {} parameters, {} \
         multiply-adds per cell; `ncasense train --model fcn`). Trained like the CNN ({steps} steps, batch 10, Adam \
         lr 1e-3), one run per model, scored on the same test samples; its file is `models/fcn_<kind>.safetensors`.",
        f.parameters, f.multiply_adds_per_cell
    );
}

/// The FCN's scalability table beside the NCA's errors and times.
pub(super) fn write_scalability(s: &mut String, r: &ReproduceResults) {
    let Some(f) = &r.fcn else { return };
    if f.scalability.is_empty() {
        return;
    }
    let _ = writeln!(
        s,
        "\n### The FCN baseline on every board size (a departure from the paper)\n\nThe FCN trained on the same 8x8 \
         tetrominoes as the NCA above, in tiles, run on N x N boards with the same weights; its own samples of the same \
         distribution. Up to {} its errors are those of the whole board, streamed row by row (memory linear in the \
         board's width); beyond, of the window around the contact with the model's margin, which is exact (a test \
         checks it; the largest gap to the whole board on the timed boards is shown). Whole-board time: one estimate \
         of every cell, single thread; the NCA's time is one sample's run as stepped above, {} steps. Read the errors \
         with care: a grid-placed tetromino's centre is the mean of its contact cells, so equal weights and zero \
         offsets are already exact here (as the NCA's global estimate of agents that learned nothing would be); the \
         table shows that the FCN keeps what it learned on 8x8 on every board and what a centralized estimate costs \
         as the board grows, not that it senses better.\n",
        r.settings.scale_sizes.iter().copied().filter(|&n| f.scalability.iter().any(|p| p.size == n && p.mode == ScaleMode::Dense)).max().unwrap_or(0),
        r.settings.max_steps
    );
    let _ = writeln!(
        s,
        "| N | FCN error (tiles) | NCA error (tiles) | FCN measured on | FCN time per estimate | FCN time, whole board | \
         window vs whole (tiles) | NCA time per sample |\n|---|---|---|---|---|---|---|---|"
    );
    for p in &f.scalability {
        let nca = r.scalability.iter().find(|q| q.size == p.size);
        let _ = writeln!(
            s,
            "| {} | {} ± {} | {} | {} | {} | {} | {} | {} |",
            p.size,
            f3(p.error_tiles.mean),
            f3(p.error_tiles.sd),
            nca.map_or("–".into(), |q| format!("{} ± {}", f3(q.error_tiles.mean), f3(q.error_tiles.sd))),
            match p.mode {
                ScaleMode::Dense => "whole board",
                ScaleMode::Window => "contact window",
            },
            duration(p.seconds_per_board),
            duration(p.whole_board_seconds),
            if p.mode == ScaleMode::Window { format!("{:.1e}", p.window_vs_whole_tiles) } else { "–".into() },
            nca.map_or("–".into(), |q| duration(q.seconds_per_board))
        );
    }
}

/// The FCN's series for the scalability figure (x = the index of the size among the NCA's).
pub(super) fn scalability_series(r: &ReproduceResults) -> Vec<CurveSeries> {
    let Some(f) = &r.fcn else { return Vec::new() };
    let points = f
        .scalability
        .iter()
        .filter_map(|p| {
            let i = r.scalability.iter().position(|q| q.size == p.size)?;
            Some((i as f64, p.error_tiles.mean, p.error_tiles.sd))
        })
        .collect();
    vec![CurveSeries { name: "FCN baseline (departure)".into(), points }]
}
