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
//! that level is factorized by sparse Cholesky (faer, sequential, AMD ordering). If the
//! factorization fails (a coarse matrix of a singular or nearly singular problem), the
//! diagonal is shifted by a growing relative amount ([`COARSE_SHIFTS`]) and the
//! factorization retried; as a last resort the coarse level is "solved" by Jacobi sweeps.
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

use super::pcg::{PatternMatrix, Pcg, PcgReport, Preconditioner, RowOperator};
use crate::error::{Error, Result};
use crate::reduce::CHUNK;
use crate::sparse::Pattern;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, LltRef, SymbolicCholesky, SymmetricOrdering,
};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use faer::{Conj, MatMut, Par, Side};
use rayon::prelude::*;
use std::borrow::Cow;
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
/// A stalled level larger than this is not factorized but smoothed.
pub const DIRECT_SOLVE_LIMIT: usize = 8 * COARSE_SIZE;
/// Relative diagonal shifts (times the mean diagonal) tried, in order, when the coarse
/// Cholesky fails.
pub const COARSE_SHIFTS: [f64; 4] = [0.0, 1e-10, 1e-6, 1e-2];
/// Jacobi sweeps of the last-resort coarse "solve".
pub const COARSE_JACOBI_SWEEPS: usize = 30;

/// No aggregate / empty marker.
const NONE: u32 = u32::MAX;
/// Rows per parallel task in row loops.
const ROWS_PER_TASK: usize = 2048;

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
    fn lap(&mut self, phase: &str, since: &mut Instant) {
        let dt = since.elapsed().as_secs_f64();
        *since = Instant::now();
        match self.phase_seconds.iter_mut().find(|(p, _)| p == phase) {
            Some((_, t)) => *t += dt,
            None => self.phase_seconds.push((phase.to_string(), dt)),
        }
    }
}

// ---------------------------------------------------------------------------------------
// Matrices: `Csr` (for the setup) and `Op` (for the cycle).

/// Stored matrix values: f64 for the caller's matrix, f32 for everything the setup builds
/// (arithmetic is always f64).
trait Value: Copy + Send + Sync + 'static {
    fn get(self) -> f64;
    fn of(v: f64) -> Self;
    /// The values as an f32 vector (moved when they already are f32).
    fn into_f32(v: Cow<'_, [Self]>) -> Vec<f32>;
}

impl Value for f64 {
    #[inline]
    fn get(self) -> f64 {
        self
    }
    #[inline]
    fn of(v: f64) -> Self {
        v
    }
    fn into_f32(v: Cow<'_, [f64]>) -> Vec<f32> {
        v.par_iter()
            .with_min_len(1 << 16)
            .map(|&x| x as f32)
            .collect()
    }
}

impl Value for f32 {
    #[inline]
    fn get(self) -> f64 {
        self as f64
    }
    #[inline]
    fn of(v: f64) -> Self {
        v as f32
    }
    fn into_f32(v: Cow<'_, [f32]>) -> Vec<f32> {
        v.into_owned()
    }
}

/// A sparse matrix by rows with 32-bit column indices, rows sorted; for the symmetric
/// operators also the matrix by columns. Level 0 borrows the pattern's row pointers and
/// diagonal positions and the caller's values.
#[derive(Debug, Clone)]
struct Csr<'a, T: Value = f32> {
    n_cols: usize,
    ptr: Cow<'a, [usize]>,
    cols: Vec<u32>,
    vals: Cow<'a, [T]>,
    diag_pos: Option<&'a [usize]>,
}

impl<'a> Csr<'a, f64> {
    /// Level 0: the pattern with 32-bit indices, the values borrowed.
    fn from_pattern(pattern: &'a Pattern, values: &'a [f64]) -> Result<Self> {
        if pattern.n >= NONE as usize
            || pattern.nnz() >= NONE as usize
            || values.len() != pattern.nnz()
        {
            return Err(Error::solver(
                "amg",
                "matrix too large for 32-bit indices or values do not match the pattern",
            ));
        }
        let cols = pattern
            .row_idx
            .par_iter()
            .with_min_len(1 << 16)
            .map(|&r| r as u32)
            .collect();
        let ptr = Cow::Borrowed(&pattern.col_ptr[..]);
        Ok(Csr {
            n_cols: pattern.n,
            ptr,
            cols,
            vals: Cow::Borrowed(values),
            diag_pos: Some(&pattern.diag),
        })
    }
}

impl<T: Value> Csr<'_, T> {
    /// Plain slices of the matrix, for the setup loops.
    fn view(&self) -> View<'_, T> {
        View {
            n_cols: self.n_cols,
            ptr: &self.ptr,
            cols: &self.cols,
            vals: &self.vals,
            diag_pos: self.diag_pos,
        }
    }

    fn n_rows(&self) -> usize {
        self.ptr.len() - 1
    }

    fn nnz(&self) -> usize {
        self.cols.len()
    }
}

