//! An output folder held in memory: the run's writers take a folder path, and a
//! [`MemoryFolder`]'s path is one that [`super::write_atomic`] recognizes and fills into
//! memory instead of the disk. An in-memory run (the Python binding) thereby keeps exactly
//! the bytes the command line would write, through the same writers, without a second
//! writer API to keep in step.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

/// The files written under a memory folder: path relative to the folder ('/'-separated,
/// e.g. `layer_1/u.npy`) to the file's bytes, in name order.
pub type MemoryFiles = BTreeMap<String, Vec<u8>>;

type Shared = Arc<Mutex<MemoryFiles>>;

/// The open memory folders (root path, files). A handful at most: one per run in flight.
static OPEN: Mutex<Vec<(PathBuf, Shared)>> = Mutex::new(Vec::new());
static NEXT: AtomicU64 = AtomicU64::new(0);

/// The root of every memory folder's path. It is never created on disk: the writers never
/// reach the file system for it while its folder is open.
const ROOT: &str = "<bendfield memory folder>";

/// A folder whose files stay in memory while it is open (until [`MemoryFolder::into_files`]
/// or drop). Give [`MemoryFolder::path`] to any writer of the crate.
#[derive(Debug)]
pub struct MemoryFolder {
    path: PathBuf,
    files: Shared,
}

impl MemoryFolder {
    /// Opens a new, empty memory folder with a path no other folder has.
    pub fn new() -> Self {
        let n = NEXT.fetch_add(1, Ordering::Relaxed);
        let path = Path::new(ROOT).join(format!("{}-{n}", std::process::id()));
        let files = Shared::default();
        lock(&OPEN).push((path.clone(), files.clone()));
        MemoryFolder { path, files }
    }

    /// The folder's path, for the writers.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Closes the folder and returns its files.
    pub fn into_files(self) -> MemoryFiles {
        let files = std::mem::take(&mut *lock(&self.files));
        drop(self);
        files
    }
}

impl Default for MemoryFolder {
    fn default() -> Self {
        Self::new()
    }
}

impl Drop for MemoryFolder {
    fn drop(&mut self) {
        lock(&OPEN).retain(|(p, _)| p != &self.path);
    }
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// The open memory folder `path` lies in, and `path` relative to it; None for a path on
/// disk.
fn folder_of(path: &Path) -> Option<(Shared, String)> {
    if !path.starts_with(ROOT) {
        return None;
    }
    let open = lock(&OPEN);
    open.iter().find_map(|(root, files)| {
        let rest = path.strip_prefix(root).ok()?;
        let name: Vec<String> = rest
            .components()
            .map(|c| c.as_os_str().to_string_lossy().into_owned())
            .collect();
        Some((files.clone(), name.join("/")))
    })
}

/// Whether `dir` is (inside) an open memory folder: such folders need no creation.
pub(super) fn is_memory_path(dir: &Path) -> bool {
    folder_of(dir).is_some()
}

/// Stores `bytes` as the file `path` when it lies in an open memory folder; returns the
/// bytes back otherwise (the caller writes them to disk).
pub(super) fn store(path: &Path, bytes: Vec<u8>) -> Option<Vec<u8>> {
    match folder_of(path) {
        Some((files, name)) => {
            lock(&files).insert(name, bytes);
            None
        }
        None => Some(bytes),
    }
}

/// Whether `path` is a memory path (open or not): writes to a closed folder's path must
/// fail rather than create a folder named after [`ROOT`] on disk.
pub(super) fn is_under_root(path: &Path) -> bool {
    path.starts_with(ROOT)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writers_fill_the_folder_and_touch_no_disk() {
        let folder = MemoryFolder::new();
        crate::io::json::write_json(&folder.path().join("a.json"), &[1, 2]).unwrap();
        crate::io::ensure_output_dir(&folder.path().join("layer_1")).unwrap();
        crate::io::npy::write_f32(&folder.path().join("layer_1/u.npy"), &[2], &[1.0, 2.0]).unwrap();
        assert!(!Path::new(ROOT).exists());
        let files = folder.into_files();
        assert_eq!(
            files.keys().collect::<Vec<_>>(),
            ["a.json", "layer_1/u.npy"]
        );
        assert_eq!(files["a.json"], b"[\n  1,\n  2\n]\n");
    }

    #[test]
    fn a_closed_folder_refuses_writes() {
        let folder = MemoryFolder::new();
        let path = folder.path().join("late.json");
        drop(folder);
        assert!(crate::io::json::write_json(&path, &1).is_err());
        assert!(!Path::new(ROOT).exists());
    }
}
