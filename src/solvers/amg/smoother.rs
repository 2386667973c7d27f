//! Damped Jacobi and the spectral estimate its weight needs.
//!
//! One sweep is x <- x + S (b - A x) with S = w D^-1, w = damping / rho(D^-1 A). For
//! 0 < w rho < 2 the error propagator I - S A is a contraction on the high-frequency
//! modes; damping = 4/3 gives the classic w = 2/3 on a 5-point Laplacian (rho ~ 2).
//!
//! rho(D^-1 A) is estimated by power iteration on D^-1 A with the Rayleigh quotient
//! v^T A v / v^T D v, a lower bound, scaled by [`POWER_SAFETY`] and capped by the
//! Gershgorin bound max_i sum_j |a_ij| / a_ii, an upper bound.

use super::csr::{Op, Value, View, ROWS_PER_TASK};
use super::POWER_SAFETY;
use crate::error::{Error, Result};
use crate::reduce::CHUNK;
use rayon::prelude::*;

/// 1 / a_ii and sqrt(a_ii).
pub(super) struct Diagonal {
    pub(super) inv: Vec<f64>,
    pub(super) sqrt: Vec<f64>,
}

/// The diagonal, after checking that every diagonal entry is positive and every entry of
/// the row finite (else an error naming the first bad row: a zero row, typically).
pub(super) fn checked_diagonal<T: Value>(a: View<'_, T>, level: usize) -> Result<Diagonal> {
    let n = a.n_rows();
    let (mut inv, mut sqrt) = (vec![0.0; n], vec![0.0; n]);
    inv.par_iter_mut()
        .zip(sqrt.par_iter_mut())
        .enumerate()
        .with_min_len(ROWS_PER_TASK)
        .for_each(|(i, (di, si))| {
            let d = a.diagonal(i);
            let finite = a.diag_pos.is_some() || a.row(i).1.iter().all(|v| v.get().is_finite());
            (*di, *si) = if finite && d > 0.0 {
                (1.0 / d, d.sqrt())
            } else {
                (f64::NAN, d)
            };
        });
    if let Some(i) = inv.par_iter().position_first(|v| v.is_nan()) {
        let what = if level == 0 {
            "the matrix"
        } else {
            "a coarse matrix"
        };
        return Err(Error::solver(
            "amg",
            format!("row {i} of {what} (level {level}) has diagonal {} or non-finite entries: zero row or not positive definite", sqrt[i]),
        ));
    }
    Ok(Diagonal { inv, sqrt })
}

/// A deterministic pseudo-random number in [-1, 1) for index i (splitmix64). Zero mean,
/// so the power iteration does not start inside the (constant) near-null space.
pub(super) fn start_value(i: usize) -> f64 {
    let mut z = (i as u64).wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    2.0 * ((z >> 11) as f64 / (1u64 << 53) as f64) - 1.0
}

/// Estimates rho(D^-1 A) by power iteration v <- D^-1 A v with the Rayleigh quotient
/// v^T A v / v^T D v (a lower bound), scaled by [`POWER_SAFETY`] and capped by the
/// Gershgorin bound max_i sum_j |a_ij| / a_ii (the row-sum norm of D^-1 A).
pub(super) fn spectral_radius<T: Value>(a: View<'_, T>, diag: &Diagonal, iterations: usize) -> f64 {
    let n = a.n_rows();
    let mut v: Vec<f64> = (0..n)
        .into_par_iter()
        .with_min_len(ROWS_PER_TASK)
        .map(start_value)
        .collect();
    let mut av = vec![0.0; n];
    let (mut rho, mut gershgorin) = (0.0, f64::INFINITY);
    for k in 0..iterations.max(1) {
        let step = power_step(a, diag, &v, &mut av, k == 0);
        if k == 0 {
            gershgorin = step.gershgorin;
        }
        if iterations == 0 || !(step.vdv > 0.0 && step.vav.is_finite() && step.avav > 0.0) {
            break;
        }
        rho = step.vav / step.vdv;
        let scale = 1.0 / step.avav.sqrt();
        v.par_iter_mut()
            .zip(av.par_iter().zip(&diag.inv))
            .with_min_len(ROWS_PER_TASK)
            .for_each(|(vi, (a, d))| *vi = a * d * scale);
    }
    if rho > 0.0 && rho.is_finite() {
        (POWER_SAFETY * rho).min(gershgorin)
    } else {
        gershgorin
    }
}

/// The sums of one power step.
#[derive(Clone, Copy, Default)]
struct PowerStep {
    vav: f64,
    vdv: f64,
    avav: f64,
    gershgorin: f64,
}

/// av = A v together with v.Av, v.Dv, Av.Av (and, if asked, the Gershgorin bound), in
/// fixed chunks of rows (deterministic).
fn power_step<T: Value>(
    a: View<'_, T>,
    diag: &Diagonal,
    v: &[f64],
    av: &mut [f64],
    with_bound: bool,
) -> PowerStep {
    let partial: Vec<PowerStep> = av
        .par_chunks_mut(CHUNK)
        .enumerate()
        .map(|(c, out)| {
            let mut s = PowerStep::default();
            for (k, o) in out.iter_mut().enumerate() {
                let i = c * CHUNK + k;
                *o = a.row_dot(i, v);
                let dv = diag.sqrt[i] * v[i];
                s.vav += v[i] * *o;
                s.vdv += dv * dv;
                s.avav += *o * *o;
                if with_bound {
                    s.gershgorin = s
                        .gershgorin
                        .max(a.row(i).1.iter().map(|x| x.get().abs()).sum::<f64>() * diag.inv[i]);
                }
            }
            s
        })
        .collect();
    partial.iter().fold(PowerStep::default(), |t, s| PowerStep {
        vav: t.vav + s.vav,
        vdv: t.vdv + s.vdv,
        avav: t.avav + s.avav,
        gershgorin: t.gershgorin.max(s.gershgorin),
    })
}

/// Damped-Jacobi weights w / a_ii with w = damping / rho(D^-1 A).
pub(super) fn jacobi_weights(diag: &Diagonal, damping: f64, rho: f64) -> Vec<f64> {
    let w = damping / rho;
    diag.inv
        .par_iter()
        .with_min_len(ROWS_PER_TASK)
        .map(|d| w * d)
        .collect()
}

/// The first sweep from zero: out = S b.
pub(super) fn jacobi_start(s: &[f64], b: &[f64], out: &mut [f64]) {
    out.par_iter_mut()
        .zip(b.par_iter().zip(s))
        .with_min_len(ROWS_PER_TASK)
        .for_each(|(o, (bi, si))| *o = si * bi);
}

/// One sweep: out = x + S (b - A x).
pub(super) fn jacobi_sweep(a: &Op, s: &[f64], b: &[f64], x: &[f64], out: &mut [f64]) {
    out.par_iter_mut()
        .enumerate()
        .with_min_len(ROWS_PER_TASK)
        .for_each(|(i, o)| *o = x[i] + s[i] * (b[i] - a.row_dot(i, x)));
}
