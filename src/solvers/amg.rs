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
//!    off-diagonal entries relatively smaller). Weak entries are ignored by the aggregation
//!    only; the operators keep every entry.
//! 2. **Aggregation** (greedy, three passes, in row order so it is deterministic):
//!    (1) a row whose strong neighbours are all still free becomes the root of a new
//!    aggregate {i} + N(i); (2) each row left over joins the pass-1 aggregate of its
//!    strongest aggregated neighbour; (3) anything still free becomes a singleton (after
//!    passes 1-2 this can only be a defensive no-op). Rows with no strong neighbour at all
//!    (isolated, e.g. dominated by their diagonal) stay out of the coarse space: Jacobi
//!    smoothing alone reduces their error, and leaving them out keeps coarsening going on
//!    diagonally dominated matrices.
//! 3. **Tentative prolongator.** Piecewise constant on aggregates: the near-null-space
//!    candidate B (the constant vector by default) restricted to aggregate J and
//!    normalised, T_iJ = B_i / |B|_J|; the coarse candidate is B_c[J] = |B|_J|, so that
//!    T B_c = B exactly (orthonormal columns, the "QR" of SA).
//! 4. **Prolongator smoothing.** P = (I - omega D^-1 A) T with omega = (4/3) / rho(D^-1 A)
//!    ([`PROLONGATOR_DAMPING`]); rho is estimated by [`POWER_ITERATIONS`] power iterations
//!    from a fixed pseudo-random start (capped by the Gershgorin bound). The Jacobi step
//!    damps the high-energy part of the piecewise-constant basis functions, which is what
//!    turns aggregation into an optimal two-grid method for Laplacian-like problems.
//! 5. **Galerkin operator.** A_c = R (A P) with R = P^T, two sparse products by
//!    Gustavson's row-by-row algorithm with a dense marker. Every row is computed
//!    independently, in parallel, and sorted: the result does not depend on threads.
//!
//! Coarsening stops when a level has fewer than [`COARSE_SIZE`] rows (or coarsening
//! stalls); that level is factorized by sparse Cholesky (faer, sequential, AMD ordering).
//! If the factorization fails (a coarse matrix of a singular or nearly singular problem),
//! the diagonal is shifted by a growing relative amount and the factorization retried;
//! as a last resort the coarse level is "solved" by Jacobi sweeps. All of these keep the
//! coarse solve symmetric positive definite, so the preconditioner stays valid.
//!
//! **Cycle.** A symmetric V(nu, nu) cycle: nu damped-Jacobi sweeps
//! x += w D^-1 (b - A x), w = (4/3) / rho ([`SMOOTHER_DAMPING`]), before the coarse
//! correction x += P A_c^-1 P^T (b - A x) and the same nu sweeps after. Jacobi is a
//! symmetric smoother and the coarse solve is symmetric, so the cycle is a symmetric
//! positive definite linear operator: a valid CG preconditioner.
//!
//! **Determinism.** Aggregation is sequential; every parallel loop writes per-row
//! results; reductions go through [`crate::reduce`]. Same input, same bits for any
//! number of rayon threads.

use super::pcg::{Pcg, PcgReport, Preconditioner};
use crate::error::{Error, Result};
use crate::reduce::CHUNK;
use crate::sparse::Pattern;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::sparse::linalg::cholesky::{factorize_symbolic_cholesky, LltRef, SymbolicCholesky, SymmetricOrdering};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use faer::{Conj, MatMut, Par, Side};
use rayon::prelude::*;
use std::time::Instant;

/// eps_0 of the strength test |a_ij| >= eps sqrt(|a_ii a_jj|) (Vaněk et al.: 0.08).
pub const STRENGTH_THRESHOLD: f64 = 0.08;
/// Factor applied to eps from one level to the next.
pub const STRENGTH_DECAY: f64 = 0.5;
/// Levels with fewer rows than this are solved directly.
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
pub const POWER_ITERATIONS: usize = 8;
/// Coarsening stalls (and stops) when n_coarse > this fraction of n.
pub const MAX_COARSENING_RATIO: f64 = 0.8;
/// A stalled level larger than this is not factorized but smoothed.
pub const DIRECT_SOLVE_LIMIT: usize = 8 * COARSE_SIZE;
/// Relative diagonal shifts tried, in order, when the coarse Cholesky fails.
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
}

