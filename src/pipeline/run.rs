//! `bendfield run`: the pipeline of the paper's Algorithm (Sec. 5.4) as far as it is
//! implemented: (1) stroke constraints (Sec. 4), (2i) the unit-length harmonic cross field
//! (Eq. 5). Later stages (2ii bend2d, 3 bend3d) extend this file.

use crate::cross::singularities::Singularity;
use crate::domain::{Lattice, Mask, PixelGraph, NONE};
use crate::error::{Error, Result};
use crate::io::png::{GrayImage, RgbImage};
use crate::pipeline::bend2d::{self, Bend2dParams, Bend2dSolver};
use crate::pipeline::{cross_field, inputs, RunRecord};
use crate::progress::StageProgress;
use crate::render::hatching::{self, HatchingStyle, SingularityMark};
use crate::sketch::{self, StrokeParams};
use crate::solvers::greedy_miq::GreedyParams;
use crate::solvers::LinearMethod;
use crate::terms::vector_strokes::StrokeConstraint;
use crate::{io, memory};
use serde::Serialize;
use std::collections::VecDeque;
use std::path::Path;

/// The presets of Sec. 9: sigma_s of the bilateral filter and w_strokes of the 2D
/// BendField stage (Eq. 6); Eq. 5 keeps w_strokes = 1.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Preset {
    /// Clean curves (CrossShade comparison, ground-truth scenes): 3 / 0.1.
    Clean,
    /// Most sketches: 13 / 0.25.
    Default,
    /// Very sketchy drawings (Figs. 3, 17): 23 / 0.25.
    Sketchy,
}

impl Preset {
    pub fn sigma_s(self) -> f64 {
        match self {
            Preset::Clean => 3.0,
            Preset::Default => 13.0,
            Preset::Sketchy => 23.0,
        }
    }
    pub fn w_strokes_bend2d(self) -> f64 {
        match self {
            Preset::Clean => 0.1,
            Preset::Default | Preset::Sketchy => 0.25,
        }
    }
}

/// The last stage to run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Stage {
    /// Stroke constraints and the harmonic cross field of Eq. 5.
    Harmonic,
    /// The free-length 2D BendField of Eq. 6.
    Bend2d,
}

/// Everything a run needs besides its inputs.
#[derive(Debug, Clone, Serialize)]
pub struct RunParams {
    pub preset: Preset,
    pub strokes: StrokeParams,
    pub harmonic: GreedyParams,
    /// Eq. 6 (w_strokes from the preset).
    pub bend2d: Bend2dParams,
    pub stop_after: Stage,
}

impl RunParams {
    pub fn from_preset(preset: Preset) -> Self {
        RunParams {
            preset,
            strokes: StrokeParams::with_sigma_s(preset.sigma_s()),
            harmonic: GreedyParams::default(),
            bend2d: Bend2dParams::new(preset.w_strokes_bend2d()),
            stop_after: Stage::Bend2d,
        }
    }

