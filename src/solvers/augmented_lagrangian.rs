//! The augmented Lagrangian method for a model with equality constraints c(x) = 0, as an
//! argmin [`Solver`]: each outer iteration minimizes
//!
//!   L(x) = E(x) + sum_i lambda_i c_i(x) + mu/2 sum_i c_i(x)^2
//!        = E(x) + mu/2 sum_i (c_i(x) + lambda_i / mu)^2 + const
//!
//! with the DSL's own nonlinear loop (Levenberg-Marquardt on the model's assembled
//! J^T W J plus one penalty term per constraint term, residual c + lambda/mu, weight mu/2,
//! and the constraints' own curvature (lambda + mu c) grad^2 c, which Gauss-Newton would
//! drop: without it the iterates creep along the constraint manifold; when that exact
//! Newton matrix is indefinite, each constraint element's penalty Hessian is projected onto
//! the positive semi-definite cone instead, as projected Newton does), then
//! updates the multipliers lambda += mu c and raises mu when the violation did not shrink
//! enough (Nocedal & Wright, Numerical Optimization, Alg. 17.4, in its simplest form).
//! The paper uses an interior point method for Eq. 4 (Sec. 5.3); an augmented Lagrangian
//! reaches the same KKT point for equality constraints and reuses the least-squares
//! machinery, symbolic factorization included.
//!
//! The logged and reported cost is the model's objective E(x) without the penalty;
//! `max_violation` (max_i |c_i|) is logged beside it.

use super::gauss_newton::{energy_kv, minimize, problem_mut, ModelProblem, ModelState};
use crate::assembler::Assembler;
use crate::error::Error;
use crate::model::{max_abs_residual, residual_values, Model, TermId};
use crate::term::Term;
use argmin::core::{Problem, Solver, TerminationReason, TerminationStatus, KV};
use serde::Serialize;
use std::sync::Arc;
use std::time::Instant;

/// Name prefix of the penalty terms the solver adds to the model.
pub const PENALTY_PREFIX: &str = "al_penalty.";

/// Settings of the outer loop.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct AlParams {
    /// Initial penalty weight mu.
    pub mu: f64,
    /// mu is multiplied by this when the violation shrank by less than `progress`.
    pub mu_factor: f64,
    pub mu_max: f64,
    pub progress: f64,
    /// Converged when max |c| <= `tol` and the objective changed by less than `rel_tol`.
    pub tol: f64,
    pub rel_tol: f64,
    /// Iterations of the inner Levenberg-Marquardt loop per outer iteration, and its
    /// relative energy tolerance (the inner problems may be solved inexactly: the
    /// multiplier update corrects what they leave).
    pub inner_iters: u64,
    pub inner_rel_tol: f64,
    /// Stop early once max |c| <= this (0: never), e.g. to finish by another method
    /// once the iterate is near the feasible set.
    pub stop_violation: f64,
}

impl Default for AlParams {
    fn default() -> Self {
        AlParams {
            mu: 10.0,
            mu_factor: 10.0,
            mu_max: 1e10,
            progress: 0.25,
            tol: 1e-7,
            rel_tol: 1e-4,
            inner_iters: 10,
            inner_rel_tol: 1e-9,
            stop_violation: 0.0,
        }
    }
}

/// A constraint term turned into an augmented-Lagrangian penalty: residual c(x) + shift
/// with shift = lambda / mu.
struct ShiftedConstraint {
    name: String,
    constraint: Arc<dyn Term>,
    shift: Vec<f64>,
}

impl Term for ShiftedConstraint {
    fn name(&self) -> &str {
        &self.name
    }
    fn n_elements(&self) -> usize {
        self.constraint.n_elements()
    }
    fn arity(&self) -> usize {
        self.constraint.arity()
    }
    fn n_residuals(&self) -> usize {
        self.constraint.n_residuals()
    }
    fn variables(&self, e: usize, out: &mut [u32]) {
        self.constraint.variables(e, out)
    }
    fn residuals(&self, e: usize, x: &[f64], r: &mut [f64]) {
        self.constraint.residuals(e, x, r);
        self.add_shift(e, r);
    }
    fn jacobian(&self, e: usize, x: &[f64], r: &mut [f64], jac: &mut [f64]) {
        self.constraint.jacobian(e, x, r, jac);
        self.add_shift(e, r);
    }
}

