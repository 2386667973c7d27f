//! Iterated quadratic approximation as an argmin [`Solver`]: at each iteration the
//! model's nonlinear terms are replaced by linear ones frozen at the current point (a
//! caller-supplied `refreeze`), and the resulting linear least-squares problem is solved
//! exactly. This is the scheme the paper uses for Eq. 6 ("iterating the optimization of
//! the quadratic approximation"); which factor gets frozen is up to `refreeze`.
//!
//! Energies are reported at the linearization point, where the frozen residuals equal the
//! true ones, so the log shows the true energy of every iterate.

use super::gauss_newton::{converged, energy_kv, problem_mut, ModelProblem, ModelState};
use crate::error::Error;
use crate::model::Model;
use argmin::core::{Problem, Solver, TerminationReason, TerminationStatus, KV};

/// Replaces the frozen terms of a model by their linearization at `x`.
pub type Refreeze = Box<dyn FnMut(&mut Model, &[f64]) + Send>;

pub struct FrozenIteration {
    refreeze: Refreeze,
    /// Converged when the energy decreases by less than `rel_tol * energy`.
    pub rel_tol: f64,
    converged: bool,
}

impl FrozenIteration {
    pub fn new(refreeze: Refreeze) -> Self {
        FrozenIteration {
            refreeze,
            rel_tol: 1e-6,
            converged: false,
        }
    }
}

impl Solver<ModelProblem, ModelState> for FrozenIteration {
    fn name(&self) -> &str {
        "frozen-quadratic"
    }

    fn init(
        &mut self,
        problem: &mut Problem<ModelProblem>,
        mut state: ModelState,
    ) -> Result<(ModelState, Option<KV>), argmin::core::Error> {
        let p = problem_mut(problem, "frozen")?;
        let x = state
            .take_param()
            .unwrap_or_else(|| p.model.vars.values.clone());
        (self.refreeze)(&mut p.model, &x);
        let (e, kv) = energy_kv(&p.model, &x, 0.0);
        Ok((state.param(x).cost(e), Some(kv)))
    }

    fn next_iter(
        &mut self,
        problem: &mut Problem<ModelProblem>,
        mut state: ModelState,
    ) -> Result<(ModelState, Option<KV>), argmin::core::Error> {
        let p = problem_mut(problem, "frozen")?;
        let x = state
            .take_param()
            .ok_or_else(|| Error::solver("frozen", "no parameters"))?;
        let e_old = state.get_cost();
        (self.refreeze)(&mut p.model, &x);
        p.model.vars.values.clone_from(&x);
        p.linear.minimize_linear(&mut p.model, &mut p.assembler)?;
        let x_new = p.model.vars.values.clone();
        (self.refreeze)(&mut p.model, &x_new);
        let (e_new, kv) = energy_kv(&p.model, &x_new, 0.0);
        if converged(e_old, e_new, self.rel_tol) {
            self.converged = true;
        }
        Ok((state.param(x_new).cost(e_new), Some(kv)))
    }

    fn terminate(&mut self, _state: &ModelState) -> TerminationStatus {
        if self.converged {
            TerminationStatus::Terminated(TerminationReason::SolverConverged)
        } else {
            TerminationStatus::NotTerminated
        }
    }
}
