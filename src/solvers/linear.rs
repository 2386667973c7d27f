//! Linear least squares: one Gauss-Newton step, exact for models whose residuals are
//! affine. The linear system is solved by sparse Cholesky or by warm-started PCG.

use super::{Pcg, PcgReport, SparseCholesky};
use crate::assembler::Assembler;
use crate::error::{Error, Result};
use crate::model::Model;
use crate::sparse::Pattern;
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// How to solve J^T W J dx = -J^T W r.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LinearMethod {
    /// Sparse Cholesky, symbolic factorization reused across solves on the same pattern.
    Cholesky,
    /// Jacobi-preconditioned CG from the current point.
    Pcg { tol: f64, max_iters: usize },
}

impl Default for LinearMethod {
    fn default() -> Self {
        LinearMethod::Cholesky
    }
}

/// Timings and outcome of one linear solve.
#[derive(Debug, Clone, Default, Serialize)]
pub struct LinearSolveReport {
    pub unknowns: usize,
    pub nonzeros: usize,
    pub factor_seconds: f64,
    pub solve_seconds: f64,
    pub pcg: Option<PcgReport>,
}

/// A linear solver that keeps what can be reused between solves (the symbolic
/// factorization, the previous step for warm starts).
#[derive(Default)]
pub struct LinearSolver {
    pub method: LinearMethod,
    pub cholesky: SparseCholesky,
    last_step: Vec<f64>,
}

impl LinearSolver {
    pub fn new(method: LinearMethod) -> Self {
        LinearSolver {
            method,
            ..Default::default()
        }
    }

    /// Solves A dx = rhs. PCG starts from the previous step when sizes match.
    pub fn solve(
        &mut self,
        pattern: &Pattern,
        values: &[f64],
        rhs: &[f64],
    ) -> Result<(Vec<f64>, LinearSolveReport)> {
        let mut report = LinearSolveReport {
            unknowns: pattern.n,
            nonzeros: pattern.nnz(),
            ..Default::default()
        };
        let dx = match self.method {
            LinearMethod::Cholesky => {
                let t = Instant::now();
                self.cholesky.factorize(pattern, values)?;
                report.factor_seconds = t.elapsed().as_secs_f64();
                let t = Instant::now();
                let mut x = rhs.to_vec();
                self.cholesky.solve_in_place(&mut x)?;
                report.solve_seconds = t.elapsed().as_secs_f64();
                x
            }
            LinearMethod::Pcg { tol, max_iters } => {
                let t = Instant::now();
                let mut x = if self.last_step.len() == rhs.len() {
                    self.last_step.clone()
                } else {
                    vec![0.0; rhs.len()]
                };
                let r = Pcg { tol, max_iters }.solve(pattern, values, rhs, &mut x);
                report.solve_seconds = t.elapsed().as_secs_f64();
                report.pcg = Some(r);
                if !r.relative_residual.is_finite() {
                    return Err(Error::solver("pcg", "residual is not finite"));
                }
                x
            }
        };
        self.last_step.clone_from(&dx);
        Ok((dx, report))
    }

    /// Minimizes a model with affine residuals in one step from its current values:
    /// assemble at x, solve J^T W J dx = -J^T W r, x += dx.
    pub fn minimize_linear(
        &mut self,
        model: &mut Model,
        assembler: &mut Assembler,
    ) -> Result<LinearSolveReport> {
        let x = model.vars.values.clone();
        assembler.assemble(model, &x);
        let rhs: Vec<f64> = assembler.gradient().iter().map(|g| -g).collect();
        let (dx, report) = self.solve(assembler.pattern(), assembler.matrix(), &rhs)?;
        assembler.add_step(&mut model.vars.values, &dx);
        Ok(report)
    }
}
