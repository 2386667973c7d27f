//! The assembler: from a [`Model`] to the Gauss-Newton system J^T W J dx = -J^T W r.
//!
//! The sparsity pattern is built once per model structure. Each fill evaluates residuals
//! and local Jacobians element by element in parallel, writing every element's local
//! products into its own slots, then sums the slots of each matrix entry in a fixed order
//! (a gather). No atomics and no order that depends on threads: the same inputs give the
//! same bits with any number of threads. Terms whose residuals are linear are filled once;
//! later fills reuse their part of the matrix and update their gradient by one product.

use crate::domain::NONE;
use crate::model::Model;
use crate::reduce::CHUNK;
use crate::sparse::{split_at_offsets, Pattern};
use crate::term::{Term, MAX_ARITY};
use rayon::prelude::*;

/// Per-term bookkeeping: where the term's element slots start.
struct TermPlan {
    arity: usize,
    /// Free index per (element, local variable), [`NONE`] for fixed variables.
    free_vars: Vec<u32>,
    hess_offset: usize,
    grad_offset: usize,
    linear: bool,
}

/// Which slots sum into which entry, for one group of terms (linear or not).
#[derive(Default)]
struct Gather {
    ptr: Vec<u32>,
    slots: Vec<u32>,
}

impl Gather {
    fn sum(&self, k: usize, slots: &[f64]) -> f64 {
        let range = self.ptr[k] as usize..self.ptr[k + 1] as usize;
        self.slots[range].iter().map(|&s| slots[s as usize]).sum()
    }
}

/// The cached part of the linear terms: matrix values and gradient at a reference point.
struct LinearCache {
    matrix: Vec<f64>,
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

/// Builds and fills J^T W J (full symmetric values on [`Pattern`]) and J^T W r over the
/// free variables of a model.
pub struct Assembler {
    free_of_var: Vec<u32>,
    var_of_free: Vec<u32>,
    pattern: Pattern,
    /// For every full position, the upper entry whose value it holds.
    full_source: Vec<u32>,
    n_upper: usize,
    plans: Vec<TermPlan>,
    hess_gather: [Gather; 2],
    grad_gather: [Gather; 2],
    hess_slots: Vec<f64>,
    grad_slots: Vec<f64>,
    linear: Option<LinearCache>,
    matrix: Vec<f64>,
    gradient: Vec<f64>,
    /// The upper entries' sums of the last gather (storage reused by every fill).
    upper: Vec<f64>,
    stats: AssemblerStats,
}

/// Number of local (a <= b) pairs of an element with `n` variables.
fn n_pairs(n: usize) -> usize {
    n * (n + 1) / 2
}

/// Index of the local pair (a, b), a <= b, in an element with `n` variables (pairs
/// enumerated a = 0.., b = a..n, as the slots are laid out).
fn pair_index(n: usize, a: usize, b: usize) -> usize {
    a * (2 * n - a + 1) / 2 + (b - a)
}

/// Columns of the upper pattern a task builds at once.
const COLUMN_BLOCK: usize = 2048;

/// Where the Hessian slots of the model's elements sum: the upper pattern (rows of each
/// column, ascending) and, per group (linear terms or not), the slots of every entry.
struct UpperPattern {
    ptr: Vec<usize>,
    rows: Vec<u32>,
    gather: [Gather; 2],
}

/// A free variable's occurrences, read through the gradient slots that name them.
struct Occurrences<'a> {
    plans: &'a [TermPlan],
    /// (first gradient slot, plan) of every plan with elements, ascending.
    starts: Vec<(usize, usize)>,
    start: &'a [usize],
    flat: &'a [(u8, u32)],
}

impl Occurrences<'_> {
    /// Calls `emit(row, group, slot)` for every local pair of column `c`'s variable with a
    /// variable <= c: a pair of two occurrences of c is met from both sides, as its two
    /// entries of the symmetric sum.
    fn for_each_pair(&self, c: usize, mut emit: impl FnMut(u32, u8, u32)) {
        for &(group, s) in &self.flat[self.start[c]..self.start[c + 1]] {
            let s = s as usize;
            let k = self.starts.partition_point(|&(first, _)| first <= s) - 1;
            let p = &self.plans[self.starts[k].1];
            let (e, a) = ((s - p.grad_offset) / p.arity, (s - p.grad_offset) % p.arity);
            let base = p.hess_offset + e * n_pairs(p.arity);
            for (b, &vb) in p.free_vars[e * p.arity..(e + 1) * p.arity]
                .iter()
                .enumerate()
            {
                if vb != NONE && vb as usize <= c {
                    emit(
                        vb,
                        group,
                        (base + pair_index(p.arity, a.min(b), a.max(b))) as u32,
                    );
                }
            }
        }
    }
}

