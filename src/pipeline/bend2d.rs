//! The 2D BendField stage (Algorithm step 2(ii), Eq. 6):
//! E_vector = E_bend2D + w_strokes E_strokes + eps_h E_h over free-length (u, v), from the
//! harmonic cross field, with its transition functions held fixed.

use crate::domain::PixelGraph;
use crate::error::{Error, Result};
use crate::model::{Model, TermId};
use crate::record::StageRecord;
use crate::solvers::alternating::AlternatingBlocks;
use crate::solvers::frozen::FrozenIteration;
use crate::solvers::gauss_newton::{minimize, GaussNewton, ModelProblem};
use crate::solvers::{EnergyLog, IterationRecord, LinearChoice};
use crate::term_kind::{StageContext, StageModel};
use crate::terms::vector_strokes::StrokeConstraint;
use crate::terms::{Bend2d, Bend2dMode};
use crate::variables::{Block, Variables};
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// eps_h of Eq. 6: the weak harmonic regularization used for all the paper's results.
pub const EPS_H: f64 = 0.1;
/// Iterations of Eq. 6 in the paper (Table I).
pub const BEND2D_ITERATIONS: u64 = 10;
/// The plateau of Table I ("the energy decreases quickly during the first 3 iterations,
/// then converges to a plateau value"): iterations stop once one decreases E_vector by
/// less than this fraction. Levenberg-Marquardt reaches it in 3-5 steps on the GT scenes,
/// where iterations 5-10 changed E_vector by less than 1e-5 relative and the direction
/// error by less than 0.01 deg (docs/bend2d_solvers.md).
pub const BEND2D_PLATEAU: f64 = 1e-4;

/// How E_vector is minimized (compared in docs/bend2d_solvers.md).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Bend2dSolver {
    /// Iterated quadratic approximation, direction fields frozen.
    FrozenDirections,
    /// Iterated quadratic approximation, differentiated fields frozen.
    FrozenDerivatives,
    /// Levenberg-Marquardt on the true bilinear residuals.
    #[default]
    GaussNewton,
    /// Exact minimization over u with v fixed, then over v with u fixed (the energy is
    /// quadratic in each): two-unknown systems, monotone.
    Alternating,
}

impl Bend2dSolver {
    /// The spec's solver kinds, in the order of the variants.
    pub const WORDS: &'static [&'static str] = &[
        "frozen_directions",
        "frozen_derivatives",
        "gauss_newton",
        "alternating",
    ];

    /// The spec's name of this solver.
    pub fn word(self) -> &'static str {
        match self {
            Bend2dSolver::FrozenDirections => "frozen_directions",
            Bend2dSolver::FrozenDerivatives => "frozen_derivatives",
            Bend2dSolver::GaussNewton => "gauss_newton",
            Bend2dSolver::Alternating => "alternating",
        }
    }
}

/// Settings of the bend2d stage: the spec's `solver` table (its `kind` is [`Self::solver`]).
/// The `Default` impl is the only place their defaults are written.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Bend2dParams {
    /// The spec's solver kind.
    #[serde(skip)]
    pub solver: Bend2dSolver,
    /// Iterations of the solver (Table I).
    pub iterations: u64,
    /// Relative energy decrease below which the iterations stop ([`BEND2D_PLATEAU`]).
    pub plateau: f64,
    /// Linear solver of each step.
    pub linear: LinearChoice,
    /// Relative residual tolerance of the iterative linear solvers.
    pub linear_tol: f64,
}

impl Default for Bend2dParams {
    fn default() -> Self {
        Bend2dParams {
            solver: Bend2dSolver::GaussNewton,
            iterations: BEND2D_ITERATIONS,
            plateau: BEND2D_PLATEAU,
            linear: LinearChoice::Cholesky,
            linear_tol: 1e-4,
        }
    }
}

impl Bend2dParams {
    /// One line per setting, for `bendfield energies` and docs/spec_reference.md.
    pub const DOCS: &'static [(&'static str, &'static str)] = &[
        ("iterations", "iterations of the Eq. 6 solver (Table I)"),
        (
            "plateau",
            "stop once an iteration lowers E_vector by less than this fraction",
        ),
        ("linear", "linear solver of each step: cholesky, pcg or amg"),
        ("linear_tol", "relative residual tolerance of pcg and amg"),
    ];
}

/// The refined field and what the stage did.
pub struct Bend2dResult {
    pub u: Vec<f64>,
    pub v: Vec<f64>,
    pub record: StageRecord,
    pub history: Vec<IterationRecord>,
}

struct Blocks {
    u: Block,
    v: Block,
    /// The E_bend2D term, which the frozen solvers replace by its quadratic approximations.
    bend: Option<TermId>,
}

fn build(
    graph: &PixelGraph,
    constraints: &[StrokeConstraint],
    u0: &[f64],
    v0: &[f64],
    terms: &StageModel,
) -> Result<(Model, Blocks)> {
    let mut vars = Variables::new(graph.n_nodes());
    let u = vars.add_block("u", 2);
    let v = vars.add_block("v", 2);
    vars.block_values_mut(u).copy_from_slice(u0);
    vars.block_values_mut(v).copy_from_slice(v0);
    let mut model = Model::new(vars);
    let ctx = StageContext {
        stage: "bend2d",
        name: "",
        graph,
        blocks: &[("u", u), ("v", v)],
        constraints,
        u: &[],
        v: &[],
        normals: &[],
        param: None,
    };
    let built = terms.build_into(&mut model, &ctx)?;
    let bend = built
        .iter()
        .find(|b| b.spec.kind.kind() == crate::terms::bend2d::KIND.kind)
        .map(|b| b.id);
    Ok((model, Blocks { u, v, bend }))
}

