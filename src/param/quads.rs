//! Quad meshes from a parametrization (Fig. 23; the quad extraction of Bommes et al. 2009
//! in its simplest form): the vertices are the points where (s, t) takes integer values,
//! and every unit square of the integer grid whose four corners were found in the same
//! chart becomes a quad. With [`super::ParamParams::cell_px`] = h, quads are about h
//! pixels wide along a unit-length field vector.
//!
//! Vertices are found per kept triangle: (s, t) is linear there, so each integer point
//! inside the triangle's (s, t) image maps back to one image position by barycentric
//! interpolation. A point found in several triangles (on a shared side) is kept once per
//! chart. Quads whose centre falls outside the graph (across a hole or a concave part of
//! the mask) are dropped. Seams are not stitched: quads stop at the cut, which is what a
//! field with singularities gives with no integer constraints on the seams.

use super::comb::combed_frames;
use super::Parametrization;
use crate::domain::PixelGraph;
use crate::error::{Error, Result};
use crate::io::obj::ObjMesh;
use serde::Serialize;
use std::collections::HashMap;

/// Width of the bins of [`QuadReport::corner_angle_histogram`], degrees.
pub const CORNER_BIN_DEG: f64 = 10.0;

/// A quad mesh in the field's frame (x right, y up, pixels; z = 0) and its report.
#[derive(Debug, Clone)]
pub struct QuadMesh {
    pub mesh: ObjMesh,
    /// Integer (s, t) of each vertex and its chart.
    pub vertex_st: Vec<(u32, i64, i64)>,
    pub report: QuadReport,
}

/// Shape statistics of a quad mesh.
#[derive(Debug, Clone, Default, Serialize)]
pub struct QuadReport {
    pub quads: usize,
    pub vertices: usize,
    /// Interior angles of all quad corners, degrees.
    pub corner_angle_mean_deg: f64,
    pub corner_angle_std_deg: f64,
    pub corner_angle_min_deg: f64,
    pub corner_angle_max_deg: f64,
    /// Counts per [`CORNER_BIN_DEG`]-wide bin from 0 to 180 degrees.
    pub corner_angle_histogram: Vec<usize>,
    /// Mean and largest angle between quad edges and the field they should follow (edges
    /// of constant t along u, edges of constant s along v), degrees.
    pub edge_field_angle_mean_deg: f64,
    pub edge_field_angle_max_deg: f64,
}

/// Node nearest to a position of the field's frame, if that pixel is a node.
pub fn node_near(graph: &PixelGraph, p: [f64; 2]) -> Option<u32> {
    let [a, c] = graph.lattice.a1; // A = [[a, b], [c, d]], columns a1, a2
    let [b, d] = graph.lattice.a2;
    let det = a * d - b * c;
    let i = (d * p[0] - b * p[1]) / det;
    let j = (-c * p[0] + a * p[1]) / det;
    let (i, j) = (i.round(), j.round());
    if i < 0.0 || j < 0.0 || j > (graph.height - 1) as f64 {
        return None;
    }
    graph.node_at(i as usize, graph.height - 1 - j as usize)
}

