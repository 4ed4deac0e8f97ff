//! Labelling a folder of placements: each placement folder's photo is located and its centre is
//! written as `center_of_mass_estimate.csv` in the reference kit's layout (SPEC §2) beside the
//! readings.
//!
//! A placement folder is any folder under the given root (the root included) that directly holds
//! a photo (`.png`, `.jpg` or `.jpeg`; exactly one, or the one named by
//! [`LabelOptions::image_name`]). The CSV is what pandas writes for a one-column frame:
//! a header `,CAMERA`, then the rows `0,x` and `1,y` (board mm), so the kit's own loader
//! (`read_csv(...)['CAMERA']`) and this project's importer both read it.

use super::homography::Registration;
use super::locate::{locate, ConfidenceFlags, LocateOptions, Location};
use super::markers::{detect_markers, mark_markers_at_points, DetectedMarker, MarkerOptions};
use super::overlay::{draw_overlay, save_image, BoardGrid};
use super::VisionError;
use image::RgbImage;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// The kit's file name for a placement's camera centre.
pub const CENTRE_CSV: &str = "center_of_mass_estimate.csv";

/// Settings of [`label_folder`].
#[derive(Debug, Clone, PartialEq)]
pub struct LabelOptions {
    /// The known points' board positions in mm (marker centres or board corners).
    pub board_points: Vec<[f64; 2]>,
    /// Their pixel positions when the camera is fixed and they were measured once; `None` detects
    /// the markers in every photo.
    pub pixel_points: Option<Vec<[f64; 2]>>,
    /// Marker detection settings.
    pub markers: MarkerOptions,
    /// Segmentation and flag settings.
    pub locate: LocateOptions,
    /// The photo's file name in each placement folder, when the folders hold several images.
    pub image_name: Option<String>,
    /// Replace existing `center_of_mass_estimate.csv` files (otherwise those folders are skipped).
    pub overwrite: bool,
    /// Do not write a centre whose confidence flags are raised (the folder is reported as failed).
    pub strict: bool,
    /// Write an overlay PNG per placement into this folder.
    pub overlay_dir: Option<PathBuf>,
}

/// What happened to one placement folder.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum LabelStatus {
    /// The CSV was written.
    Written,
    /// A CSV existed and `overwrite` was off.
    Skipped,
    /// No centre could be measured (or `strict` refused a flagged one); see `error`.
    Failed,
}

/// The report for one placement folder.
#[derive(Debug, Clone, Serialize)]
pub struct LabelOutcome {
    /// The placement folder.
    pub folder: PathBuf,
    /// Its photo, when one was chosen.
    pub image: Option<PathBuf>,
    /// What happened.
    pub status: LabelStatus,
    /// The centre written (or refused under `strict`), board mm.
    pub centre_mm: Option<[f64; 2]>,
    /// The region's area in mm².
    pub area_mm2: Option<f64>,
    /// The confidence flags.
    pub flags: Option<ConfidenceFlags>,
    /// Registration fit (pixels, RMS; 0 for exactly four points).
    pub registration_rms_px: Option<f64>,
    /// Why it failed.
    pub error: Option<String>,
    /// The overlay written.
    pub overlay: Option<PathBuf>,
}

/// Everything measured from one photo.
#[derive(Debug, Clone)]
pub struct PhotoResult {
    /// The decoded photo.
    pub image: RgbImage,
    /// Its registration.
    pub registration: Registration,
    /// The detected markers (empty when pixel points were given).
    pub markers: Vec<DetectedMarker>,
    /// The located object.
    pub location: Location,
}

/// The widest and tallest photo decoded, pixels (a 268-megapixel square; cameras take 12 to
/// 50 megapixels).
pub const MAX_PHOTO_SIDE: u32 = 16_384;

/// The most memory the decoder may allocate for one photo, bytes (256 MiB: a 64-megapixel
/// RGBA image). A photo whose header asks for more is refused before its pixels are decoded.
pub const MAX_PHOTO_ALLOC: u64 = 256 << 20;

/// The decoder limits every photo is read with: [`MAX_PHOTO_SIDE`] and [`MAX_PHOTO_ALLOC`]
/// (the `image` crate's default would allow 512 MiB and any size).
pub fn photo_limits() -> image::Limits {
    let mut limits = image::Limits::default();
    limits.max_image_width = Some(MAX_PHOTO_SIDE);
    limits.max_image_height = Some(MAX_PHOTO_SIDE);
    limits.max_alloc = Some(MAX_PHOTO_ALLOC);
    limits
}

