//! Objects over time on the board, as a JSON script: the [`MotionScript`] that `device
//! simulate` plays and `data generate --motion script:FILE` records, and the [`PlacedObject`]
//! it yields. It lives here, below the data sets and the simulated device, so both read the
//! same file the same way.
//!
//! A script is a JSON array of entries, each holding from its time until the next entry's:
//!
//! ```json
//! [
//!   {"t": 0.0, "object": null},
//!   {"t": 1.0, "object": "A", "x": -20.0, "y": 15.0},
//!   {"t": 3.5, "object": "T", "x": 30.0, "y": -30.0, "angle_deg": 90.0},
//!   {"t": 6.0, "object": null}
//! ]
//! ```
//!
//! `t` is in seconds from the start (non-decreasing), `object` a catalogue name or `null` (the
//! board is empty), `x`/`y` the face's centre in board millimetres, `angle_deg` optional
//! (default 0). After the last entry the scene stays, or the script starts over with `loop`.

use std::path::Path;

/// One object resting on the board.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PlacedObject {
    /// Catalogue name (SPEC §2: A, B, H, J, L, S, T, Z, X, O, I).
    pub object: String,
    /// Centre of the contact face, board frame, mm.
    pub x: f64,
    /// Centre of the contact face, board frame, mm.
    pub y: f64,
    /// Rotation about the centre, degrees counter-clockwise.
    #[serde(default)]
    pub angle_deg: f64,
}

/// Why a script file was refused.
#[derive(Debug, thiserror::Error)]
pub enum ScriptError {
    /// The file could not be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The system's error.
        source: std::io::Error,
    },
    /// The file is larger than [`ncasense_fsio::limits::MOTION_SCRIPT`] (nothing past the
    /// limit was read) or is not UTF-8 text.
    #[error(transparent)]
    Unreadable(ncasense_fsio::ReadError),
    /// Not a JSON list of entries.
    #[error("{path}: line {line}, column {column}: {message}")]
    Json {
        /// The file.
        path: String,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
        /// What the parser said.
        message: String,
    },
    /// An entry's value is out of range.
    #[error("{path}: entry {index}: field {field}: {reason}")]
    Entry {
        /// The file.
        path: String,
        /// 0-based entry index.
        index: usize,
        /// The field.
        field: &'static str,
        /// What is wrong and what is accepted.
        reason: String,
    },
}

/// One entry of a script.
#[derive(Clone, Debug, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct ScriptEntry {
    /// Seconds from the start.
    pub t: f64,
    /// Catalogue name, or `None` for an empty board.
    pub object: Option<String>,
    /// Face centre, mm (ignored when `object` is `None`).
    #[serde(default)]
    pub x: f64,
    /// Face centre, mm.
    #[serde(default)]
    pub y: f64,
    /// Rotation, degrees.
    #[serde(default)]
    pub angle_deg: f64,
}

/// A validated script.
#[derive(Clone, Debug, PartialEq)]
pub struct MotionScript {
    entries: Vec<ScriptEntry>,
    looped: bool,
}

impl MotionScript {
    /// Parse and check a script; `origin` names it in errors, `known` says which object names
    /// the board can simulate.
    pub fn from_json_str(text: &str, origin: &str, known: impl Fn(&str) -> bool) -> Result<Self, ScriptError> {
        let entries: Vec<ScriptEntry> = serde_json::from_str(text).map_err(|e| ScriptError::Json {
            path: origin.into(),
            line: e.line(),
            column: e.column(),
            message: e.to_string(),
        })?;
        let bad = |index, field, reason: String| ScriptError::Entry { path: origin.into(), index, field, reason };
        if entries.is_empty() {
            return Err(bad(0, "t", "the script has no entry; give at least one".into()));
        }
        let mut last = 0.0;
        for (i, e) in entries.iter().enumerate() {
            if !e.t.is_finite() || e.t < last {
                return Err(bad(i, "t", format!("{} must be finite and >= the previous entry's {last}", e.t)));
            }
            last = e.t;
            if let Some(name) = &e.object {
                if !known(name) {
                    return Err(bad(i, "object", format!("unknown object {name:?}")));
                }
                for (field, v) in [("x", e.x), ("y", e.y), ("angle_deg", e.angle_deg)] {
                    if !v.is_finite() || v.abs() > 1e4 {
                        return Err(bad(i, field, format!("{v} is outside -10000..=10000")));
                    }
                }
            }
        }
        Ok(MotionScript { entries, looped: false })
    }

