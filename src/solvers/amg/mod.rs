//! Smoothed-aggregation algebraic multigrid (SA-AMG, Vaněk, Mandel & Brezina 1996) as a
//! preconditioner for conjugate gradients.
//!
//! The hierarchy is built from the matrix alone (any SPD matrix on a [`Pattern`]; nothing
//! here knows about images, pixels or terms). Level 0 is A itself; level l+1 is the
//! Galerkin product A_{l+1} = P_l^T A_l P_l. Building one level:
//!
//! 1. **Strength of connection.** j is a strong neighbour of i (i != j) when
//!    |a_ij| >= eps_l sqrt(|a_ii a_jj|), with eps_0 = [`STRENGTH_THRESHOLD`] = 0.08 and
//!    eps_{l+1} = eps_l / 2 (the classic SA choice: coarse operators get denser and their
//!    off-diagonal entries relatively smaller). Given unknown kinds ([`AmgHints::labels`],
//!    e.g. vector components), only unknowns of the same kind are strongly connected, so
//!    aggregates never mix kinds. Weak entries only matter to aggregation; the operators
//!    keep every entry.
//! 2. **Aggregation** (greedy, three passes, in row order so it is deterministic):
//!    (1) a row whose strong neighbours are all still free becomes the root of a new
//!    aggregate {i} + N(i); (2) each row left over joins the pass-1 aggregate of its
//!    strongest aggregated neighbour (largest |a_ij| / sqrt(a_jj)); (3) anything still
//!    free becomes a singleton (after passes 1-2 a defensive no-op: a row skipped in
//!    pass 1 had an aggregated neighbour). Rows with no strong neighbour at all
//!    (isolated, e.g. dominated by their diagonal) stay out of the coarse space: Jacobi
//!    smoothing alone reduces their error, and leaving them out keeps diagonally
//!    dominated matrices coarsening.
//! 3. **Tentative prolongator.** Piecewise constant on aggregates: the near-null-space
//!    candidate B (the constant vector by default) restricted to aggregate J and
//!    normalised, T_iJ = B_i / |B|_J|; the coarse candidate is B_c[J] = |B|_J|, so that
//!    T B_c = B exactly (orthonormal columns, the "QR" of SA).
//! 4. **Prolongator smoothing.** P = (I - omega D^-1 A) T with
//!    omega = (4/3) / rho(D^-1 A) ([`PROLONGATOR_DAMPING`]). The Jacobi step removes the
//!    high-energy part of the piecewise-constant basis functions, which turns aggregation
//!    into an efficient two-grid method for Laplacian-like problems. rho is estimated by
//!    [`POWER_ITERATIONS`] power iterations from a fixed zero-mean pseudo-random start
//!    (a lower bound), scaled by [`POWER_SAFETY`] and capped by the Gershgorin bound
//!    max_i sum_j |a_ij| / a_ii.
//! 5. **Galerkin operator.** A_c = R A P with R = P^T (built in parallel per aggregate,
//!    holding exactly P's values), by Gustavson's row-by-row algorithm on the triple
//!    product with a dense accumulator, then made exactly symmetric ((a_IJ + a_JI) / 2 on
//!    both sides). Every row is computed independently, in parallel, and sorted: the
//!    result does not depend on the thread count.
//!
//! Coarsening stops when a level has at most [`COARSE_SIZE`] rows (or coarsening stalls);
//! that level is factorized by sparse Cholesky ([`crate::solvers::cholesky`]: faer,
//! sequential, AMD ordering). If the factorization fails (a coarse matrix of a singular
//! or nearly singular problem), the diagonal is shifted by a growing relative amount
//! ([`COARSE_SHIFTS`]) and the factorization retried; as a last resort the coarse level
//! is "solved" by Jacobi sweeps (all of it as [`AmgParams`] says).
//! Each of these is a symmetric positive definite coarse solve, so the preconditioner
//! stays valid.
//!
//! **Cycle.** A symmetric V(nu, nu) cycle: nu damped-Jacobi sweeps
//! x += w D^-1 (b - A x), w = (4/3) / rho ([`SMOOTHER_DAMPING`]), from x = 0 (the first
//! is x = w D^-1 b), the coarse correction x += P A_c^-1 R (b - A x), and nu sweeps
//! again. Jacobi is symmetric and so is the coarse solve, so one cycle is a symmetric
//! positive definite linear operator: a valid CG preconditioner.
//!
//! **Precision.** Every matrix the setup builds (P, R, coarse operators) and the cycle's
//! copy of A are stored as `f32` (all arithmetic is `f64`): this halves the memory traffic
//! of the cycle, and since CG multiplies with the exact `f64` matrix, only the
//! preconditioner is perturbed (relatively ~1e-7), not the solution or its accuracy. The
//! coarse operators are computed from the stored `f32` P and R, so the Galerkin relation
//! holds for the operators the cycle uses, up to the final rounding.
//!
//! **Determinism.** Aggregation is sequential; every parallel loop writes per-row
//! results; reductions use fixed chunks ([`crate::reduce`]). Same input, same bits for
//! any number of rayon threads.
//!
//! **Cost** (900x800 harmonic system of `benches/amg.rs`, 1.44M unknowns, 2 cores): setup
//! ~0.4 s, AMG-PCG to 1e-8 in 10 iterations ~0.4 s, against 259 Jacobi-PCG iterations.
//!
//! **Modules**, in the order of the setup: `csr` (matrices, SpMV, parallel row
//! construction), `aggregation` (steps 1-2), `smoother` (D^-1, rho(D^-1 A), damped
//! Jacobi), `prolongation` (steps 3-4, and R = P^T), `galerkin` (step 5),
//! `hierarchy` (the loop over levels), `coarse` (the coarsest solve, by
//! [`crate::solvers::cholesky`]) and `cycle` (the V-cycle).

