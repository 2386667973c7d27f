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
use crate::sparse::Pattern;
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
        // Entries (row, slot, group) bucketed by column: counting sort, then rows sorted
        // within each column. The order is a function of the model only.
        let mut col_count = vec![0u32; n + 1];
        let mut var_count = vec![0u32; n + 1];
        for p in &plans {
            for el in p.free_vars.chunks(p.arity.max(1)) {
                for a in 0..p.arity {
                    if el[a] == NONE {
                        continue;
                    }
                    var_count[el[a] as usize] += 1;
                    for b in a..p.arity {
                        if el[b] != NONE {
                            let c = el[a].max(el[b]);
                            col_count[c as usize] += if a != b && el[a] == el[b] { 2 } else { 1 };
                        }
                    }
                }
            }
        }
        let mut col_start = vec![0usize; n + 1];
        for c in 0..n {
            col_start[c + 1] = col_start[c] + col_count[c] as usize;
        }
        // Each entry: (row, group, slot) packed for sorting.
        let mut entries = vec![(0u32, 0u8, 0u32); col_start[n]];
        let mut fill = col_start[..n].to_vec();
        let mut grad_start = vec![0usize; n + 1];
        for v in 0..n {
            grad_start[v + 1] = grad_start[v] + var_count[v] as usize;
        }
        let mut grad_flat = vec![(0u8, 0u32); grad_start[n]];
        let mut grad_fill = grad_start[..n].to_vec();
        for p in &plans {
            let group = p.linear as u8;
            let np = n_pairs(p.arity);
            if p.arity == 0 {
                continue;
            }
            for (e, el) in p.free_vars.chunks(p.arity).enumerate() {
                let mut pair = 0;
                for a in 0..p.arity {
                    if el[a] != NONE {
                        let s = (p.grad_offset + e * p.arity + a) as u32;
                        let v = el[a] as usize;
                        grad_flat[grad_fill[v]] = (group, s);
                        grad_fill[v] += 1;
                    }
                    for b in a..p.arity {
                        if el[a] != NONE && el[b] != NONE {
                            let (r, c) = (el[a].min(el[b]), el[a].max(el[b]) as usize);
                            let s = (p.hess_offset + e * np + pair) as u32;
                            let times = if a != b && el[a] == el[b] { 2 } else { 1 };
                            for _ in 0..times {
                                entries[fill[c]] = (r, group, s);
                                fill[c] += 1;
                            }
                        }
                        pair += 1;
                    }
                }
            }
        }
        // Sort rows within each column (parallel; each column is independent).
        {
            let mut cols: Vec<&mut [(u32, u8, u32)]> = Vec::with_capacity(n);
            let mut rest = &mut entries[..];
            for c in 0..n {
                let (head, tail) = rest.split_at_mut(col_start[c + 1] - col_start[c]);
                cols.push(head);
                rest = tail;
            }
            cols.par_iter_mut().for_each(|col| col.sort_unstable());
        }
        // Unique upper rows per column, plus the gather lists per group.
        let mut upper_ptr = vec![0usize; n + 1];
        let mut upper_rows: Vec<u32> = Vec::new();
        let mut hess_gather = [Gather::default(), Gather::default()];
        for g in hess_gather.iter_mut() {
            g.ptr.push(0);
        }
        for c in 0..n {
            let col = &entries[col_start[c]..col_start[c + 1]];
            // Rows are sorted and all <= c; one pattern entry per run of equal rows.
            let mut k = 0;
            while k < col.len() {
                let r = col[k].0;
                upper_rows.push(r);
                while k < col.len() && col[k].0 == r {
                    hess_gather[col[k].1 as usize].slots.push(col[k].2);
                    k += 1;
                }
                for g in hess_gather.iter_mut() {
                    let len = g.slots.len() as u32;
                    g.ptr.push(len);
                }
            }
            // Every free variable gets a diagonal entry, so the pattern is structurally
            // complete even where a variable appears in no term.
            if col.last().is_none_or(|e| e.0 as usize != c) {
                upper_rows.push(c as u32);
                for g in hess_gather.iter_mut() {
                    let len = g.slots.len() as u32;
                    g.ptr.push(len);
                }
            }
            upper_ptr[c + 1] = upper_rows.len();
        }
        drop(entries);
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
