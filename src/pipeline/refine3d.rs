//! The full 3D refinement (issue 13): after Eq. 4, minimize the 3D bend energy over all
//! six components of the cross (Sec. 5.2: "a minimizer of E_alpha(U, V) subject to
//! |U| = |V| = 1, U . V = 0 ... where the 2D strokes locally align to the 2D projection
//! of U or V"), started from the normalized bend3d result. Eq. 4 fixes the image-plane
//! parts (u, v), so the angle error of the 2D field becomes tilt error; here they are
//! free, held only by the strokes and a weak pull toward the 2D BendField.
//!
//! Unknowns: blocks `U` and `V` of dimension 3 per node, in each node's chart. Two solvers
//! (the spec's `kind`):
//! - `augmented_lagrangian`: the six components free, the constraints (`unit_length`,
//!   `frame_orthogonality`) to the augmented Lagrangian with its inner
//!   Levenberg-Marquardt, as in bend3d;
//! - `rotations`: one rotation vector per node, U = Exp(omega) U0, V = Exp(omega) V0
//!   ([`crate::terms::rotation_chart`]), Levenberg-Marquardt on the 3 unknowns per node;
//!   the constraints hold by construction and are only checked at the end.

use crate::domain::{PixelGraph, StrokeConstraint};
use crate::error::{Error, Result};
use crate::model::{residual_values, Model};
use crate::record::StageRecord;
use crate::solvers::augmented_lagrangian::{
    minimize_constrained_with, AlParams, AlReport, AugmentedLagrangian, PENALTY_PREFIX,
};
use crate::solvers::gauss_newton::{minimize, GaussNewton, ModelProblem};
use crate::solvers::{EnergyLog, IterationRecord, LinearChoice};
use crate::term_kind::{StageContext, StageModel};
use crate::variables::Variables;
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// max |c| the stage must reach over its constraints (the tolerance).
pub const FRAME_TOL: f64 = 1e-6;

/// Iterations of the `rotations` solver's Levenberg-Marquardt loop at most.
pub const ROTATION_ITERATIONS: u64 = 100;
/// The `rotations` solver stops once a step lowers the energy by less than this fraction.
/// Gauss-Newton's tail is linear here (a nonzero-residual problem): on the 400 px
/// ground-truth cylinder 1e-5 stops after 22 iterations instead of 39 (1e-7) with the
/// energy 0.0035% higher and the same normals to 0.001 deg; on bag l1 after 7 instead of
/// 84, 0.09% higher, median against the authors' normals 10.63 against 10.61 deg
/// (docs/refine3d.md, "One rotation per pixel").
pub const ROTATION_PLATEAU: f64 = 1e-5;

/// How the refine3d stage keeps the cross an orthonormal frame (the spec's solver kind).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Refine3dSolver {
    /// Six components per node and the frame constraints to an augmented Lagrangian.
    #[default]
    AugmentedLagrangian,
    /// One rotation per node ([`crate::terms::rotation_chart`]): the frame exactly.
    Rotations,
}

impl Refine3dSolver {
    /// The solver of a spec's `kind` word.
    pub fn from_word(kind: &str) -> Option<Self> {
        match kind {
            "augmented_lagrangian" => Some(Refine3dSolver::AugmentedLagrangian),
            "rotations" => Some(Refine3dSolver::Rotations),
            _ => None,
        }
    }
}

/// Settings of the refine3d stage: the spec's `solver` table (its `kind` is
/// [`Self::solver`]). The `Default` impl is the only place their defaults are written.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Refine3dParams {
    /// The spec's solver kind.
    #[serde(skip)]
    pub solver: Refine3dSolver,
    /// Outer iterations of the augmented Lagrangian.
    pub max_outer: u64,
    /// Levenberg-Marquardt iterations per outer iteration.
    pub inner_iters: u64,
    /// Linear solver of the inner Levenberg-Marquardt steps.
    pub linear: LinearChoice,
    /// Relative residual tolerance of the iterative linear solvers.
    pub linear_tol: f64,
    /// `rotations`: Levenberg-Marquardt iterations at most ([`ROTATION_ITERATIONS`]).
    pub iterations: u64,
    /// `rotations`: stop once a step lowers the energy by less than this fraction
    /// ([`ROTATION_PLATEAU`]).
    pub plateau: f64,
    /// `rotations`: the least damping of the Levenberg-Marquardt steps
    /// ([`crate::solvers::gauss_newton::LAMBDA_MIN`]).
    pub lambda_min: f64,
    /// `rotations`: shortened trials along a step that raised the energy before it is
    /// rejected ([`crate::solvers::gauss_newton::BACKTRACKING_STEPS`]; 0: none).
    pub backtracking: u64,
}