mod aggregation;
mod coarse;
mod csr;
mod cycle;
mod galerkin;
mod hierarchy;
mod prolongation;
mod smoother;

use super::pcg::{PatternMatrix, Pcg, PcgReport, Preconditioner, RowOperator};
use crate::error::{Error, Result};
use crate::reduce::CHUNK;
use crate::sparse::Pattern;
use coarse::CoarseSolver;
use csr::Csr;
use cycle::{Cycle, CycleState, Work};
use hierarchy::{coarsen, Carried, Level, LevelMatrix};
use rayon::prelude::*;
use std::time::Instant;

/// eps_0 of the strength test |a_ij| >= eps sqrt(|a_ii a_jj|) (Vaněk et al.: 0.08).
pub const STRENGTH_THRESHOLD: f64 = 0.08;
/// Factor applied to eps from one level to the next.
pub const STRENGTH_DECAY: f64 = 0.5;
/// Levels with at most this many rows are solved directly.
pub const COARSE_SIZE: usize = 2000;
/// Upper bound on the number of levels (level 0 included).
pub const MAX_LEVELS: usize = 25;
/// omega rho for the prolongator smoother I - omega D^-1 A (the SA standard 4/3).
pub const PROLONGATOR_DAMPING: f64 = 4.0 / 3.0;
/// w rho for the damped-Jacobi smoother of the cycle (2/3 for a 5-point Laplacian).
pub const SMOOTHER_DAMPING: f64 = 4.0 / 3.0;
/// Jacobi sweeps before and after the coarse correction.
pub const SMOOTHING_SWEEPS: usize = 1;
/// Power iterations estimating rho(D^-1 A).
pub const POWER_ITERATIONS: usize = 4;
/// The power-iteration estimate is a lower bound; it is scaled by this factor (and capped
/// by the Gershgorin bound) so that the Jacobi weights stay well below 2 / rho.
pub const POWER_SAFETY: f64 = 1.1;
/// Coarsening stalls (and stops) when n_coarse > this fraction of n.
pub const MAX_COARSENING_RATIO: f64 = 0.8;
/// Default of [`AmgParams::direct_solve_limit`].
pub const DIRECT_SOLVE_LIMIT: usize = 8 * COARSE_SIZE;
/// Relative diagonal shifts (times the mean diagonal) tried, in order, when the coarse
/// Cholesky fails.
pub const COARSE_SHIFTS: [f64; 4] = [0.0, 1e-10, 1e-6, 1e-2];
/// Default of [`AmgParams::coarse_jacobi_sweeps`].
pub const COARSE_JACOBI_SWEEPS: usize = 30;

