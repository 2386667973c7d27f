//! The assembler: from a [`Model`] to the Gauss-Newton system J^T W J dx = -J^T W r.
//!
//! The sparsity pattern is built once per model structure. Each fill evaluates residuals
//! and local Jacobians element by element and adds every element's local products
//! straight into the matrix and gradient. The elements of each term are cut into chunks
//! of consecutive elements, and the chunks are colored once, so that no two chunks of one
//! color share a free variable: a color's chunks run in parallel without writing the same
//! entry, and every entry receives its contributions in a fixed order (term by term, color
//! by color, element by element). No atomics, no per-element slots, and no order that
//! depends on threads: the same inputs give the same bits with any number of threads.
//! Terms whose residuals are linear are filled once; later fills add their cached part of
//! the matrix and update their gradient by one product (or, for values stored as f32,
//! evaluate their gradient alone).

use crate::domain::NONE;
use crate::error::{Error, Result};
use crate::model::Model;
use crate::reduce::CHUNK;
use crate::sparse::{split_at_offsets, BlockPattern, Entry, Pattern, Structure, Values};
use crate::term::{Term, MAX_ARITY};
use rayon::prelude::*;
use std::borrow::Cow;

/// Per-term bookkeeping: the term's elements cut into contiguous chunks, the chunks
/// grouped by color.
struct TermPlan {
    arity: usize,
    linear: bool,
    /// Chunk indices, color after color (ascending within a color); chunk k holds the
    /// elements [k ELEMENT_CHUNK, (k + 1) ELEMENT_CHUNK).
    order: Vec<u32>,
    /// Where each color starts in `order`.
    color_ptr: Vec<usize>,
    /// Whether the last range of `color_ptr` holds the chunks that found no color: they
    /// are filled one after another.
    serial_tail: bool,
    n_elements: usize,
}

/// Colors a chunk may take (one bit each in a variable's mask); chunks that find none
/// free are filled serially after the others.
const N_COLORS: usize = 64;

/// Elements of a chunk: consecutive elements (neighbours in the image for the stencil
/// terms) are filled by one task, so the matrix columns they share stay in cache.
const ELEMENT_CHUNK: usize = 2048;

/// The cached part of the linear terms: their nonzero matrix entries (by group of values:
/// a column of a scalar pattern, a block row of a block pattern; as 32-bit positions) and
/// the gradient at a reference point.
struct LinearCache {
    /// Start of each group's cached entries in `pos` / `val`.
    col_ptr: Vec<usize>,
    pos: Vec<u32>,
    val: Vec<f64>,
    grad0: Vec<f64>,
    x0: Vec<f64>,
    /// What the cache depends on besides x: term weights and the fixed variables' values.
    key: Vec<f64>,
}

/// Counters that tests and benchmarks read.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct AssemblerStats {
    pub pattern_builds: usize,
    pub fills: usize,
    pub linear_fills: usize,
}

/// Builds and fills J^T W J (full symmetric values on a [`Structure`]: a scalar
/// [`Pattern`], or node-major blocks with [`Assembler::with_node_blocks`]) and J^T W r
/// over the free variables of a model.
pub struct Assembler {
    free_of_var: Vec<u32>,
    var_of_free: Vec<u32>,
    structure: Structure,
    plans: Vec<TermPlan>,
    linear: Option<LinearCache>,
    /// The values of the last fill, f64 (empty when `f32_values`).
    matrix: Vec<f64>,
    /// The values of the last fill stored as f32 ([`Assembler::with_f32_values`]).
    matrix32: Vec<f32>,
    f32_values: bool,
    gradient: Vec<f64>,
    stats: AssemblerStats,
}

/// The fewest columns of the upper pattern one task builds.
const COLUMN_BLOCK: usize = 2048;

/// The free variables of element `e` of `term` (`NONE` for fixed ones).
#[inline]
fn element_free_vars(term: &dyn Term, e: usize, free_of_var: &[u32], out: &mut [u32]) {
    term.variables(e, out);
    out.iter_mut().for_each(|v| *v = free_of_var[*v as usize]);
}

