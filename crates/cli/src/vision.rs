//! `ncasense vision`: camera ground truth (locate one photo, label a folder of placements, render
//! a synthetic photo with known truth).

use anyhow::{bail, Context, Result};
use clap::builder::{PossibleValuesParser, TypedValueParser};
use clap::{Args, Subcommand};
use ncasense::vision::{
    draw_overlay, footprint_by_name, label_folder, load_image, locate_photo, render_kit_photo, save_image, BoardGrid,
    Channel, LabelOptions, LabelSummary, LocateOptions, LocateReport, MarkerOptions, NotationError, PinholeCamera,
    Point, PointList, Polarity, RegionMm, RenderReport, SegmentOptions, Threshold,
};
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

/// Accepts exactly `names` (listed by `--help`), read by the type's `FromStr`.
fn one_of<T: std::str::FromStr<Err = NotationError> + Clone + Send + Sync + 'static>(
    names: &'static [&'static str],
) -> impl TypedValueParser<Value = T> {
    PossibleValuesParser::new(names).try_map(|s| s.parse::<T>())
}

/// How the photo is registered and segmented (shared by locate and label).
#[derive(Args)]
struct CommonArgs {
    /// Board positions (mm, SPEC §1 frame) of the known points, "x,y;x,y;x,y;x,y" (4 or more),
    /// or kit-markers for (±95, ±95) in the order (-95,-95) (95,-95) (95,95) (-95,95).
    #[arg(long, allow_hyphen_values = true)]
    board_points: PointList,
    /// Pixel positions of the same points, same order (pixel centres at integers). Without it
    /// the markers (white square with a concentric black square of half its side) are detected.
    #[arg(long, allow_hyphen_values = true)]
    pixel_points: Option<PointList>,
    /// The object's expected contact area in mm² (0 < area <= 1e8): a different area raises a flag.
    #[arg(long, value_parser = crate::args::positive::<f64>(1e8))]
    expect_area: Option<f64>,
    /// Relative area deviation that raises the flag (0 < tolerance <= 100).
    #[arg(long, default_value_t = 0.15, value_parser = crate::args::positive::<f64>(100.0))]
    area_tolerance: f64,
    /// Thresholded channel.
    #[arg(long, default_value = "luma", value_parser = one_of::<Channel>(&Channel::NAMES))]
    channel: Channel,
    /// Object brighter (bright) or darker (dark) than the threshold.
    #[arg(long, default_value = "bright", value_parser = one_of::<Polarity>(&Polarity::NAMES))]
    polarity: Polarity,
    /// otsu, or a fixed level 0..=255.
    #[arg(long, default_value = "otsu")]
    threshold: Threshold,
    /// Least Otsu class-mean difference (grey levels, 0..=255) that counts as an object.
    #[arg(long, default_value_t = 40.0, value_parser = crate::args::real::<f64>(0.0, 255.0))]
    min_contrast: f64,
    /// Fill the region's holes (off: a ring stays a ring).
    #[arg(long)]
    fill_holes: bool,
    /// Smallest region in pixels (1..=16777216, MAX_RENDER_PIXELS).
    #[arg(long, default_value_t = 50, value_parser = crate::args::count(1, 16_777_216))]
    min_region_px: usize,
    /// Only consider pixels whose board position is in "xmin,ymin,xmax,ymax" (mm).
    #[arg(long, allow_hyphen_values = true)]
    roi_mm: Option<RegionMm>,
}

