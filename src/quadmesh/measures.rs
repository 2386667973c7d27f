//! Measures of a quad mesh for Fig. 23's comparison ("our approach better captures the
//! skewness of the shape compared to orthogonal quads, resulting in smoother flowlines").
//!
//! * **Flowline smoothness.** Quad edges of constant t chain into flowlines along u, those
//!   of constant s into flowlines along v. At every vertex inside a flowline (both its edges
//!   are quad edges) the turning angle is the unsigned angle between the incoming and the
//!   outgoing edge; a straight flowline turns 0 everywhere. Reported: mean, 90th percentile
//!   and maximum over all such vertices, degrees.
//! * **Skewness error.** Per quad corner, its interior angle c folded to the acute angle
//!   min(c, 180 - c) against a reference acute angle alpha between the two directions the
//!   quad should follow (the true image-space edge directions, or the field's u and v) at the
//!   quad's centre: |fold(c) - alpha|, averaged over the quad's four corners. Folding makes
//!   the measure independent of which diagonal is the short one, so a parallelogram with the
//!   right angles scores 0 and an orthogonal quad scores |90 - alpha|. Reported: mean, 90th
//!   percentile and maximum over quads, degrees.
//! * **Edge direction error.** Per quad edge (each counted once), the angle between the
//!   edge's line and the nearer of two reference lines at its midpoint (a scene's true
//!   image-space directions): whether the flowlines follow the shape, degrees.

use crate::io::obj::ObjMesh;
use serde::Serialize;
use std::collections::{HashMap, HashSet};

/// Statistics of a list of angles, degrees.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct AngleStats {
    pub count: usize,
    pub mean_deg: f64,
    pub p90_deg: f64,
    pub max_deg: f64,
}

impl AngleStats {
    /// Mean, nearest-rank 90th percentile and maximum of `values` (zeros when empty).
    pub fn of(mut values: Vec<f64>) -> AngleStats {
        if values.is_empty() {
            return AngleStats::default();
        }
        values.sort_by(f64::total_cmp);
        let n = values.len();
        let rank = ((0.9 * n as f64).ceil() as usize).clamp(1, n) - 1;
        AngleStats {
            count: n,
            mean_deg: values.iter().sum::<f64>() / n as f64,
            p90_deg: values[rank],
            max_deg: values[n - 1],
        }
    }
}

/// Flowline smoothness per family and over both.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct FlowlineSmoothness {
    /// Flowlines of constant t (along u): how many, and the turning angles at their inner
    /// vertices.
    pub constant_t_flowlines: usize,
    pub constant_t_turning: AngleStats,
    /// Flowlines of constant s (along v).
    pub constant_s_flowlines: usize,
    pub constant_s_turning: AngleStats,
    /// Both families together.
    pub turning: AngleStats,
}

/// Unsigned angle between two 2D vectors, degrees in [0, 180].
fn turn_deg(a: [f64; 2], b: [f64; 2]) -> Option<f64> {
    let cross = a[0] * b[1] - a[1] * b[0];
    let dot = a[0] * b[0] + a[1] * b[1];
    (a[0].hypot(a[1]) > 0.0 && b[0].hypot(b[1]) > 0.0).then(|| cross.atan2(dot).abs().to_degrees())
}

/// The flowline smoothness of `mesh` (see the module docs); `vertex_st` holds each vertex's
/// (chart, s, t).
pub fn flowline_smoothness(mesh: &ObjMesh, vertex_st: &[(u32, i64, i64)]) -> FlowlineSmoothness {
    let index: HashMap<(u32, i64, i64), u32> = vertex_st
        .iter()
        .enumerate()
        .map(|(k, &key)| (key, k as u32))
        .collect();
    let mut edges: HashSet<(u32, u32)> = HashSet::new();
    for f in &mesh.faces {
        for k in 0..f.len() {
            let (a, b) = (f[k], f[(k + 1) % f.len()]);
            edges.insert((a.min(b), a.max(b)));
        }
    }
    let has = |a: u32, b: u32| edges.contains(&(a.min(b), a.max(b)));
    let pos = |k: u32| {
        let p = mesh.vertices[k as usize];
        [p[0], p[1]]
    };
    let family = |step: (i64, i64)| -> (usize, Vec<f64>) {
        let (mut starts, mut angles) = (0, Vec::new());
        for (k, &(chart, s, t)) in vertex_st.iter().enumerate() {
            let k = k as u32;
            let prev = index.get(&(chart, s - step.0, t - step.1)).copied();
            let next = index.get(&(chart, s + step.0, t + step.1)).copied();
            let back = prev.filter(|&p| has(p, k));
            let ahead = next.filter(|&n| has(k, n));
            if back.is_none() && ahead.is_some() {
                starts += 1;
            }
            if let (Some(p), Some(n)) = (back, ahead) {
                let (a, b, c) = (pos(p), pos(k), pos(n));
                if let Some(t) = turn_deg([b[0] - a[0], b[1] - a[1]], [c[0] - b[0], c[1] - b[1]]) {
                    angles.push(t);
                }
            }
        }
        (starts, angles)
    };
    let (nt, at) = family((1, 0));
    let (ns, as_) = family((0, 1));
    let all: Vec<f64> = at.iter().chain(&as_).copied().collect();
    FlowlineSmoothness {
        constant_t_flowlines: nt,
        constant_t_turning: AngleStats::of(at),
        constant_s_flowlines: ns,
        constant_s_turning: AngleStats::of(as_),
        turning: AngleStats::of(all),
    }
}

