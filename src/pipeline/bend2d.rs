//! The 2D BendField stage (Algorithm step 2(ii), Eq. 6):
//! E_vector = E_bend2D + w_strokes E_strokes + eps_h E_h over free-length (u, v), from the
//! harmonic cross field, with its transition functions held fixed.

use crate::domain::{Coarsening, CrossVector, Hierarchy, PixelGraph};
use crate::error::{Error, Result};
use crate::model::{Model, TermId};
use crate::record::{LevelRecord, StageRecord};
use crate::solvers::alternating::AlternatingBlocks;
use crate::solvers::frozen::FrozenIteration;
use crate::solvers::gauss_newton::{
    damp_diagonal, minimize, node_unknowns, CoarseOperators, Forcing, GaussNewton, ModelProblem,
};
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
/// less than this fraction. Levenberg-Marquardt's steps converge linearly there, each
/// gaining a fraction of the last, so 1e-3 ends within ~0.05% of the limit: on the 11
/// sketch layers and both ground-truth scenes the energy ends at most 0.041% above the
/// 1e-4 rule's (one to three steps fewer), no median more than 0.03 deg worse
/// (docs/bend2d_solvers.md, "Stopping rule and the coarse start together").
pub const BEND2D_PLATEAU: f64 = 1e-3;

/// Relative residual of the iterative linear solves of each step: 1e-8 keeps the 2D field
/// within ~1e-9 of the Cholesky's (docs/bend2d_solvers.md).
pub const BEND2D_LINEAR_TOL: f64 = 1e-8;
/// eta_max of the inexact Newton steps ([`Bend2dParams::linear_forcing`]): the first step of
/// each level solves to 1e-2, later ones to the square of the last relative energy
/// decrease, never looser than 1e-2 nor tighter than [`BEND2D_LINEAR_TOL`]. On the 11 sketch
/// layers the stage ends at the energy of 1e-4's to 6 digits, in the same Levenberg-Marquardt
/// steps, with 20-35% fewer CG iterations (vacuum l1: 15 against 22); 1e-1 saved a few more
/// but ended one layer 0.08% above the single-level solve (docs/bend2d_solvers.md,
/// "Inexact Newton").
pub const BEND2D_LINEAR_FORCING: f64 = 1e-2;

/// Levels of the coarse-to-fine start ([`Bend2dParams::coarse_levels`]): from two
/// 2x2-coarsened levels the full resolution needs 2-3 Levenberg-Marquardt steps instead of
/// 4-8 on the 11 sketch layers, ending at most 0.008% above the single level's energy with
/// the same normals (medians within 0.06 deg); one level moved an inverted layer by 2 deg
/// (docs/bend2d_solvers.md, "Stopping rule and the coarse start together").
pub const BEND2D_COARSE_LEVELS: u64 = 2;
/// Iterations on each coarse level of the coarse-to-fine start (`coarse_levels`): on
/// vacuum l1 three per level gave the same full-resolution iterations and energy as ten
/// (docs/bend2d_solvers.md), for about half the coarse time; two (since 2026-12-23) the
/// same full-resolution iterations on 12 of the 13 measured inputs, energies within
/// 0.007% of three's, for 30% less coarse time.
pub const BEND2D_COARSE_ITERATIONS: u64 = 2;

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

/// How the multigrid of `linear = "multigrid"` gets its coarse operators.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CoarseOperator {
    /// P^T A P on every level (the default).
    #[default]
    Galerkin,
    /// The stage's terms assembled on each coarse level's graph at the restriction of the
    /// current iterate (issue 12, opt-in).
    Rediscretized,
}

