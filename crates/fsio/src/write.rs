//! Atomic, input-safe writes. An output is first checked against the command's inputs (the
//! same file or folder, or a folder holding one, compared as canonical paths, is refused) and
//! against what already lies there (replaced only with `force`); then it is written into a
//! temporary sibling `.<name>.tmp-<pid>`, synced to disk and renamed into place, so an
//! interrupted command leaves the old output or the new one.
//!
//! Replacing an existing folder takes two renames (the old one aside to `.<name>.old-<pid>`,
//! the new one into place, then the old one removed); a crash between them leaves the old
//! output under that name, never a mix.

use std::io::Write;
use std::path::{Component, Path, PathBuf};

/// Why an output could not be written.
#[derive(Debug, thiserror::Error)]
pub enum WriteError {
    /// A file or folder could not be created, written, synced or renamed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The path.
        path: PathBuf,
        /// What the operating system said.
        source: std::io::Error,
    },
    /// The output is one of the command's inputs, or a folder holding one.
    #[error("refusing to write {} onto the input {}: choose another output", output.display(), input.display())]
    OntoInput {
        /// The output as given.
        output: PathBuf,
        /// The input it would overwrite, as given.
        input: PathBuf,
    },
    /// Something already lies at the output and `force` was not given.
    #[error("{} already exists: pass --force to replace it", path.display())]
    Exists {
        /// The output.
        path: PathBuf,
    },
    /// The output path names no file or folder (`/`, `..`, empty).
    #[error("{:?} is not a path a file or folder can be written to", path.display().to_string())]
    NoName {
        /// The path as given.
        path: PathBuf,
    },
}

impl WriteError {
    /// The path the error is about and an [`std::io::Error`] saying what went wrong, for
    /// callers whose own error type carries `(path, io::Error)`: an [`WriteError::Io`] gives
    /// its own parts, any other kind becomes an `InvalidInput` error with this error's message.
    pub fn into_path_and_io(self) -> (PathBuf, std::io::Error) {
        match self {
            WriteError::Io { path, source } => (path, source),
            WriteError::OntoInput { ref output, .. } => (output.clone(), self.invalid_input()),
            WriteError::Exists { ref path } | WriteError::NoName { ref path } => (path.clone(), self.invalid_input()),
        }
    }

    fn invalid_input(&self) -> std::io::Error {
        std::io::Error::new(std::io::ErrorKind::InvalidInput, self.to_string())
    }
}

fn io_error(path: &Path) -> impl FnOnce(std::io::Error) -> WriteError + '_ {
    move |source| WriteError::Io { path: path.to_path_buf(), source }
}

/// `path` made absolute with its symbolic links resolved; a path that does not exist yet is
/// its nearest existing ancestor's canonical path with the rest appended.
fn canonical(path: &Path) -> PathBuf {
    let absolute = if path.is_absolute() {
        path.to_path_buf()
    } else {
        std::env::current_dir().map(|d| d.join(path)).unwrap_or_else(|_| path.to_path_buf())
    };
    let mut rest = Vec::new();
    let mut head = absolute.as_path();
    loop {
        if let Ok(c) = head.canonicalize() {
            let mut out = c;
            for part in rest.iter().rev() {
                out.push(part);
            }
            return out;
        }
        match (head.parent(), head.file_name()) {
            (Some(parent), Some(name)) => {
                rest.push(name.to_os_string());
                head = parent;
            }
            _ => return absolute,
        }
    }
}

/// Whether something other than an empty folder lies at `path` (a symbolic link counts,
/// whatever it points to).
fn occupied(path: &Path) -> bool {
    match std::fs::symlink_metadata(path) {
        Err(_) => false,
        Ok(m) if m.is_dir() => std::fs::read_dir(path).map_or(true, |mut d| d.next().is_some()),
        Ok(_) => true,
    }
}

