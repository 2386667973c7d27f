//! Preconditioned conjugate gradients with warm start, on the assembler's pattern.
//!
//! Written here rather than taken from faer: faer's matrix-free CG returns NaN from a zero
//! initial guess and its sparse product ignores parallelism (see STACK.md). The matrix
//! product runs on rayon; every reduction is deterministic ([`crate::reduce`]).

use crate::reduce::dot;
use crate::sparse::Pattern;
use rayon::prelude::*;

/// Preconditioned CG (Jacobi by default, any [`Preconditioner`] via
/// [`Pcg::solve_preconditioned`]). Stops when |r| <= tol |b| or after `max_iters`.
#[derive(Debug, Clone, Copy)]
pub struct Pcg {
    pub tol: f64,
    pub max_iters: usize,
}

impl Default for Pcg {
    fn default() -> Self {
        Pcg {
            tol: 1e-8,
            max_iters: 10_000,
        }
    }
}

/// How a PCG solve ended.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct PcgReport {
    pub iterations: usize,
    /// |b - A x| / |b| at exit.
    pub relative_residual: f64,
    pub converged: bool,
}

/// A symmetric positive definite preconditioner M: `apply` computes z = M^-1 r.
pub trait Preconditioner {
    fn apply(&mut self, r: &[f64], z: &mut [f64]);
}

/// M = diag(A); rows with a non-positive diagonal use 1.
#[derive(Debug, Clone)]
pub struct Jacobi {
    inv_diag: Vec<f64>,
}

impl Jacobi {
    pub fn new(pattern: &Pattern, values: &[f64]) -> Self {
        let inv_diag = pattern.diag.iter().map(|&p| if values[p] > 0.0 { 1.0 / values[p] } else { 1.0 }).collect();
        Jacobi { inv_diag }
    }
}

impl Preconditioner for Jacobi {
    fn apply(&mut self, r: &[f64], z: &mut [f64]) {
        z.par_iter_mut().zip(r.par_iter().zip(&self.inv_diag)).for_each(|(zi, (ri, di))| *zi = ri * di);
    }
}

impl Pcg {
    /// Solves A x = b, starting from the given `x` (warm start), Jacobi-preconditioned.
    pub fn solve(&self, pattern: &Pattern, values: &[f64], b: &[f64], x: &mut [f64]) -> PcgReport {
        self.solve_preconditioned(pattern, values, b, x, &mut Jacobi::new(pattern, values))
    }

    /// Solves A x = b from the given `x` with the preconditioner `m` (e.g. Jacobi or
    /// [`super::amg::Amg`]).
    pub fn solve_preconditioned(
        &self,
        pattern: &Pattern,
        values: &[f64],
        b: &[f64],
        x: &mut [f64],
        m: &mut dyn Preconditioner,
    ) -> PcgReport {
        let n = b.len();
        let b_norm = dot(b, b).sqrt();
        if b_norm == 0.0 {
            x.iter_mut().for_each(|v| *v = 0.0);
            return PcgReport { iterations: 0, relative_residual: 0.0, converged: true };
        }
        let mut r = vec![0.0; n];
        pattern.spmv(values, x, &mut r);
        r.par_iter_mut().zip(b).for_each(|(ri, bi)| *ri = bi - *ri);
        let mut z = vec![0.0; n];
        m.apply(&r, &mut z);
        let mut p = z.clone();
        let mut ap = vec![0.0; n];
        let mut rz = dot(&r, &z);
        let mut res = dot(&r, &r).sqrt() / b_norm;
        let mut it = 0;
        while res > self.tol && it < self.max_iters {
            pattern.spmv(values, &p, &mut ap);
            let pap = dot(&p, &ap);
            if pap <= 0.0 || !pap.is_finite() {
                break;
            }
            let alpha = rz / pap;
            x.par_iter_mut().zip(&p).for_each(|(xi, pi)| *xi += alpha * pi);
            r.par_iter_mut().zip(&ap).for_each(|(ri, api)| *ri -= alpha * api);
            m.apply(&r, &mut z);
            let rz_new = dot(&r, &z);
            let beta = rz_new / rz;
            rz = rz_new;
            p.par_iter_mut().zip(&z).for_each(|(pi, zi)| *pi = zi + beta * *pi);
            res = dot(&r, &r).sqrt() / b_norm;
            it += 1;
        }
        PcgReport { iterations: it, relative_residual: res, converged: res <= self.tol }
    }
}