/// How the Levenberg-Marquardt system of `linear = "multigrid"` stores its values
/// ([`crate::assembler::Assembler::with_f32_values`]; the gradient is f64 either way).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MatrixPrecision {
    F64,
    /// Half the bytes per product and smoothing sweep (issue 12; the default since
    /// 2026-12-24: the stage's energies equal the f64 run's to 1e-9, docs/bend2d_solvers.md).
    #[default]
    F32,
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
    /// Coarse-to-fine start (issue 12): solve first on this many coarse levels of the
    /// pixel graph's [`Hierarchy`], coarsest first, each prolongated as the start of the
    /// next ([`BEND2D_COARSE_LEVELS`]); 0 solves on the pixel graph alone.
    pub coarse_levels: u64,
    /// Iterations on each coarse level ([`BEND2D_COARSE_ITERATIONS`]).
    pub coarse_iterations: u64,
    /// Inexact Newton: the first steps' iterative solves only to this relative residual,
    /// tightening to `linear_tol` as the energy's decrease slows
    /// ([`crate::solvers::gauss_newton::Forcing`]); 0 solves every step to `linear_tol`.
    pub linear_forcing: f64,
    /// The multigrid's coarse operators: Galerkin products or rediscretized terms.
    pub coarse_operator: CoarseOperator,
    /// Storage of the node-block system's values with `linear = "multigrid"`.
    pub matrix_precision: MatrixPrecision,
}

