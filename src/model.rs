//! A model: variables, weighted terms and equality constraints. It evaluates energies and
//! reports them per term; it does not know how it will be minimized.

use crate::reduce;
use crate::stencil::Stencils;
use crate::term::{AutoDiff, ClosureTerm, Dual64, ElementContext, Residual, Term, MAX_ARITY};
use crate::variables::Block;
use crate::variables::Variables;
use serde::Serialize;
use std::sync::Arc;

/// Handle to a term of a model.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TermId(pub usize);

/// A term with its weight and the name energy reports use (the term's own name unless
/// a spec named it).
pub struct WeightedTerm {
    pub name: String,
    pub term: Box<dyn Term>,
    pub weight: f64,
}

/// The energy of one term at some point.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TermEnergy {
    pub name: String,
    pub weight: f64,
    /// weight * sum of squared residuals.
    pub energy: f64,
}

/// The total weighted energy of a list of term energies.
pub fn total_energy(energies: &[TermEnergy]) -> f64 {
    energies.iter().map(|t| t.energy).sum()
}

/// E(x) = sum_k w_k sum_e |r_{k,e}(x_e)|^2, subject to c_e(x) = 0 for the constraints.
pub struct Model {
    pub vars: Variables,
    terms: Vec<WeightedTerm>,
    constraints: Vec<Arc<dyn Term>>,
    /// Bumped whenever a term's data is replaced, so assemblers drop cached linear parts.
    revision: u64,
}

impl Model {
    pub fn new(vars: Variables) -> Self {
        Model {
            vars,
            terms: Vec::new(),
            constraints: Vec::new(),
            revision: 0,
        }
    }

    /// Adds a term with its own (hand-written or autodiff) Jacobian.
    pub fn add_term(&mut self, weight: f64, term: impl Term + 'static) -> TermId {
        self.add_boxed(weight, Box::new(term))
    }

    /// Adds a boxed term (what the spec loader builds).
    pub fn add_boxed(&mut self, weight: f64, term: Box<dyn Term>) -> TermId {
        let name = term.name().to_string();
        self.add_named(&name, weight, term)
    }

    /// Adds a boxed term reported under `name` (a spec's term name).
    pub fn add_named(&mut self, name: &str, weight: f64, term: Box<dyn Term>) -> TermId {
        self.terms.push(WeightedTerm {
            name: name.to_string(),
            term,
            weight,
        });
        TermId(self.terms.len() - 1)
    }

    /// Adds a residual functor; its Jacobian comes from forward-mode autodiff.
    pub fn add_residual(&mut self, weight: f64, residual: impl Residual + 'static) -> TermId {
        self.add_term(weight, AutoDiff(residual))
    }

