//! Block coordinate descent as an argmin [`Solver`]: the unknowns are split into groups
//! (e.g. u and v of a cross field); each iteration takes one Gauss-Newton step on each
//! group in turn with the other groups fixed. When every residual is affine in each group
//! separately (bilinear energies such as Eq. 6), each step is the exact minimizer over its
//! group, so the energy never increases, and each linear system has only the unknowns of
//! one group (half the size, a quarter of the fill for two groups).

use super::gauss_newton::{converged, energy_kv, problem_mut, ModelProblem, ModelState};
use super::{LinearMethod, LinearSolver};
use crate::assembler::Assembler;
use crate::error::Error;
use crate::model::Model;
use crate::variables::Block;
use argmin::core::{Problem, Solver, TerminationReason, TerminationStatus, KV};

/// One group: its assembler (built with the other groups fixed) and linear solver.
struct Group {
    assembler: Assembler,
    linear: LinearSolver,
}

pub struct AlternatingBlocks {
    groups: Vec<Group>,
    /// Converged when the energy decreases by less than `rel_tol * energy` in an iteration.
    pub rel_tol: f64,
    converged: bool,
}

impl AlternatingBlocks {
    /// Builds one assembler per group of blocks, each with every other block fixed. The
    /// model's own fixed flags are restored afterwards.
    pub fn new(model: &mut Model, groups: &[Vec<Block>], method: LinearMethod) -> Self {
        let saved = model.vars.fixed_flags().to_vec();
        let all: Vec<Block> = groups.iter().flatten().copied().collect();
        let built = groups
            .iter()
            .map(|g| {
                for b in &all {
                    model.vars.set_block_fixed(*b, !g.contains(b));
                }
                Group {
                    assembler: Assembler::new(model),
                    linear: LinearSolver::new(method),
                }
            })
            .collect();
        for (v, f) in saved.into_iter().enumerate() {
            model.vars.set_fixed(v as u32, f);
        }
        AlternatingBlocks {
            groups: built,
            rel_tol: 1e-6,
            converged: false,
        }
    }
}

impl Solver<ModelProblem, ModelState> for AlternatingBlocks {
    fn name(&self) -> &str {
        "alternating-blocks"
    }

    fn init(
        &mut self,
        problem: &mut Problem<ModelProblem>,
        mut state: ModelState,
    ) -> Result<(ModelState, Option<KV>), argmin::core::Error> {
        let p = problem_mut(problem, "alternating")?;
        let x = state
            .take_param()
            .unwrap_or_else(|| p.model.vars.values.clone());
        let (e, kv) = energy_kv(&p.model, &x, 0.0);
        Ok((state.param(x).cost(e), Some(kv)))
    }

    fn next_iter(
        &mut self,
        problem: &mut Problem<ModelProblem>,
        mut state: ModelState,
    ) -> Result<(ModelState, Option<KV>), argmin::core::Error> {
        let p = problem_mut(problem, "alternating")?;
        let x = state
            .take_param()
            .ok_or_else(|| Error::solver("alternating", "no parameters"))?;
        let e_old = state.get_cost();
        p.model.vars.values.clone_from(&x);
        for g in &mut self.groups {
            g.linear.minimize_linear(&mut p.model, &mut g.assembler)?;
        }
        let x_new = p.model.vars.values.clone();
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
