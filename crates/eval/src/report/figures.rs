//! The report's figures, each drawn once by generic code and written twice: SVG (text as
//! text) and PNG (text rendered with the committed DejaVu Sans through `ab_glyph`).
//!
//! [`Histogram`] (error distributions, the paper's Fig. "comparison"), [`BoxPlot`] (the four
//! models, Fig. "center"), [`CurvePlot`] (fault, noise, scalability and convergence curves:
//! mean line, ±sd band, the paper's published points as crosses).

use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::prelude::*;

use super::{ensure_font, ReportError};
use crate::experiments::stats::Summary;

/// Colours of the series, in order.
pub const PALETTE: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
];

/// Something that can draw itself on any plotters backend.
pub trait Plot {
    /// Draw on `area` (already sized).
    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<(), DrawError>;
}

/// The two files a figure is written to.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FigureFiles {
    /// The PNG.
    pub png: PathBuf,
    /// The SVG.
    pub svg: PathBuf,
}

/// Why plotters could not draw a figure: its error, in words (plotters' errors are generic
/// over the backend, so the message is what survives).
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct DrawError(pub String);

fn draw_err<E: std::fmt::Debug>(e: E) -> DrawError {
    DrawError(format!("{e:?}"))
}

/// Encode an RGB buffer as a PNG file.
pub fn write_png(path: &Path, width: u32, height: u32, rgb: &[u8]) -> Result<(), ReportError> {
    let io = |source| ReportError::Io { path: path.display().to_string(), source };
    let file = std::fs::File::create(path).map_err(io)?;
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), width, height);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    let fail = |e: png::EncodingError| ReportError::Encode { path: path.display().to_string(), message: e.to_string() };
    let mut w = enc.write_header().map_err(fail)?;
    w.write_image_data(rgb).map_err(fail)?;
    w.finish().map_err(fail)
}

/// Draw `plot` into an RGB buffer of `size` pixels.
pub fn render_rgb<P: Plot>(plot: &P, size: (u32, u32)) -> Result<Vec<u8>, DrawError> {
    ensure_font();
    let mut buf = vec![0u8; size.0 as usize * size.1 as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut buf, size).into_drawing_area();
        plot.draw(&root)?;
        root.present().map_err(draw_err)?;
    }
    Ok(buf)
}

/// Write `plot` as `<stem>.png` and `<stem>.svg`.
pub fn save<P: Plot>(plot: &P, stem: &Path, size: (u32, u32)) -> Result<FigureFiles, ReportError> {
    // Both backends measure text with the registered font (the SVG one to lay it out).
    ensure_font();
    let png_path = stem.with_extension("png");
    let svg_path = stem.with_extension("svg");
    let fail = |path: &Path, e: DrawError| ReportError::Draw { path: path.display().to_string(), message: e.0 };
    {
        let root = SVGBackend::new(&svg_path, size).into_drawing_area();
        plot.draw(&root).map_err(|m| fail(&svg_path, m))?;
        root.present().map_err(|e| fail(&svg_path, draw_err(e)))?;
    }
    let rgb = render_rgb(plot, size).map_err(|m| fail(&png_path, m))?;
    write_png(&png_path, size.0, size.1, &rgb)?;
    Ok(FigureFiles { png: png_path, svg: svg_path })
}

fn nice_max(v: f64) -> f64 {
    if !(v.is_finite() && v > 0.0) {
        return 1.0;
    }
    let mag = 10f64.powf(v.log10().floor());
    for m in [1.0, 1.2, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0] {
        if m * mag >= v {
            return m * mag;
        }
    }
    10.0 * mag
}

/// Overlaid histograms of several samples on common bins.
#[derive(Clone, Debug)]
pub struct Histogram {
    /// Title.
    pub title: String,
    /// X axis label.
    pub x_label: String,
    /// (name, values) per series.
    pub series: Vec<(String, Vec<f64>)>,
    /// Number of bins.
    pub bins: usize,
    /// Upper end of the x range (`None`: the 99th percentile of all values).
    pub x_max: Option<f64>,
}

