//! `bendfield run`: sketch + mask to a cross field (and, as the pipeline grows, normals).

use bendfield::io::png;
use bendfield::pipeline::run::{self, Preset, RunInputs, RunParams, Stage};
use bendfield::pipeline::{inputs, RunRecord};
use bendfield::{Error, Result};
use clap::{Args, ValueEnum};
use std::path::PathBuf;

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum PresetArg {
    /// Clean curves: sigma_s = 3, w_strokes (Eq. 6) = 0.1.
    Clean,
    /// Most sketches: sigma_s = 13, w_strokes = 0.25.
    Default,
    /// Very sketchy drawings: sigma_s = 23, w_strokes = 0.25.
    Sketchy,
}

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum StageArg {
    /// Stroke constraints and the harmonic cross field (Eq. 5).
    Harmonic,
    /// The 2D BendField (Eq. 6) and the local 3D lift (Sec. 5.3).
    Bend2d,
    /// The 3D BendField (Eq. 4) and its normals: the whole Algorithm (default).
    Bend3d,
}

#[derive(Args, Debug)]
pub struct RunArgs {
    /// The sketch PNG: red curvature strokes and black discontinuity strokes on white, or
    /// gray strokes on white where every stroke is a curvature line.
    #[arg(long)]
    sketch: PathBuf,
    /// Object mask PNG (pixels above 50% gray are inside).
    #[arg(long)]
    mask: PathBuf,
    /// Optional PNG marking discontinuity strokes (dark = discontinuity).
    #[arg(long)]
    discontinuities: Option<PathBuf>,
    /// hints.json: {"hints": [{"pixel": [col, row], "lean": [dx, dy]}]} (used by the 3D lift).
    #[arg(long)]
    hints: Option<PathBuf>,
    /// theta.npy (H, W): given stroke angles (rad, x right, y up, NaN = none) replacing the
    /// structure-tensor estimate, weight 1 each (the paper's ground-truth-constraints test).
    #[arg(long)]
    theta: Option<PathBuf>,
    /// Parameter preset of the paper's Sec. 9.
    #[arg(long, value_enum, default_value = "default")]
    preset: PresetArg,
    /// Override a parameter, KEY=VALUE (repeatable). Keys: strokes.sigma_s, strokes.sigma_r,
    /// strokes.sigma_blur, strokes.threshold, harmonic.w_strokes, harmonic.w_beta,
    /// harmonic.local_max_updates, harmonic.local_tol, harmonic.dipole_radius, harmonic.solver,
    /// bend2d.w_strokes, bend2d.eps_h, bend2d.iterations, bend2d.solver.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// Last stage to run.
    #[arg(long, value_enum)]
    stop_after: Option<StageArg>,
    /// Output folder: u.npy, v.npy, normals.npy, hatching.png, orientation.png, run.json.
    #[arg(long)]
    out: PathBuf,
}

pub fn run(a: RunArgs) -> Result<()> {
    let preset = match a.preset {
        PresetArg::Clean => Preset::Clean,
        PresetArg::Default => Preset::Default,
        PresetArg::Sketchy => Preset::Sketchy,
    };
    let mut params = RunParams::from_preset(preset);
    for s in &a.set {
        params.set(s)?;
    }
    params.stop_after = match a.stop_after {
        Some(StageArg::Harmonic) => Stage::Harmonic,
        Some(StageArg::Bend2d) => Stage::Bend2d,
        Some(StageArg::Bend3d) | None => Stage::Bend3d,
    };
    bendfield::io::ensure_output_dir(&a.out)?;
    let mask = inputs::load_mask(&a.mask)?;
    let sketch = png::read_rgb(&a.sketch)?;
    if (sketch.width, sketch.height) != (mask.width, mask.height) {
        return Err(Error::input(format!(
            "{}: sketch is {}x{} but the mask {} is {}x{}",
            a.sketch.display(),
            sketch.width,
            sketch.height,
            a.mask.display(),
            mask.width,
            mask.height
        )));
    }
    let discontinuities = a
        .discontinuities
        .as_ref()
        .map(|p| png::read_gray(p))
        .transpose()?;
    let theta = a
        .theta
        .as_ref()
        .map(|p| inputs::load_theta(p, &mask))
        .transpose()?;
    let hints = match &a.hints {
        Some(h) => inputs::load_hints(h, &mask)?,
        None => Vec::new(),
    };
    let mut record = RunRecord::new("run");
    record
        .inputs
        .insert("sketch".into(), a.sketch.display().to_string());
    record
        .inputs
        .insert("mask".into(), a.mask.display().to_string());
    for (k, p) in [
        ("discontinuities", &a.discontinuities),
        ("hints", &a.hints),
        ("theta", &a.theta),
    ] {
        if let Some(p) = p {
            record.inputs.insert(k.into(), p.display().to_string());
        }
    }
    let inputs = RunInputs {
        sketch,
        mask,
        discontinuities,
        theta,
        hints,
    };
    let record = run::run(&inputs, &params, &a.out, record)?;
    println!(
        "bendfield run: {} masked pixels, {} constrained, {} singularities; outputs in {}",
        record.masked_pixels,
        record.constrained_pixels,
        record.singularities.len(),
        a.out.display()
    );
    Ok(())
}