/// A borrowed [`Csr`].
#[derive(Clone, Copy)]
struct View<'a, T> {
    n_cols: usize,
    ptr: &'a [usize],
    cols: &'a [u32],
    vals: &'a [T],
    diag_pos: Option<&'a [usize]>,
}

impl<'a, T: Value> View<'a, T> {
    fn n_rows(&self) -> usize {
        self.ptr.len() - 1
    }

    fn nnz(&self) -> usize {
        self.cols.len()
    }

    #[inline]
    fn row(&self, i: usize) -> (&'a [u32], &'a [T]) {
        let r = self.ptr[i]..self.ptr[i + 1];
        (&self.cols[r.clone()], &self.vals[r])
    }

    #[inline]
    fn row_dot(&self, i: usize, x: &[f64]) -> f64 {
        let (c, v) = self.row(i);
        c.iter().zip(v).map(|(&j, a)| a.get() * x[j as usize]).sum()
    }

    /// Position of entry (i, j), if stored.
    #[inline]
    fn find(&self, i: usize, j: u32) -> Option<usize> {
        let (c, _) = self.row(i);
        c.binary_search(&j).ok().map(|q| self.ptr[i] + q)
    }

    /// a_ii (0 if not stored).
    #[inline]
    fn diagonal(&self, i: usize) -> f64 {
        match self.diag_pos {
            Some(d) => self.vals[d[i]].get(),
            None => self.find(i, i as u32).map_or(0.0, |q| self.vals[q].get()),
        }
    }

    /// The transpose by a sequential counting sort (rows of the result come out sorted).
    fn transpose(&self) -> Csr<'static, T> {
        let mut ptr = vec![0usize; self.n_cols + 1];
        for &c in self.cols {
            ptr[c as usize + 1] += 1;
        }
        for k in 0..self.n_cols {
            ptr[k + 1] += ptr[k];
        }
        let mut fill = ptr[..self.n_cols].to_vec();
        let mut cols = vec![0u32; self.nnz()];
        let mut vals = vec![T::of(0.0); self.nnz()];
        for i in 0..self.n_rows() {
            let (c, v) = self.row(i);
            for (&j, &a) in c.iter().zip(v) {
                let p = &mut fill[j as usize];
                cols[*p] = i as u32;
                vals[*p] = a;
                *p += 1;
            }
        }
        Csr {
            n_cols: self.n_rows(),
            ptr: Cow::Owned(ptr),
            cols,
            vals: Cow::Owned(vals),
            diag_pos: None,
        }
    }

    /// An owned f32 copy (for a stalled level 0).
    fn to_f32(self) -> Csr<'static, f32> {
        let vals = self
            .vals
            .par_iter()
            .with_min_len(1 << 16)
            .map(|v| v.get() as f32)
            .collect::<Vec<_>>();
        Csr {
            n_cols: self.n_cols,
            ptr: Cow::Owned(self.ptr.to_vec()),
            cols: self.cols.to_vec(),
            vals: Cow::Owned(vals),
            diag_pos: None,
        }
    }
}

/// A cycle operator: u32 row pointers and columns, f32 values, f64 arithmetic.
struct Op {
    ptr: Vec<u32>,
    cols: Vec<u32>,
    vals: Vec<f32>,
}

impl Op {
    /// The cycle form of a setup matrix: 32-bit row pointers, f32 values (moved if they
    /// already are), the same column indices.
    fn new<T: Value>(m: Csr<'_, T>) -> Self {
        let ptr = m
            .ptr
            .par_iter()
            .with_min_len(1 << 16)
            .map(|&p| p as u32)
            .collect();
        Op {
            ptr,
            cols: m.cols,
            vals: T::into_f32(m.vals),
        }
    }

    fn n_rows(&self) -> usize {
        self.ptr.len() - 1
    }

    #[inline]
    fn row_dot(&self, i: usize, x: &[f64]) -> f64 {
        let r = self.ptr[i] as usize..self.ptr[i + 1] as usize;
        self.cols[r.clone()]
            .iter()
            .zip(&self.vals[r])
            .map(|(&j, &a)| a as f64 * x[j as usize])
            .sum()
    }

    /// y = A x.
    fn spmv(&self, x: &[f64], y: &mut [f64]) {
        y.par_iter_mut()
            .enumerate()
            .with_min_len(ROWS_PER_TASK)
            .for_each(|(i, yi)| *yi = self.row_dot(i, x));
    }
}

// ---------------------------------------------------------------------------------------
// Parallel, deterministic construction of sparse rows.

/// Rows computed by one task of [`build_rows`]: row lengths and entries.
struct RowBlock<T> {
    lens: Vec<usize>,
    cols: Vec<u32>,
    vals: Vec<T>,
}

