//! Sparse symmetric matrices on a fixed pattern: the structure built once by the assembler
//! and shared by every solver (Cholesky, PCG) for as long as the model's structure lives.

use rayon::prelude::*;
use std::sync::atomic::{AtomicU64, Ordering};

static NEXT_PATTERN_ID: AtomicU64 = AtomicU64::new(1);

/// A stored matrix entry: f64, or f32 where the solver that reads it is bound by memory
/// traffic and tolerates a relative perturbation of ~1e-7 (issue 12: "f32 storage where it
/// does not change the result"). Arithmetic on stored entries is always f64.
pub trait Entry: Copy + Send + Sync + Default + 'static {
    fn to_f64(self) -> f64;
    /// The nearest stored value (exact for f64).
    fn from_f64(v: f64) -> Self;
}

impl Entry for f64 {
    #[inline(always)]
    fn to_f64(self) -> f64 {
        self
    }
    #[inline(always)]
    fn from_f64(v: f64) -> Self {
        v
    }
}

impl Entry for f32 {
    #[inline(always)]
    fn to_f64(self) -> f64 {
        f64::from(self)
    }
    #[inline(always)]
    fn from_f64(v: f64) -> Self {
        v as f32
    }
}

/// The values of an assembled system on its [`Structure`], f64 or f32 ([`Entry`]).
#[derive(Debug, Clone, Copy)]
pub enum Values<'a> {
    F64(&'a [f64]),
    F32(&'a [f32]),
}

impl Values<'_> {
    pub fn len(&self) -> usize {
        match self {
            Values::F64(v) => v.len(),
            Values::F32(v) => v.len(),
        }
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// The values in f64 (borrowed when they are f64).
    pub fn to_f64(&self) -> std::borrow::Cow<'_, [f64]> {
        match *self {
            Values::F64(v) => std::borrow::Cow::Borrowed(v),
            Values::F32(v) => std::borrow::Cow::Owned(v.iter().map(|&x| f64::from(x)).collect()),
        }
    }
}

/// Both triangles of a symmetric n x n pattern in compressed sparse column form, rows
/// sorted within each column (the layout faer reads; symmetric, so it is also CSR).
#[derive(Debug, Clone)]
pub struct Pattern {
    pub n: usize,
    pub col_ptr: Vec<usize>,
    /// Row of each entry: 32 bits, a quarter of the memory traffic of every product
    /// (the unknowns of one system stay far below 2^32).
    pub row_idx: Vec<u32>,
    /// Position of each diagonal entry.
    pub diag: Vec<usize>,
    /// A process-unique id: solvers key their symbolic factorizations on it.
    pub id: u64,
}

impl Pattern {
    /// Builds the full pattern from the upper triangle given column by column (rows sorted,
    /// all <= the column, diagonal present).
    pub fn from_upper(n: usize, upper_ptr: &[usize], upper_rows: &[u32]) -> Self {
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
        let mut row_idx = vec![0u32; nnz];
        // Upper rows go first in each column (columns in parallel).
        let diag: Vec<usize> = split_at_offsets(&mut row_idx, &col_ptr)
            .into_par_iter()
            .enumerate()
            .with_min_len(1024)
            .map(|(c, rows)| {
                let mut diag = 0;
                for (j, k) in (upper_ptr[c]..upper_ptr[c + 1]).enumerate() {
                    rows[j] = upper_rows[k];
                    if rows[j] as usize == c {
                        diag = col_ptr[c] + j;
                    }
                }
                diag
            })
            .collect();
        // Lower rows (> c) after them, ascending: a transpose, cut into ranges of target
        // columns of about equal size, each range scanning the upper entries. Every range
        // writes its columns in ascending source column, so the result does not depend on
        // the cut.
        let ranges = rayon::current_num_threads().clamp(1, 64);
        let mut cuts = vec![0usize];
        for t in 1..ranges {
            let target = nnz * t / ranges;
            let c = col_ptr.partition_point(|&p| p < target).min(n);
            if c > *cuts.last().expect("pushed above") {
                cuts.push(c);
            }
        }
        cuts.push(n);
        let offsets: Vec<usize> = cuts.iter().map(|&c| col_ptr[c]).collect();
        split_at_offsets(&mut row_idx, &offsets)
            .into_par_iter()
            .zip(cuts.par_windows(2))
            .for_each(|(rows, w)| {
                let (lo, hi, base) = (w[0], w[1], col_ptr[w[0]]);
                let mut fill: Vec<usize> = (lo..hi)
                    .map(|r| col_ptr[r] + upper_ptr[r + 1] - upper_ptr[r] - base)
                    .collect();
                for c in lo + 1..n {
                    for k in upper_ptr[c]..upper_ptr[c + 1] {
                        let r = upper_rows[k] as usize;
                        if r >= lo && r < hi && r < c {
                            rows[fill[r - lo]] = c as u32;
                            fill[r - lo] += 1;
                        }
                    }
                }
            });
        let id = NEXT_PATTERN_ID.fetch_add(1, Ordering::Relaxed);
        Pattern {
            n,
            col_ptr,
            row_idx,
            diag,
            id,
        }
    }