/// Skewness error against a reference (see the module docs).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct SkewError {
    /// Per-quad error statistics (`count` = quads with a reference at their centre).
    pub error: AngleStats,
    /// Mean folded corner angle of those quads and mean reference angle, degrees.
    pub corner_acute_mean_deg: f64,
    pub reference_acute_mean_deg: f64,
}

/// The acute version of an angle in [0, 180]: min(a, 180 - a).
pub fn fold_deg(a: f64) -> f64 {
    a.min(180.0 - a)
}

/// Interior corner angles of a polygon, degrees (NaN at a degenerate corner).
pub fn corner_angles_deg(mesh: &ObjMesh, face: &[u32]) -> Vec<f64> {
    let n = face.len();
    (0..n)
        .map(|k| {
            let at = mesh.vertices[face[k] as usize];
            let prev = mesh.vertices[face[(k + n - 1) % n] as usize];
            let next = mesh.vertices[face[(k + 1) % n] as usize];
            let a = [prev[0] - at[0], prev[1] - at[1]];
            let b = [next[0] - at[0], next[1] - at[1]];
            let c = (a[0] * b[0] + a[1] * b[1]) / (a[0].hypot(a[1]) * b[0].hypot(b[1]));
            c.clamp(-1.0, 1.0).acos().to_degrees()
        })
        .collect()
}

/// The skewness error of every quad of `mesh` against `reference`, which gives the acute
/// reference angle (degrees, [0, 90]) at a quad centre (x, y in the mesh's frame), or
/// `None` where there is none (the quad is not counted).
pub fn skew_error(mesh: &ObjMesh, reference: impl Fn([f64; 2]) -> Option<f64>) -> SkewError {
    let (mut errors, mut corners, mut refs) = (Vec::new(), 0.0, 0.0);
    for f in &mesh.faces {
        let centre = f.iter().fold([0.0; 2], |m, &k| {
            let p = mesh.vertices[k as usize];
            [m[0] + p[0] / f.len() as f64, m[1] + p[1] / f.len() as f64]
        });
        let Some(alpha) = reference(centre).filter(|a| a.is_finite()) else {
            continue;
        };
        let angles = corner_angles_deg(mesh, f);
        if angles.iter().any(|a| !a.is_finite()) {
            continue;
        }
        let folded: Vec<f64> = angles.into_iter().map(fold_deg).collect();
        let k = folded.len() as f64;
        errors.push(folded.iter().map(|c| (c - alpha).abs()).sum::<f64>() / k);
        corners += folded.iter().sum::<f64>() / k;
        refs += alpha;
    }
    let n = errors.len().max(1) as f64;
    SkewError {
        corner_acute_mean_deg: corners / n,
        reference_acute_mean_deg: refs / n,
        error: AngleStats::of(errors),
    }
}

