//! Atomic output: write to a temporary name in the destination folder, then rename.

use crate::error::{Error, Result};
use std::fs;
use std::io::{BufWriter, Write};
use std::path::Path;

/// Writes `path` by calling `fill` on a buffered writer to a temporary file beside it and
/// renaming it into place. On any error the temporary file is removed and `path` is
/// untouched.
pub fn write_atomic<F>(path: &Path, fill: F) -> Result<()>
where
    F: FnOnce(&mut dyn Write) -> std::io::Result<()>,
{
    if super::memory_folder::is_under_root(path) {
        // A memory folder's file: the same bytes, kept in memory.
        let mut bytes = Vec::new();
        fill(&mut bytes).map_err(|e| Error::io(path, e))?;
        return match super::memory_folder::store(path, bytes) {
            None => Ok(()),
            Some(_) => Err(Error::io(
                path,
                std::io::Error::other("the memory folder is closed"),
            )),
        };
    }
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let name = path
        .file_name()
        .ok_or_else(|| Error::input(format!("{}: not a file name", path.display())))?;
    let tmp = dir.join(format!(
        ".{}.tmp-{}",
        name.to_string_lossy(),
        std::process::id()
    ));
    let result = (|| -> std::io::Result<()> {
        let file = fs::File::create(&tmp)?;
        let mut w = BufWriter::new(file);
        fill(&mut w)?;
        w.flush()?;
        w.into_inner().map_err(|e| e.into_error())?.sync_all()?;
        fs::rename(&tmp, path)
    })();
    if let Err(e) = result {
        let _ = fs::remove_file(&tmp);
        return Err(Error::io(path, e));
    }
    Ok(())
}

/// Creates `dir` (and parents) and checks that a file can be written in it, so that a run
/// is refused before any computation when its outputs could not be saved.
pub fn ensure_output_dir(dir: &Path) -> Result<()> {
    if super::memory_folder::is_under_root(dir) {
        return match super::memory_folder::is_memory_path(dir) {
            true => Ok(()),
            false => Err(Error::input(format!(
                "{}: the memory folder is closed",
                dir.display()
            ))),
        };
    }
    if dir.exists() && !dir.is_dir() {
        return Err(Error::input(format!(
            "{}: output path exists and is not a folder",
            dir.display()
        )));
    }
    fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let probe = dir.join(format!(".bendfield-write-probe-{}", std::process::id()));
    fs::write(&probe, b"").map_err(|e| {
        Error::input(format!(
            "{}: output folder is not writable ({e})",
            dir.display()
        ))
    })?;
    let _ = fs::remove_file(&probe);
    Ok(())
}