/// The upper pattern column by column, in parallel, in two passes: the slots each column
/// receives are counted, then every block of columns sorts its (row, group, slot) triples
/// and writes its slots in place. The result is a function of the model only.
fn upper_pattern(occ: &Occurrences) -> UpperPattern {
    let n = occ.start.len() - 1;
    let blocks: Vec<std::ops::Range<usize>> = (0..n.div_ceil(COLUMN_BLOCK))
        .map(|k| k * COLUMN_BLOCK..((k + 1) * COLUMN_BLOCK).min(n))
        .collect();
    // Slots per block and group.
    let counts: Vec<[usize; 2]> = blocks
        .par_iter()
        .map(|columns| {
            let mut count = [0usize; 2];
            for c in columns.clone() {
                occ.for_each_pair(c, |_, g, _| count[g as usize] += 1);
            }
            count
        })
        .collect();
    let mut gather = [Gather::default(), Gather::default()];
    let mut parts: [Vec<&mut [u32]>; 2] = [Vec::new(), Vec::new()];
    let mut bases = vec![[0u32; 2]; blocks.len()];
    for (g, (gather, part)) in gather.iter_mut().zip(parts.iter_mut()).enumerate() {
        let mut offsets = vec![0usize];
        for (count, base) in counts.iter().zip(bases.iter_mut()) {
            base[g] = *offsets.last().expect("pushed above") as u32;
            offsets.push(offsets.last().expect("pushed above") + count[g]);
        }
        gather.slots = vec![0; *offsets.last().expect("pushed above")];
        *part = split_at_offsets(&mut gather.slots, &offsets);
    }
    let [part0, part1] = parts;
    // Per block: entries per column, rows, and the end of each entry's slots per group.
    type Block = (Vec<u32>, Vec<u32>, [Vec<u32>; 2]);
    let built: Vec<Block> = blocks
        .into_par_iter()
        .zip(part0.into_par_iter().zip(part1))
        .zip(bases)
        .map(|((columns, (out0, out1)), base)| {
            let out = [out0, out1];
            let mut len = [0usize; 2];
            let (mut column_len, mut rows) = (Vec::with_capacity(columns.len()), Vec::new());
            let mut ends = [Vec::new(), Vec::new()];
            // (row, group, slot) packed into one key: sorting by it is sorting the triples.
            let mut triples: Vec<u64> = Vec::new();
            for c in columns {
                triples.clear();
                occ.for_each_pair(c, |r, g, s| {
                    triples.push(((r as u64) << 33) | ((g as u64) << 32) | s as u64)
                });
                triples.sort_unstable();
                let before = rows.len();
                // One pattern entry per run of equal rows.
                let mut k = 0;
                while k < triples.len() {
                    let r = (triples[k] >> 33) as u32;
                    rows.push(r);
                    while k < triples.len() && (triples[k] >> 33) as u32 == r {
                        let (g, s) = ((triples[k] >> 32) as usize & 1, triples[k] as u32);
                        out[g][len[g]] = s;
                        len[g] += 1;
                        k += 1;
                    }
                    for g in 0..2 {
                        ends[g].push(base[g] + len[g] as u32);
                    }
                }
                // Every free variable gets a diagonal entry, so the pattern is structurally
                // complete even where a variable appears in no term.
                if triples.last().is_none_or(|&t| (t >> 33) as usize != c) {
                    rows.push(c as u32);
                    for g in 0..2 {
                        ends[g].push(base[g] + len[g] as u32);
                    }
                }
                column_len.push((rows.len() - before) as u32);
            }
            (column_len, rows, ends)
        })
        .collect();
    let n_entries: usize = built.iter().map(|b| b.1.len()).sum();
    let mut ptr = Vec::with_capacity(n + 1);
    ptr.push(0usize);
    let mut rows = Vec::with_capacity(n_entries);
    for g in gather.iter_mut() {
        g.ptr.reserve_exact(n_entries + 1);
        g.ptr.push(0);
    }
    for (column_len, block_rows, ends) in built {
        for len in column_len {
            ptr.push(ptr.last().expect("pushed above") + len as usize);
        }
        rows.extend_from_slice(&block_rows);
        for (g, e) in gather.iter_mut().zip(ends) {
            g.ptr.extend_from_slice(&e);
        }
    }
    UpperPattern { ptr, rows, gather }
}