/// Extracts the quads of `param` (see the module docs). `u`, `v` are the cross the
/// parametrization was computed from (flat (x, y) per node), used by the report.
pub fn extract_quads(
    graph: &PixelGraph,
    param: &Parametrization,
    u: &[f64],
    v: &[f64],
) -> Result<QuadMesh> {
    let n = graph.n_nodes();
    if param.st.len() != 2 * n || u.len() != 2 * n || v.len() != 2 * n {
        return Err(Error::input(format!(
            "quad extraction: st, u and v need 2 values per node ({n} nodes)"
        )));
    }
    let pos = |k: u32| {
        let [c, r] = graph.pixel(k);
        graph.lattice.position(c as usize, r as usize, graph.height)
    };
    let st = |k: u32| [param.st[2 * k as usize], param.st[2 * k as usize + 1]];
    let mut index: HashMap<(u32, i64, i64), u32> = HashMap::new();
    let mut vertices = Vec::new();
    let mut vertex_st = Vec::new();
    for t in &param.triangles {
        let chart = param.chart_of_node[t.nodes[0] as usize];
        let q = t.nodes.map(st);
        let p = t.nodes.map(pos);
        let det =
            (q[1][0] - q[0][0]) * (q[2][1] - q[0][1]) - (q[2][0] - q[0][0]) * (q[1][1] - q[0][1]);
        if !(det.abs() > 1e-12) {
            continue; // degenerate image: no unique preimage
        }
        let lo = |c: usize| q.iter().map(|x| x[c]).fold(f64::INFINITY, f64::min).ceil();
        let hi = |c: usize| {
            q.iter()
                .map(|x| x[c])
                .fold(f64::NEG_INFINITY, f64::max)
                .floor()
        };
        let (s0, s1, t0, t1) = (lo(0), hi(0), lo(1), hi(1));
        if !(s0.is_finite() && s1.is_finite() && t0.is_finite() && t1.is_finite()) {
            continue;
        }
        for si in s0 as i64..=s1 as i64 {
            for ti in t0 as i64..=t1 as i64 {
                let (x, y) = (si as f64 - q[0][0], ti as f64 - q[0][1]);
                let l1 = (x * (q[2][1] - q[0][1]) - y * (q[2][0] - q[0][0])) / det;
                let l2 = ((q[1][0] - q[0][0]) * y - (q[1][1] - q[0][1]) * x) / det;
                let l0 = 1.0 - l1 - l2;
                const EPS: f64 = -1e-9;
                if l0 < EPS || l1 < EPS || l2 < EPS {
                    continue;
                }
                let key = (chart, si, ti);
                index.entry(key).or_insert_with(|| {
                    vertices.push([
                        l0 * p[0][0] + l1 * p[1][0] + l2 * p[2][0],
                        l0 * p[0][1] + l1 * p[1][1] + l2 * p[2][1],
                        0.0,
                    ]);
                    vertex_st.push(key);
                    (vertices.len() - 1) as u32
                });
            }
        }
    }
    let mut faces = Vec::new();
    for &(chart, si, ti) in &vertex_st {
        let corners = [(si, ti), (si + 1, ti), (si + 1, ti + 1), (si, ti + 1)];
        let ids: Option<Vec<u32>> = corners
            .iter()
            .map(|&(a, b)| index.get(&(chart, a, b)).copied())
            .collect();
        let Some(ids) = ids else { continue };
        let centre = ids.iter().fold([0.0; 2], |m, &k| {
            let p = vertices[k as usize];
            [m[0] + p[0] / 4.0, m[1] + p[1] / 4.0]
        });
        if node_near(graph, centre).is_some() {
            faces.push(ids);
        }
    }
    let mesh = ObjMesh {
        vertices,
        faces,
        ..ObjMesh::default()
    };
    let (mean, max) = quad_edge_alignment(graph, &mesh, &vertex_st, param, u, v);
    let mut report = corner_angles(&mesh);
    report.edge_field_angle_mean_deg = mean;
    report.edge_field_angle_max_deg = max;
    Ok(QuadMesh {
        mesh,
        vertex_st,
        report,
    })
}

/// Corner-angle statistics of the quads (interior angle at every corner).
fn corner_angles(mesh: &ObjMesh) -> QuadReport {
    let mut angles = Vec::with_capacity(4 * mesh.faces.len());
    for f in &mesh.faces {
        for k in 0..f.len() {
            let at = mesh.vertices[f[k] as usize];
            let prev = mesh.vertices[f[(k + f.len() - 1) % f.len()] as usize];
            let next = mesh.vertices[f[(k + 1) % f.len()] as usize];
            let (a, b) = (
                [prev[0] - at[0], prev[1] - at[1]],
                [next[0] - at[0], next[1] - at[1]],
            );
            let c = (a[0] * b[0] + a[1] * b[1]) / (a[0].hypot(a[1]) * b[0].hypot(b[1]));
            if c.is_finite() {
                angles.push(c.clamp(-1.0, 1.0).acos().to_degrees());
            }
        }
    }
    let k = angles.len().max(1) as f64;
    let mean = angles.iter().sum::<f64>() / k;
    let std = (angles.iter().map(|a| (a - mean).powi(2)).sum::<f64>() / k).sqrt();
    let bins = (180.0 / CORNER_BIN_DEG).ceil() as usize;
    let mut histogram = vec![0; bins];
    for a in &angles {
        histogram[((a / CORNER_BIN_DEG) as usize).min(bins - 1)] += 1;
    }
    QuadReport {
        quads: mesh.faces.len(),
        vertices: mesh.vertices.len(),
        corner_angle_mean_deg: mean,
        corner_angle_std_deg: std,
        corner_angle_min_deg: angles.iter().copied().fold(f64::INFINITY, f64::min),
        corner_angle_max_deg: angles.iter().copied().fold(0.0, f64::max),
        corner_angle_histogram: histogram,
        ..Default::default()
    }
}

