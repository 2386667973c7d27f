//! Gauss-Newton / Levenberg-Marquardt on the residuals of any [`Model`], as an argmin
//! [`Solver`] run by argmin's [`Executor`]. Logging is an observer ([`EnergyLog`]), not
//! code inside the loop.
//!
//! Each iteration solves (J^T W J + lambda diag(J^T W J)) dx = -J^T W r with the model's
//! [`LinearSolver`], whose symbolic factorization is reused across iterations.

use super::backtracking::next_trial_length;
use super::{EnergyLog, LinearMethod, LinearSolver};
use crate::assembler::Assembler;
use crate::error::{Error, Result};
use crate::model::Model;
use argmin::core::{
    observers::ObserverMode, Executor, IterState, Problem, Solver, State, TerminationReason,
    TerminationStatus, KV,
};
use serde::Serialize;
use std::time::Instant;

/// The argmin state of these loops: the full variable vector and the energy.
pub type ModelState = IterState<Vec<f64>, (), (), (), (), f64>;

/// What argmin optimizes: a model with its assembler and linear solver.
pub struct ModelProblem {
    pub model: Model,
    pub assembler: Assembler,
    pub linear: LinearSolver,
    /// Where the solver's time went, summed over its iterations.
    pub timings: StepTimings,
    /// The multigrid's coarse operators assembled from the model's own terms on each coarse
    /// level (`None`: Galerkin products, or no multigrid).
    pub coarse: Option<Box<dyn CoarseOperators>>,
}

/// Operators of the multigrid's coarse levels assembled by rediscretization: the terms of
/// the model built on each coarse level's graph, linearized at the restriction of the
/// current iterate, in place of the Galerkin products P^T A P (the bend2d stage's
/// `coarse_operator = "rediscretized"`). Each is damped as the fine system is.
pub trait CoarseOperators: Send {
    /// Assembles every coarse level at the restriction of `x` (the fine model's variable
    /// values); `lambda` is the Levenberg-Marquardt damping of the diagonal (0: none).
    fn assemble(&mut self, x: &[f64], lambda: f64);
    /// The operators of the last [`Self::assemble`], level 1 first.
    fn operators(&self) -> Vec<(&crate::sparse::Pattern, &[f64])>;
}

/// Seconds spent in each part of the nonlinear iterations (reported per stage by
/// `bendfield bench`).
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct StepTimings {
    /// Filling J^T W J and J^T W r.
    pub assemble: f64,
    /// Factorizations and preconditioner setups.
    pub linear_setup: f64,
    /// Triangular solves and Krylov iterations.
    pub linear_solve: f64,
    /// Energy evaluations of trial points.
    pub energy: f64,
    /// Linear solves, and CG iterations summed over them (0 for direct solves).
    pub linear_solves: u64,
    pub cg_iterations: u64,
    /// The most CG iterations one solve took.
    pub cg_iterations_max: u64,
    /// Building the multigrid's pixel-graph hierarchy, once per stage.
    pub hierarchy: f64,
    /// Accepted Levenberg-Marquardt steps that were shortened ([`GaussNewton::backtracking`]),
    /// and steps rejected (each costs a fill and a solve).
    pub shortened_steps: u64,
    pub rejected_steps: u64,
}

impl StepTimings {
    /// Adds one linear solve's times (and its CG iterations, for the iterative solvers).
    pub fn add_solve(&mut self, report: &super::linear::LinearSolveReport) {
        self.linear_setup += report.factor_seconds;
        self.linear_solve += report.solve_seconds;
        self.linear_solves += 1;
        if let Some(r) = report.pcg {
            self.cg_iterations += r.iterations as u64;
            self.cg_iterations_max = self.cg_iterations_max.max(r.iterations as u64);
        }
    }
}

impl ModelProblem {
    /// Gives the linear solver the pixel graph's hierarchy for `linear = "multigrid"`
    /// (timed as `hierarchy`): `vars_of_node(k)` lists node k's B variables in the
    /// multigrid's order, each of which must be free (else `not_free` is the error).
    pub fn attach_multigrid<const B: usize>(
        &mut self,
        graph: &crate::domain::PixelGraph,
        strokes: &[crate::domain::StrokeConstraint],
        vars_of_node: impl Fn(u32) -> [u32; B],
        not_free: &str,
    ) -> crate::error::Result<()> {
        let t = Instant::now();
        let node_unknowns =
            node_unknowns(&self.assembler, graph.n_nodes(), vars_of_node, not_free)?;
        let linear = &mut self.linear;
        linear.multigrid_geometry = Some(super::multigrid::MultigridGeometry::new(
            graph,
            strokes,
            node_unknowns,
            &linear.multigrid_params,
        ));
        self.timings.hierarchy = t.elapsed().as_secs_f64();
        Ok(())
    }

