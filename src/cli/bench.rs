//! `bendfield bench`: medians of the pipeline's stages on one input, over repeated runs.

use bendfield::io::png;
use bendfield::pipeline::inputs;
use bendfield::pipeline::run::{self, Preset, RunInputs, RunParams, Stage};
use bendfield::pipeline::RunRecord;
use bendfield::Result;
use clap::Args;
use std::collections::BTreeMap;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct BenchArgs {
    /// Sketch PNG.
    #[arg(long)]
    sketch: PathBuf,
    /// Mask PNG.
    #[arg(long)]
    mask: PathBuf,
    /// Number of runs (medians are reported).
    #[arg(long, default_value_t = 5)]
    repeat: usize,
    /// Last stage: harmonic, bend2d or bend3d.
    #[arg(long, default_value = "harmonic")]
    stop_after: String,
    /// Override a parameter, KEY=VALUE (as for `run`).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// Scratch folder for the outputs of the runs.
    #[arg(long, default_value = "bendfield-bench")]
    out: PathBuf,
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

pub fn run(a: BenchArgs) -> Result<()> {
    let mut params = RunParams::from_preset(Preset::Default);
    for s in &a.set {
        params.set(s)?;
    }
    params.stop_after = match a.stop_after.as_str() {
        "harmonic" => Stage::Harmonic,
        "bend2d" => Stage::Bend2d,
        "bend3d" => Stage::Bend3d,
        other => {
            return Err(bendfield::Error::input(format!(
                "--stop-after {other}: expected harmonic, bend2d or bend3d"
            )))
        }
    };
    bendfield::io::ensure_output_dir(&a.out)?;
    let mask = inputs::load_mask(&a.mask)?;
    let sketch = png::read_rgb(&a.sketch)?;
    let inputs = RunInputs {
        sketch,
        mask,
        discontinuities: None,
        theta: None,
        hints: Vec::new(),
    };
    let mut samples: BTreeMap<String, Vec<f64>> = BTreeMap::new();
    for _ in 0..a.repeat.max(1) {
        let t = std::time::Instant::now();
        let record = run::run(&inputs, &params, &a.out, RunRecord::new("bench"))?;
        samples
            .entry("wall_total".into())
            .or_default()
            .push(t.elapsed().as_secs_f64());
        for stage in &record.stages {
            for (k, v) in &stage.seconds {
                samples
                    .entry(format!("{}.{}", stage.name, k))
                    .or_default()
                    .push(*v);
            }
        }
    }
    println!(
        "medians over {} runs of {} ({} threads):",
        a.repeat.max(1),
        a.sketch.display(),
        rayon::current_num_threads()
    );
    for (k, v) in samples {
        println!(
            "  {k:<28} {:>8.3} s   (min {:.3}, max {:.3})",
            median(v.clone()),
            v.iter().cloned().fold(f64::INFINITY, f64::min),
            v.iter().cloned().fold(0.0, f64::max)
        );
    }
    Ok(())
}
