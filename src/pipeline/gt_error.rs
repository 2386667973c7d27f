//! Errors of a run's outputs against a synthetic scene's ground truth (`bendfield synth`):
//! the angle between computed and exact normals, and between the computed 2D cross
//! (u, v) and the exact projected principal directions, as line directions (a cross is
//! unordered: the better of the two pairings counts). Over mask pixels where both are
//! defined.

use crate::error::{Error, Result};
use crate::synth::SyntheticScene;
use serde::Serialize;
use std::path::Path;

/// Mean and median errors, degrees.
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct GtErrors {
    pub pixels: usize,
    pub normal_mean_deg: f64,
    pub normal_median_deg: f64,
    pub direction_mean_deg: f64,
    pub direction_median_deg: f64,
}

fn line_angle(a: [f64; 2], b: [f64; 2]) -> f64 {
    let (na, nb) = (a[0].hypot(a[1]), b[0].hypot(b[1]));
    if na < 1e-12 || nb < 1e-12 {
        return 90.0;
    }
    ((a[0] * b[0] + a[1] * b[1]).abs() / (na * nb))
        .min(1.0)
        .acos()
        .to_degrees()
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

/// Errors of `u.npy`, `v.npy` and `normals.npy` in `out` against `scene`.
pub fn gt_errors(scene: &SyntheticScene, out: &Path) -> Result<GtErrors> {
    let read = |name: &str, dim: usize| -> Result<Vec<f32>> {
        let a = crate::io::npy::read_f32(&out.join(name))?;
        if a.shape != [scene.height, scene.width, dim] {
            return Err(Error::bad_file(
                out.join(name),
                format!(
                    "shape {:?}, expected [{}, {}, {dim}]",
                    a.shape, scene.height, scene.width
                ),
            ));
        }
        Ok(a.data)
    };
    let (u, v, n) = (
        read("u.npy", 2)?,
        read("v.npy", 2)?,
        read("normals.npy", 3)?,
    );
    let (mut normal, mut direction) = (Vec::new(), Vec::new());
    for p in 0..scene.width * scene.height {
        let (gn, gu, gv) = (scene.normals[p], scene.u3[p], scene.v3[p]);
        if !scene.mask.inside[p] || !gn.iter().all(|x| x.is_finite()) {
            continue;
        }
        let m = [n[3 * p], n[3 * p + 1], n[3 * p + 2]].map(f64::from);
        let (a, b) = (
            [u[2 * p], u[2 * p + 1]].map(f64::from),
            [v[2 * p], v[2 * p + 1]].map(f64::from),
        );
        if !m.iter().chain(&a).chain(&b).all(|x| x.is_finite()) {
            continue;
        }
        let len = (m[0] * m[0] + m[1] * m[1] + m[2] * m[2]).sqrt().max(1e-300);
        let d = (m[0] * gn[0] + m[1] * gn[1] + m[2] * gn[2]) / len;
        normal.push(d.clamp(-1.0, 1.0).acos().to_degrees());
        let (ga, gb) = ([gu[0], gu[1]], [gv[0], gv[1]]);
        let straight = line_angle(a, ga) + line_angle(b, gb);
        let swapped = line_angle(a, gb) + line_angle(b, ga);
        direction.push(straight.min(swapped) / 2.0);
    }
    Ok(GtErrors {
        pixels: normal.len(),
        normal_mean_deg: mean(&normal),
        normal_median_deg: median(normal),
        direction_mean_deg: mean(&direction),
        direction_median_deg: median(direction),
    })
}