    /// Builds the assembler (the sparsity pattern) for the model's current free variables.
    pub fn new(model: Model, method: LinearMethod) -> Self {
        let assembler = Assembler::new(&model);
        Self::with_assembler(model, assembler, method)
    }

    /// A problem on an assembler built for `model` (e.g. [`Assembler::with_node_blocks`]).
    pub fn with_assembler(model: Model, assembler: Assembler, method: LinearMethod) -> Self {
        ModelProblem {
            model,
            assembler,
            linear: LinearSolver::new(method),
            timings: StepTimings::default(),
            coarse: None,
        }
    }
}

/// Where node k's B variables (`vars_of_node(k)`, in the multigrid's order) are among the
/// free unknowns of `assembler`'s system, at B k + c; each must be free (else `not_free` is
/// the error).
pub fn node_unknowns<const B: usize>(
    assembler: &Assembler,
    n_nodes: usize,
    vars_of_node: impl Fn(u32) -> [u32; B],
    not_free: &str,
) -> crate::error::Result<Vec<u32>> {
    let free_of_var = assembler.free_of_var();
    let mut out = Vec::with_capacity(B * n_nodes);
    for k in 0..n_nodes as u32 {
        for var in vars_of_node(k) {
            let f = free_of_var[var as usize];
            if f == crate::domain::NONE {
                return Err(Error::input(not_free));
            }
            out.push(f);
        }
    }
    Ok(out)
}

/// Marquardt's damping of a system's diagonal: A_dd += lambda max(|A_dd|, 1e-12); nothing
/// for lambda = 0. `diag` holds the value position of each diagonal entry
/// ([`crate::sparse::Structure::diag`]); the values may be f64 or f32.
pub use crate::assembler::damp_diagonal;

/// Settings of the loop. `levenberg_marquardt = false` gives plain Gauss-Newton (every step
/// accepted), which is exact in one step on linear models.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct GaussNewton {
    pub levenberg_marquardt: bool,
    /// Initial damping, relative to the diagonal of J^T W J.
    pub lambda: f64,
    /// Damping is divided by this after an accepted step and multiplied after a rejected one.
    pub lambda_factor: f64,
    /// The damping never falls below this ([`LAMBDA_MIN`]): a rejected step then needs a few
    /// rises, not one per accepted step before it.
    pub lambda_min: f64,
    /// Shortened trials along a step that raised the energy before the step is rejected
    /// ([`BACKTRACKING_STEPS`]; 0: none).
    pub backtracking: usize,
    /// Converged when the energy decreases by less than `rel_tol * energy`.
    pub rel_tol: f64,
    /// Inexact steps for the iterative linear solvers ([`Forcing`]); None solves every
    /// step to the method's own tolerance.
    pub forcing: Option<Forcing>,
    #[serde(skip)]
    converged: bool,
    /// Relative energy decrease of the last accepted step.
    #[serde(skip)]
    last_decrease: Option<f64>,
}

/// The forcing terms of an inexact Newton method (after Eisenstat and Walker 1996): step k's
/// linear system is solved to the relative residual
///
///   eta_k = clamp(d_{k-1}^2, eta_min, eta_max),  d = (E_old - E_new) / E_old
///
/// of the last accepted step (eta_max for the first step), eta_min the method's own
/// tolerance. Far from the minimum a step's exact direction is no better than a rough one;
/// near it (small d) the steps are solved as tightly as without forcing, so the loop ends
/// where the exact one does.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Forcing {
    pub eta_max: f64,
}

/// Default of [`GaussNewton::lambda_min`]. Without a floor the damping fell by 10x after
/// each of refine3d's 25 accepted steps on vacuum l1 (to 1e-29, where it has no effect on
/// the diagonal), so the first step that raised the energy was rejected 24 times, each a
/// fill and a factorization (2.6 s), before the damping mattered again (docs/refine3d.md).
/// The bend2d stage takes at most 4 accepted steps per level from its 1e-4, so it never
/// reaches the floor.
pub const LAMBDA_MIN: f64 = 1e-9;

/// Default of [`GaussNewton::backtracking`]: a step that raises the energy is shortened
/// along its direction (a descent direction of the damped, positive definite model) up to
/// this many times, each one energy evaluation, before it is rejected and the system is
/// filled and solved again.
pub const BACKTRACKING_STEPS: usize = 4;

impl Default for GaussNewton {
    fn default() -> Self {
        GaussNewton {
            levenberg_marquardt: true,
            lambda: 1e-4,
            lambda_factor: 10.0,
            lambda_min: LAMBDA_MIN,
            backtracking: BACKTRACKING_STEPS,
            rel_tol: 1e-10,
            forcing: None,
            converged: false,
            last_decrease: None,
        }
    }
}

