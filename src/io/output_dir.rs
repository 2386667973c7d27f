//! Output folders replaced whole (issue 16): a run writes into a fresh staging folder beside
//! OUT and swaps it in at the very end, so OUT holds either the previous complete result or
//! the new one, never a mix.
//!
//! - **Staging.** Everything goes to `PARENT/.NAME.bendfield-staging-PID`; [`OutputDir::commit`]
//!   moves OUT aside (`.NAME.bendfield-old-PID`), renames the staging folder to OUT and
//!   deletes the old one. A run that fails or is dropped removes its staging folder; one that
//!   is killed leaves it, and the next run into OUT removes it.
//! - **One writer.** An advisory lock on `PARENT/.NAME.bendfield-lock` (`File::try_lock`,
//!   released when the process ends, however it ends) makes a second concurrent run into
//!   the same OUT fail at once. Every clean-up happens under the lock, so nothing a live
//!   run is writing is ever removed.
//! - **Crash between the two renames.** If OUT is missing and an old folder of a dead run
//!   is there, the next run puts it back before anything else: the previous result is not
//!   lost.
//! - **Only our folders are replaced.** An existing, non-empty OUT without a run record of
//!   ours (`run.json` with `crate_version` and `command`, a scene's `scene.json`, or the
//!   `quads.json` of `bendfield quads`) is refused unless the caller forces it.

use crate::error::{Error, Result};
use std::fs::{self, File};
use std::path::{Path, PathBuf};

const STAGING: &str = "bendfield-staging";
const OLD: &str = "bendfield-old";
const LOCK: &str = "bendfield-lock";

/// An output folder being written: write into [`OutputDir::path`], then [`OutputDir::commit`].
#[derive(Debug)]
pub struct OutputDir {
    target: PathBuf,
    staging: PathBuf,
    /// Whether `commit` replaces an earlier result.
    replaces: bool,
    committed: bool,
    _lock: File,
}

impl OutputDir {
    /// Locks `target`, tidies what dead runs left beside it, checks that an existing
    /// `target` may be replaced (`force` skips the ownership check) and creates the staging
    /// folder.
    pub fn begin(target: &Path, force: bool) -> Result<OutputDir> {
        let name = target
            .file_name()
            .filter(|n| !n.is_empty() && *n != "." && *n != "..")
            .ok_or_else(|| {
                Error::input(format!(
                    "{}: the output folder needs a name (not . or ..)",
                    target.display()
                ))
            })?
            .to_string_lossy()
            .into_owned();
        let parent = match target.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        fs::create_dir_all(&parent).map_err(|e| Error::io(&parent, e))?;
        let lock_path = parent.join(format!(".{name}.{LOCK}"));
        let lock = File::options()
            .create(true)
            .truncate(false)
            .write(true)
            .open(&lock_path)
            .map_err(|e| {
                Error::input(format!(
                    "{}: cannot create the output folder's lock file {} ({e})",
                    target.display(),
                    lock_path.display()
                ))
            })?;
        match lock.try_lock() {
            Ok(()) => {}
            Err(fs::TryLockError::WouldBlock) => {
                return Err(Error::input(format!(
                    "{}: another bendfield run is writing this output folder (lock {}); wait for it or choose another --out",
                    target.display(),
                    lock_path.display()
                )))
            }
            Err(fs::TryLockError::Error(e)) => {
                return Err(Error::input(format!(
                    "{}: cannot lock the output folder ({e})",
                    target.display()
                )))
            }
        }
        // Under the lock: whatever staging or old folders exist belong to dead runs.
        let leftovers = leftovers(&parent, &name)?;
        if !target.exists() {
            // A run died between moving OUT aside and renaming its staging folder in:
            // restore the previous result.
            if let Some(old) = leftovers.iter().find(|(kind, _)| *kind == OLD) {
                fs::rename(&old.1, target).map_err(|e| Error::io(target, e))?;
            }
        }
        for (_, path) in &leftovers {
            if path.exists() {
                fs::remove_dir_all(path).map_err(|e| Error::io(path, e))?;
            }
        }
        let mut replaces = false;
        if target.exists() {
            if !target.is_dir() {
                return Err(Error::input(format!(
                    "{}: output path exists and is not a folder",
                    target.display()
                )));
            }
            let empty = fs::read_dir(target)
                .map_err(|e| Error::io(target, e))?
                .next()
                .is_none();
            if !empty && !force && !written_by_bendfield(target) {
                return Err(Error::input(format!(
                    "{}: the folder exists and was not written by bendfield (no run.json or scene.json of ours); choose another --out or pass --force to replace it",
                    target.display()
                )));
            }
            replaces = !empty;
        }
        let staging = parent.join(format!(".{name}.{STAGING}-{}", std::process::id()));
        fs::create_dir(&staging).map_err(|e| {
            Error::input(format!(
                "{}: cannot create the staging folder {} ({e})",
                target.display(),
                staging.display()
            ))
        })?;
        Ok(OutputDir {
            target: target.to_path_buf(),
            staging,
            replaces,
            committed: false,
            _lock: lock,
        })
    }

