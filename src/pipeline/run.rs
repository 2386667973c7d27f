//! The stage sequence of one layer, the paper's Algorithm (Sec. 5.4): (1) stroke
//! constraints (Sec. 4), (2i) the cross field (Eq. 5), (2ii) the 2D BendField (Eq. 6),
//! (3) the local lift and the 3D BendField (Eq. 4), then the outputs
//! ([`super::outputs`]). Layered drawings: [`super::layers`]; parameters:
//! [`super::params`].

pub use super::layers::{
    layers_with_hints, run_layers, run_layers_with_images, union_of_masks, LayeredRun,
};
pub use super::outputs::{fill_from_nearest_node, DIFFUSION_SWEEPS};
use super::outputs::{write_applications, write_lift_outputs, write_outputs};
pub use super::params::{Preset, RunParams, Stage, StagePlan};

use crate::domain::{Lattice, Mask, PixelGraph};
use crate::error::{Error, Result};
use crate::io::png::{GrayImage, RgbImage};
use crate::pipeline::bend2d::{self, Bend2dParams};
use crate::pipeline::bend3d::{self, Bend3dParams};
use crate::pipeline::cross_field;
use crate::pipeline::refine3d;
use crate::pipeline::StageRecord;
use crate::pipeline::{inputs, RunRecord};
use crate::progress::StageProgress;
use crate::sketch;
use crate::solvers::greedy_miq::GreedyParams;
use crate::terms::vector_strokes::StrokeConstraint;
use crate::{io, memory};
use std::path::Path;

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

impl RunInputs {
    /// A synthetic scene's sketch, mask and convex / concave hints (as a user would click
    /// them), with the stroke angles estimated from the sketch.
    pub fn from_scene(scene: &crate::synth::SyntheticScene) -> Result<Self> {
        Ok(RunInputs {
            sketch: sketch::rgb_image_from_bytes(scene.width, scene.height, &scene.sketch_rgb)?,
            mask: scene.mask.clone(),
            discontinuities: None,
            theta: None,
            hints: scene
                .hints
                .iter()
                .map(|h| inputs::Hint {
                    pixel: [h.pixel[0] as i64, h.pixel[1] as i64],
                    lean: h.lean,
                })
                .collect(),
        })
    }
}

/// Bytes a run of the default spec needs per masked pixel: the peak resident memory
/// measured by `bendfield bench --repeat 1 --stop-after param` (VmHWM) was 6.8, 5.3 and
/// 5.0 kB a pixel on the Rust-generated cylinder at 200, 300 and 400 px (10.8k to 43k
/// pixels), 5.3 on bag l3, 4.7 on bag l1, 5.0 on vacuum l2 and 4.7 on vacuum l1 (206k
/// pixels), since bend2d assembles in node blocks (2026-12-23; 6.5-9.0 kB with the scalar
/// pattern, 20-21.5 kB with per-element slots). 7,500 bytes a pixel is above all seven,
/// by 11-61% (docs/reliability.md). Specs with the refine3d stage (6 unknowns per node),
/// a Cholesky-solved bend2d or a bend2d model with unknowns of its own (scalar layout)
/// need more; the guard does not model them.
pub const RUN_BYTES_PER_PIXEL: u64 = 7_500;

/// Per-pixel arrays of one layer's result (NaN where the layer has no value), kept for
/// compositing layers.
#[derive(Debug, Clone, Default)]
pub struct LayerImages {
    pub u: Vec<f32>,
    pub v: Vec<f32>,
    /// (H, W, 3) unit normals, when a 3D stage ran.
    pub normals: Option<Vec<f32>>,
    /// (H, W, 6) unit U then V.
    pub field3d: Option<Vec<f32>>,
    /// (H, W, 2) transitions of the right and upper edges, as in `transitions.npy`.
    pub transitions: Vec<i8>,
    pub singularities: Vec<crate::cross::export::SingularityEntry>,
    /// (H, W) heights of the height stage (depth.npy).
    pub depth: Option<Vec<f32>>,
    /// (H, W, 2) texture coordinates of the param stage (st.npy).
    pub st: Option<Vec<f32>>,
}

