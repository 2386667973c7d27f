//! Errors of a result folder against a ground-truth scene folder (the layout `bendfield
//! synth` writes: `mask.png`, `gt/normals.npy`, `gt/u.npy`, `gt/v.npy`): the statistics of
//! the ground-truth scorer the project measures with, computed in Rust so that every figure
//! in the docs can be reproduced from the repository (`bendfield score SCENE RUN`).
//!
//! Per mask pixel: the normal error is the angle between result and true normal (90 deg
//! where the result is NaN, infinite or zero); the direction error is the mean over the two
//! true lines of the angle to the matched result line, with the better of the two
//! assignments (the cross is unordered and unsigned; 45 deg where the result is unusable).
//! Interior pixels are at least [`INTERIOR_PX`] from the nearest pixel outside the mask
//! (Euclidean, the picture's border counting as outside).

use crate::error::{Error, Result};
use serde::Serialize;
use std::path::Path;

/// Distance from the mask border below which a pixel is not interior, pixels.
pub const INTERIOR_PX: usize = 10;
/// The error charged to an unusable result normal, degrees.
pub const FAILED_NORMAL_DEG: f64 = 90.0;
/// The error charged to an unusable result cross, degrees.
pub const FAILED_DIRECTION_DEG: f64 = 45.0;

/// Mean and standard deviation, degrees.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Stat {
    pub mean_deg: f64,
    pub std_deg: f64,
}

/// The scores of one result.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Score {
    pub pixels: usize,
    pub interior_pixels: usize,
    pub failed_normals: usize,
    pub failed_directions: usize,
    pub normals: Stat,
    pub directions: Stat,
    pub interior_normals: Stat,
    pub interior_directions: Stat,
    /// The normals mirrored (n_x, n_y negated): the other side of the convex / concave
    /// ambiguity, a diagnostic (`--flip-check`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub flipped_normals: Option<Stat>,
}

fn stat(e: &[f64]) -> Stat {
    if e.is_empty() {
        return Stat {
            mean_deg: f64::NAN,
            std_deg: f64::NAN,
        };
    }
    let n = e.len() as f64;
    let mean = e.iter().sum::<f64>() / n;
    let var = e.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
    Stat {
        mean_deg: mean,
        std_deg: var.sqrt(),
    }
}

/// Angle between two 3-vectors, degrees; `None` when `r` is not usable.
fn normal_error(r: [f64; 3], g: [f64; 3]) -> Option<f64> {
    let len = (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt();
    if !len.is_finite() || len <= 1e-12 {
        return None;
    }
    let cross = [
        r[1] * g[2] - r[2] * g[1],
        r[2] * g[0] - r[0] * g[2],
        r[0] * g[1] - r[1] * g[0],
    ];
    let s = (cross[0] * cross[0] + cross[1] * cross[1] + cross[2] * cross[2]).sqrt();
    let c = r[0] * g[0] + r[1] * g[1] + r[2] * g[2];
    Some(s.atan2(c).to_degrees())
}

/// Angle between the unsigned lines along a and b, degrees in [0, 90].
fn line_angle(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] * b[1] - a[1] * b[0])
        .abs()
        .atan2((a[0] * b[0] + a[1] * b[1]).abs())
        .to_degrees()
}

fn usable2(a: [f64; 2]) -> bool {
    a.iter().all(|x| x.is_finite()) && a[0].hypot(a[1]) > 1e-12
}

/// Which mask pixels are interior (see the module docs).
pub fn interior(mask: &[bool], width: usize, height: usize) -> Vec<bool> {
    let r = INTERIOR_PX as isize;
    let outside = |c: isize, rr: isize| {
        c < 0
            || rr < 0
            || c >= width as isize
            || rr >= height as isize
            || !mask[rr as usize * width + c as usize]
    };
    (0..width * height)
        .map(|p| {
            if !mask[p] {
                return false;
            }
            let (c, row) = ((p % width) as isize, (p / width) as isize);
            for dr in -r..=r {
                for dc in -r..=r {
                    if dr * dr + dc * dc < r * r && outside(c + dc, row + dr) {
                        return false;
                    }
                }
            }
            true
        })
        .collect()
}

/// Scores the `normals.npy`, `u.npy`, `v.npy` of `result` against `scene`.
pub fn score(scene: &Path, result: &Path, flip_check: bool) -> Result<Score> {
    let mask = crate::io::png::read_mask(&scene.join("mask.png"))?;
    let (w, h) = (mask.width, mask.height);
    let load = |path: std::path::PathBuf, k: usize| -> Result<Vec<f64>> {
        if !path.is_file() {
            return Err(Error::input(format!("{}: missing", path.display())));
        }
        let a = crate::io::npy::read_f32(&path)?;
        if a.shape != [h, w, k] {
            return Err(Error::bad_file(
                &path,
                format!(
                    "shape {:?}, expected [{h}, {w}, {k}] (the mask's size)",
                    a.shape
                ),
            ));
        }
        Ok(a.data.into_iter().map(f64::from).collect())
    };
    let gt = scene.join("gt");
    let (gn, gu, gv) = (
        load(gt.join("normals.npy"), 3)?,
        load(gt.join("u.npy"), 2)?,
        load(gt.join("v.npy"), 2)?,
    );
    let (rn, ru, rv) = (
        load(result.join("normals.npy"), 3)?,
        load(result.join("u.npy"), 2)?,
        load(result.join("v.npy"), 2)?,
    );
    let inner = interior(&mask.inside, w, h);
    let (mut en, mut ed, mut ef) = (Vec::new(), Vec::new(), Vec::new());
    let (mut ein, mut eid) = (Vec::new(), Vec::new());
    let (mut failed_n, mut failed_d) = (0, 0);
    for p in (0..w * h).filter(|&p| mask.inside[p]) {
        let g3 = [gn[3 * p], gn[3 * p + 1], gn[3 * p + 2]];
        let (ga, gb) = ([gu[2 * p], gu[2 * p + 1]], [gv[2 * p], gv[2 * p + 1]]);
        if !g3.iter().chain(&ga).chain(&gb).all(|x| x.is_finite()) {
            return Err(Error::input(format!(
                "{}: the ground truth is not finite inside mask.png (pixel [{}, {}])",
                scene.display(),
                p % w,
                p / w
            )));
        }
        let r3 = [rn[3 * p], rn[3 * p + 1], rn[3 * p + 2]];
        let n_err = normal_error(r3, g3).unwrap_or_else(|| {
            failed_n += 1;
            FAILED_NORMAL_DEG
        });
        if flip_check {
            ef.push(normal_error([-r3[0], -r3[1], r3[2]], g3).unwrap_or(FAILED_NORMAL_DEG));
        }
        let (a, b) = ([ru[2 * p], ru[2 * p + 1]], [rv[2 * p], rv[2 * p + 1]]);
        let d_err = if usable2(a) && usable2(b) {
            0.5 * (line_angle(ga, a) + line_angle(gb, b)).min(line_angle(ga, b) + line_angle(gb, a))
        } else {
            failed_d += 1;
            FAILED_DIRECTION_DEG
        };
        en.push(n_err);
        ed.push(d_err);
        if inner[p] {
            ein.push(n_err);
            eid.push(d_err);
        }
    }
    Ok(Score {
        pixels: en.len(),
        interior_pixels: ein.len(),
        failed_normals: failed_n,
        failed_directions: failed_d,
        normals: stat(&en),
        directions: stat(&ed),
        interior_normals: stat(&ein),
        interior_directions: stat(&eid),
        flipped_normals: flip_check.then(|| stat(&ef)),
    })
}