/// Setup parameters; [`Default`] gives the constants above.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AmgParams {
    pub strength_threshold: f64,
    pub coarse_size: usize,
    pub max_levels: usize,
    pub smoothing_sweeps: usize,
    pub power_iterations: usize,
    /// omega rho of the prolongator smoother.
    pub prolongator_damping: f64,
    /// w rho of the Jacobi smoother (must stay below 2).
    pub smoother_damping: f64,
    /// A coarsest level with more rows than this (coarsening stalled) is not factorized
    /// but smoothed.
    pub direct_solve_limit: usize,
    /// Jacobi sweeps of the last-resort coarse "solve".
    pub coarse_jacobi_sweeps: usize,
}

impl Default for AmgParams {
    fn default() -> Self {
        AmgParams {
            strength_threshold: STRENGTH_THRESHOLD,
            coarse_size: COARSE_SIZE,
            max_levels: MAX_LEVELS,
            smoothing_sweeps: SMOOTHING_SWEEPS,
            power_iterations: POWER_ITERATIONS,
            prolongator_damping: PROLONGATOR_DAMPING,
            smoother_damping: SMOOTHER_DAMPING,
            direct_solve_limit: DIRECT_SOLVE_LIMIT,
            coarse_jacobi_sweeps: COARSE_JACOBI_SWEEPS,
        }
    }
}

/// What the setup built.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct AmgStats {
    /// Rows per level, finest first (the last one is solved by the coarse solver).
    pub rows: Vec<usize>,
    /// Stored entries per level.
    pub nonzeros: Vec<usize>,
    /// sum of nonzeros over levels / nonzeros of A (memory and work per cycle).
    pub operator_complexity: f64,
    /// "cholesky", "cholesky_shifted" or "jacobi".
    pub coarse_solver: String,
    pub setup_seconds: f64,
    /// Setup time per phase, summed over levels, in order of first use.
    pub phase_seconds: Vec<(String, f64)>,
}

impl AmgStats {
    /// Adds the time since `*since` to `phase` and restarts the clock.
    pub(super) fn lap(&mut self, phase: &str, since: &mut Instant) {
        let dt = since.elapsed().as_secs_f64();
        *since = Instant::now();
        match self.phase_seconds.iter_mut().find(|(p, _)| p == phase) {
            Some((_, t)) => *t += dt,
            None => self.phase_seconds.push((phase.to_string(), dt)),
        }
    }
}

/// Optional knowledge about the unknowns, for [`Amg::with_hints`].
#[derive(Debug, Clone, Copy, Default)]
pub struct AmgHints<'a> {
    /// The near-null-space candidate B (default: the constant vector).
    pub candidate: Option<&'a [f64]>,
    /// A kind per unknown (e.g. which component of a vector field it is): unknowns of
    /// different kinds are never aggregated together, so the piecewise-constant coarse
    /// space holds the constant of every kind separately (two near-null vectors for a
    /// coupled 2-vector field instead of one). Default: one kind.
    pub labels: Option<&'a [u32]>,
}

/// A smoothed-aggregation AMG hierarchy; as a [`Preconditioner`] it applies one V-cycle.
pub struct Amg {
    levels: Vec<Level>,
    state: CycleState,
    sweeps: usize,
    pattern_id: u64,
    fingerprint: u64,
    stats: AmgStats,
}

impl Amg {
    /// Builds the hierarchy of the SPD matrix `values` on `pattern`, with the constant
    /// vector as near-null-space candidate. Fails (no panic) on a non-positive or
    /// non-finite diagonal, e.g. a zero row.
    pub fn new(pattern: &Pattern, values: &[f64], params: &AmgParams) -> Result<Self> {
        Self::with_hints(pattern, values, params, AmgHints::default())
    }

