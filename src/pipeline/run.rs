//! `bendfield run`: the pipeline of the paper's Algorithm (Sec. 5.4) as far as it is
//! implemented: (1) stroke constraints (Sec. 4), (2i) the unit-length harmonic cross field
//! (Eq. 5). Later stages (2ii bend2d, 3 bend3d) extend this file.

use crate::cross::singularities::Singularity;
use crate::domain::{Lattice, Mask, PixelGraph, NONE};
use crate::error::{Error, Result};
use crate::io::png::{GrayImage, RgbImage};
use crate::pipeline::bend2d::{self, Bend2dParams};
use crate::pipeline::bend3d::{self, Bend3dParams};
use crate::pipeline::cross_field;
use crate::pipeline::{inputs, RunRecord};
use crate::progress::StageProgress;
use crate::render::hatching::{self, HatchingStyle, SingularityMark};
use crate::sketch::{self, StrokeParams};
use crate::solvers::greedy_miq::GreedyParams;
use crate::term_kind::StageModel;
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
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Stage {
    /// Stroke constraints and the harmonic cross field of Eq. 5.
    CrossField,
    /// The free-length 2D BendField of Eq. 6, then the local 3D lift (Sec. 5.3).
    Bend2d,
    /// The 3D BendField of Eq. 4 and the normals: the whole Algorithm (the default).
    Bend3d,
}

/// One stage of a run: the settings of its solver and the terms (and constraints) of its
/// model, as the energy spec lists them.
#[derive(Debug, Clone, Serialize)]
pub struct StagePlan<S> {
    pub settings: S,
    pub model: StageModel,
}

/// Everything a run needs besides its inputs: what an energy spec resolves to
/// ([`crate::spec::run_params`]).
#[derive(Debug, Clone, Serialize)]
pub struct RunParams {
    pub preset: Preset,
    pub strokes: StrokeParams,
    /// Eq. 5.
    pub cross_field: StagePlan<GreedyParams>,
    /// Eq. 6; absent when the run stops after the cross field.
    pub bend2d: Option<StagePlan<Bend2dParams>>,
    /// Eq. 4; absent when the run stops after the 2D stages and the lift.
    pub bend3d: Option<StagePlan<Bend3dParams>>,
    /// Image mapped onto the (s, t) parametrization in `texture.png` (a checkerboard when
    /// absent).
    pub texture: Option<std::path::PathBuf>,
}

impl RunParams {
    /// The last stage that runs.
    pub fn last_stage(&self) -> Stage {
        if self.bend3d.is_some() {
            Stage::Bend3d
        } else if self.bend2d.is_some() {
            Stage::Bend2d
        } else {
            Stage::CrossField
        }
    }

    /// Drops the stages after `stage`.
    pub fn stop_after(&mut self, stage: Stage) {
        if stage < Stage::Bend3d {
            self.bend3d = None;
        }
        if stage < Stage::Bend2d {
            self.bend2d = None;
        }
    }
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
}

/// Runs the pipeline on one layer and writes its outputs into `out` (an existing,
/// writable folder). Returns the run record (also written as `run.json`).
pub fn run(
    inputs: &RunInputs,
    params: &RunParams,
    out: &Path,
    record: RunRecord,
) -> Result<RunRecord> {
    Ok(run_layer(inputs, params, out, record)?.0)
}

fn check_sizes(inputs: &RunInputs, what: &str) -> Result<()> {
    let (w, h) = (inputs.mask.width, inputs.mask.height);
    if (inputs.sketch.width, inputs.sketch.height) != (w, h) {
        return Err(Error::input(format!(
            "{what}: the sketch is {}x{} but the mask is {w}x{h}; they must have the same size",
            inputs.sketch.width, inputs.sketch.height
        )));
    }
    Ok(())
}