impl Default for AmgParams {
    fn default() -> Self {
        AmgParams {
            strength_threshold: STRENGTH_THRESHOLD,
            coarse_size: COARSE_SIZE,
            max_levels: MAX_LEVELS,
            smoothing_sweeps: SMOOTHING_SWEEPS,
            power_iterations: POWER_ITERATIONS,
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
}

// ---------------------------------------------------------------------------------------
// Compressed sparse rows with 32-bit column indices.

/// A sparse matrix by rows (for the symmetric operators also by columns).
#[derive(Debug, Clone, Default)]
struct Csr {
    n_cols: usize,
    ptr: Vec<usize>,
    cols: Vec<u32>,
    vals: Vec<f64>,
}

impl Csr {
    fn n_rows(&self) -> usize {
        self.ptr.len() - 1
    }

    fn nnz(&self) -> usize {
        self.cols.len()
    }

    #[inline]
    fn row(&self, i: usize) -> (&[u32], &[f64]) {
        let r = self.ptr[i]..self.ptr[i + 1];
        (&self.cols[r.clone()], &self.vals[r])
    }

    #[inline]
    fn row_dot(&self, i: usize, x: &[f64]) -> f64 {
        let (c, v) = self.row(i);
        c.iter().zip(v).map(|(&j, a)| a * x[j as usize]).sum()
    }

    /// Level 0: a copy of the pattern's values with 32-bit indices.
    fn from_pattern(pattern: &Pattern, values: &[f64]) -> Result<Csr> {
        if pattern.n >= NONE as usize || values.len() != pattern.nnz() {
            return Err(Error::solver("amg", "matrix too large or values do not match the pattern"));
        }
        let cols = pattern.row_idx.par_iter().with_min_len(1 << 16).map(|&r| r as u32).collect();
        let vals = values.par_iter().with_min_len(1 << 16).copied().collect();
        let ptr = pattern.col_ptr.par_iter().with_min_len(1 << 16).copied().collect();
        Ok(Csr { n_cols: pattern.n, ptr, cols, vals })
    }

    /// Diagonal entries (0 where a row stores none; rows are sorted).
    fn diagonal(&self) -> Vec<f64> {
        (0..self.n_rows())
            .into_par_iter()
            .with_min_len(ROWS_PER_TASK)
            .map(|i| {
                let (c, v) = self.row(i);
                c.binary_search(&(i as u32)).map_or(0.0, |p| v[p])
            })
            .collect()
    }

    /// y = A x.
    fn spmv(&self, x: &[f64], y: &mut [f64]) {
        y.par_iter_mut().enumerate().with_min_len(ROWS_PER_TASK).for_each(|(i, yi)| *yi = self.row_dot(i, x));
    }

    /// y += A x.
    fn spmv_add(&self, x: &[f64], y: &mut [f64]) {
        y.par_iter_mut().enumerate().with_min_len(ROWS_PER_TASK).for_each(|(i, yi)| *yi += self.row_dot(i, x));
    }

    /// r = b - A x.
    fn residual(&self, b: &[f64], x: &[f64], r: &mut [f64]) {
        r.par_iter_mut().enumerate().with_min_len(ROWS_PER_TASK).for_each(|(i, ri)| *ri = b[i] - self.row_dot(i, x));
    }

    /// The transpose, by a counting sort over columns (rows of the result come out sorted).
    fn transpose(&self) -> Csr {
        let mut ptr = vec![0usize; self.n_cols + 1];
        for &c in &self.cols {
            ptr[c as usize + 1] += 1;
        }
        for k in 0..self.n_cols {
            ptr[k + 1] += ptr[k];
        }
        let mut fill = ptr[..self.n_cols].to_vec();
        let mut cols = vec![0u32; self.nnz()];
        let mut vals = vec![0.0; self.nnz()];
        for i in 0..self.n_rows() {
            let (c, v) = self.row(i);
            for (&j, &a) in c.iter().zip(v) {
                let p = &mut fill[j as usize];
                cols[*p] = i as u32;
                vals[*p] = a;
                *p += 1;
            }
        }
        Csr { n_cols: self.n_rows(), ptr, cols, vals }
    }
}

/// Rows computed by one task of [`build_rows`]: row lengths and entries.
struct RowBlock {
    lens: Vec<usize>,
    cols: Vec<u32>,
    vals: Vec<f64>,
}

/// Builds a matrix row by row in parallel. `row(scratch, i, cols, vals)` appends row i's
/// entries and leaves `scratch` as it found it, so every row depends on its inputs only and
/// the result is the same for any number of threads.
fn build_rows<S, I, F>(n_rows: usize, n_cols: usize, init: I, row: F) -> Csr
where
    S: Send,
    I: Fn() -> S + Sync + Send,
    F: Fn(&mut S, usize, &mut Vec<u32>, &mut Vec<f64>) + Sync + Send,
{
    let n_tasks = n_rows.div_ceil(ROWS_PER_TASK);
    let blocks: Vec<RowBlock> = (0..n_tasks)
        .into_par_iter()
        .map_init(init, |scratch, t| {
            let rows = t * ROWS_PER_TASK..((t + 1) * ROWS_PER_TASK).min(n_rows);
            let mut block = RowBlock { lens: Vec::with_capacity(rows.len()), cols: Vec::new(), vals: Vec::new() };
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
fn concatenate(n_cols: usize, blocks: Vec<RowBlock>) -> Csr {
    let n_rows: usize = blocks.iter().map(|b| b.lens.len()).sum();
    let nnz: usize = blocks.iter().map(|b| b.cols.len()).sum();
    let mut out = Csr { n_cols, ptr: vec![0; n_rows + 1], cols: vec![0; nnz], vals: vec![0.0; nnz] };
    let (mut ptr, mut cols, mut vals) = (&mut out.ptr[1..], &mut out.cols[..], &mut out.vals[..]);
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
    out
}

/// A sparse row accumulator: a dense marker over the columns plus the touched entries.
struct RowAccumulator {
    slot: Vec<u32>,
    entries: Vec<(u32, f64)>,
}

impl RowAccumulator {
    fn new(n_cols: usize) -> Self {
        RowAccumulator { slot: vec![NONE; n_cols], entries: Vec::new() }
    }

    #[inline]
    fn add(&mut self, j: u32, v: f64) {
        let s = &mut self.slot[j as usize];
        if *s == NONE {
            *s = self.entries.len() as u32;
            self.entries.push((j, v));
        } else {
            self.entries[*s as usize].1 += v;
        }
    }

    /// Appends the row, columns sorted, and resets the marker.
    fn flush(&mut self, cols: &mut Vec<u32>, vals: &mut Vec<f64>) {
        self.entries.sort_unstable_by_key(|e| e.0);
        for &(j, v) in &self.entries {
            self.slot[j as usize] = NONE;
            cols.push(j);
            vals.push(v);
        }
        self.entries.clear();
    }
}

/// The Galerkin product R A P, row by row (Gustavson's algorithm on the triple product):
/// row I of the result is sum_{i in R_I} r_Ii sum_{k in A_i} a_ik (row k of P).
fn galerkin(r: &Csr, a: &Csr, p: &Csr) -> Csr {
    build_rows(r.n_rows(), p.n_cols, || RowAccumulator::new(p.n_cols), |acc, row, cols, vals| {
        let (rc, rv) = r.row(row);
        for (&i, &ri) in rc.iter().zip(rv) {
            let (ac, av) = a.row(i as usize);
            for (&k, &aik) in ac.iter().zip(av) {
                let w = ri * aik;
                let (pc, pv) = p.row(k as usize);
                for (&j, &pkj) in pc.iter().zip(pv) {
                    acc.add(j, w * pkj);
                }
            }
        }
        acc.flush(cols, vals);
    })
}

// ---------------------------------------------------------------------------------------
// Setup steps.

/// 1 / a_ii and sqrt(a_ii), after checking that every diagonal entry is positive and
/// every entry finite.
struct Diagonal {
    inv: Vec<f64>,
    sqrt: Vec<f64>,
}

fn checked_diagonal(a: &Csr, level: usize) -> Result<Diagonal> {
    let d = a.diagonal();
    if let Some(i) = d.par_iter().position_first(|v| !(v.is_finite() && *v > 0.0)) {
        let what = if level == 0 { "the matrix" } else { "a coarse matrix" };
        return Err(Error::solver(
            "amg",
            format!("row {i} of {what} (level {level}) has diagonal {}: zero row or not positive definite", d[i]),
        ));
    }
    if a.vals.par_iter().with_min_len(1 << 14).any(|v| !v.is_finite()) {
        return Err(Error::solver("amg", format!("level {level} has non-finite entries")));
    }
    let inv = d.par_iter().with_min_len(ROWS_PER_TASK).map(|v| 1.0 / v).collect();
    let sqrt = d.par_iter().with_min_len(ROWS_PER_TASK).map(|v| v.sqrt()).collect();
    Ok(Diagonal { inv, sqrt })
}

/// Strong neighbours of row i: j != i with |a_ij| >= eps sqrt(a_ii a_jj), as (j, |a_ij|).
#[inline]
fn strong_neighbours<'a>(a: &'a Csr, sqrt_diag: &'a [f64], eps: f64, i: usize) -> impl Iterator<Item = (usize, f64)> + 'a {
    let (c, v) = a.row(i);
    let bound = eps * sqrt_diag[i];
    c.iter().zip(v).filter_map(move |(&j, &aij)| {
        let (j, m) = (j as usize, aij.abs());
        (j != i && m != 0.0 && m >= bound * sqrt_diag[j]).then_some((j, m))
    })
}

/// Greedy aggregation (module doc, step 2). Returns the aggregate of every row ([`NONE`]
/// for isolated rows) and the number of aggregates.
fn aggregate(a: &Csr, sqrt_diag: &[f64], eps: f64) -> (Vec<u32>, usize) {
    let n = a.n_rows();
    let mut agg = vec![NONE; n];
    let mut isolated = vec![false; n];
    let mut n_agg = 0u32;
    // Pass 1: roots whose whole strong neighbourhood is free.
    for i in 0..n {
        if agg[i] != NONE {
            continue;
        }
        let mut neighbours = strong_neighbours(a, sqrt_diag, eps, i).peekable();
        if neighbours.peek().is_none() {
            isolated[i] = true;
            continue;
        }
        if neighbours.all(|(j, _)| agg[j] == NONE) {
            agg[i] = n_agg;
            for (j, _) in strong_neighbours(a, sqrt_diag, eps, i) {
                agg[j] = n_agg;
            }
            n_agg += 1;
        }
    }
    // Pass 2: leftovers join the pass-1 aggregate they are most strongly connected to.
    let pass1 = agg.clone();
    for i in 0..n {
        if agg[i] != NONE || isolated[i] {
            continue;
        }
        let best = strong_neighbours(a, sqrt_diag, eps, i)
            .filter(|&(j, _)| pass1[j] != NONE)
            .fold(None, |best: Option<(usize, f64)>, (j, m)| match best {
                Some((_, bm)) if bm >= m / sqrt_diag[j] => best,
                _ => Some((j, m / sqrt_diag[j])),
            });
        if let Some((j, _)) = best {
            agg[i] = pass1[j];
        }
    }
    // Pass 3: singletons for whatever is left (defensive, see module doc).
    for i in 0..n {
        if agg[i] == NONE && !isolated[i] {
            agg[i] = n_agg;
            n_agg += 1;
        }
    }
    (agg, n_agg as usize)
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
    let coarse: Vec<f64> = norm2.iter().map(|s| s.sqrt()).collect();
    let t = agg
        .iter()
        .enumerate()
        .map(|(i, &g)| match g {
            NONE => 0.0,
            g if coarse[g as usize] > 0.0 => candidate[i] / coarse[g as usize],
            g => 1.0 / (size[g as usize] as f64).sqrt(), // candidate vanishes on the aggregate
        })
        .collect();
    let coarse = coarse.iter().zip(&size).map(|(&c, &s)| if c > 0.0 { c } else { (s as f64).sqrt() }).collect();
    (t, coarse)
}

/// P = (I - omega D^-1 A) T: row i is t_i e_agg(i) - (omega / a_ii) sum_k a_ik t_k e_agg(k).
fn smoothed_prolongator(a: &Csr, inv_diag: &[f64], agg: &[u32], t: &[f64], n_agg: usize, omega: f64) -> Csr {
    build_rows(a.n_rows(), n_agg, Vec::<(u32, f64)>::new, |row, i, cols, vals| {
        let mut add = |j: u32, v: f64| match row.iter_mut().find(|e| e.0 == j) {
            Some(e) => e.1 += v,
            None => row.push((j, v)),
        };
        if agg[i] != NONE {
            add(agg[i], t[i]);
        }
        let scale = omega * inv_diag[i];
        let (c, v) = a.row(i);
        for (&k, &aik) in c.iter().zip(v) {
            let g = agg[k as usize];
            if g != NONE {
                add(g, -scale * aik * t[k as usize]);
            }
        }
        row.sort_unstable_by_key(|e| e.0);
        for &(j, v) in row.iter() {
            cols.push(j);
            vals.push(v);
        }
        row.clear();
    })
}

/// A deterministic pseudo-random number in [0.5, 1.5) for index i (splitmix64).
fn start_value(i: usize) -> f64 {
    let mut z = (i as u64).wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    0.5 + (z >> 11) as f64 / (1u64 << 53) as f64
}

/// Estimates rho(D^-1 A) by power iteration v <- D^-1 A v, with the Rayleigh quotient
/// v^T A v / v^T D v (a lower bound that converges faster than the norm ratio), capped by
/// the Gershgorin bound max_i sum_j |a_ij| / sqrt(a_ii a_jj) of D^-1/2 A D^-1/2.
fn spectral_radius(a: &Csr, diag: &Diagonal, iterations: usize) -> f64 {
    let n = a.n_rows();
    let gershgorin = (0..n)
        .into_par_iter()
        .with_min_len(ROWS_PER_TASK)
        .map(|i| {
            let (c, v) = a.row(i);
            c.iter().zip(v).map(|(&j, aij)| aij.abs() / diag.sqrt[j as usize]).sum::<f64>() / diag.sqrt[i]
        })
        .reduce(|| 0.0, f64::max);
    let mut v: Vec<f64> = (0..n).into_par_iter().with_min_len(ROWS_PER_TASK).map(start_value).collect();
    let mut av = vec![0.0; n];
    let mut rho = 0.0;
    for _ in 0..iterations {
        let [vav, vdv, avav] = power_step(a, &diag.sqrt, &v, &mut av);
        if !(vdv > 0.0 && vav.is_finite() && avav > 0.0) {
            break;
        }
        rho = vav / vdv;
        let scale = 1.0 / avav.sqrt();
        v.par_iter_mut()
            .zip(av.par_iter().zip(&diag.inv))
            .with_min_len(ROWS_PER_TASK)
            .for_each(|(vi, (a, d))| *vi = a * d * scale);
    }
    if rho > 0.0 && rho.is_finite() {
        rho.min(gershgorin)
    } else {
        gershgorin
    }
}

/// av = A v together with v.av, v.Dv and av.av, in fixed chunks of rows (deterministic).
fn power_step(a: &Csr, sqrt_diag: &[f64], v: &[f64], av: &mut [f64]) -> [f64; 3] {
    let partial: Vec<[f64; 3]> = av
        .par_chunks_mut(CHUNK)
        .enumerate()
        .map(|(c, out)| {
            let mut s = [0.0; 3];
            for (k, o) in out.iter_mut().enumerate() {
                let i = c * CHUNK + k;
                *o = a.row_dot(i, v);
                let dv = sqrt_diag[i] * v[i];
                s[0] += v[i] * *o;
                s[1] += dv * dv;
                s[2] += *o * *o;
            }
            s
        })
        .collect();
    partial.iter().fold([0.0; 3], |t, s| [t[0] + s[0], t[1] + s[1], t[2] + s[2]])
}

/// Damped-Jacobi weights w / a_ii with w = [`SMOOTHER_DAMPING`] / rho(D^-1 A).
fn jacobi_weights(diag: &Diagonal, rho: f64) -> Vec<f64> {
    let w = SMOOTHER_DAMPING / rho;
    diag.inv.par_iter().with_min_len(ROWS_PER_TASK).map(|d| w * d).collect()
}

/// One level of the hierarchy: its operator, smoother and transfer operators.
struct Level {
    a: Csr,
    /// Damped-Jacobi weight w / a_ii, per row.
    smoother: Vec<f64>,
    p: Csr,
    r: Csr,
}

/// Builds level `l` from its operator and candidate; returns it with the coarse operator
/// and the coarse candidate, or gives the operator back when coarsening stalls.
fn build_level(a: Csr, candidate: &[f64], eps: f64, params: &AmgParams, l: usize) -> Result<std::result::Result<(Level, Csr, Vec<f64>), Csr>> {
    let tr = std::env::var_os("AMG_TRACE").is_some();
    let mut t = Instant::now();
    let mut lap = |name: &str| { if tr { eprintln!("  L{l} {name}: {:.1} ms", t.elapsed().as_secs_f64()*1e3); } t = Instant::now(); };
    let diag = checked_diagonal(&a, l)?;
    lap("diag");
    let (agg, n_agg) = aggregate(&a, &diag.sqrt, eps);
    lap("aggregate");
    if n_agg == 0 || n_agg as f64 > MAX_COARSENING_RATIO * a.n_rows() as f64 {
        return Ok(Err(a));
    }
    let rho = spectral_radius(&a, &diag, params.power_iterations);
    lap("rho");
    let (t_vals, coarse_candidate) = tentative(&agg, n_agg, candidate);
    lap("tentative");
    let p = smoothed_prolongator(&a, &diag.inv, &agg, &t_vals, n_agg, PROLONGATOR_DAMPING / rho);
    lap("smooth P");
    let r = p.transpose();
    lap("transpose");
    let coarse = galerkin(&r, &a, &p);
    lap("RAP");
    if tr { eprintln!("  L{l} rho {rho:.4} nnzP {}", p.nnz()); }
    let smoother = jacobi_weights(&diag, rho);
    Ok(Ok((Level { a, smoother, p, r }, coarse, coarse_candidate)))
}

// ---------------------------------------------------------------------------------------
// Coarse solver.

/// The exact (or last-resort approximate) solve on the coarsest level.
enum CoarseSolver {
    Cholesky { symbolic: SymbolicCholesky<usize>, l_values: Vec<f64>, buffer: MemBuffer },
    Jacobi { a: Csr, smoother: Vec<f64>, tmp: Vec<f64> },
}

impl CoarseSolver {
    /// Sparse Cholesky of A + shift * mean(diag) I for the first shift in [`COARSE_SHIFTS`]
    /// that factorizes and gives a finite solve; damped Jacobi if none does.
    fn new(a: Csr, l: usize) -> Result<(Self, &'static str)> {
        let diag = checked_diagonal(&a, l)?;
        if a.n_rows() <= DIRECT_SOLVE_LIMIT {
            for (k, &shift) in COARSE_SHIFTS.iter().enumerate() {
                if let Some(s) = Self::try_cholesky(&a, shift) {
                    return Ok((s, if k == 0 { "cholesky" } else { "cholesky_shifted" }));
                }
            }
        }
        let smoother = jacobi_weights(&diag, spectral_radius(&a, &diag, POWER_ITERATIONS));
        let tmp = vec![0.0; a.n_rows()];
        Ok((CoarseSolver::Jacobi { a, smoother, tmp }, "jacobi"))
    }

    fn try_cholesky(a: &Csr, shift: f64) -> Option<Self> {
        let n = a.n_rows();
        let rows: Vec<usize> = a.cols.iter().map(|&c| c as usize).collect();
        let mut vals = a.vals.clone();
        if shift > 0.0 {
            let mean = a.diagonal().iter().sum::<f64>() / n as f64;
            for i in 0..n {
                let (c, _) = a.row(i);
                let p = a.ptr[i] + c.iter().position(|&j| j as usize == i)?;
                vals[p] += shift * mean;
            }
        }
        let structure = SymbolicSparseColMatRef::new_checked(n, n, &a.ptr, None, &rows);
        let symbolic = factorize_symbolic_cholesky(structure, Side::Upper, SymmetricOrdering::Amd, Default::default()).ok()?;
        let mut l_values = vec![0.0; symbolic.len_val()];
        let req = symbolic.factorize_numeric_llt_scratch::<f64>(Par::Seq, Default::default());
        let mut buffer = MemBuffer::try_new(req).ok()?;
        let mat = SparseColMatRef::new(structure, &vals);
        symbolic
            .factorize_numeric_llt(&mut l_values, mat, Side::Upper, Default::default(), Par::Seq, MemStack::new(&mut buffer), Default::default())
            .ok()?;
        let buffer = MemBuffer::try_new(symbolic.solve_in_place_scratch::<f64>(1, Par::Seq)).ok()?;
        let mut solver = CoarseSolver::Cholesky { symbolic, l_values, buffer };
        let b: Vec<f64> = (0..n).map(start_value).collect();
        let mut x = vec![0.0; n];
        solver.solve(&b, &mut x);
        x.iter().all(|v| v.is_finite()).then_some(solver)
    }

    fn solve(&mut self, b: &[f64], x: &mut [f64]) {
        match self {
            CoarseSolver::Cholesky { symbolic, l_values, buffer } => {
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
                jacobi_from_zero(smoother, b, x);
                for _ in 1..COARSE_JACOBI_SWEEPS {
                    jacobi_sweep(a, smoother, b, x, tmp);
                }
            }
        }
    }
}

// ---------------------------------------------------------------------------------------
// Smoothing and the cycle.

/// First Jacobi sweep from x = 0: x = w D^-1 b.
fn jacobi_from_zero(smoother: &[f64], b: &[f64], x: &mut [f64]) {
    x.par_iter_mut().zip(b.par_iter().zip(smoother)).with_min_len(ROWS_PER_TASK).for_each(|(xi, (bi, s))| *xi = s * bi);
}

/// One damped-Jacobi sweep x += w D^-1 (b - A x) (`tmp` holds the correction).
fn jacobi_sweep(a: &Csr, smoother: &[f64], b: &[f64], x: &mut [f64], tmp: &mut [f64]) {
    tmp.par_iter_mut()
        .enumerate()
        .with_min_len(ROWS_PER_TASK)
        .for_each(|(i, t)| *t = smoother[i] * (b[i] - a.row_dot(i, x)));
    x.par_iter_mut().zip(tmp.par_iter()).with_min_len(ROWS_PER_TASK).for_each(|(xi, t)| *xi += t);
}

/// Per-level vectors of the cycle: fine residual and correction, coarse right-hand side
/// and solution.
struct Work {
    residual: Vec<f64>,
    coarse_b: Vec<f64>,
    coarse_x: Vec<f64>,
}

/// A smoothed-aggregation AMG hierarchy; as a [`Preconditioner`] it applies one V-cycle.
pub struct Amg {
    levels: Vec<Level>,
    coarse: CoarseSolver,
    work: Vec<Work>,
    sweeps: usize,
    pattern_id: u64,
    stats: AmgStats,
}

impl Amg {
    /// Builds the hierarchy of the SPD matrix `values` on `pattern`, with the constant
    /// vector as near-null-space candidate. Fails (no panic) on a non-positive or
    /// non-finite diagonal, e.g. a zero row.
    pub fn new(pattern: &Pattern, values: &[f64], params: &AmgParams) -> Result<Self> {
        Self::with_candidate(pattern, values, params, &vec![1.0; pattern.n])
    }

    /// As [`Amg::new`] with a given near-null-space candidate B (the vectors A should
    /// nearly annihilate, e.g. a rotating field for a connection Laplacian).
    pub fn with_candidate(pattern: &Pattern, values: &[f64], params: &AmgParams, candidate: &[f64]) -> Result<Self> {
        let t0 = Instant::now();
        if candidate.len() != pattern.n {
            return Err(Error::solver("amg", "candidate length differs from the matrix size"));
        }
        let mut a = Csr::from_pattern(pattern, values)?;
        let mut candidate = candidate.to_vec();
        let mut levels = Vec::new();
        let mut eps = params.strength_threshold;
        while a.n_rows() > params.coarse_size && levels.len() + 1 < params.max_levels {
            match build_level(a, &candidate, eps, params, levels.len())? {
                Ok((level, coarse, coarse_candidate)) => {
                    levels.push(level);
                    (a, candidate) = (coarse, coarse_candidate);
                    eps *= STRENGTH_DECAY;
                }
                Err(stalled) => {
                    a = stalled;
                    break;
                }
            }
        }
        let mut stats = AmgStats::default();
        for level in &levels {
            stats.rows.push(level.a.n_rows());
            stats.nonzeros.push(level.a.nnz());
        }
        stats.rows.push(a.n_rows());
        stats.nonzeros.push(a.nnz());
        let (coarse, kind) = CoarseSolver::new(a, levels.len())?;
        stats.coarse_solver = kind.to_string();
        stats.operator_complexity = stats.nonzeros.iter().sum::<usize>() as f64 / stats.nonzeros[0].max(1) as f64;
        let work = levels
            .iter()
            .map(|l| Work { residual: vec![0.0; l.a.n_rows()], coarse_b: vec![0.0; l.p.n_cols], coarse_x: vec![0.0; l.p.n_cols] })
            .collect();
        stats.setup_seconds = t0.elapsed().as_secs_f64();
        Ok(Amg { levels, coarse, work, sweeps: params.smoothing_sweeps.max(1), pattern_id: pattern.id, stats })
    }

    pub fn stats(&self) -> &AmgStats {
        &self.stats
    }

    /// Whether this hierarchy was built for exactly this matrix (same pattern id, same
    /// value bits), so it can be reused as is.
    pub fn is_built_for(&self, pattern: &Pattern, values: &[f64]) -> bool {
        let a0 = match self.levels.first() {
            Some(l) => &l.a,
            None => match &self.coarse {
                CoarseSolver::Jacobi { a, .. } => a,
                CoarseSolver::Cholesky { .. } => return false,
            },
        };
        self.pattern_id == pattern.id
            && a0.vals.len() == values.len()
            && a0.vals.par_iter().zip(values).with_min_len(1 << 14).all(|(p, q)| p.to_bits() == q.to_bits())
    }

    /// Solves A x = b by CG preconditioned with this hierarchy, from the given x.
    pub fn solve(&mut self, pcg: &Pcg, pattern: &Pattern, values: &[f64], b: &[f64], x: &mut [f64]) -> PcgReport {
        pcg.solve_preconditioned(pattern, values, b, x, self)
    }

    /// One V-cycle on level l for A_l x = b, from x = 0.
    fn cycle(&mut self, l: usize, b: &[f64], x: &mut [f64]) {
        if l == self.levels.len() {
            self.coarse.solve(b, x);
            return;
        }
        let mut work = std::mem::take(&mut self.work[l]);
        let level = &self.levels[l];
        jacobi_from_zero(&level.smoother, b, x);
        for _ in 1..self.sweeps {
            jacobi_sweep(&level.a, &level.smoother, b, x, &mut work.residual);
        }
        level.a.residual(b, x, &mut work.residual);
        level.r.spmv(&work.residual, &mut work.coarse_b);
        self.cycle(l + 1, &work.coarse_b, &mut work.coarse_x);
        let level = &self.levels[l];
        level.p.spmv_add(&work.coarse_x, x);
        for _ in 0..self.sweeps {
            jacobi_sweep(&level.a, &level.smoother, b, x, &mut work.residual);
        }
        self.work[l] = work;
    }
}

impl Default for Work {
    fn default() -> Self {
        Work { residual: Vec::new(), coarse_b: Vec::new(), coarse_x: Vec::new() }
    }
}

impl Preconditioner for Amg {
    /// z = M^-1 r: one symmetric V-cycle from zero.
    fn apply(&mut self, r: &[f64], z: &mut [f64]) {
        self.cycle(0, r, z);
    }
}

impl Amg {
    #[doc(hidden)]
    pub fn debug_profile(&mut self) {
        for (li, l0) in self.levels.iter().enumerate() {
        let n = l0.a.n_rows();
        let nc = l0.p.n_cols;
        let b: Vec<f64> = (0..n).map(start_value).collect();
        let mut x = vec![0.0; n];
        let mut y = vec![0.0; n];
        let mut c = vec![0.0; nc];
        let time = |name: &str, f: &mut dyn FnMut()| {
            f();
            let t = Instant::now();
            for _ in 0..10 { f(); }
            eprintln!("  L{li} {name}: {:.3} ms", t.elapsed().as_secs_f64() * 100.0);
        };
        time("from_zero", &mut || jacobi_from_zero(&l0.smoother, &b, &mut x));
        time("residual", &mut || l0.a.residual(&b, &x, &mut y));
        time("restrict", &mut || l0.r.spmv(&y, &mut c));
        time("prolong", &mut || l0.p.spmv_add(&c, &mut x));
        time("sweep", &mut || jacobi_sweep(&l0.a, &l0.smoother, &b, &mut x, &mut y));
        }
        let n = self.levels[0].a.n_rows();
        let b: Vec<f64> = (0..n).map(start_value).collect();
        let mut z = vec![0.0; n];
        let t = Instant::now();
        for _ in 0..10 { self.apply(&b, &mut z); }
        eprintln!("  vcycle: {:.2} ms", t.elapsed().as_secs_f64() * 100.0);
        let nc = self.stats.rows.last().copied().unwrap();
        let b: Vec<f64> = (0..nc).map(start_value).collect();
        let mut z = vec![0.0; nc];
        let t = Instant::now();
        for _ in 0..10 { self.coarse.solve(&b, &mut z); }
        eprintln!("  coarse: {:.3} ms", t.elapsed().as_secs_f64() * 100.0);
    }
}