/// Cuts a term's elements into chunks and colors the chunks greedily over their free
/// variables (in chunk order, each takes the lowest color none of its variables has yet),
/// so that the chunks of one color share no free variable.
fn color_chunks(term: &dyn Term, free_of_var: &[u32], n_free: usize) -> TermPlan {
    let arity = term.arity();
    let ne = term.n_elements();
    let n_chunks = ne.div_ceil(ELEMENT_CHUNK);
    let mut used = vec![0u64; n_free];
    let mut color = vec![0u8; n_chunks];
    let mut count = [0usize; N_COLORS + 1];
    let mut vars = [0u32; MAX_ARITY];
    let mut chunk_vars: Vec<u32> = Vec::new();
    for (k, c) in color.iter_mut().enumerate() {
        chunk_vars.clear();
        for e in k * ELEMENT_CHUNK..((k + 1) * ELEMENT_CHUNK).min(ne) {
            element_free_vars(term, e, free_of_var, &mut vars[..arity]);
            chunk_vars.extend(vars[..arity].iter().filter(|&&v| v != NONE));
        }
        let taken = chunk_vars.iter().fold(0u64, |m, &v| m | used[v as usize]);
        let col = (!taken).trailing_zeros() as usize;
        if col < N_COLORS {
            for &v in &chunk_vars {
                used[v as usize] |= 1 << col;
            }
        }
        *c = col.min(N_COLORS) as u8;
        count[col.min(N_COLORS)] += 1;
    }
    let mut color_ptr = vec![0usize];
    for &k in &count {
        if k > 0 {
            color_ptr.push(color_ptr.last().expect("pushed above") + k);
        }
    }
    let mut start = [0usize; N_COLORS + 1];
    let mut acc = 0;
    for (s, &k) in start.iter_mut().zip(&count) {
        *s = acc;
        acc += k;
    }
    let mut order = vec![0u32; n_chunks];
    for (k, &c) in color.iter().enumerate() {
        order[start[c as usize]] = k as u32;
        start[c as usize] += 1;
    }
    TermPlan {
        arity,
        linear: term.is_linear(),
        order,
        color_ptr,
        serial_tail: count[N_COLORS] > 0,
        n_elements: ne,
    }
}

/// Sparsity rows built from the occurrences of the free variables, in parallel over
/// ranges of rows: row r holds r itself and every `entry(r, v)` (an index of the same
/// space as the rows, `None` to skip) over the free variables v of the elements in which
/// the variables of `occurrences(r)` occur; ascending, without repeats. `occ` lists every
/// free variable's occurrences as term << 32 | element.
fn rows_from_occurrences(
    model: &Model,
    free_of_var: &[u32],
    occ: &[u64],
    n_rows: usize,
    occurrences: impl Fn(usize) -> std::ops::Range<usize> + Sync,
    entry: impl Fn(usize, u32) -> Option<u32> + Sync,
) -> (Vec<usize>, Vec<u32>) {
    let terms = model.terms();
    // Few large ranges of rows, so that each task's marks (one per row) are allocated
    // rarely.
    let ranges = (rayon::current_num_threads() * 4).clamp(1, n_rows.div_ceil(COLUMN_BLOCK).max(1));
    let built: Vec<(Vec<u32>, Vec<u32>)> = (0..ranges)
        .into_par_iter()
        .map(|k| {
            let mut vars = [0u32; MAX_ARITY];
            let (mut row_len, mut entries) = (Vec::new(), Vec::new());
            let mut row: Vec<u32> = Vec::new();
            // mark[i] == r + 1: i is already an entry of row r.
            let mut mark = vec![0u32; n_rows];
            for r in n_rows * k / ranges..n_rows * (k + 1) / ranges {
                row.clear();
                row.push(r as u32);
                mark[r] = r as u32 + 1;
                for &packed in &occ[occurrences(r)] {
                    let (t, e) = ((packed >> 32) as usize, packed as u32);
                    let term = terms[t].term.as_ref();
                    let arity = term.arity();
                    element_free_vars(term, e as usize, free_of_var, &mut vars[..arity]);
                    for &v in vars[..arity].iter().filter(|&&v| v != NONE) {
                        if let Some(i) = entry(r, v) {
                            if mark[i as usize] != r as u32 + 1 {
                                mark[i as usize] = r as u32 + 1;
                                row.push(i);
                            }
                        }
                    }
                }
                row.sort_unstable();
                row_len.push(row.len() as u32);
                entries.extend_from_slice(&row);
            }
            (row_len, entries)
        })
        .collect();
    let mut ptr = Vec::with_capacity(n_rows + 1);
    ptr.push(0usize);
    let mut entries = Vec::with_capacity(built.iter().map(|b| b.1.len()).sum());
    for (row_len, part) in built {
        for len in row_len {
            ptr.push(ptr.last().expect("pushed above") + len as usize);
        }
        entries.extend_from_slice(&part);
    }
    (ptr, entries)
}