/// Builds a matrix row by row in parallel. `row(scratch, i, cols, vals)` appends row i's
/// entries and leaves `scratch` as it found it, so every row depends on its inputs only and
/// the result is the same for any number of threads. `per_row` sizes the buffers.
fn build_rows<T, S, I, F>(
    n_rows: usize,
    n_cols: usize,
    per_row: usize,
    init: I,
    row: F,
) -> Csr<'static, T>
where
    T: Value,
    S: Send,
    I: Fn() -> S + Sync + Send,
    F: Fn(&mut S, usize, &mut Vec<u32>, &mut Vec<T>) + Sync + Send,
{
    let n_tasks = n_rows.div_ceil(ROWS_PER_TASK);
    let blocks: Vec<RowBlock<T>> = (0..n_tasks)
        .into_par_iter()
        .map_init(init, |scratch, t| {
            let rows = t * ROWS_PER_TASK..((t + 1) * ROWS_PER_TASK).min(n_rows);
            let cap = rows.len() * per_row;
            let mut block = RowBlock {
                lens: Vec::with_capacity(rows.len()),
                cols: Vec::with_capacity(cap),
                vals: Vec::with_capacity(cap),
            };
            for i in rows {
                let before = block.cols.len();
                row(scratch, i, &mut block.cols, &mut block.vals);
                block.lens.push(block.cols.len() - before);
            }
            block
        })
        .collect();
    concatenate(n_cols, blocks)
}

/// Stacks row blocks into one matrix, copying them in parallel.
fn concatenate<T: Value>(n_cols: usize, blocks: Vec<RowBlock<T>>) -> Csr<'static, T> {
    let n_rows: usize = blocks.iter().map(|b| b.lens.len()).sum();
    let nnz: usize = blocks.iter().map(|b| b.cols.len()).sum();
    let (mut ptr_out, mut cols_out, mut vals_out) = (
        vec![0usize; n_rows + 1],
        vec![0u32; nnz],
        vec![T::of(0.0); nnz],
    );
    let (mut ptr, mut cols, mut vals) = (&mut ptr_out[1..], &mut cols_out[..], &mut vals_out[..]);
    let mut jobs = Vec::with_capacity(blocks.len());
    let mut base = 0;
    for b in &blocks {
        let (p, rest_p) = std::mem::take(&mut ptr).split_at_mut(b.lens.len());
        let (c, rest_c) = std::mem::take(&mut cols).split_at_mut(b.cols.len());
        let (v, rest_v) = std::mem::take(&mut vals).split_at_mut(b.cols.len());
        (ptr, cols, vals) = (rest_p, rest_c, rest_v);
        jobs.push((b, base, p, c, v));
        base += b.cols.len();
    }
    jobs.into_par_iter().for_each(|(b, base, p, c, v)| {
        let mut end = base;
        for (pi, l) in p.iter_mut().zip(&b.lens) {
            end += l;
            *pi = end;
        }
        c.copy_from_slice(&b.cols);
        v.copy_from_slice(&b.vals);
    });
    Csr {
        n_cols,
        ptr: Cow::Owned(ptr_out),
        cols: cols_out,
        vals: Cow::Owned(vals_out),
        diag_pos: None,
    }
}

/// A sparse row accumulator: dense values over the columns (NaN = untouched, so one load
/// both tests and accumulates) and the list of touched columns.
struct RowAccumulator {
    value: Vec<f64>,
    cols: Vec<u32>,
}

impl RowAccumulator {
    fn new(n_cols: usize) -> Self {
        RowAccumulator {
            value: vec![f64::NAN; n_cols],
            cols: Vec::new(),
        }
    }

    #[inline]
    fn add(&mut self, j: u32, v: f64) {
        let slot = &mut self.value[j as usize];
        if slot.is_nan() {
            // First touch (or a sum that overflowed to NaN: the column is listed twice,
            // and `flush` removes the duplicate).
            *slot = v;
            self.cols.push(j);
        } else {
            *slot += v;
        }
    }

    /// Appends the row, columns sorted, and resets the accumulator.
    fn flush<V: Value>(&mut self, cols: &mut Vec<u32>, vals: &mut Vec<V>) {
        self.cols.sort_unstable();
        self.cols.dedup();
        for &j in &self.cols {
            let slot = &mut self.value[j as usize];
            cols.push(j);
            vals.push(V::of(*slot));
            *slot = f64::NAN;
        }
        self.cols.clear();
    }
}

// ---------------------------------------------------------------------------------------
// Setup steps.

/// 1 / a_ii and sqrt(a_ii).
struct Diagonal {
    inv: Vec<f64>,
    sqrt: Vec<f64>,
}

