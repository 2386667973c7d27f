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
    /// gray strokes on white where every stroke is a curvature line. Repeat --sketch/--mask
    /// in pairs for a layered drawing (later layers in front).
    #[arg(long, required_unless_present = "layers")]
    sketch: Vec<PathBuf>,
    /// Object mask PNG (pixels above 50% gray are inside), one per --sketch.
    #[arg(long, required_unless_present = "layers")]
    mask: Vec<PathBuf>,
    /// A folder of layers in the paper's layout: l1.png, l1_mask.png, l2.png, ... (Sec. 8):
    /// each layer is solved on its own and composited in order, later layers in front.
    #[arg(long, conflicts_with_all = ["sketch", "mask"])]
    layers: Option<PathBuf>,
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
    let pairs = match &a.layers {
        Some(dir) => layer_files(dir)?,
        None => {
            if a.sketch.len() != a.mask.len() {
                return Err(Error::input(format!(
                    "{} --sketch but {} --mask: give them in pairs",
                    a.sketch.len(),
                    a.mask.len()
                )));
            }
            a.sketch
                .iter()
                .cloned()
                .zip(a.mask.iter().cloned())
                .collect()
        }
    };
    if pairs.len() > 1 && (a.theta.is_some() || a.discontinuities.is_some()) {
        return Err(Error::input(
            "--theta and --discontinuities apply to a single layer; run layers one by one to use them",
        ));
    }
    // Read and check every layer before any computation.
    let mut loaded = Vec::new();
    for (sketch_path, mask_path) in &pairs {
        let mask = inputs::load_mask(mask_path)?;
        let sketch = png::read_rgb(sketch_path)?;
        if (sketch.width, sketch.height) != (mask.width, mask.height) {
            return Err(Error::input(format!(
                "{}: sketch is {}x{} but the mask {} is {}x{}",
                sketch_path.display(),
                sketch.width,
                sketch.height,
                mask_path.display(),
                mask.width,
                mask.height
            )));
        }
        loaded.push((sketch, mask));
    }
    bendfield::io::ensure_output_dir(&a.out)?;
    if loaded.len() > 1 {
        return run_layered(&a, &params, &pairs, loaded);
    }
    let (sketch, mask) = loaded.pop().expect("one layer");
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
        .insert("sketch".into(), pairs[0].0.display().to_string());
    record
        .inputs
        .insert("mask".into(), pairs[0].1.display().to_string());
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

/// The (sketch, mask) pairs of a layers folder: lK.png with lK_mask.png, K = 1, 2, ...
fn layer_files(dir: &std::path::Path) -> Result<Vec<(PathBuf, PathBuf)>> {
    let entries = std::fs::read_dir(dir).map_err(|e| {
        Error::input(format!(
            "--layers {}: cannot read the folder: {e}",
            dir.display()
        ))
    })?;
    let mut numbers = Vec::new();
    for entry in entries.flatten() {
        let name = entry.file_name().to_string_lossy().to_string();
        if let Some(k) = name
            .strip_prefix('l')
            .and_then(|r| r.strip_suffix(".png"))
            .and_then(|n| n.parse::<u32>().ok())
        {
            numbers.push(k);
        }
    }
    numbers.sort_unstable();
    if numbers.is_empty() {
        return Err(Error::input(format!(
            "--layers {}: no layer images (l1.png, l2.png, ...) in the folder",
            dir.display()
        )));
    }
    let mut pairs = Vec::new();
    for k in numbers {
        let sketch = dir.join(format!("l{k}.png"));
        let mask = dir.join(format!("l{k}_mask.png"));
        if !mask.is_file() {
            return Err(Error::input(format!(
                "--layers {}: l{k}.png has no mask l{k}_mask.png",
                dir.display()
            )));
        }
        pairs.push((sketch, mask));
    }
    Ok(pairs)
}

fn run_layered(
    a: &RunArgs,
    params: &RunParams,
    pairs: &[(PathBuf, PathBuf)],
    loaded: Vec<(png::RgbImage, bendfield::domain::Mask)>,
) -> Result<()> {
    let all_hints = match &a.hints {
        Some(h) => {
            // Hints must lie in at least one layer; each layer takes the hints inside it.
            let (w, h_) = (loaded[0].1.width, loaded[0].1.height);
            let union = bendfield::domain::Mask::new(
                w,
                h_,
                (0..w * h_)
                    .map(|p| {
                        loaded
                            .iter()
                            .any(|(_, m)| m.width == w && m.height == h_ && m.inside[p])
                    })
                    .collect(),
            );
            inputs::load_hints(h, &union)?
        }
        None => Vec::new(),
    };
    let mut record = RunRecord::new("run");
    for (k, (s, m)) in pairs.iter().enumerate() {
        record
            .inputs
            .insert(format!("sketch[{}]", k + 1), s.display().to_string());
        record
            .inputs
            .insert(format!("mask[{}]", k + 1), m.display().to_string());
    }
    if let Some(h) = &a.hints {
        record
            .inputs
            .insert("hints".into(), h.display().to_string());
    }
    let layers: Vec<RunInputs> = loaded
        .into_iter()
        .map(|(sketch, mask)| {
            let hints = all_hints
                .iter()
                .filter(|h| {
                    let (c, r) = (h.pixel[0] as usize, h.pixel[1] as usize);
                    c < mask.width && r < mask.height && mask.get(c, r)
                })
                .copied()
                .collect();
            RunInputs {
                sketch,
                mask,
                discontinuities: None,
                theta: None,
                hints,
            }
        })
        .collect();
    let record = run::run_layers(&layers, params, &a.out, record)?;
    println!(
        "bendfield run: {} layers, {} masked pixels, {} constrained; outputs in {}",
        layers.len(),
        record.masked_pixels,
        record.constrained_pixels,
        a.out.display()
    );
    Ok(())
}
