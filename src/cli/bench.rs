//! `bendfield bench`: medians of the pipeline's stages on one input, over repeated runs.

use crate::io::png;
use crate::pipeline::inputs;
use crate::pipeline::run::{self, Preset, RunInputs, Stage};
use crate::pipeline::RunRecord;
use crate::spec::{self, Registry};
use crate::Result;
use clap::Args;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct BenchArgs {
    /// Sketch PNG.
    #[arg(long, required_unless_present = "layers")]
    sketch: Option<PathBuf>,
    /// Mask PNG.
    #[arg(long, required_unless_present = "layers")]
    mask: Option<PathBuf>,
    /// A folder of layers (l1.png, l1_mask.png, ...), as for `run --layers`: the whole
    /// drawing is timed, with one row per layer and stage (`l2.bend2d.total`).
    #[arg(long, conflicts_with_all = ["sketch", "mask"])]
    layers: Option<PathBuf>,
    /// Number of runs (medians are reported).
    #[arg(long, default_value_t = 5)]
    repeat: usize,
    /// Last stage: cross_field, bend2d, bend3d, height or param (the default: the whole
    /// pipeline, as `run` without --stop-after).
    #[arg(long, default_value = "param")]
    stop_after: String,
    /// The energy spec, a TOML file or a built-in name (as for `run`).
    #[arg(long, value_name = "FILE")]
    energy: Option<PathBuf>,
    /// Override a value of the energy spec, KEY=VALUE (as for `run`).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// Scratch folder for the outputs of the runs.
    #[arg(long, default_value = "bendfield-bench")]
    out: PathBuf,
    /// Print one JSON object (runs, threads, input, rows in stage order with median / min /
    /// max seconds, peak resident memory and the memory guard's estimate) instead of the
    /// table, for scripts.
    #[arg(long)]
    json: bool,
    /// Layers of --layers solved at once, as for `run` [default: one per thread].
    #[arg(long, value_name = "N", value_parser = super::run::parse_layer_jobs)]
    layer_jobs: Option<usize>,
}

