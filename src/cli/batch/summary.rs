//! `summary.csv` of a batch: one row per drawing, sorted by name, with the stage timings
//! as columns (in the order the stages ran), written atomically once every drawing is done.

use serde_json::Value;
use std::path::Path;

/// How a drawing ended.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Status {
    Ok,
    /// Not run: `--resume` found a finished run of the same inputs and spec.
    Resumed,
    Failed(String),
}

impl Status {
    fn word(&self) -> &'static str {
        match self {
            Status::Ok => "ok",
            Status::Resumed => "skipped (resumed)",
            Status::Failed(_) => "failed",
        }
    }
}

/// One row of summary.csv.
#[derive(Debug, Clone)]
pub struct Row {
    pub drawing: String,
    pub status: Status,
    /// Wall-clock seconds of this batch's run of the drawing (none when not run).
    pub seconds: Option<f64>,
    /// From the drawing's run record (this run's, or the earlier one when resumed).
    pub pixels: Option<u64>,
    /// Seconds per stage (summed over layers), in the order the stages ran.
    pub stages: Vec<(String, f64)>,
    pub singularities: Option<usize>,
    pub warnings: Option<usize>,
}

impl Row {
    /// A row with the figures of `record` (run.json as JSON).
    pub fn from_record(drawing: &str, status: Status, seconds: Option<f64>, record: &Value) -> Row {
        let mut stages = Vec::new();
        stage_seconds(record, &mut stages);
        let count = |key: &str| record.get(key).and_then(Value::as_array).map(Vec::len);
        Row {
            drawing: drawing.to_string(),
            status,
            seconds,
            pixels: record.get("masked_pixels").and_then(Value::as_u64),
            stages,
            singularities: count("singularities"),
            warnings: count("warnings"),
        }
    }

    /// A row of a drawing that failed, with its error line.
    pub fn failed(drawing: &str, seconds: Option<f64>, error: String) -> Row {
        Row {
            drawing: drawing.to_string(),
            status: Status::Failed(error),
            seconds,
            pixels: None,
            stages: Vec::new(),
            singularities: None,
            warnings: None,
        }
    }
}

/// Adds each stage's `seconds.total` of `record` and of its layers to `out`, summing
/// stages of the same name.
fn stage_seconds(record: &Value, out: &mut Vec<(String, f64)>) {
    for stage in record
        .get("stages")
        .and_then(Value::as_array)
        .into_iter()
        .flatten()
    {
        let Some(name) = stage.get("name").and_then(Value::as_str) else {
            continue;
        };
        let seconds = stage
            .get("seconds")
            .and_then(|s| s.get("total"))
            .and_then(Value::as_f64)
            .unwrap_or(0.0);
        match out.iter_mut().find(|(n, _)| n == name) {
            Some((_, s)) => *s += seconds,
            None => out.push((name.to_string(), seconds)),
        }
    }
    for layer in record
        .get("layers")
        .and_then(Value::as_array)
        .into_iter()
        .flatten()
    {
        stage_seconds(layer, out);
    }
}

/// A CSV field, quoted when it holds a comma, a quote or a line break.
fn field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// Seconds with millisecond resolution.
fn secs(s: f64) -> String {
    format!("{s:.3}")
}

/// The CSV text of `rows` (sorted by drawing): drawing, pixels, seconds, one
/// `STAGE_seconds` column per stage, singularities, warnings, status, error.
pub fn csv(rows: &[Row]) -> String {
    let mut stage_names: Vec<&str> = Vec::new();
    for row in rows {
        for (name, _) in &row.stages {
            if !stage_names.contains(&name.as_str()) {
                stage_names.push(name);
            }
        }
    }
    let mut header = vec!["drawing".to_string(), "pixels".into(), "seconds".into()];
    header.extend(stage_names.iter().map(|n| format!("{n}_seconds")));
    header.extend(["singularities", "warnings", "status", "error"].map(String::from));
    let mut text = header.join(",") + "\n";
    let opt = |v: Option<String>| v.unwrap_or_default();
    for row in rows {
        let mut cells = vec![
            field(&row.drawing),
            opt(row.pixels.map(|p| p.to_string())),
            opt(row.seconds.map(secs)),
        ];
        for name in &stage_names {
            cells.push(opt(row
                .stages
                .iter()
                .find(|(n, _)| n == name)
                .map(|(_, s)| secs(*s))));
        }
        cells.push(opt(row.singularities.map(|n| n.to_string())));
        cells.push(opt(row.warnings.map(|n| n.to_string())));
        cells.push(row.status.word().to_string());
        cells.push(match &row.status {
            Status::Failed(e) => field(e),
            _ => String::new(),
        });
        text += &(cells.join(",") + "\n");
    }
    text
}

/// Writes summary.csv into `out` atomically.
pub fn write(out: &Path, rows: &[Row]) -> crate::Result<()> {
    let text = csv(rows);
    crate::io::atomic::write_atomic(&out.join("summary.csv"), |w| w.write_all(text.as_bytes()))
}