impl ShiftedConstraint {
    fn add_shift(&self, e: usize, r: &mut [f64]) {
        let m = r.len();
        for (k, v) in r.iter_mut().enumerate() {
            *v += self.shift[e * m + k];
        }
    }
}

/// Feasibility restoration: moves variables of elements stuck near a point where the
/// constraint gradient vanishes (a saddle of the penalty, which no Newton step leaves) back
/// to a feasible guess; returns how many elements it moved. Supplied by the caller, who
/// knows the constraint's structure.
pub type Restoration = Box<dyn FnMut(&mut [f64]) -> usize + Send>;

/// The augmented Lagrangian solver. Run it with [`minimize`] like any model solver; the
/// model must have constraints.
pub struct AugmentedLagrangian {
    pub params: AlParams,
    mu: f64,
    /// Multipliers, one vector per constraint term.
    lambda: Vec<Vec<f64>>,
    penalties: Vec<TermId>,
    violation: f64,
    converged: bool,
    /// Outer iterations in a row at mu_max without progress on the violation.
    stalled: u32,
    inner_iterations: u64,
    restore: Option<Restoration>,
    restored: usize,
    initial_lambda: Option<Vec<Vec<f64>>>,
    /// Levenberg-Marquardt damping of the inner loop, kept across outer iterations.
    damping: f64,
    outer_done: u64,
}

/// Outer iterations at mu_max without progress after which the solver gives up.
pub const MAX_STALLED: u32 = 3;

impl AugmentedLagrangian {
    pub fn new(params: AlParams) -> Self {
        AugmentedLagrangian {
            params,
            mu: params.mu,
            lambda: Vec::new(),
            penalties: Vec::new(),
            violation: f64::INFINITY,
            converged: false,
            stalled: 0,
            inner_iterations: 0,
            restore: None,
            restored: 0,
            initial_lambda: None,
            damping: 1e-6,
            outer_done: 0,
        }
    }

    /// Runs `restore` on the iterate before every inner solve.
    pub fn with_restoration(mut self, restore: Restoration) -> Self {
        self.restore = Some(restore);
        self
    }

    /// Starts from these multipliers (one vector per constraint term, one value per
    /// residual) instead of zero: with a feasible start at a KKT point (as from
    /// [`super::hyperbola`]) the first outer iteration then confirms it.
    pub fn with_multipliers(mut self, lambda: Vec<Vec<f64>>) -> Self {
        self.initial_lambda = Some(lambda);
        self
    }
}

/// The objective: every term but the penalties.
fn objective(model: &Model, x: &[f64]) -> f64 {
    model
        .energies_at(x)
        .iter()
        .filter(|e| !e.name.starts_with(PENALTY_PREFIX))
        .map(|e| e.energy)
        .sum()
}

fn violation(model: &Model, x: &[f64]) -> f64 {
    model.max_constraint_violation(x)
}

impl AugmentedLagrangian {
    fn install_penalties(&self, model: &mut Model) {
        for (k, (&id, lambda)) in self.penalties.iter().zip(&self.lambda).enumerate() {
            let constraint = model.constraints()[k].clone();
            let shift = lambda.iter().map(|l| l / self.mu).collect();
            let name = format!("{PENALTY_PREFIX}{}", constraint.name());
            model.replace_boxed(
                id,
                Box::new(ShiftedConstraint {
                    name,
                    constraint,
                    shift,
                }),
            );
            model.set_weight(id, self.mu / 2.0);
        }
    }

    fn kv(&self, model: &Model, x: &[f64]) -> (f64, KV) {
        let (_, mut kv) = energy_kv(model, x, 0.0);
        let e = objective(model, x);
        kv.insert("energy", e.into());
        kv.insert("max_violation", self.violation.into());
        kv.insert("mu", self.mu.into());
        kv.insert("inner_iterations", (self.inner_iterations as f64).into());
        (e, kv)
    }
}

