//! `ncasense vision`: camera ground truth (locate one photo, label a folder of placements, render
//! a synthetic photo with known truth).

use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand, ValueEnum};
use ncasense::vision::{
    draw_overlay, label_folder, load_image, locate_photo, render, save_image, BoardGrid, Channel, Footprint,
    LabelOptions, LabelStatus, LocateOptions, MarkerOptions, PinholeCamera, Polarity, Scene, SceneObject,
    SegmentOptions, Threshold,
};
use serde_json::json;
use std::path::PathBuf;

/// Camera ground truth: the contact face's centre from a photo, in board millimetres.
#[derive(Args)]
pub struct VisionArgs {
    #[command(subcommand)]
    command: VisionCommand,
}

#[derive(Subcommand)]
enum VisionCommand {
    /// Locate the object in one photo and print centre (mm), area (mm²), flags and the
    /// registration as JSON.
    Locate(LocateArgs),
    /// Walk a folder of placements and write each one's center_of_mass_estimate.csv (kit layout).
    Label(LabelArgs),
    /// Render a synthetic photo of a kit object at a known pose (prints the truth as JSON).
    Render(RenderArgs),
}

/// A list of points "x,y", separated by ';' or spaces.
#[derive(Clone, Debug)]
struct Points(Vec<[f64; 2]>);

fn parse_points(s: &str) -> std::result::Result<Points, String> {
    if s.trim() == "kit-markers" {
        return Ok(Points(vec![[-95.0, -95.0], [95.0, -95.0], [95.0, 95.0], [-95.0, 95.0]]));
    }
    let mut out = Vec::new();
    for (i, item) in s.split([';', ' ']).filter(|t| !t.is_empty()).enumerate() {
        let v: Vec<&str> = item.split(',').collect();
        let parse = |t: &str| t.trim().parse::<f64>().ok().filter(|v| v.is_finite());
        match v.as_slice() {
            [x, y] => match (parse(x), parse(y)) {
                (Some(x), Some(y)) => out.push([x, y]),
                _ => return Err(format!("point {} \"{item}\": x and y must be finite numbers", i + 1)),
            },
            _ => return Err(format!("point {} \"{item}\": expected \"x,y\"", i + 1)),
        }
    }
    if out.len() < 4 {
        return Err(format!("{} points given; need at least 4 (\"x,y;x,y;x,y;x,y\" or kit-markers)", out.len()));
    }
    Ok(Points(out))
}

fn parse_point(s: &str) -> std::result::Result<[f64; 2], String> {
    let v: Vec<Option<f64>> = s.split(',').map(|t| t.trim().parse::<f64>().ok().filter(|v| v.is_finite())).collect();
    match v.as_slice() {
        [Some(x), Some(y)] => Ok([*x, *y]),
        _ => Err(format!("\"{s}\": expected \"x,y\" with finite numbers")),
    }
}

fn parse_roi(s: &str) -> std::result::Result<[f64; 4], String> {
    let v: Vec<Option<f64>> = s.split(',').map(|t| t.trim().parse::<f64>().ok().filter(|v| v.is_finite())).collect();
    match v.as_slice() {
        [Some(a), Some(b), Some(c), Some(d)] if a < c && b < d => Ok([*a, *b, *c, *d]),
        _ => Err(format!("\"{s}\": expected \"xmin,ymin,xmax,ymax\" in mm with xmin < xmax, ymin < ymax")),
    }
}

fn parse_threshold(s: &str) -> std::result::Result<Threshold, String> {
    if s.eq_ignore_ascii_case("otsu") {
        return Ok(Threshold::Otsu);
    }
    s.parse::<u8>().map(Threshold::Fixed).map_err(|_| format!("\"{s}\": expected otsu or a level 0..=255"))
}

#[derive(Clone, Copy, ValueEnum)]
enum ChannelArg {
    Luma,
    Red,
    Green,
    Blue,
    Chroma,
}

#[derive(Clone, Copy, ValueEnum)]
enum PolarityArg {
    Bright,
    Dark,
}

