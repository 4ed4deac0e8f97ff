//! The data-set commands on folders, as `ncasense data` runs them: every output is checked
//! before any work ([`check_output`]: never onto an input, an existing data set replaced only
//! with `force`), written atomically ([`Dataset::save_new`]), and a summary returned whose
//! `Display` is the line the command prints.

use std::fmt;
use std::path::{Path, PathBuf};
use std::time::Instant;

use ncasense_board::BoardGeometry;

use super::format::check_output;
use super::{
    generate, import_kit, merge, Dataset, DatasetError, GenerateOptions, Generated, ImportReport, KitImportOptions,
    MergeError, ReadingKind,
};

/// A data set written to a folder: its size and where.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct WrittenSet {
    /// Placements written.
    pub placements: usize,
    /// Samples written.
    pub samples: usize,
    /// The folder.
    pub dir: PathBuf,
}

impl WrittenSet {
    fn of(d: &Dataset, dir: &Path) -> Self {
        WrittenSet { placements: d.info.placements.len(), samples: d.samples.len(), dir: dir.to_path_buf() }
    }
}

impl fmt::Display for WrittenSet {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} placements, {} samples -> {}", self.placements, self.samples, self.dir.display())
    }
}

/// What [`generate_folder`] did.
#[derive(Clone, Debug, PartialEq)]
pub struct GenerateSummary {
    /// The set written.
    pub written: WrittenSet,
    /// Objects placed.
    pub objects: usize,
    /// Seconds to generate (the calibration run included).
    pub generate_s: f64,
    /// Seconds in all (writing included).
    pub total_s: f64,
}

impl fmt::Display for GenerateSummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "generated {} samples in {} placements of {} objects in {:.2} s (calibration included), written to {} in \
             {:.2} s total",
            self.written.samples,
            self.written.placements,
            self.objects,
            self.generate_s,
            self.written.dir.display(),
            self.total_s
        )
    }
}

/// Generate a data set from the twin (`opts`) into the new folder `out`; `inputs` are the
/// files the options were read from (never overwritten). Returns what was generated (with
/// the calibration) and the summary.
pub fn generate_folder(
    opts: &GenerateOptions,
    out: &Path,
    inputs: &[&Path],
    force: bool,
) -> Result<(Generated, GenerateSummary), DatasetError> {
    check_output(out, inputs, force)?;
    let t0 = Instant::now();
    let g = generate(opts)?;
    let generate_s = t0.elapsed().as_secs_f64();
    g.dataset.save_new(out, inputs, force)?;
    let summary = GenerateSummary {
        written: WrittenSet::of(&g.dataset, out),
        objects: opts.objects.len(),
        generate_s,
        total_s: t0.elapsed().as_secs_f64(),
    };
    Ok((g, summary))
}

/// What [`import_folder`] did.
#[derive(Clone, Debug, PartialEq)]
pub struct ImportSummary {
    /// The importer's report (with the folders skipped).
    pub report: ImportReport,
    /// The data set folder written.
    pub out: PathBuf,
    /// Whether the reading rows were flipped to the SPEC order.
    pub flip_rows: bool,
}

impl fmt::Display for ImportSummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "imported {} placements, {} samples ({} folders skipped) into {}{}",
            self.report.placements,
            self.report.samples,
            self.report.skipped.len(),
            self.out.display(),
            if self.flip_rows { "; reading rows flipped to the SPEC order (row 0 at -y)" } else { "" }
        )
    }
}

/// Import the reference kit's folder `kit` (the paper's board) into the new folder `out`.
pub fn import_folder(
    kit: &Path,
    out: &Path,
    options: KitImportOptions,
    force: bool,
) -> Result<ImportSummary, DatasetError> {
    check_output(out, &[kit], force)?;
    let (d, report) = import_kit(kit, BoardGeometry::PAPER, options)?;
    d.save_new(out, &[kit], force)?;
    Ok(ImportSummary { report, out: out.to_path_buf(), flip_rows: options.flip_rows })
}

/// What [`split_folder`] wrote.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SplitSummary {
    /// The training side.
    pub train: WrittenSet,
    /// The test side.
    pub test: WrittenSet,
}

impl fmt::Display for SplitSummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "train: {}; test: {}", self.train, self.test)
    }
}

/// Split the data set folder `data` by placement ([`Dataset::split_by_placement`]) into the
/// new folders `train_out` and `test_out`, each checked against the input and the other.
pub fn split_folder(
    data: &Path,
    train_out: &Path,
    test_out: &Path,
    test_fraction: f64,
    seed: u64,
    force: bool,
) -> Result<SplitSummary, DatasetError> {
    if train_out == test_out {
        return Err(DatasetError::Invalid(format!(
            "the train and test outputs must differ (both are {})",
            train_out.display()
        )));
    }
    check_output(train_out, &[data, test_out], force)?;
    check_output(test_out, &[data, train_out], force)?;
    let d = Dataset::load(data)?;
    let (train, test) = d.split_by_placement(test_fraction, seed)?;
    train.save_new(train_out, &[data, test_out], force)?;
    test.save_new(test_out, &[data, train_out], force)?;
    Ok(SplitSummary { train: WrittenSet::of(&train, train_out), test: WrittenSet::of(&test, test_out) })
}

