//! Sparse Cholesky (faer) with the symbolic factorization computed once per pattern and
//! reused for every new set of values on it.

use crate::error::{Error, Result};
use crate::sparse::Pattern;
use faer::linalg::solvers::Solve;
use faer::sparse::linalg::solvers::{Llt, SymbolicLlt};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use faer::{MatMut, Side};

/// A reusable sparse LL^T solver. `symbolic_factorizations` counts the (expensive, AMD
/// ordering + elimination tree) symbolic phases, which happen only when the pattern changes.
#[derive(Default)]
pub struct SparseCholesky {
    symbolic: Option<(u64, SymbolicLlt<usize>)>,
    numeric: Option<Llt<usize, f64>>,
    pub symbolic_factorizations: usize,
    pub numeric_factorizations: usize,
}

impl SparseCholesky {
    pub fn new() -> Self {
        Self::default()
    }

    /// Factorizes the symmetric positive definite matrix `values` on `pattern` (only the
    /// upper triangle is read).
    pub fn factorize(&mut self, pattern: &Pattern, values: &[f64]) -> Result<()> {
        let symbolic = SymbolicSparseColMatRef::new_checked(
            pattern.n,
            pattern.n,
            &pattern.col_ptr,
            None,
            &pattern.row_idx,
        );
        if self
            .symbolic
            .as_ref()
            .is_none_or(|(id, _)| *id != pattern.id)
        {
            let s = SymbolicLlt::try_new(symbolic, Side::Upper).map_err(|e| {
                Error::solver("cholesky", format!("symbolic factorization failed: {e:?}"))
            })?;
            self.symbolic = Some((pattern.id, s));
            self.symbolic_factorizations += 1;
        }
        let (_, s) = self.symbolic.as_ref().expect("set above");
        let mat = SparseColMatRef::new(symbolic, values);
        let llt = Llt::try_new_with_symbolic(s.clone(), mat, Side::Upper).map_err(|e| {
            Error::solver(
                "cholesky",
                format!("matrix is not positive definite ({e:?}): some unknowns are not constrained by any term"),
            )
        })?;
        self.numeric = Some(llt);
        self.numeric_factorizations += 1;
        Ok(())
    }

    /// Solves A x = b in place with the last factorization.
    pub fn solve_in_place(&self, b: &mut [f64]) -> Result<()> {
        let llt = self
            .numeric
            .as_ref()
            .ok_or_else(|| Error::solver("cholesky", "solve called before factorize"))?;
        let n = b.len();
        llt.solve_in_place(MatMut::from_column_major_slice_mut(b, n, 1));
        if b.iter().any(|v| !v.is_finite()) {
            return Err(Error::solver("cholesky", "solution is not finite"));
        }
        Ok(())
    }
}
