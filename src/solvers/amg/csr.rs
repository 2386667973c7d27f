//! Sparse matrices of the hierarchy and their kernels.
//!
//! [`Csr`] is the setup's matrix (rows sorted, `usize` row pointers, `u32` columns);
//! level 0 borrows the caller's pattern and `f64` values, every matrix the setup builds
//! stores `f32` values. [`Op`] is the cycle's copy (`u32` row pointers, `f32` values):
//! y_i = sum_j a_ij x_j is always accumulated in `f64`, only the storage is narrow, which
//! halves the memory traffic of the bandwidth-bound SpMV.
//!
//! New matrices are built row by row in parallel ([`build_rows`]): every row is a pure
//! function of its inputs, accumulated in a dense [`RowAccumulator`] and emitted sorted,
//! so the result does not depend on the thread count.

use crate::error::{Error, Result};
use crate::sparse::Pattern;
use rayon::prelude::*;
use std::borrow::Cow;

/// No aggregate / empty marker.
pub(super) const NONE: u32 = u32::MAX;
/// Rows per parallel task in row loops.
pub(super) const ROWS_PER_TASK: usize = 2048;

/// Stored matrix values: f64 for the caller's matrix, f32 for everything the setup builds
/// (arithmetic is always f64).
pub(super) trait Value: Copy + Send + Sync + 'static {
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
pub(super) struct Csr<'a, T: Value = f32> {
    pub(super) n_cols: usize,
    pub(super) ptr: Cow<'a, [usize]>,
    pub(super) cols: Vec<u32>,
    pub(super) vals: Cow<'a, [T]>,
    pub(super) diag_pos: Option<&'a [usize]>,
}

impl<'a> Csr<'a, f64> {
    /// Level 0: the pattern with 32-bit indices, the values borrowed.
    pub(super) fn from_pattern(pattern: &'a Pattern, values: &'a [f64]) -> Result<Self> {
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
    pub(super) fn view(&self) -> View<'_, T> {
        View {
            n_cols: self.n_cols,
            ptr: &self.ptr,
            cols: &self.cols,
            vals: &self.vals,
            diag_pos: self.diag_pos,
        }
    }

    pub(super) fn n_rows(&self) -> usize {
        self.ptr.len() - 1
    }

    pub(super) fn nnz(&self) -> usize {
        self.cols.len()
    }
}

/// A borrowed [`Csr`].
#[derive(Clone, Copy)]
pub(super) struct View<'a, T> {
    pub(super) n_cols: usize,
    pub(super) ptr: &'a [usize],
    pub(super) cols: &'a [u32],
    pub(super) vals: &'a [T],
    pub(super) diag_pos: Option<&'a [usize]>,
}

impl<'a, T: Value> View<'a, T> {
    pub(super) fn n_rows(&self) -> usize {
        self.ptr.len() - 1
    }

    pub(super) fn nnz(&self) -> usize {
        self.cols.len()
    }

    #[inline]
    pub(super) fn row(&self, i: usize) -> (&'a [u32], &'a [T]) {
        let r = self.ptr[i]..self.ptr[i + 1];
        (&self.cols[r.clone()], &self.vals[r])
    }

    #[inline]
    pub(super) fn row_dot(&self, i: usize, x: &[f64]) -> f64 {
        let (c, v) = self.row(i);
        c.iter().zip(v).map(|(&j, a)| a.get() * x[j as usize]).sum()
    }

    /// Position of entry (i, j), if stored.
    #[inline]
    pub(super) fn find(&self, i: usize, j: u32) -> Option<usize> {
        let (c, _) = self.row(i);
        c.binary_search(&j).ok().map(|q| self.ptr[i] + q)
    }

    /// a_ii (0 if not stored).
    #[inline]
    pub(super) fn diagonal(&self, i: usize) -> f64 {
        match self.diag_pos {
            Some(d) => self.vals[d[i]].get(),
            None => self.find(i, i as u32).map_or(0.0, |q| self.vals[q].get()),
        }
    }

    /// The transpose by a sequential counting sort (rows of the result come out sorted).
    pub(super) fn transpose(&self) -> Csr<'static, T> {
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
    pub(super) fn to_f32(self) -> Csr<'static, f32> {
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
pub(super) struct Op {
    pub(super) ptr: Vec<u32>,
    pub(super) cols: Vec<u32>,
    pub(super) vals: Vec<f32>,
}

impl Op {
    /// The cycle form of a setup matrix: 32-bit row pointers, f32 values (moved if they
    /// already are), the same column indices.
    pub(super) fn new<T: Value>(m: Csr<'_, T>) -> Self {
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

    pub(super) fn n_rows(&self) -> usize {
        self.ptr.len() - 1
    }

    #[inline]
    pub(super) fn row_dot(&self, i: usize, x: &[f64]) -> f64 {
        let r = self.ptr[i] as usize..self.ptr[i + 1] as usize;
        self.cols[r.clone()]
            .iter()
            .zip(&self.vals[r])
            .map(|(&j, &a)| a as f64 * x[j as usize])
            .sum()
    }

    /// y = A x.
    pub(super) fn spmv(&self, x: &[f64], y: &mut [f64]) {
        y.par_iter_mut()
            .enumerate()
            .with_min_len(ROWS_PER_TASK)
            .for_each(|(i, yi)| *yi = self.row_dot(i, x));
    }
}

/// Rows computed by one task of [`build_rows`]: row lengths and entries.
struct RowBlock<T> {
    lens: Vec<usize>,
    cols: Vec<u32>,
    vals: Vec<T>,
}

/// Builds a matrix row by row in parallel. `row(scratch, i, cols, vals)` appends row i's
/// entries and leaves `scratch` as it found it, so every row depends on its inputs only and
/// the result is the same for any number of threads. `per_row` sizes the buffers.
pub(super) fn build_rows<T, S, I, F>(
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
pub(super) struct RowAccumulator {
    pub(super) value: Vec<f64>,
    pub(super) cols: Vec<u32>,
}

impl RowAccumulator {
    pub(super) fn new(n_cols: usize) -> Self {
        RowAccumulator {
            value: vec![f64::NAN; n_cols],
            cols: Vec::new(),
        }
    }

    #[inline]
    pub(super) fn add(&mut self, j: u32, v: f64) {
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
    pub(super) fn flush<V: Value>(&mut self, cols: &mut Vec<u32>, vals: &mut Vec<V>) {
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