    /// The keys `--set` understands, with what they set.
    pub const KEYS: &'static [(&'static str, &'static str)] = &[
        (
            "strokes.sigma_s",
            "spatial sigma of the bilateral tensor filter, px (Sec. 4)",
        ),
        (
            "strokes.sigma_r",
            "range sigma of the bilateral tensor filter (Sec. 4)",
        ),
        ("strokes.sigma_blur", "pre-blur of the sketch, px (Sec. 8)"),
        (
            "strokes.threshold",
            "darkness threshold of stroke pixels, (0, 1] (Sec. 8)",
        ),
        ("harmonic.w_strokes", "w_strokes of Eq. 5"),
        ("harmonic.w_beta", "w_beta of Eq. 5"),
        (
            "harmonic.local_max_updates",
            "node updates of the local Gauss-Seidel per activation",
        ),
        (
            "harmonic.local_tol",
            "local Gauss-Seidel propagation tolerance, rad",
        ),
        (
            "harmonic.coarse_local_tol",
            "the tolerance after activations cheaper than harmonic.fine_update_cost",
        ),
        (
            "harmonic.fine_update_cost",
            "activation cost from which harmonic.local_tol applies",
        ),
        (
            "harmonic.dipole_radius",
            "singularity pairs closer than this (cells) are tried for cancellation",
        ),
        (
            "harmonic.solver",
            "final linear solver of Eq. 5: cholesky or amg",
        ),
        (
            "bend2d.w_strokes",
            "w_strokes of Eq. 6 (2D BendField stage)",
        ),
        ("bend2d.eps_h", "eps_h of Eq. 6"),
        ("bend2d.iterations", "iterations of the Eq. 6 solver"),
        (
            "bend2d.plateau",
            "stop Eq. 6 once an iteration lowers the energy by less than this fraction",
        ),
        (
            "bend2d.solver",
            "frozen_directions, frozen_derivatives, gauss_newton or alternating",
        ),
        (
            "bend2d.linear",
            "linear solver of each bend2d step: cholesky, pcg or amg",
        ),
    ];

    /// Applies one `KEY=VALUE` override.
    pub fn set(&mut self, assignment: &str) -> Result<()> {
        let (key, value) = assignment
            .split_once('=')
            .ok_or_else(|| Error::input(format!("--set {assignment:?}: expected KEY=VALUE")))?;
        let (key, value) = (key.trim(), value.trim());
        if key == "bend2d.solver" {
            self.bend2d.solver = match value {
                "frozen_directions" => Bend2dSolver::FrozenDirections,
                "frozen_derivatives" => Bend2dSolver::FrozenDerivatives,
                "gauss_newton" => Bend2dSolver::GaussNewton,
                "alternating" => Bend2dSolver::Alternating,
                _ => {
                    return Err(Error::input(format!(
                        "--set {key}={value}: expected frozen_directions, frozen_derivatives or gauss_newton"
                    )))
                }
            };
            return Ok(());
        }
        if key == "bend2d.linear" {
            self.bend2d.linear = parse_linear(key, value)?;
            return Ok(());
        }
        if key == "harmonic.solver" {
            self.harmonic.final_solve = match value {
                "cholesky" => LinearMethod::Cholesky,
                "amg" => LinearMethod::AmgPcg {
                    tol: 1e-8,
                    max_iters: 500,
                },
                _ => {
                    return Err(Error::input(format!(
                        "--set {key}={value}: expected cholesky or amg"
                    )))
                }
            };
            return Ok(());
        }
        let num: f64 = value
            .parse()
            .map_err(|_| Error::input(format!("--set {key}={value}: {value:?} is not a number")))?;
        if !num.is_finite() || num < 0.0 {
            return Err(Error::input(format!(
                "--set {key}={value}: must be a finite non-negative number"
            )));
        }
        let as_count = || -> Result<usize> {
            if num.fract() != 0.0 {
                return Err(Error::input(format!(
                    "--set {key}={value}: must be a whole number"
                )));
            }
            Ok(num as usize)
        };
        match key {
            "strokes.sigma_s" => self.strokes.sigma_s = num,
            "strokes.sigma_r" => self.strokes.sigma_r = num,
            "strokes.sigma_blur" => self.strokes.sigma_blur = num,
            "strokes.threshold" => self.strokes.darkness_threshold = num,
            "harmonic.w_strokes" => self.harmonic.w_strokes = num,
            "harmonic.w_beta" => self.harmonic.w_beta = num,
            "harmonic.local_max_updates" => self.harmonic.local_max_updates = as_count()?,
            "harmonic.local_tol" => self.harmonic.local_tol = num,
            "harmonic.coarse_local_tol" => self.harmonic.coarse_local_tol = num,
            "harmonic.fine_update_cost" => self.harmonic.fine_update_cost = num,
            "harmonic.dipole_radius" => self.harmonic.dipole_radius = as_count()?,
            "bend2d.w_strokes" => self.bend2d.w_strokes = num,
            "bend2d.eps_h" => self.bend2d.eps_h = num,
            "bend2d.iterations" => self.bend2d.iterations = as_count()? as u64,
            "bend2d.plateau" => self.bend2d.plateau = num,
            _ => {
                let keys: Vec<&str> = Self::KEYS.iter().map(|k| k.0).collect();
                return Err(Error::input(format!(
                    "--set {key}: unknown key (known: {})",
                    keys.join(", ")
                )));
            }
        }
        if self.harmonic.w_strokes <= 0.0 {
            return Err(Error::input("harmonic.w_strokes must be positive"));
        }
        Ok(())
    }
}

fn parse_linear(key: &str, value: &str) -> Result<LinearMethod> {
    Ok(match value {
        "cholesky" => LinearMethod::Cholesky,
        "pcg" => LinearMethod::Pcg {
            tol: 1e-4,
            max_iters: 2000,
        },
        "amg" => LinearMethod::AmgPcg {
            tol: 1e-4,
            max_iters: 500,
        },
        _ => {
            return Err(Error::input(format!(
                "--set {key}={value}: expected cholesky, pcg or amg"
            )))
        }
    })
}

/// The inputs of one (sketch, mask) layer.
pub struct RunInputs {
    pub sketch: RgbImage,
    pub mask: Mask,
    pub discontinuities: Option<GrayImage>,
    /// Ground-truth stroke angles replacing the estimate (weight 1 wherever finite).
    pub theta: Option<Vec<f64>>,
    /// Convex / concave hints for the 3D lift.
    pub hints: Vec<inputs::Hint>,
}