/// Second derivatives of every constraint residual by differences of the Jacobian (exact
/// up to rounding for the bilinear constraints used here), one arity x arity block per
/// element (residuals summed with weights `w`).
fn constraint_curvature(term: &dyn Term, x: &[f64], weights: &[f64], out: &mut Vec<f64>) {
    let (n, m) = (term.arity(), term.n_residuals());
    out.clear();
    out.resize(term.n_elements() * n * n, 0.0);
    let mut vars = vec![0u32; n];
    let mut xl = vec![0.0; n];
    let (mut r, mut j0, mut j1) = (vec![0.0; m], vec![0.0; n * m], vec![0.0; n * m]);
    for e in 0..term.n_elements() {
        term.variables(e, &mut vars);
        for (l, &v) in xl.iter_mut().zip(&vars) {
            *l = x[v as usize];
        }
        term.jacobian(e, &xl, &mut r, &mut j0);
        for b in 0..n {
            let h = 1e-6 * xl[b].abs().max(1.0);
            let keep = xl[b];
            xl[b] = keep + h;
            term.jacobian(e, &xl, &mut r, &mut j1);
            xl[b] = keep;
            for a in 0..n {
                let mut sum = 0.0;
                for k in 0..m {
                    sum += weights[e * m + k] * (j1[k * n + a] - j0[k * n + a]) / h;
                }
                out[e * n * n + a * n + b] = sum;
            }
        }
    }
}

/// Adds one arity x arity block per element of `term` into the full matrix values.
fn add_element_blocks(
    term: &dyn Term,
    blocks: &[f64],
    free: &[u32],
    pattern: &crate::sparse::Pattern,
    matrix: &mut [f64],
) {
    let n = term.arity();
    let mut vars = vec![0u32; n];
    for e in 0..term.n_elements() {
        term.variables(e, &mut vars);
        for a in 0..n {
            for b in 0..n {
                let h = blocks[e * n * n + a * n + b];
                let (fa, fb) = (free[vars[a] as usize], free[vars[b] as usize]);
                if h == 0.0 || fa == crate::domain::NONE || fb == crate::domain::NONE {
                    continue;
                }
                let (col, row) = (fb as usize, fa as usize);
                let range = pattern.col_ptr[col]..pattern.col_ptr[col + 1];
                if let Some(pos) = pattern.row_idx[range.clone()]
                    .iter()
                    .position(|&r| r as usize == row)
                {
                    matrix[range.start + pos] += h;
                }
            }
        }
    }
}

/// Turns the curvature blocks `curvature` (one arity x arity block per element) into the
/// corrections that make every element's penalty Hessian positive semi-definite: with
/// G = w_gn J^T J + curvature (w_gn = mu / 2, the assembler's scaling), the block becomes
/// proj(G) - w_gn J^T J, proj clamping G's negative eigenvalues to zero (the per-element
/// projection of projected Newton, as in TinyAD). Far from feasibility lambda + mu c is
/// large and the constraint's curvature alone would make the system indefinite.
fn project_element_hessians(term: &dyn Term, x: &[f64], w_gn: f64, curvature: &mut [f64]) {
    let (n, m) = (term.arity(), term.n_residuals());
    let mut vars = vec![0u32; n];
    let mut xl = vec![0.0; n];
    let (mut r, mut jac) = (vec![0.0; m], vec![0.0; n * m]);
    for e in 0..term.n_elements() {
        let block = &mut curvature[e * n * n..(e + 1) * n * n];
        if block.iter().all(|h| *h == 0.0) {
            continue;
        }
        term.variables(e, &mut vars);
        for (l, &v) in xl.iter_mut().zip(&vars) {
            *l = x[v as usize];
        }
        term.jacobian(e, &xl, &mut r, &mut jac);
        let gn = nalgebra::DMatrix::from_fn(n, n, |a, b| {
            w_gn * (0..m).map(|k| jac[k * n + a] * jac[k * n + b]).sum::<f64>()
        });
        let g = nalgebra::DMatrix::from_fn(n, n, |a, b| {
            gn[(a, b)] + 0.5 * (block[a * n + b] + block[b * n + a])
        });
        let eig = g.symmetric_eigen();
        if eig.eigenvalues.iter().all(|l| *l >= 0.0) {
            continue;
        }
        let clamped = eig.eigenvalues.map(|l| l.max(0.0));
        let projected = &eig.eigenvectors
            * nalgebra::DMatrix::from_diagonal(&clamped)
            * eig.eigenvectors.transpose();
        for a in 0..n {
            for b in 0..n {
                block[a * n + b] = projected[(a, b)] - gn[(a, b)];
            }
        }
    }
}

