//! The report's "Moving objects" and "Several objects" sections (issue 18): their tables,
//! the GIF of a moving object with the agents following it (drawn by [`super::animation`]),
//! and the figure of one 20x20 board with its objects, contact regions and estimates.

use std::fmt::Write as _;
use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::animation::{write_scenes_gif, SampleAnimation};
use super::figures::{save, DrawError, Plot};
use super::ReportError;
use crate::experiments::moving_objects::{markdown_table as moving_table, MotionTraining, MovingTrack};
use crate::experiments::results::ReproduceResults;
use crate::experiments::several::{markdown_table as several_table, SceneFigure};

/// The GIF's file.
pub const MOVING_GIF: &str = "moving_object.gif";
/// The stem of the several-objects figure.
pub const SEVERAL_FIGURE: &str = "several_objects";
/// The most GIF frames (longer sequences are thinned evenly).
const MAX_GIF_FRAMES: usize = 80;

/// The scenes of the GIF: one per frame of `track` (at most [`MAX_GIF_FRAMES`]).
fn scenes(track: &MovingTrack) -> Vec<SampleAnimation> {
    let n = track.readings.len();
    let every = n.div_ceil(MAX_GIF_FRAMES).max(1);
    (0..n)
        .step_by(every)
        .map(|k| SampleAnimation {
            rows: track.rows,
            cols: track.cols,
            pitch: track.pitch,
            coil: track.coil,
            reading: track.readings[k].clone(),
            frames: vec![track.agents[k].clone()],
            means: vec![track.means[k]],
            truth: track.truth[k],
            title: format!("{}: frame {k}", track.title),
        })
        .collect()
}

/// Write the sections' files into `dir`: the GIF (when the results hold its sequence, i.e.
/// straight after a run) and the board figure. Returns them as (caption, name) for the
/// markdown: the GIF under its file name, the figure under its stem.
pub fn write_files(r: &ReproduceResults, dir: &Path) -> Result<Vec<(String, String)>, ReportError> {
    let mut out = Vec::new();
    if let Some(track) = r.moving_objects.as_ref().and_then(|m| m.animation.as_ref()) {
        write_scenes_gif(&scenes(track), &dir.join(MOVING_GIF), 420, 10)?;
        out.push(("A moving object and the agents following it".to_string(), MOVING_GIF.to_string()));
    }
    if let Some(f) = r.several_objects.as_ref().and_then(|s| s.figure.as_ref()) {
        save(&BoardFigure(f), &dir.join(SEVERAL_FIGURE), (560, 560))?;
        out.push(("One 20x20 board: objects, contact regions and their estimates".to_string(), SEVERAL_FIGURE.into()));
    }
    Ok(out)
}

/// Append both sections to `s`; `files` are the (caption, name) pairs of the files written.
pub fn write_sections(s: &mut String, r: &ReproduceResults, files: &[(String, String)]) {
    let has = |name: &str| files.iter().any(|f| f.1 == name);
    if let Some(m) = &r.moving_objects {
        let _ = writeln!(
            s,
            "## Moving objects\n\nEach of the twin's objects moving on straight lines (reflected at the edges) at each \
             speed, {} sequence(s) of {} frames at {} Hz per speed, the calibrated NCA run frame by frame: its state \
             **carried** from frame to frame (as `ncasense live`) or **reset** every frame, 2 NCA steps per frame{}. \
             Each cell: mean error after the first {} frames / lag (the delay that best aligns estimate and truth), and \
             in parentheses the agents' own lag against a reset run of the same model at 20 steps per frame \
             (`experiments::tracking`; the whole grid of steps per frame: `cargo run --release -p ncasense-eval \
             --example tracking`). {:.1} s.\n",
            m.sequences,
            m.frames,
            m.frame_rate_hz,
            m.motion_training.as_ref().map_or(String::new(), motion_training_text),
            m.warmup_frames,
            m.seconds
        );
        s.push_str(&moving_table(m));
        if has(MOVING_GIF) {
            let _ = writeln!(
                s,
                "\nThe carried run on one sequence: the readings (heatmap), every agent's estimate (orange), their mean \
                 (green) and the true centre (blue cross), one GIF frame per board frame.\n\n![a moving object]({MOVING_GIF})"
            );
        }
        s.push('\n');
    }
    if let Some(v) = &r.several_objects {
        let _ = writeln!(
            s,
            "## Several objects\n\nThe scalability NCA (relative variant) on 20x20 boards carrying 2 to 5 tetromino \
             contact masks, three cells apart, one cell apart or each touching another, {} NCA steps; each connected \
             contact region's estimate (the mean of its agents) is scored against the object it holds: error in \
             tiles, found = within 0.5 tile, merged = the region holds more than one object (then scored against the \
             centre of all its cells, and each object's own agents against its own centre). The issue's target: \
             objects at least one cell apart each within 0.15 tiles on average (`experiments::several`; boards of \
             50x50 too: `cargo run --release -p ncasense-eval --example several_objects`). {:.1} s.\n",
            v.steps, v.seconds
        );
        s.push_str(&several_table(&v.points));
        if has(SEVERAL_FIGURE) {
            let _ = writeln!(
                s,
                "\n![One 20x20 board]({SEVERAL_FIGURE}.png)\n\n*Four objects one cell apart: each contact region in \
                 its colour, the true centres (blue crosses) and each region's estimate (green dots)* \
                 ([SVG]({SEVERAL_FIGURE}.svg))"
            );
        }
        s.push('\n');
    }
}