    /// A pattern from both triangles column by column (rows sorted within each column),
    /// e.g. a matrix built by a solver rather than the assembler; `None` if a diagonal
    /// entry is missing.
    pub fn from_symmetric(n: usize, col_ptr: Vec<usize>, row_idx: Vec<u32>) -> Option<Self> {
        let diag = (0..n)
            .map(|c| {
                let range = col_ptr[c]..col_ptr[c + 1];
                let q = row_idx[range.clone()].binary_search(&(c as u32)).ok()?;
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
                    .map(|(&r, v)| v * x[r as usize])
                    .sum();
            });
    }

    /// Dense copy (tests and tiny problems only).
    pub fn to_dense(&self, values: &[f64]) -> Vec<Vec<f64>> {
        let mut a = vec![vec![0.0; self.n]; self.n];
        for c in 0..self.n {
            for p in self.col_ptr[c]..self.col_ptr[c + 1] {
                a[self.row_idx[p] as usize][c] = values[p];
            }
        }
        a
    }
}

/// `data` cut at the offsets `ptr` (ptr[0] = 0, ascending; ptr.last() = data.len()) into
/// one mutable slice per range, for filling rows or bands in parallel.
pub(crate) fn split_at_offsets<'a, T>(data: &'a mut [T], ptr: &[usize]) -> Vec<&'a mut [T]> {
    let mut parts = Vec::with_capacity(ptr.len().saturating_sub(1));
    let mut rest = data;
    for w in ptr.windows(2) {
        let (head, tail) = std::mem::take(&mut rest).split_at_mut(w[1] - w[0]);
        parts.push(head);
        rest = tail;
    }
    parts
}

/// Both triangles of a symmetric matrix in node-major blocks: node k's `b` unknowns are
/// b k .. b k + b, block row k lists its block columns (ascending), and block s holds its
/// b x b values row-major at `values[b^2 s ..]`. The systems of the pixel-graph stages
/// have dense blocks (every unknown of a node couples with every unknown of its
/// neighbours), so this stores the same values as a [`Pattern`] with 1/b^2 of its indices.
#[derive(Debug, Clone)]
pub struct BlockPattern {
    /// Unknowns per node.
    pub b: usize,
    /// Start of each block row in `col`.
    pub ptr: Vec<usize>,
    /// Block column of each block.
    pub col: Vec<u32>,
    /// Value position of each unknown's diagonal entry.
    pub diag: Vec<usize>,
    /// A process-unique id, as [`Pattern::id`].
    pub id: u64,
}

impl BlockPattern {
    /// From block rows (columns ascending, the diagonal block present in every row);
    /// `None` if a diagonal block is missing.
    pub fn new(b: usize, ptr: Vec<usize>, col: Vec<u32>) -> Option<Self> {
        let n_nodes = ptr.len().saturating_sub(1);
        let mut diag = Vec::with_capacity(b * n_nodes);
        for k in 0..n_nodes {
            let q = col[ptr[k]..ptr[k + 1]].binary_search(&(k as u32)).ok()?;
            let s = ptr[k] + q;
            diag.extend((0..b).map(|f| b * b * s + b * f + f));
        }
        let id = NEXT_PATTERN_ID.fetch_add(1, Ordering::Relaxed);
        Some(BlockPattern {
            b,
            ptr,
            col,
            diag,
            id,
        })
    }

    pub fn n_nodes(&self) -> usize {
        self.ptr.len().saturating_sub(1)
    }

    /// Unknowns.
    pub fn n(&self) -> usize {
        self.b * self.n_nodes()
    }

    /// Stored values (b^2 per block).
    pub fn nnz(&self) -> usize {
        self.b * self.b * self.col.len()
    }

