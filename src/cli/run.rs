//! `bendfield run`: sketch + mask to a cross field (and, as the pipeline grows, normals).

use crate::io::png;
use crate::pipeline::provenance::{sha256_file, sha256_hex};
use crate::pipeline::run::{self, Preset, RunInputs, RunParams, Stage};
use crate::pipeline::{inputs, RunRecord};
use crate::spec::{self, Registry, SpecDoc};
use crate::{Error, Result};
use clap::{Args, ValueEnum};
use std::path::PathBuf;

#[derive(Clone, Copy, Debug, ValueEnum, PartialEq, Eq)]
pub enum PresetArg {
    /// Clean curves: sigma_s = 3, w_strokes (Eq. 6) = 0.1.
    Clean,
    /// Most sketches: sigma_s = 13, w_strokes = 0.25.
    Default,
    /// Very sketchy drawings: sigma_s = 23, w_strokes = 0.25.
    Sketchy,
}

#[derive(Clone, Copy, Debug, ValueEnum, PartialEq, Eq)]
pub enum StageArg {
    /// Stroke constraints and the harmonic cross field (Eq. 5).
    #[value(name = "cross_field")]
    CrossField,
    /// The 2D BendField (Eq. 6) and the local 3D lift (Sec. 5.3).
    Bend2d,
    /// The 3D BendField (Eq. 4) and its normals: the whole Algorithm.
    Bend3d,
    /// The height field (Fig. 22): depth.npy, surface.obj.
    Height,
    /// The texture parametrization (Sec. 8): st.npy, texture.png (the default spec's last
    /// stage).
    Param,
}

#[derive(Args, Debug)]
pub struct RunArgs {
    /// The sketch PNG: red curvature strokes and black discontinuity strokes on white, or
    /// gray strokes on white where every stroke is a curvature line. Repeat --sketch/--mask
    /// in pairs for a layered drawing (later layers in front).
    #[arg(long, required_unless_present = "layers")]
    pub sketch: Vec<PathBuf>,
    /// Object mask PNG (pixels above 50% gray are inside), one per --sketch.
    #[arg(long, required_unless_present = "layers")]
    pub mask: Vec<PathBuf>,
    /// A folder of layers in the paper's layout: l1.png, l1_mask.png, l2.png, ... (Sec. 8):
    /// each layer is solved on its own and composited in order, later layers in front.
    #[arg(long, conflicts_with_all = ["sketch", "mask"])]
    pub layers: Option<PathBuf>,
    /// Optional PNG marking discontinuity strokes (dark = discontinuity).
    #[arg(long)]
    pub discontinuities: Option<PathBuf>,
    /// hints.json: {"hints": [{"pixel": [col, row], "lean": [dx, dy]}]} (used by the 3D lift).
    #[arg(long)]
    pub hints: Option<PathBuf>,
    /// theta.npy (H, W): given stroke angles (rad, x right, y up, NaN = none) replacing the
    /// structure-tensor estimate, weight 1 each (the paper's ground-truth-constraints test).
    #[arg(long)]
    pub theta: Option<PathBuf>,
    /// Parameter preset of the paper's Sec. 9.
    #[arg(long, value_enum, default_value = "default")]
    pub preset: PresetArg,
    /// The energy spec: a TOML file, or a built-in name (bendfield, paper, harmonic,
    /// quadmesh, refine3d, integrable; `bendfield energies` lists them). Default: the
    /// embedded energies/bendfield.toml.
    #[arg(long, value_name = "FILE")]
    pub energy: Option<PathBuf>,
    /// The spec's TOML text and origin, when it comes from a run record (replay).
    #[arg(skip)]
    pub energy_text: Option<(String, String)>,
    /// Override a value of the energy spec, KEY=VALUE (repeatable), the key a path into
    /// the spec: strokes.KEY (strokes.sigma_s=3), STAGE.solver.KEY
    /// (bend3d.solver.max_outer=30, bend2d.solver.kind=alternating), STAGE.TERM.weight or
    /// STAGE.TERM.PARAM (bend2d.cross_harmonic.weight=0.05; a registered kind the stage
    /// lacks is added: bend3d.z_harmonic.weight=1). `bendfield energies` lists every key.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Image mapped onto the texture parametrization in texture.png (default: a
    /// checkerboard), Fig. 21.
    #[arg(long)]
    pub texture: Option<PathBuf>,
    /// Distance between the streamlines of hatching.png, in pixels (Jobard-Lefer evenly
    /// spaced lines, one colour per family of the combed field).
    #[arg(long, value_name = "PX", default_value_t = crate::render::hatching::SPACING)]
    pub hatching_spacing: f64,
    /// Last stage to run.
    #[arg(long, value_enum)]
    pub stop_after: Option<StageArg>,
    /// Start from an earlier run's result (its output folder, made from the same mask
    /// with the same spec and preset): its transitions replace the greedy cross field and
    /// its fields start bend2d and bend3d, for a quick re-solve after editing the sketch
    /// (docs/warm_start.md). Single layer only. May be the --out folder itself.
    #[arg(long, value_name = "DIR", conflicts_with = "layers")]
    pub warm_start: Option<PathBuf>,
    /// Output folder: u.npy, v.npy, hatching.png, orientation.png, normals.npy, field3d.npy,
    /// normal_map.png, shading.png, depth.npy, surface.obj, st.npy, texture.png, run.json,
    /// convergence.svg (layered runs: the composite here, each layer in layer_K/).
    #[arg(long)]
    pub out: PathBuf,
    /// Replace OUT even if it exists and was not written by bendfield. Without it such a
    /// folder is refused; a folder holding an earlier bendfield result is replaced whole
    /// (never mixed) when the run completes, and left as it was when it fails.
    #[arg(long)]
    pub force: bool,
    /// Print the final summary as one JSON object on stdout (output folder, outputs,
    /// per-stage seconds and energies, warnings, singularity count) instead of the line.
    #[arg(long)]
    pub json: bool,
    /// Layers of a layered drawing solved at once, each on its own thread [default: one per
    /// thread of --threads, at most one per layer]. 1 solves them one after another, with
    /// the peak memory of the largest layer alone. The outputs are the same for any count.
    #[arg(long, value_name = "N", value_parser = parse_layer_jobs)]
    pub layer_jobs: Option<usize>,
    /// Solve every stage that ran coarse-to-fine (through the coarse levels of the spec's
    /// `coarse_levels`; not after a warm start) a second time on the full resolution alone,
    /// from the same start, and record in run.json how far above that its energy ended (each
    /// stage's `single_level`; a warning above 0.1%). The outputs stay the coarse-to-fine solves'; the run takes about as long again
    /// as its single-level stages (minutes on large layers). Not part of `replay`.
    #[arg(long)]
    pub check_single_level: bool,
}

