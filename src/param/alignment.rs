//! How well a parametrization follows a cross field: the iso-lines of s should run along v
//! and those of t along u (that is what [grad s, grad t]^T [u, v] = I_2 asks off the
//! diagonal: grad s . v = 0, grad t . u = 0).
//!
//! Measured per grid triangle, where the gradients of the piecewise-linear s and t are
//! exact: the iso-s tangent is grad s turned by 90 degrees, and its angle to the line of v
//! (unsigned, in [0, 90] degrees) is the error; likewise for t and u. Triangles across the
//! cut ([`super::Combing`]) and triangles where a gradient or a vector vanishes are skipped.

use super::comb::{combed_frames, Combing};
use crate::domain::{triangles, PixelGraph};
use serde::Serialize;

/// Angles in degrees, every kept triangle weighted equally.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct AlignmentStats {
    /// Mean angle between iso-s lines and v.
    pub mean_s_deg: f64,
    /// Mean angle between iso-t lines and u.
    pub mean_t_deg: f64,
    /// Mean over both families.
    pub mean_deg: f64,
    /// Largest angle of either family.
    pub max_deg: f64,
    /// Triangles measured.
    pub samples: usize,
}

/// Angle in degrees between the undirected lines along `a` and `b`; `None` if either is
/// (nearly) zero.
pub fn line_angle_deg(a: [f64; 2], b: [f64; 2]) -> Option<f64> {
    let (la, lb) = (a[0].hypot(a[1]), b[0].hypot(b[1]));
    if !(la > 1e-12 && lb > 1e-12) {
        return None;
    }
    let c = ((a[0] * b[0] + a[1] * b[1]).abs() / (la * lb)).min(1.0);
    Some(c.acos().to_degrees())
}

/// Alignment of the iso-lines of `st` (flat (s, t) per node) with the cross (u, v) (flat
/// (x, y) per node, combed by `combing`, which must come from the same graph).
pub fn iso_line_alignment(
    graph: &PixelGraph,
    st: &[f64],
    u: &[f64],
    v: &[f64],
    combing: &Combing,
) -> AlignmentStats {
    let frames = combed_frames(combing, u, v);
    let g = graph.lattice.gradient_matrix();
    let (mut sum_s, mut sum_t, mut max, mut count) = (0.0, 0.0, 0.0f64, 0usize);
    for t in triangles(graph) {
        if t.edges.iter().any(|&e| combing.cut[e as usize]) {
            continue;
        }
        let [n0, n1, n2] = t.nodes.map(|k| k as usize);
        let grad = |c: usize| {
            let d1 = t.sign() * (st[2 * n1 + c] - st[2 * n0 + c]);
            let d2 = t.sign() * (st[2 * n2 + c] - st[2 * n0 + c]);
            [g[0][0] * d1 + g[0][1] * d2, g[1][0] * d1 + g[1][1] * d2]
        };
        let mean = |pick: fn(&([f64; 2], [f64; 2])) -> [f64; 2]| {
            let mut m = [0.0; 2];
            for k in [n0, n1, n2] {
                let w = pick(&frames[k]);
                m[0] += w[0] / 3.0;
                m[1] += w[1] / 3.0;
            }
            m
        };
        let (uu, vv) = (mean(|f| f.0), mean(|f| f.1));
        let (gs, gt) = (grad(0), grad(1));
        let (Some(es), Some(et)) = (
            line_angle_deg([-gs[1], gs[0]], vv),
            line_angle_deg([-gt[1], gt[0]], uu),
        ) else {
            continue;
        };
        sum_s += es;
        sum_t += et;
        max = max.max(es).max(et);
        count += 1;
    }
    let k = count.max(1) as f64;
    AlignmentStats {
        mean_s_deg: sum_s / k,
        mean_t_deg: sum_t / k,
        mean_deg: 0.5 * (sum_s + sum_t) / k,
        max_deg: max,
        samples: count,
    }
}