    /// Adds a term written as a closure over stencil elements, TinyAD style: `f(x, ctx)`
    /// gets the element's local unknowns (node by node of the element, then block by
    /// block of `blocks`, then component; see [`crate::term::ClosureTerm`]) and returns
    /// its M residuals. The arity follows from the stencil width and the blocks' dims;
    /// Jacobians come from forward-mode autodiff.
    ///
    /// ```
    /// use bendfield::domain::{Mask, PixelGraph};
    /// use bendfield::model::Model;
    /// use bendfield::stencil::Stencils;
    /// use bendfield::term::DualNum;
    /// use bendfield::variables::Variables;
    ///
    /// let graph = PixelGraph::new(&Mask::full(4, 3));
    /// let mut vars = Variables::new(graph.n_nodes());
    /// let u = vars.add_block("u", 2);
    /// let mut model = Model::new(vars);
    /// // |u_i|^2 = 1 at every node, and u_i = u_j along every edge.
    /// model.add_elements("unit_length", 1.0, &Stencils::nodes(&graph), &[u], |x, _| {
    ///     [x[0] * x[0] + x[1] * x[1] - 1.0]
    /// });
    /// model.add_elements("smooth", 0.5, &Stencils::edges(&graph), &[u], |x, _| {
    ///     [x[2] - x[0], x[3] - x[1]]
    /// });
    /// // Per-element data by capture; `sqrt`, `sin`, ... from `DualNum`.
    /// let angle: Vec<f64> = (0..graph.n_nodes()).map(|i| 0.1 * i as f64).collect();
    /// model.add_elements("direction", 2.0, &Stencils::nodes(&graph), &[u], move |x, ctx| {
    ///     let (c, s) = (angle[ctx.id as usize].cos(), angle[ctx.id as usize].sin());
    ///     [x[0] * c + x[1] * s - (x[0] * x[0] + x[1] * x[1]).sqrt()]
    /// });
    /// model.vars.values.fill(0.6);
    /// assert_eq!(model.energies().len(), 3);
    /// ```
    pub fn add_elements<F, const M: usize>(
        &mut self,
        name: &str,
        weight: f64,
        stencils: &Stencils,
        blocks: &[Block],
        f: F,
    ) -> TermId
    where
        F: Fn(&[Dual64], ElementContext<'_>) -> [Dual64; M] + Send + Sync + 'static,
    {
        self.add_term(weight, ClosureTerm::new(name, stencils.clone(), blocks, f))
    }

    /// Adds equality constraints c_e(x_e) = 0, one per residual of `constraint`.
    pub fn add_constraint(&mut self, constraint: impl Term + 'static) {
        self.constraints.push(Arc::new(constraint));
    }

    /// Adds boxed equality constraints (what a spec's constraint kind builds).
    pub fn add_boxed_constraint(&mut self, constraint: Box<dyn Term>) {
        self.constraints.push(Arc::from(constraint));
    }

    /// Replaces the data of a term (same elements and variables, new values, e.g. new
    /// transition functions); assemblers built for this model stay valid.
    pub fn replace_term(&mut self, id: TermId, term: impl Term + 'static) {
        self.terms[id.0].term = Box::new(term);
        self.revision += 1;
    }

    /// Changes whenever [`Self::replace_term`] is called.
    pub fn revision(&self) -> u64 {
        self.revision
    }

    /// Replaces a term by a boxed one (same elements and variables).
    pub fn replace_boxed(&mut self, id: TermId, term: Box<dyn Term>) {
        self.terms[id.0].term = term;
        self.revision += 1;
    }

    pub fn set_weight(&mut self, id: TermId, weight: f64) {
        self.terms[id.0].weight = weight;
    }

    /// The layout, the weighted terms and the constraints, by value (to rewrap the terms
    /// over other unknowns, as [`crate::terms::rotation_chart`] does).
    pub fn into_parts(self) -> (Variables, Vec<WeightedTerm>, Vec<Arc<dyn Term>>) {
        (self.vars, self.terms, self.constraints)
    }

    pub fn terms(&self) -> &[WeightedTerm] {
        &self.terms
    }

    pub fn constraints(&self) -> &[Arc<dyn Term>] {
        &self.constraints
    }

    /// Energy of every term at `x` (a full variable vector).
    pub fn energies_at(&self, x: &[f64]) -> Vec<TermEnergy> {
        self.terms
            .iter()
            .map(|t| TermEnergy {
                name: t.name.clone(),
                weight: t.weight,
                energy: t.weight * squared_residuals(t.term.as_ref(), x),
            })
            .collect()
    }

    /// Energy of every term at the current values.
    pub fn energies(&self) -> Vec<TermEnergy> {
        self.energies_at(&self.vars.values)
    }

    /// Total energy at `x`.
    pub fn energy_at(&self, x: &[f64]) -> f64 {
        self.energies_at(x).iter().map(|e| e.energy).sum()
    }

    /// max_e |c_e(x)| over all constraints (0 without constraints).
    pub fn max_constraint_violation(&self, x: &[f64]) -> f64 {
        self.constraints
            .iter()
            .map(|c| max_abs_residual(c.as_ref(), x))
            .fold(0.0, f64::max)
    }
}

/// sum_e |r_e(x)|^2 of one term, deterministic.
pub fn squared_residuals(term: &dyn Term, x: &[f64]) -> f64 {
    let (n, m) = (term.arity(), term.n_residuals());
    // The scratch arrays once per chunk: zeroing them per element cost more than many
    // terms' residuals.
    let scratch = || ([0u32; MAX_ARITY], [0.0; MAX_ARITY], [0.0; MAX_ARITY]);
    reduce::sum_with(term.n_elements(), scratch, |(vars, xl, r), e| {
        term.variables(e, &mut vars[..n]);
        for k in 0..n {
            xl[k] = x[vars[k] as usize];
        }
        term.residuals(e, &xl[..n], &mut r[..m]);
        r[..m].iter().map(|v| v * v).sum()
    })
}

/// All residuals of one term at `x` (element-major).
pub fn residual_values(term: &dyn Term, x: &[f64]) -> Vec<f64> {
    let (n, m) = (term.arity(), term.n_residuals());
    let mut out = vec![0.0; term.n_elements() * m];
    let mut vars = [0u32; MAX_ARITY];
    let mut xl = [0.0; MAX_ARITY];
    for (e, r) in out.chunks_mut(m.max(1)).enumerate().take(term.n_elements()) {
        term.variables(e, &mut vars[..n]);
        for k in 0..n {
            xl[k] = x[vars[k] as usize];
        }
        term.residuals(e, &xl[..n], &mut r[..m]);
    }
    out
}

/// max_e |r_e(x)| of one term.
pub fn max_abs_residual(term: &dyn Term, x: &[f64]) -> f64 {
    let (n, m) = (term.arity(), term.n_residuals());
    let mut worst: f64 = 0.0;
    let mut vars = [0u32; MAX_ARITY];
    let mut xl = [0.0; MAX_ARITY];
    let mut r = [0.0; MAX_ARITY];
    for e in 0..term.n_elements() {
        term.variables(e, &mut vars[..n]);
        for k in 0..n {
            xl[k] = x[vars[k] as usize];
        }
        term.residuals(e, &xl[..n], &mut r[..m]);
        worst = r[..m].iter().fold(worst, |a, v| a.max(v.abs()));
    }
    worst
}