/// The diagonal, after checking that every diagonal entry is positive and every entry of
/// the row finite (else an error naming the first bad row: a zero row, typically).
fn checked_diagonal<T: Value>(a: View<'_, T>, level: usize) -> Result<Diagonal> {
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

/// Marks the strong entries: j != i of the same label with a_ij != 0 and
/// |a_ij| >= eps sqrt(a_ii a_jj).
fn strength<T: Value>(a: View<'_, T>, sqrt_diag: &[f64], eps: f64, labels: &[u32]) -> Vec<bool> {
    let n = a.n_rows();
    let mut strong = vec![false; a.nnz()];
    // One slice of entries per task of ROWS_PER_TASK rows.
    let mut tasks = Vec::with_capacity(n.div_ceil(ROWS_PER_TASK));
    let mut rest = &mut strong[..];
    for first in (0..n).step_by(ROWS_PER_TASK) {
        let last = (first + ROWS_PER_TASK).min(n);
        let (head, tail) = std::mem::take(&mut rest).split_at_mut(a.ptr[last] - a.ptr[first]);
        tasks.push((first..last, head));
        rest = tail;
    }
    tasks.into_par_iter().for_each(|(rows, out)| {
        let base = a.ptr[rows.start];
        for i in rows {
            let bound = eps * sqrt_diag[i];
            for q in a.ptr[i]..a.ptr[i + 1] {
                let (j, m) = (a.cols[q] as usize, a.vals[q].get().abs());
                out[q - base] =
                    j != i && m != 0.0 && m >= bound * sqrt_diag[j] && labels[i] == labels[j];
            }
        }
    });
    strong
}

/// Greedy aggregation (module doc, step 2). Returns the aggregate of every row ([`NONE`]
/// for isolated rows) and the number of aggregates.
fn aggregate<T: Value>(a: View<'_, T>, strong: &[bool], sqrt_diag: &[f64]) -> (Vec<u32>, usize) {
    let graph = StrengthGraph { a, strong };
    let (mut agg, isolated, mut n_agg) = aggregate_roots(&graph);
    attach_leftovers(&graph, sqrt_diag, &isolated, &mut agg);
    // Pass 3: singletons for whatever is left (defensive, see module doc).
    for i in 0..agg.len() {
        if agg[i] == NONE && !isolated[i] {
            agg[i] = n_agg;
            n_agg += 1;
        }
    }
    (agg, n_agg as usize)
}

/// The strong entries of a matrix.
struct StrengthGraph<'a, T> {
    a: View<'a, T>,
    strong: &'a [bool],
}

impl<T: Value> StrengthGraph<'_, T> {
    /// Strong neighbours of row i, as (column, position).
    fn neighbours(&self, i: usize) -> impl Iterator<Item = (usize, usize)> + '_ {
        (self.a.ptr[i]..self.a.ptr[i + 1])
            .filter(|&q| self.strong[q])
            .map(|q| (self.a.cols[q] as usize, q))
    }
}

/// Pass 1: every row whose strong neighbourhood is entirely free becomes the root of the
/// aggregate {i} + N(i). Returns the aggregates, the isolated rows and their count.
fn aggregate_roots<T: Value>(g: &StrengthGraph<'_, T>) -> (Vec<u32>, Vec<bool>, u32) {
    let n = g.a.n_rows();
    let (mut agg, mut isolated, mut n_agg) = (vec![NONE; n], vec![false; n], 0u32);
    for i in 0..n {
        if agg[i] != NONE {
            continue;
        }
        let mut any = false;
        let free = g.neighbours(i).all(|(j, _)| {
            any = true;
            agg[j] == NONE
        });
        if !any {
            isolated[i] = true;
        } else if free {
            agg[i] = n_agg;
            g.neighbours(i).for_each(|(j, _)| agg[j] = n_agg);
            n_agg += 1;
        }
    }
    (agg, isolated, n_agg)
}

/// Pass 2: leftovers join the pass-1 aggregate they are most strongly connected to,
/// measured by |a_ij| / sqrt(a_jj).
fn attach_leftovers<T: Value>(
    g: &StrengthGraph<'_, T>,
    sqrt_diag: &[f64],
    isolated: &[bool],
    agg: &mut [u32],
) {
    let pass1 = agg.to_vec();
    for i in 0..agg.len() {
        if agg[i] != NONE || isolated[i] {
            continue;
        }
        let mut best: Option<(u32, f64)> = None;
        for (j, q) in g.neighbours(i).filter(|&(j, _)| pass1[j] != NONE) {
            let m = g.a.vals[q].get().abs() / sqrt_diag[j];
            if best.is_none_or(|(_, bm)| m > bm) {
                best = Some((pass1[j], m));
            }
        }
        if let Some((g, _)) = best {
            agg[i] = g;
        }
    }
}