impl AugmentedLagrangian {
    /// Levenberg-Marquardt on L(x) with the constraint curvature added to J^T W J.
    fn newton_inner(
        &mut self,
        p: &mut ModelProblem,
        mut x: Vec<f64>,
    ) -> Result<Vec<f64>, argmin::core::Error> {
        // Damping and the indefiniteness of the exact matrix carry over from the last
        // inner iteration (and outer iteration): restarting at 1e-6 cost several rejected
        // factorizations per outer iteration.
        let mut damping = self.damping;
        let mut indefinite = false;
        let mut e_old = p.model.energy_at(&x);
        let mut curvature = Vec::new();
        for _ in 0..self.params.inner_iters {
            let t_assemble = Instant::now();
            p.assembler.assemble(&p.model, &x);
            let pattern = p.assembler.pattern().clone();
            let free = p.assembler.free_of_var().to_vec();
            // Exact Newton first; the per-element PSD projection when that is indefinite.
            let mut exact = p.assembler.matrix().to_vec();
            let mut projected = exact.clone();
            for (k, c) in p.model.constraints().to_vec().iter().enumerate() {
                // Half the Hessian of (mu/2)(c + lambda/mu)^2 beyond Gauss-Newton:
                // (lambda + mu c)/2 grad^2 c, matching the assembler's J^T W J scaling.
                let values = residual_values(c.as_ref(), &x);
                let w: Vec<f64> = values
                    .iter()
                    .zip(&self.lambda[k])
                    .map(|(ci, l)| 0.5 * (l + self.mu * ci))
                    .collect();
                constraint_curvature(c.as_ref(), &x, &w, &mut curvature);
                add_element_blocks(c.as_ref(), &curvature, &free, &pattern, &mut exact);
                project_element_hessians(c.as_ref(), &x, 0.5 * self.mu, &mut curvature);
                add_element_blocks(c.as_ref(), &curvature, &free, &pattern, &mut projected);
            }
            let (mut matrix, mut use_projection) = if indefinite {
                (projected.clone(), true)
            } else {
                (exact, false)
            };
            let rhs: Vec<f64> = p.assembler.gradient().iter().map(|g| -g).collect();
            p.timings.assemble += t_assemble.elapsed().as_secs_f64();
            let mut accepted = false;
            while damping < 1e12 {
                let mut damped = matrix.clone();
                for &d in &pattern.diag {
                    damped[d] += damping * matrix[d].abs().max(1e-12);
                }
                self.inner_iterations += 1;
                let solved = p.linear.solve(&pattern, &damped, &rhs);
                match &solved {
                    Ok((_, report)) => p.timings.add_solve(report),
                    // A failed factorization is a solve tried all the same.
                    Err(_) => p.timings.linear_solves += 1,
                }
                // An iterative solve that stops short (CG meets negative curvature) says
                // what a failed Cholesky says: the matrix is not positive definite.
                let solved = solved
                    .ok()
                    .filter(|(_, r)| r.pcg.map_or(true, |r| r.converged));
                let Some((dx, _)) = solved else {
                    if !use_projection {
                        // Indefinite: project the constraint curvature per element.
                        use_projection = true;
                        indefinite = true;
                        matrix = projected.clone();
                    } else {
                        damping *= 10.0;
                    }
                    continue;
                };
                // The full step, else a half or a quarter of it, before refactorizing with
                // more damping.
                let t_energy = Instant::now();
                let trial = [1.0, 0.5, 0.25].into_iter().find_map(|alpha| {
                    let mut x_try = x.clone();
                    let step: Vec<f64> = dx.iter().map(|d| alpha * d).collect();
                    p.assembler.add_step(&mut x_try, &step);
                    let e_try = p.model.energy_at(&x_try);
                    (e_try <= e_old).then_some((alpha, x_try, e_try))
                });
                p.timings.energy += t_energy.elapsed().as_secs_f64();
                let Some((alpha, x_new, e_new)) = trial else {
                    damping *= 10.0;
                    continue;
                };
                let done = (e_old - e_new) <= self.params.inner_rel_tol * e_old.abs();
                x = x_new;
                e_old = e_new;
                if alpha == 1.0 {
                    damping = (damping / 10.0).max(1e-9);
                }
                accepted = true;
                if done {
                    self.damping = damping.clamp(1e-9, 1e3);
                    return Ok(x);
                }
                break;
            }
            if !accepted {
                break;
            }
        }
        self.damping = damping.clamp(1e-9, 1e3);
        Ok(x)
    }
}