/// Rows that count (CG iterations, linear solves) rather than time.
fn is_count(row: &str) -> bool {
    let name = row.rsplit('.').next().unwrap_or(row);
    name.contains("cg_iterations") || name.ends_with("linear_solves") || name.ends_with("_steps")
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

pub fn run(a: BenchArgs, registry: &Registry) -> Result<()> {
    let doc = match &a.energy {
        Some(path) => match spec::builtin::builtin(&path.display().to_string()) {
            Some(_) if !path.is_file() => {
                spec::load_builtin(&path.display().to_string(), registry)?
            }
            _ => spec::load_file(path, registry)?,
        },
        None => spec::load_builtin("bendfield", registry)?,
    };
    let doc = spec::with_overrides(doc, &a.set, registry)?;
    let mut params = spec::run_params(&doc, Preset::Default, registry)?;
    params.layer_jobs = a.layer_jobs.unwrap_or(0);
    params.stop_after(match a.stop_after.as_str() {
        "cross_field" => Stage::CrossField,
        "bend2d" => Stage::Bend2d,
        "bend3d" => Stage::Bend3d,
        "height" => Stage::Height,
        "param" => Stage::Param,
        other => {
            return Err(crate::Error::input(format!(
                "--stop-after {other}: expected cross_field, bend2d, bend3d, height or param"
            )))
        }
    });
    let pairs: Vec<(PathBuf, PathBuf)> = match (&a.layers, &a.sketch, &a.mask) {
        (Some(dir), _, _) => super::run::layer_files(dir)?,
        (None, Some(s), Some(m)) => vec![(s.clone(), m.clone())],
        _ => return Err(crate::Error::input("give --sketch and --mask, or --layers")),
    };
    let mut layers = Vec::with_capacity(pairs.len());
    for (sketch, mask) in &pairs {
        layers.push(RunInputs {
            sketch: png::read_rgb(sketch)?,
            mask: inputs::load_mask(mask)?,
            discontinuities: None,
            theta: None,
            hints: Vec::new(),
        });
    }
    let named: Vec<(&str, &std::path::Path)> = pairs
        .iter()
        .flat_map(|(s, m)| [("sketch", s.as_path()), ("mask", m.as_path())])
        .collect();
    crate::io::output_dir::refuse_inputs_inside(&a.out, &named)?;
    let input_name = match &a.layers {
        Some(dir) => dir.display().to_string(),
        None => pairs[0].0.display().to_string(),
    };
    let masked_pixels: usize = layers.iter().map(|l| l.mask.count()).sum();
    // Like `run`: the scratch folder is replaced whole when the benchmark completes.
    let dir = crate::io::OutputDir::begin(&a.out, false)?;
    // Rows in the order the stages ran.
    let mut samples: Vec<(String, Vec<f64>)> = Vec::new();
    let mut push = |key: String, v: f64| match samples.iter_mut().find(|(k, _)| *k == key) {
        Some((_, s)) => s.push(v),
        None => samples.push((key, vec![v])),
    };
    for _ in 0..a.repeat.max(1) {
        let t = std::time::Instant::now();
        let record = match &layers[..] {
            [one] => run::run(one, &params, dir.path(), RunRecord::new("bench"))?,
            all => run::run_layers(all, &params, dir.path(), RunRecord::new("bench"))?,
        };
        let mut rows = |prefix: &str, record: &RunRecord| {
            for stage in &record.stages {
                for (k, v) in &stage.seconds {
                    push(format!("{prefix}{}.{}", stage.name, k), *v);
                }
                // The coarse levels of a coarse-to-fine stage, each on its own.
                for level in &stage.coarse_levels {
                    push(
                        format!("{prefix}{}.level{}", stage.name, level.level),
                        level.seconds,
                    );
                }
            }
        };
        rows("", &record);
        for (k, layer) in record.layers.iter().enumerate() {
            rows(&format!("l{}.", k + 1), layer);
        }
        push("wall_total".into(), t.elapsed().as_secs_f64());
    }
    dir.commit()?;
    // The guard checks one layer at a time: the largest layers solved at once must fit.
    let mut sizes: Vec<usize> = layers.iter().map(|l| l.mask.count()).collect();
    sizes.sort_unstable_by(|a, b| b.cmp(a));
    let at_once = crate::pipeline::layers::layer_jobs(&params, layers.len());
    let estimate = sizes.iter().take(at_once).sum::<usize>() as u64 * run::RUN_BYTES_PER_PIXEL;
    let peak = crate::memory::peak_resident_bytes();
    let min = |v: &[f64]| v.iter().cloned().fold(f64::INFINITY, f64::min);
    let max = |v: &[f64]| v.iter().cloned().fold(0.0, f64::max);
    if a.json {
        let rows: Vec<serde_json::Value> = samples
            .iter()
            .map(|(k, v)| {
                serde_json::json!({
                    "row": k, "median_s": median(v.clone()), "min_s": min(v), "max_s": max(v),
                    "unit": if is_count(k) { "count" } else { "s" },
                })
            })
            .collect();
        let report = serde_json::json!({
            "runs": a.repeat.max(1),
            "threads": rayon::current_num_threads(),
            "sketch": input_name,
            "layers": layers.len(),
            "masked_pixels": masked_pixels,
            "rows": rows,
            "peak_resident_bytes": peak,
            "memory_estimate_bytes": estimate,
        });
        println!("{report}");
        return Ok(());
    }
    println!(
        "medians over {} runs of {} ({} threads):",
        a.repeat.max(1),
        input_name,
        rayon::current_num_threads()
    );
    for (k, v) in samples {
        let (m, lo, hi) = (median(v.clone()), min(&v), max(&v));
        if is_count(&k) {
            println!("  {k:<28} {m:>8.0}     (min {lo:.0}, max {hi:.0})");
        } else {
            println!("  {k:<28} {m:>8.3} s   (min {lo:.3}, max {hi:.3})");
        }
    }
    // The memory guard against what the runs really used.
    match peak {
        Some(peak) => println!(
            "  peak resident memory {} ({} bytes); the memory guard's estimate {} ({:+.0}%)",
            crate::memory::human_bytes(peak),
            peak,
            crate::memory::human_bytes(estimate),
            100.0 * (estimate as f64 / peak as f64 - 1.0)
        ),
        None => println!(
            "  peak resident memory: not reported by this system; the memory guard's estimate {}",
            crate::memory::human_bytes(estimate)
        ),
    }
    Ok(())
}
