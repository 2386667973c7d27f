//! The outputs of one layer: the 2D field (u.npy, v.npy, hatching.png, orientation.png),
//! the lifted and refined 3D cross (normals.npy, field3d.npy, normal_map.png, shading.png)
//! and the applications of Sec. 8 (depth.npy, surface.obj, st.npy, texture.png).
//! Discontinuity pixels take values from the nearest node, normals by diffusion.

use super::params::RunParams;
use super::run::{LayerImages, RunInputs};
use crate::cross::export::SingularityEntry;
use crate::cross::singularities::Singularity;
use crate::domain::{Mask, PixelGraph, NONE};
use crate::error::Result;
use crate::io;
use crate::pipeline::RunRecord;
use crate::progress::StageProgress;
use crate::render::hatching::{self, HatchingStyle, SingularityMark};
use crate::sketch;
use std::collections::VecDeque;
use std::path::Path;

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
        for q in crate::domain::grid_neighbours(p, w, h) {
            if mask.inside[q] && !excluded_patches[q] && source[q] == NONE {
                source[q] = source[p];
                for k in 0..dim {
                    out[q * dim + k] = values[source[p] as usize * dim + k] as f32;
                }
                queue.push_back(q);
            }
        }
    }
    // Pixels that touch the rest of the mask only diagonally (a stroke pixel in a corner):
    // a second pass over the 8-neighbourhood, so that the first pass's values, and with
    // them the outputs of every other pixel, stay as they are.
    let mut queue: VecDeque<usize> = (0..w * h).filter(|&p| source[p] != NONE).collect();
    while let Some(p) = queue.pop_front() {
        let (c, r) = ((p % w) as isize, (p / w) as isize);
        for (dc, dr) in [
            (1, 1),
            (1, -1),
            (-1, 1),
            (-1, -1),
            (1, 0),
            (-1, 0),
            (0, 1),
            (0, -1),
        ] {
            let (cc, rr) = (c + dc, r + dr);
            if cc < 0 || rr < 0 || cc >= w as isize || rr >= h as isize {
                continue;
            }
            let q = rr as usize * w + cc as usize;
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

/// Mask pixels outside dropped patches that still hold NaN in a (H, W, dim) array: their
/// count and the first one ([col, row]).
pub fn unfilled_pixels(
    mask: &Mask,
    dropped: &[bool],
    dim: usize,
    values: &[f32],
) -> Option<(usize, [usize; 2])> {
    let w = mask.width;
    let bad: Vec<usize> = (0..mask.inside.len())
        .filter(|&p| mask.inside[p] && !dropped[p] && values[p * dim].is_nan())
        .collect();
    bad.first().map(|&p| (bad.len(), [p % w, p / w]))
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
pub(super) fn write_outputs(
    inputs: &RunInputs,
    analysis: &sketch::StrokeAnalysis,
    graph: &PixelGraph,
    u: &[f64],
    v: &[f64],
    singularities: &[Singularity],
    hatching_spacing: f64,
    out: Option<&Path>,
    record: &mut RunRecord,
) -> Result<LayerImages> {
    // Pixels of patches left out stay NaN; discontinuity pixels take the nearest node.
    let dropped = dropped_patch_pixels(inputs, analysis, graph);
    let u_img = fill_from_nearest_node(graph, &inputs.mask, &dropped, 2, u);
    let v_img = fill_from_nearest_node(graph, &inputs.mask, &dropped, 2, v);
    if let Some((count, [c, r])) = unfilled_pixels(&inputs.mask, &dropped, 2, &u_img) {
        let w = format!(
            "{count} mask pixels have no value (NaN in the outputs), first at pixel [{c}, {r}]: they touch no solved pixel"
        );
        crate::progress::note(&format!("warning: {w}"));
        record.warnings.push(w);
    }
    let transitions = crate::cross::export::transitions_image(graph);
    let entries: Vec<SingularityEntry> = singularities
        .iter()
        .map(|s| SingularityEntry::new(s, None))
        .collect();
    record.warnings.push(
        "normals.npy holds the view direction (0, 0, 1): normals are estimated by the bend3d stage"
            .into(),
    );
    let images = LayerImages {
        u: u_img,
        v: v_img,
        transitions,
        singularities: entries,
        ..Default::default()
    };
    if let Some(out) = out {
        write_field_files(
            inputs,
            analysis,
            singularities,
            hatching_spacing,
            &images,
            out,
            record,
        )?;
    }
    Ok(images)
}

/// The files of the 2D field: u.npy, v.npy, transitions.npy, singularities.json, the
/// view-direction normals.npy (replaced when a 3D stage runs) and the pictures.
fn write_field_files(
    inputs: &RunInputs,
    analysis: &sketch::StrokeAnalysis,
    singularities: &[Singularity],
    hatching_spacing: f64,
    images: &LayerImages,
    out: &Path,
    record: &mut RunRecord,
) -> Result<()> {
    let (w, h) = (inputs.mask.width, inputs.mask.height);
    let (u_img, v_img, transitions) = (&images.u, &images.v, &images.transitions);
    io::npy::write_f32(&out.join("u.npy"), &[h, w, 2], u_img)?;
    io::npy::write_f32(&out.join("v.npy"), &[h, w, 2], v_img)?;
    io::npy::write_i8(&out.join("transitions.npy"), &[h, w, 2], transitions)?;
    io::json::write_json(&out.join("singularities.json"), &images.singularities)?;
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
    let pairs = |a: &[f32]| -> Vec<[f32; 2]> { a.chunks(2).map(|c| [c[0], c[1]]).collect() };
    let marks: Vec<SingularityMark> = singularities
        .iter()
        .map(|s| SingularityMark {
            x: s.center[0],
            y: s.center[1],
            index: s.index,
        })
        .collect();
    let (u_pairs, v_pairs) = (pairs(u_img), pairs(v_img));
    let picture = hatching::hatching_field(
        &inputs.sketch.data,
        &hatching::HatchingField {
            width: w,
            height: h,
            u: &u_pairs,
            v: &v_pairs,
            transitions: Some(transitions),
            singularities: &marks,
        },
        &HatchingStyle {
            spacing: hatching_spacing,
            ..HatchingStyle::default()
        },
    );
    io::png::write_rgb8(&out.join("hatching.png"), w, h, &picture)?;
    io::png::write_rgb8(
        &out.join("cuts.png"),
        w,
        h,
        &crate::render::cuts::cuts_picture(w, h, &inputs.sketch.data, transitions, &marks),
    )?;
    io::png::write_rgb8(
        &out.join("orientation.png"),
        w,
        h,
        &sketch::orientation_picture(&inputs.sketch, analysis),
    )?;
    record.outputs = [
        "u.npy",
        "v.npy",
        "transitions.npy",
        "singularities.json",
        "normals.npy",
        "hatching.png",
        "cuts.png",
        "orientation.png",
        "run.json",
    ]
    .map(String::from)
    .to_vec();
    Ok(())
}

/// Normals from the lifted cross (N = U x V facing the viewer), `field3d.npy` (U then V),
/// `normal_map.png` and `shading.png`. Replaces the view-direction placeholder.
pub(super) fn write_lift_outputs(
    inputs: &RunInputs,
    analysis: &sketch::StrokeAnalysis,
    graph: &PixelGraph,
    uu: &[[f64; 3]],
    vv: &[[f64; 3]],
    out: Option<&Path>,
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
    if let Some(out) = out {
        io::npy::write_f32(&out.join("normals.npy"), &[h, w, 3], &n_img)?;
        io::npy::write_f32(&out.join("field3d.npy"), &[h, w, 6], &f_img)?;
        write_normal_pictures(w, h, &n_img, &inputs.sketch.data, out)?;
    }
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
            let mut sum = [0.0f32; 3];
            for q in crate::domain::grid_neighbours(p, w, h) {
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
/// normals (the spec's height stage, Fig. 22: `depth.npy`, `surface.obj`) and the texture
/// parametrization E_param (Fig. 21: `st.npy`, `texture.png`, a shaded checkerboard).
#[allow(clippy::too_many_arguments)]
pub(super) fn write_applications(
    inputs: &RunInputs,
    params: &RunParams,
    graph: &PixelGraph,
    uu: &[[f64; 3]],
    vv: &[[f64; 3]],
    n_img: &[f32],
    out: Option<&Path>,
    record: &mut RunRecord,
) -> Result<(Option<Vec<f32>>, Option<Vec<f32>>)> {
    let (w, h) = (graph.width, graph.height);
    let normals: Vec<[f64; 3]> = uu
        .iter()
        .zip(vv)
        .map(|(a, b)| crate::lift::normal(*a, *b))
        .collect();
    // The height field first (its record before the parametrization's, in stage order);
    // surface.obj waits for st, which gives its texture coordinates.
    let mut surface = None;
    let mut depth_img = None;
    let mut st_img = None;
    if let Some(stage) = &params.height {
        let progress = StageProgress::stage("height", "height field (Fig. 22)");
        let height =
            crate::height::integrate_normals_with(graph, &normals, &stage.settings, &stage.model)?;
        progress.done("height field");
        let depth = crate::field::to_image_array(graph, 1, &height.depth);
        if let Some(out) = out {
            io::npy::write_f32(&out.join("depth.npy"), &[h, w], &depth)?;
            surface = Some(crate::height::surface_mesh(
                graph,
                &height.depth,
                Some(&normals),
            )?);
        }
        depth_img = Some(depth);
        record.stages.push(height.record);
        record.outputs.push("depth.npy".into());
    }
    // The parametrization's (s, t) and the pattern texture.png maps with them.
    let mut st: Option<(Vec<f64>, crate::render::texture::TexturePattern)> = None;
    if let Some(stage) = &params.param {
        let pattern = match &params.texture {
            Some(path) => crate::render::texture::TexturePattern::Image(io::png::read_rgb(path)?),
            None => crate::render::texture::TexturePattern::default(),
        };
        let progress = StageProgress::stage("param", "texture parametrization (E_param)");
        let (fu, fv) = crate::param::foreshortened_uv(uu, vv);
        let param = crate::param::parametrize_with(graph, &fu, &fv, &stage.settings, &stage.model)?;
        progress.done("parametrization");
        let image = crate::param::st_image(graph, &param.st);
        if let Some(out) = out {
            crate::param::write_st_npy(&out.join("st.npy"), graph, &param.st)?;
            let st_pairs: Vec<[f32; 2]> = image.chunks(2).map(|c| [c[0], c[1]]).collect();
            let n_triples: Vec<[f32; 3]> = n_img.chunks(3).map(|c| [c[0], c[1], c[2]]).collect();
            let picture = crate::render::texture::texture(
                w,
                h,
                &st_pairs,
                &n_triples,
                &inputs.sketch.data,
                &Default::default(),
                &pattern,
            );
            io::png::write_rgb8(&out.join("texture.png"), w, h, &picture)?;
        }
        st_img = Some(image);
        record.stages.push(param.record);
        record
            .outputs
            .extend(["st.npy", "texture.png"].map(String::from));
        st = Some((param.st, pattern));
    }
    if let (Some(mut mesh), Some(out)) = (surface, out) {
        let mut comment = vec![
            "bendfield height field (BendFields Fig. 22): x right, y up, z toward the viewer, pixel units".to_string(),
        ];
        if let Some((st, pattern)) = &st {
            // vt = (s, t) over one period of the pattern, so that the tile repeated over
            // the surface shows what texture.png shows (across the cut of a field with
            // singularities, one row of triangles smears the seam).
            let period = pattern.period();
            mesh.texcoords = st
                .chunks(2)
                .map(|c| [c[0] / period, c[1] / period])
                .collect();
            mesh.material = Some((SURFACE_MTL.into(), "texture".into()));
            comment.push(format!(
                "vt = (s, t) / {period} from st.npy; material in {SURFACE_MTL}: {TEXTURE_TILE} repeated"
            ));
            let (tw, th, tile) = pattern.tile();
            io::png::write_rgb8(&out.join(TEXTURE_TILE), tw, th, &tile)?;
            io::write_atomic(&out.join(SURFACE_MTL), |f| {
                writeln!(
                    f,
                    "# bendfield: one period of the texture pattern of texture.png"
                )?;
                writeln!(f, "newmtl texture")?;
                writeln!(f, "Ka 1 1 1\nKd 1 1 1\nKs 0 0 0\nillum 1")?;
                writeln!(f, "map_Kd {TEXTURE_TILE}")
            })?;
            record
                .outputs
                .extend([SURFACE_MTL, TEXTURE_TILE].map(String::from));
        }
        io::obj::write_obj(&out.join("surface.obj"), &mesh, &comment)?;
        record.outputs.push("surface.obj".into());
    }
    Ok((depth_img, st_img))
}

/// The material library of surface.obj, and the one period of the texture pattern it maps.
pub const SURFACE_MTL: &str = "surface.mtl";
pub const TEXTURE_TILE: &str = "texture_tile.png";

pub(super) fn write_normal_pictures(
    w: usize,
    h: usize,
    n_img: &[f32],
    sketch: &[[f32; 3]],
    out: &Path,
) -> Result<()> {
    let triples: Vec<[f32; 3]> = n_img.chunks(3).map(|c| [c[0], c[1], c[2]]).collect();
    let shading = crate::render::shading::shading(w, h, &triples, sketch, &Default::default());
    io::png::write_rgba8(
        &out.join("normal_map.png"),
        w,
        h,
        &crate::render::shading::normal_map_rgba(w, h, &triples),
    )?;
    io::png::write_rgb8(&out.join("shading.png"), w, h, &shading)
}