fn pairs(values: &[f64]) -> Vec<[f64; 2]> {
    values.chunks(2).map(|c| [c[0], c[1]]).collect()
}

/// Minimizes Eq. 6 from (u0, v0) (per node, (x, y) pairs) on `graph`, whose edges hold the
/// transitions of the harmonic stage.
pub fn bend2d(
    graph: &PixelGraph,
    constraints: &[StrokeConstraint],
    u0: &[f64],
    v0: &[f64],
    params: &Bend2dParams,
    terms: &StageModel,
) -> Result<Bend2dResult> {
    let t0 = Instant::now();
    let linear = params.linear.method(params.linear_tol);
    let (model, blocks) = build(graph, constraints, u0, v0, terms)?;
    let energy_before = model.energies();
    let names: Vec<String> = model.terms().iter().map(|t| t.name.clone()).collect();
    let log = EnergyLog::new(names);
    let (problem, report) = match params.solver {
        Bend2dSolver::GaussNewton => {
            let mut problem = ModelProblem::new(model, linear);
            // Pixel positions give the Cholesky a nested-dissection ordering.
            let (coords, class) = crate::variables::unknown_pixels(
                graph,
                &problem.model.vars,
                problem.assembler.free_vars(),
            );
            problem.linear.cholesky.set_coordinates(coords, class);
            minimize(
                problem,
                GaussNewton::default().with_rel_tol(params.plateau),
                params.iterations,
                Some(log.clone()),
            )?
        }
        Bend2dSolver::Alternating => {
            let mut model = model;
            let solver =
                AlternatingBlocks::new(&mut model, &[vec![blocks.u], vec![blocks.v]], linear);
            // The problem's own assembler is unused by this solver: build it on nothing.
            let problem = ModelProblem {
                assembler: crate::assembler::Assembler::new(&Model::new(Variables::new(0))),
                linear: crate::solvers::LinearSolver::new(linear),
                model,
                timings: Default::default(),
            };
            minimize(problem, solver, params.iterations, Some(log.clone()))?
        }
        frozen => {
            let Some(bend_id) = blocks.bend else {
                return Err(Error::input(format!(
                    "stage bend2d: solver {} freezes the E_bend2D term, but the stage has no term of kind \"bend2d\"",
                    frozen.word()
                )));
            };
            let bend = Bend2d::new(graph, blocks.u, blocks.v, Bend2dMode::Bilinear);
            let refreeze = refreeze_fn(blocks.u, blocks.v, bend_id, &bend, frozen);
            let mut problem = ModelProblem::new(model, linear);
            // The frozen terms are linear: build the assembler on the frozen model.
            let x = problem.model.vars.values.clone();
            refreeze_fn(blocks.u, blocks.v, bend_id, &bend, frozen)(&mut problem.model, &x);
            problem.assembler = crate::assembler::Assembler::new(&problem.model);
            minimize(
                problem,
                FrozenIteration::new(Box::new(refreeze)),
                params.iterations,
                Some(log.clone()),
            )?
        }
    };
    let timings = problem.timings;
    let mut model = problem.model;
    // Report the true (bilinear) energy of the result.
    if let Some(id) = blocks.bend {
        model.replace_term(id, bend_bilinear(graph, blocks.u, blocks.v));
    }
    let record = StageRecord {
        name: "bend2d".into(),
        solver: report.solver.clone(),
        unknowns: 4 * graph.n_nodes(),
        energy_before,
        energy_after: model.energies(),
        iterations: report.iterations,
        seconds: [
            ("total", t0.elapsed().as_secs_f64()),
            ("assemble", timings.assemble),
            ("linear_setup", timings.linear_setup),
            ("linear_solve", timings.linear_solve),
            ("energy", timings.energy),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_string(), v))
        .collect(),
        ..Default::default()
    };
    Ok(Bend2dResult {
        u: model.vars.block_values(blocks.u).to_vec(),
        v: model.vars.block_values(blocks.v).to_vec(),
        record,
        history: log.snapshot(),
    })
}

fn bend_bilinear(graph: &PixelGraph, u: Block, v: Block) -> Bend2d {
    Bend2d::new(graph, u, v, Bend2dMode::Bilinear)
}

fn refreeze_fn(
    ub: Block,
    vb: Block,
    id: TermId,
    bend: &Bend2d,
    which: Bend2dSolver,
) -> impl FnMut(&mut Model, &[f64]) + Send + 'static {
    let bend = bend.clone();
    move |m: &mut Model, x: &[f64]| {
        let (u, v) = (pairs(&x[ub.range()]), pairs(&x[vb.range()]));
        let mode = if which == Bend2dSolver::FrozenDirections {
            Bend2dMode::FrozenDirections { u0: u, v0: v }
        } else {
            Bend2dMode::FrozenDerivatives { u0: u, v0: v }
        };
        m.replace_term(id, bend.with_mode(mode));
    }
}