/// Parses `--layer-jobs`: 1 to [`super::MAX_THREADS`].
pub fn parse_layer_jobs(s: &str) -> std::result::Result<usize, String> {
    match s.parse::<usize>() {
        Ok(n) if (1..=super::MAX_THREADS).contains(&n) => Ok(n),
        _ => Err(format!(
            "expected 1 to {} layers at once",
            super::MAX_THREADS
        )),
    }
}

/// The energy spec of a run (file, built-in name or replayed text) with the spec
/// overrides of --set applied and checked; and its origin and text, for the record.
fn load_spec(a: &RunArgs, registry: &Registry) -> Result<(SpecDoc, String, String)> {
    let (origin, text) = match (&a.energy_text, &a.energy) {
        (Some((origin, text)), _) => (origin.clone(), text.clone()),
        (None, Some(path))
            if path.is_file() || spec::builtin::builtin(&path.display().to_string()).is_none() =>
        {
            let text = crate::io::input::read_input_text(path)?;
            (path.display().to_string(), text)
        }
        (None, Some(name)) => {
            let (file, text) =
                spec::builtin::builtin(&name.display().to_string()).expect("checked");
            (format!("{file} (built-in)"), text.to_string())
        }
        (None, None) => {
            let (file, text) = spec::builtin::builtin("bendfield").expect("built in");
            (format!("{file} (built-in)"), text.to_string())
        }
    };
    let doc = spec::parse(&text, &origin, registry)?;
    let doc = spec::with_overrides(doc, &a.set, registry)?;
    Ok((doc, origin, text))
}

/// Run parameters from the spec, the preset and --set; the resolved spec for the record.
pub fn params_of(a: &RunArgs, registry: &Registry) -> Result<(RunParams, SpecDoc, String, String)> {
    let preset = match a.preset {
        PresetArg::Clean => Preset::Clean,
        PresetArg::Default => Preset::Default,
        PresetArg::Sketchy => Preset::Sketchy,
    };
    let (doc, origin, text) = load_spec(a, registry)?;
    let mut params = spec::run_params(&doc, preset, registry)?;
    if let Some(stop) = a.stop_after {
        params.stop_after(match stop {
            StageArg::CrossField => Stage::CrossField,
            StageArg::Bend2d => Stage::Bend2d,
            StageArg::Bend3d => Stage::Bend3d,
            StageArg::Height => Stage::Height,
            StageArg::Param => Stage::Param,
        });
    }
    let resolved = spec::resolved(&doc, &params);
    Ok((params, resolved, origin, text))
}