/// Bytes a run needs per masked pixel (stroke analysis buffers, graph, greedy state, the
/// angle system with its Cholesky factor, outputs), doubled for headroom.
pub const RUN_BYTES_PER_PIXEL: u64 = 4_000;

/// Runs the pipeline on one layer and writes its outputs into `out` (an existing,
/// writable folder). Returns the run record (also written as `run.json`).
pub fn run(
    inputs: &RunInputs,
    params: &RunParams,
    out: &Path,
    mut record: RunRecord,
) -> Result<RunRecord> {
    let (w, h) = (inputs.mask.width, inputs.mask.height);
    if (inputs.sketch.width, inputs.sketch.height) != (w, h) {
        return Err(Error::input(format!(
            "the sketch is {}x{} but the mask is {w}x{h}; they must have the same size",
            inputs.sketch.width, inputs.sketch.height
        )));
    }
    memory::check(
        &format!("run on {} masked pixels", inputs.mask.count()),
        inputs.mask.count() as u64 * RUN_BYTES_PER_PIXEL,
    )?;
    record.image_size = [w, h];
    record.parameters.insert(
        "params".into(),
        serde_json::to_value(params).unwrap_or_default(),
    );
    // (1) Stroke constraints.
    let t = std::time::Instant::now();
    let progress = StageProgress::start("stroke analysis");
    let analysis = sketch::analyze(
        &inputs.sketch,
        &inputs.mask,
        inputs.discontinuities.as_ref(),
        &params.strokes,
    )?;
    let strokes_s = t.elapsed().as_secs_f64();
    progress.done(&format!(
        "stroke analysis: {} constrained pixels, {strokes_s:.2} s",
        analysis.constrained_pixels
    ));
    let (theta, weight): (Vec<f64>, Vec<f64>) = match &inputs.theta {
        Some(th) => (
            th.clone(),
            th.iter()
                .map(|v| if v.is_finite() { 1.0 } else { f64::NAN })
                .collect(),
        ),
        None => (analysis.theta.clone(), analysis.weight.clone()),
    };
    // The graph: masked pixels minus discontinuity strokes, minus patches without strokes.
    let full = PixelGraph::build(
        &inputs.mask,
        Some(&analysis.discontinuity),
        Lattice::default(),
    );
    let constrained: Vec<u32> = nodes_with_theta(&full, &theta);
    let dropped = inputs::unconstrained_patches(&full, &constrained)?;
    let mut excluded = analysis.discontinuity.clone();
    if !dropped.is_empty() {
        for p in &dropped {
            eprintln!("warning: {p}");
            record.warnings.push(p.to_string());
        }
        for (k, &f) in inputs::pixels_of_unconstrained(&full, &constrained)
            .iter()
            .enumerate()
        {
            excluded[k] |= f;
        }
    }
    let mut graph = PixelGraph::build(&inputs.mask, Some(&excluded), Lattice::default());
    let constraints = constraints_at(&graph, &theta, &weight);
    record.masked_pixels = inputs.mask.count();
    record.constrained_pixels = constraints.len();
    // (2i) Harmonic cross field.
    let progress = StageProgress::start("harmonic cross field (greedy mixed-integer)");
    let field = cross_field::harmonic_cross_field(&mut graph, &constraints, &params.harmonic)?;
    progress.done(&format!(
        "harmonic: {} singularities, {:.2} s",
        field.singularities.len(),
        field.report.seconds.get("total").copied().unwrap_or(0.0)
    ));
    let mut stage = field.record.clone();
    stage.seconds.insert("stroke_analysis".into(), strokes_s);
    record.stages.push(stage);
    record.parameters.insert(
        "harmonic_report".into(),
        serde_json::to_value(&field.report).unwrap_or_default(),
    );
    record.singularities = field.singularities.clone();
    let (mut u, mut v) = (field.u, field.v);
    if params.stop_after != Stage::Harmonic {
        // (2ii) 2D BendField.
        let progress = StageProgress::start("2D BendField (Eq. 6)");
        let refined = bend2d::bend2d(&graph, &constraints, &u, &v, &params.bend2d)?;
        progress.done(&format!(
            "bend2d: {} iterations, {:.2} s",
            refined.record.iterations, refined.record.seconds["total"]
        ));
        record.stages.push(refined.record);
        record.convergence.insert("bend2d".into(), refined.history);
        (u, v) = (refined.u, refined.v);
    }
    let lifted = if params.stop_after == Stage::Harmonic {
        None
    } else {
        // (3i) Local 3D estimate with the labeling of the Appendix.
        let mut node_hints = Vec::new();
        for (k, h) in inputs.hints.iter().enumerate() {
            let [c, r] = [h.pixel[0] as usize, h.pixel[1] as usize];
            let Some(node) = graph.node_at(c, r) else {
                return Err(Error::input(format!(
                    "hint {k} at pixel [{c}, {r}] is on a discontinuity stroke or in a patch without strokes"
                )));
            };
            node_hints.push(crate::lift::NodeHint { node, lean: h.lean });
        }
        let t = std::time::Instant::now();
        let (uu, vv, report) = crate::lift::lift(&graph, &u, &v, &node_hints)?;
        record.parameters.insert(
            "lift_report".into(),
            serde_json::to_value(&report).unwrap_or_default(),
        );
        let mut stage = crate::pipeline::StageRecord {
            name: "lift".into(),
            solver: "trws".into(),
            unknowns: graph.n_nodes(),
            ..Default::default()
        };
        stage.iterations = report.trws.iterations as u64;
        stage
            .seconds
            .insert("total".into(), t.elapsed().as_secs_f64());
        record.stages.push(stage);
        Some((uu, vv))
    };
    write_outputs(
        inputs,
        &analysis,
        &graph,
        &u,
        &v,
        &field.singularities,
        out,
        &mut record,
    )?;
    if let Some((uu, vv)) = lifted {
        write_lift_outputs(inputs, &analysis, &graph, &uu, &vv, out, &mut record)?;
    }
    io::json::write_json(&out.join("run.json"), &record)?;
    Ok(record)
}