/// How the photo is registered and segmented (shared by locate and label).
#[derive(Args)]
struct CommonArgs {
    /// Board positions (mm, SPEC §1 frame) of the known points, "x,y;x,y;x,y;x,y" (4 or more),
    /// or kit-markers for (±95, ±95) in the order (-95,-95) (95,-95) (95,95) (-95,95).
    #[arg(long, allow_hyphen_values = true, value_parser = parse_points)]
    board_points: Points,
    /// Pixel positions of the same points, same order (pixel centres at integers). Without it
    /// the markers (white square with a concentric black square of half its side) are detected.
    #[arg(long, allow_hyphen_values = true, value_parser = parse_points)]
    pixel_points: Option<Points>,
    /// The object's expected contact area in mm²: a different area raises a flag.
    #[arg(long)]
    expect_area: Option<f64>,
    /// Relative area deviation that raises the flag.
    #[arg(long, default_value_t = 0.15)]
    area_tolerance: f64,
    /// Thresholded channel.
    #[arg(long, value_enum, default_value = "luma")]
    channel: ChannelArg,
    /// Object brighter (bright) or darker (dark) than the threshold.
    #[arg(long, value_enum, default_value = "bright")]
    polarity: PolarityArg,
    /// otsu, or a fixed level 0..=255.
    #[arg(long, default_value = "otsu", value_parser = parse_threshold)]
    threshold: Threshold,
    /// Least Otsu class-mean difference (grey levels) that counts as an object.
    #[arg(long, default_value_t = 40.0)]
    min_contrast: f64,
    /// Fill the region's holes (off: a ring stays a ring).
    #[arg(long)]
    fill_holes: bool,
    /// Smallest region in pixels.
    #[arg(long, default_value_t = 50)]
    min_region_px: usize,
    /// Only consider pixels whose board position is in "xmin,ymin,xmax,ymax" (mm).
    #[arg(long, allow_hyphen_values = true, value_parser = parse_roi)]
    roi_mm: Option<[f64; 4]>,
}

impl CommonArgs {
    fn locate_options(&self) -> LocateOptions {
        LocateOptions {
            segment: SegmentOptions {
                channel: match self.channel {
                    ChannelArg::Luma => Channel::Luma,
                    ChannelArg::Red => Channel::Red,
                    ChannelArg::Green => Channel::Green,
                    ChannelArg::Blue => Channel::Blue,
                    ChannelArg::Chroma => Channel::Chroma,
                },
                polarity: match self.polarity {
                    PolarityArg::Bright => Polarity::Bright,
                    PolarityArg::Dark => Polarity::Dark,
                },
                threshold: self.threshold,
                fill_holes: self.fill_holes,
                min_region_px: self.min_region_px,
                ..SegmentOptions::default()
            },
            expect_area_mm2: self.expect_area,
            area_tolerance: self.area_tolerance,
            roi_mm: self.roi_mm,
            min_contrast: self.min_contrast,
            ..LocateOptions::default()
        }
    }

    fn pixel_points(&self) -> Result<Option<&[[f64; 2]]>> {
        if let Some(p) = &self.pixel_points {
            if p.0.len() != self.board_points.0.len() {
                bail!("--pixel-points has {} points but --board-points has {}", p.0.len(), self.board_points.0.len());
            }
        }
        Ok(self.pixel_points.as_ref().map(|p| p.0.as_slice()))
    }
}

#[derive(Args)]
struct LocateArgs {
    /// The photo (PNG or JPEG).
    image: PathBuf,
    #[command(flatten)]
    common: CommonArgs,
    /// Also write the photo with the board grid, outline and centre drawn on it (PNG).
    #[arg(long)]
    overlay: Option<PathBuf>,
}

#[derive(Args)]
struct LabelArgs {
    /// The root folder: every folder under it holding a photo is a placement.
    dir: PathBuf,
    #[command(flatten)]
    common: CommonArgs,
    /// The photo's file name in each placement folder (when folders hold several images).
    #[arg(long)]
    image: Option<String>,
    /// Replace existing center_of_mass_estimate.csv files.
    #[arg(long)]
    overwrite: bool,
    /// Do not write centres whose confidence flags are raised.
    #[arg(long)]
    strict: bool,
    /// Write an overlay PNG per placement into this folder.
    #[arg(long)]
    overlay: Option<PathBuf>,
}

#[derive(Args)]
struct RenderArgs {
    /// Output PNG.
    out: PathBuf,
    /// Kit object (A B H J L S T Z X O I) or ring.
    #[arg(long, default_value = "A")]
    object: String,
    /// For a ring: offset of the hole's centre along its x axis (mm).
    #[arg(long, default_value_t = 0.0)]
    hole_offset: f64,
    /// The object's area centroid on the board, "x,y" mm.
    #[arg(long, default_value = "0,0", allow_hyphen_values = true, value_parser = parse_point)]
    at: [f64; 2],
    /// Rotation in degrees.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    angle: f64,
    /// Camera tilt from the board normal, degrees.
    #[arg(long, default_value_t = 20.0)]
    tilt: f64,
    /// Direction the camera is tilted toward, degrees (0 = +x).
    #[arg(long, default_value_t = 30.0, allow_hyphen_values = true)]
    azimuth: f64,
    /// Camera distance from the board centre, mm.
    #[arg(long, default_value_t = 500.0)]
    distance: f64,
    /// Focal length, pixels.
    #[arg(long, default_value_t = 880.0)]
    focal_px: f64,
    /// Image width.
    #[arg(long, default_value_t = 640)]
    width: u32,
    /// Image height.
    #[arg(long, default_value_t = 480)]
    height: u32,
    /// Noise seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
}

/// Runs `ncasense vision ...`.
pub fn run(args: VisionArgs) -> Result<()> {
    match args.command {
        VisionCommand::Locate(a) => locate_cmd(a),
        VisionCommand::Label(a) => label_cmd(a),
        VisionCommand::Render(a) => render_cmd(a),
    }
}