/// The upper pattern (rows <= column, ascending, diagonal always present) column by column:
/// a column's rows are the free variables that share an element with it.
fn upper_pattern(
    model: &Model,
    free_of_var: &[u32],
    occ_start: &[usize],
    occ: &[u64],
) -> (Vec<usize>, Vec<u32>) {
    let n = occ_start.len() - 1;
    rows_from_occurrences(
        model,
        free_of_var,
        occ,
        n,
        |c| occ_start[c]..occ_start[c + 1],
        |c, v| (v as usize <= c).then_some(v),
    )
}

/// The block rows (both triangles, block columns ascending, the diagonal block always
/// present) of a system whose unknowns are numbered node-major, b per node: node k's row
/// lists the nodes of every free variable that shares an element with one of its
/// unknowns.
fn block_rows(
    model: &Model,
    free_of_var: &[u32],
    occ_start: &[usize],
    occ: &[u64],
    b: usize,
) -> (Vec<usize>, Vec<u32>) {
    let n_nodes = (occ_start.len() - 1) / b;
    rows_from_occurrences(
        model,
        free_of_var,
        occ,
        n_nodes,
        |k| occ_start[b * k]..occ_start[b * k + b],
        |_, v| Some(v / b as u32),
    )
}

/// A shared view of the matrix and gradient that the elements of one color write into:
/// they touch disjoint entries (disjoint free variables, so disjoint columns and rows of
/// the gradient).
#[derive(Clone, Copy)]
struct Target<T> {
    matrix: *mut T,
    gradient: *mut f64,
}

// SAFETY: a `Target` is only used inside one color's parallel loop, whose elements share
// no free variable, so no two threads write the same matrix entry or gradient row.
unsafe impl<T> Send for Target<T> {}
unsafe impl<T> Sync for Target<T> {}

impl Assembler {
    /// Builds the pattern of `model` over its currently free variables (scalar, unknowns
    /// in the order of the variables).
    pub fn new(model: &Model) -> Self {
        let fixed = model.vars.fixed_flags();
        let mut free_of_var = vec![NONE; fixed.len()];
        let mut var_of_free = Vec::new();
        for (v, &f) in fixed.iter().enumerate() {
            if !f {
                free_of_var[v] = var_of_free.len() as u32;
                var_of_free.push(v as u32);
            }
        }
        Self::build(model, free_of_var, var_of_free, None)
    }

    /// Builds a node-major block system ([`BlockPattern`], b unknowns per node): unknown
    /// b k + c is variable `vars[b k + c]`. The variables listed must be exactly the
    /// model's free variables, each once (else an error naming the first that is not).
    /// The systems of the pixel-graph stages are dense in their node blocks, so this
    /// stores the values of the scalar pattern with 1/b^2 of its indices, and a block
    /// preconditioner reads them as they are.
    pub fn with_node_blocks(model: &Model, b: usize, vars: &[u32]) -> Result<Self> {
        let fixed = model.vars.fixed_flags();
        let bad = |what: String| Error::solver("assembler", what);
        if b == 0 || b > MAX_ARITY || vars.len() % b != 0 {
            return Err(bad(format!(
                "{} variables do not make nodes of {b} unknowns",
                vars.len()
            )));
        }
        let mut free_of_var = vec![NONE; fixed.len()];
        for (i, &v) in vars.iter().enumerate() {
            match fixed.get(v as usize) {
                None => return Err(bad(format!("variable {v} does not exist"))),
                Some(true) => return Err(bad(format!("variable {v} is fixed"))),
                Some(false) if free_of_var[v as usize] != NONE => {
                    return Err(bad(format!("variable {v} is listed twice")))
                }
                Some(false) => free_of_var[v as usize] = i as u32,
            }
        }
        if let Some(v) = (0..fixed.len()).find(|&v| !fixed[v] && free_of_var[v] == NONE) {
            return Err(bad(format!("free variable {v} belongs to no node")));
        }
        Ok(Self::build(model, free_of_var, vars.to_vec(), Some(b)))
    }