fn nodes_with_theta(graph: &PixelGraph, theta: &[f64]) -> Vec<u32> {
    (0..graph.n_nodes() as u32)
        .filter(|&n| {
            let [c, r] = graph.pixel(n);
            theta[r as usize * graph.width + c as usize].is_finite()
        })
        .collect()
}

fn constraints_at(graph: &PixelGraph, theta: &[f64], weight: &[f64]) -> Vec<StrokeConstraint> {
    nodes_with_theta(graph, theta)
        .into_iter()
        .map(|n| {
            let [c, r] = graph.pixel(n);
            let k = r as usize * graph.width + c as usize;
            StrokeConstraint {
                node: n,
                theta: theta[k],
                weight: if weight[k].is_finite() {
                    weight[k]
                } else {
                    1.0
                },
            }
        })
        .collect()
}

/// Per-pixel (H, W, dim) array of a node field, with mask pixels that are not nodes
/// (discontinuity strokes) filled from the nearest node (breadth first over the mask).
/// Pixels of dropped patches stay NaN.
pub fn fill_from_nearest_node(
    graph: &PixelGraph,
    mask: &Mask,
    excluded_patches: &[bool],
    dim: usize,
    values: &[f64],
) -> Vec<f32> {
    let (w, h) = (graph.width, graph.height);
    let mut out = crate::field::to_image_array(graph, dim, values);
    let mut source = vec![NONE; w * h];
    let mut queue = VecDeque::new();
    for (p, &n) in graph.node_of_pixel().iter().enumerate() {
        if n != NONE {
            source[p] = n;
            queue.push_back(p);
        }
    }
    while let Some(p) = queue.pop_front() {
        let (c, r) = (p % w, p / w);
        let nbrs = [
            (c + 1 < w).then(|| p + 1),
            (c > 0).then(|| p - 1),
            (r + 1 < h).then(|| p + w),
            (r > 0).then(|| p - w),
        ];
        for q in nbrs.into_iter().flatten() {
            if mask.inside[q] && !excluded_patches[q] && source[q] == NONE {
                source[q] = source[p];
                for k in 0..dim {
                    out[q * dim + k] = values[source[p] as usize * dim + k] as f32;
                }
                queue.push_back(q);
            }
        }
    }
    out
}

/// Mask pixels of patches left out of the solve (neither nodes nor discontinuity pixels):
/// they stay NaN in the outputs.
fn dropped_patch_pixels(
    inputs: &RunInputs,
    analysis: &sketch::StrokeAnalysis,
    graph: &PixelGraph,
) -> Vec<bool> {
    (0..graph.width * graph.height)
        .map(|p| {
            inputs.mask.inside[p] && !analysis.discontinuity[p] && graph.node_of_pixel()[p] == NONE
        })
        .collect()
}

