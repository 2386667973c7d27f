//! The `--json` final summary: one JSON object on stdout, so that a script reads the
//! result of a command without parsing the human lines (which `--json` replaces). Its
//! fields are those of the run record (`run.json`), cut down to what a caller acts on:
//! where the outputs are, what each stage cost and reached, and the warnings.

use crate::pipeline::RunRecord;
use serde_json::{json, Value};
use std::path::Path;

/// The summary of a run record written into `out`.
pub fn of_record(out: &Path, record: &RunRecord) -> Value {
    let stages: Vec<Value> = record
        .stages
        .iter()
        .map(|s| {
            json!({
                "name": s.name,
                "solver": s.solver,
                "iterations": s.iterations,
                "seconds": s.seconds.get("total").copied(),
                "energy_after": s.energy_after,
                "max_constraint_violation": s.max_constraint_violation,
            })
        })
        .collect();
    json!({
        "command": record.command,
        "out": out.display().to_string(),
        "run_json": out.join("run.json").display().to_string(),
        "outputs": record.outputs,
        "image_size": record.image_size,
        "masked_pixels": record.masked_pixels,
        "constrained_pixels": record.constrained_pixels,
        "singularities": record.singularities.len(),
        "layers": record.layers.len(),
        "stages": stages,
        "warnings": record.warnings,
    })
}

/// The files under `dir` (relative, `/`-separated, sorted): the outputs of a command that
/// keeps no run record (`synth`).
pub fn files_under(dir: &Path) -> Vec<String> {
    fn walk(root: &Path, dir: &Path, into: &mut Vec<String>) {
        let Ok(entries) = std::fs::read_dir(dir) else {
            return;
        };
        for e in entries.flatten() {
            let path = e.path();
            if path.is_dir() {
                walk(root, &path, into);
            } else if let Ok(rel) = path.strip_prefix(root) {
                let parts: Vec<String> = rel
                    .components()
                    .map(|c| c.as_os_str().to_string_lossy().into_owned())
                    .collect();
                into.push(parts.join("/"));
            }
        }
    }
    let mut files = Vec::new();
    walk(dir, dir, &mut files);
    files.sort();
    files
}

/// Prints the summary as one line on stdout.
pub fn print(summary: &Value) {
    println!("{summary}");
}
