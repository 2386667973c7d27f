//! Sparse Cholesky (faer, supernodal) with the symbolic factorization computed once per
//! pattern and reused for every new set of values on it.
//!
//! The fill-reducing ordering is faer's AMD, or geometric nested dissection
//! ([`super::ordering`]) when the caller gives each unknown a position.

use super::ordering::nested_dissection;
use crate::error::{Error, Result};
use crate::sparse::Pattern;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::perm::PermRef;
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, LltRef, SymbolicCholesky, SymmetricOrdering,
};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use faer::{Conj, MatMut, Par, Side};

/// A reusable sparse LL^T solver. `symbolic_factorizations` counts the (expensive:
/// ordering, elimination tree, supernodes) symbolic phases, which happen only when the
/// pattern changes.
#[derive(Default)]
pub struct SparseCholesky {
    symbolic: Option<(u64, SymbolicCholesky<usize>)>,
    /// The pattern's rows as faer's index type, for the pattern of `symbolic`.
    rows: Vec<usize>,
    numeric: Vec<f64>,
    factored: bool,
    /// Position of each unknown (e.g. its pixel), enabling nested dissection.
    coordinates: Option<(Vec<[f32; 2]>, Vec<u32>)>,
    pub symbolic_factorizations: usize,
    pub numeric_factorizations: usize,
    /// The unknown (caller's numbering) whose pivot ended the last failed factorization,
    /// for callers that know where their unknowns are (multigrid's coarsest level).
    pub failed_unknown: Option<usize>,
}

/// The message of a zero pivot whose unknown (or node) `place` names: no term fixes it.
pub(crate) fn not_determined(place: &str) -> String {
    format!(
        "{place} is not determined by any term: its patch needs a stroke constraint, or a term that fixes it (the system is not positive definite)"
    )
}

impl SparseCholesky {
    pub fn new() -> Self {
        Self::default()
    }

    /// Orders by geometric nested dissection over these positions (one per unknown) from
    /// the next symbolic factorization on.
    /// `class` tells apart unknowns at the same position (block and component).
    pub fn set_coordinates(&mut self, coordinates: Vec<[f32; 2]>, class: Vec<u32>) {
        self.coordinates = Some((coordinates, class));
        self.symbolic = None;
    }

    /// Factorizes the symmetric positive definite matrix `values` on `pattern` (only the
    /// upper triangle is read).
    pub fn factorize(&mut self, pattern: &Pattern, values: &[f64]) -> Result<()> {
        let new_pattern = self
            .symbolic
            .as_ref()
            .is_none_or(|(id, _)| *id != pattern.id);
        if new_pattern {
            self.rows = pattern.row_idx.iter().map(|&r| r as usize).collect();
        }
        let a = SymbolicSparseColMatRef::new_checked(
            pattern.n,
            pattern.n,
            &pattern.col_ptr,
            None,
            &self.rows,
        );
        if new_pattern {
            let fail =
                |e| Error::solver("cholesky", format!("symbolic factorization failed: {e:?}"));
            let symbolic = match self.coordinates.as_ref().filter(|c| c.0.len() == pattern.n) {
                Some((coords, class)) => {
                    let fwd = nested_dissection(coords, class);
                    let mut inv = vec![0usize; fwd.len()];
                    for (new, &old) in fwd.iter().enumerate() {
                        inv[old] = new;
                    }
                    let perm = PermRef::new_checked(&fwd, &inv, pattern.n);
                    factorize_symbolic_cholesky(
                        a,
                        Side::Upper,
                        SymmetricOrdering::Custom(perm),
                        Default::default(),
                    )
                    .map_err(fail)?
                }
                None => factorize_symbolic_cholesky(
                    a,
                    Side::Upper,
                    SymmetricOrdering::Amd,
                    Default::default(),
                )
                .map_err(fail)?,
            };
            self.symbolic = Some((pattern.id, symbolic));
            self.symbolic_factorizations += 1;
        }
        let (_, symbolic) = self.symbolic.as_ref().expect("set above");
        self.numeric.resize(symbolic.len_val(), 0.0);
        let par = Par::Seq;
        let mut mem = MemBuffer::try_new(
            symbolic.factorize_numeric_llt_scratch::<f64>(par, Default::default()),
        )
        .map_err(|_| Error::solver("cholesky", "out of memory for the numeric factorization"))?;
        let mat = SparseColMatRef::new(a, values);
        self.factored = false;
        self.failed_unknown = None;
        symbolic
            .factorize_numeric_llt(
                &mut self.numeric,
                mat,
                Side::Upper,
                Default::default(),
                par,
                MemStack::new(&mut mem),
                Default::default(),
            )
            .map_err(|e| {
                let faer::linalg::cholesky::llt::factor::LltError::NonPositivePivot { index } = e;
                // The pivot is in the ordering's numbering: back to the unknown, then to
                // its pixel when the caller gave positions.
                let unknown = symbolic
                    .perm()
                    .map(|p| p.arrays().0[index.min(pattern.n.saturating_sub(1))])
                    .unwrap_or(index);
                self.failed_unknown = Some(unknown);
                let place = match &self.coordinates {
                    Some((coords, _)) if unknown < coords.len() => {
                        let [c, r] = coords[unknown];
                        format!("the unknown at pixel [{c}, {r}]")
                    }
                    _ => format!("unknown {unknown}"),
                };
                Error::solver(
                    "cholesky",
                    not_determined(&format!("{place} (of {})", pattern.n)),
                )
            })?;
        self.factored = true;
        self.numeric_factorizations += 1;
        Ok(())
    }

    /// Solves A x = b in place with the last factorization.
    pub fn solve_in_place(&self, b: &mut [f64]) -> Result<()> {
        let (_, symbolic) = self
            .symbolic
            .as_ref()
            .filter(|_| self.factored)
            .ok_or_else(|| Error::solver("cholesky", "solve called before factorize"))?;
        let n = b.len();
        let par = Par::Seq;
        let mut mem = MemBuffer::try_new(symbolic.solve_in_place_scratch::<f64>(1, par))
            .map_err(|_| Error::solver("cholesky", "out of memory for the solve"))?;
        LltRef::new(symbolic, &self.numeric).solve_in_place_with_conj(
            Conj::No,
            MatMut::from_column_major_slice_mut(b, n, 1),
            par,
            MemStack::new(&mut mem),
        );
        if b.iter().any(|v| !v.is_finite()) {
            return Err(Error::solver("cholesky", "solution is not finite"));
        }
        Ok(())
    }
}

impl SparseCholesky {
    /// Nonzeros stored in the factor (after the last symbolic factorization).
    pub fn factor_nonzeros(&self) -> usize {
        self.symbolic.as_ref().map_or(0, |(_, s)| s.len_val())
    }
}
