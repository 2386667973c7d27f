//! Height fields from normal fields (Fig. 22; the paper cites Nehab et al. 2005).
//!
//! Each patch (connected component of the pixel graph) is integrated on its own: the depth
//! z per node minimizes E_z = sum over edges (z_j - z_i - g_ij)^2 ([`HeightSlope`]), the
//! least-squares integration of the gradient g = (-n_x / n_z, -n_y / n_z) that a normal
//! n implies for a surface z(x, y) seen along -z. The frame is the crate's: x = image
//! right, y = image **up** (an `Up` edge goes to the row above, +y), z toward the viewer,
//! so larger z is nearer. E_z only fixes z up to a constant per patch; the first node of
//! each patch is held at z = 0, which makes the problem well posed without biasing the
//! shape (as a weak anchor would).
//!
//! Near silhouettes n_z goes to 0 and the implied slope to infinity; normals are clamped
//! to n_z >= [`MIN_NORMAL_Z`] (the normal is normalized first), so no slope exceeds
//! 1 / MIN_NORMAL_Z = 20 in magnitude. Such pixels get a steep but finite wall; the count
//! of clamped nodes is reported. Depth comes out in lattice units (pixels): under the
//! paper's parallel projection that is the true depth up to one scale and, per patch, one
//! offset (Fig. 22 positions the layers by hand).

use crate::assembler::Assembler;
use crate::domain::{triangles, PixelGraph};
use crate::error::{Error, Result};
use crate::io::obj::{write_obj, ObjMesh};
use crate::model::Model;
use crate::record::StageRecord;
use crate::solvers::{LinearMethod, LinearSolver};
use crate::term_kind::{StageContext, StageModel, StageTerm};
use crate::variables::Variables;
use std::path::Path;
use std::time::Instant;

pub use crate::terms::height_slope::{edge_slopes, normal_slope, MIN_NORMAL_Z};
/// Relative residual at which the default AMG-preconditioned CG stops.
pub const HEIGHT_PCG_TOL: f64 = 1e-10;

crate::linear_word!(height_linear, super::HEIGHT_PCG_TOL, 2000);

/// How to integrate: the spec's `solver` table of the height stage.
#[derive(Debug, Clone, Copy, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HeightParams {
    #[serde(with = "height_linear")]
    pub linear: LinearMethod,
}

impl HeightParams {
    /// One line per setting, for `bendfield energies` and docs/spec_reference.md.
    pub const DOCS: &'static [(&'static str, &'static str)] = &[(
        "linear",
        "linear solver: amg (AMG-preconditioned CG to 1e-10), pcg or cholesky",
    )];
}

impl Default for HeightParams {
    /// AMG-preconditioned CG: E_z is a graph Laplacian, the system smoothed aggregation is
    /// made for.
    fn default() -> Self {
        HeightParams {
            linear: LinearMethod::AmgPcg {
                tol: HEIGHT_PCG_TOL,
                max_iters: 2000,
            },
        }
    }
}

/// The integrated depth and what the stage did.
#[derive(Debug, Clone)]
pub struct HeightField {
    /// Depth per node, lattice units, z = 0 at the first node of each patch.
    pub depth: Vec<f64>,
    /// Nodes whose normal had n_z < [`MIN_NORMAL_Z`] (slope clamped).
    pub clamped_nodes: usize,
    pub record: StageRecord,
}

/// Integrates per-node normals (the crate's frame, facing the viewer) into depth per node,
/// one patch at a time (see the module docs). Errors on a size mismatch or a node without
/// a finite normal.
pub fn integrate_normals(
    graph: &PixelGraph,
    normals: &[[f64; 3]],
    params: &HeightParams,
) -> Result<HeightField> {
    let terms = StageModel {
        terms: vec![StageTerm::of(crate::terms::height_slope::KIND, 1.0)],
        constraints: Vec::new(),
    };
    integrate_normals_with(graph, normals, params, &terms)
}

/// [`integrate_normals`] with the terms of a spec's height stage over the block `depth`.
pub fn integrate_normals_with(
    graph: &PixelGraph,
    normals: &[[f64; 3]],
    params: &HeightParams,
    terms: &StageModel,
) -> Result<HeightField> {
    integrate_normals_in_stage(graph, normals, params, terms, "height")
}