/// The command-line word of a value (what `replay` parses back).
fn value_word<T: ValueEnum>(v: &T) -> String {
    v.to_possible_value()
        .map(|p| p.get_name().to_string())
        .unwrap_or_default()
}

/// Adds the spec, the input digests and the replay arguments to a run record.
fn provenance(
    a: &RunArgs,
    record: &mut RunRecord,
    resolved: &SpecDoc,
    origin: &str,
    text: &str,
) -> Result<()> {
    let toml_text = resolved.to_toml();
    record.spec = toml::from_str::<toml::Value>(&toml_text)
        .ok()
        .and_then(|v| serde_json::to_value(v).ok());
    record.spec_toml = Some(toml_text);
    record.inputs.insert("energy".into(), origin.to_string());
    record
        .input_sha256
        .insert("energy".into(), sha256_hex(text.as_bytes()));
    for (k, p) in record.inputs.clone() {
        if k != "energy" {
            let path = std::path::Path::new(&p);
            record.input_sha256.insert(k.clone(), sha256_file(path)?);
            // Absolute, so a replay from another folder finds the same files.
            let full = std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf());
            record.inputs.insert(k, full.display().to_string());
        }
    }
    let abs = |p: &PathBuf| {
        std::fs::canonicalize(p)
            .unwrap_or_else(|_| p.clone())
            .display()
            .to_string()
    };
    let paths = |v: &[PathBuf]| -> Vec<String> { v.iter().map(abs).collect() };
    record.replay = Some(serde_json::json!({
        "sketch": paths(&a.sketch),
        "mask": paths(&a.mask),
        "layers": a.layers.as_ref().map(abs),
        "discontinuities": a.discontinuities.as_ref().map(abs),
        "hints": a.hints.as_ref().map(abs),
        "theta": a.theta.as_ref().map(abs),
        "texture": a.texture.as_ref().map(abs),
        "hatching_spacing": a.hatching_spacing,
        // The words the command line takes (`cross_field`, not the Debug "crossfield").
        "preset": value_word(&a.preset),
        "stop_after": a.stop_after.as_ref().map(value_word),
    }));
    record.replay_sha256 = Some(crate::pipeline::provenance::replay_digest(
        record.replay.as_ref().expect("just set"),
        record.spec_toml.as_deref().unwrap_or_default(),
        &serde_json::to_value(&record.inputs).unwrap_or_default(),
        &serde_json::to_value(&record.input_sha256).unwrap_or_default(),
    ));
    Ok(())
}

/// Errors about the hints that the pipeline finds (two hints contradicting each other, a
/// hint on a discontinuity) name the hints file, as every input error does.
fn name_the_hints_file(e: Error, hints: &Option<PathBuf>) -> Error {
    match (e, hints) {
        (Error::Input(m), Some(path)) if m.starts_with("hint") => Error::bad_file(path, m),
        (e, _) => e,
    }
}

/// Refuses any input (file or folder) that lies inside the output folder.
fn refuse_inputs_inside(a: &RunArgs, pairs: &[(PathBuf, PathBuf)]) -> Result<()> {
    let mut inputs: Vec<(&str, &std::path::Path)> = Vec::new();
    for (s, m) in pairs {
        inputs.push(("sketch", s));
        inputs.push(("mask", m));
    }
    for (what, p) in [
        ("layers folder", &a.layers),
        ("hints file", &a.hints),
        ("theta file", &a.theta),
        ("discontinuities file", &a.discontinuities),
        ("texture", &a.texture),
        ("energy spec", &a.energy),
    ] {
        if let Some(p) = p {
            inputs.push((what, p));
        }
    }
    crate::io::output_dir::refuse_inputs_inside(&a.out, &inputs)
}

/// Writes convergence.svg beside run.json and lists it in the record (rewriting run.json).
fn finish(out: &std::path::Path, record: RunRecord) -> Result<RunRecord> {
    run::write_convergence(out, record)
}

/// The spacing of hatching.png: at least 2 pixels (closer lines merge into gray) and at
/// most [`MAX_HATCHING_SPACING`].
fn hatching_spacing(px: f64) -> Result<f64> {
    if px.is_finite() && (MIN_HATCHING_SPACING..=MAX_HATCHING_SPACING).contains(&px) {
        Ok(px)
    } else {
        Err(Error::input(format!(
            "--hatching-spacing {px}: expected {MIN_HATCHING_SPACING} to {MAX_HATCHING_SPACING} pixels"
        )))
    }
}

/// Closest hatching lines accepted, pixels.
pub const MIN_HATCHING_SPACING: f64 = 2.0;
/// Widest hatching spacing accepted, pixels.
pub const MAX_HATCHING_SPACING: f64 = 10_000.0;

