//! Strength of connection and greedy aggregation (module doc of [`super`], steps 1-2).
//!
//! j is a strong neighbour of i when |a_ij| >= eps sqrt(a_ii a_jj) and both unknowns have
//! the same label. Aggregates are built in row order, sequentially, so they are
//! deterministic: (1) roots whose strong neighbourhood is entirely free, (2) leftovers
//! join their strongest aggregated neighbour, (3) singletons for anything else.

use super::csr::{Value, View, NONE, ROWS_PER_TASK};
use rayon::prelude::*;

/// Marks the strong entries: j != i of the same label with a_ij != 0 and
/// |a_ij| >= eps sqrt(a_ii a_jj).
pub(super) fn strength<T: Value>(
    a: View<'_, T>,
    sqrt_diag: &[f64],
    eps: f64,
    labels: &[u32],
) -> Vec<bool> {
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
pub(super) fn aggregate<T: Value>(
    a: View<'_, T>,
    strong: &[bool],
    sqrt_diag: &[f64],
) -> (Vec<u32>, usize) {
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
    pub(super) fn neighbours(&self, i: usize) -> impl Iterator<Item = (usize, usize)> + '_ {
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

/// The rows of every aggregate, ascending: aggregate g holds
/// `members[member_ptr[g]..member_ptr[g + 1]]` (a counting sort of `agg`).
pub(super) fn aggregate_members(agg: &[u32], n_agg: usize) -> (Vec<usize>, Vec<u32>) {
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