impl Solver<ModelProblem, ModelState> for AugmentedLagrangian {
    fn name(&self) -> &str {
        "augmented-lagrangian"
    }

    fn init(
        &mut self,
        problem: &mut Problem<ModelProblem>,
        mut state: ModelState,
    ) -> Result<(ModelState, Option<KV>), argmin::core::Error> {
        let p = problem_mut(problem, "augmented-lagrangian")?;
        let x = state
            .take_param()
            .unwrap_or_else(|| p.model.vars.values.clone());
        if p.model.constraints().is_empty() {
            return Err(
                Error::solver("augmented-lagrangian", "the model has no constraints").into(),
            );
        }
        self.mu = self.params.mu;
        self.lambda = p
            .model
            .constraints()
            .iter()
            .map(|c| vec![0.0; c.n_elements() * c.n_residuals()])
            .collect();
        self.penalties = p
            .model
            .constraints()
            .to_vec()
            .into_iter()
            .map(|c| {
                let shift = vec![0.0; c.n_elements() * c.n_residuals()];
                let name = format!("{PENALTY_PREFIX}{}", c.name());
                p.model.add_boxed(
                    self.mu / 2.0,
                    Box::new(ShiftedConstraint {
                        name,
                        constraint: c,
                        shift,
                    }),
                )
            })
            .collect();
        if let Some(initial) = self.initial_lambda.take() {
            let fits = initial.len() == self.lambda.len()
                && initial
                    .iter()
                    .zip(&self.lambda)
                    .all(|(a, b)| a.len() == b.len());
            if !fits {
                return Err(Error::solver(
                    "augmented-lagrangian",
                    "the initial multipliers do not match the constraints",
                )
                .into());
            }
            self.lambda = initial;
            self.install_penalties(&mut p.model);
        }
        // The penalties may couple variables the objective does not: rebuild the pattern.
        p.assembler = Assembler::new(&p.model);
        self.violation = violation(&p.model, &x);
        self.converged = false;
        let (e, kv) = self.kv(&p.model, &x);
        Ok((state.param(x).cost(e), Some(kv)))
    }

