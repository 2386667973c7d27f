//! `bendfield harmonic`: the harmonic vector-field baseline from given stroke angles.

use crate::pipeline::{inputs, vector_harmonic, HarmonicParams, RunRecord};
use crate::solvers::LinearMethod;
use crate::Result;
use clap::{Args, ValueEnum};
use std::path::PathBuf;

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum SolverChoice {
    /// Conjugate gradients preconditioned by smoothed-aggregation AMG (tolerance 1e-8).
    Amg,
    /// Sparse Cholesky with nested-dissection ordering (exact).
    Cholesky,
    /// Jacobi-preconditioned conjugate gradients (tolerance 1e-8).
    Pcg,
}

#[derive(Args, Debug)]
pub struct HarmonicArgs {
    /// Object mask PNG (pixels above 50% gray are inside).
    #[arg(long)]
    mask: PathBuf,
    /// Stroke angles: theta.npy (H, W) float32, radians (x right, y up), NaN = no constraint.
    #[arg(long)]
    theta: PathBuf,
    /// Optional sketch PNG drawn under the field in field.png.
    #[arg(long)]
    sketch: Option<PathBuf>,
    /// Weight of E_strokes relative to E_h.
    #[arg(long, default_value_t = vector_harmonic::W_STROKES_HARMONIC)]
    w_strokes: f64,
    /// Linear solver.
    #[arg(long, value_enum, default_value = "amg")]
    solver: SolverChoice,
    /// Output folder: u.npy, field.png, run.json.
    #[arg(long)]
    out: PathBuf,
    /// Replace OUT even if it exists and was not written by bendfield (an earlier bendfield
    /// result is replaced whole when the command completes, and kept when it fails).
    #[arg(long)]
    force: bool,
    /// Print the final summary as one JSON object on stdout instead of the line.
    #[arg(long)]
    json: bool,
}

pub fn run(a: HarmonicArgs) -> Result<()> {
    if !(a.w_strokes.is_finite() && a.w_strokes > 0.0) {
        return Err(crate::Error::input(format!(
            "--w-strokes {}: must be a positive finite number",
            a.w_strokes
        )));
    }
    let mask = inputs::load_mask(&a.mask)?;
    let theta = inputs::load_theta(&a.theta, &mask)?;
    let background: Vec<[f32; 3]> = match &a.sketch {
        Some(p) => {
            let s = crate::io::png::read_rgb(p)?;
            if (s.width, s.height) != (mask.width, mask.height) {
                return Err(crate::Error::input(format!(
                    "{}: sketch is {}x{} but the mask {} is {}x{}",
                    p.display(),
                    s.width,
                    s.height,
                    a.mask.display(),
                    mask.width,
                    mask.height
                )));
            }
            s.data
        }
        None => mask
            .inside
            .iter()
            .map(|&m| if m { [1.0; 3] } else { [0.8; 3] })
            .collect(),
    };
    let params = HarmonicParams {
        w_strokes: a.w_strokes,
        linear: match a.solver {
            SolverChoice::Amg => HarmonicParams::default().linear,
            SolverChoice::Cholesky => LinearMethod::Cholesky,
            SolverChoice::Pcg => LinearMethod::Pcg {
                tol: 1e-8,
                max_iters: 20_000,
            },
        },
    };
    let mut record = RunRecord::new("harmonic");
    record
        .inputs
        .insert("mask".into(), a.mask.display().to_string());
    record
        .inputs
        .insert("theta".into(), a.theta.display().to_string());
    let mut inputs: Vec<(&str, &std::path::Path)> =
        vec![("mask", &a.mask), ("theta file", &a.theta)];
    if let Some(s) = &a.sketch {
        inputs.push(("sketch", s));
    }
    crate::io::output_dir::refuse_inputs_inside(&a.out, &inputs)?;
    let dir = crate::io::OutputDir::begin(&a.out, a.force)?;
    let record =
        vector_harmonic::run_to_folder(&mask, &theta, &background, &params, dir.path(), record)?;
    dir.commit()?;
    if a.json {
        super::summary::print(&super::summary::of_record(&a.out, &record));
        return Ok(());
    }
    println!(
        "harmonic baseline: {} pixels, {} constrained; wrote u.npy, field.png, run.json to {}",
        record.masked_pixels,
        record.constrained_pixels,
        a.out.display()
    );
    Ok(())
}