impl GaussNewton {
    /// The same loop, converged once a step lowers the energy by less than `rel_tol`
    /// relative.
    pub fn with_rel_tol(self, rel_tol: f64) -> Self {
        GaussNewton { rel_tol, ..self }
    }

    /// The same loop with another damping floor and number of shortened trials
    /// ([`GaussNewton::lambda_min`], [`GaussNewton::backtracking`]).
    pub fn with_safeguards(self, lambda_min: f64, backtracking: usize) -> Self {
        GaussNewton {
            lambda_min,
            backtracking,
            ..self
        }
    }

    /// The same loop with inexact linear solves ([`Forcing`]).
    pub fn with_forcing(self, forcing: Option<Forcing>) -> Self {
        GaussNewton { forcing, ..self }
    }

    pub fn gauss_newton() -> Self {
        GaussNewton {
            levenberg_marquardt: false,
            lambda: 0.0,
            ..Default::default()
        }
    }
}

/// Total energy at `x` and the key-value pairs the [`super::EnergyLog`] observer reads.
pub(crate) fn energy_kv(model: &Model, x: &[f64], lambda: f64) -> (f64, KV) {
    let energies = model.energies_at(x);
    let total: f64 = energies.iter().map(|e| e.energy).sum();
    let mut kv = KV::new();
    kv.insert("energy", total.into());
    kv.insert("lambda", lambda.into());
    for e in &energies {
        kv.insert(format!("term.{}", e.name), e.energy.into());
    }
    (total, kv)
}

/// The model problem inside argmin's wrapper (it is always there while a solver runs).
pub(crate) fn problem_mut<'a>(
    problem: &'a mut Problem<ModelProblem>,
    solver: &str,
) -> Result<&'a mut ModelProblem> {
    problem
        .problem
        .as_mut()
        .ok_or_else(|| Error::solver(solver, "problem missing"))
}

/// Whether an energy change from `e_old` to `e_new` is below `rel_tol` relative.
pub(crate) fn converged(e_old: f64, e_new: f64, rel_tol: f64) -> bool {
    (e_old - e_new).abs() <= rel_tol * e_old.abs().max(f64::MIN_POSITIVE)
}

impl Solver<ModelProblem, ModelState> for GaussNewton {
    fn name(&self) -> &str {
        if self.levenberg_marquardt {
            "levenberg-marquardt"
        } else {
            "gauss-newton"
        }
    }

    fn init(
        &mut self,
        problem: &mut Problem<ModelProblem>,
        mut state: ModelState,
    ) -> std::result::Result<(ModelState, Option<KV>), argmin::core::Error> {
        let p = problem_mut(problem, "gauss-newton")?;
        let x = state
            .take_param()
            .unwrap_or_else(|| p.model.vars.values.clone());
        let (e, kv) = energy_kv(&p.model, &x, self.lambda);
        self.converged = false;
        self.last_decrease = None;
        Ok((state.param(x).cost(e), Some(kv)))
    }

