//! One sample's NCA run as pictures (the paper's Fig. "twin_image" b): the readings as a
//! heatmap over the coils, every agent's estimate, their mean and the true centre, one GIF
//! frame per step; [`write_scenes_gif`] draws scenes that change from frame to frame (a moving
//! object) the same way, one GIF frame per scene.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::figures::{render_rgb, write_png, DrawError, Plot};
use super::ReportError;
pub use crate::experiments::results::SampleAnimation;

/// A viridis-like colour for `t` in `[0, 1]`.
pub fn heat_colour(t: f64) -> RGBColor {
    const STOPS: [(f64, [f64; 3]); 5] = [
        (0.0, [68.0, 1.0, 84.0]),
        (0.25, [59.0, 82.0, 139.0]),
        (0.5, [33.0, 145.0, 140.0]),
        (0.75, [94.0, 201.0, 98.0]),
        (1.0, [253.0, 231.0, 37.0]),
    ];
    let t = if t.is_finite() { t.clamp(0.0, 1.0) } else { 0.0 };
    for w in STOPS.windows(2) {
        let (a, ca) = w[0];
        let (b, cb) = w[1];
        if t <= b {
            let f = (t - a) / (b - a);
            let c = |k: usize| (ca[k] + f * (cb[k] - ca[k])).round() as u8;
            return RGBColor(c(0), c(1), c(2));
        }
    }
    RGBColor(253, 231, 37)
}

struct FramePlot<'a> {
    anim: &'a SampleAnimation,
    index: usize,
    /// Title "<title>: step i of n" (a run's steps) or the title alone (one scene of many).
    steps_in_title: bool,
}

impl Plot for FramePlot<'_> {
    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<(), DrawError> {
        let a = self.anim;
        let e = |e: DrawingAreaErrorKind<DB::ErrorType>| DrawError(format!("{e:?}"));
        area.fill(&WHITE).map_err(e)?;
        let hw = a.cols as f64 * a.pitch as f64 / 2.0;
        let hh = a.rows as f64 * a.pitch as f64 / 2.0;
        let m = a.pitch as f64 * 0.3;
        let title = match self.steps_in_title {
            true => format!("{}: step {} of {}", a.title, self.index, a.frames.len().saturating_sub(1)),
            false => a.title.clone(),
        };
        let area = area.titled(&title, ("sans-serif", 18)).map_err(e)?;
        let (w, _) = area.dim_in_pixel();
        let (board, side) = area.split_horizontally((w as f64 * 0.76) as u32);
        // The y range is reversed so that row 0 (negative y) is at the top, as on the board.
        let mut chart = ChartBuilder::on(&board)
            .margin(8)
            .x_label_area_size(30)
            .y_label_area_size(40)
            .build_cartesian_2d((-hw - m)..(hw + m), (hh + m)..(-hh - m))
            .map_err(e)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .label_style(("sans-serif", 12))
            .x_label_formatter(&|v| format!("{v:.0}"))
            .y_label_formatter(&|v| format!("{v:.0}"))
            .draw()
            .map_err(e)?;
        let max = a.reading.iter().copied().filter(|v| v.is_finite()).fold(0.0f32, f32::max);
        let half = a.coil as f64 / 2.0;
        for r in 0..a.rows {
            for c in 0..a.cols {
                let p = ncasense_agent::cell_position(a.rows, a.cols, a.pitch, r, c);
                let (x, y) = (p[0] as f64, p[1] as f64);
                let v = a.reading[r * a.cols + c];
                let t = if max > 0.0 { (v / max) as f64 } else { 0.0 };
                chart
                    .draw_series(std::iter::once(Rectangle::new(
                        [(x - half, y - half), (x + half, y + half)],
                        heat_colour(t).filled(),
                    )))
                    .map_err(e)?;
            }
        }
        let frame = &a.frames[self.index];
        let orange = RGBColor(255, 127, 14);
        let green = RGBColor(44, 160, 44);
        let blue = RGBColor(31, 119, 180);
        chart
            .draw_series(
                frame
                    .iter()
                    .filter(|p| p[0].is_finite() && p[1].is_finite())
                    .map(|p| Circle::new((p[0] as f64, p[1] as f64), 4, orange.filled())),
            )
            .map_err(e)?;
        // A frame without an estimate (no agent counts) draws no mean.
        let mean = a.means[self.index].filter(|m| m[0].is_finite() && m[1].is_finite());
        chart.draw_series(mean.map(|m| Circle::new((m[0] as f64, m[1] as f64), 7, green.filled()))).map_err(e)?;
        chart
            .draw_series(std::iter::once(Cross::new((a.truth[0] as f64, a.truth[1] as f64), 9, blue.stroke_width(3))))
            .map_err(e)?;
        // Legend and colour scale in the side panel.
        let font = ("sans-serif", 13).into_font();
        side.draw(&Circle::new((12, 30), 4, orange.filled())).map_err(e)?;
        side.draw(&Circle::new((12, 54), 6, green.filled())).map_err(e)?;
        side.draw(&Cross::new((12, 78), 6, blue.stroke_width(3))).map_err(e)?;
        for (i, label) in ["agents", "mean", "truth"].iter().enumerate() {
            side.draw(&Text::new(*label, (26, 23 + 24 * i as i32), font.clone())).map_err(e)?;
        }
        side.draw(&Text::new("reading", (6, 112), font.clone())).map_err(e)?;
        let (_, sh) = side.dim_in_pixel();
        let bar_top = 132;
        let bar_h = (sh as i32 - bar_top - 40).max(20);
        for k in 0..bar_h {
            let t = 1.0 - k as f64 / bar_h as f64;
            side.draw(&Rectangle::new([(8, bar_top + k), (24, bar_top + k + 1)], heat_colour(t).filled()))
                .map_err(e)?;
        }
        side.draw(&Text::new(format!("{max:.3}"), (28, bar_top - 6), font.clone())).map_err(e)?;
        side.draw(&Text::new("0", (28, bar_top + bar_h - 8), font)).map_err(e)?;
        Ok(())
    }
}