/// Check, before any work, that `output` may be written: it is not one of `inputs` nor a
/// folder holding one (compared as canonical paths, so `./x`, `x/` and a link to `x` are `x`),
/// and nothing but an empty folder lies there unless `force`.
pub fn check_output(output: &Path, inputs: &[&Path], force: bool) -> Result<(), WriteError> {
    if output.file_name().is_none() || output.components().next_back() == Some(Component::ParentDir) {
        return Err(WriteError::NoName { path: output.to_path_buf() });
    }
    let out = canonical(output);
    for input in inputs {
        if canonical(input).starts_with(&out) {
            return Err(WriteError::OntoInput { output: output.to_path_buf(), input: input.to_path_buf() });
        }
    }
    if !force && occupied(output) {
        return Err(WriteError::Exists { path: output.to_path_buf() });
    }
    Ok(())
}

/// `.<name>.<tag>-<pid>` next to `target`.
fn sibling(target: &Path, tag: &str) -> Result<PathBuf, WriteError> {
    let name = target.file_name().ok_or_else(|| WriteError::NoName { path: target.to_path_buf() })?;
    let mut s = std::ffi::OsString::from(".");
    s.push(name);
    s.push(format!(".{tag}-{}", std::process::id()));
    Ok(target.with_file_name(s))
}

/// Write `bytes` to a new temporary sibling of `path` (`.<name>.tmp-<pid>`) and sync it; the
/// sibling is removed again when the write fails.
fn write_temp_sibling(path: &Path, bytes: &[u8]) -> Result<PathBuf, WriteError> {
    let temp = sibling(path, "tmp")?;
    let written = std::fs::File::create(&temp).and_then(|mut f| {
        f.write_all(bytes)?;
        f.sync_all()
    });
    match written {
        Ok(()) => Ok(temp),
        Err(source) => {
            let _ = std::fs::remove_file(&temp);
            Err(WriteError::Io { path: temp, source })
        }
    }
}

fn remove_any(path: &Path) -> std::io::Result<()> {
    match std::fs::symlink_metadata(path) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(e),
        Ok(m) if m.is_dir() => std::fs::remove_dir_all(path),
        Ok(_) => std::fs::remove_file(path),
    }
}

/// Sync a file or folder to disk.
fn sync(path: &Path) -> Result<(), WriteError> {
    std::fs::File::open(path).and_then(|f| f.sync_all()).map_err(io_error(path))
}

/// Put `temp` at `target`: moved aside and removed when `target` exists.
fn rename_into_place(temp: &Path, target: &Path) -> Result<(), WriteError> {
    if std::fs::symlink_metadata(target).is_ok() {
        let old = sibling(target, "old")?;
        remove_any(&old).map_err(io_error(&old))?;
        std::fs::rename(target, &old).map_err(io_error(target))?;
        std::fs::rename(temp, target).map_err(|source| {
            // Put the old output back rather than leave nothing there.
            let _ = std::fs::rename(&old, target);
            WriteError::Io { path: target.to_path_buf(), source }
        })?;
        remove_any(&old).map_err(io_error(&old))?;
    } else {
        std::fs::rename(temp, target).map_err(io_error(target))?;
    }
    let parent = target.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    sync(parent)
}

/// A folder written in a temporary sibling and renamed into place by [`AtomicDir::commit`];
/// dropped without a commit, the temporary folder is removed and the target left as it was.
#[derive(Debug)]
pub struct AtomicDir {
    target: PathBuf,
    temp: PathBuf,
    committed: bool,
}

impl AtomicDir {
    /// Check `target` with [`check_output`] and create the empty temporary folder
    /// `.<name>.tmp-<pid>` beside it (its parents created as needed).
    pub fn create(target: &Path, inputs: &[&Path], force: bool) -> Result<AtomicDir, WriteError> {
        check_output(target, inputs, force)?;
        let temp = sibling(target, "tmp")?;
        remove_any(&temp).map_err(io_error(&temp))?;
        std::fs::create_dir_all(&temp).map_err(io_error(&temp))?;
        Ok(AtomicDir { target: target.to_path_buf(), temp, committed: false })
    }

    /// The temporary folder to write into.
    pub fn path(&self) -> &Path {
        &self.temp
    }

    /// The folder it becomes on commit.
    pub fn target(&self) -> &Path {
        &self.target
    }

