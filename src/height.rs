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
use crate::domain::{triangles, EdgeDir, PixelGraph};
use crate::error::{Error, Result};
use crate::io::obj::{write_obj, ObjMesh};
use crate::model::Model;
use crate::record::StageRecord;
use crate::solvers::{LinearMethod, LinearSolver};
use crate::terms::HeightSlope;
use crate::variables::Variables;
use std::path::Path;
use std::time::Instant;

/// Smallest n_z used for a slope: |grad z| <= sqrt(1 - n_z^2) / n_z < 1 / MIN_NORMAL_Z.
pub const MIN_NORMAL_Z: f64 = 0.05;
/// Relative residual at which the default AMG-preconditioned CG stops.
pub const HEIGHT_PCG_TOL: f64 = 1e-10;

/// How to integrate.
#[derive(Debug, Clone, Copy)]
pub struct HeightParams {
    pub linear: LinearMethod,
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

/// The depth gradient a unit normal implies, with n_z clamped to [`MIN_NORMAL_Z`].
/// Returns the gradient and whether it was clamped; `None` for a non-finite or zero normal.
pub fn normal_slope(n: [f64; 3]) -> Option<([f64; 2], bool)> {
    let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
    if !(len.is_finite() && len > 1e-12) {
        return None;
    }
    let n = n.map(|c| c / len);
    let clamped = n[2] < MIN_NORMAL_Z;
    let nz = n[2].max(MIN_NORMAL_Z);
    // Keep the clamped normal on the unit sphere: shrink its image-plane part so that
    // |(n_x, n_y)| = sqrt(1 - nz^2); the slope direction is kept.
    let (mut nx, mut ny) = (n[0], n[1]);
    if clamped {
        let planar = (nx * nx + ny * ny).sqrt().max(1e-300);
        let k = (1.0 - nz * nz).sqrt() / planar;
        nx *= k;
        ny *= k;
    }
    Some(([-nx / nz, -ny / nz], clamped))
}

/// g_ij per graph edge: the mean of the two nodes' implied gradients dotted with the edge's
/// lattice step (a1 for `Right`, a2 for `Up`): the trapezoid rule for int_i^j grad z . dl.
/// Also returns the number of clamped nodes. Errors on a node without a usable normal.
pub fn edge_slopes(graph: &PixelGraph, normals: &[[f64; 3]]) -> Result<(Vec<f64>, usize)> {
    if normals.len() != graph.n_nodes() {
        return Err(Error::input(format!(
            "height field: {} normals for {} nodes",
            normals.len(),
            graph.n_nodes()
        )));
    }
    let mut grads = Vec::with_capacity(normals.len());
    let mut clamped = 0;
    for (k, &n) in normals.iter().enumerate() {
        let (g, c) = normal_slope(n).ok_or_else(|| {
            let [col, row] = graph.pixel(k as u32);
            Error::input(format!(
                "height field: the normal at pixel [{col}, {row}] is not finite or zero"
            ))
        })?;
        clamped += c as usize;
        grads.push(g);
    }
    let slopes = graph
        .edges()
        .iter()
        .enumerate()
        .map(|(e, &[i, j])| {
            let d = match graph.edge_dir(e as u32) {
                EdgeDir::Right => graph.lattice.a1,
                EdgeDir::Up => graph.lattice.a2,
            };
            let (gi, gj) = (grads[i as usize], grads[j as usize]);
            0.5 * ((gi[0] + gj[0]) * d[0] + (gi[1] + gj[1]) * d[1])
        })
        .collect();
    Ok((slopes, clamped))
}

/// Integrates per-node normals (the crate's frame, facing the viewer) into depth per node,
/// one patch at a time (see the module docs). Errors on a size mismatch or a node without
/// a finite normal.
pub fn integrate_normals(
    graph: &PixelGraph,
    normals: &[[f64; 3]],
    params: &HeightParams,
) -> Result<HeightField> {
    let t0 = Instant::now();
    let (slopes, clamped_nodes) = edge_slopes(graph, normals)?;
    let mut vars = Variables::new(graph.n_nodes());
    let z = vars.add_block("z", 1);
    // One fixed node per patch: the first in node order.
    let mut seen = vec![false; graph.n_components()];
    for (node, &c) in graph.components().iter().enumerate() {
        if !std::mem::replace(&mut seen[c as usize], true) {
            vars.set_fixed(z.index(node as u32, 0), true);
        }
    }
    let mut model = Model::new(vars);
    model.add_term(1.0, HeightSlope::new(z, graph.edges().to_vec(), slopes));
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
            .map_err(|e| Error::solver("height", e.to_string()))?;
    }
    let mut record = StageRecord {
        name: "height".into(),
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