/// Runs several (sketch, mask) layers independently (Sec. 8), each into `out/layer_K`
/// (K from 1), and composites them in order into `out`, later layers in front: a pixel
/// takes the values of the last layer whose result covers it. All inputs are checked
/// before any computation starts.
pub fn run_layers(
    layers: &[RunInputs],
    params: &RunParams,
    out: &Path,
    mut record: RunRecord,
) -> Result<RunRecord> {
    let Some(first) = layers.first() else {
        return Err(Error::input("no layers given"));
    };
    let (w, h) = (first.mask.width, first.mask.height);
    for (k, layer) in layers.iter().enumerate() {
        check_sizes(layer, &format!("layer {}", k + 1))?;
        if (layer.mask.width, layer.mask.height) != (w, h) {
            return Err(Error::input(format!(
                "layer {} is {}x{} but layer 1 is {w}x{h}; layers must have the same size",
                k + 1,
                layer.mask.width,
                layer.mask.height
            )));
        }
    }
    if layers.len() == 1 {
        return run(first, params, out, record);
    }
    let mut composite = LayerImages {
        u: vec![f32::NAN; w * h * 2],
        v: vec![f32::NAN; w * h * 2],
        normals: None,
        field3d: None,
    };
    let mut sketch = vec![[1.0f32; 3]; w * h];
    for (k, layer) in layers.iter().enumerate() {
        let dir = out.join(format!("layer_{}", k + 1));
        crate::io::ensure_output_dir(&dir)?;
        crate::progress::note(&format!("layer {} of {}", k + 1, layers.len()));
        let mut layer_record = RunRecord::new(&record.command);
        layer_record.inputs = record
            .inputs
            .iter()
            .filter(|(key, _)| key.ends_with(&format!("[{}]", k + 1)))
            .map(|(a, b)| (a.clone(), b.clone()))
            .collect();
        let (layer_record, images) = run_layer(layer, params, &dir, layer_record)?;
        for p in 0..w * h {
            for (a, b) in sketch[p].iter_mut().zip(layer.sketch.data[p]) {
                *a = a.min(b);
            }
            if !layer.mask.inside[p] {
                continue;
            }
            overwrite(&mut composite.u, &images.u, p, 2);
            overwrite(&mut composite.v, &images.v, p, 2);
            if let Some(n) = &images.normals {
                let c = composite
                    .normals
                    .get_or_insert_with(|| vec![f32::NAN; w * h * 3]);
                overwrite(c, n, p, 3);
            }
            if let Some(f) = &images.field3d {
                let c = composite
                    .field3d
                    .get_or_insert_with(|| vec![f32::NAN; w * h * 6]);
                overwrite(c, f, p, 6);
            }
        }
        record.masked_pixels += layer_record.masked_pixels;
        record.constrained_pixels += layer_record.constrained_pixels;
        record.layers.push(layer_record);
    }
    record.image_size = [w, h];
    io::npy::write_f32(&out.join("u.npy"), &[h, w, 2], &composite.u)?;
    io::npy::write_f32(&out.join("v.npy"), &[h, w, 2], &composite.v)?;
    record.outputs = vec!["u.npy".into(), "v.npy".into()];
    if let Some(n) = &composite.normals {
        io::npy::write_f32(&out.join("normals.npy"), &[h, w, 3], n)?;
        write_normal_pictures(w, h, n, &sketch, out)?;
        record
            .outputs
            .extend(["normals.npy", "normal_map.png", "shading.png"].map(String::from));
    }
    if let Some(f) = &composite.field3d {
        io::npy::write_f32(&out.join("field3d.npy"), &[h, w, 6], f)?;
        record.outputs.push("field3d.npy".into());
    }
    record.outputs.push("run.json".into());
    io::json::write_json(&out.join("run.json"), &record)?;
    Ok(record)
}

/// dst[p] = src[p] (dim values) when src has a finite value there.
fn overwrite(dst: &mut [f32], src: &[f32], p: usize, dim: usize) {
    let s = &src[p * dim..(p + 1) * dim];
    if s.iter().all(|x| x.is_finite()) {
        dst[p * dim..(p + 1) * dim].copy_from_slice(s);
    }
}

fn write_normal_pictures(
    w: usize,
    h: usize,
    n_img: &[f32],
    sketch: &[[f32; 3]],
    out: &Path,
) -> Result<()> {
    let triples: Vec<[f32; 3]> = n_img.chunks(3).map(|c| [c[0], c[1], c[2]]).collect();
    let shading = crate::render::shading::shading(w, h, &triples, sketch, &Default::default());
    io::png::write_rgb8(
        &out.join("normal_map.png"),
        w,
        h,
        &crate::render::shading::normal_map(w, h, &triples),
    )?;
    io::png::write_rgb8(&out.join("shading.png"), w, h, &shading)
}