impl Plot for Histogram {
    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<(), DrawError> {
        area.fill(&WHITE).map_err(draw_err)?;
        let mut all: Vec<f64> =
            self.series.iter().flat_map(|s| s.1.iter().copied()).filter(|v| v.is_finite()).collect();
        all.sort_by(f64::total_cmp);
        let x_max = self.x_max.unwrap_or_else(|| nice_max(crate::experiments::stats::quantile_sorted(&all, 0.99)));
        let bins = self.bins.max(1);
        let width = x_max / bins as f64;
        let counts: Vec<Vec<usize>> = self
            .series
            .iter()
            .map(|(_, vals)| {
                let mut c = vec![0usize; bins];
                for v in vals.iter().filter(|v| v.is_finite()) {
                    let b = ((v / width).floor().max(0.0) as usize).min(bins - 1);
                    c[b] += 1;
                }
                c
            })
            .collect();
        let y_max = nice_max(counts.iter().flatten().copied().max().unwrap_or(1) as f64 * 1.05);
        let mut chart = ChartBuilder::on(area)
            .caption(&self.title, ("sans-serif", 20))
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(55)
            .build_cartesian_2d(0.0..x_max, 0.0..y_max)
            .map_err(draw_err)?;
        chart
            .configure_mesh()
            .x_desc(&self.x_label)
            .y_desc("samples")
            .label_style(("sans-serif", 14))
            .light_line_style(WHITE.mix(0.0))
            .draw()
            .map_err(draw_err)?;
        for (si, ((name, _), c)) in self.series.iter().zip(&counts).enumerate() {
            let color = PALETTE[si % PALETTE.len()];
            chart
                .draw_series(c.iter().enumerate().map(|(b, &n)| {
                    let x0 = b as f64 * width;
                    Rectangle::new([(x0, 0.0), (x0 + width, n as f64)], color.mix(0.35).filled())
                }))
                .map_err(draw_err)?
                .label(name.as_str())
                .legend(move |(x, y)| Rectangle::new([(x, y - 6), (x + 14, y + 6)], color.mix(0.6).filled()));
            // Outline as a step line so overlapping bars stay readable.
            let mut pts = vec![(0.0, 0.0)];
            for (b, &n) in c.iter().enumerate() {
                pts.push((b as f64 * width, n as f64));
                pts.push(((b + 1) as f64 * width, n as f64));
            }
            pts.push((x_max, 0.0));
            chart.draw_series(LineSeries::new(pts, color.stroke_width(2))).map_err(draw_err)?;
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 14))
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(draw_err)?;
        Ok(())
    }
}

/// Box plots: median line, inter-quartile box, whiskers over the whole range, mean as a dot.
#[derive(Clone, Debug)]
pub struct BoxPlot {
    /// Title.
    pub title: String,
    /// Y axis label.
    pub y_label: String,
    /// (name, summary) per box.
    pub boxes: Vec<(String, Summary)>,
}

impl Plot for BoxPlot {
    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<(), DrawError> {
        area.fill(&WHITE).map_err(draw_err)?;
        let n = self.boxes.len().max(1);
        let y_max = nice_max(self.boxes.iter().map(|b| b.1.max).fold(0.0, f64::max) * 1.05);
        let names: Vec<String> = self.boxes.iter().map(|b| b.0.clone()).collect();
        let fmt = move |x: &f64| {
            let i = x.round();
            if (x - i).abs() < 1e-6 && i >= 0.0 && (i as usize) < names.len() {
                names[i as usize].clone()
            } else {
                String::new()
            }
        };
        let mut chart = ChartBuilder::on(area)
            .caption(&self.title, ("sans-serif", 20))
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(55)
            .build_cartesian_2d(-0.6..(n as f64 - 0.4), 0.0..y_max)
            .map_err(draw_err)?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(n * 2 + 1)
            .x_label_formatter(&fmt)
            .y_desc(&self.y_label)
            .label_style(("sans-serif", 14))
            .light_line_style(WHITE.mix(0.0))
            .draw()
            .map_err(draw_err)?;
        for (i, (_, s)) in self.boxes.iter().enumerate() {
            let x = i as f64;
            let color = PALETTE[i % PALETTE.len()];
            let half = 0.25;
            chart
                .draw_series([
                    Rectangle::new([(x - half, s.q1), (x + half, s.q3)], color.mix(0.3).filled()),
                    Rectangle::new([(x - half, s.q1), (x + half, s.q3)], color.stroke_width(2)),
                ])
                .map_err(draw_err)?;
            let lines = [
                vec![(x - half, s.median), (x + half, s.median)],
                vec![(x, s.q3), (x, s.max)],
                vec![(x, s.q1), (x, s.min)],
                vec![(x - half / 2.0, s.max), (x + half / 2.0, s.max)],
                vec![(x - half / 2.0, s.min), (x + half / 2.0, s.min)],
            ];
            for (li, l) in lines.into_iter().enumerate() {
                let style = if li == 0 { BLACK.stroke_width(3) } else { color.stroke_width(2) };
                chart.draw_series(std::iter::once(PathElement::new(l, style))).map_err(draw_err)?;
            }
            chart.draw_series(std::iter::once(Circle::new((x, s.mean), 4, BLACK.filled()))).map_err(draw_err)?;
        }
        Ok(())
    }
}

