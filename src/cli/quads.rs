//! `bendfield quads`: quad meshes from a finished run's parametrization (Fig. 23), the
//! run's non-orthogonal cross or its orthogonal counterpart, with the comparison's measures
//! ([`crate::quadmesh`]).

use crate::io::npy::read_f32;
use crate::io::obj::{write_obj, ObjMesh};
use crate::quadmesh::{mesh_run, read_run, DirectionTruth, MeshedRun, QuadOptions};
use crate::{Error, Result};
use clap::Args;
use std::path::{Path, PathBuf};

#[derive(Args, Debug)]
pub struct QuadsArgs {
    /// A run folder written by `bendfield run` through the param stage (st.npy,
    /// transitions.npy, field3d.npy, run.json); for a layered run, one of its layer_K
    /// folders.
    pub run_dir: PathBuf,
    /// Output folder: quads.obj (quads with (s, t) as vt; x right, y up, pixels), quads.png
    /// (the quads over the faded sketch) and quads.json (counts, corner angles, flowline
    /// smoothness, skewness).
    #[arg(long)]
    pub out: PathBuf,
    /// Target quad edge length in pixels for a field vector of unit 3D length (where the
    /// surface faces the viewer; foreshortened parts get shorter edges). Default: the run's
    /// cell size (param.solver.cell_px, 16), whose st.npy is then used as is; another value
    /// re-solves E_param (Sec. 8) at that spacing.
    #[arg(long, value_name = "PX", allow_negative_numbers = true)]
    pub spacing: Option<f64>,
    /// Mesh the orthogonal counterpart instead (Fig. 23 (b)): every cross replaced by the
    /// orthogonal cross closest to it (symmetric about the bisector of u and v, same lengths),
    /// parametrized the same way.
    #[arg(long)]
    pub orthogonal: bool,
    /// A synthetic scene folder (`bendfield synth --out`): its gt/u.npy and gt/v.npy are the
    /// true image-space directions; quads.json then reports the skewness against them.
    #[arg(long, value_name = "SCENE")]
    pub truth: Option<PathBuf>,
    /// Replace OUT even if it exists and was not written by bendfield.
    #[arg(long)]
    pub force: bool,
}

/// The true directions of a synthetic scene folder.
fn read_truth(scene: &Path) -> Result<DirectionTruth> {
    let (pu, pv) = (
        scene.join("gt").join("u.npy"),
        scene.join("gt").join("v.npy"),
    );
    for p in [&pu, &pv] {
        if !p.is_file() {
            return Err(Error::input(format!(
                "--truth {}: {} is missing (expected a folder written by `bendfield synth`)",
                scene.display(),
                p.display()
            )));
        }
    }
    let (u, v) = (read_f32(&pu)?, read_f32(&pv)?);
    let (h, w) = match u.shape[..] {
        [h, w, 2] => (h, w),
        _ => {
            return Err(Error::bad_file(
                &pu,
                format!("shape {:?}, expected (H, W, 2)", u.shape),
            ))
        }
    };
    if v.shape != u.shape {
        return Err(Error::bad_file(
            &pv,
            format!("shape {:?} differs from u.npy's {:?}", v.shape, u.shape),
        ));
    }
    Ok(DirectionTruth {
        width: w,
        height: h,
        u: u.data,
        v: v.data,
    })
}

/// The mesh with only the vertices its faces use, with (s, t) per vertex as texture
/// coordinates.
pub fn obj_mesh(meshed: &MeshedRun) -> ObjMesh {
    let q = &meshed.quads;
    let mut new_index = vec![u32::MAX; q.mesh.vertices.len()];
    let mut mesh = ObjMesh::default();
    for f in &q.mesh.faces {
        for &k in f {
            if new_index[k as usize] == u32::MAX {
                new_index[k as usize] = mesh.vertices.len() as u32;
                mesh.vertices.push(q.mesh.vertices[k as usize]);
                let (_, s, t) = q.vertex_st[k as usize];
                mesh.texcoords.push([s as f64, t as f64]);
            }
        }
    }
    mesh.faces = q
        .mesh
        .faces
        .iter()
        .map(|f| f.iter().map(|&k| new_index[k as usize]).collect())
        .collect();
    mesh
}

/// The finest quads: (s, t) is linear over each pixel triangle, so quads much smaller than a
/// pixel only resample that interpolation (and their count grows as 1 / spacing^2).
pub const MIN_SPACING_PX: f64 = 2.0;

pub fn run(a: QuadsArgs) -> Result<()> {
    if let Some(s) = a.spacing {
        if !(s.is_finite() && s > 0.0) {
            return Err(Error::input(format!(
                "--spacing {s}: expected a positive number of pixels"
            )));
        }
        if s < MIN_SPACING_PX {
            return Err(Error::input(format!(
                "--spacing {s}: quads finer than {MIN_SPACING_PX} px only resample the per-pixel parametrization; choose at least {MIN_SPACING_PX}"
            )));
        }
    }
    let field = read_run(&a.run_dir)?;
    let truth = a.truth.as_deref().map(read_truth).transpose()?;
    let mut inputs: Vec<(&str, &Path)> = vec![("run folder", &a.run_dir)];
    if let Some(t) = &a.truth {
        inputs.push(("truth scene", t));
    }
    crate::io::output_dir::refuse_inputs_inside(&a.out, &inputs)?;
    let options = QuadOptions {
        spacing_px: a.spacing,
        orthogonal: a.orthogonal,
    };
    // Everything is computed before the folder is created: a refused input writes nothing.
    let meshed = mesh_run(&field, &options, truth.as_ref())?;
    let graph = &field.graph;
    let sketch = field
        .sketch
        .as_deref()
        .and_then(|p| crate::io::png::read_rgb(p).ok())
        .filter(|s| (s.width, s.height) == (graph.width, graph.height));
    let picture = crate::render::quads::quads_picture(
        graph,
        sketch.as_ref().map(|s| &s.data[..]),
        &meshed.quads.mesh,
        &meshed.quads.vertex_st,
        &field.singularities,
    );
    let mesh = obj_mesh(&meshed);
    let mut record = serde_json::to_value(&meshed.record).unwrap_or_default();
    record["background"] = if sketch.is_some() { "sketch" } else { "white" }.into();
    record["obj_vertices"] = mesh.vertices.len().into();
    let dir = crate::io::OutputDir::begin(&a.out, a.force)?;
    write_obj(
        &dir.path().join("quads.obj"),
        &mesh,
        &[format!(
            "bendfield quads ({} cross, spacing {} px): x right, y up, pixel units; vt = integer (s, t) of the parametrization",
            meshed.record.cross, meshed.record.spacing_px
        )],
    )?;
    crate::io::png::write_rgb8(
        &dir.path().join("quads.png"),
        graph.width,
        graph.height,
        &picture,
    )?;
    crate::io::json::write_json(&dir.path().join("quads.json"), &record)?;
    dir.commit()?;
    let r = &meshed.record;
    println!(
        "bendfield quads: {} {} quads ({} vertices), corner angles {:.1} +- {:.1} deg, flowlines turn {:.2} deg per vertex, skew vs field {:.2} deg; outputs in {}",
        r.quads.quads,
        r.cross,
        mesh.vertices.len(),
        r.quads.corner_angle_mean_deg,
        r.quads.corner_angle_std_deg,
        r.flowlines.turning.mean_deg,
        r.skew_vs_field.error.mean_deg,
        a.out.display()
    );
    Ok(())
}