    /// Sync every file of the temporary folder and the folder itself, then rename it into
    /// place (replacing what was there: [`AtomicDir::create`] already checked `force`).
    pub fn commit(mut self) -> Result<(), WriteError> {
        let entries = std::fs::read_dir(&self.temp).map_err(io_error(&self.temp))?;
        for entry in entries {
            let path = entry.map_err(io_error(&self.temp))?.path();
            if path.is_file() {
                sync(&path)?;
            }
        }
        sync(&self.temp)?;
        rename_into_place(&self.temp, &self.target)?;
        self.committed = true;
        Ok(())
    }
}

impl Drop for AtomicDir {
    fn drop(&mut self) {
        if !self.committed {
            let _ = remove_any(&self.temp);
        }
    }
}

/// Write `bytes` to the file `path` through a temporary sibling `.<name>.tmp-<pid>` (synced,
/// then renamed over), after [`check_output`] against `inputs` and `force`.
pub fn write_atomically(path: &Path, bytes: &[u8], inputs: &[&Path], force: bool) -> Result<(), WriteError> {
    check_output(path, inputs, force)?;
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).map_err(io_error(parent))?;
    }
    let temp = write_temp_sibling(path, bytes)?;
    rename_into_place(&temp, path).inspect_err(|_| {
        let _ = std::fs::remove_file(&temp);
    })
}

