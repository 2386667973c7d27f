//! Integrable normals (issue 13): the 3D cross turned onto the normals of the nearest
//! surface z(x, y).
//!
//! The normals of bend3d / refine3d are estimated pixel by pixel and nothing ties them to
//! one surface: the curl of the slope field they imply is not zero. This stage fits a depth
//! per patch to their slopes by weighted least squares (the spec's terms, by default
//! `confident_slope`: residuals times n_z^2, the inverse of the slope's sensitivity to a
//! normal error, so grazing normals near silhouettes follow their neighbours instead of
//! dominating with their steep slopes), takes the normals of that depth
//! ([`normals_from_depth`]: least-squares gradient over the 4-neighbours, central
//! differences on a full stencil) and turns each pixel's frame (U, V) by the smallest
//! rotation that carries its old normal onto the new one, so U and V stay unit, orthogonal
//! and tangent. The 2D field (u.npy, v.npy) is the bend2d result and does not change.
//!
//! Measured (docs/refine3d.md): on the ground-truth scenes the mean normal error after
//! bend3d goes from 4.80 to 4.08 deg (cylinder) and from 3.14 to 2.72 (wave); against the
//! authors' normal maps of the paper's sketches the median rises on 9 of 11 layers, so the
//! stage is optional (`energies/integrable.toml`).

use crate::domain::{PixelGraph, NONE};
use crate::error::Result;
use crate::height::{integrate_normals_in_stage, HeightParams};
use crate::record::StageRecord;
use crate::term_kind::StageModel;

/// Settings of the integrate stage: one linear solve, as the height stage.
pub type IntegrateParams = HeightParams;

/// The frame after the stage and what it did.
#[derive(Debug, Clone)]
pub struct IntegratedFrame {
    pub uu: Vec<[f64; 3]>,
    pub vv: Vec<[f64; 3]>,
    /// Fitted depth per node (lattice units, first node of each patch at 0).
    pub depth: Vec<f64>,
    /// Mean and largest angle (deg) by which the normals turned.
    pub mean_turn_deg: f64,
    pub max_turn_deg: f64,
    /// Nodes whose depth gradient is undetermined (no neighbour in one lattice direction,
    /// or a patch of one node): their frame is kept.
    pub kept_nodes: usize,
    pub record: StageRecord,
}

/// The unit normal (facing the viewer) of the depth at every node, from the least-squares
/// gradient g minimizing sum_k (g . (p_k - p) - (z_k - z))^2 over the node's graph
/// neighbours k (central differences where both neighbours of a direction exist). `None`
/// where the neighbours do not span the plane.
pub fn normals_from_depth(graph: &PixelGraph, depth: &[f64]) -> Vec<Option<[f64; 3]>> {
    let a = [graph.lattice.a1, graph.lattice.a2];
    graph
        .neighbours()
        .iter()
        .enumerate()
        .map(|(i, nb)| {
            // Normal equations of the 2x2 least squares; the offsets are lattice steps:
            // right +a1, up +a2, left -a1, down -a2.
            let (mut m, mut b) = ([[0.0f64; 2]; 2], [0.0f64; 2]);
            for (dir, &k) in nb.iter().enumerate() {
                if k == NONE {
                    continue;
                }
                let s = if dir < 2 { 1.0 } else { -1.0 };
                let d = [s * a[dir % 2][0], s * a[dir % 2][1]];
                let dz = depth[k as usize] - depth[i];
                for r in 0..2 {
                    for c in 0..2 {
                        m[r][c] += d[r] * d[c];
                    }
                    b[r] += d[r] * dz;
                }
            }
            let det = m[0][0] * m[1][1] - m[0][1] * m[1][0];
            let scale = m[0][0] + m[1][1];
            if !(det > 1e-9 * scale * scale) {
                return None;
            }
            let gx = (m[1][1] * b[0] - m[0][1] * b[1]) / det;
            let gy = (m[0][0] * b[1] - m[1][0] * b[0]) / det;
            let len = (gx * gx + gy * gy + 1.0).sqrt();
            Some([-gx / len, -gy / len, 1.0 / len])
        })
        .collect()
}

/// The smallest rotation carrying the unit vector `from` onto the unit vector `to`,
/// applied to `x` (Rodrigues' formula about from x to).
pub fn rotate_between(from: [f64; 3], to: [f64; 3], x: [f64; 3]) -> [f64; 3] {
    let axis = cross(from, to);
    let sin = norm(axis);
    let cos = dot(from, to);
    if sin < 1e-15 {
        // Parallel: nothing to turn (antiparallel normals do not occur, both face the
        // viewer).
        return x;
    }
    let k = axis.map(|c| c / sin);
    let kx = cross(k, x);
    let kdx = dot(k, x);
    std::array::from_fn(|i| x[i] * cos + kx[i] * sin + k[i] * kdx * (1.0 - cos))
}

/// Runs the integrate stage on the frame (U, V) per node.
pub fn integrate_frame(
    graph: &PixelGraph,
    uu: &[[f64; 3]],
    vv: &[[f64; 3]],
    params: &IntegrateParams,
    model: &StageModel,
) -> Result<IntegratedFrame> {
    let normals: Vec<[f64; 3]> = uu
        .iter()
        .zip(vv)
        .map(|(a, b)| crate::lift::normal(*a, *b))
        .collect();
    let height = integrate_normals_in_stage(graph, &normals, params, model, "integrate")?;
    let fitted = normals_from_depth(graph, &height.depth);
    let (mut out_u, mut out_v) = (uu.to_vec(), vv.to_vec());
    let (mut sum_turn, mut max_turn, mut kept) = (0.0f64, 0.0f64, 0usize);
    for (i, n_new) in fitted.iter().enumerate() {
        let Some(n_new) = *n_new else {
            kept += 1;
            continue;
        };
        let n_old = normals[i];
        let turn = dot(n_old, n_new).clamp(-1.0, 1.0).acos().to_degrees();
        sum_turn += turn;
        max_turn = max_turn.max(turn);
        out_u[i] = rotate_between(n_old, n_new, uu[i]);
        out_v[i] = rotate_between(n_old, n_new, vv[i]);
    }
    let turned = (fitted.len() - kept).max(1);
    let mut record = height.record;
    record.max_constraint_violation = Some(
        out_u
            .iter()
            .zip(&out_v)
            .map(|(a, b)| dot(*a, *b).abs())
            .fold(0.0, f64::max),
    );
    Ok(IntegratedFrame {
        uu: out_u,
        vv: out_v,
        depth: height.depth,
        mean_turn_deg: sum_turn / turned as f64,
        max_turn_deg: max_turn,
        kept_nodes: kept,
        record,
    })
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn norm(a: [f64; 3]) -> f64 {
    dot(a, a).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rotation_carries_the_normal_and_keeps_the_frame_orthonormal() {
        let from = [0.0, 0.0, 1.0];
        let to = {
            let t = [0.3, -0.2, 0.9];
            let l = norm(t);
            t.map(|c| c / l)
        };
        let r = rotate_between(from, to, from);
        assert!((0..3).all(|i| (r[i] - to[i]).abs() < 1e-12));
        let (u, v) = ([1.0, 0.0, 0.0], [0.0, 1.0, 0.0]);
        let (ru, rv) = (rotate_between(from, to, u), rotate_between(from, to, v));
        assert!(dot(ru, rv).abs() < 1e-12);
        assert!((norm(ru) - 1.0).abs() < 1e-12 && (norm(rv) - 1.0).abs() < 1e-12);
        let n = cross(ru, rv);
        assert!((0..3).all(|i| (n[i] - to[i]).abs() < 1e-12));
    }
}