#[allow(clippy::too_many_arguments)]
fn write_outputs(
    inputs: &RunInputs,
    analysis: &sketch::StrokeAnalysis,
    graph: &PixelGraph,
    u: &[f64],
    v: &[f64],
    singularities: &[Singularity],
    out: &Path,
    record: &mut RunRecord,
) -> Result<()> {
    let (w, h) = (graph.width, graph.height);
    // Pixels of patches left out stay NaN; discontinuity pixels take the nearest node.
    let dropped = dropped_patch_pixels(inputs, analysis, graph);
    let u_img = fill_from_nearest_node(graph, &inputs.mask, &dropped, 2, u);
    let v_img = fill_from_nearest_node(graph, &inputs.mask, &dropped, 2, v);
    io::npy::write_f32(&out.join("u.npy"), &[h, w, 2], &u_img)?;
    io::npy::write_f32(&out.join("v.npy"), &[h, w, 2], &v_img)?;
    // Normals come from the bend3d stage; until it runs, the view direction stands in.
    let flat: Vec<f32> = u_img
        .chunks(2)
        .flat_map(|c| {
            if c[0].is_nan() {
                [f32::NAN; 3]
            } else {
                [0.0, 0.0, 1.0]
            }
        })
        .collect();
    io::npy::write_f32(&out.join("normals.npy"), &[h, w, 3], &flat)?;
    record.warnings.push(
        "normals.npy holds the view direction (0, 0, 1): normals are estimated by the bend3d stage"
            .into(),
    );
    let pairs = |a: &[f32]| -> Vec<[f32; 2]> { a.chunks(2).map(|c| [c[0], c[1]]).collect() };
    let marks: Vec<SingularityMark> = singularities
        .iter()
        .map(|s| SingularityMark {
            x: s.center[0],
            y: s.center[1],
            index: s.index,
        })
        .collect();
    let picture = hatching::hatching(
        w,
        h,
        &inputs.sketch.data,
        &pairs(&u_img),
        &pairs(&v_img),
        &marks,
        &HatchingStyle::default(),
    );
    io::png::write_rgb8(&out.join("hatching.png"), w, h, &picture)?;
    io::png::write_rgb8(
        &out.join("orientation.png"),
        w,
        h,
        &sketch::orientation_picture(&inputs.sketch, analysis),
    )?;
    record.outputs = [
        "u.npy",
        "v.npy",
        "normals.npy",
        "hatching.png",
        "orientation.png",
        "run.json",
    ]
    .map(String::from)
    .to_vec();
    Ok(())
}

/// Normals from the lifted cross (N = U x V facing the viewer), `field3d.npy` (U then V),
/// `normal_map.png` and `shading.png`. Replaces the view-direction placeholder.
fn write_lift_outputs(
    inputs: &RunInputs,
    analysis: &sketch::StrokeAnalysis,
    graph: &PixelGraph,
    uu: &[[f64; 3]],
    vv: &[[f64; 3]],
    out: &Path,
    record: &mut RunRecord,
) -> Result<()> {
    let (w, h) = (graph.width, graph.height);
    let dropped = dropped_patch_pixels(inputs, analysis, graph);
    let normals: Vec<f64> = uu
        .iter()
        .zip(vv)
        .flat_map(|(a, b)| crate::lift::normal(*a, *b))
        .collect();
    let field3d: Vec<f64> = uu
        .iter()
        .zip(vv)
        .flat_map(|(a, b)| [a[0], a[1], a[2], b[0], b[1], b[2]])
        .collect();
    let n_img = fill_from_nearest_node(graph, &inputs.mask, &dropped, 3, &normals);
    let f_img = fill_from_nearest_node(graph, &inputs.mask, &dropped, 6, &field3d);
    io::npy::write_f32(&out.join("normals.npy"), &[h, w, 3], &n_img)?;
    io::npy::write_f32(&out.join("field3d.npy"), &[h, w, 6], &f_img)?;
    let triples: Vec<[f32; 3]> = n_img.chunks(3).map(|c| [c[0], c[1], c[2]]).collect();
    let shading =
        crate::render::shading::shading(w, h, &triples, &inputs.sketch.data, &Default::default());
    io::png::write_rgb8(
        &out.join("normal_map.png"),
        w,
        h,
        &crate::render::shading::normal_map(w, h, &triples),
    )?;
    io::png::write_rgb8(&out.join("shading.png"), w, h, &shading)?;
    record
        .warnings
        .retain(|m| !m.starts_with("normals.npy holds the view direction"));
    record.warnings.push(
        "normals.npy is the local 3D lift (Sec. 5.3); the 3D BendField refinement (Eq. 4) is not implemented yet".into(),
    );
    record
        .outputs
        .extend(["field3d.npy", "normal_map.png", "shading.png"].map(String::from));
    Ok(())
}