impl CommonArgs {
    fn locate_options(&self) -> LocateOptions {
        LocateOptions {
            segment: SegmentOptions {
                channel: self.channel,
                polarity: self.polarity,
                threshold: self.threshold,
                fill_holes: self.fill_holes,
                min_region_px: self.min_region_px,
                ..SegmentOptions::default()
            },
            expect_area_mm2: self.expect_area,
            area_tolerance: self.area_tolerance,
            roi_mm: self.roi_mm.map(|r| r.0),
            min_contrast: self.min_contrast,
            ..LocateOptions::default()
        }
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
    #[arg(long, default_value_t = 0.0, value_parser = crate::args::finite_f64)]
    hole_offset: f64,
    /// The object's area centroid on the board, "x,y" mm.
    #[arg(long, default_value = "0,0", allow_hyphen_values = true)]
    at: Point,
    /// Rotation in degrees.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true, value_parser = crate::args::finite_f64)]
    angle: f64,
    /// Camera tilt from the board normal, degrees.
    #[arg(long, default_value_t = 20.0, value_parser = crate::args::finite_f64)]
    tilt: f64,
    /// Direction the camera is tilted toward, degrees (0 = +x).
    #[arg(long, default_value_t = 30.0, allow_hyphen_values = true, value_parser = crate::args::finite_f64)]
    azimuth: f64,
    /// Camera distance from the board centre, mm.
    #[arg(long, default_value_t = 500.0, value_parser = crate::args::finite_f64)]
    distance: f64,
    /// Focal length, pixels.
    #[arg(long, default_value_t = 880.0, value_parser = crate::args::finite_f64)]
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
    let common = &a.common;
    let r = locate_photo(
        img,
        &common.board_points.0,
        common.board_points.paired(common.pixel_points.as_ref())?,
        &MarkerOptions::default(),
        &common.locate_options(),
    )
    .with_context(|| format!("locating the object in {}", a.image.display()))?;
    if let Some(path) = &a.overlay {
        save_image(&draw_overlay(&r.image, &r.registration, &BoardGrid::KIT, Some(&r.location)), path)?;
    }
    print_json(&LocateReport::new(&a.image, &r, a.overlay.as_deref()))
}

fn label_cmd(a: LabelArgs) -> Result<()> {
    let opts = LabelOptions {
        board_points: a.common.board_points.0.clone(),
        pixel_points: a.common.board_points.paired(a.common.pixel_points.as_ref())?.map(<[_]>::to_vec),
        markers: MarkerOptions::default(),
        locate: a.common.locate_options(),
        image_name: a.image.clone(),
        overwrite: a.overwrite,
        strict: a.strict,
        overlay_dir: a.overlay.clone(),
    };
    let outcomes = label_folder(&a.dir, &opts)?;
    let summary = LabelSummary::of(&outcomes);
    print_json(&summary)?;
    if summary.failed > 0 {
        for o in summary.failures() {
            eprintln!("{}: {}", o.folder.display(), o.error.as_deref().unwrap_or("failed"));
        }
        bail!("{} of {} placements could not be labelled (listed above)", summary.failed, outcomes.len());
    }
    Ok(())
}

/// The farthest a rendered object's centroid may be from the board centre, mm (`--at`): ten
/// metres, well outside any camera view, and small enough that the footprint's area stays exact.
const MAX_RENDER_AT_MM: f64 = 10_000.0;

fn render_cmd(a: RenderArgs) -> Result<()> {
    let [x, y] = a.at.0;
    if !(x.abs() <= MAX_RENDER_AT_MM && y.abs() <= MAX_RENDER_AT_MM) {
        anyhow::bail!("--at {x},{y}: accepted: each coordinate finite, within ±{MAX_RENDER_AT_MM} mm");
    }
    let shape = footprint_by_name(&a.object, a.hole_offset).context("--object")?;
    let camera = PinholeCamera::orbit(a.width, a.height, a.focal_px, a.distance, a.tilt, a.azimuth, [0.0, 0.0]);
    let photo = render_kit_photo(&shape, a.at.0, a.angle, camera, a.seed)?;
    save_image(&photo.image, &a.out)?;
    if !photo.markers_usable() {
        eprintln!("warning: some markers are outside the image; change --tilt, --distance or --focal-px");
    }
    print_json(&RenderReport { image: &a.out, object: &a.object, truth: &photo.truth })
}

/// Pretty JSON on stdout (object keys sorted); a closed pipe (`| head`) ends quietly.
fn print_json(report: &impl serde::Serialize) -> Result<()> {
    crate::args::write_output(None, &(serde_json::to_string_pretty(&serde_json::to_value(report)?)? + "\n"))
}