    /// Read a script file (at most [`ncasense_fsio::limits::MOTION_SCRIPT`]; reading stops at
    /// the limit).
    pub fn load(path: &Path, known: impl Fn(&str) -> bool) -> Result<Self, ScriptError> {
        let text = ncasense_fsio::limits::MOTION_SCRIPT.read_to_string(path).map_err(|e| match e {
            ncasense_fsio::ReadError::Io { path, source } => {
                ScriptError::Io { path: path.display().to_string(), source }
            }
            other => ScriptError::Unreadable(other),
        })?;
        Self::from_json_str(&text, &path.display().to_string(), known)
    }

    /// Start over after the last entry (the period is the last entry's time plus the gap
    /// before it, or 1 s for a single entry).
    pub fn looped(mut self, looped: bool) -> Self {
        self.looped = looped;
        self
    }

    /// The entries.
    pub fn entries(&self) -> &[ScriptEntry] {
        &self.entries
    }

    fn period(&self) -> f64 {
        let n = self.entries.len();
        let last = self.entries[n - 1].t;
        let gap = if n >= 2 { last - self.entries[n - 2].t } else { 1.0 };
        (last + gap.max(1e-3)).max(1e-3)
    }

    /// What lies on the board at `t` seconds.
    pub fn at(&self, t: f64) -> Option<PlacedObject> {
        let t = if self.looped { t.rem_euclid(self.period()) } else { t };
        let e = self.entries.iter().rev().find(|e| e.t <= t).unwrap_or(&self.entries[0]);
        if e.t > t {
            return None; // before the first entry: empty board
        }
        e.object.as_ref().map(|o| PlacedObject { object: o.clone(), x: e.x, y: e.y, angle_deg: e.angle_deg })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SCRIPT: &str = r#"[
        {"t": 0.5, "object": "A", "x": -20, "y": 15},
        {"t": 2.0, "object": "T", "x": 30, "y": -30, "angle_deg": 90},
        {"t": 3.0, "object": null}
    ]"#;

    #[test]
    fn script_holds_each_entry() {
        let s = MotionScript::from_json_str(SCRIPT, "s.json", |n| n == "A" || n == "T").unwrap();
        assert_eq!(s.at(0.0), None);
        assert_eq!(s.at(1.0).unwrap().x, -20.0);
        assert_eq!(s.at(2.5).unwrap().object, "T");
        assert_eq!(s.at(2.5).unwrap().angle_deg, 90.0);
        assert_eq!(s.at(10.0), None);
        let s = s.looped(true); // period 4 s
        assert_eq!(s.at(5.0).unwrap().object, "A");
    }

    /// A script file is read through the motion-script limit: `/dev/zero` and a file past
    /// 16 MiB are refused naming the limit, without growing memory past it.
    #[test]
    fn script_files_past_the_limit_are_refused() {
        let e = MotionScript::load(Path::new("/dev/zero"), |_| true).unwrap_err();
        assert!(matches!(e, ScriptError::Unreadable(_)), "{e:?}");
        assert!(e.to_string().contains("/dev/zero: larger than the 16 MiB limit for motion script"), "{e}");
        let dir = std::env::temp_dir().join(format!("ncasense-motion-limit-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let big = dir.join("big.json");
        std::fs::File::create(&big).unwrap().set_len(ncasense_fsio::limits::MOTION_SCRIPT.max_bytes + 1).unwrap();
        let e = MotionScript::load(&big, |_| true).unwrap_err();
        assert!(e.to_string().contains("big.json: larger than the 16 MiB limit"), "{e}");
        let ok = dir.join("ok.json");
        std::fs::write(&ok, SCRIPT).unwrap();
        assert_eq!(MotionScript::load(&ok, |_| true).unwrap().entries().len(), 3);
        let e = MotionScript::load(&dir.join("missing.json"), |_| true).unwrap_err();
        assert!(matches!(e, ScriptError::Io { .. }), "{e:?}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn bad_scripts_name_entry_and_field() {
        let known = |n: &str| n == "A";
        let e = MotionScript::from_json_str(SCRIPT, "s.json", known).unwrap_err();
        assert!(e.to_string().contains("entry 1: field object"), "{e}");
        let e = MotionScript::from_json_str(r#"[{"t": 2, "obj": "A"}]"#, "s.json", known).unwrap_err();
        assert!(matches!(e, ScriptError::Json { .. }), "{e}");
        let e = MotionScript::from_json_str(r#"[{"t": 2, "object": null}, {"t": 1, "object": null}]"#, "s", known)
            .unwrap_err();
        assert!(e.to_string().contains("entry 1: field t"), "{e}");
        let e = MotionScript::from_json_str("[]", "s", known).unwrap_err();
        assert!(e.to_string().contains("no entry"));
        let e = MotionScript::from_json_str("{", "s", known).unwrap_err();
        assert!(e.to_string().starts_with("s: line 1"), "{e}");
    }
}
