//! Sparse symmetric matrices on a fixed pattern: the structure built once by the assembler
//! and shared by every solver (Cholesky, PCG) for as long as the model's structure lives.

use rayon::prelude::*;
use std::sync::atomic::{AtomicU64, Ordering};

static NEXT_PATTERN_ID: AtomicU64 = AtomicU64::new(1);

/// Both triangles of a symmetric n x n pattern in compressed sparse column form, rows
/// sorted within each column (the layout faer reads; symmetric, so it is also CSR).
#[derive(Debug, Clone)]
pub struct Pattern {
    pub n: usize,
    pub col_ptr: Vec<usize>,
    pub row_idx: Vec<usize>,
    /// Position of each diagonal entry.
    pub diag: Vec<usize>,
    /// A process-unique id: solvers key their symbolic factorizations on it.
    pub id: u64,
}

impl Pattern {
    /// Builds the full pattern from the upper triangle given column by column (rows sorted,
    /// all <= the column, diagonal present). Returns the pattern and, for every position of
    /// the full pattern, the index of the upper entry it mirrors (itself for upper entries).
    pub fn from_upper(n: usize, upper_ptr: &[usize], upper_rows: &[u32]) -> (Self, Vec<u32>) {
        // Lower part of column c: the columns r > c whose upper rows contain c, ascending.
        let mut lower_count = vec![0usize; n];
        for &r in upper_rows {
            lower_count[r as usize] += 1;
        }
        for c in 0..n {
            lower_count[c] -= 1; // the diagonal is in the upper part
        }
        let mut col_ptr = vec![0usize; n + 1];
        for c in 0..n {
            col_ptr[c + 1] = col_ptr[c] + (upper_ptr[c + 1] - upper_ptr[c]) + lower_count[c];
        }
        let nnz = col_ptr[n];
        let mut row_idx = vec![0usize; nnz];
        let mut source = vec![0u32; nnz];
        let mut diag = vec![0usize; n];
        // Upper rows go first in each column; lower rows (> c) after them, ascending.
        let mut fill = col_ptr[..n].to_vec();
        for c in 0..n {
            for k in upper_ptr[c]..upper_ptr[c + 1] {
                let r = upper_rows[k] as usize;
                row_idx[fill[c]] = r;
                source[fill[c]] = k as u32;
                if r == c {
                    diag[c] = fill[c];
                }
                fill[c] += 1;
            }
        }
        for c in 0..n {
            for k in upper_ptr[c]..upper_ptr[c + 1] {
                let r = upper_rows[k] as usize;
                if r < c {
                    row_idx[fill[r]] = c;
                    source[fill[r]] = k as u32;
                    fill[r] += 1;
                }
            }
        }
        let id = NEXT_PATTERN_ID.fetch_add(1, Ordering::Relaxed);
        (
            Pattern {
                n,
                col_ptr,
                row_idx,
                diag,
                id,
            },
            source,
        )
    }

    /// A pattern from both triangles column by column (rows sorted within each column),
    /// e.g. a matrix built by a solver rather than the assembler; `None` if a diagonal
    /// entry is missing.
    pub fn from_symmetric(n: usize, col_ptr: Vec<usize>, row_idx: Vec<usize>) -> Option<Self> {
        let diag = (0..n)
            .map(|c| {
                let range = col_ptr[c]..col_ptr[c + 1];
                let q = row_idx[range.clone()].binary_search(&c).ok()?;
                Some(range.start + q)
            })
            .collect::<Option<Vec<_>>>()?;
        let id = NEXT_PATTERN_ID.fetch_add(1, Ordering::Relaxed);
        Some(Pattern {
            n,
            col_ptr,
            row_idx,
            diag,
            id,
        })
    }

    pub fn nnz(&self) -> usize {
        self.row_idx.len()
    }

    /// y = A x for symmetric values on this pattern; parallel over rows, deterministic.
    pub fn spmv(&self, values: &[f64], x: &[f64], y: &mut [f64]) {
        y.par_iter_mut()
            .enumerate()
            .with_min_len(1024)
            .for_each(|(c, yc)| {
                let range = self.col_ptr[c]..self.col_ptr[c + 1];
                *yc = self.row_idx[range.clone()]
                    .iter()
                    .zip(&values[range])
                    .map(|(&r, v)| v * x[r])
                    .sum();
            });
    }

    /// Dense copy (tests and tiny problems only).
    pub fn to_dense(&self, values: &[f64]) -> Vec<Vec<f64>> {
        let mut a = vec![vec![0.0; self.n]; self.n];
        for c in 0..self.n {
            for p in self.col_ptr[c]..self.col_ptr[c + 1] {
                a[self.row_idx[p]][c] = values[p];
            }
        }
        a
    }
}
