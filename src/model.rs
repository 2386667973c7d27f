//! A model: variables, weighted terms and equality constraints. It evaluates energies and
//! reports them per term; it does not know how it will be minimized.

use crate::reduce;
use crate::term::{AutoDiff, Residual, Term, MAX_ARITY};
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
    reduce::sum(term.n_elements(), |e| {
        let mut vars = [0u32; MAX_ARITY];
        let mut xl = [0.0; MAX_ARITY];
        let mut r = [0.0; MAX_ARITY];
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