    fn build(
        model: &Model,
        free_of_var: Vec<u32>,
        var_of_free: Vec<u32>,
        block: Option<usize>,
    ) -> Self {
        let n = var_of_free.len();
        for wt in model.terms() {
            let t = wt.term.as_ref();
            assert!(
                t.arity() <= MAX_ARITY && t.n_residuals() <= MAX_ARITY,
                "term {}: arity too large",
                t.name()
            );
        }
        // Occurrences of each free variable as (term, element), ascending: counted and
        // placed in parallel, then each variable's list sorted (so the order does not
        // depend on the threads).
        use std::sync::atomic::{AtomicU32, AtomicU64, Ordering::Relaxed};
        let counts: Vec<AtomicU32> = (0..n).map(|_| AtomicU32::new(0)).collect();
        let for_each_occurrence = |f: &(dyn Fn(u32, u32, u32) + Sync)| {
            for (k, wt) in model.terms().iter().enumerate() {
                let t = wt.term.as_ref();
                (0..t.n_elements())
                    .into_par_iter()
                    .with_min_len(CHUNK)
                    .for_each_init(
                        || [0u32; MAX_ARITY],
                        |vars, e| {
                            element_free_vars(t, e, &free_of_var, &mut vars[..t.arity()]);
                            for &v in vars[..t.arity()].iter().filter(|&&v| v != NONE) {
                                f(v, k as u32, e as u32);
                            }
                        },
                    );
            }
        };
        for_each_occurrence(&|v, _, _| {
            counts[v as usize].fetch_add(1, Relaxed);
        });
        let mut occ_start = vec![0usize; n + 1];
        for v in 0..n {
            occ_start[v + 1] = occ_start[v] + counts[v].load(Relaxed) as usize;
        }
        counts.iter().for_each(|c| c.store(0, Relaxed));
        let packed: Vec<AtomicU64> = (0..occ_start[n]).map(|_| AtomicU64::new(0)).collect();
        for_each_occurrence(&|v, k, e| {
            let at = occ_start[v as usize] + counts[v as usize].fetch_add(1, Relaxed) as usize;
            packed[at].store(((k as u64) << 32) | e as u64, Relaxed);
        });
        drop(counts);
        let mut occ: Vec<u64> = packed.into_iter().map(|p| p.into_inner()).collect();
        split_at_offsets(&mut occ, &occ_start)
            .into_par_iter()
            .with_min_len(1024)
            .for_each(|list| list.sort_unstable());
        let structure = match block {
            None => {
                let (upper_ptr, upper_rows) = upper_pattern(model, &free_of_var, &occ_start, &occ);
                drop((occ, occ_start));
                Structure::Scalar(Pattern::from_upper(n, &upper_ptr, &upper_rows))
            }
            Some(b) => {
                let (ptr, col) = block_rows(model, &free_of_var, &occ_start, &occ, b);
                drop((occ, occ_start));
                Structure::Blocks(
                    BlockPattern::new(b, ptr, col).expect("every node's row holds its own block"),
                )
            }
        };
        let plans = model
            .terms()
            .par_iter()
            .map(|wt| color_chunks(wt.term.as_ref(), &free_of_var, n))
            .collect();
        let nnz = structure.nnz();
        Assembler {
            free_of_var,
            var_of_free,
            structure,
            plans,
            linear: None,
            matrix: vec![0.0; nnz],
            matrix32: Vec::new(),
            f32_values: false,
            gradient: vec![0.0; n],
            stats: AssemblerStats {
                pattern_builds: 1,
                ..Default::default()
            },
        }
    }

