//! The symmetric V(nu, nu) cycle.
//!
//! On level l, from x = 0: nu damped-Jacobi sweeps (the first is x = S b), the coarse
//! correction x += P A_{l+1}^-1 R (b - A x) (recursively, the coarsest level by
//! [`super::coarse`]), and nu sweeps again. Pre- and post-smoothing are the same Jacobi
//! sweeps and R = P^T, so one cycle is a symmetric positive definite linear operator.

use super::coarse::CoarseSolver;
use super::csr::{Op, ROWS_PER_TASK};
use super::hierarchy::Level;
use super::smoother::{jacobi_start, jacobi_sweep};
use crate::solvers::pcg::Preconditioner;
use rayon::prelude::*;

/// res = b - A x.
fn residual(a: &Op, b: &[f64], x: &[f64], res: &mut [f64]) {
    res.par_iter_mut()
        .enumerate()
        .with_min_len(ROWS_PER_TASK)
        .for_each(|(i, r)| *r = b[i] - a.row_dot(i, x));
}

/// x += P e.
fn add_correction(p: &Op, e: &[f64], x: &mut [f64]) {
    x.par_iter_mut()
        .enumerate()
        .with_min_len(ROWS_PER_TASK)
        .for_each(|(i, xi)| *xi += p.row_dot(i, e));
}

/// Per-level vectors of the cycle.
#[derive(Default)]
pub(super) struct Work {
    pub(super) residual: Vec<f64>,
    /// Smoothed iterates (ping-pong pair; `xb` is empty for one sweep).
    pub(super) xa: Vec<f64>,
    pub(super) xb: Vec<f64>,
    pub(super) coarse_b: Vec<f64>,
    pub(super) coarse_x: Vec<f64>,
}

/// What a cycle writes: the coarse solver's scratch and the per-level vectors.
pub(super) struct CycleState {
    pub(super) coarse: CoarseSolver,
    pub(super) work: Vec<Work>,
}

/// The hierarchy (read) and its cycle state (written), as a preconditioner.
pub(super) struct Cycle<'a> {
    pub(super) levels: &'a [Level],
    pub(super) state: &'a mut CycleState,
    pub(super) sweeps: usize,
}

impl Cycle<'_> {
    /// One V-cycle on level l for A_l x = b from x = 0; writes x.
    pub(super) fn run(&mut self, l: usize, b: &[f64], x: &mut [f64]) {
        if l == self.levels.len() {
            self.state.coarse.solve(b, x);
            return;
        }
        let mut w = std::mem::take(&mut self.state.work[l]);
        let (level, nu) = (&self.levels[l], self.sweeps);
        // Pre-smoothing from zero: the first sweep is x = S b.
        jacobi_start(&level.smoother, b, &mut w.xa);
        for _ in 1..nu {
            jacobi_sweep(&level.a, &level.smoother, b, &w.xa, &mut w.xb);
            std::mem::swap(&mut w.xa, &mut w.xb);
        }
        // Coarse-grid correction x += P A_c^-1 R (b - A x).
        residual(&level.a, b, &w.xa, &mut w.residual);
        level.r.spmv(&w.residual, &mut w.coarse_b);
        self.run(l + 1, &w.coarse_b, &mut w.coarse_x);
        add_correction(&level.p, &w.coarse_x, &mut w.xa);
        // Post-smoothing; the last sweep writes the output.
        for _ in 1..nu {
            jacobi_sweep(&level.a, &level.smoother, b, &w.xa, &mut w.xb);
            std::mem::swap(&mut w.xa, &mut w.xb);
        }
        jacobi_sweep(&level.a, &level.smoother, b, &w.xa, x);
        self.state.work[l] = w;
    }
}

impl Preconditioner for Cycle<'_> {
    fn apply(&mut self, r: &[f64], z: &mut [f64]) {
        self.run(0, r, z);
    }
}

impl Work {
    pub(super) fn new(level: &Level, sweeps: usize) -> Self {
        let (n, nc) = (level.a.n_rows(), level.r.n_rows());
        let xb = if sweeps > 1 { vec![0.0; n] } else { Vec::new() };
        Work {
            residual: vec![0.0; n],
            xa: vec![0.0; n],
            xb,
            coarse_b: vec![0.0; nc],
            coarse_x: vec![0.0; nc],
        }
    }
}