    fn next_iter(
        &mut self,
        problem: &mut Problem<ModelProblem>,
        mut state: ModelState,
    ) -> Result<(ModelState, Option<KV>), argmin::core::Error> {
        let x = state
            .take_param()
            .ok_or_else(|| Error::solver("augmented-lagrangian", "no parameters"))?;
        let e_old = state.get_cost();
        let mut inner = problem
            .problem
            .take()
            .ok_or_else(|| Error::solver("augmented-lagrangian", "problem missing"))?;
        let mut x = x;
        if let Some(restore) = &mut self.restore {
            self.restored += restore(&mut x);
        }
        inner.model.vars.values.clone_from(&x);
        let x_new = self.newton_inner(&mut inner, x)?;
        self.outer_done += 1;
        inner.model.vars.values.clone_from(&x_new);
        // Multiplier update lambda += mu c, and a larger mu when progress stalls.
        let previous = self.violation;
        for (k, lambda) in self.lambda.iter_mut().enumerate() {
            let c = residual_values(inner.model.constraints()[k].as_ref(), &x_new);
            for (l, ci) in lambda.iter_mut().zip(&c) {
                *l += self.mu * ci;
            }
        }
        self.violation = inner
            .model
            .constraints()
            .iter()
            .map(|c| max_abs_residual(c.as_ref(), &x_new))
            .fold(0.0, f64::max);
        if self.violation > self.params.progress * previous {
            if self.mu >= self.params.mu_max && self.violation >= 0.99 * previous {
                self.stalled += 1;
            }
            self.mu = (self.mu * self.params.mu_factor).min(self.params.mu_max);
        } else {
            self.stalled = 0;
        }
        self.install_penalties(&mut inner.model);
        let (e_new, kv) = self.kv(&inner.model, &x_new);
        let settled = (e_old - e_new).abs() <= self.params.rel_tol * e_new.abs().max(1e-300);
        self.converged = self.violation <= self.params.tol && settled;
        problem.problem = Some(inner);
        Ok((state.param(x_new).cost(e_new), Some(kv)))
    }

    fn terminate(&mut self, _state: &ModelState) -> TerminationStatus {
        if self.converged {
            TerminationStatus::Terminated(TerminationReason::SolverConverged)
        } else if self.outer_done > 0 && self.violation <= self.params.stop_violation {
            TerminationStatus::Terminated(TerminationReason::SolverExit(format!(
                "max violation {:.3e} below the stop_violation {:.1e}",
                self.violation, self.params.stop_violation
            )))
        } else if self.stalled >= MAX_STALLED {
            TerminationStatus::Terminated(TerminationReason::SolverExit(format!(
                "stalled: max violation {:.3e} at mu = {:.1e}",
                self.violation, self.mu
            )))
        } else {
            TerminationStatus::NotTerminated
        }
    }
}

/// Outcome of [`minimize_constrained`].
#[derive(Debug, Clone, Serialize)]
pub struct AlReport {
    pub outer_iterations: u64,
    pub objective: f64,
    pub max_violation: f64,
    pub converged: bool,
    pub termination: String,
}

/// Runs the augmented Lagrangian on `problem` (whose model holds the constraints) for at
/// most `max_outer` outer iterations; the penalty terms are removed from the energies
/// reported afterwards by weight 0.
pub fn minimize_constrained(
    problem: ModelProblem,
    params: AlParams,
    max_outer: u64,
    log: Option<super::EnergyLog>,
) -> crate::error::Result<(ModelProblem, AlReport)> {
    minimize_constrained_with(problem, AugmentedLagrangian::new(params), max_outer, log)
}

/// [`minimize_constrained`] with a configured solver (e.g. with a restoration).
pub fn minimize_constrained_with(
    problem: ModelProblem,
    solver: AugmentedLagrangian,
    max_outer: u64,
    log: Option<super::EnergyLog>,
) -> crate::error::Result<(ModelProblem, AlReport)> {
    let (mut problem, report) = minimize(problem, solver, max_outer, log)?;
    let x = problem.model.vars.values.clone();
    let max_violation = violation(&problem.model, &x);
    let objective = objective(&problem.model, &x);
    let ids: Vec<usize> = problem
        .model
        .terms()
        .iter()
        .enumerate()
        .filter(|(_, t)| t.term.name().starts_with(PENALTY_PREFIX))
        .map(|(k, _)| k)
        .collect();
    for k in ids {
        problem.model.set_weight(TermId(k), 0.0);
    }
    Ok((
        problem,
        AlReport {
            outer_iterations: report.iterations,
            objective,
            max_violation,
            converged: report.termination == TerminationReason::SolverConverged.text(),
            termination: report.termination,
        },
    ))
}