/// Write the run as an endlessly looping GIF, `size` pixels square, `delay_cs` hundredths of
/// a second per frame (the last frame is held four times as long).
pub fn write_gif(anim: &SampleAnimation, path: &Path, size: u32, delay_cs: u16) -> Result<(), ReportError> {
    encode_gif(path, size, delay_cs, anim.frames.len(), |index| FramePlot { anim, index, steps_in_title: true })
}

/// Write scenes that change from frame to frame (a moving object: each scene its own
/// readings, agents' estimates, mean and truth) as one looping GIF: one GIF frame per scene,
/// showing the scene's last step under its own title.
pub fn write_scenes_gif(scenes: &[SampleAnimation], path: &Path, size: u32, delay_cs: u16) -> Result<(), ReportError> {
    encode_gif(path, size, delay_cs, scenes.len(), |k| FramePlot {
        anim: &scenes[k],
        index: scenes[k].frames.len().saturating_sub(1),
        steps_in_title: false,
    })
}

/// Encode `n` frames drawn by `plot` as a looping GIF (the last frame held four times as long).
fn encode_gif<'a>(
    path: &Path,
    size: u32,
    delay_cs: u16,
    n: usize,
    plot: impl Fn(usize) -> FramePlot<'a>,
) -> Result<(), ReportError> {
    let io = |source| ReportError::Io { path: path.display().to_string(), source };
    let enc_err =
        |e: gif::EncodingError| ReportError::Encode { path: path.display().to_string(), message: e.to_string() };
    let draw_err = |e: DrawError| ReportError::Draw { path: path.display().to_string(), message: e.0 };
    let file = std::fs::File::create(path).map_err(io)?;
    let side = u16::try_from(size).unwrap_or(u16::MAX);
    let mut enc = gif::Encoder::new(std::io::BufWriter::new(file), side, side, &[]).map_err(enc_err)?;
    enc.set_repeat(gif::Repeat::Infinite).map_err(enc_err)?;
    for index in 0..n {
        let rgb = render_rgb(&plot(index), (side as u32, side as u32)).map_err(draw_err)?;
        let mut frame = gif::Frame::from_rgb_speed(side, side, &rgb, 10);
        frame.delay = if index + 1 == n { delay_cs.saturating_mul(4) } else { delay_cs };
        enc.write_frame(&frame).map_err(enc_err)?;
    }
    Ok(())
}

/// Write one frame as a PNG (e.g. the last one, as the paper's still figure).
pub fn write_frame_png(anim: &SampleAnimation, index: usize, path: &Path, size: u32) -> Result<(), ReportError> {
    let index = index.min(anim.frames.len().saturating_sub(1));
    let rgb = render_rgb(&FramePlot { anim, index, steps_in_title: true }, (size, size))
        .map_err(|e| ReportError::Draw { path: path.display().to_string(), message: e.0 })?;
    write_png(path, size, size, &rgb)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gif_has_one_frame_per_step() {
        let frames: Vec<Vec<[f32; 2]>> = (0..4)
            .map(|t| {
                (0..16)
                    .map(|i| {
                        let p = ncasense_agent::cell_position(4, 4, 37.5, i / 4, i % 4);
                        [p[0] * (1.0 - t as f32 / 4.0), p[1] * (1.0 - t as f32 / 4.0)]
                    })
                    .collect()
            })
            .collect();
        let anim = SampleAnimation {
            rows: 4,
            cols: 4,
            pitch: 37.5,
            coil: 30.0,
            reading: (0..16).map(|i| i as f32).collect(),
            means: vec![Some([0.0, 0.0]); 4],
            frames,
            truth: [5.0, -3.0],
            title: "test".into(),
        };
        let dir = std::env::temp_dir().join(format!("ncasense-gif-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("run.gif");
        write_gif(&anim, &path, 200, 10).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(&bytes[..6], b"GIF89a");
        let mut opts = gif::DecodeOptions::new();
        opts.set_color_output(gif::ColorOutput::Indexed);
        let mut dec = opts.read_info(std::fs::File::open(&path).unwrap()).unwrap();
        let mut count = 0;
        while dec.read_next_frame().unwrap().is_some() {
            count += 1;
        }
        assert_eq!(count, 4);
        write_frame_png(&anim, 3, &dir.join("last.png"), 420).unwrap();
        assert_eq!(heat_colour(0.0), RGBColor(68, 1, 84));
        std::fs::remove_dir_all(&dir).ok();
    }
}