    /// The scalar pattern of an assembler built by [`Assembler::new`].
    ///
    /// # Panics
    /// On a block assembler ([`Assembler::with_node_blocks`]): read [`Self::structure`].
    pub fn pattern(&self) -> &Pattern {
        match &self.structure {
            Structure::Scalar(p) => p,
            Structure::Blocks(_) => panic!("a block assembler has no scalar pattern"),
        }
    }
    /// The structure of the system: scalar pattern or node blocks.
    pub fn structure(&self) -> &Structure {
        &self.structure
    }
    /// Number of free variables (unknowns of the linear systems).
    pub fn n_free(&self) -> usize {
        self.var_of_free.len()
    }
    /// Global index of each unknown.
    pub fn free_vars(&self) -> &[u32] {
        &self.var_of_free
    }
    /// Unknown index of a global variable, [`NONE`] if fixed.
    pub fn free_of_var(&self) -> &[u32] {
        &self.free_of_var
    }
    /// Stores the values of a block system ([`Self::with_node_blocks`]) as f32: half the
    /// memory and half the bytes each product and smoothing sweep reads. Each element's
    /// contribution is added to its entry in f64 and the sum rounded to f32, so an entry
    /// carries a few roundings relative to the size of its terms (~1e-7). The gradient
    /// stays f64 (the linear terms' part is evaluated each fill instead of being updated
    /// from their rounded cached entries), so the stationary points of a Gauss-Newton loop
    /// are those of the f64 system. A scalar assembler is returned as it is (its direct
    /// solvers want f64).
    pub fn with_f32_values(mut self) -> Self {
        if let Structure::Blocks(_) = self.structure {
            self.matrix32 = vec![0.0; self.matrix.len()];
            self.matrix = Vec::new();
            self.f32_values = true;
        }
        self
    }
    /// J^T W J of the last fill: full symmetric values on [`Self::structure`].
    ///
    /// # Panics
    /// On an assembler with f32 values ([`Self::with_f32_values`]): read [`Self::values`].
    pub fn matrix(&self) -> &[f64] {
        assert!(!self.f32_values, "an f32 assembler: read values()");
        &self.matrix
    }
    /// J^T W J of the last fill, as stored (f64, or f32 after [`Self::with_f32_values`]).
    pub fn values(&self) -> Values<'_> {
        if self.f32_values {
            Values::F32(&self.matrix32)
        } else {
            Values::F64(&self.matrix)
        }
    }
    /// The pattern, and the values of the last fill for a solver to change in place (e.g. a
    /// damped diagonal): the next fill overwrites them.
    ///
    /// # Panics
    /// On an assembler with f32 values: use [`Self::damp_diagonal`].
    pub fn structure_and_matrix_mut(&mut self) -> (&Structure, &mut [f64]) {
        assert!(!self.f32_values, "an f32 assembler: use damp_diagonal()");
        (&self.structure, &mut self.matrix)
    }
    /// Levenberg-Marquardt damping of the last fill, in place: each diagonal entry d
    /// becomes d + lambda max(|d|, 1e-12) (the next fill overwrites it).
    pub fn damp_diagonal(&mut self, lambda: f64) {
        if self.f32_values {
            damp_diagonal(self.structure.diag(), &mut self.matrix32, lambda);
        } else {
            damp_diagonal(self.structure.diag(), &mut self.matrix, lambda);
        }
    }
    /// J^T W r of the last fill (half the energy gradient).
    pub fn gradient(&self) -> &[f64] {
        &self.gradient
    }
    pub fn stats(&self) -> AssemblerStats {
        self.stats
    }

    /// The free variables of a full vector.
    pub fn gather_free(&self, x: &[f64]) -> Vec<f64> {
        self.var_of_free.iter().map(|&v| x[v as usize]).collect()
    }

    /// x[free] += dx.
    pub fn add_step(&self, x: &mut [f64], dx: &[f64]) {
        for (&v, d) in self.var_of_free.iter().zip(dx) {
            x[v as usize] += d;
        }
    }

    /// Fills J^T W J and J^T W r at the full variable vector `x`.
    ///
    /// # Panics
    /// If the model's terms or fixed flags changed since [`Assembler::new`] (build a new
    /// assembler for a new structure).
    pub fn assemble(&mut self, model: &Model, x: &[f64]) {
        assert_eq!(
            model.terms().len(),
            self.plans.len(),
            "model structure changed; rebuild the assembler"
        );
        for (plan, wt) in self.plans.iter().zip(model.terms()) {
            assert_eq!(
                wt.term.n_elements(),
                plan.n_elements,
                "term {} changed its elements; rebuild the assembler",
                wt.term.name()
            );
        }
        if self.f32_values {
            let mut matrix = std::mem::take(&mut self.matrix32);
            self.assemble_into(model, x, &mut matrix);
            self.matrix32 = matrix;
        } else {
            let mut matrix = std::mem::take(&mut self.matrix);
            self.assemble_into(model, x, &mut matrix);
            self.matrix = matrix;
        }
        self.stats.fills += 1;
    }

    /// The body of [`Self::assemble`] for values stored as T.
    fn assemble_into<T: Entry>(&mut self, model: &Model, x: &[f64], matrix: &mut [T]) {
        let key = self.linear_key(model, x);
        let linear_valid = self.linear.as_ref().is_some_and(|c| c.key == key);
        let mut gradient = std::mem::take(&mut self.gradient);
        if !linear_valid && self.plans.iter().any(|p| p.linear) {
            // The linear terms alone, kept as their nonzero entries column by column.
            zero(matrix);
            zero(&mut gradient);
            self.fill_group(model, true, x, matrix, &mut gradient);
            self.linear = Some(self.linear_cache(matrix, &gradient, x, key));
            self.stats.linear_fills += 1;
        }
        zero(matrix);
        zero(&mut gradient);
        self.fill_group(model, false, x, matrix, &mut gradient);
        if let Some(cache) = &self.linear {
            // Matrix: nonlinear part plus the cached linear part, group by group.
            let offsets = self.value_groups();
            split_at_offsets(matrix, &offsets)
                .into_par_iter()
                .enumerate()
                .with_min_len(1024)
                .for_each(|(c, group)| {
                    for k in cache.col_ptr[c]..cache.col_ptr[c + 1] {
                        let entry = &mut group[cache.pos[k] as usize - offsets[c]];
                        *entry = T::from_f64(entry.to_f64() + cache.val[k]);
                    }
                });
            if self.f32_values {
                // The cached entries are rounded to f32, so the linear terms' gradient is
                // evaluated (J^T W r alone, no products), which keeps the gradient f64.
                self.fill_gradient(model, x, &mut gradient);
                self.gradient = gradient;
                return;
            }
            // g_lin(x) = g_lin(x0) + H_lin (x - x0): exact for affine residuals.
            let dx: Vec<f64> = self
                .var_of_free
                .par_iter()
                .zip(&cache.x0)
                .with_min_len(CHUNK)
                .map(|(&v, b)| x[v as usize] - b)
                .collect();
            match &self.structure {
                Structure::Scalar(pattern) => {
                    let rows = &pattern.row_idx;
                    gradient
                        .par_iter_mut()
                        .zip(&cache.grad0)
                        .enumerate()
                        .with_min_len(CHUNK)
                        .for_each(|(c, (g, g0))| {
                            let h: f64 = (cache.col_ptr[c]..cache.col_ptr[c + 1])
                                .map(|k| cache.val[k] * dx[rows[cache.pos[k] as usize] as usize])
                                .sum();
                            *g += g0 + h;
                        });
                }
                Structure::Blocks(bp) => {
                    let (b, bb) = (bp.b, bp.b * bp.b);
                    gradient
                        .par_chunks_mut(b)
                        .zip(cache.grad0.par_chunks(b))
                        .enumerate()
                        .with_min_len(CHUNK / b)
                        .for_each(|(node, (g, g0))| {
                            let mut h = [0.0; MAX_ARITY];
                            for k in cache.col_ptr[node]..cache.col_ptr[node + 1] {
                                let p = cache.pos[k] as usize;
                                let within = p % bb;
                                let j = b * bp.col[p / bb] as usize + within % b;
                                h[within / b] += cache.val[k] * dx[j];
                            }
                            for f in 0..b {
                                g[f] += g0[f] + h[f];
                            }
                        });
                }
            }
        }
        self.gradient = gradient;
    }

    /// Adds the terms of one group (linear or not) into `matrix` and `gradient`, color by
    /// color.
    fn fill_group<T: Entry>(
        &self,
        model: &Model,
        linear: bool,
        x: &[f64],
        matrix: &mut [T],
        gradient: &mut [f64],
    ) {
        let target = Target {
            matrix: matrix.as_mut_ptr(),
            gradient: gradient.as_mut_ptr(),
        };
        self.fill_target(model, linear, x, target);
    }

    /// Adds the linear terms' J^T W r into `gradient` (no matrix products).
    fn fill_gradient(&self, model: &Model, x: &[f64], gradient: &mut [f64]) {
        let target = Target::<f64> {
            matrix: std::ptr::null_mut(),
            gradient: gradient.as_mut_ptr(),
        };
        self.fill_target(model, true, x, target);
    }

    /// [`Self::fill_group`] into a target (a null matrix: the gradient alone).
    fn fill_target<T: Entry>(&self, model: &Model, linear: bool, x: &[f64], target: Target<T>) {
        for (plan, wt) in self.plans.iter().zip(model.terms()) {
            if plan.linear != linear || plan.arity == 0 {
                continue;
            }
            let term = wt.term.as_ref();
            let last = plan.color_ptr.len().saturating_sub(2);
            for (k, w) in plan.color_ptr.windows(2).enumerate() {
                let add = |&chunk: &u32| {
                    let mut scratch = ElementScratch::new();
                    let first = chunk as usize * ELEMENT_CHUNK;
                    for e in first..(first + ELEMENT_CHUNK).min(plan.n_elements) {
                        // SAFETY: the chunks of one color share no free variable (see
                        // `Target`); the serial tail runs on this thread alone.
                        unsafe { self.add_element(term, wt.weight, e, x, target, &mut scratch) };
                    }
                };
                let chunks = &plan.order[w[0]..w[1]];
                if plan.serial_tail && k == last {
                    chunks.iter().for_each(add);
                } else {
                    chunks.par_iter().for_each(add);
                }
            }
        }
    }

    /// Adds element `e`'s w J^T J (both triangles) and w J^T r.
    ///
    /// # Safety
    /// No other thread may touch the entries of `e`'s free variables meanwhile.
    #[inline]
    unsafe fn add_element<T: Entry>(
        &self,
        term: &dyn Term,
        weight: f64,
        e: usize,
        x: &[f64],
        target: Target<T>,
        s: &mut ElementScratch,
    ) {
        let (n, m) = (term.arity(), term.n_residuals());
        term.variables(e, &mut s.vars[..n]);
        for a in 0..n {
            s.xl[a] = x[s.vars[a] as usize];
            s.free[a] = self.free_of_var[s.vars[a] as usize];
        }
        term.jacobian(e, &s.xl[..n], &mut s.r[..m], &mut s.jac[..m * n]);
        // Free local variables sorted by unknown: one pass over a column finds all rows.
        let mut n_sorted = 0;
        for a in 0..n {
            if s.free[a] != NONE {
                s.sorted[n_sorted] = (s.free[a], a as u8);
                n_sorted += 1;
            }
        }
        let sorted = &mut s.sorted[..n_sorted];
        sorted.sort_unstable();
        if target.matrix.is_null() {
            for &(fa, a) in sorted.iter() {
                let a = a as usize;
                let mut g = 0.0;
                for i in 0..m {
                    g += s.jac[i * n + a] * s.r[i];
                }
                // SAFETY: row fa of the gradient belongs to this element's color slot.
                unsafe { *target.gradient.add(fa as usize) += weight * g };
            }
            return;
        }
        for &(_, a) in sorted.iter() {
            let a = a as usize;
            let mut g = 0.0;
            for i in 0..m {
                g += s.jac[i * n + a] * s.r[i];
            }
            s.grad[a] = weight * g;
        }
        // The local J^T J, both triangles (the scatter reads them without min/max), one
        // residual row at a time: the inner loop runs over contiguous entries, so it
        // vectorizes, and each entry still sums its residuals in order from 0, the bits of
        // a per-pair sum.
        let hess = &mut s.hess[..n * n];
        hess.fill(0.0);
        for row in s.jac[..m * n].chunks_exact(n) {
            for (a, &ja) in row.iter().enumerate() {
                for (h, &jb) in hess[a * n..(a + 1) * n].iter_mut().zip(row) {
                    *h += ja * jb;
                }
            }
        }
        hess.iter_mut().for_each(|h| *h *= weight);
        match &self.structure {
            Structure::Scalar(pattern) => {
                let (col_ptr, row_idx) = (&pattern.col_ptr, &pattern.row_idx);
                for &(fa, a) in sorted.iter() {
                    let a = a as usize;
                    // SAFETY: row fa of the gradient belongs to this element's color slot.
                    unsafe { *target.gradient.add(fa as usize) += s.grad[a] };
                    let start = col_ptr[fa as usize];
                    let rows = &row_idx[start..col_ptr[fa as usize + 1]];
                    let mut p = 0;
                    for &(fb, b) in sorted.iter() {
                        while rows[p] != fb {
                            p += 1;
                        }
                        // SAFETY: column fa belongs to this element's color slot.
                        unsafe { add_to(target.matrix.add(start + p), s.hess[a * n + b as usize]) };
                    }
                }
            }
            Structure::Blocks(bp) => {
                let (nb, bb) = (bp.b as u32, bp.b * bp.b);
                for &(fa, a) in sorted.iter() {
                    let a = a as usize;
                    // SAFETY: row fa of the gradient belongs to this element's color slot.
                    unsafe { *target.gradient.add(fa as usize) += s.grad[a] };
                    let (node, ca) = ((fa / nb) as usize, (fa % nb) as usize);
                    let start = bp.ptr[node];
                    let cols = &bp.col[start..bp.ptr[node + 1]];
                    let mut p = 0;
                    // Sorted by unknown, so by node: one pass over the block row.
                    for &(fb, b) in sorted.iter() {
                        while cols[p] != fb / nb {
                            p += 1;
                        }
                        let at = bb * (start + p) + bp.b * ca + (fb % nb) as usize;
                        // SAFETY: the entries of row fa belong to this element's color slot.
                        unsafe { add_to(target.matrix.add(at), s.hess[a * n + b as usize]) };
                    }
                }
            }
        }
    }

    /// The nonzero entries of a matrix holding the linear terms alone, by column.
    fn linear_cache<T: Entry>(
        &self,
        matrix: &[T],
        gradient: &[f64],
        x: &[f64],
        key: Vec<f64>,
    ) -> LinearCache {
        let offsets = self.value_groups();
        let mut col_ptr = Vec::with_capacity(offsets.len());
        col_ptr.push(0);
        let (mut pos, mut val) = (Vec::new(), Vec::new());
        for c in 0..offsets.len() - 1 {
            for p in offsets[c]..offsets[c + 1] {
                let v = matrix[p].to_f64();
                if v != 0.0 {
                    pos.push(p as u32);
                    val.push(v);
                }
            }
            col_ptr.push(pos.len());
        }
        LinearCache {
            col_ptr,
            pos,
            val,
            grad0: gradient.to_vec(),
            x0: self.gather_free(x),
            key,
        }
    }

    /// Where each group of values starts (and the end): the columns of a scalar pattern,
    /// the block rows of a block pattern. A group's values belong to its unknowns' rows.
    fn value_groups(&self) -> Cow<'_, [usize]> {
        match &self.structure {
            Structure::Scalar(p) => Cow::Borrowed(&p.col_ptr),
            Structure::Blocks(p) => {
                let bb = p.b * p.b;
                Cow::Owned(p.ptr.iter().map(|&s| bb * s).collect())
            }
        }
    }

    fn linear_key(&self, model: &Model, x: &[f64]) -> Vec<f64> {
        let mut key: Vec<f64> = vec![model.revision() as f64];
        key.extend(model.terms().iter().map(|t| t.weight));
        key.extend(
            self.free_of_var
                .iter()
                .zip(x)
                .filter(|(f, _)| **f == NONE)
                .map(|(_, v)| *v),
        );
        key
    }
}