/// One layer: the pipeline, its outputs in `out`, and its per-pixel arrays.
fn run_layer(
    inputs: &RunInputs,
    params: &RunParams,
    out: &Path,
    mut record: RunRecord,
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
    // (2i) Harmonic cross field.
    let progress = StageProgress::start("cross field (Eq. 5, greedy mixed-integer)");
    let field = cross_field::cross_field(
        &mut graph,
        &constraints,
        &params.cross_field.settings,
        &params.cross_field.model,
    )?;
    progress.done(&format!(
        "cross_field: {} singularities, {:.2} s",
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
    if let Some(stage) = &params.bend2d {
        // (2ii) 2D BendField.
        let progress = StageProgress::start("2D BendField (Eq. 6)");
        let refined = bend2d::bend2d(
            &graph,
            &constraints,
            &u,
            &v,
            &stage.settings,
            &stage.model,
        )?;
        progress.done(&format!(
            "bend2d: {} iterations, {:.2} s",
            refined.record.iterations, refined.record.seconds["total"]
        ));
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
        if params.bend3d.as_ref().is_some_and(|b| b.settings.unit_2d) {
            u = bend3d::unit_directions(&u);
            v = bend3d::unit_directions(&v);
        }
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
        if let Some(stage) = &params.bend3d {
            // (3ii) 3D BendField.
            let progress = StageProgress::start("3D BendField (Eq. 4, augmented Lagrangian)");
            let refined = bend3d::bend3d(&graph, &u, &v, &uu, &vv, &stage.settings, &stage.model)?;
            progress.done(&format!(
                "bend3d: {} outer iterations, max |U.V| = {:.1e}, {:.2} s",
                refined.record.iterations,
                refined.report.max_violation,
                refined.record.seconds["total"]
            ));
            record.stages.push(refined.record);
            record.convergence.insert("bend3d".into(), refined.history);
            Some((refined.uu, refined.vv))
        } else {
            Some((uu, vv))
        }
    };
    let mut images = write_outputs(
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
        let (n, f) = write_lift_outputs(inputs, &analysis, &graph, &uu, &vv, out, &mut record)?;
        if params.bend3d.is_some() {
            write_applications(inputs, params, &graph, &uu, &vv, &n, out, &mut record)?;
        }
        images.normals = Some(n);
        images.field3d = Some(f);
    }
    io::json::write_json(&out.join("run.json"), &record)?;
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
) -> Result<LayerImages> {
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
    Ok(LayerImages {
        u: u_img,
        v: v_img,
        normals: None,
        field3d: None,
    })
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
) -> Result<(Vec<f32>, Vec<f32>)> {
    let (w, h) = (graph.width, graph.height);
    let dropped = dropped_patch_pixels(inputs, analysis, graph);
    let normals: Vec<f64> = uu
        .iter()
        .zip(vv)
        .flat_map(|(a, b)| crate::lift::normal(*a, *b))
        .collect();
    let unit = |a: &[f64; 3]| {
        let len = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt().max(1e-300);
        a.map(|c| c / len)
    };
    let field3d: Vec<f64> = uu
        .iter()
        .zip(vv)
        .flat_map(|(a, b)| {
            let (a, b) = (unit(a), unit(b));
            [a[0], a[1], a[2], b[0], b[1], b[2]]
        })
        .collect();
    let mut n_img = fill_from_nearest_node(graph, &inputs.mask, &dropped, 3, &normals);
    let f_img = fill_from_nearest_node(graph, &inputs.mask, &dropped, 6, &field3d);
    diffuse_discontinuity_normals(graph, &inputs.mask, &dropped, &mut n_img);
    io::npy::write_f32(&out.join("normals.npy"), &[h, w, 3], &n_img)?;
    io::npy::write_f32(&out.join("field3d.npy"), &[h, w, 6], &f_img)?;
    write_normal_pictures(w, h, &n_img, &inputs.sketch.data, out)?;
    record
        .warnings
        .retain(|m| !m.starts_with("normals.npy holds the view direction"));
    if !record.stages.iter().any(|s| s.name == "bend3d") {
        record.warnings.push(
            "normals.npy is the local 3D lift (Sec. 5.3): the run stopped before the 3D BendField (Eq. 4)".into(),
        );
    }
    record
        .outputs
        .extend(["field3d.npy", "normal_map.png", "shading.png"].map(String::from));
    Ok((n_img, f_img))
}

/// Jacobi sweeps of the normal diffusion on discontinuity pixels (Sec. 8, after
/// Winnemoeller et al. 2009): mask pixels that are not nodes (and not in a dropped patch)
/// take the average of their 4-neighbours' normals, renormalized, with the nodes' normals
/// held fixed. Started from the nearest node's normal, so strokes wider than the sweep
/// count still get a value.
pub const DIFFUSION_SWEEPS: usize = 50;

fn diffuse_discontinuity_normals(
    graph: &PixelGraph,
    mask: &Mask,
    dropped: &[bool],
    n_img: &mut [f32],
) {
    let (w, h) = (graph.width, graph.height);
    let free: Vec<usize> = (0..w * h)
        .filter(|&p| mask.inside[p] && !dropped[p] && graph.node_of_pixel()[p] == NONE)
        .collect();
    if free.is_empty() {
        return;
    }
    let mut next = vec![[0.0f32; 3]; free.len()];
    for _ in 0..DIFFUSION_SWEEPS {
        for (slot, &p) in next.iter_mut().zip(&free) {
            let (c, r) = (p % w, p / w);
            let mut sum = [0.0f32; 3];
            for q in [
                (c + 1 < w).then(|| p + 1),
                (c > 0).then(|| p - 1),
                (r + 1 < h).then(|| p + w),
                (r > 0).then(|| p - w),
            ]
            .into_iter()
            .flatten()
            {
                let nq = &n_img[3 * q..3 * q + 3];
                if mask.inside[q] && nq.iter().all(|x| x.is_finite()) {
                    sum.iter_mut().zip(nq).for_each(|(a, b)| *a += b);
                }
            }
            let len = (sum[0] * sum[0] + sum[1] * sum[1] + sum[2] * sum[2]).sqrt();
            *slot = if len > 1e-12 {
                sum.map(|x| x / len)
            } else {
                [n_img[3 * p], n_img[3 * p + 1], n_img[3 * p + 2]]
            };
        }
        for (slot, &p) in next.iter().zip(&free) {
            n_img[3 * p..3 * p + 3].copy_from_slice(slot);
        }
    }
}

/// The applications of Sec. 8 on the final 3D cross: the height field integrated from the
/// normals (Fig. 22: `depth.npy`, `surface.obj`) and the texture parametrization E_param
/// (Fig. 21: `st.npy`, `texture.png`, a shaded checkerboard).
#[allow(clippy::too_many_arguments)]
fn write_applications(
    inputs: &RunInputs,
    params: &RunParams,
    graph: &PixelGraph,
    uu: &[[f64; 3]],
    vv: &[[f64; 3]],
    n_img: &[f32],
    out: &Path,
    record: &mut RunRecord,
) -> Result<()> {
    let (w, h) = (graph.width, graph.height);
    let normals: Vec<[f64; 3]> = uu
        .iter()
        .zip(vv)
        .map(|(a, b)| crate::lift::normal(*a, *b))
        .collect();
    let progress = StageProgress::start("height field (Fig. 22)");
    let height = crate::height::integrate_normals(graph, &normals, &Default::default())?;
    progress.done("height field");
    let depth = crate::field::to_image_array(graph, 1, &height.depth);
    io::npy::write_f32(&out.join("depth.npy"), &[h, w], &depth)?;
    crate::height::write_surface_obj(
        &out.join("surface.obj"),
        graph,
        &height.depth,
        Some(&normals),
    )?;
    record.stages.push(height.record);
    let progress = StageProgress::start("texture parametrization (E_param)");
    let (fu, fv) = crate::param::foreshortened_uv(uu, vv);
    let param = crate::param::parametrize(graph, &fu, &fv, &Default::default())?;
    progress.done("parametrization");
    crate::param::write_st_npy(&out.join("st.npy"), graph, &param.st)?;
    let st_img = crate::param::st_image(graph, &param.st);
    let st_pairs: Vec<[f32; 2]> = st_img.chunks(2).map(|c| [c[0], c[1]]).collect();
    let n_triples: Vec<[f32; 3]> = n_img.chunks(3).map(|c| [c[0], c[1], c[2]]).collect();
    let picture = crate::render::texture::texture(
        w,
        h,
        &st_pairs,
        &n_triples,
        &inputs.sketch.data,
        &Default::default(),
        &match &params.texture {
            Some(path) => crate::render::texture::TexturePattern::Image(io::png::read_rgb(path)?),
            None => crate::render::texture::TexturePattern::default(),
        },
    );
    io::png::write_rgb8(&out.join("texture.png"), w, h, &picture)?;
    record.stages.push(param.record);
    record
        .outputs
        .extend(["depth.npy", "surface.obj", "st.npy", "texture.png"].map(String::from));
    Ok(())
}