/// Decodes a photo (PNG or JPEG) into RGB. The file is read through
/// [`ncasense_fsio::limits::PHOTO`] (at most 256 MiB) and decoded with [`photo_limits`], so a
/// decompression bomb is refused with the limit it passed.
pub fn load_image(path: &Path) -> Result<RgbImage, VisionError> {
    let bytes = ncasense_fsio::limits::PHOTO.read(path).map_err(|e| match e {
        ncasense_fsio::ReadError::Io { path, source } => {
            VisionError::Io { action: "cannot open image", path, cause: source }
        }
        other => VisionError::TooLarge(other),
    })?;
    let mut reader = image::ImageReader::new(std::io::Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|cause| VisionError::Io { action: "cannot read image", path: path.to_path_buf(), cause })?;
    reader.limits(photo_limits());
    let img = reader.decode().map_err(|cause| VisionError::ImageRead { path: path.to_path_buf(), cause })?;
    Ok(img.to_rgb8())
}

/// Registers a photo (given pixel points, or detected markers) and locates its object. With
/// pixel points given, supported markers found at them are still excluded from the object search.
pub fn locate_photo(
    image: RgbImage,
    board_points: &[[f64; 2]],
    pixel_points: Option<&[[f64; 2]]>,
    markers: &MarkerOptions,
    opts: &LocateOptions,
) -> Result<PhotoResult, VisionError> {
    let (registration, markers) = match pixel_points {
        Some(px) => {
            let mut reg = Registration::from_points(px, board_points)?;
            mark_markers_at_points(&image, &mut reg, markers);
            (reg, Vec::new())
        }
        None => detect_markers(&image, board_points, markers)?,
    };
    let location = locate(&image, &registration, opts)?;
    Ok(PhotoResult { image, registration, markers, location })
}

/// Writes the kit's `center_of_mass_estimate.csv` (header `,CAMERA`; rows `0,x` and `1,y`).
pub fn write_centre_csv(path: &Path, centre_mm: [f64; 2]) -> Result<(), VisionError> {
    let text = format!(",CAMERA\n0,{}\n1,{}\n", centre_mm[0], centre_mm[1]);
    std::fs::write(path, text).map_err(|cause| VisionError::Io {
        action: "cannot write",
        path: path.to_path_buf(),
        cause,
    })
}

/// Labels every placement folder under `root` (see the module docs). Per-folder problems are
/// reported in the outcomes, not raised; the error is for an unreadable root, an unwritable
/// overlay folder, or a root with no photo at all.
pub fn label_folder(root: &Path, opts: &LabelOptions) -> Result<Vec<LabelOutcome>, VisionError> {
    let skip = opts.overlay_dir.as_ref().and_then(|d| d.canonicalize().ok());
    let mut folders = Vec::new();
    collect_folders(root, skip.as_deref(), opts.image_name.as_deref(), &mut folders)?;
    if folders.is_empty() {
        return Err(VisionError::Placement {
            folder: root.to_path_buf(),
            reason: match &opts.image_name {
                Some(n) => format!("no placement folder holds a photo named {n}"),
                None => "no photo (.png, .jpg, .jpeg) found in it or below".into(),
            },
        });
    }
    if let Some(d) = &opts.overlay_dir {
        std::fs::create_dir_all(d).map_err(|cause| VisionError::Io {
            action: "cannot create folder",
            path: d.clone(),
            cause,
        })?;
    }
    let mut out = Vec::with_capacity(folders.len());
    for (folder, images) in folders {
        out.push(label_one(root, &folder, &images, opts));
    }
    Ok(out)
}