/// Per-task storage of one element's evaluation.
struct ElementScratch {
    vars: [u32; MAX_ARITY],
    free: [u32; MAX_ARITY],
    sorted: [(u32, u8); MAX_ARITY],
    xl: [f64; MAX_ARITY],
    r: [f64; MAX_ARITY],
    jac: [f64; MAX_ARITY * MAX_ARITY],
    grad: [f64; MAX_ARITY],
    hess: [f64; MAX_ARITY * MAX_ARITY],
}

impl ElementScratch {
    fn new() -> Self {
        ElementScratch {
            vars: [0; MAX_ARITY],
            free: [0; MAX_ARITY],
            sorted: [(0, 0); MAX_ARITY],
            xl: [0.0; MAX_ARITY],
            r: [0.0; MAX_ARITY],
            jac: [0.0; MAX_ARITY * MAX_ARITY],
            grad: [0.0; MAX_ARITY],
            hess: [0.0; MAX_ARITY * MAX_ARITY],
        }
    }
}

/// Marquardt's damping in place: each diagonal entry d (value positions `diag`) becomes
/// d + lambda max(|d|, 1e-12), summed in f64; nothing for lambda <= 0.
pub fn damp_diagonal<T: Entry>(diag: &[usize], values: &mut [T], lambda: f64) {
    if lambda > 0.0 {
        for &d in diag {
            let v = values[d].to_f64();
            values[d] = T::from_f64(v + lambda * v.abs().max(1e-12));
        }
    }
}

fn zero<T: Entry>(v: &mut [T]) {
    v.par_iter_mut()
        .with_min_len(CHUNK)
        .for_each(|x| *x = T::default());
}

/// *entry += h, the sum in f64 and stored once (the same bits as `+=` for f64).
///
/// # Safety
/// `entry` is valid and no other thread touches it meanwhile.
#[inline(always)]
unsafe fn add_to<T: Entry>(entry: *mut T, h: f64) {
    unsafe { *entry = T::from_f64((*entry).to_f64() + h) };
}
