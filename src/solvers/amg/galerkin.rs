//! The Galerkin coarse operator A_c = R A P (module doc of [`super`], step 5).
//!
//! Computed row by row (Gustavson) on the triple product, then made exactly symmetric:
//! rounding makes (R A P)_IJ and (R A P)_JI differ in the last bits, and the cycle is a
//! valid CG preconditioner only if every operator is symmetric.

use super::csr::{build_rows, Csr, RowAccumulator, Value, View, ROWS_PER_TASK};
use rayon::prelude::*;
use std::borrow::Cow;

/// The Galerkin product R A P, row by row (Gustavson's algorithm on the triple product):
/// row I of the result is sum_{i in R_I} r_Ii sum_{k in A_i} a_ik (row k of P).
pub(super) fn galerkin<T: Value>(
    r: View<'_, f32>,
    a: View<'_, T>,
    p: View<'_, f32>,
) -> Csr<'static, f64> {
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
pub(super) fn symmetrize(m: Csr<'static, f64>) -> Csr<'static> {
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
