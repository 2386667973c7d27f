//! The prolongator P and restriction R = P^T (module doc of [`super`], steps 3-4).
//!
//! The tentative prolongator T is piecewise constant on aggregates, T_iJ = B_i / |B|_J|
//! for the near-null-space candidate B, so T has orthonormal columns and T B_c = B with
//! B_c[J] = |B|_J|. Smoothing with one damped-Jacobi step, P = (I - omega D^-1 A) T,
//! lowers the energy of the basis functions.

use super::aggregation::aggregate_members;
use super::csr::{build_rows, Csr, RowAccumulator, Value, View, NONE, ROWS_PER_TASK};
use rayon::prelude::*;

/// Tentative prolongator values t_i = B_i / |B|_agg(i)| and the coarse candidate |B|_J|.
pub(super) fn tentative(agg: &[u32], n_agg: usize, candidate: &[f64]) -> (Vec<f64>, Vec<f64>) {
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
pub(super) fn smoothed_prolongator<T: Value>(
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

/// R = P^T, in parallel over the aggregates. Row J of R can only hold the members of
/// aggregate J and their neighbours in A (A is structurally symmetric); each candidate's
/// value is looked up in P, so R holds exactly P's values. Falls back to the sequential
/// transpose if the structure assumption fails.
pub(super) fn restriction<T: Value>(p: View<'_, f32>, a: View<'_, T>, agg: &[u32]) -> Csr<'static> {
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