/// One line of a [`CurvePlot`]: mean with a ±sd band.
#[derive(Clone, Debug)]
pub struct CurveSeries {
    /// Legend name.
    pub name: String,
    /// (x, mean, sd) points; `sd` may be `NaN` or 0 for no band.
    pub points: Vec<(f64, f64, f64)>,
}

/// Mean ± sd curves, with published reference points.
#[derive(Clone, Debug)]
pub struct CurvePlot {
    /// Title.
    pub title: String,
    /// X axis label.
    pub x_label: String,
    /// Y axis label.
    pub y_label: String,
    /// The curves.
    pub series: Vec<CurveSeries>,
    /// Published points (name, points), drawn as black crosses.
    pub reference: Vec<(String, Vec<(f64, f64)>)>,
    /// Names for integer x positions (categorical axis), if any.
    pub x_names: Option<Vec<String>>,
    /// Upper end of the y axis (`None`: from the data).
    pub y_max: Option<f64>,
}

impl Plot for CurvePlot {
    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<(), DrawError> {
        area.fill(&WHITE).map_err(draw_err)?;
        let xs = self.series.iter().flat_map(|s| s.points.iter().map(|p| p.0));
        let xr = self.reference.iter().flat_map(|r| r.1.iter().map(|p| p.0));
        let (mut x0, mut x1) = xs.chain(xr).fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| (a.min(x), b.max(x)));
        if !(x0.is_finite() && x1.is_finite()) {
            (x0, x1) = (0.0, 1.0);
        }
        if x1 <= x0 {
            x1 = x0 + 1.0;
        }
        let pad = (x1 - x0) * 0.03;
        let top = self
            .series
            .iter()
            .flat_map(|s| s.points.iter().map(|p| p.1 + if p.2.is_finite() { p.2 } else { 0.0 }))
            .chain(self.reference.iter().flat_map(|r| r.1.iter().map(|p| p.1)))
            .filter(|v| v.is_finite())
            .fold(0.0, f64::max);
        let y_max = self.y_max.unwrap_or_else(|| nice_max(top * 1.05));
        let names = self.x_names.clone();
        let fmt = move |x: &f64| match &names {
            Some(n) => {
                let i = x.round();
                if (x - i).abs() < 1e-6 && i >= 0.0 && (i as usize) < n.len() {
                    n[i as usize].clone()
                } else {
                    String::new()
                }
            }
            None => {
                if (x - x.round()).abs() < 1e-9 {
                    format!("{x:.0}")
                } else {
                    format!("{x:.2}")
                }
            }
        };
        let mut chart = ChartBuilder::on(area)
            .caption(&self.title, ("sans-serif", 20))
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(55)
            .build_cartesian_2d((x0 - pad)..(x1 + pad), 0.0..y_max)
            .map_err(draw_err)?;
        let mut mesh = chart.configure_mesh();
        mesh.x_desc(&self.x_label)
            .y_desc(&self.y_label)
            .label_style(("sans-serif", 14))
            .light_line_style(WHITE.mix(0.0))
            .x_label_formatter(&fmt);
        if let Some(n) = &self.x_names {
            mesh.x_labels(n.len() * 2);
        }
        mesh.draw().map_err(draw_err)?;
        for (si, s) in self.series.iter().enumerate() {
            let color = PALETTE[si % PALETTE.len()];
            let band: Vec<(f64, f64)> = s
                .points
                .iter()
                .filter(|p| p.2.is_finite())
                .map(|p| (p.0, (p.1 + p.2).min(y_max)))
                .chain(s.points.iter().rev().filter(|p| p.2.is_finite()).map(|p| (p.0, (p.1 - p.2).max(0.0))))
                .collect();
            if band.len() > 2 {
                chart.draw_series(std::iter::once(Polygon::new(band, color.mix(0.18).filled()))).map_err(draw_err)?;
            }
            let line: Vec<(f64, f64)> =
                s.points.iter().filter(|p| p.1.is_finite()).map(|p| (p.0, p.1.min(y_max))).collect();
            chart
                .draw_series(LineSeries::new(line.clone(), color.stroke_width(2)))
                .map_err(draw_err)?
                .label(s.name.as_str())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(2)));
            chart.draw_series(line.into_iter().map(|p| Circle::new(p, 3, color.filled()))).map_err(draw_err)?;
        }
        for (name, pts) in &self.reference {
            chart
                .draw_series(pts.iter().map(|&p| Cross::new(p, 6, BLACK.stroke_width(2))))
                .map_err(draw_err)?
                .label(name.as_str())
                .legend(|(x, y)| Cross::new((x + 9, y), 6, BLACK.stroke_width(2)));
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 14))
            .position(SeriesLabelPosition::UpperLeft)
            .draw()
            .map_err(draw_err)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("ncasense-figures-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        d.join(name)
    }

    /// Count pixels that are not white: a figure with axes, text and data has many.
    fn ink(rgb: &[u8]) -> usize {
        rgb.chunks_exact(3).filter(|p| p != &[255, 255, 255]).count()
    }

    #[test]
    fn figures_are_written_with_text_and_data() {
        let a: Vec<f64> = (0..500).map(|i| ((i * 37) % 100) as f64 / 7.0).collect();
        let b: Vec<f64> = a.iter().map(|v| v * 1.3).collect();
        let h = Histogram {
            title: "Error".into(),
            x_label: "mm".into(),
            series: vec![("a".into(), a.clone()), ("b".into(), b.clone())],
            bins: 20,
            x_max: None,
        };
        let files = save(&h, &tmp("hist"), (640, 400)).unwrap();
        let svg = std::fs::read_to_string(&files.svg).unwrap();
        assert!(svg.contains("Error") && svg.contains("<rect"), "title and bars in the SVG");
        let png = std::fs::read(&files.png).unwrap();
        assert_eq!(&png[1..4], b"PNG");
        let bx = BoxPlot {
            title: "Models".into(),
            y_label: "mm".into(),
            boxes: vec![("A".into(), Summary::of(&a)), ("B".into(), Summary::of(&b))],
        };
        let rgb = render_rgb(&bx, (400, 300)).unwrap();
        assert!(ink(&rgb) > 2000);
        let c = CurvePlot {
            title: "Faults".into(),
            x_label: "k".into(),
            y_label: "mm".into(),
            series: vec![CurveSeries {
                name: "NCA".into(),
                points: (0..17).map(|k| (k as f64, k as f64, 1.0)).collect(),
            }],
            reference: vec![("paper".into(), vec![(0.0, 7.7), (3.0, 12.7)])],
            x_names: None,
            y_max: None,
        };
        let files = save(&c, &tmp("curve"), (640, 400)).unwrap();
        let svg = std::fs::read_to_string(&files.svg).unwrap();
        assert!(svg.contains("NCA") && svg.contains("paper"));
        std::fs::remove_dir_all(files.svg.parent().unwrap()).ok();
    }

    #[test]
    fn png_text_uses_the_committed_font() {
        // A caption-only plot: the PNG must have ink where the caption is (text rendered).
        struct Caption;
        impl Plot for Caption {
            fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<(), DrawError> {
                area.fill(&WHITE).map_err(draw_err)?;
                area.draw(&Text::new("ncasense", (10, 10), ("sans-serif", 30))).map_err(draw_err)?;
                Ok(())
            }
        }
        let rgb = render_rgb(&Caption, (200, 60)).unwrap();
        assert!(ink(&rgb) > 200, "text was drawn: {} pixels", ink(&rgb));
    }
}