/// Runs the pipeline on one layer and writes its outputs into `out` (an existing,
/// writable folder). Returns the run record (also written as `run.json`).
pub fn run(
    inputs: &RunInputs,
    params: &RunParams,
    out: &Path,
    record: RunRecord,
) -> Result<RunRecord> {
    Ok(run_layer(inputs, params, Some(out), record, None)?.0)
}

/// [`run`] warm-started from a previous run's fields and transitions
/// ([`super::warm_start`]): the greedy cross field is skipped and bend2d and bend3d start
/// from the previous result, when the new pixel graph's edges are all edges of the
/// previous one (otherwise a cold run, with a warning in the record).
pub fn run_warm(
    inputs: &RunInputs,
    params: &RunParams,
    warm: &super::warm_start::WarmStart,
    out: &Path,
    record: RunRecord,
) -> Result<RunRecord> {
    Ok(run_layer(inputs, params, Some(out), record, Some(warm))?.0)
}

/// A run kept in memory ([`run_in_memory`], [`run_layers_in_memory`]): what the command
/// line writes, without a folder on disk.
#[derive(Debug, Clone, Default)]
pub struct MemoryRun {
    /// The run record (run.json), its `outputs` the files below.
    pub record: RunRecord,
    /// The arrays of the written .npy files (the composite's, for layers).
    pub images: LayerImages,
    /// Each layer's record and arrays, in order (empty unless several layers ran).
    pub layers: Vec<(RunRecord, LayerImages)>,
    /// Every file of the output folder, byte for byte as [`run`] / [`run_layers`] write
    /// them (and convergence.svg, as the command line adds it), run.json holding `record`.
    pub files: crate::io::MemoryFiles,
}

/// Runs the pipeline on one layer writing nothing to disk: the record, the arrays the
/// files of [`run`] hold (value for value) and those files' bytes, for callers that keep
/// results in memory (the Python binding).
pub fn run_in_memory(
    inputs: &RunInputs,
    params: &RunParams,
    record: RunRecord,
) -> Result<MemoryRun> {
    let folder = crate::io::MemoryFolder::new();
    let (record, images) = run_layer(inputs, params, Some(folder.path()), record, None)?;
    let record = write_convergence(folder.path(), record)?;
    Ok(MemoryRun {
        record,
        images,
        layers: Vec::new(),
        files: folder.into_files(),
    })
}

/// [`run_layers`] writing nothing to disk: the composite's and each layer's record and
/// arrays, and the bytes of every file of the output folder (`layer_K/...` included).
pub fn run_layers_in_memory(
    layers: &[RunInputs],
    params: &RunParams,
    record: RunRecord,
) -> Result<MemoryRun> {
    let folder = crate::io::MemoryFolder::new();
    let (record, images, layers) = run_layers_with_images(layers, params, folder.path(), record)?;
    let record = write_convergence(folder.path(), record)?;
    Ok(MemoryRun {
        record,
        images,
        layers,
        files: folder.into_files(),
    })
}

/// Writes convergence.svg beside run.json when the run has iteration histories, lists it
/// in the record and rewrites run.json (the last step of `bendfield run`).
/// Without the `cli` feature (no plotters) there is no plot and the record stays as it is.
pub fn write_convergence(out: &Path, mut record: RunRecord) -> Result<RunRecord> {
    #[cfg(feature = "cli")]
    if crate::render::convergence::write_convergence_svg(out, &record.convergence)? {
        record.outputs.push("convergence.svg".into());
        io::json::write_json(&out.join("run.json"), &record)?;
    }
    #[cfg(not(feature = "cli"))]
    let _ = (out, &mut record);
    Ok(record)
}