/// Mean and largest angle (degrees) between the quad edges and a reference cross `u`, `v`
/// (flat (x, y) per node, combed like the parametrization): an edge from (s, t) to
/// (s + 1, t) is compared with u, one from (s, t) to (s, t + 1) with v, both at the node
/// nearest the edge's midpoint when that node is in the edge's chart.
pub fn quad_edge_alignment(
    graph: &PixelGraph,
    mesh: &ObjMesh,
    vertex_st: &[(u32, i64, i64)],
    param: &Parametrization,
    u: &[f64],
    v: &[f64],
) -> (f64, f64) {
    let frames = combed_frames(&param.combing, u, v);
    let (mut sum, mut max, mut count) = (0.0, 0.0f64, 0usize);
    for f in &mesh.faces {
        for k in 0..f.len() {
            let (a, b) = (f[k] as usize, f[(k + 1) % f.len()] as usize);
            let (ka, kb) = (vertex_st[a], vertex_st[b]);
            let along_s = ka.2 == kb.2; // t constant: the edge follows u
            let (pa, pb) = (mesh.vertices[a], mesh.vertices[b]);
            let mid = [(pa[0] + pb[0]) / 2.0, (pa[1] + pb[1]) / 2.0];
            let Some(node) = node_near(graph, mid) else {
                continue;
            };
            if param.chart_of_node[node as usize] != ka.0 {
                continue;
            }
            let (fu, fv) = frames[node as usize];
            let dir = [pb[0] - pa[0], pb[1] - pa[1]];
            let reference = if along_s { fu } else { fv };
            if let Some(angle) = super::alignment::line_angle_deg(dir, reference) {
                sum += angle;
                max = max.max(angle);
                count += 1;
            }
        }
    }
    // Every edge is shared by two quads in the interior: counting it twice keeps the mean.
    (sum / count.max(1) as f64, max)
}

/// Angle of every quad edge (as a line) to the nearest of the directions `dirs`: mean and
/// max, degrees. Family-agnostic (it does not ask which chart calls a direction u), for
/// checking quads against a domain's sides, e.g. a1 and a2 of a skewed lattice.
pub fn edge_alignment_to_directions(
    mesh: &crate::io::obj::ObjMesh,
    dirs: &[[f64; 2]],
) -> (f64, f64) {
    let line = |d: [f64; 2]| d[1].atan2(d[0]).rem_euclid(std::f64::consts::PI);
    let gap = |a: f64, b: f64| {
        let t = (a - b).abs();
        t.min(std::f64::consts::PI - t)
    };
    let lines: Vec<f64> = dirs.iter().map(|&d| line(d)).collect();
    let (mut sum, mut max, mut count) = (0.0f64, 0.0f64, 0usize);
    for face in &mesh.faces {
        for k in 0..face.len() {
            let (p, q) = (
                mesh.vertices[face[k] as usize],
                mesh.vertices[face[(k + 1) % face.len()] as usize],
            );
            let a = line([q[0] - p[0], q[1] - p[1]]);
            let e = lines
                .iter()
                .map(|&l| gap(a, l))
                .fold(f64::INFINITY, f64::min)
                .to_degrees();
            sum += e;
            max = max.max(e);
            count += 1;
        }
    }
    (sum / count.max(1) as f64, max)
}

/// Stroke constraints along the border of a full rectangular pixel domain on a (possibly
/// skewed) lattice: the first and last rows follow the lattice direction a1, the first and
/// last columns a2 (Fig. 23's boundary-aligned setting). Angles in the image frame.
pub fn boundary_aligned_constraints(
    graph: &PixelGraph,
    a1: [f64; 2],
    a2: [f64; 2],
) -> Vec<crate::terms::vector_strokes::StrokeConstraint> {
    let (w, h) = (graph.width, graph.height);
    let (t1, t2) = (a1[1].atan2(a1[0]), a2[1].atan2(a2[0]));
    (0..graph.n_nodes() as u32)
        .filter_map(|node| {
            let [c, r] = graph.pixel(node);
            let (c, r) = (c as usize, r as usize);
            let theta = if r == 0 || r + 1 == h {
                t1
            } else if c == 0 || c + 1 == w {
                t2
            } else {
                return None;
            };
            Some(crate::terms::vector_strokes::StrokeConstraint {
                node,
                theta,
                weight: 1.0,
            })
        })
        .collect()
}