impl Assembler {
    /// Builds the pattern of `model` over its currently free variables.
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
        let n = var_of_free.len();
        let mut plans = Vec::new();
        let (mut hess_total, mut grad_total) = (0usize, 0usize);
        for wt in model.terms() {
            let t = wt.term.as_ref();
            let arity = t.arity();
            assert!(
                arity <= MAX_ARITY && t.n_residuals() <= MAX_ARITY,
                "term {}: arity too large",
                t.name()
            );
            let ne = t.n_elements();
            let mut free_vars = vec![0u32; ne * arity];
            free_vars
                .par_chunks_mut(arity.max(1))
                .enumerate()
                .for_each(|(e, out)| {
                    if arity > 0 {
                        t.variables(e, out);
                        out.iter_mut().for_each(|v| *v = free_of_var[*v as usize]);
                    }
                });
            plans.push(TermPlan {
                arity,
                free_vars,
                hess_offset: hess_total,
                grad_offset: grad_total,
                linear: t.is_linear(),
            });
            hess_total += ne * n_pairs(arity);
            grad_total += ne * arity;
        }
        // Occurrences of each free variable: its gradient slots, ascending (counting sort
        // over the elements in order). A slot names its term, element and local variable.
        let mut var_count = vec![0u32; n + 1];
        for p in &plans {
            for &v in &p.free_vars {
                if v != NONE {
                    var_count[v as usize] += 1;
                }
            }
        }
        let mut grad_start = vec![0usize; n + 1];
        for v in 0..n {
            grad_start[v + 1] = grad_start[v] + var_count[v] as usize;
        }
        drop(var_count);
        let mut grad_flat = vec![(0u8, 0u32); grad_start[n]];
        let mut grad_fill = grad_start[..n].to_vec();
        for p in &plans {
            let group = p.linear as u8;
            for (k, &v) in p.free_vars.iter().enumerate() {
                if v != NONE {
                    grad_flat[grad_fill[v as usize]] = (group, (p.grad_offset + k) as u32);
                    grad_fill[v as usize] += 1;
                }
            }
        }
        drop(grad_fill);
        let starts = plans
            .iter()
            .enumerate()
            .filter(|(_, p)| !p.free_vars.is_empty())
            .map(|(k, p)| (p.grad_offset, k))
            .collect();
        let UpperPattern {
            ptr: upper_ptr,
            rows: upper_rows,
            gather: hess_gather,
        } = upper_pattern(&Occurrences {
            plans: &plans,
            starts,
            start: &grad_start,
            flat: &grad_flat,
        });
        let mut grad_gather = [Gather::default(), Gather::default()];
        for g in grad_gather.iter_mut() {
            g.ptr.push(0);
        }
        for v in 0..n {
            for &(group, s) in &grad_flat[grad_start[v]..grad_start[v + 1]] {
                grad_gather[group as usize].slots.push(s);
            }
            for g in grad_gather.iter_mut() {
                let len = g.slots.len() as u32;
                g.ptr.push(len);
            }
        }
        drop(grad_flat);
        let (pattern, full_source) = Pattern::from_upper(n, &upper_ptr, &upper_rows);
        let nnz = pattern.nnz();
        let n_upper = upper_rows.len();
        Assembler {
            free_of_var,
            var_of_free,
            pattern,
            full_source,
            n_upper,
            plans,
            hess_gather,
            grad_gather,
            hess_slots: vec![0.0; hess_total],
            grad_slots: vec![0.0; grad_total],
            linear: None,
            matrix: vec![0.0; nnz],
            gradient: vec![0.0; n],
            upper: Vec::new(),
            stats: AssemblerStats {
                pattern_builds: 1,
                ..Default::default()
            },
        }
    }

    pub fn pattern(&self) -> &Pattern {
        &self.pattern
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
    /// J^T W J of the last fill: full symmetric values on [`Self::pattern`].
    pub fn matrix(&self) -> &[f64] {
        &self.matrix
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
        let key = self.linear_key(model, x);
        let linear_valid = self.linear.as_ref().is_some_and(|c| c.key == key);
        for (plan, wt) in self.plans.iter().zip(model.terms()) {
            assert_eq!(
                wt.term.n_elements() * plan.arity,
                plan.free_vars.len(),
                "term {} changed its elements; rebuild the assembler",
                wt.term.name()
            );
            if plan.linear && linear_valid {
                continue;
            }
            fill_term_slots(
                plan,
                wt.term.as_ref(),
                wt.weight,
                x,
                &mut self.hess_slots,
                &mut self.grad_slots,
            );
        }
        let n = self.n_free();
        if !linear_valid && self.plans.iter().any(|p| p.linear) {
            let mut lin_matrix = vec![0.0; self.pattern.nnz()];
            self.gather_matrix(1, &mut lin_matrix);
            let mut grad0 = vec![0.0; n];
            let g = &self.grad_gather[1];
            let slots = &self.grad_slots;
            grad0
                .par_iter_mut()
                .enumerate()
                .with_min_len(CHUNK)
                .for_each(|(v, out)| *out = g.sum(v, slots));
            self.linear = Some(LinearCache {
                matrix: lin_matrix,
                grad0,
                x0: self.gather_free(x),
                key,
            });
            self.stats.linear_fills += 1;
        }
        // Matrix: nonlinear gather plus cached linear part.
        let mut matrix = std::mem::take(&mut self.matrix);
        self.gather_matrix(0, &mut matrix);
        let mut gradient = std::mem::take(&mut self.gradient);
        {
            let g = &self.grad_gather[0];
            let slots = &self.grad_slots;
            gradient
                .par_iter_mut()
                .enumerate()
                .with_min_len(CHUNK)
                .for_each(|(v, out)| *out = g.sum(v, slots));
        }
        if let Some(cache) = &self.linear {
            matrix
                .par_iter_mut()
                .zip(&cache.matrix)
                .with_min_len(CHUNK)
                .for_each(|(m, l)| *m += l);
            // g_lin(x) = g_lin(x0) + H_lin (x - x0): exact for affine residuals.
            let xf = self.gather_free(x);
            let dx: Vec<f64> = xf.iter().zip(&cache.x0).map(|(a, b)| a - b).collect();
            let mut hdx = vec![0.0; n];
            self.pattern.spmv(&cache.matrix, &dx, &mut hdx);
            gradient
                .par_iter_mut()
                .zip(cache.grad0.par_iter().zip(&hdx))
                .with_min_len(CHUNK)
                .for_each(|(g, (g0, h))| *g += g0 + h);
        }
        self.matrix = matrix;
        self.gradient = gradient;
        self.stats.fills += 1;
    }

    /// Sums group `group`'s hessian slots into full symmetric values `out`.
    fn gather_matrix(&mut self, group: usize, out: &mut [f64]) {
        let g = &self.hess_gather[group];
        let slots = &self.hess_slots;
        let upper = &mut self.upper;
        upper.resize(self.n_upper, 0.0);
        upper
            .par_iter_mut()
            .enumerate()
            .with_min_len(CHUNK)
            .for_each(|(k, u)| *u = g.sum(k, slots));
        let upper = &self.upper;
        let src = &self.full_source;
        out.par_iter_mut()
            .zip(src.par_iter())
            .with_min_len(CHUNK)
            .for_each(|(o, &k)| *o = upper[k as usize]);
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

/// Evaluates one term's elements in parallel into their slots:
/// hess slot (a <= b) = w sum_r J_ra J_rb, grad slot a = w sum_r J_ra r_r.
fn fill_term_slots(
    plan: &TermPlan,
    term: &dyn Term,
    weight: f64,
    x: &[f64],
    hess: &mut [f64],
    grad: &mut [f64],
) {
    let (n, m) = (plan.arity, term.n_residuals());
    if n == 0 {
        return;
    }
    let np = n_pairs(n);
    let ne = term.n_elements();
    let hess = &mut hess[plan.hess_offset..plan.hess_offset + ne * np];
    let grad = &mut grad[plan.grad_offset..plan.grad_offset + ne * n];
    hess.par_chunks_mut(np * CHUNK)
        .zip(grad.par_chunks_mut(n * CHUNK))
        .enumerate()
        .for_each(|(chunk, (hc, gc))| {
            let mut vars = [0u32; MAX_ARITY];
            let mut xl = [0.0; MAX_ARITY];
            let mut r = [0.0; MAX_ARITY];
            let mut jac = [0.0; MAX_ARITY * MAX_ARITY];
            for (k, (he, ge)) in hc.chunks_mut(np).zip(gc.chunks_mut(n)).enumerate() {
                let e = chunk * CHUNK + k;
                term.variables(e, &mut vars[..n]);
                for a in 0..n {
                    xl[a] = x[vars[a] as usize];
                }
                term.jacobian(e, &xl[..n], &mut r[..m], &mut jac[..m * n]);
                let mut pair = 0;
                for a in 0..n {
                    let mut g = 0.0;
                    for i in 0..m {
                        g += jac[i * n + a] * r[i];
                    }
                    ge[a] = weight * g;
                    for b in a..n {
                        let mut h = 0.0;
                        for i in 0..m {
                            h += jac[i * n + a] * jac[i * n + b];
                        }
                        he[pair] = weight * h;
                        pair += 1;
                    }
                }
            }
        });
}