fn locate_cmd(a: LocateArgs) -> Result<()> {
    let img = load_image(&a.image)?;
    let r = locate_photo(
        img,
        &a.common.board_points.0,
        a.common.pixel_points()?,
        &MarkerOptions::default(),
        &a.common.locate_options(),
    )
    .with_context(|| format!("locating the object in {}", a.image.display()))?;
    if let Some(path) = &a.overlay {
        save_image(&draw_overlay(&r.image, &r.registration, &BoardGrid::KIT, Some(&r.location)), path)?;
    }
    let out = json!({
        "image": a.image,
        "centre_mm": r.location.centre_mm,
        "area_mm2": r.location.area_mm2,
        "confident": r.location.confident,
        "flags": r.location.flags,
        "location": r.location,
        "registration": r.registration,
        "markers": r.markers,
        "overlay": a.overlay,
    });
    print_json(&out)?;
    Ok(())
}

fn label_cmd(a: LabelArgs) -> Result<()> {
    let opts = LabelOptions {
        board_points: a.common.board_points.0.clone(),
        pixel_points: a.common.pixel_points()?.map(|p| p.to_vec()),
        markers: MarkerOptions::default(),
        locate: a.common.locate_options(),
        image_name: a.image.clone(),
        overwrite: a.overwrite,
        strict: a.strict,
        overlay_dir: a.overlay.clone(),
    };
    let outcomes = label_folder(&a.dir, &opts)?;
    let count = |s: LabelStatus| outcomes.iter().filter(|o| o.status == s).count();
    let (written, skipped, failed) =
        (count(LabelStatus::Written), count(LabelStatus::Skipped), count(LabelStatus::Failed));
    let flagged =
        outcomes.iter().filter(|o| o.status == LabelStatus::Written && o.flags.is_some_and(|f| !f.confident())).count();
    print_json(&json!({
        "written": written, "written_flagged": flagged, "skipped_existing": skipped, "failed": failed,
        "placements": outcomes,
    }))?;
    if failed > 0 {
        for o in outcomes.iter().filter(|o| o.status == LabelStatus::Failed) {
            eprintln!("{}: {}", o.folder.display(), o.error.as_deref().unwrap_or("failed"));
        }
        bail!("{failed} of {} placements could not be labelled (listed above)", outcomes.len());
    }
    Ok(())
}

fn render_cmd(a: RenderArgs) -> Result<()> {
    let shape = if a.object.eq_ignore_ascii_case("ring") {
        Footprint::ring(37.5, 18.75, [a.hole_offset, 0.0])
    } else {
        let mut chars = a.object.chars();
        match (chars.next(), chars.next()) {
            (Some(c), None) => Footprint::kit_object(c),
            _ => None,
        }
        .with_context(|| format!("--object {}: expected one of A B H J L S T Z X O I or ring", a.object))?
    };
    let (_, c) = shape.area_centroid();
    let placed = shape.placed([-c[0], -c[1]], 0.0).placed(a.at, a.angle);
    let (area, centre) = placed.area_centroid();
    let camera = PinholeCamera::orbit(a.width, a.height, a.focal_px, a.distance, a.tilt, a.azimuth, [0.0, 0.0]);
    let mut scene = Scene::kit(camera);
    scene.seed = a.seed;
    scene.objects.push(SceneObject { footprint: placed, colour: [235, 205, 70] });
    let img = render(&scene)?;
    save_image(&img, &a.out)?;
    let h = camera.board_to_image()?;
    let markers_px: Vec<[f64; 2]> = scene.markers.iter().filter_map(|m| h.apply(*m)).collect();
    let half = scene.marker_side_mm / 2.0;
    let in_view = |p: Option<[f64; 2]>| {
        p.is_some_and(|p| p[0] >= 1.0 && p[1] >= 1.0 && p[0] <= a.width as f64 - 2.0 && p[1] <= a.height as f64 - 2.0)
    };
    let all_in_view = scene.markers.iter().all(|m| {
        [[-half, -half], [half, -half], [half, half], [-half, half]]
            .iter()
            .all(|d| in_view(h.apply([m[0] + d[0], m[1] + d[1]])))
    });
    if !all_in_view || markers_px.len() != scene.markers.len() {
        eprintln!("warning: some markers are outside the image; change --tilt, --distance or --focal-px");
    }
    let fmt = |pts: &[[f64; 2]]| pts.iter().map(|p| format!("{:.3},{:.3}", p[0], p[1])).collect::<Vec<_>>().join(";");
    print_json(&json!({
        "image": a.out, "object": a.object, "centre_mm": centre, "area_mm2": area,
        "board_points": fmt(&scene.markers), "pixel_points": fmt(&markers_px),
        "markers_in_view": all_in_view,
    }))
}

/// Pretty JSON on stdout; a closed pipe (`| head`) ends quietly.
fn print_json(v: &serde_json::Value) -> Result<()> {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    match writeln!(out, "{}", serde_json::to_string_pretty(v)?) {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        r => Ok(r?),
    }
}