fn label_one(root: &Path, folder: &Path, images: &[PathBuf], opts: &LabelOptions) -> LabelOutcome {
    let mut outcome = LabelOutcome {
        folder: folder.to_path_buf(),
        image: None,
        status: LabelStatus::Failed,
        centre_mm: None,
        area_mm2: None,
        flags: None,
        registration_rms_px: None,
        error: None,
        overlay: None,
    };
    let csv = folder.join(CENTRE_CSV);
    if csv.exists() && !opts.overwrite {
        outcome.status = LabelStatus::Skipped;
        return outcome;
    }
    let image = match (images, &opts.image_name) {
        ([one], _) => one.clone(),
        (many, None) => {
            outcome.error = Some(format!("{} photos in the folder; name the one to use (--image NAME)", many.len()));
            return outcome;
        }
        (_, Some(name)) => folder.join(name),
    };
    outcome.image = Some(image.clone());
    let result = load_image(&image).and_then(|img| {
        locate_photo(img, &opts.board_points, opts.pixel_points.as_deref(), &opts.markers, &opts.locate)
    });
    let r = match result {
        Ok(r) => r,
        Err(e) => {
            outcome.error = Some(e.to_string());
            return outcome;
        }
    };
    let loc = &r.location;
    outcome.centre_mm = Some(loc.centre_mm);
    outcome.area_mm2 = Some(loc.area_mm2);
    outcome.flags = Some(loc.flags);
    outcome.registration_rms_px = Some(r.registration.rms_error_px);
    if let Some(dir) = &opts.overlay_dir {
        let rel = folder.strip_prefix(root).unwrap_or(folder);
        let mut name: String =
            rel.components().map(|c| c.as_os_str().to_string_lossy().into_owned()).collect::<Vec<_>>().join("__");
        if name.is_empty() {
            name = "placement".into();
        }
        let path = dir.join(format!("{name}.png"));
        let drawn = draw_overlay(&r.image, &r.registration, &BoardGrid::KIT, Some(loc));
        match save_image(&drawn, &path) {
            Ok(()) => outcome.overlay = Some(path),
            Err(e) => {
                outcome.error = Some(e.to_string());
                return outcome;
            }
        }
    }
    if opts.strict && !loc.confident {
        outcome.error = Some(format!("confidence flags raised ({:?}); not written under --strict", loc.flags));
        return outcome;
    }
    match write_centre_csv(&csv, loc.centre_mm) {
        Ok(()) => outcome.status = LabelStatus::Written,
        Err(e) => outcome.error = Some(e.to_string()),
    }
    outcome
}

fn is_photo(p: &Path) -> bool {
    p.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| matches!(e.to_ascii_lowercase().as_str(), "png" | "jpg" | "jpeg"))
}

/// Depth-first, sorted: every folder holding photos, with them.
fn collect_folders(
    dir: &Path,
    skip: Option<&Path>,
    image_name: Option<&str>,
    out: &mut Vec<(PathBuf, Vec<PathBuf>)>,
) -> Result<(), VisionError> {
    if skip.is_some_and(|s| dir.canonicalize().ok().as_deref() == Some(s)) {
        return Ok(());
    }
    let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|cause| VisionError::Io { action: "cannot list folder", path: dir.to_path_buf(), cause })?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .collect();
    entries.sort();
    let photos: Vec<PathBuf> = entries
        .iter()
        .filter(|p| p.is_file() && is_photo(p))
        .filter(|p| image_name.is_none_or(|n| p.file_name().is_some_and(|f| f == n)))
        .cloned()
        .collect();
    if !photos.is_empty() {
        out.push((dir.to_path_buf(), photos));
    }
    for e in entries.iter().filter(|p| p.is_dir()) {
        collect_folders(e, skip, image_name, out)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn centre_csv_has_the_kit_layout() {
        let dir = std::env::temp_dir().join(format!("ncasense-vision-csv-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join(CENTRE_CSV);
        write_centre_csv(&p, [12.5, -3.25]).unwrap();
        let text = std::fs::read_to_string(&p).unwrap();
        assert_eq!(text, ",CAMERA\n0,12.5\n1,-3.25\n");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn unreadable_image_is_a_clear_error() {
        let dir = std::env::temp_dir().join(format!("ncasense-vision-bad-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("photo.png");
        std::fs::write(&p, b"not a png").unwrap();
        let err = load_image(&p).unwrap_err();
        assert!(matches!(err, VisionError::ImageRead { .. }) && err.to_string().contains("photo.png"), "{err}");
        let err = load_image(&dir.join("missing.png")).unwrap_err();
        assert!(err.to_string().contains("missing.png"), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// A photo wider than [`MAX_PHOTO_SIDE`] is refused from its header, by the decoder limit;
    /// one at the limit's side decodes.
    #[test]
    fn photos_past_the_decoder_limits_are_refused() {
        let dir = std::env::temp_dir().join(format!("ncasense-vision-limits-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let wide = dir.join("wide.png");
        RgbImage::new(MAX_PHOTO_SIDE + 1, 1).save(&wide).unwrap();
        let err = load_image(&wide).unwrap_err();
        assert!(matches!(&err, VisionError::ImageRead { cause: image::ImageError::Limits(_), .. }), "{err:?}");
        assert!(err.to_string().contains("wide.png"), "{err}");
        let ok = dir.join("ok.png");
        RgbImage::new(MAX_PHOTO_SIDE, 1).save(&ok).unwrap();
        assert_eq!(load_image(&ok).unwrap().dimensions(), (MAX_PHOTO_SIDE, 1));
        assert_eq!(photo_limits().max_alloc, Some(MAX_PHOTO_ALLOC));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