    /// Where the run writes: the staging folder.
    pub fn path(&self) -> &Path {
        &self.staging
    }

    /// The folder the result ends up in.
    pub fn target(&self) -> &Path {
        &self.target
    }

    /// Whether [`OutputDir::commit`] replaces an earlier result.
    pub fn replaces(&self) -> bool {
        self.replaces
    }

    /// Swaps the staging folder in for the target (saying so, through
    /// [`crate::progress::note`], when that replaces an earlier result).
    pub fn commit(mut self) -> Result<()> {
        if self.replaces {
            crate::progress::note(&format!(
                "replacing the earlier result in {}",
                self.target.display()
            ));
        }
        let parent = self
            .staging
            .parent()
            .map(Path::to_path_buf)
            .unwrap_or_else(|| PathBuf::from("."));
        let name = self
            .target
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let old = parent.join(format!(".{name}.{OLD}-{}", std::process::id()));
        let had_target = self.target.exists();
        if had_target {
            fs::rename(&self.target, &old).map_err(|e| Error::io(&self.target, e))?;
        }
        if let Err(e) = fs::rename(&self.staging, &self.target) {
            if had_target {
                let _ = fs::rename(&old, &self.target);
            }
            return Err(Error::io(&self.target, e));
        }
        self.committed = true;
        if had_target {
            fs::remove_dir_all(&old).map_err(|e| Error::io(&old, e))?;
        }
        Ok(())
    }
}

impl Drop for OutputDir {
    fn drop(&mut self) {
        if !self.committed {
            let _ = fs::remove_dir_all(&self.staging);
        }
    }
}

/// Staging and old folders of earlier runs into `PARENT/NAME`: (kind, path).
fn leftovers(parent: &Path, name: &str) -> Result<Vec<(&'static str, PathBuf)>> {
    let mut found = Vec::new();
    let entries = fs::read_dir(parent).map_err(|e| Error::io(parent, e))?;
    for entry in entries.flatten() {
        let file = entry.file_name().to_string_lossy().into_owned();
        for kind in [STAGING, OLD] {
            let prefix = format!(".{name}.{kind}-");
            if file
                .strip_prefix(&prefix)
                .is_some_and(|pid| !pid.is_empty() && pid.bytes().all(|b| b.is_ascii_digit()))
            {
                found.push((kind, entry.path()));
            }
        }
    }
    found.sort();
    Ok(found)
}

/// Whether `dir` holds a run record of ours (`run.json` with `crate_version` and `command`),
/// a synthetic scene of ours (`scene.json` with `checks`) or a quad mesh of ours
/// (`quads.json` with `crate_version` and `command`).
pub fn written_by_bendfield(dir: &Path) -> bool {
    let has = |file: &str, keys: &[&str]| {
        fs::read(dir.join(file))
            .ok()
            .and_then(|b| serde_json::from_slice::<serde_json::Value>(&b).ok())
            .is_some_and(|v| keys.iter().all(|k| v.get(k).is_some()))
    };
    has("run.json", &["crate_version", "command"])
        || has("scene.json", &["surface", "checks"])
        || has("quads.json", &["crate_version", "command"])
}

/// Refuses an input file or folder inside the output folder `target`: replacing the folder
/// would delete it (and a replay could no longer find it).
pub fn refuse_inputs_inside(target: &Path, inputs: &[(&str, &Path)]) -> Result<()> {
    let Ok(out) = fs::canonicalize(target) else {
        return Ok(()); // not there yet: nothing can be inside it
    };
    for (what, path) in inputs {
        if let Ok(p) = fs::canonicalize(path) {
            if p.starts_with(&out) {
                return Err(Error::input(format!(
                    "{}: the {what} is inside the output folder {}, which the run replaces; move it or choose another --out",
                    path.display(),
                    target.display()
                )));
            }
        }
    }
    Ok(())
}