    /// The values as B x B blocks (B = `self.b`, checked), for loops whose block size is
    /// known at compile time.
    pub fn blocks<'v, const B: usize, T: Entry>(&self, values: &'v [T]) -> &'v [[[T; B]; B]] {
        assert!(
            B == self.b && values.len() == self.nnz(),
            "{B}x{B} blocks of this pattern"
        );
        // SAFETY: [[T; B]; B] is B * B T in a row, with T's alignment and no padding,
        // and `values` holds exactly col.len() such blocks.
        unsafe { std::slice::from_raw_parts(values.as_ptr().cast(), self.col.len()) }
    }

    /// (A x)_i with B = `self.b` known at compile time: the bits of [`Self::row_dot`].
    #[inline]
    pub fn row_dot_blocks<const B: usize, T: Entry>(
        &self,
        blocks: &[[[T; B]; B]],
        i: usize,
        x: &[f64],
    ) -> f64 {
        let (k, f) = (i / B, i % B);
        let mut acc = 0.0;
        for s in self.ptr[k]..self.ptr[k + 1] {
            let row = &blocks[s][f];
            let j = B * self.col[s] as usize;
            let xj = &x[j..j + B];
            for g in 0..B {
                acc += row[g].to_f64() * xj[g];
            }
        }
        acc
    }

    /// (A x)_i, over its row left to right.
    #[inline]
    pub fn row_dot(&self, values: &[f64], i: usize, x: &[f64]) -> f64 {
        let (b, k, f) = (self.b, i / self.b, i % self.b);
        let mut acc = 0.0;
        for s in self.ptr[k]..self.ptr[k + 1] {
            let row = &values[b * b * s + b * f..b * b * s + b * f + b];
            let xj = &x[b * self.col[s] as usize..][..b];
            for g in 0..b {
                acc += row[g] * xj[g];
            }
        }
        acc
    }

    /// y = A x; parallel over rows, deterministic.
    pub fn spmv(&self, values: &[f64], x: &[f64], y: &mut [f64]) {
        y.par_iter_mut()
            .enumerate()
            .with_min_len(1024)
            .for_each(|(i, yi)| *yi = self.row_dot(values, i, x));
    }

    /// The same matrix on a scalar [`Pattern`] (for the direct solvers and tests).
    pub fn to_scalar(&self, values: &[f64]) -> (Pattern, Vec<f64>) {
        let b = self.b;
        let mut col_ptr = Vec::with_capacity(self.n() + 1);
        col_ptr.push(0);
        let mut row_idx = Vec::with_capacity(self.nnz());
        let mut out = Vec::with_capacity(self.nnz());
        for k in 0..self.n_nodes() {
            for f in 0..b {
                for s in self.ptr[k]..self.ptr[k + 1] {
                    for g in 0..b {
                        row_idx.push((b * self.col[s] as usize + g) as u32);
                        out.push(values[b * b * s + b * f + g]);
                    }
                }
                col_ptr.push(row_idx.len());
            }
        }
        let pattern = Pattern::from_symmetric(self.n(), col_ptr, row_idx)
            .expect("every block row holds its diagonal block");
        (pattern, out)
    }

    /// Dense copy (tests and tiny problems only).
    pub fn to_dense(&self, values: &[f64]) -> Vec<Vec<f64>> {
        let (p, v) = self.to_scalar(values);
        p.to_dense(&v)
    }
}

/// The structure of an assembled system: scalar entries, or node-major blocks.
#[derive(Debug, Clone)]
pub enum Structure {
    Scalar(Pattern),
    Blocks(BlockPattern),
}

/// A borrowed [`Structure`]: what a solver reads.
#[derive(Debug, Clone, Copy)]
pub enum StructureRef<'a> {
    Scalar(&'a Pattern),
    Blocks(&'a BlockPattern),
}

impl Structure {
    pub fn as_ref(&self) -> StructureRef<'_> {
        match self {
            Structure::Scalar(p) => StructureRef::Scalar(p),
            Structure::Blocks(p) => StructureRef::Blocks(p),
        }
    }

    pub fn n(&self) -> usize {
        match self {
            Structure::Scalar(p) => p.n,
            Structure::Blocks(p) => p.n(),
        }
    }
    pub fn nnz(&self) -> usize {
        match self {
            Structure::Scalar(p) => p.nnz(),
            Structure::Blocks(p) => p.nnz(),
        }
    }
    /// Value position of each unknown's diagonal entry.
    pub fn diag(&self) -> &[usize] {
        match self {
            Structure::Scalar(p) => &p.diag,
            Structure::Blocks(p) => &p.diag,
        }
    }
    pub fn id(&self) -> u64 {
        match self {
            Structure::Scalar(p) => p.id,
            Structure::Blocks(p) => p.id,
        }
    }
    /// y = A x.
    pub fn spmv(&self, values: &[f64], x: &[f64], y: &mut [f64]) {
        match self {
            Structure::Scalar(p) => p.spmv(values, x, y),
            Structure::Blocks(p) => p.spmv(values, x, y),
        }
    }
    /// Dense copy (tests and tiny problems only).
    pub fn to_dense(&self, values: &[f64]) -> Vec<Vec<f64>> {
        match self {
            Structure::Scalar(p) => p.to_dense(values),
            Structure::Blocks(p) => p.to_dense(values),
        }
    }
}