    /// As [`Amg::new`] with knowledge about the unknowns: a near-null-space candidate B
    /// (the vector A should nearly annihilate) and unknown kinds ([`AmgHints`]).
    pub fn with_hints(
        pattern: &Pattern,
        values: &[f64],
        params: &AmgParams,
        hints: AmgHints<'_>,
    ) -> Result<Self> {
        let t0 = Instant::now();
        let carried = Carried::from_hints(hints, pattern.n)?;
        let (fingerprint, finite) = fingerprint(values);
        if !finite {
            return Err(Error::solver("amg", "the matrix has non-finite entries"));
        }
        let a = LevelMatrix::Fine(Csr::from_pattern(pattern, values)?);
        let mut stats = AmgStats::default();
        stats.lap("copy_pattern", &mut t0.clone());
        let (levels, coarsest) = coarsen(a, carried, params, &mut stats)?;
        let mut clock = Instant::now();
        let (coarse, kind) = match coarsest {
            LevelMatrix::Fine(m) => CoarseSolver::new(m, levels.len(), params)?,
            LevelMatrix::Built(m) => CoarseSolver::new(m, levels.len(), params)?,
        };
        stats.lap("coarse_solver", &mut clock);
        stats.coarse_solver = kind.to_string();
        stats.operator_complexity =
            stats.nonzeros.iter().sum::<usize>() as f64 / stats.nonzeros[0].max(1) as f64;
        let sweeps = params.smoothing_sweeps.max(1);
        let work = levels.iter().map(|l| Work::new(l, sweeps)).collect();
        stats.setup_seconds = t0.elapsed().as_secs_f64();
        Ok(Amg {
            levels,
            state: CycleState { coarse, work },
            sweeps,
            pattern_id: pattern.id,
            fingerprint,
            stats,
        })
    }

    pub fn stats(&self) -> &AmgStats {
        &self.stats
    }

    /// Whether this hierarchy was built for this matrix: the same pattern id and the same
    /// values (compared by a 64-bit fingerprint of their bits, so a false match has
    /// probability ~2^-64).
    pub fn is_built_for(&self, pattern: &Pattern, values: &[f64]) -> bool {
        self.pattern_id == pattern.id && self.fingerprint == fingerprint(values).0
    }

    /// Solves A x = b by CG preconditioned with this hierarchy, from the given x. On the
    /// hierarchy's own pattern, CG multiplies with its 32-bit copy of the structure (same
    /// arithmetic, less memory traffic).
    pub fn solve(
        &mut self,
        pcg: &Pcg,
        pattern: &Pattern,
        values: &[f64],
        b: &[f64],
        x: &mut [f64],
    ) -> PcgReport {
        let mut cycle = Cycle {
            levels: &self.levels,
            state: &mut self.state,
            sweeps: self.sweeps,
        };
        match self.levels.first() {
            Some(l) if self.pattern_id == pattern.id && l.a.cols.len() == values.len() => {
                let a = FineMatrix {
                    ptr: &l.a.ptr,
                    cols: &l.a.cols,
                    values,
                };
                pcg.solve_with(&a, b, x, &mut cycle)
            }
            _ => pcg.solve_with(&PatternMatrix { pattern, values }, b, x, &mut cycle),
        }
    }
}

/// The fine matrix for CG: the hierarchy's 32-bit structure with the caller's values.
struct FineMatrix<'a> {
    ptr: &'a [u32],
    cols: &'a [u32],
    values: &'a [f64],
}

impl RowOperator for FineMatrix<'_> {
    #[inline]
    fn row_dot(&self, i: usize, x: &[f64]) -> f64 {
        let r = self.ptr[i] as usize..self.ptr[i + 1] as usize;
        self.cols[r.clone()]
            .iter()
            .zip(&self.values[r])
            .map(|(&j, v)| v * x[j as usize])
            .sum()
    }
}

impl Preconditioner for Amg {
    /// z = M^-1 r: one symmetric V-cycle from zero.
    fn apply(&mut self, r: &[f64], z: &mut [f64]) {
        Cycle {
            levels: &self.levels,
            state: &mut self.state,
            sweeps: self.sweeps,
        }
        .apply(r, z);
    }
}

/// A 64-bit fingerprint of the value bits, hashed in fixed chunks (deterministic), and
/// whether every value is finite (the same pass).
fn fingerprint(values: &[f64]) -> (u64, bool) {
    const K: u64 = 0x9E37_79B9_7F4A_7C15;
    let chunk = |c: &[f64]| {
        let hash = c.iter().fold(0u64, |h, v| {
            (h.rotate_left(5) ^ v.to_bits()).wrapping_mul(K)
        });
        (hash, c.iter().all(|v| v.is_finite()))
    };
    let partial: Vec<(u64, bool)> = values.par_chunks(CHUNK).map(chunk).collect();
    let hash = partial.iter().fold(values.len() as u64, |h, &(p, _)| {
        (h.rotate_left(5) ^ p).wrapping_mul(K)
    });
    (hash, partial.iter().all(|&(_, finite)| finite))
}