/// Tentative prolongator values t_i = B_i / |B|_agg(i)| and the coarse candidate |B|_J|.
fn tentative(agg: &[u32], n_agg: usize, candidate: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let mut norm2 = vec![0.0; n_agg];
    let mut size = vec![0usize; n_agg];
    for (i, &g) in agg.iter().enumerate() {
        if g != NONE {
            norm2[g as usize] += candidate[i] * candidate[i];
            size[g as usize] += 1;
        }
    }
    // A candidate vanishing on a whole aggregate falls back to the constant there.
    let coarse: Vec<f64> = norm2
        .iter()
        .zip(&size)
        .map(|(&s, &k)| if s > 0.0 { s.sqrt() } else { (k as f64).sqrt() })
        .collect();
    let t = agg
        .par_iter()
        .enumerate()
        .with_min_len(ROWS_PER_TASK)
        .map(|(i, &g)| match g {
            NONE => 0.0,
            g if norm2[g as usize] > 0.0 => candidate[i] / coarse[g as usize],
            g => 1.0 / coarse[g as usize],
        })
        .collect();
    (t, coarse)
}

/// P = (I - omega D^-1 A) T: row i is t_i e_agg(i) - (omega / a_ii) sum_k a_ik t_k e_agg(k).
fn smoothed_prolongator<T: Value>(
    a: View<'_, T>,
    inv_diag: &[f64],
    agg: &[u32],
    t: &[f64],
    n_agg: usize,
    omega: f64,
) -> Csr<'static> {
    let per_row = a.nnz().div_ceil(a.n_rows().max(1)) + 1;
    build_rows(
        a.n_rows(),
        n_agg,
        per_row,
        || RowAccumulator::new(n_agg),
        |acc, i, cols, vals| {
            if agg[i] != NONE {
                acc.add(agg[i], t[i]);
            }
            let scale = omega * inv_diag[i];
            let (c, v) = a.row(i);
            for (&k, &aik) in c.iter().zip(v) {
                let g = agg[k as usize];
                if g != NONE {
                    acc.add(g, -scale * aik.get() * t[k as usize]);
                }
            }
            acc.flush(cols, vals);
        },
    )
}

/// The rows of every aggregate, ascending: aggregate g holds
/// `members[member_ptr[g]..member_ptr[g + 1]]` (a counting sort of `agg`).
fn aggregate_members(agg: &[u32], n_agg: usize) -> (Vec<usize>, Vec<u32>) {
    let mut member_ptr = vec![0usize; n_agg + 1];
    for &g in agg.iter().filter(|&&g| g != NONE) {
        member_ptr[g as usize + 1] += 1;
    }
    for g in 0..n_agg {
        member_ptr[g + 1] += member_ptr[g];
    }
    let mut fill = member_ptr[..n_agg].to_vec();
    let mut members = vec![0u32; member_ptr[n_agg]];
    for (i, &g) in agg.iter().enumerate().filter(|(_, &g)| g != NONE) {
        members[fill[g as usize]] = i as u32;
        fill[g as usize] += 1;
    }
    (member_ptr, members)
}

/// R = P^T, in parallel over the aggregates. Row J of R can only hold the members of
/// aggregate J and their neighbours in A (A is structurally symmetric); each candidate's
/// value is looked up in P, so R holds exactly P's values. Falls back to the sequential
/// transpose if the structure assumption fails.
fn restriction<T: Value>(p: View<'_, f32>, a: View<'_, T>, agg: &[u32]) -> Csr<'static> {
    let n_agg = p.n_cols;
    let (member_ptr, members) = aggregate_members(agg, n_agg);
    let n = p.n_rows();
    let per_row = p.nnz().div_ceil(n_agg.max(1));
    let init = || (vec![false; n], Vec::<u32>::new());
    let r = build_rows(n_agg, n, per_row, init, |(seen, cand), g, cols, vals| {
        for &m in &members[member_ptr[g]..member_ptr[g + 1]] {
            for &k in a.row(m as usize).0 {
                if !seen[k as usize] {
                    seen[k as usize] = true;
                    cand.push(k);
                }
            }
        }
        cand.sort_unstable();
        for &k in cand.iter() {
            seen[k as usize] = false;
            if let Some(q) = p.find(k as usize, g as u32) {
                cols.push(k);
                vals.push(p.vals[q]);
            }
        }
        cand.clear();
    });
    if r.nnz() == p.nnz() {
        r
    } else {
        p.transpose()
    }
}

