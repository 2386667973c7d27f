//! `bendfield batch INPUT_DIR --out OUT_DIR [--jobs N] [--resume]`: every drawing of a
//! folder ([`drawings`]) run as `bendfield run` would run it, into `OUT_DIR/NAME/`, up to
//! `--jobs` at a time, then `OUT_DIR/summary.csv` ([`summary`]). A drawing that fails is
//! recorded with its error line and the others still run; the command fails (exit 1) at the
//! end when any did. Each run's outputs are the same as a one-by-one `bendfield run`'s:
//! runs share nothing but the rayon pool, whose kernels give the same result for any
//! thread count.

pub mod drawings;
pub mod resume;
pub mod summary;

use super::run::{self, PresetArg, RunArgs, StageArg};
use crate::spec::Registry;
use crate::{Error, Result};
use clap::Args;
use drawings::{Drawing, Source};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Instant;
use summary::{Row, Status};

/// Most drawings run at once.
pub const MAX_JOBS: usize = 256;

#[derive(Args, Debug)]
pub struct BatchArgs {
    /// The folder of drawings: NAME.png with NAME_mask.png, or a sub-folder NAME/ of
    /// layers (l1.png, l1_mask.png, ...; see `run --layers`).
    pub input: PathBuf,
    /// Output folder: one `bendfield run` folder per drawing (OUT/NAME/) and summary.csv.
    #[arg(long)]
    pub out: PathBuf,
    /// Drawings run at once (each on its own thread; the parallel kernels share one pool).
    #[arg(long, value_name = "N", default_value_t = 1)]
    pub jobs: usize,
    /// Skip drawings whose OUT/NAME/run.json records the same inputs (SHA-256) and spec.
    #[arg(long)]
    pub resume: bool,
    /// Parameter preset of the paper's Sec. 9 (as for `run`).
    #[arg(long, value_enum, default_value = "default")]
    pub preset: PresetArg,
    /// The energy spec, a TOML file or a built-in name (as for `run`).
    #[arg(long, value_name = "FILE")]
    pub energy: Option<PathBuf>,
    /// Override a value of the energy spec, KEY=VALUE (repeatable; as for `run`).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Last stage to run (as for `run`).
    #[arg(long, value_enum)]
    pub stop_after: Option<StageArg>,
    /// As `run --check-single-level`: each drawing's coarse-to-fine stages are solved again
    /// on the full resolution alone and their run.json records the energy gap.
    #[arg(long)]
    pub check_single_level: bool,
}

impl BatchArgs {
    /// The `bendfield run` arguments of one drawing (no images when `source` is none).
    fn run_args(&self, source: Option<&Source>, out: PathBuf) -> RunArgs {
        let (sketch, mask, layers) = match source {
            Some(Source::Flat { sketch, mask }) => (vec![sketch.clone()], vec![mask.clone()], None),
            Some(Source::Layers(dir)) => (Vec::new(), Vec::new(), Some(dir.clone())),
            _ => (Vec::new(), Vec::new(), None),
        };
        RunArgs {
            sketch,
            mask,
            layers,
            discontinuities: None,
            hints: None,
            theta: None,
            preset: self.preset,
            energy: self.energy.clone(),
            energy_text: None,
            set: self.set.clone(),
            texture: None,
            hatching_spacing: crate::render::hatching::SPACING,
            stop_after: self.stop_after,
            warm_start: None,
            out,
            force: false,
            json: false,
            // Drawings already run side by side with --jobs above 1.
            layer_jobs: (self.jobs > 1).then_some(1),
            check_single_level: self.check_single_level,
        }
    }
}

/// What every drawing's run shares: the arguments, the spec and what resume compares.
struct Batch<'a> {
    args: &'a BatchArgs,
    registry: &'a Registry,
    /// The spec's text (its digest is `input_sha256.energy`) and resolved TOML.
    energy_text: String,
    spec_toml: String,
}