pub fn run(a: RunArgs, registry: &Registry) -> Result<()> {
    let (record, line) = execute(&a, registry)?;
    if a.json {
        super::summary::print(&super::summary::of_record(&a.out, &record));
    } else {
        println!("{line}");
    }
    Ok(())
}

/// The whole of `bendfield run` without printing: the run record written into `a.out` and
/// the one-line summary `run` prints (`bendfield batch` runs many and prints neither).
pub fn execute(a: &RunArgs, registry: &Registry) -> Result<(RunRecord, String)> {
    let (mut params, resolved, origin, text) = params_of(a, registry)?;
    params.hatching_spacing = hatching_spacing(a.hatching_spacing)?;
    params.layer_jobs = a.layer_jobs.unwrap_or(0);
    params.check_single_level = a.check_single_level;
    if let Some(t) = &a.texture {
        png::read_rgb(t)?; // refused now rather than after the computation
        params.texture = Some(t.clone());
    }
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
        if crate::sketch::is_blank(&sketch) {
            return Err(Error::bad_file(
                sketch_path,
                "the sketch is blank (all white): there are no strokes to analyse",
            ));
        }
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
    refuse_inputs_inside(a, &pairs)?;
    let warm = match &a.warm_start {
        Some(_) if loaded.len() > 1 => {
            return Err(Error::input(
                "--warm-start applies to a single layer; warm-start the layers one by one",
            ))
        }
        Some(from) => {
            let hints_sha = a.hints.as_ref().map(|h| sha256_file(h)).transpose()?;
            Some(crate::pipeline::warm_start::WarmStart::open(
                from,
                &crate::pipeline::warm_start::Expected {
                    mask_path: &pairs[0].1,
                    mask: &loaded[0].1,
                    mask_sha256: &sha256_file(&pairs[0].1)?,
                    spec_toml: &resolved.to_toml(),
                    preset: &value_word(&a.preset),
                    hints_sha256: hints_sha.as_deref(),
                    // The lift runs (and writes field3d.npy) whenever bend2d does.
                    needs_field3d: params.bend2d.is_some(),
                },
            )?)
        }
        None => None,
    };
    let dir = crate::io::OutputDir::begin(&a.out, a.force)?;
    if loaded.len() > 1 {
        return run_layered(a, &params, &pairs, loaded, (&resolved, &origin, &text), dir);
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
        ("texture", &a.texture),
    ] {
        if let Some(p) = p {
            record.inputs.insert(k.into(), p.display().to_string());
        }
    }
    provenance(a, &mut record, &resolved, &origin, &text)?;
    let inputs = RunInputs {
        sketch,
        mask,
        discontinuities,
        theta,
        hints,
    };
    let result = match &warm {
        Some(w) => run::run_warm(&inputs, &params, w, dir.path(), record),
        None => run::run(&inputs, &params, dir.path(), record),
    };
    let record = finish(
        dir.path(),
        result.map_err(|e| name_the_hints_file(e, &a.hints))?,
    )?;
    dir.commit()?;
    let line = format!(
        "bendfield run: {} masked pixels, {} constrained, {} singularities; outputs in {}",
        record.masked_pixels,
        record.constrained_pixels,
        record.singularities.len(),
        a.out.display()
    );
    Ok((record, line))
}

/// The (sketch, mask) pairs of a layers folder: lK.png with lK_mask.png, K = 1, 2, ...
pub fn layer_files(dir: &std::path::Path) -> Result<Vec<(PathBuf, PathBuf)>> {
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
    loaded: Vec<(png::RgbImage, crate::domain::Mask)>,
    spec_of: (&SpecDoc, &str, &str),
    dir: crate::io::OutputDir,
) -> Result<(RunRecord, String)> {
    let all_hints = match &a.hints {
        // Hints must lie in at least one layer; each layer takes the hints inside it.
        Some(h) => {
            let masks: Vec<&crate::domain::Mask> = loaded.iter().map(|(_, m)| m).collect();
            inputs::load_hints(h, &run::union_of_masks(&masks))?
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
    provenance(a, &mut record, spec_of.0, spec_of.1, spec_of.2)?;
    let layers = run::layers_with_hints(loaded, &all_hints);
    let result = run::run_layers(&layers, params, dir.path(), record);
    let record = finish(
        dir.path(),
        result.map_err(|e| name_the_hints_file(e, &a.hints))?,
    )?;
    dir.commit()?;
    let line = format!(
        "bendfield run: {} layers, {} masked pixels, {} constrained; outputs in {}",
        layers.len(),
        record.masked_pixels,
        record.constrained_pixels,
        a.out.display()
    );
    Ok((record, line))
}