    fn next_iter(
        &mut self,
        problem: &mut Problem<ModelProblem>,
        mut state: ModelState,
    ) -> std::result::Result<(ModelState, Option<KV>), argmin::core::Error> {
        let p = problem_mut(problem, "gauss-newton")?;
        let x = state
            .take_param()
            .ok_or_else(|| Error::solver(self.name(), "no parameters"))?;
        let e_old = state.get_cost();
        let t = Instant::now();
        p.assembler.assemble(&p.model, &x);
        p.timings.assemble += t.elapsed().as_secs_f64();
        let rhs: Vec<f64> = p.assembler.gradient().iter().map(|g| -g).collect();
        let damping = if self.levenberg_marquardt {
            self.lambda
        } else {
            0.0
        };
        // Damped in place: every step fills the matrix again before it is read.
        p.assembler.damp_diagonal(damping);
        let exact = p.linear.method;
        if let (Some(f), Some(eta_min)) = (self.forcing, exact.tol()) {
            let eta = self.last_decrease.map_or(f.eta_max, |d| {
                (d * d).clamp(eta_min, f.eta_max.max(eta_min))
            });
            p.linear.method = exact.with_tol(eta);
        }
        if let Some(coarse) = p.coarse.as_mut() {
            let t = Instant::now();
            coarse.assemble(&x, damping);
            p.timings.linear_setup += t.elapsed().as_secs_f64();
        }
        let operators = p.coarse.as_ref().map(|c| c.operators());
        let solved = p.linear.solve_values(
            p.assembler.structure(),
            p.assembler.values(),
            &rhs,
            operators.as_deref(),
        );
        p.linear.method = exact;
        let (dx, report) = solved?;
        p.timings.add_solve(&report);
        let mut x_new = x.clone();
        p.assembler.add_step(&mut x_new, &dx);
        let t = Instant::now();
        let mut e_new = p.model.energy_at(&x_new);
        // A step that raised the energy, shortened along its direction
        // ([`super::backtracking`]).
        let mut step = 1.0;
        if self.levenberg_marquardt && e_new > e_old && self.backtracking > 0 {
            let predicted: f64 = rhs.iter().zip(&dx).map(|(a, b)| a * b).sum();
            let mut e_trial = e_new;
            let mut scaled = vec![0.0; dx.len()];
            for _ in 0..self.backtracking {
                step = next_trial_length(e_old, predicted, step, e_trial);
                scaled.iter_mut().zip(&dx).for_each(|(s, d)| *s = step * d);
                let mut x_try = x.clone();
                p.assembler.add_step(&mut x_try, &scaled);
                e_trial = p.model.energy_at(&x_try);
                if e_trial < e_old {
                    (x_new, e_new) = (x_try, e_trial);
                    break;
                }
            }
        }
        p.timings.energy += t.elapsed().as_secs_f64();
        let accept = !self.levenberg_marquardt || e_new <= e_old;
        let shortened = accept && step < 1.0;
        p.timings.shortened_steps += u64::from(shortened);
        p.timings.rejected_steps += u64::from(!accept);
        let (x_next, e_next) = if accept { (x_new, e_new) } else { (x, e_old) };
        if self.levenberg_marquardt {
            // A shortened step keeps the damping where it was.
            self.lambda = if shortened {
                self.lambda
            } else if accept {
                (self.lambda / self.lambda_factor).max(self.lambda_min)
            } else {
                self.lambda * self.lambda_factor
            };
        }
        if accept {
            self.last_decrease = Some((e_old - e_new).abs() / e_old.abs().max(f64::MIN_POSITIVE));
        }
        // A shortened step's small gain says nothing of convergence.
        if accept && !shortened && converged(e_old, e_new, self.rel_tol) {
            self.converged = true;
        }
        if !accept && self.lambda > 1e12 {
            self.converged = true; // no descent direction left at machine precision
        }
        let (_, kv) = energy_kv(&p.model, &x_next, self.lambda);
        Ok((state.param(x_next).cost(e_next), Some(kv)))
    }

    fn terminate(&mut self, _state: &ModelState) -> TerminationStatus {
        if self.converged {
            TerminationStatus::Terminated(TerminationReason::SolverConverged)
        } else {
            TerminationStatus::NotTerminated
        }
    }
}

/// Outcome of a nonlinear run.
#[derive(Debug, Clone, Serialize)]
pub struct GaussNewtonReport {
    pub solver: String,
    pub iterations: u64,
    pub energy: f64,
    pub termination: String,
    pub symbolic_factorizations: usize,
}

/// Runs `solver` on `problem` for at most `max_iters` iterations with `log` observing every
/// iteration, and writes the result back into the model's variables.
pub fn minimize<S: Solver<ModelProblem, ModelState>>(
    problem: ModelProblem,
    solver: S,
    max_iters: u64,
    log: Option<EnergyLog>,
) -> Result<(ModelProblem, GaussNewtonReport)> {
    let name = solver.name().to_string();
    let x0 = problem.model.vars.values.clone();
    let mut exec = Executor::new(problem, solver).configure(|s| s.param(x0).max_iters(max_iters));
    if let Some(log) = log {
        exec = exec.add_observer(log, ObserverMode::Always);
    }
    // A solver error of ours raised inside an iteration keeps its stage chain; any other
    // error becomes this solver's.
    let result = exec.run().map_err(|e| match e.downcast::<Error>() {
        Ok(ours @ Error::Solver { .. }) => ours.in_stage(&name),
        Ok(other) => Error::solver(name.as_str(), other.to_string()),
        Err(e) => Error::solver(name.as_str(), e.to_string()),
    })?;
    let state = result.state();
    let iterations = state.get_iter();
    let energy = state.get_cost();
    let termination = state
        .get_termination_reason()
        .map(|r| r.text().to_string())
        .unwrap_or_else(|| "running".into());
    let x = state.get_param().cloned();
    let mut problem = result
        .problem
        .problem
        .ok_or_else(|| Error::solver(name.as_str(), "problem lost by the executor"))?;
    if let Some(x) = x {
        problem.model.vars.values = x;
    }
    let report = GaussNewtonReport {
        solver: name,
        iterations,
        energy,
        termination,
        symbolic_factorizations: problem.linear.cholesky.symbolic_factorizations,
    };
    Ok((problem, report))
}