/// [`integrate_normals_with`] for the spec stage `stage` (its name goes to the terms'
/// context, the errors and the record): `height` or `integrate`.
pub fn integrate_normals_in_stage(
    graph: &PixelGraph,
    normals: &[[f64; 3]],
    params: &HeightParams,
    terms: &StageModel,
    stage: &'static str,
) -> Result<HeightField> {
    let t0 = Instant::now();
    let (_, clamped_nodes) = edge_slopes(graph, normals)?;
    let mut vars = Variables::new(graph.n_nodes());
    let z = vars.add_block("depth", 1);
    // One fixed node per patch: the first in node order.
    let mut seen = vec![false; graph.n_components()];
    for (node, &c) in graph.components().iter().enumerate() {
        if !std::mem::replace(&mut seen[c as usize], true) {
            vars.set_fixed(z.index(node as u32, 0), true);
        }
    }
    let mut model = Model::new(vars);
    let ctx = StageContext {
        stage,
        name: "",
        graph,
        blocks: &[("depth", z)],
        constraints: &[],
        u: &[],
        v: &[],
        normals,
        param: None,
    };
    terms.build_into(&mut model, &ctx)?;
    let energy_before = model.energies();
    let mut assembler = Assembler::new(&model);
    let mut solver = LinearSolver::new(params.linear);
    let mut report = Default::default();
    if assembler.n_free() > 0 {
        let (coords, class) =
            crate::variables::unknown_pixels(graph, &model.vars, assembler.free_vars());
        solver.cholesky.set_coordinates(coords, class);
        report = solver
            .minimize_linear(&mut model, &mut assembler)
            .map_err(|e| Error::solver(stage, e.to_string()))?;
    }
    let mut record = StageRecord {
        name: stage.into(),
        solver: params.linear.name().into(),
        unknowns: assembler.n_free(),
        energy_before,
        energy_after: model.energies(),
        iterations: report.pcg.map_or(1, |p| p.iterations as u64),
        seconds: Default::default(),
        ..Default::default()
    };
    record
        .seconds
        .insert("total".into(), t0.elapsed().as_secs_f64());
    Ok(HeightField {
        depth: model.vars.block_values(z).to_vec(),
        clamped_nodes,
        record,
    })
}

/// The visible surface as a triangle mesh: one vertex per node at its pixel centre on the
/// lattice (x right, y up, in pixels) with z = depth, and the two triangles of every 2x2
/// block of nodes ([`crate::domain::triangles`]; a block with three nodes gives one).
/// Triangles never join two patches, since neighbouring nodes always share an edge.
/// `normals`, when given, become per-vertex normals.
pub fn surface_mesh(
    graph: &PixelGraph,
    depth: &[f64],
    normals: Option<&[[f64; 3]]>,
) -> Result<ObjMesh> {
    let n = graph.n_nodes();
    if depth.len() != n || normals.is_some_and(|v| v.len() != n) {
        return Err(Error::input(format!(
            "surface mesh: depth or normals do not have one value per node ({n})"
        )));
    }
    let vertices = (0..n)
        .map(|k| {
            let [c, r] = graph.pixel(k as u32);
            let [x, y] = graph.lattice.position(c as usize, r as usize, graph.height);
            [x, y, depth[k]]
        })
        .collect();
    let normals = normals.map_or_else(Vec::new, |ns| {
        ns.iter()
            .map(|v| {
                let l = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
                if l.is_finite() && l > 1e-12 {
                    v.map(|c| c / l)
                } else {
                    [0.0, 0.0, 1.0]
                }
            })
            .collect()
    });
    let faces = triangles(graph).iter().map(|t| t.nodes.to_vec()).collect();
    Ok(ObjMesh {
        vertices,
        normals,
        faces,
        ..ObjMesh::default()
    })
}

/// Writes [`surface_mesh`] to `path` (e.g. `surface.obj`) atomically.
pub fn write_surface_obj(
    path: &Path,
    graph: &PixelGraph,
    depth: &[f64],
    normals: Option<&[[f64; 3]]>,
) -> Result<()> {
    let mesh = surface_mesh(graph, depth, normals)?;
    write_obj(
        path,
        &mesh,
        &[
            "bendfield height field (BendFields Fig. 22): x right, y up, z toward the viewer, pixel units".into(),
        ],
    )
}