impl Default for Refine3dParams {
    fn default() -> Self {
        Refine3dParams {
            max_outer: 30,
            inner_iters: 10,
            solver: Refine3dSolver::default(),
            linear: LinearChoice::Cholesky,
            linear_tol: 1e-8,
            iterations: ROTATION_ITERATIONS,
            plateau: ROTATION_PLATEAU,
            lambda_min: crate::solvers::gauss_newton::LAMBDA_MIN,
            backtracking: crate::solvers::gauss_newton::BACKTRACKING_STEPS as u64,
        }
    }
}

impl Refine3dParams {
    /// One line per setting, for `bendfield energies` and docs/spec_reference.md.
    pub const DOCS: &'static [(&'static str, &'static str)] = &[
        (
            "max_outer",
            "augmented_lagrangian: outer iterations of the augmented Lagrangian",
        ),
        (
            "inner_iters",
            "augmented_lagrangian: Levenberg-Marquardt iterations per outer iteration",
        ),
        (
            "linear",
            "linear solver of the Levenberg-Marquardt steps: cholesky, pcg or amg",
        ),
        ("linear_tol", "relative residual tolerance of pcg and amg"),
        (
            "iterations",
            "rotations: Levenberg-Marquardt iterations at most",
        ),
        (
            "plateau",
            "rotations: stop once a step lowers the energy by less than this fraction",
        ),
        (
            "lambda_min",
            "rotations: the least Levenberg-Marquardt damping (relative to the diagonal); the damping falls 10x after each full step down to it, so a rejected step needs few rises (0: no floor)",
        ),
        (
            "backtracking",
            "rotations: shortened trials along a step that raised the energy (each at the minimum of the quadratic through the energy, its slope and the last trial, within 0.1-0.5 of the last length) before the step is rejected and the system filled and solved again; 0: none",
        ),
    ];

    fn al(&self) -> AlParams {
        AlParams {
            tol: FRAME_TOL / 10.0,
            inner_iters: self.inner_iters,
            ..Default::default()
        }
    }
}

/// The refined unit 3D cross per node (in each node's chart) and what the stage did.
pub struct Refine3dResult {
    pub uu: Vec<[f64; 3]>,
    pub vv: Vec<[f64; 3]>,
    pub record: StageRecord,
    pub history: Vec<IterationRecord>,
    pub report: AlReport,
}

fn unit(a: [f64; 3]) -> [f64; 3] {
    let len = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
    if len > 1e-300 {
        a.map(|c| c / len)
    } else {
        a
    }
}