/// Write `bytes` to the file `path`, replacing a file already there, so that an interrupted
/// write never leaves a truncated file: the bytes go into a temporary sibling
/// `.<name>.tmp-<pid>`, are synced, and the sibling is renamed over `path` (one `rename`, atomic
/// on the same file system: readers see the old file or the new one). Missing parent folders
/// are created. Unlike [`write_atomically`] there is no input or `--force` check: this is for
/// outputs that are overwritten by design (a model or calibration saved again); a folder at
/// `path` is refused ([`WriteError::Io`] from the rename), never replaced.
pub fn replace_file_atomically(path: &Path, bytes: &[u8]) -> Result<(), WriteError> {
    if path.file_name().is_none() || path.components().next_back() == Some(Component::ParentDir) {
        return Err(WriteError::NoName { path: path.to_path_buf() });
    }
    let parent = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    std::fs::create_dir_all(parent).map_err(io_error(parent))?;
    let temp = write_temp_sibling(path, bytes)?;
    if let Err(source) = std::fs::rename(&temp, path) {
        let _ = std::fs::remove_file(&temp);
        return Err(WriteError::Io { path: path.to_path_buf(), source });
    }
    sync(parent)
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Scratch(PathBuf);
    impl Scratch {
        fn new(tag: &str) -> Self {
            let p = std::env::temp_dir().join(format!("ncasense-fsio-write-{tag}-{}", std::process::id()));
            let _ = std::fs::remove_dir_all(&p);
            std::fs::create_dir_all(&p).unwrap();
            Scratch(p)
        }
    }
    impl Drop for Scratch {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }

    #[test]
    fn an_output_equal_to_or_holding_an_input_is_refused() {
        let s = Scratch::new("input");
        let data = s.0.join("set");
        std::fs::create_dir_all(&data).unwrap();
        let dotted = s.0.join(".").join("set/");
        let e = check_output(&dotted, &[&data], true).unwrap_err();
        assert!(matches!(e, WriteError::OntoInput { .. }), "{e:?}");
        assert!(e.to_string().contains("onto the input"), "{e}");
        let e = check_output(&s.0, &[&data], true).unwrap_err();
        assert!(matches!(e, WriteError::OntoInput { .. }), "a folder holding the input: {e:?}");
        std::os::unix::fs::symlink(&data, s.0.join("link")).unwrap();
        assert!(matches!(check_output(&s.0.join("link"), &[&data], true), Err(WriteError::OntoInput { .. })));
        check_output(&s.0.join("other"), &[&data], false).unwrap();
        check_output(&data.join("inside"), &[&data], false).unwrap();
        assert!(matches!(check_output(Path::new("/"), &[], true), Err(WriteError::NoName { .. })));
    }

    #[test]
    fn an_existing_output_needs_force_an_empty_folder_does_not() {
        let s = Scratch::new("exists");
        let out = s.0.join("out");
        check_output(&out, &[], false).unwrap();
        std::fs::create_dir(&out).unwrap();
        check_output(&out, &[], false).unwrap();
        std::fs::write(out.join("f"), "x").unwrap();
        let e = check_output(&out, &[], false).unwrap_err();
        assert!(e.to_string().contains("--force"), "{e}");
        check_output(&out, &[], true).unwrap();
    }

    #[test]
    fn atomic_dir_replaces_on_commit_and_leaves_the_old_on_drop() {
        let s = Scratch::new("atomic");
        let out = s.0.join("out");
        std::fs::create_dir(&out).unwrap();
        std::fs::write(out.join("old.txt"), "old").unwrap();
        assert!(matches!(AtomicDir::create(&out, &[], false), Err(WriteError::Exists { .. })));

        let d = AtomicDir::create(&out, &[], true).unwrap();
        let temp = d.path().to_path_buf();
        assert_eq!(temp.file_name().unwrap().to_string_lossy(), format!(".out.tmp-{}", std::process::id()));
        std::fs::write(temp.join("new.txt"), "new").unwrap();
        drop(d);
        assert!(!temp.exists());
        assert_eq!(std::fs::read_to_string(out.join("old.txt")).unwrap(), "old");

        let d = AtomicDir::create(&out, &[], true).unwrap();
        std::fs::write(d.path().join("new.txt"), "new").unwrap();
        d.commit().unwrap();
        assert!(!out.join("old.txt").exists() && !temp.exists());
        assert_eq!(std::fs::read_to_string(out.join("new.txt")).unwrap(), "new");
        let left: Vec<_> = std::fs::read_dir(&s.0).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(left, vec![std::ffi::OsString::from("out")], "no temporary or old folder is left");
    }

    #[test]
    fn write_atomically_creates_refuses_and_replaces() {
        let s = Scratch::new("file");
        let f = s.0.join("sub/a.json");
        write_atomically(&f, b"one", &[], false).unwrap();
        assert_eq!(std::fs::read(&f).unwrap(), b"one");
        assert!(matches!(write_atomically(&f, b"two", &[], false), Err(WriteError::Exists { .. })));
        assert!(matches!(write_atomically(&f, b"two", &[&f], true), Err(WriteError::OntoInput { .. })));
        write_atomically(&f, b"two", &[], true).unwrap();
        assert_eq!(std::fs::read(&f).unwrap(), b"two");
        assert_eq!(std::fs::read_dir(s.0.join("sub")).unwrap().count(), 1);
    }

    #[test]
    fn replace_file_atomically_overwrites_a_file_and_leaves_no_temporary() {
        let s = Scratch::new("replace");
        let f = s.0.join("deep/model.safetensors");
        replace_file_atomically(&f, b"first").unwrap();
        replace_file_atomically(&f, b"second").unwrap();
        assert_eq!(std::fs::read(&f).unwrap(), b"second");
        let names: Vec<_> = std::fs::read_dir(s.0.join("deep")).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(names, vec![std::ffi::OsString::from("model.safetensors")], "no temporary sibling is left");
        // A folder is not replaced, and what it holds survives.
        let dir = s.0.join("folder");
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("keep"), b"k").unwrap();
        let e = replace_file_atomically(&dir, b"x").unwrap_err();
        assert!(matches!(e, WriteError::Io { .. }), "{e:?}");
        assert_eq!(std::fs::read(dir.join("keep")).unwrap(), b"k");
        assert_eq!(std::fs::read_dir(&s.0).unwrap().count(), 2, "no temporary sibling beside the folder");
        assert!(matches!(replace_file_atomically(Path::new("/"), b"x"), Err(WriteError::NoName { .. })));
    }

    /// An interrupted save (the temporary file written, the rename never done, as when the
    /// process is killed in between) leaves the old file whole.
    #[test]
    fn an_interrupted_replacement_leaves_the_old_file() {
        let s = Scratch::new("interrupted");
        let f = s.0.join("calibration.json");
        replace_file_atomically(&f, b"old and whole").unwrap();
        let temp = sibling(&f, "tmp").unwrap();
        std::fs::write(&temp, b"new but trunc").unwrap();
        assert_eq!(std::fs::read(&f).unwrap(), b"old and whole");
        // The next save overwrites the stale temporary file.
        replace_file_atomically(&f, b"new").unwrap();
        assert_eq!(std::fs::read(&f).unwrap(), b"new");
        assert!(!temp.exists());
    }
}
