//! The solve on the coarsest level.
//!
//! Sparse Cholesky of A_c + shift mean(diag) I, for the first shift of [`COARSE_SHIFTS`]
//! that factorizes and solves to finite values; when none does (or the level is larger
//! than [`AmgParams::direct_solve_limit`]), a fixed number of damped-Jacobi sweeps from
//! zero. Either is a symmetric positive definite linear map, so the V-cycle stays a valid
//! CG preconditioner.

use super::csr::{Csr, Op, Value, View};
use super::smoother::{
    checked_diagonal, jacobi_start, jacobi_sweep, jacobi_weights, spectral_radius, start_value,
    Diagonal,
};
use super::{AmgParams, COARSE_SHIFTS};
use crate::error::Result;
use crate::solvers::cholesky::SparseCholesky;
use crate::sparse::Pattern;

/// The exact (or last-resort approximate) solve on the coarsest level.
pub(super) enum CoarseSolver {
    /// Boxed: the factorization's bookkeeping is much larger than the Jacobi variant.
    Cholesky(Box<SparseCholesky>),
    Jacobi {
        a: Op,
        smoother: Vec<f64>,
        sweeps: usize,
        tmp: Vec<f64>,
    },
}

impl CoarseSolver {
    /// Sparse Cholesky of A + shift mean(diag) I for the first shift in [`COARSE_SHIFTS`]
    /// that factorizes and gives a finite solve; damped Jacobi (with the smoother settings
    /// of `params`) if none does or the level is too large to factorize.
    pub(super) fn new<T: Value>(
        a: Csr<'_, T>,
        l: usize,
        params: &AmgParams,
    ) -> Result<(Self, &'static str)> {
        let diag = checked_diagonal(a.view(), l)?;
        if a.n_rows() <= params.direct_solve_limit {
            if let Some((factor, shift_index)) = cholesky_with_shifts(a.view(), &diag) {
                let kind = if shift_index == 0 {
                    "cholesky"
                } else {
                    "cholesky_shifted"
                };
                return Ok((CoarseSolver::Cholesky(Box::new(factor)), kind));
            }
        }
        let rho = spectral_radius(a.view(), &diag, params.power_iterations);
        let smoother = jacobi_weights(&diag, params.smoother_damping, rho);
        let tmp = vec![0.0; a.n_rows()];
        Ok((
            CoarseSolver::Jacobi {
                a: Op::new(a),
                smoother,
                sweeps: params.coarse_jacobi_sweeps.max(1),
                tmp,
            },
            "jacobi",
        ))
    }

    /// x = A_c^-1 b (or its Jacobi approximation).
    pub(super) fn solve(&mut self, b: &[f64], x: &mut [f64]) {
        match self {
            CoarseSolver::Cholesky(factor) => {
                x.copy_from_slice(b);
                // A non-finite solution is left in x on purpose: it reaches CG's residual,
                // which reports it; the factorization was checked to solve finitely.
                let _ = factor.solve_in_place(x);
            }
            CoarseSolver::Jacobi {
                a,
                smoother,
                sweeps,
                tmp,
            } => {
                jacobi_start(smoother, b, x);
                for _ in 1..*sweeps {
                    tmp.copy_from_slice(x);
                    jacobi_sweep(a, smoother, b, tmp, x);
                }
            }
        }
    }
}

/// The factorization of A + shift mean(diag) I for the first shift of [`COARSE_SHIFTS`]
/// that factorizes and solves a pseudo-random right-hand side to finite values, with the
/// index of that shift.
fn cholesky_with_shifts<T: Value>(
    a: View<'_, T>,
    diag: &Diagonal,
) -> Option<(SparseCholesky, usize)> {
    let n = a.n_rows();
    let rows: Vec<u32> = a.cols.to_vec();
    let pattern = Pattern::from_symmetric(n, a.ptr.to_vec(), rows)?;
    let values: Vec<f64> = a.vals.iter().map(|v| v.get()).collect();
    // mean(diag) from sqrt(a_ii)^2, as the setup has it (not bitwise a_ii).
    let mean = diag.sqrt.iter().map(|s| s * s).sum::<f64>() / n as f64;
    let mut factor = SparseCholesky::new();
    COARSE_SHIFTS
        .iter()
        .enumerate()
        .find_map(|(k, &shift)| {
            let mut shifted = values.clone();
            if shift > 0.0 {
                pattern
                    .diag
                    .iter()
                    .for_each(|&p| shifted[p] += shift * mean);
            }
            factor.factorize(&pattern, &shifted).ok()?;
            let mut probe: Vec<f64> = (0..n).map(start_value).collect();
            factor.solve_in_place(&mut probe).ok()?;
            Some(k)
        })
        .map(|k| (factor, k))
}