/// The edge direction error of every quad edge (module docs); `reference` gives the two
/// reference directions at a point, or `None` (the edge is not counted).
pub fn edge_direction_error(
    mesh: &ObjMesh,
    reference: impl Fn([f64; 2]) -> Option<([f64; 2], [f64; 2])>,
) -> AngleStats {
    let mut seen: HashSet<(u32, u32)> = HashSet::new();
    let mut errors = Vec::new();
    for f in &mesh.faces {
        for k in 0..f.len() {
            let (a, b) = (f[k], f[(k + 1) % f.len()]);
            if !seen.insert((a.min(b), a.max(b))) {
                continue;
            }
            let (p, q) = (mesh.vertices[a as usize], mesh.vertices[b as usize]);
            let Some((u, v)) = reference([(p[0] + q[0]) / 2.0, (p[1] + q[1]) / 2.0]) else {
                continue;
            };
            let d = [q[0] - p[0], q[1] - p[1]];
            let e = super::line_angle_deg(d, u).min(super::line_angle_deg(d, v));
            if e.is_finite() {
                errors.push(e);
            }
        }
    }
    AngleStats::of(errors)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A grid of quads with corners p(s, t) = s a + t b + bend(s, t), one chart.
    fn grid(
        n: i64,
        a: [f64; 2],
        b: [f64; 2],
        bend: impl Fn(i64, i64) -> [f64; 2],
    ) -> (ObjMesh, Vec<(u32, i64, i64)>) {
        let mut mesh = ObjMesh::default();
        let mut st = Vec::new();
        for t in 0..=n {
            for s in 0..=n {
                let d = bend(s, t);
                let (x, y) = (
                    s as f64 * a[0] + t as f64 * b[0] + d[0],
                    s as f64 * a[1] + t as f64 * b[1] + d[1],
                );
                mesh.vertices.push([x, y, 0.0]);
                st.push((0, s, t));
            }
        }
        let id = |s: i64, t: i64| (t * (n + 1) + s) as u32;
        for t in 0..n {
            for s in 0..n {
                mesh.faces
                    .push(vec![id(s, t), id(s + 1, t), id(s + 1, t + 1), id(s, t + 1)]);
            }
        }
        (mesh, st)
    }

    #[test]
    fn straight_grids_have_straight_flowlines() {
        let skew = 60f64.to_radians();
        let (mesh, st) = grid(
            5,
            [10.0, 0.0],
            [10.0 * skew.cos(), 10.0 * skew.sin()],
            |_, _| [0.0; 2],
        );
        let f = flowline_smoothness(&mesh, &st);
        assert_eq!((f.constant_t_flowlines, f.constant_s_flowlines), (6, 6));
        assert_eq!(f.turning.count, 2 * 6 * 4);
        assert!(f.turning.max_deg < 1e-9, "{f:?}");
    }

    #[test]
    fn a_kinked_flowline_turns_by_its_kink() {
        // Lift the vertices of column s = 2 by 10 px: every constant-t line turns at s = 1,
        // 2 and 3, by atan(10 / 10) = 45 and 90 degrees.
        let (mesh, st) = grid(4, [10.0, 0.0], [0.0, 10.0], |s, _| {
            if s == 2 {
                [0.0, 10.0]
            } else {
                [0.0; 2]
            }
        });
        let f = flowline_smoothness(&mesh, &st);
        assert_eq!(f.constant_t_turning.count, 5 * 3);
        assert!((f.constant_t_turning.max_deg - 90.0).abs() < 1e-9);
        assert!((f.constant_t_turning.mean_deg - 60.0).abs() < 1e-9);
        assert!(f.constant_s_turning.max_deg < 1e-9);
    }

    #[test]
    fn parallelograms_match_their_skew_and_squares_miss_it_by_the_difference() {
        let skew = 60f64.to_radians();
        let (para, _) = grid(
            3,
            [8.0, 0.0],
            [8.0 * skew.cos(), 8.0 * skew.sin()],
            |_, _| [0.0; 2],
        );
        let (square, _) = grid(3, [8.0, 0.0], [0.0, 8.0], |_, _| [0.0; 2]);
        let e = skew_error(&para, |_| Some(60.0));
        assert_eq!(e.error.count, 9);
        assert!(e.error.max_deg < 1e-9 && (e.corner_acute_mean_deg - 60.0).abs() < 1e-9);
        let e = skew_error(&square, |_| Some(60.0));
        assert!((e.error.mean_deg - 30.0).abs() < 1e-9 && (e.error.p90_deg - 30.0).abs() < 1e-9);
        assert_eq!(skew_error(&square, |_| None).error.count, 0);
    }

    #[test]
    fn edges_along_the_reference_have_no_direction_error() {
        let (square, _) = grid(2, [8.0, 0.0], [0.0, 8.0], |_, _| [0.0; 2]);
        let e = edge_direction_error(&square, |_| Some(([1.0, 0.0], [0.0, -1.0])));
        assert_eq!(e.count, 12);
        assert!(e.max_deg < 1e-12);
        let h = std::f64::consts::FRAC_1_SQRT_2;
        let e = edge_direction_error(&square, |_| Some(([h, h], [h, -h])));
        assert!((e.mean_deg - 45.0).abs() < 1e-9);
    }

    #[test]
    fn the_percentile_is_nearest_rank() {
        let s = AngleStats::of((1..=10).map(f64::from).collect());
        assert_eq!(
            (s.count, s.p90_deg, s.max_deg, s.mean_deg),
            (10, 9.0, 10.0, 5.5)
        );
        assert_eq!(AngleStats::of(vec![]), AngleStats::default());
    }
}