/// What [`threshold_folder`] wrote.
#[derive(Clone, Debug, PartialEq)]
pub struct ThresholdSummary {
    /// Which readings were thresholded.
    pub kind: ReadingKind,
    /// The threshold, in the readings' unit.
    pub value: f32,
    /// The set written.
    pub written: WrittenSet,
}

impl fmt::Display for ThresholdSummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{:?} readings under {} set to 0; {} samples written to {}",
            self.kind,
            self.value,
            self.written.samples,
            self.written.dir.display()
        )
    }
}

/// Write a copy of the data set folder `data` with `kind` readings under `value` set to 0
/// ([`Dataset::thresholded`]) into the new folder `out`.
pub fn threshold_folder(
    data: &Path,
    out: &Path,
    kind: ReadingKind,
    value: f32,
    force: bool,
) -> Result<ThresholdSummary, DatasetError> {
    check_output(out, &[data], force)?;
    let d = Dataset::load(data)?.thresholded(kind, value)?;
    d.save_new(out, &[data], force)?;
    Ok(ThresholdSummary { kind, value, written: WrittenSet::of(&d, out) })
}

/// What [`merge_folders`] wrote.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct MergeSummary {
    /// Data sets merged.
    pub inputs: usize,
    /// The merged set.
    pub written: WrittenSet,
}

impl fmt::Display for MergeSummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "merged {} data sets: {}", self.inputs, self.written)
    }
}

/// Merge the data set folders `inputs` ([`merge`], each named by its path) into the new
/// folder `out`: never onto one of the inputs, onto an existing set only with `force`,
/// written atomically.
pub fn merge_folders(inputs: &[&Path], out: &Path, force: bool) -> Result<MergeSummary, MergeError> {
    check_output(out, inputs, force)?;
    let sets = inputs.iter().map(|p| Dataset::load(p)).collect::<Result<Vec<_>, _>>()?;
    let names: Vec<String> = inputs.iter().map(|p| p.display().to_string()).collect();
    let named: Vec<(&str, &Dataset)> = names.iter().map(String::as_str).zip(&sets).collect();
    let merged = merge(&named)?;
    merged.save_new(out, inputs, force)?;
    Ok(MergeSummary { inputs: inputs.len(), written: WrittenSet::of(&merged, out) })
}

#[cfg(test)]
mod tests {
    use super::*;
    use ncasense_board::testdir::TestDir;

    fn small(dir: &Path, seed: u64) -> Dataset {
        let opts = GenerateOptions {
            placements_per_object: Some(1),
            samples_per_placement: 2,
            ..GenerateOptions::quick(seed)
        };
        let (g, summary) = generate_folder(&opts, dir, &[], false).unwrap();
        assert_eq!(summary.written.placements, 9);
        assert!(summary.to_string().starts_with("generated 18 samples in 9 placements of 9 objects"), "{summary}");
        g.dataset
    }

    #[test]
    fn merge_folders_writes_the_union_and_refuses_inputs_and_unforced_outputs() {
        let t = TestDir::new("data-merge-folders");
        let (a, b, m) = (t.path().join("a"), t.path().join("b"), t.path().join("m"));
        let (da, db) = (small(&a, 1), small(&b, 2));
        let s = merge_folders(&[&a, &b], &m, false).unwrap();
        assert_eq!(s.written.placements, da.info.placements.len() + db.info.placements.len());
        assert_eq!(s.to_string(), format!("merged 2 data sets: 18 placements, 36 samples -> {}", m.display()));
        assert_eq!(Dataset::load(&m).unwrap().samples.len(), 36);
        let e = merge_folders(&[&a, &b], &a, true).unwrap_err();
        assert!(e.to_string().contains(&a.display().to_string()), "{e}");
        assert_eq!(Dataset::load(&a).unwrap().samples.len(), 18, "the input is untouched");
        let e = merge_folders(&[&a], &m, false).unwrap_err();
        assert!(e.to_string().contains("--force"), "{e}");
        assert_eq!(merge_folders(&[&a], &m, true).unwrap().written.placements, 9);
        assert!(matches!(merge_folders(&[], &t.path().join("e"), false), Err(MergeError::Empty)));
    }

    #[test]
    fn split_and_threshold_folders_print_what_they_wrote() {
        let t = TestDir::new("data-split-folders");
        let (all, tr, te, th) = (t.path().join("all"), t.path().join("tr"), t.path().join("te"), t.path().join("th"));
        small(&all, 3);
        let e = split_folder(&all, &tr, &tr, 0.5, 0, false).unwrap_err();
        assert!(e.to_string().contains("must differ"), "{e}");
        let s = split_folder(&all, &tr, &te, 0.5, 0, false).unwrap();
        assert_eq!(s.train.placements + s.test.placements, 9);
        let text = s.to_string();
        assert!(text.starts_with("train: ") && text.contains("; test: ") && text.contains(&te.display().to_string()));
        let s = threshold_folder(&all, &th, ReadingKind::Calibrated, 25.0, false).unwrap();
        assert_eq!(
            s.to_string(),
            format!("Calibrated readings under 25 set to 0; 18 samples written to {}", th.display())
        );
        let back = Dataset::load(&th).unwrap();
        assert!(back.samples.iter().flat_map(|x| &x.calibrated).all(|&v| v == 0.0 || v >= 25.0));
    }
}