/// The sentence on the model trained for motion (a clause of the section's first paragraph).
fn motion_training_text(t: &MotionTraining) -> String {
    let speeds: Vec<String> = t.speeds_mm_s.iter().map(|v| format!("{v:.0}")).collect();
    format!(
        "; and the third way, a **model trained for motion** (\"{}\": {} fine-tuned {} steps{} by truncated \
         backpropagation through time, `ncasense_train::motion`, on the same twin's random walks, {} per object and \
         speed at {} mm/s, {} frames each; windows of {} frames with {} NCA steps per frame, the state carried from \
         window to window, {:.0} % of the fresh pool entries objects lying still; final loss {:.3}, {:.1} s), run \
         carried at {} steps per frame as `ncasense live` runs it",
        t.name,
        t.fine_tuned_from,
        t.steps,
        t.ema_decay.map_or(String::new(), |d| format!(" (weights averaged, decay {d})")),
        t.sequences,
        speeds.join(", "),
        t.frames,
        t.window,
        t.steps_per_frame,
        100.0 * t.still_share,
        t.final_loss,
        t.seconds,
        t.steps_per_frame
    )
}

/// A region's colour.
fn region_colour(k: usize) -> RGBColor {
    const P: [RGBColor; 6] = [
        RGBColor(255, 187, 120),
        RGBColor(174, 199, 232),
        RGBColor(152, 223, 138),
        RGBColor(255, 152, 150),
        RGBColor(197, 176, 213),
        RGBColor(219, 219, 141),
    ];
    P[k % P.len()]
}

/// One board of the several-objects section.
struct BoardFigure<'a>(&'a SceneFigure);

impl Plot for BoardFigure<'_> {
    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<(), DrawError> {
        let f = self.0;
        let e = |e: DrawingAreaErrorKind<DB::ErrorType>| DrawError(format!("{e:?}"));
        area.fill(&WHITE).map_err(e)?;
        let h = f.size as f64 / 2.0;
        // Row 0 (negative y) at the top, as on the board.
        let mut chart = ChartBuilder::on(area)
            .caption(format!("{} objects on a {n}x{n} board", f.objects.len(), n = f.size), ("sans-serif", 18))
            .margin(10)
            .x_label_area_size(30)
            .y_label_area_size(36)
            .build_cartesian_2d(-h..h, h..-h)
            .map_err(e)?;
        chart.configure_mesh().disable_mesh().label_style(("sans-serif", 12)).draw().map_err(e)?;
        let n = f.size;
        let region_of = |k: usize| f.regions.iter().position(|r| r.binary_search(&k).is_ok());
        let cells = (0..n * n).map(|k| {
            let p = ncasense_agent::cell_position(n, n, 1.0, k / n, k % n);
            let (x, y) = (p[0] as f64, p[1] as f64);
            let colour = region_of(k).map_or(RGBColor(240, 240, 240), region_colour);
            Rectangle::new([(x - 0.45, y - 0.45), (x + 0.45, y + 0.45)], colour.filled())
        });
        chart.draw_series(cells).map_err(e)?;
        let blue = RGBColor(31, 119, 180);
        let green = RGBColor(44, 160, 44);
        chart
            .draw_series(f.centres.iter().map(|c| Cross::new((c[0] as f64, c[1] as f64), 8, blue.stroke_width(3))))
            .map_err(e)?;
        chart
            .draw_series(f.estimates.iter().map(|c| Circle::new((c[0] as f64, c[1] as f64), 5, green.filled())))
            .map_err(e)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scenes_follow_the_track_and_are_thinned() {
        let n = 200;
        let track = MovingTrack {
            rows: 4,
            cols: 4,
            pitch: 37.5,
            coil: 30.0,
            readings: (0..n).map(|k| vec![k as f32; 16]).collect(),
            agents: vec![vec![[0.0, 0.0]; 16]; n],
            means: vec![Some([1.0, 2.0]); n],
            truth: (0..n).map(|k| [k as f32, 0.0]).collect(),
            title: "T".into(),
        };
        let s = scenes(&track);
        assert_eq!(s.len(), 67, "every third frame of 200");
        assert_eq!((s[1].truth, s[1].reading[0], s[1].title.as_str()), ([3.0, 0.0], 3.0, "T: frame 3"));
        assert_eq!(s[0].frames.len(), 1);
    }
}
