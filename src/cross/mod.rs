//! Non-orthogonal cross fields in the angle representation of Sec. 6.
//!
//! A unit-length cross is [alpha, beta]: its representative directions are
//! phi_k = alpha + (-1)^k beta + k pi/2 (k = 0..3), so w0 = dir(alpha + beta) and
//! w1 = dir(alpha - beta + pi/2); alpha is the closest orthogonal cross, beta the deviation
//! from orthogonality (Fig. 10). Transition functions permute the four vectors (Fig. 9).

pub mod export;
pub mod singularities;
pub mod transition;

use std::f64::consts::FRAC_PI_2;

/// One cross in angle form.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cross {
    pub alpha: f64,
    pub beta: f64,
}

impl Cross {
    /// phi_k = alpha + (-1)^k beta + k pi/2.
    pub fn phi(&self, k: i32) -> f64 {
        let sign = if k.rem_euclid(2) == 0 { 1.0 } else { -1.0 };
        self.alpha + sign * self.beta + k as f64 * FRAC_PI_2
    }

    /// The two representative unit vectors [w0, w1] (x right, y up).
    pub fn vectors(&self) -> [[f64; 2]; 2] {
        let (a, b) = (self.phi(0), self.phi(1));
        [[a.cos(), a.sin()], [b.cos(), b.sin()]]
    }

    /// The cross expressed in the neighbour's chart, T_{i->j}[w0, w1] = [w_p, w_{p+1}]:
    /// in angles, alpha + p pi/2 and (-1)^p beta.
    pub fn transported(&self, p: i32) -> Cross {
        let sign = if p.rem_euclid(2) == 0 { 1.0 } else { -1.0 };
        Cross {
            alpha: self.alpha + p as f64 * FRAC_PI_2,
            beta: sign * self.beta,
        }
    }
}

/// E_smooth^ij of Sec. 6 in closed form:
/// 2 [(alpha_i + p pi/2 - alpha_j)^2 + ((-1)^p beta_i - beta_j)^2].
pub fn smooth_energy(ci: Cross, cj: Cross, p: i32) -> f64 {
    let t = ci.transported(p);
    2.0 * ((t.alpha - cj.alpha).powi(2) + (t.beta - cj.beta).powi(2))
}

/// The activation cost A_ij = min_p E_smooth^ij with the crosses held fixed, and its
/// minimizer. Only two candidates need checking (Sec. 6): floor and ceil of
/// p* = 2/pi (alpha_j - alpha_i), since the beta part depends on the parity of p alone.
/// Ties go to the smaller |p|, then to the smaller p, so the choice is deterministic.
pub fn best_transition(ci: Cross, cj: Cross) -> (i32, f64) {
    let p_star = (cj.alpha - ci.alpha) / FRAC_PI_2;
    // floor and floor + 1: also the right pair when p* is an integer, since then
    // p* - 1 and p* + 1 are equally good.
    let a = p_star.floor() as i32;
    let b = a + 1;
    let (ea, eb) = (smooth_energy(ci, cj, a), smooth_energy(ci, cj, b));
    if ea < eb || (ea == eb && (a.abs(), a) <= (b.abs(), b)) {
        (a, ea)
    } else {
        (b, eb)
    }
}
