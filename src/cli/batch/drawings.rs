//! The drawings of a batch folder: `NAME.png` with `NAME_mask.png`, or a sub-folder `NAME/`
//! of layers (`l1.png`, `l1_mask.png`, ...). Problems that concern the whole batch (two
//! drawings with one name, the output folder inside the input folder) are refused before
//! anything runs; problems of one drawing (a sketch without its mask) are kept with it, so
//! the batch records that drawing as failed and runs the others.

use crate::{Error, Result};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Suffix of a mask's file stem: `NAME_mask.png` is the mask of `NAME.png`.
pub const MASK_SUFFIX: &str = "_mask";
/// Extension of the images of a batch folder.
const PNG: &str = ".png";

/// Where a drawing's images are.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Source {
    /// One layer: a sketch and its mask.
    Flat { sketch: PathBuf, mask: PathBuf },
    /// A folder of layers in the `--layers` layout.
    Layers(PathBuf),
    /// Something that cannot run; the message is recorded as the drawing's error.
    Broken(String),
}

/// One drawing of the batch: its name (the output sub-folder) and its images.
#[derive(Debug, Clone)]
pub struct Drawing {
    pub name: String,
    pub source: Source,
}

/// Every drawing of `input`, sorted by name. Hidden entries (`.NAME`) are skipped; so are
/// files that are not PNG images.
pub fn discover(input: &Path) -> Result<Vec<Drawing>> {
    let entries = std::fs::read_dir(input).map_err(|e| {
        Error::input(format!(
            "{}: cannot read the input folder: {e}",
            input.display()
        ))
    })?;
    let mut folders = Vec::new();
    let mut sketches = Vec::new();
    let mut masks = Vec::new();
    for entry in entries.flatten() {
        let file = entry.file_name().to_string_lossy().into_owned();
        if file.starts_with('.') {
            continue;
        }
        let path = entry.path();
        if path.is_dir() {
            folders.push(file);
        } else if let Some(stem) = file.strip_suffix(PNG) {
            match stem.strip_suffix(MASK_SUFFIX) {
                Some(base) => masks.push(base.to_string()),
                None => sketches.push(stem.to_string()),
            }
        }
    }
    let mut by_name: BTreeMap<String, Drawing> = BTreeMap::new();
    let mut add = |d: Drawing, what: &str| -> Result<()> {
        if let Some(first) = by_name.get(&d.name) {
            return Err(Error::input(format!(
                "{}: two drawings are named {:?} ({} and {what}); rename one",
                input.display(),
                d.name,
                describe(&first.source, &d.name)
            )));
        }
        by_name.insert(d.name.clone(), d);
        Ok(())
    };
    for name in &sketches {
        let sketch = input.join(format!("{name}{PNG}"));
        let mask = input.join(format!("{name}{MASK_SUFFIX}{PNG}"));
        let source = if masks.contains(name) {
            Source::Flat { sketch, mask }
        } else {
            Source::Broken(format!(
                "{}: the sketch has no mask {name}{MASK_SUFFIX}{PNG} beside it",
                sketch.display()
            ))
        };
        add(
            Drawing {
                name: name.clone(),
                source,
            },
            &format!("{name}{PNG}"),
        )?;
    }
    for name in masks.iter().filter(|m| !sketches.contains(m)) {
        let mask = input.join(format!("{name}{MASK_SUFFIX}{PNG}"));
        add(
            Drawing {
                name: name.clone(),
                source: Source::Broken(format!(
                    "{}: a mask without its sketch {name}{PNG}",
                    mask.display()
                )),
            },
            &format!("{name}{MASK_SUFFIX}{PNG}"),
        )?;
    }
    for name in &folders {
        add(
            Drawing {
                name: name.clone(),
                source: Source::Layers(input.join(name)),
            },
            &format!("the folder {name}/"),
        )?;
    }
    Ok(by_name.into_values().collect())
}

/// How a drawing's images are named, for the duplicate-name error.
fn describe(source: &Source, name: &str) -> String {
    match source {
        Source::Layers(_) => format!("the folder {name}/"),
        _ => format!("{name}{PNG}"),
    }
}

/// Refuses an output folder inside (or equal to) the input folder: the next batch would
/// take its results for drawings.
pub fn refuse_output_inside(input: &Path, out: &Path) -> Result<()> {
    let input_full = std::fs::canonicalize(input).map_err(|e| {
        Error::input(format!(
            "{}: cannot read the input folder: {e}",
            input.display()
        ))
    })?;
    let out_full = resolve(out);
    if out_full.starts_with(&input_full) {
        return Err(Error::input(format!(
            "--out {}: the output folder is inside the input folder {}; choose an output folder outside it",
            out.display(),
            input.display()
        )));
    }
    Ok(())
}

/// `path` made absolute through its nearest existing ancestor (it need not exist yet).
fn resolve(path: &Path) -> PathBuf {
    let absolute = if path.is_absolute() {
        path.to_path_buf()
    } else {
        std::env::current_dir()
            .map(|d| d.join(path))
            .unwrap_or_else(|_| path.to_path_buf())
    };
    let mut existing = absolute.as_path();
    let mut rest = Vec::new();
    loop {
        if let Ok(full) = std::fs::canonicalize(existing) {
            return rest.iter().rev().fold(full, |p, part| p.join(part));
        }
        match (existing.parent(), existing.file_name()) {
            (Some(parent), Some(name)) => {
                rest.push(name.to_os_string());
                existing = parent;
            }
            _ => return absolute,
        }
    }
}