pub(super) fn check_sizes(inputs: &RunInputs, what: &str) -> Result<()> {
    let (w, h) = (inputs.mask.width, inputs.mask.height);
    if (inputs.sketch.width, inputs.sketch.height) != (w, h) {
        return Err(Error::input(format!(
            "{what}: the sketch is {}x{} but the mask is {w}x{h}; they must have the same size",
            inputs.sketch.width, inputs.sketch.height
        )));
    }
    Ok(())
}

/// One layer: the pipeline, its outputs in `out`, and its per-pixel arrays.
pub(super) fn run_layer(
    inputs: &RunInputs,
    params: &RunParams,
    out: Option<&Path>,
    mut record: RunRecord,
    warm: Option<&super::warm_start::WarmStart>,
) -> Result<(RunRecord, LayerImages)> {
    let (w, h) = (inputs.mask.width, inputs.mask.height);
    check_sizes(inputs, "layer")?;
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
    let progress = StageProgress::stage("strokes", "stroke analysis");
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
            crate::progress::note(&format!("warning: {p}"));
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
    // A warm start replaces the cross field when the graph allows it.
    let t = std::time::Instant::now();
    let prepared = match warm {
        Some(ws) => match ws.prepare(&mut graph, &constraints) {
            Ok(p) => Some(p),
            Err(why) => {
                let w = format!(
                    "--warm-start {}: not used, {why}; the run started cold",
                    ws.dir.display()
                );
                crate::progress::note(&format!("warning: {w}"));
                record.warnings.push(w);
                record.warm_start = Some(serde_json::json!({
                    "from": ws.dir.display().to_string(),
                    "reused": [],
                    "fallback": why,
                }));
                None
            }
        },
        None => None,
    };
    let (singularities, mut u, mut v) = match &prepared {
        Some(p) => {
            let mut stage = crate::pipeline::StageRecord {
                name: "cross_field".into(),
                solver: "warm start (transitions.npy, u.npy, v.npy)".into(),
                unknowns: 2 * graph.n_nodes(),
                ..Default::default()
            };
            stage
                .seconds
                .insert("total".into(), t.elapsed().as_secs_f64());
            stage.seconds.insert("stroke_analysis".into(), strokes_s);
            record.stages.push(stage);
            (p.singularities.clone(), p.u.clone(), p.v.clone())
        }
        None => {
            // (2i) Harmonic cross field.
            let progress =
                StageProgress::stage("cross_field", "cross field (Eq. 5, greedy mixed-integer)");
            let settings = &params.cross_field.settings;
            // The single-level check solves on its own copy: the solve sets the transitions.
            let unsolved =
                (params.check_single_level && settings.coarse_levels > 0).then(|| graph.clone());
            let field = cross_field::cross_field(
                &mut graph,
                &constraints,
                settings,
                &params.cross_field.model,
            )
            .map_err(|e| in_patch(e, &graph).in_stage("cross_field"))?;
            progress.done(&format!(
                "cross_field: {} singularities, {:.2} s",
                field.singularities.len(),
                field.report.seconds.get("total").copied().unwrap_or(0.0)
            ));
            let mut stage = field.record.clone();
            // Only a solve that went through coarse levels (a coarse level whose patch lost
            // its strokes sends the greedy to the pixel graph alone) has something to check.
            if let Some(mut single_graph) = unsolved.filter(|_| !stage.coarse_levels.is_empty()) {
                let single = GreedyParams {
                    coarse_levels: 0,
                    ..*settings
                };
                check_single_level(&mut stage, &mut record.warnings, || {
                    cross_field::cross_field(
                        &mut single_graph,
                        &constraints,
                        &single,
                        &params.cross_field.model,
                    )
                    .map(|f| f.record)
                    .map_err(|e| in_patch(e, &single_graph).in_stage("cross_field"))
                })?;
            }
            stage.seconds.insert("stroke_analysis".into(), strokes_s);
            record.stages.push(stage);
            record.parameters.insert(
                "cross_field_report".into(),
                serde_json::to_value(&field.report).unwrap_or_default(),
            );
            (field.singularities, field.u, field.v)
        }
    };
    record.singularities = singularities.clone();
    if let Some(stage) = &params.bend2d {
        // (2ii) 2D BendField.
        let progress = StageProgress::stage("bend2d", "2D BendField (Eq. 6)");
        // A warm start is already the better start: no coarse-to-fine in front of it.
        let mut settings = stage.settings.clone();
        if prepared.is_some() {
            settings.coarse_levels = 0;
        }
        let mut refined = bend2d::bend2d(&graph, &constraints, &u, &v, &settings, &stage.model)
            .map_err(|e| in_patch(e, &graph).in_stage("bend2d"))?;
        progress.done(&format!(
            "bend2d: {} iterations, {:.2} s",
            refined.record.iterations, refined.record.seconds["total"]
        ));
        if params.check_single_level && !refined.record.coarse_levels.is_empty() {
            let single = Bend2dParams {
                coarse_levels: 0,
                ..settings.clone()
            };
            check_single_level(&mut refined.record, &mut record.warnings, || {
                bend2d::bend2d(&graph, &constraints, &u, &v, &single, &stage.model)
                    .map(|r| r.record)
                    .map_err(|e| in_patch(e, &graph).in_stage("bend2d"))
            })?;
        }
        record.stages.push(refined.record);
        record.convergence.insert("bend2d".into(), refined.history);
        (u, v) = (refined.u, refined.v);
    }
    let lifted = if params.bend2d.is_none() {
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
        let progress = StageProgress::stage("lift", "local 3D lift (Sec. 5.3, TRW-S labeling)");
        if params.bend3d.as_ref().is_some_and(|b| b.settings.unit_2d) {
            u = bend3d::unit_directions(&u);
            v = bend3d::unit_directions(&v);
        }
        let silhouette_cost = params
            .bend3d
            .as_ref()
            .map_or(0.0, |b| b.settings.silhouette_cost);
        let lift_options = crate::lift::LiftOptions {
            anchor_sign_regions: params
                .bend3d
                .as_ref()
                .is_some_and(|b| b.settings.anchor_sign_regions),
            outward: if silhouette_cost > 0.0 {
                crate::lift::silhouette_outward(&graph, &inputs.mask, crate::lift::BORDER_BAND)
            } else {
                Vec::new()
            },
            silhouette_cost,
            silhouette_tangency: params
                .bend3d
                .as_ref()
                .map_or(0.0, |b| b.settings.silhouette_tangency),
        };
        // A warm start with the same hints carries the previous 3D cross over.
        let warm_lift = prepared
            .as_ref()
            .filter(|_| warm.is_some_and(|w| w.same_hints))
            .and_then(|p| p.lift(&u, &v));
        let mut stage = crate::pipeline::StageRecord {
            name: "lift".into(),
            unknowns: graph.n_nodes(),
            ..Default::default()
        };
        let warm_lifted = warm_lift.is_some();
        let (uu, vv) = match warm_lift {
            Some((uu, vv)) => {
                stage.solver = "warm start (field3d.npy)".into();
                progress.done(&format!(
                    "lift: from the previous field3d.npy, {:.2} s",
                    t.elapsed().as_secs_f64()
                ));
                (uu, vv)
            }
            None => {
                let (uu, vv, report) =
                    crate::lift::lift_with(&graph, &u, &v, &node_hints, &lift_options)?;
                record.parameters.insert(
                    "lift_report".into(),
                    serde_json::to_value(&report).unwrap_or_default(),
                );
                stage.solver = "trws".into();
                stage.iterations = report.trws.iterations as u64;
                progress.done(&format!(
                    "lift: {} TRW-S iterations, {:.2} s",
                    report.trws.iterations,
                    t.elapsed().as_secs_f64()
                ));
                (uu, vv)
            }
        };
        stage
            .seconds
            .insert("total".into(), t.elapsed().as_secs_f64());
        record.stages.push(stage);
        if let Some(stage) = &params.bend3d {
            // (3ii) 3D BendField.
            let progress =
                StageProgress::stage("bend3d", "3D BendField (Eq. 4, augmented Lagrangian)");
            // From a warm lift (the previous run's feasible 3D cross) the relaxation that
            // lets nodes change branch has nothing to do: branch Newton starts at once.
            let mut settings = stage.settings.clone();
            if warm_lifted && settings.branch_newton == bend3d::BranchNewtonMode::AfterRelaxation {
                settings.branch_newton = bend3d::BranchNewtonMode::FromLift;
            }
            let mut refined = bend3d::bend3d(&graph, &u, &v, &uu, &vv, &settings, &stage.model)
                .map_err(|e| in_patch(e, &graph).in_stage("bend3d"))?;
            progress.done(&format!(
                "bend3d: {} outer iterations, max |U.V| = {:.1e}, {:.2} s",
                refined.record.iterations,
                refined.report.max_violation,
                refined.record.seconds["total"]
            ));
            // A warm lift goes to branch Newton at once, without the coarse levels.
            if params.check_single_level && !refined.record.coarse_levels.is_empty() {
                let single = Bend3dParams {
                    coarse_levels: 0,
                    ..settings.clone()
                };
                check_single_level(&mut refined.record, &mut record.warnings, || {
                    bend3d::bend3d(&graph, &u, &v, &uu, &vv, &single, &stage.model)
                        .map(|r| r.record)
                        .map_err(|e| in_patch(e, &graph).in_stage("bend3d"))
                })?;
            }
            record.stages.push(refined.record);
            record.convergence.insert("bend3d".into(), refined.history);
            let chosen = match &params.refine3d {
                // (3ii') The full 3D refinement (issue 13): its cross replaces bend3d's.
                Some(stage) => {
                    let progress =
                        StageProgress::stage("refine3d", "full 3D refinement (Sec. 5.2)");
                    let full = refine3d::refine3d(
                        &graph,
                        &constraints,
                        &refined.uu,
                        &refined.vv,
                        &stage.settings,
                        &stage.model,
                    )
                    .map_err(|e| in_patch(e, &graph).in_stage("refine3d"))?;
                    progress.done(&format!(
                        "refine3d: {} iterations, max |c| = {:.1e}, {:.2} s",
                        full.record.iterations,
                        full.report.max_violation,
                        full.record.seconds["total"]
                    ));
                    record.stages.push(full.record);
                    record.convergence.insert("refine3d".into(), full.history);
                    Some((full.uu, full.vv))
                }
                None => Some((refined.uu, refined.vv)),
            };
            chosen
                .map(|(uu, vv)| match &params.integrate {
                    // The normals of the nearest integrable surface replace the estimated ones.
                    Some(stage) => {
                        let progress = StageProgress::stage(
                            "integrate",
                            "integrable normals (weighted height fit)",
                        );
                        let fit = crate::integrate::integrate_frame(
                            &graph,
                            &uu,
                            &vv,
                            &stage.settings,
                            &stage.model,
                        )?;
                        progress.done(&format!(
                            "integrate: normals turned {:.2} deg mean, {:.1} deg max",
                            fit.mean_turn_deg, fit.max_turn_deg
                        ));
                        record.stages.push(fit.record);
                        Ok((fit.uu, fit.vv))
                    }
                    None => Ok((uu, vv)),
                })
                .transpose()?
        } else {
            Some((uu, vv))
        }
    };
    // A warm start's gauge is undone first, so an unchanged graph combs into the
    // previous run's frames.
    let lifted = match &prepared {
        Some(p) => {
            p.ungauge_2d(&mut u, &mut v);
            p.ungauge_graph(&mut graph);
            let mut reused = vec!["transitions.npy", "u.npy", "v.npy"];
            if record
                .stages
                .iter()
                .any(|s| s.solver.contains("field3d.npy"))
            {
                reused.push("field3d.npy");
            }
            record.warm_start = Some(serde_json::json!({
                "from": warm.map(|w| w.dir.display().to_string()),
                "reused": reused,
                "skipped": if reused.len() > 3 { vec!["cross_field", "lift"] } else { vec!["cross_field"] },
                "edges": p.edges,
                "edges_dropped": p.edges_dropped,
            }));
            lifted.map(|(mut uu, mut vv)| {
                p.ungauge_3d(&mut uu, &mut vv);
                (uu, vv)
            })
        }
        None => lifted,
    };
    // Comb once every stage that reads the labels has run: the written fields then keep
    // one label and sign within each cut patch, and the graph's transitions (written as
    // transitions.npy) describe the combed field.
    let combing = crate::param::comb::comb_in_place(&mut graph);
    crate::param::comb::rotate_frames::<2>(&combing.rotation, &mut u, &mut v);
    let lifted = lifted.map(|(mut uu, mut vv)| {
        for ((a, b), &r) in uu.iter_mut().zip(vv.iter_mut()).zip(&combing.rotation) {
            (*a, *b) = crate::cross::transition::permute(r as i32, *a, *b);
        }
        (uu, vv)
    });
    let mut images = write_outputs(
        inputs,
        &analysis,
        &graph,
        &u,
        &v,
        &singularities,
        params.hatching_spacing,
        out,
        &mut record,
    )?;
    if let Some((uu, vv)) = lifted {
        for w in super::hint_check::lean_warnings(&graph, &inputs.hints, &uu, &vv) {
            crate::progress::note(&format!("warning: {w}"));
            record.warnings.push(w);
        }
        let (n, f) = write_lift_outputs(inputs, &analysis, &graph, &uu, &vv, out, &mut record)?;
        if params.bend3d.is_some() {
            let (depth, st) =
                write_applications(inputs, params, &graph, &uu, &vv, &n, out, &mut record)
                    .map_err(|e| in_patch(e, &graph))?;
            images.depth = depth;
            images.st = st;
        }
        images.normals = Some(n);
        images.field3d = Some(f);
    }
    if let Some(out) = out {
        io::json::write_json(&out.join("run.json"), &record)?;
    }
    Ok((record, images))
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

/// Adds the patch to a solver error that names an unknown's pixel (`... at pixel [c, r]
/// ...`): its connected component of the pixel graph and that component's size.
fn in_patch(e: Error, graph: &PixelGraph) -> Error {
    let Error::Solver { stage, msg } = &e else {
        return e;
    };
    let pixel = msg.split("at pixel [").nth(1).and_then(|rest| {
        let (c, rest) = rest.split_once(", ")?;
        let (r, _) = rest.split_once(']')?;
        Some((
            c.trim().parse::<usize>().ok()?,
            r.trim().parse::<usize>().ok()?,
        ))
    });
    let Some(node) = pixel.and_then(|(c, r)| graph.node_at(c, r)) else {
        return e;
    };
    let patch = graph.components()[node as usize] as usize;
    Error::solver(
        stage.clone(),
        format!(
            "{msg}; the pixel is in patch {patch} ({} pixels) of {} patches",
            graph.component_sizes()[patch],
            graph.n_components()
        ),
    )
}

/// `run --check-single-level`: solves the stage again on the full resolution alone
/// (`single_level`, with its own progress line), records it in the coarse-to-fine stage's
/// record and warns when the coarse-to-fine energy ended more than
/// [`crate::record::COARSE_TO_FINE_TOLERANCE`] above it.
fn check_single_level(
    stage: &mut StageRecord,
    warnings: &mut Vec<String>,
    single_level: impl FnOnce() -> Result<StageRecord>,
) -> Result<()> {
    let progress = StageProgress::stage(&stage.name, "single-level check");
    let single = single_level()?;
    progress.done(&format!("{}: single-level check", stage.name));
    let check = crate::record::SingleLevelCheck::of(stage, &single);
    warnings.extend(check.warning(&stage.name));
    stage.single_level = Some(check);
    Ok(())
}