/// Refines the 3D cross (`uu0`, `vv0`, e.g. bend3d's result, normalized here) over all six
/// components (each node's cross in its chart); `constraints`: the stroke constraints.
/// The data of `projected_directions` is the start's projections (`StageContext::u`, `v`).
pub fn refine3d(
    graph: &PixelGraph,
    constraints: &[StrokeConstraint],
    uu0: &[[f64; 3]],
    vv0: &[[f64; 3]],
    params: &Refine3dParams,
    terms: &StageModel,
) -> Result<Refine3dResult> {
    let t0 = Instant::now();
    let n = graph.n_nodes();
    let mut vars = Variables::new(n);
    let ub = vars.add_block("U", 3);
    let vb = vars.add_block("V", 3);
    for k in 0..n {
        vars.block_values_mut(ub)[3 * k..3 * k + 3].copy_from_slice(&unit(uu0[k]));
        vars.block_values_mut(vb)[3 * k..3 * k + 3].copy_from_slice(&unit(vv0[k]));
    }
    let projection = |b: crate::variables::Block, vars: &Variables| -> Vec<f64> {
        vars.block_values(b)
            .chunks(3)
            .flat_map(|c| [c[0], c[1]])
            .collect()
    };
    let (u, v) = (projection(ub, &vars), projection(vb, &vars));
    let mut model = Model::new(vars);
    let ctx = StageContext {
        stage: "refine3d",
        name: "",
        graph,
        blocks: &[("U", ub), ("V", vb)],
        constraints,
        u: &u,
        v: &v,
        normals: &[],
        param: None,
    };
    terms.build_into(&mut model, &ctx)?;
    for needed in [
        crate::terms::orthonormal_frame::UNIT_LENGTH.kind,
        crate::terms::orthonormal_frame::ORTHOGONALITY.kind,
    ] {
        if !terms.has_constraint(needed) {
            return Err(Error::input(format!(
                "stage refine3d: the 3D cross must stay an orthonormal frame: add {needed:?} to its constraints = [\"unit_length\", \"frame_orthogonality\"]"
            )));
        }
    }
    let energy_before = model.energies();
    if params.solver == Refine3dSolver::Rotations {
        return refine_by_rotations(graph, model, ub, vb, energy_before, params, t0);
    }
    let log = EnergyLog::new(
        model
            .terms()
            .iter()
            .map(|t| t.name.clone())
            .chain(
                model
                    .constraints()
                    .iter()
                    .map(|c| format!("{PENALTY_PREFIX}{}", c.name())),
            )
            .collect(),
    );
    let mut problem = ModelProblem::new(model, params.linear.method(params.linear_tol));
    let (coords, class) =
        crate::variables::unknown_pixels(graph, &problem.model.vars, problem.assembler.free_vars());
    problem.linear.cholesky.set_coordinates(coords, class);
    let solver = AugmentedLagrangian::new(params.al());
    let (problem, report) =
        minimize_constrained_with(problem, solver, params.max_outer, Some(log.clone()))?;
    let x = problem.model.vars.values.clone();
    if !(report.max_violation <= FRAME_TOL) {
        // The worst node over every constraint term (each has its residuals per node).
        let mut worst = (0usize, 0.0f64, "");
        for c in problem.model.constraints() {
            let m = c.n_residuals();
            for (i, r) in residual_values(c.as_ref(), &x).iter().enumerate() {
                if r.abs() > worst.1 || r.is_nan() {
                    worst = (i / m, r.abs(), c.name());
                }
            }
        }
        return Err(Error::solver(
            "refine3d",
            format!(
                "the augmented Lagrangian stopped after outer iteration {} ({}) with max |c| = {:.3e} ({} at pixel {:?}), above the tolerance {FRAME_TOL:e}; no normals were written",
                report.outer_iterations,
                report.termination,
                report.max_violation,
                worst.2,
                graph.pixel(worst.0 as u32)
            ),
        ));
    }
    let at = |b: crate::variables::Block, k: usize| {
        let s = &problem.model.vars.block_values(b)[3 * k..3 * k + 3];
        unit([s[0], s[1], s[2]])
    };
    let uu = (0..n).map(|k| at(ub, k)).collect();
    let vv = (0..n).map(|k| at(vb, k)).collect();
    let energy_after = problem
        .model
        .energies()
        .into_iter()
        .filter(|e| !e.name.starts_with(PENALTY_PREFIX))
        .collect();
    let record = StageRecord {
        name: "refine3d".into(),
        solver: format!(
            "augmented-lagrangian ({} outer iterations, {}) + levenberg-marquardt",
            report.outer_iterations, report.termination
        ),
        unknowns: 6 * n,
        energy_before,
        energy_after,
        iterations: report.outer_iterations,
        max_constraint_violation: Some(report.max_violation),
        seconds: [("total".to_string(), t0.elapsed().as_secs_f64())].into(),

        ..Default::default()
    };
    Ok(Refine3dResult {
        uu,
        vv,
        record,
        history: log.snapshot(),
        report,
    })
}

