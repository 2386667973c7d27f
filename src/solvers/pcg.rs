//! Preconditioned conjugate gradients with warm start, on the assembler's pattern.
//!
//! Written here rather than taken from faer: faer's matrix-free CG returns NaN from a zero
//! initial guess and its sparse product ignores parallelism (see STACK.md). The matrix
//! product runs on rayon; every reduction is deterministic ([`crate::reduce`]).

use crate::reduce::{dot, CHUNK};
use crate::sparse::{BlockPattern, Entry, Pattern};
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
        let inv_diag = pattern
            .diag
            .iter()
            .map(|&p| {
                if values[p] > 0.0 {
                    1.0 / values[p]
                } else {
                    1.0
                }
            })
            .collect();
        Jacobi { inv_diag }
    }
}

impl Preconditioner for Jacobi {
    fn apply(&mut self, r: &[f64], z: &mut [f64]) {
        z.par_iter_mut()
            .zip(r.par_iter().zip(&self.inv_diag))
            .for_each(|(zi, (ri, di))| *zi = ri * di);
    }
}

/// The matrix of a CG solve, accessed row by row: rows are independent, so products run in
/// parallel and give the same bits for any thread count.
pub trait RowOperator: Sync {
    /// (A x)_i.
    fn row_dot(&self, i: usize, x: &[f64]) -> f64;
}

/// Symmetric values on a [`Pattern`] (the assembler's matrix).
#[derive(Clone, Copy)]
pub struct PatternMatrix<'a> {
    pub pattern: &'a Pattern,
    pub values: &'a [f64],
}

impl RowOperator for PatternMatrix<'_> {
    #[inline]
    fn row_dot(&self, i: usize, x: &[f64]) -> f64 {
        let range = self.pattern.col_ptr[i]..self.pattern.col_ptr[i + 1];
        // The expression of Pattern::spmv, so both give the same bits.
        self.pattern.row_idx[range.clone()]
            .iter()
            .zip(&self.values[range])
            .map(|(&r, v)| v * x[r as usize])
            .sum()
    }
}

/// Symmetric values on a [`BlockPattern`] (a block assembler's matrix) as B x B blocks,
/// B known at compile time (the bend2d and bend3d systems' 4 and 2), stored as f64 or f32
/// (products in f64 either way).
#[derive(Clone, Copy)]
pub struct BlockMatrix<'a, const B: usize, T: Entry = f64> {
    pub pattern: &'a BlockPattern,
    pub blocks: &'a [[[T; B]; B]],
}

impl<const B: usize, T: Entry> RowOperator for BlockMatrix<'_, B, T> {
    #[inline]
    fn row_dot(&self, i: usize, x: &[f64]) -> f64 {
        self.pattern.row_dot_blocks(self.blocks, i, x)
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
        self.solve_with(&PatternMatrix { pattern, values }, b, x, m)
    }

    /// Solves A x = b from the given `x`, A given row by row, preconditioned by `m`. The
    /// product A p is fused with p.Ap, and the x, r updates with r.r, in the fixed chunks
    /// of [`crate::reduce`] (the same bits as separate passes).
    pub fn solve_with<A: RowOperator>(
        &self,
        a: &A,
        b: &[f64],
        x: &mut [f64],
        m: &mut dyn Preconditioner,
    ) -> PcgReport {
        let n = b.len();
        let b_norm = dot(b, b).sqrt();
        if b_norm == 0.0 {
            x.iter_mut().for_each(|v| *v = 0.0);
            return PcgReport {
                iterations: 0,
                relative_residual: 0.0,
                converged: true,
            };
        }
        let mut r = vec![0.0; n];
        r.par_iter_mut()
            .enumerate()
            .with_min_len(CHUNK)
            .for_each(|(i, ri)| *ri = b[i] - a.row_dot(i, x));
        let mut z = vec![0.0; n];
        m.apply(&r, &mut z);
        let mut p = z.clone();
        let mut ap = vec![0.0; n];
        let mut rz = dot(&r, &z);
        let mut res = dot(&r, &r).sqrt() / b_norm;
        let mut it = 0;
        while res > self.tol && it < self.max_iters {
            let pap = product_and_dot(a, &p, &mut ap);
            if pap <= 0.0 || !pap.is_finite() {
                break;
            }
            let alpha = rz / pap;
            let rr = update_and_norm(x, &mut r, &p, &ap, alpha);
            m.apply(&r, &mut z);
            let rz_new = dot(&r, &z);
            let beta = rz_new / rz;
            rz = rz_new;
            p.par_iter_mut()
                .zip(&z)
                .for_each(|(pi, zi)| *pi = zi + beta * *pi);
            res = rr.sqrt() / b_norm;
            it += 1;
        }
        PcgReport {
            iterations: it,
            relative_residual: res,
            converged: res <= self.tol,
        }
    }
}

/// ap = A p; returns p.ap, summed like [`crate::reduce::dot`].
fn product_and_dot<A: RowOperator>(a: &A, p: &[f64], ap: &mut [f64]) -> f64 {
    let partial: Vec<f64> = ap
        .par_chunks_mut(CHUNK)
        .zip(p.par_chunks(CHUNK))
        .enumerate()
        .map(|(c, (out, pc))| {
            for (k, o) in out.iter_mut().enumerate() {
                *o = a.row_dot(c * CHUNK + k, p);
            }
            pc.iter().zip(out.iter()).map(|(x, y)| x * y).sum::<f64>()
        })
        .collect();
    partial.iter().sum()
}

/// x += alpha p, r -= alpha ap; returns r.r, summed like [`crate::reduce::dot`].
fn update_and_norm(x: &mut [f64], r: &mut [f64], p: &[f64], ap: &[f64], alpha: f64) -> f64 {
    let partial: Vec<f64> = x
        .par_chunks_mut(CHUNK)
        .zip(r.par_chunks_mut(CHUNK))
        .zip(p.par_chunks(CHUNK).zip(ap.par_chunks(CHUNK)))
        .map(|((xc, rc), (pc, apc))| {
            for (xi, pi) in xc.iter_mut().zip(pc) {
                *xi += alpha * pi;
            }
            for (ri, api) in rc.iter_mut().zip(apc) {
                *ri -= alpha * api;
            }
            rc.iter().zip(rc.iter()).map(|(p, q)| p * q).sum::<f64>()
        })
        .collect();
    partial.iter().sum()
}