/// The Galerkin product R A P, row by row (Gustavson's algorithm on the triple product):
/// row I of the result is sum_{i in R_I} r_Ii sum_{k in A_i} a_ik (row k of P).
fn galerkin<T: Value>(r: View<'_, f32>, a: View<'_, T>, p: View<'_, f32>) -> Csr<'static, f64> {
    let per_row = 4 * p.nnz().div_ceil(p.n_rows().max(1)) * a.nnz().div_ceil(a.n_rows().max(1));
    build_rows(
        r.n_rows(),
        p.n_cols,
        per_row,
        || RowAccumulator::new(p.n_cols),
        |acc, row, cols, vals| {
            let (rc, rv) = r.row(row);
            for (&i, &ri) in rc.iter().zip(rv) {
                let (ac, av) = a.row(i as usize);
                for (&k, &aik) in ac.iter().zip(av) {
                    let w = ri.get() * aik.get();
                    let (pc, pv) = p.row(k as usize);
                    for (&j, &pkj) in pc.iter().zip(pv) {
                        acc.add(j, w * pkj.get());
                    }
                }
            }
            acc.flush(cols, vals);
        },
    )
}

/// Makes a structurally symmetric matrix exactly symmetric and rounds it to f32: both
/// a_IJ and a_JI become (a_IJ + a_JI) / 2 (floating-point addition commutes, so the two
/// agree bit for bit).
fn symmetrize(m: Csr<'static, f64>) -> Csr<'static> {
    let view = m.view();
    let vals: Vec<f32> = (0..m.n_rows())
        .into_par_iter()
        .with_min_len(ROWS_PER_TASK / 4)
        .flat_map_iter(|i| {
            let (c, v) = view.row(i);
            let m = view;
            c.iter()
                .zip(v)
                .map(move |(&j, &x)| match m.find(j as usize, i as u32) {
                    Some(q) => (0.5 * (x + m.vals[q])) as f32,
                    None => x as f32,
                })
        })
        .collect();
    Csr {
        n_cols: m.n_cols,
        ptr: m.ptr,
        cols: m.cols,
        vals: Cow::Owned(vals),
        diag_pos: None,
    }
}

/// A deterministic pseudo-random number in [-1, 1) for index i (splitmix64). Zero mean,
/// so the power iteration does not start inside the (constant) near-null space.
fn start_value(i: usize) -> f64 {
    let mut z = (i as u64).wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    2.0 * ((z >> 11) as f64 / (1u64 << 53) as f64) - 1.0
}

/// Estimates rho(D^-1 A) by power iteration v <- D^-1 A v with the Rayleigh quotient
/// v^T A v / v^T D v (a lower bound), scaled by [`POWER_SAFETY`] and capped by the
/// Gershgorin bound max_i sum_j |a_ij| / a_ii (the row-sum norm of D^-1 A).
fn spectral_radius<T: Value>(a: View<'_, T>, diag: &Diagonal, iterations: usize) -> f64 {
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
fn jacobi_weights(diag: &Diagonal, damping: f64, rho: f64) -> Vec<f64> {
    let w = damping / rho;
    diag.inv
        .par_iter()
        .with_min_len(ROWS_PER_TASK)
        .map(|d| w * d)
        .collect()
}

/// One level of the hierarchy: its operator, smoother and transfer operators.
struct Level {
    a: Op,
    /// Damped-Jacobi weight w / a_ii, per row.
    smoother: Vec<f64>,
    p: Op,
    r: Op,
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

/// Per-unknown data carried from level to level: the candidate and the labels.
struct Carried<'a> {
    candidate: Cow<'a, [f64]>,
    labels: Cow<'a, [u32]>,
}

/// What [`build_level`] gives back.
enum Coarsened {
    /// The level, the coarse operator and what the coarse unknowns carry.
    Built(Box<Level>, Csr<'static>, Carried<'static>),
    /// Coarsening stalled: the operator, to be solved as the coarsest level.
    Stalled(Csr<'static>),
}

/// The operator of the level being coarsened: the caller's f64 matrix (level 0) or one
/// the setup built.
enum LevelMatrix<'a> {
    Fine(Csr<'a, f64>),
    Built(Csr<'static>),
}

impl LevelMatrix<'_> {
    fn shape(&self) -> (usize, usize) {
        match self {
            LevelMatrix::Fine(m) => (m.n_rows(), m.nnz()),
            LevelMatrix::Built(m) => (m.n_rows(), m.nnz()),
        }
    }
}

/// Builds level `l` from its operator and what its unknowns carry.
fn build_level<T: Value>(
    a: Csr<'_, T>,
    carried: &Carried,
    eps: f64,
    params: &AmgParams,
    stats: &mut AmgStats,
) -> Result<Coarsened> {
    let l = stats.rows.len() - 1;
    let mut clock = Instant::now();
    let v = a.view();
    let diag = checked_diagonal(v, l)?;
    stats.lap("diagonal", &mut clock);
    let strong = strength(v, &diag.sqrt, eps, &carried.labels);
    let (agg, n_agg) = aggregate(v, &strong, &diag.sqrt);
    drop(strong);
    stats.lap("aggregation", &mut clock);
    if n_agg == 0 || n_agg as f64 > MAX_COARSENING_RATIO * a.n_rows() as f64 {
        return Ok(Coarsened::Stalled(v.to_f32()));
    }
    let rho = spectral_radius(v, &diag, params.power_iterations);
    stats.lap("spectral_radius", &mut clock);
    let (t, coarse_candidate) = tentative(&agg, n_agg, &carried.candidate);
    let mut coarse_labels = vec![0u32; n_agg];
    for (&g, &label) in agg
        .iter()
        .zip(carried.labels.iter())
        .filter(|(&g, _)| g != NONE)
    {
        coarse_labels[g as usize] = label; // aggregates are label-pure (see `strength`)
    }
    let coarse_carried = Carried {
        candidate: Cow::Owned(coarse_candidate),
        labels: Cow::Owned(coarse_labels),
    };
    let p = smoothed_prolongator(
        v,
        &diag.inv,
        &agg,
        &t,
        n_agg,
        params.prolongator_damping / rho,
    );
    stats.lap("prolongator", &mut clock);
    let r = restriction(p.view(), v, &agg);
    stats.lap("restriction", &mut clock);
    let coarse = galerkin(r.view(), v, p.view());
    stats.lap("galerkin", &mut clock);
    let coarse = symmetrize(coarse);
    stats.lap("symmetrize", &mut clock);
    let smoother = jacobi_weights(&diag, params.smoother_damping, rho);
    let level = Level {
        a: Op::new(a),
        smoother,
        p: Op::new(p),
        r: Op::new(r),
    };
    stats.lap("cycle_operators", &mut clock);
    Ok(Coarsened::Built(Box::new(level), coarse, coarse_carried))
}

// ---------------------------------------------------------------------------------------
// Coarse solver.

/// The exact (or last-resort approximate) solve on the coarsest level.
enum CoarseSolver {
    Cholesky {
        symbolic: SymbolicCholesky<usize>,
        l_values: Vec<f64>,
        buffer: MemBuffer,
    },
    Jacobi {
        a: Op,
        smoother: Vec<f64>,
        tmp: Vec<f64>,
    },
}

impl CoarseSolver {
    /// Sparse Cholesky of A + shift mean(diag) I for the first shift in [`COARSE_SHIFTS`]
    /// that factorizes and gives a finite solve; damped Jacobi if none does.
    fn new<T: Value>(a: Csr<'_, T>, l: usize) -> Result<(Self, &'static str)> {
        let diag = checked_diagonal(a.view(), l)?;
        if a.n_rows() <= DIRECT_SOLVE_LIMIT {
            for (k, &shift) in COARSE_SHIFTS.iter().enumerate() {
                if let Some(s) = Self::try_cholesky(a.view(), &diag, shift) {
                    return Ok((
                        s,
                        if k == 0 {
                            "cholesky"
                        } else {
                            "cholesky_shifted"
                        },
                    ));
                }
            }
        }
        let smoother = jacobi_weights(
            &diag,
            SMOOTHER_DAMPING,
            spectral_radius(a.view(), &diag, POWER_ITERATIONS),
        );
        let tmp = vec![0.0; a.n_rows()];
        Ok((
            CoarseSolver::Jacobi {
                a: Op::new(a),
                smoother,
                tmp,
            },
            "jacobi",
        ))
    }

    fn try_cholesky<T: Value>(a: View<'_, T>, diag: &Diagonal, shift: f64) -> Option<Self> {
        let n = a.n_rows();
        let rows: Vec<usize> = a.cols.iter().map(|&c| c as usize).collect();
        let mut vals: Vec<f64> = a.vals.iter().map(|v| v.get()).collect();
        if shift > 0.0 {
            let mean = diag.sqrt.iter().map(|s| s * s).sum::<f64>() / n as f64;
            for i in 0..n {
                vals[a.find(i, i as u32)?] += shift * mean;
            }
        }
        let structure = SymbolicSparseColMatRef::new_checked(n, n, a.ptr, None, &rows);
        let symbolic = factorize_symbolic_cholesky(
            structure,
            Side::Upper,
            SymmetricOrdering::Amd,
            Default::default(),
        )
        .ok()?;
        let mut l_values = vec![0.0; symbolic.len_val()];
        let req = symbolic.factorize_numeric_llt_scratch::<f64>(Par::Seq, Default::default());
        let mut buffer = MemBuffer::try_new(req).ok()?;
        let mat = SparseColMatRef::new(structure, &vals);
        symbolic
            .factorize_numeric_llt(
                &mut l_values,
                mat,
                Side::Upper,
                Default::default(),
                Par::Seq,
                MemStack::new(&mut buffer),
                Default::default(),
            )
            .ok()?;
        let buffer =
            MemBuffer::try_new(symbolic.solve_in_place_scratch::<f64>(1, Par::Seq)).ok()?;
        let mut solver = CoarseSolver::Cholesky {
            symbolic,
            l_values,
            buffer,
        };
        let b: Vec<f64> = (0..n).map(start_value).collect();
        let mut x = vec![0.0; n];
        solver.solve(&b, &mut x);
        x.iter().all(|v| v.is_finite()).then_some(solver)
    }

    fn solve(&mut self, b: &[f64], x: &mut [f64]) {
        match self {
            CoarseSolver::Cholesky {
                symbolic,
                l_values,
                buffer,
            } => {
                x.copy_from_slice(b);
                let n = x.len();
                LltRef::new(symbolic, l_values).solve_in_place_with_conj(
                    Conj::No,
                    MatMut::from_column_major_slice_mut(x, n, 1),
                    Par::Seq,
                    MemStack::new(buffer),
                );
            }
            CoarseSolver::Jacobi { a, smoother, tmp } => {
                jacobi_start(smoother, b, x);
                for _ in 1..COARSE_JACOBI_SWEEPS {
                    tmp.copy_from_slice(x);
                    jacobi_sweep(a, smoother, b, tmp, x);
                }
            }
        }
    }
}

// ---------------------------------------------------------------------------------------
// Smoothing kernels and the cycle. S is the diagonal of Jacobi weights w / a_ii.

/// The first sweep from zero: out = S b.
fn jacobi_start(s: &[f64], b: &[f64], out: &mut [f64]) {
    out.par_iter_mut()
        .zip(b.par_iter().zip(s))
        .with_min_len(ROWS_PER_TASK)
        .for_each(|(o, (bi, si))| *o = si * bi);
}

/// One sweep: out = x + S (b - A x).
fn jacobi_sweep(a: &Op, s: &[f64], b: &[f64], x: &[f64], out: &mut [f64]) {
    out.par_iter_mut()
        .enumerate()
        .with_min_len(ROWS_PER_TASK)
        .for_each(|(i, o)| *o = x[i] + s[i] * (b[i] - a.row_dot(i, x)));
}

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
struct Work {
    residual: Vec<f64>,
    /// Smoothed iterates (ping-pong pair; `xb` is empty for one sweep).
    xa: Vec<f64>,
    xb: Vec<f64>,
    coarse_b: Vec<f64>,
    coarse_x: Vec<f64>,
}

impl Carried<'_> {
    /// Level 0: the hints, or the constant candidate and a single kind.
    fn from_hints(hints: AmgHints<'_>, n: usize) -> Result<Carried<'_>> {
        if hints.candidate.is_some_and(|c| c.len() != n)
            || hints.labels.is_some_and(|l| l.len() != n)
        {
            return Err(Error::solver(
                "amg",
                "candidate or labels length differs from the matrix size",
            ));
        }
        Ok(Carried {
            candidate: hints
                .candidate
                .map_or_else(|| Cow::Owned(vec![1.0; n]), Cow::Borrowed),
            labels: hints
                .labels
                .map_or_else(|| Cow::Owned(vec![0; n]), Cow::Borrowed),
        })
    }
}

/// Builds levels until the operator is small enough (or coarsening stalls, or the level
/// budget is spent); returns them with the coarsest operator. Records rows and nonzeros
/// of every level, the coarsest included.
fn coarsen<'a>(
    mut a: LevelMatrix<'a>,
    mut carried: Carried<'_>,
    params: &AmgParams,
    stats: &mut AmgStats,
) -> Result<(Vec<Level>, LevelMatrix<'a>)> {
    let mut levels = Vec::new();
    let mut eps = params.strength_threshold;
    while a.shape().0 > params.coarse_size && levels.len() + 1 < params.max_levels {
        let (rows, nnz) = a.shape();
        stats.rows.push(rows);
        stats.nonzeros.push(nnz);
        let built = match a {
            LevelMatrix::Fine(m) => build_level(m, &carried, eps, params, stats)?,
            LevelMatrix::Built(m) => build_level(m, &carried, eps, params, stats)?,
        };
        match built {
            Coarsened::Built(level, coarse, coarse_carried) => {
                levels.push(*level);
                (a, carried) = (LevelMatrix::Built(coarse), coarse_carried);
                eps *= STRENGTH_DECAY;
            }
            Coarsened::Stalled(same) => {
                stats.rows.pop();
                stats.nonzeros.pop();
                a = LevelMatrix::Built(same);
                break;
            }
        }
    }
    let (rows, nnz) = a.shape();
    stats.rows.push(rows);
    stats.nonzeros.push(nnz);
    Ok((levels, a))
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

/// What a cycle writes: the coarse solver's scratch and the per-level vectors.
struct CycleState {
    coarse: CoarseSolver,
    work: Vec<Work>,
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
            LevelMatrix::Fine(m) => CoarseSolver::new(m, levels.len())?,
            LevelMatrix::Built(m) => CoarseSolver::new(m, levels.len())?,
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

/// The hierarchy (read) and its cycle state (written), as a preconditioner.
struct Cycle<'a> {
    levels: &'a [Level],
    state: &'a mut CycleState,
    sweeps: usize,
}

impl Cycle<'_> {
    /// One V-cycle on level l for A_l x = b from x = 0; writes x.
    fn run(&mut self, l: usize, b: &[f64], x: &mut [f64]) {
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
    fn new(level: &Level, sweeps: usize) -> Self {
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