impl Default for Bend2dParams {
    fn default() -> Self {
        Bend2dParams {
            solver: Bend2dSolver::GaussNewton,
            iterations: BEND2D_ITERATIONS,
            plateau: BEND2D_PLATEAU,
            // Multigrid-preconditioned CG, as tight as the sparse Cholesky it replaced
            // (1.6x faster on vacuum l1; looser tolerances move the 3D stages'
            // branch choices: docs/bend2d_solvers.md).
            linear: LinearChoice::Multigrid,
            linear_tol: BEND2D_LINEAR_TOL,
            coarse_levels: BEND2D_COARSE_LEVELS,
            coarse_iterations: BEND2D_COARSE_ITERATIONS,
            linear_forcing: BEND2D_LINEAR_FORCING,
            coarse_operator: CoarseOperator::Galerkin,
            matrix_precision: MatrixPrecision::F32,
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
        (
            "linear",
            "linear solver of each step: cholesky, pcg, amg or multigrid",
        ),
        (
            "linear_tol",
            "relative residual tolerance of pcg, amg and multigrid",
        ),
        (
            "coarse_levels",
            "coarse-to-fine start: solve first on this many 2x2-coarsened levels (0: off)",
        ),
        ("coarse_iterations", "iterations on each coarse level"),
        (
            "linear_forcing",
            "inexact Newton: the first steps' iterative solves only to this relative residual, tightening to linear_tol as the energy's decrease slows (the last step's relative decrease, squared); 0: every step to linear_tol",
        ),
        (
            "coarse_operator",
            "linear = \"multigrid\": galerkin (P^T A P) or rediscretized (the stage's terms assembled on each coarse level at the restricted iterate)",
        ),
        (
            "matrix_precision",
            "linear = \"multigrid\": f64 or f32 storage of the system's node blocks (f32: half the memory traffic; each contribution summed in f64 and rounded to f32, the gradient stays f64)",
        ),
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

/// The stage's model; `v_constraints` (coarse levels only, see [`coarse_start`]) add a
/// copy of each stroke term that pulls v instead of u, with the same weight.
fn build(
    graph: &PixelGraph,
    constraints: &[StrokeConstraint],
    v_constraints: &[StrokeConstraint],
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
    if !v_constraints.is_empty() {
        let on_v = StageContext {
            blocks: &[("u", v), ("v", u)],
            constraints: v_constraints,
            ..ctx
        };
        let strokes = crate::terms::vector_strokes::KIND.kind;
        for b in built.iter().filter(|b| b.spec.kind.kind() == strokes) {
            let term = b.spec.kind.build(&on_v, &b.spec.params)?;
            let weight = model.terms()[b.id.0].weight;
            model.add_named(&format!("{}_on_v", b.spec.name), weight, term);
        }
    }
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
    solve(graph, constraints, &[], u0, v0, params, terms, 0)
}

/// [`bend2d`] with strokes on v as well (a coarse level's, [`coarse_start`]); the stage's
/// progress counts iterations from `first_iteration` (coarse levels first).
#[allow(clippy::too_many_arguments)]
fn solve(
    graph: &PixelGraph,
    constraints: &[StrokeConstraint],
    v_constraints: &[StrokeConstraint],
    u0: &[f64],
    v0: &[f64],
    params: &Bend2dParams,
    terms: &StageModel,
    first_iteration: u64,
) -> Result<Bend2dResult> {
    let t0 = Instant::now();
    let coarse = if params.coarse_levels > 0 {
        Some(coarse_start(
            graph,
            constraints,
            u0,
            v0,
            params,
            terms,
            first_iteration,
        )?)
    } else {
        None
    };
    let first_iteration = coarse
        .as_ref()
        .map_or(first_iteration, |c| c.next_iteration);
    let (u0, v0) = match &coarse {
        Some(c) => (&c.u[..], &c.v[..]),
        None => (u0, v0),
    };
    let linear = params.linear.method(params.linear_tol);
    let (model, blocks) = build(graph, constraints, v_constraints, u0, v0, terms)?;
    let energy_before = model.energies();
    let names: Vec<String> = model.terms().iter().map(|t| t.name.clone()).collect();
    let log = EnergyLog::new(names).with_progress_offset(first_iteration);
    let (problem, report) = match params.solver {
        Bend2dSolver::GaussNewton => {
            let mut problem = if params.linear == LinearChoice::Multigrid {
                // Node blocks (u_x, u_y, v_x, v_y), the multigrid's own layout: no scalar
                // pattern, and the cycle reads level 0 in place. A model whose free
                // variables are not exactly u and v keeps the scalar layout.
                let (u, v) = (blocks.u, blocks.v);
                let vars = |k| [u.index(k, 0), u.index(k, 1), v.index(k, 0), v.index(k, 1)];
                let blocked = crate::assembler::Assembler::with_node_blocks(
                    &model,
                    4,
                    &(0..graph.n_nodes() as u32)
                        .flat_map(vars)
                        .collect::<Vec<_>>(),
                );
                match blocked {
                    Ok(assembler) => {
                        let assembler = match params.matrix_precision {
                            MatrixPrecision::F64 => assembler,
                            MatrixPrecision::F32 => assembler.with_f32_values(),
                        };
                        ModelProblem::with_assembler(model, assembler, linear)
                    }
                    Err(_) => ModelProblem::new(model, linear),
                }
            } else {
                ModelProblem::new(model, linear)
            };
            // Pixel positions give the Cholesky a nested-dissection ordering.
            let (coords, class) = crate::variables::unknown_pixels(
                graph,
                &problem.model.vars,
                problem.assembler.free_vars(),
            );
            problem.linear.cholesky.set_coordinates(coords, class);
            attach_multigrid(&mut problem, graph, constraints, &blocks, params)?;
            if params.linear == LinearChoice::Multigrid
                && params.coarse_operator == CoarseOperator::Rediscretized
            {
                attach_rediscretized(&mut problem, &blocks, terms)?;
            }
            minimize(
                problem,
                GaussNewton::default()
                    .with_rel_tol(params.plateau)
                    .with_forcing((params.linear_forcing > 0.0).then_some(Forcing {
                        eta_max: params.linear_forcing,
                    })),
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
                coarse: None,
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
            attach_multigrid(&mut problem, graph, constraints, &blocks, params)?;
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
        .chain(
            (timings.cg_iterations > 0)
                .then_some([
                    // Counts, not seconds: CG iterations of the iterative linear solves.
                    ("cg_iterations", timings.cg_iterations as f64),
                    ("cg_iterations_max", timings.cg_iterations_max as f64),
                    ("linear_solves", timings.linear_solves as f64),
                    ("multigrid_hierarchy", timings.hierarchy),
                ])
                .into_iter()
                .flatten(),
        )
        .collect::<Vec<_>>()
        .into_iter()
        .chain(coarse.as_ref().map(|c| ("coarse", c.seconds)))
        .map(|(k, v)| (k.to_string(), v))
        .collect(),
        coarse_levels: coarse.map(|c| c.levels).unwrap_or_default(),
        ..Default::default()
    };

    Ok(Bend2dResult {
        u: model.vars.block_values(blocks.u).to_vec(),
        v: model.vars.block_values(blocks.v).to_vec(),
        record,
        history: log.snapshot(),
    })
}

/// With `linear = "multigrid"`: the pixel graph's hierarchy and where node k's
/// (u_x, u_y, v_x, v_y) are among the system's unknowns, at 4 k + c.
fn attach_multigrid(
    problem: &mut ModelProblem,
    graph: &PixelGraph,
    constraints: &[StrokeConstraint],
    blocks: &Blocks,
    params: &Bend2dParams,
) -> Result<()> {
    if params.linear != LinearChoice::Multigrid {
        return Ok(());
    }
    let (u, v) = (blocks.u, blocks.v);
    problem.attach_multigrid(
        graph,
        constraints,
        |k| [u.index(k, 0), u.index(k, 1), v.index(k, 0), v.index(k, 1)],
        "stage bend2d: linear = \"multigrid\" needs every u and v unknown free",
    )
}

/// The stage's model on every coarse level of the multigrid's hierarchy, each assembled
/// at the restriction of the fine iterate ([`CoarseOperators`]).
struct RediscretizedLevels {
    fine: (Block, Block),
    aggregations: Vec<crate::domain::hierarchy::Aggregation>,
    levels: Vec<CoarseLevel>,
}

struct CoarseLevel {
    model: Model,
    blocks: (Block, Block),
    assembler: crate::assembler::Assembler,
    values: Vec<f64>,
}

impl CoarseOperators for RediscretizedLevels {
    fn assemble(&mut self, x: &[f64], lambda: f64) {
        let (mut u, mut v) = (
            x[self.fine.0.range()].to_vec(),
            x[self.fine.1.range()].to_vec(),
        );
        for (agg, level) in self.aggregations.iter().zip(&mut self.levels) {
            (u, v) = agg.restrict::<2>(&u, &v);
            let (ub, vb) = level.blocks;
            level.model.vars.block_values_mut(ub).copy_from_slice(&u);
            level.model.vars.block_values_mut(vb).copy_from_slice(&v);
            let values = level.model.vars.values.clone();
            level.assembler.assemble(&level.model, &values);
            level.values.clear();
            level.values.extend_from_slice(level.assembler.matrix());
            damp_diagonal(&level.assembler.pattern().diag, &mut level.values, lambda);
        }
    }

    fn operators(&self) -> Vec<(&crate::sparse::Pattern, &[f64])> {
        self.levels
            .iter()
            .map(|l| (l.assembler.pattern(), &l.values[..]))
            .collect()
    }
}

/// Builds the stage's model on each coarse level of the attached multigrid's hierarchy
/// (its graph, transitions and restricted strokes on u and v) and gives the multigrid their
/// numberings, so that each step's coarse operators are assembled rather than P^T A P.
fn attach_rediscretized(
    problem: &mut ModelProblem,
    blocks: &Blocks,
    terms: &StageModel,
) -> Result<()> {
    let geometry = problem.linear.multigrid_geometry.as_mut().ok_or_else(|| {
        Error::solver(
            "bend2d",
            "coarse_operator = \"rediscretized\" needs linear = \"multigrid\"",
        )
    })?;
    let h = &geometry.hierarchy;
    let mut levels = Vec::new();
    let mut numberings = Vec::new();
    for level in &h.levels[1..] {
        let n = level.graph.n_nodes();
        let zeros = vec![0.0; 2 * n];
        let (model, b) = build(
            &level.graph,
            &level.strokes_on(CrossVector::U),
            &level.strokes_on(CrossVector::V),
            &zeros,
            &zeros,
            terms,
        )?;
        let assembler = crate::assembler::Assembler::new(&model);
        numberings.push(node_unknowns(
            &assembler,
            n,
            |k| [b.u.index(k, 0), b.u.index(k, 1), b.v.index(k, 0), b.v.index(k, 1)],
            "stage bend2d: coarse_operator = \"rediscretized\" needs every coarse u and v unknown free",
        )?);
        levels.push(CoarseLevel {
            model,
            blocks: (b.u, b.v),
            assembler,
            values: Vec::new(),
        });
    }
    let aggregations = h.aggregations.clone();
    geometry.coarse_node_unknowns = numberings;
    problem.coarse = Some(Box::new(RediscretizedLevels {
        fine: (blocks.u, blocks.v),
        aggregations,
        levels,
    }));
    Ok(())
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

/// The start that the coarse levels give the full-resolution solve.
struct CoarseStart {
    u: Vec<f64>,
    v: Vec<f64>,
    levels: Vec<LevelRecord>,
    seconds: f64,
    /// The stage's next iteration number for its progress (after the coarse levels').
    next_iteration: u64,
}

/// Coarse-to-fine start: the hierarchy of `graph` with `params.coarse_levels` coarse
/// levels; (u0, v0) restricted to the coarsest, the stage solved there from it, the result
/// prolongated to the next level as its start, and so on down to level 1, whose solution
/// prolongated is the start at full resolution. Each level runs the stage's own solver
/// and settings on that level's graph, transitions and restricted strokes.
fn coarse_start(
    graph: &PixelGraph,
    constraints: &[StrokeConstraint],
    u0: &[f64],
    v0: &[f64],
    params: &Bend2dParams,
    terms: &StageModel,
    first_iteration: u64,
) -> Result<CoarseStart> {
    let t0 = Instant::now();
    let mut next_iteration = first_iteration;
    let levels = params.coarse_levels.min(usize::MAX as u64 - 1) as usize + 1;
    let h = Hierarchy::build(graph, constraints, Coarsening::levels(levels));
    let top = h.n_levels() - 1;
    let single = Bend2dParams {
        coarse_levels: 0,
        iterations: params.coarse_iterations,
        ..params.clone()
    };
    let (mut u, mut v) = h.restrict_to::<2>(top, u0, v0);
    let mut records = Vec::new();
    for l in (1..=top).rev() {
        let level = &h.levels[l];
        let t = Instant::now();
        let solved = solve(
            &level.graph,
            &level.strokes_on(CrossVector::U),
            &level.strokes_on(CrossVector::V),
            &u,
            &v,
            &single,
            terms,
            next_iteration,
        )
        .map_err(|e| e.at_coarse_level(l, top))?;
        next_iteration += solved.record.iterations;
        let total = crate::model::total_energy;
        records.push(LevelRecord {
            level: l,
            nodes: level.graph.n_nodes(),
            iterations: solved.record.iterations,
            energy_before: total(&solved.record.energy_before),
            energy_after: total(&solved.record.energy_after),
            strokes_on_v: level.strokes_on(CrossVector::V).len(),
            seconds: t.elapsed().as_secs_f64(),
        });
        // The finer level's own start where no aggregate reaches a node.
        let (mut fu, mut fv) = h.restrict_to::<2>(l - 1, u0, v0);
        h.aggregations[l - 1].prolongate::<2>(&solved.u, &solved.v, &mut fu, &mut fv);
        (u, v) = (fu, fv);
    }
    Ok(CoarseStart {
        u,
        v,
        levels: records,
        seconds: t0.elapsed().as_secs_f64(),
        next_iteration,
    })
}