/// The `rotations` solver: the stage's terms rewrapped over one rotation vector per node
/// (started at zero, i.e. at the normalized start frame), Levenberg-Marquardt to the
/// plateau; the model's constraints are evaluated on the result.
fn refine_by_rotations(
    graph: &PixelGraph,
    model: Model,
    ub: crate::variables::Block,
    vb: crate::variables::Block,
    energy_before: Vec<crate::model::TermEnergy>,
    params: &Refine3dParams,
    t0: Instant,
) -> Result<Refine3dResult> {
    use crate::terms::rotation_chart::{FrameLayout, RotationChart};
    let n = graph.n_nodes();
    let (vars, terms, constraints) = model.into_parts();
    let start: Vec<[f64; 6]> = vars
        .block_values(ub)
        .chunks_exact(3)
        .zip(vars.block_values(vb).chunks_exact(3))
        .map(|(u, v)| [u[0], u[1], u[2], v[0], v[1], v[2]])
        .collect();
    let mut rotations = Variables::new(n);
    let omega = rotations.add_block("omega", 3);
    let layout = FrameLayout {
        uu: ub,
        vv: vb,
        omega,
        start: std::sync::Arc::new(start),
    };
    let mut rmodel = Model::new(rotations);
    for t in terms {
        let chart = RotationChart::new(t.term, layout.clone())
            .map_err(|e| Error::input(format!("stage refine3d, solver rotations: {e}")))?;
        rmodel.add_named(&t.name, t.weight, Box::new(chart));
    }
    let log = EnergyLog::new(rmodel.terms().iter().map(|t| t.name.clone()).collect());
    let mut problem = ModelProblem::new(rmodel, params.linear.method(params.linear_tol));
    let (coords, class) =
        crate::variables::unknown_pixels(graph, &problem.model.vars, problem.assembler.free_vars());
    problem.linear.cholesky.set_coordinates(coords, class);
    let (problem, report) = minimize(
        problem,
        GaussNewton::default()
            .with_rel_tol(params.plateau)
            .with_safeguards(params.lambda_min, params.backtracking as usize),
        params.iterations,
        Some(log.clone()),
    )?;
    let w = problem.model.vars.block_values(omega);
    let (uu, vv): (Vec<[f64; 3]>, Vec<[f64; 3]>) = (0..n)
        .map(|k| layout.frame(k as u32, [w[3 * k], w[3 * k + 1], w[3 * k + 2]]))
        .unzip();
    // The constraints on the frames themselves (they hold by construction: rounding only).
    let mut x = vars.values.clone();
    for k in 0..n {
        x[ub.offset + 3 * k..ub.offset + 3 * k + 3].copy_from_slice(&uu[k]);
        x[vb.offset + 3 * k..vb.offset + 3 * k + 3].copy_from_slice(&vv[k]);
    }
    let max_violation = constraints
        .iter()
        .map(|c| crate::model::max_abs_residual(c.as_ref(), &x))
        .fold(0.0f64, f64::max);
    if !(max_violation <= FRAME_TOL) {
        return Err(Error::solver(
            "refine3d",
            format!(
                "after {} Levenberg-Marquardt iterations over rotations the frame constraints are off by {max_violation:.3e}, above the tolerance {FRAME_TOL:e} (a non-finite rotation?); no normals were written",
                report.iterations
            ),
        ));
    }
    let record = StageRecord {
        name: "refine3d".into(),
        solver: format!(
            "levenberg-marquardt over one rotation per node ({} iterations, {})",
            report.iterations, report.termination
        ),
        unknowns: 3 * n,
        energy_before,
        energy_after: problem.model.energies(),
        iterations: report.iterations,
        max_constraint_violation: Some(max_violation),
        seconds: [
            ("total", t0.elapsed().as_secs_f64()),
            ("assemble", problem.timings.assemble),
            ("linear_setup", problem.timings.linear_setup),
            ("linear_solve", problem.timings.linear_solve),
            ("energy", problem.timings.energy),
            ("shortened_steps", problem.timings.shortened_steps as f64),
            ("rejected_steps", problem.timings.rejected_steps as f64),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_string(), v))
        .collect(),
        ..Default::default()
    };
    Ok(Refine3dResult {
        uu,
        vv,
        record,
        history: log.snapshot(),
        report: AlReport {
            outer_iterations: report.iterations,
            objective: report.energy,
            max_violation,
            // Stopped at the plateau, not at the iteration cap.
            converged: report.iterations < params.iterations,
            termination: report.termination,
        },
    })
}