impl Batch<'_> {
    /// Runs (or, resuming, skips) one drawing; never fails, never panics past here.
    fn drawing(&self, d: &Drawing) -> Row {
        let source = match &d.source {
            Source::Broken(msg) => return Row::failed(&d.name, None, msg.clone()),
            s => s,
        };
        let out = self.args.out.join(&d.name);
        let args = self.args.run_args(Some(source), out.clone());
        if self.args.resume {
            if let Some(record) = self.finished(source, &args, &out) {
                return Row::from_record(&d.name, Status::Resumed, None, &record);
            }
        }
        let t0 = Instant::now();
        let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            run::execute(&args, self.registry)
        }));
        let seconds = Some(t0.elapsed().as_secs_f64());
        match result {
            Ok(Ok((record, _))) => match serde_json::to_value(&record) {
                Ok(v) => Row::from_record(&d.name, Status::Ok, seconds, &v),
                Err(e) => Row::failed(&d.name, seconds, format!("run record: {e}")),
            },
            Ok(Err(e)) => Row::failed(&d.name, seconds, e.to_string()),
            Err(panic) => Row::failed(
                &d.name,
                seconds,
                format!(
                    "internal error (a bug in bendfield): {}",
                    panic_message(&panic)
                ),
            ),
        }
    }

    /// The record of a finished run of this drawing with the same inputs and spec.
    fn finished(&self, source: &Source, args: &RunArgs, out: &Path) -> Option<serde_json::Value> {
        let pairs = match source {
            Source::Flat { sketch, mask } => vec![(sketch.clone(), mask.clone())],
            Source::Layers(dir) => run::layer_files(dir).ok()?,
            Source::Broken(_) => return None,
        };
        let expected = resume::Expected {
            digests: resume::digests(&pairs, &self.energy_text).ok()?,
            spec_toml: self.spec_toml.clone(),
            preset: serde_json::json!(format!("{:?}", args.preset).to_lowercase()),
            stop_after: serde_json::json!(args.stop_after.map(|s| format!("{s:?}").to_lowercase())),
        };
        resume::finished(out, &expected)
    }
}

/// The text of a caught panic.
fn panic_message(panic: &Box<dyn std::any::Any + Send>) -> String {
    panic
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| panic.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "panic".into())
}

pub fn run(a: BatchArgs, registry: &Registry) -> Result<()> {
    if a.jobs == 0 || a.jobs > MAX_JOBS {
        return Err(Error::input(format!(
            "--jobs {}: expected 1 to {MAX_JOBS} drawings at once",
            a.jobs
        )));
    }
    drawings::refuse_output_inside(&a.input, &a.out)?;
    let list = drawings::discover(&a.input)?;
    if list.is_empty() {
        return Err(Error::input(format!(
            "{}: no drawings (NAME.png with NAME_mask.png, or a folder of layers) in the folder",
            a.input.display()
        )));
    }
    // The spec is the same for every drawing: a bad --energy or --set is refused now.
    let (_, resolved, _, energy_text) = run::params_of(&a.run_args(None, a.out.clone()), registry)?;
    crate::io::ensure_output_dir(&a.out)?;
    let batch = Batch {
        args: &a,
        registry,
        energy_text,
        spec_toml: resolved.to_toml(),
    };
    let rows = run_all(&batch, &list);
    summary::write(&a.out, &rows)?;
    let count = |f: fn(&Status) -> bool| rows.iter().filter(|r| f(&r.status)).count();
    let ok = count(|s| *s == Status::Ok);
    let resumed = count(|s| *s == Status::Resumed);
    let failed: Vec<&str> = rows
        .iter()
        .filter(|r| matches!(r.status, Status::Failed(_)))
        .map(|r| r.drawing.as_str())
        .collect();
    let summary_path = a.out.join("summary.csv");
    println!(
        "bendfield batch: {} drawings, {ok} ok, {resumed} skipped (resumed), {} failed; summary in {}",
        rows.len(),
        failed.len(),
        summary_path.display()
    );
    if failed.is_empty() {
        Ok(())
    } else {
        Err(Error::input(format!(
            "batch: {} of {} drawings failed ({}); their errors are in {}",
            failed.len(),
            rows.len(),
            failed.join(", "),
            summary_path.display()
        )))
    }
}

/// Runs every drawing on `--jobs` threads taking the next drawing as they finish one;
/// the rows in the drawings' order.
fn run_all(batch: &Batch, list: &[Drawing]) -> Vec<Row> {
    let bar = crate::progress::CountProgress::start("batch", list.len() as u64);
    // Several runs' stage spinners and notes would overwrite each other and the bar:
    // silence them while the drawings run (warnings stay in each run.json and the summary).
    let was_quiet = crate::progress::is_quiet();
    crate::progress::set_quiet(true);
    let next = AtomicUsize::new(0);
    let rows: Mutex<Vec<Option<Row>>> = Mutex::new(vec![None; list.len()]);
    std::thread::scope(|scope| {
        for _ in 0..batch.args.jobs.min(list.len()) {
            scope.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some(d) = list.get(i) else { break };
                let row = batch.drawing(d);
                bar.inc(&format!("{}: {}", d.name, status_word(&row.status)));
                if let Ok(mut rows) = rows.lock() {
                    rows[i] = Some(row);
                }
            });
        }
    });
    crate::progress::set_quiet(was_quiet);
    bar.done("done");
    let rows = rows.into_inner().unwrap_or_else(|e| e.into_inner());
    rows.into_iter()
        .zip(list)
        .map(|(row, d)| {
            row.unwrap_or_else(|| Row::failed(&d.name, None, "not run (a worker stopped)".into()))
        })
        .collect()
}

fn status_word(s: &Status) -> &'static str {
    match s {
        Status::Ok => "ok",
        Status::Resumed => "skipped",
        Status::Failed(_) => "failed",
    }
}
