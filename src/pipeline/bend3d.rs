//! The 3D BendField stage (Algorithm step 3(ii), Eq. 4): from the local lift, minimize
//! E_bend3D + eps_f (u_z^2 + v_z^2) over (u_z, v_z) with the image-plane parts fixed,
//! subject to U . V = 0 at every node, by the augmented Lagrangian solver. Then U and V
//! are normalized and N = U x V faces the viewer.

use crate::domain::hierarchy::{Coarsening, Hierarchy};
use crate::domain::PixelGraph;
use crate::error::{Error, Result};
use crate::model::Model;
use crate::record::{LevelRecord, StageRecord};
use crate::solvers::augmented_lagrangian::{
    minimize_constrained_with, AlParams, AlReport, AugmentedLagrangian, PENALTY_PREFIX,
};
use crate::solvers::branch_newton::{
    minimize_on_branches, multipliers as hyperbola_multipliers, BranchLinear, BranchNewtonParams,
    HyperbolaBranch,
};
use crate::solvers::gauss_newton::ModelProblem;
use crate::solvers::{EnergyLog, IterationRecord, LinearChoice};
use crate::term_kind::{StageContext, StageModel};
use crate::variables::Variables;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// eps_f of Eq. 4 as the paper states it (Sec. 5.3), in units it does not give. The
/// pipeline's eps_f is the weight of the `foreshortening` term in energies/bendfield.toml,
/// on the domain scaled to unit area (the layer's graph of A nodes: eps_f / A per pixel),
/// so the balance with E_bend3D (which is scale invariant) does not depend on the
/// resolution; the paper's 0.005 read in pixel units pins the result to the local lift.
/// The value there, 4, was measured over the full pipeline on both ground-truth scenes
/// and the paper's sketches (docs/bend3d.md).
pub const EPS_F_PAPER: f64 = 0.005;
/// The eps_f that suits exact 2D input (the projections of the true field): lowest normal
/// error from exact projections at 120 and 240 px (docs/bend3d.md); with exact input
/// there is no noise to regularize and the larger [`EPS_F`] only biases (3.3 deg instead
/// of 1.0 on the cylinder).
pub const EPS_F_EXACT_2D: f64 = 0.25;
/// Target of max |U . V| before normalization (the tolerance).
pub const ORTHOGONALITY_TOL: f64 = 1e-6;
/// Branch Newton's stopping rule ([`Bend3dParams::branch_tol`]). With the safeguarded
/// Hessian alone its steps converge linearly once the energy has settled (each lowers it by
/// about a fifth of the last), so stopping at a relative decrease of 1e-6 leaves it within
/// ~3e-7 of the limit: vacuum l1 stopped after 8 instead of 13 steps at full resolution
/// (docs/bend3d.md). With the exact-Hessian steps near the minimum
/// ([`Bend3dParams::branch_exact_hessian`]) the last step's decrease bounds the remaining
/// one far more tightly: vacuum l1 stops after 5 steps, 6e-7 below the 8 steps' energy.
pub const BRANCH_NEWTON_REL_TOL: f64 = 1e-6;

/// Settings of the bend3d stage: the spec's `solver` table. The `Default` impl is the
/// only place their defaults are written.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Bend3dParams {
    /// Outer iterations of the augmented Lagrangian.
    pub max_outer: u64,
    #[serde(skip)]
    pub al: AlParams,
    /// Linear solver of the inner Levenberg-Marquardt steps.
    pub linear: LinearChoice,
    /// Relative residual tolerance of the iterative linear solvers.
    pub linear_tol: f64,
    /// Lift the unit 2D directions instead of the free-length 2D BendField (see
    /// [`unit_directions`]).
    pub unit_2d: bool,
    /// Where Newton on the branches of U.V = 0 ([`crate::solvers::branch_newton`]) takes over.
    pub branch_newton: BranchNewtonMode,
    /// max |U.V| at which [`BranchNewtonMode::AfterRelaxation`] hands over.
    pub branch_switch: f64,
    /// Anchor every sign region in the lift's labeling ([`crate::lift::LiftOptions`]).
    pub anchor_sign_regions: bool,
    /// The lift's silhouette cost ([`crate::lift::SILHOUETTE_COST`]): a unary cost per
    /// node near the mask border on the label whose normal leans into the mask; 0: none.
    pub silhouette_cost: f64,
    /// Exponent of the silhouette cost's contour weight ([`crate::lift::LiftOptions::silhouette_tangency`]).
    pub silhouette_tangency: f64,
    /// Run the augmented Lagrangian after branch Newton even when branch Newton converged
    /// on feasible branches (it then only confirms the KKT point).
    pub confirm: bool,
    /// Coarse relaxation (issue 12): relax on this many 2x2-coarsened levels of the pixel
    /// graph's [`Hierarchy`] instead of at full resolution, and start branch Newton from
    /// the prolongated branches ([`coarse_start`]); 0 relaxes at full resolution.
    pub coarse_levels: u64,
    /// How many coarse depths to try (`coarse_levels`, `coarse_levels - 1`, ...): each
    /// gives level 2 a start, and the one with the lowest level-2 energy goes on to full
    /// resolution (level 1 where it is the only coarse level).
    pub coarse_starts: u64,
    /// Branch Newton stops once an accepted step lowers Eq. 4's energy by less than this
    /// fraction ([`BRANCH_NEWTON_REL_TOL`]).
    pub branch_tol: f64,
    /// Branch Newton takes exact-Hessian steps once a step lowers the energy by less than
    /// this fraction ([`crate::solvers::branch_newton::EXACT_HESSIAN_BELOW`]); 0: never.
    pub branch_exact_hessian: f64,
    /// Shortened trials along a branch Newton step that raised the energy before the
    /// damping is raised ([`crate::solvers::branch_newton::BACKTRACKING_STEPS`]; 0: none).
    pub branch_backtracking: u64,
    /// Linear solver of branch Newton's reduced systems: cholesky or amg.
    pub branch_linear: LinearChoice,
    /// Relative residual tolerance of `branch_linear = "amg"` ([`BRANCH_AMG_TOL`]).
    pub branch_linear_tol: f64,
}

/// Default of [`Bend3dParams::branch_linear_tol`].
pub const BRANCH_AMG_TOL: f64 = 1e-6;

impl Default for Bend3dParams {
    fn default() -> Self {
        Bend3dParams {
            max_outer: 20,
            al: AlParams {
                tol: ORTHOGONALITY_TOL / 10.0,
                ..Default::default()
            },
            linear: LinearChoice::Cholesky,
            linear_tol: 1e-8,
            unit_2d: false,
            branch_newton: BranchNewtonMode::AfterRelaxation,
            branch_switch: BRANCH_SWITCH_VIOLATION,
            anchor_sign_regions: false,
            silhouette_cost: crate::lift::SILHOUETTE_COST,
            silhouette_tangency: crate::lift::SILHOUETTE_TANGENCY,
            confirm: false,
            coarse_levels: BEND3D_COARSE_LEVELS,
            coarse_starts: BEND3D_COARSE_STARTS,
            branch_tol: BRANCH_NEWTON_REL_TOL,
            branch_exact_hessian: crate::solvers::branch_newton::EXACT_HESSIAN_BELOW,
            branch_backtracking: crate::solvers::branch_newton::BACKTRACKING_STEPS as u64,
            branch_linear: LinearChoice::Cholesky,
            branch_linear_tol: BRANCH_AMG_TOL,
        }
    }
}

impl Bend3dParams {
    /// One line per setting, for `bendfield energies` and docs/spec_reference.md.
    pub const DOCS: &'static [(&'static str, &'static str)] = &[
        ("max_outer", "outer iterations of the augmented Lagrangian"),
        (
            "linear",
            "linear solver of the inner Levenberg-Marquardt steps: cholesky, pcg, amg or multigrid",
        ),
        ("linear_tol", "relative residual tolerance of pcg, amg and multigrid"),
        (
            "unit_2d",
            "lift the unit 2D directions instead of the free-length 2D BendField",
        ),
        (
            "branch_newton",
            "when Newton along each node's branch of U.V = 0 takes over from the augmented Lagrangian: off (never), from_lift, or after_relaxation (once max |U.V| <= branch_switch)",
        ),
        (
            "branch_switch",
            "max |U.V| at which after_relaxation hands over to branch Newton",
        ),
        (
            "anchor_sign_regions",
            "anchor one node of every sign region of u.v in the lift's TRW-S labeling: the labeling becomes a certified optimum without scan-order seams, but the regions' orientations are then left to the region flips and the convex default, which choose worse on some sketches (docs/bend3d.md); off by default",
        ),
        (
            "silhouette_cost",
            "the lift's unary cost, per node within 3 px of the mask border, on the label whose normal leans into the mask (times the lean |n_xy . o|, o the border's outward direction): at an occluding contour the normal points out of the silhouette; 0 switches it off (docs/bend3d.md)",
        ),
        (
            "silhouette_tangency",
            "exponent p of the silhouette cost's contour weight (|u^ . t| |v^ . t|)^p, t the border tangent: at an occluding contour both directions of the cross run along the border, at a cut they cross it; 0: every border node alike (docs/bend3d.md)",
        ),
        (
            "confirm",
            "run the augmented Lagrangian after branch Newton even when branch Newton converged on feasible branches (by default it is skipped then: it only confirms the KKT point)",
        ),
        (
            "coarse_levels",
            "coarse relaxation: relax on this many 2x2-coarsened levels and start branch Newton from the prolongated branches (0: relax at full resolution; only branch_newton = after_relaxation relaxes)",
        ),
        (
            "coarse_starts",
            "coarse depths tried (coarse_levels, coarse_levels - 1, ...): the one whose start ends lowest in Eq. 4's energy on the second coarse level goes on to full resolution",
        ),
        (
            "branch_tol",
            "branch Newton stops once a step lowers Eq. 4's energy by less than this fraction",
        ),
        (
            "branch_exact_hessian",
            "once a branch Newton step lowers Eq. 4's energy by less than this fraction, the steps take the exact Hessian (the branch map's curvature of either sign; its positive part where the exact one is not positive definite): quadratic instead of linear convergence near the minimum; 0: the positive part always",
        ),
        (
            "branch_backtracking",
            "shortened trials along a branch Newton step that raised Eq. 4's energy (each at the minimum of the quadratic through the energy, its slope and the last trial, within 0.1-0.5 of the last length) before the damping is raised and the system solved again; 0: none",
        ),
        (
            "branch_linear",
            "linear solver of branch Newton's reduced systems (one unknown per node): cholesky (exact steps) or amg (AMG-preconditioned CG to branch_linear_tol, an inexact Newton step)",
        ),
        (
            "branch_linear_tol",
            "relative residual tolerance of branch_linear = \"amg\"",
        ),
    ];
}

/// How the stage combines the augmented Lagrangian with Newton on the feasible branches.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BranchNewtonMode {
    /// The augmented Lagrangian alone, from the lift.
    Off,
    /// Branch Newton from the lift, then the augmented Lagrangian (with the matching
    /// multipliers) confirms the KKT point: fastest, but every node keeps the lift's
    /// branch of its hyperbola.
    FromLift,
    /// The augmented Lagrangian from the lift until max |U.V| <= [`BRANCH_SWITCH_VIOLATION`]
    /// (its early, loosely constrained outer iterations are where nodes change branch),
    /// then branch Newton from the branches it reached, then the augmented Lagrangian
    /// confirms. The default: the augmented Lagrangian's result at a fraction of its
    /// factorizations (measured in docs/bend3d.md).
    AfterRelaxation,
}

impl BranchNewtonMode {
    /// The spec's words.
    pub const WORDS: &'static [&'static str] = &["off", "from_lift", "after_relaxation"];
}

/// Levels of bend3d's coarse relaxation ([`Bend3dParams::coarse_levels`]) and the depths
/// tried ([`Bend3dParams::coarse_starts`]: 5, 4 and 3). Measured on both ground-truth
/// scenes and the 11 sketch layers (docs/bend3d.md, "Coarse relaxation"): the relaxation's
/// branch choice is not stable (one depth, or a 1e-7 change of the 2D field, can end at a
/// minimum of Eq. 4 five times higher), and of the three depths the lowest level-2 energy
/// gave the lowest final energy of the three on every layer. Against the full-resolution
/// relaxation: Eq. 4's energy lower on 9 of 11 layers (equal on the other two), bend3d 5x
/// faster over the 11 layers, ground-truth normals unchanged to 0.001 deg, every layer's
/// median within +0.31 deg (bag l1 2.0 and vacuum l4 2.7 deg lower).
pub const BEND3D_COARSE_LEVELS: u64 = 5;
/// See [`BEND3D_COARSE_LEVELS`].
pub const BEND3D_COARSE_STARTS: u64 = 3;

/// max |U.V| at which [`BranchNewtonMode::AfterRelaxation`] hands over to branch Newton.
/// Measured on both ground-truth scenes and three sketch layers (docs/bend3d.md): 0.1 and
/// 0.01 give the same normals (to 0.003 deg), 0.1 one outer iteration sooner; handing over
/// after the first outer iteration whatever the violation (about 0.2) left branch Newton
/// far from its minimum on the stool (50 iterations, then 11 confirming ones).
pub const BRANCH_SWITCH_VIOLATION: f64 = 0.1;

/// The 2D field scaled to unit length per node. The lengths of the free-length 2D
/// BendField are pinned to 1 at the strokes (E_strokes targets unit vectors) and only
/// relaxed in between, so their derivatives carry the stroke pattern; the 3D lift only
/// needs the directions (a length factor on u is absorbed by u_z), and lifting the unit
/// directions removes that pattern from E_bend3D (measured in docs/bend3d.md).
pub fn unit_directions(f: &[f64]) -> Vec<f64> {
    f.chunks(2)
        .flat_map(|c| {
            let len = c[0].hypot(c[1]);
            if len > 1e-12 {
                [c[0] / len, c[1] / len]
            } else {
                [c[0], c[1]]
            }
        })
        .collect()
}

/// The refined 3D cross (not normalized) and what the stage did.
pub struct Bend3dResult {
    pub uu: Vec<[f64; 3]>,
    pub vv: Vec<[f64; 3]>,
    pub record: StageRecord,
    pub history: Vec<IterationRecord>,
    pub report: AlReport,
}

fn without_penalties(model: &Model) -> Vec<crate::model::TermEnergy> {
    model
        .energies()
        .into_iter()
        .filter(|e| !e.name.starts_with(PENALTY_PREFIX))
        .collect()
}

/// Squared radius, relative to |u.v|, of the disc around (u_z, v_z) = (0, 0) in which a
/// node counts as stuck at the penalty's saddle (the feasible hyperbola's vertex is at
/// 2 |u.v|). Small, so that ordinary infeasible iterates of the early outer iterations are
/// left to the multiplier updates rather than reset to the lift.
pub const SADDLE_RADIUS2: f64 = 0.01;

/// The restoration of the augmented Lagrangian for U.V = u.v + u_z v_z = 0: a node whose
/// (u_z, v_z) is infeasible and inside the disc u_z^2 + v_z^2 < SADDLE_RADIUS2 |u.v| is
/// near (0, 0), where the constraint's gradient (v_z, u_z) vanishes and the penalty has a
/// saddle; it goes back to its local-lift value, which is feasible.
fn restore_to_lift(
    offset: usize,
    u: &[f64],
    v: &[f64],
    uu0: &[[f64; 3]],
    vv0: &[[f64; 3]],
    tol: f64,
) -> crate::solvers::augmented_lagrangian::Restoration {
    let dots: Vec<f64> = u
        .chunks(2)
        .zip(v.chunks(2))
        .map(|(a, b)| a[0] * b[0] + a[1] * b[1])
        .collect();
    let start: Vec<[f64; 2]> = uu0.iter().zip(vv0).map(|(a, b)| [a[2], b[2]]).collect();
    Box::new(move |x: &mut [f64]| {
        let mut moved = 0;
        for (k, (&d, z0)) in dots.iter().zip(&start).enumerate() {
            let (uz, vz) = (x[offset + 2 * k], x[offset + 2 * k + 1]);
            if (uz * vz + d).abs() > tol && uz * uz + vz * vz < SADDLE_RADIUS2 * d.abs() {
                x[offset + 2 * k] = z0[0];
                x[offset + 2 * k + 1] = z0[1];
                moved += 1;
            }
        }
        moved
    })
}

/// max |U.V| = max |u.v + u_z v_z| over the nodes.
fn orthogonality_violation(u: &[f64], v: &[f64], z: &[f64]) -> f64 {
    (0..z.len() / 2)
        .map(|k| {
            (u[2 * k] * v[2 * k] + u[2 * k + 1] * v[2 * k + 1] + z[2 * k] * z[2 * k + 1]).abs()
        })
        .fold(0.0, f64::max)
}

/// Refines the lifted cross (`uu0`, `vv0`: U and V per node) by Eq. 4 with the image-plane
/// parts `u`, `v` ((x, y) pairs per node, each in its node's chart) held fixed.
pub fn bend3d(
    graph: &PixelGraph,
    u: &[f64],
    v: &[f64],
    uu0: &[[f64; 3]],
    vv0: &[[f64; 3]],
    params: &Bend3dParams,
    terms: &StageModel,
) -> Result<Bend3dResult> {
    branch_linear(params)?;
    solve(graph, u, v, uu0, vv0, params, terms, SELECT_LEVEL)
}

/// ", K shortened steps" for the solver line when branch Newton shortened any.
fn shortened(steps: usize) -> String {
    match steps {
        0 => String::new(),
        1 => ", 1 shortened step".into(),
        k => format!(", {k} shortened steps"),
    }
}

/// Branch Newton's linear solver as the spec names it (`branch_linear`).
fn branch_linear(params: &Bend3dParams) -> Result<BranchLinear> {
    match params.branch_linear {
        LinearChoice::Cholesky => Ok(BranchLinear::Cholesky),
        LinearChoice::Amg => Ok(BranchLinear::Amg {
            tol: params.branch_linear_tol,
        }),
        LinearChoice::Pcg | LinearChoice::Multigrid => Err(Error::input(format!(
            "stage bend3d: branch_linear = \"{}\" is not available for branch Newton's one unknown per node (cholesky or amg)",
            if params.branch_linear == LinearChoice::Pcg { "pcg" } else { "multigrid" }
        ))),
    }
}

/// The coarse level on which the depths of `coarse_starts` are compared: level 2 has a
/// sixteenth of the pixels, and its energy ranked the depths as their full-resolution
/// energies do on all 11 sketch layers (as level 1's did; docs/bend3d.md).
const SELECT_LEVEL: usize = 2;

/// [`bend3d`] with the depths of `coarse_starts` compared `select_in` levels below this
/// one (at the first coarse level when it is the coarsest left).
#[allow(clippy::too_many_arguments)]
fn solve(
    graph: &PixelGraph,
    u: &[f64],
    v: &[f64],
    uu0: &[[f64; 3]],
    vv0: &[[f64; 3]],
    params: &Bend3dParams,
    terms: &StageModel,
    select_in: usize,
) -> Result<Bend3dResult> {
    let t0 = Instant::now();
    let n = graph.n_nodes();
    let mut vars = Variables::new(n);
    let z = vars.add_block("z", 2);
    for k in 0..n {
        vars.block_values_mut(z)[2 * k] = uu0[k][2];
        vars.block_values_mut(z)[2 * k + 1] = vv0[k][2];
    }
    let mut model = Model::new(vars);
    let ctx = StageContext {
        stage: "bend3d",
        name: "",
        graph,
        blocks: &[("z", z)],
        constraints: &[],
        u,
        v,
        normals: &[],
        param: None,
    };
    terms.build_into(&mut model, &ctx)?;
    if !terms.has_constraint(crate::terms::orthogonality::CONSTRAINT.kind) {
        return Err(Error::input(
            "stage bend3d: the augmented Lagrangian of Eq. 4 needs constraints = [\"orthogonality\"]",
        ));
    }
    // The coarse levels take the place of the relaxation, so only that mode uses them.
    let coarse =
        if params.coarse_levels > 0 && params.branch_newton == BranchNewtonMode::AfterRelaxation {
            coarse_start(graph, uu0, vv0, params, terms, select_in)?
        } else {
            None
        };
    // Before: at the lift, whether or not the coarse levels then give the start.
    let energy_before = model.energies();
    if let Some(c) = &coarse {
        model.vars.block_values_mut(z).copy_from_slice(&c.z);
    }
    let log = EnergyLog::new(
        model
            .terms()
            .iter()
            .map(|t| t.name.clone())
            .chain([format!("{PENALTY_PREFIX}orthogonality")])
            .collect(),
    );
    let mut problem = ModelProblem::new(model, params.linear.method(params.linear_tol));
    let (coords, class) =
        crate::variables::unknown_pixels(graph, &problem.model.vars, problem.assembler.free_vars());
    problem.linear.cholesky.set_coordinates(coords, class);
    if params.linear == LinearChoice::Multigrid {
        // (u_z, v_z) of node k at 2 k + c.
        problem.attach_multigrid(
            graph,
            &[],
            |k| [z.index(k, 0), z.index(k, 1)],
            "stage bend3d: linear = \"multigrid\" needs every u_z and v_z unknown free",
        )?;
    }
    let restoration = || restore_to_lift(z.offset, u, v, uu0, vv0, ORTHOGONALITY_TOL);
    let mut solver_name = Vec::new();
    let mut seconds = Vec::new();
    let mut outer_before = 0;
    let mut problem = problem;
    if let Some(c) = &coarse {
        solver_name.push(format!("coarse relaxation ({} levels)", c.levels.len()));
        seconds.push(("coarse".to_string(), c.seconds));
    } else if params.branch_newton == BranchNewtonMode::AfterRelaxation {
        let t1 = Instant::now();
        let al = AlParams {
            stop_violation: params.branch_switch,
            ..params.al
        };
        let solver = AugmentedLagrangian::new(al).with_restoration(restoration());
        let (p, report) =
            minimize_constrained_with(problem, solver, params.max_outer, Some(log.clone()))?;
        problem = p;
        outer_before = report.outer_iterations;
        solver_name.push(format!(
            "augmented-lagrangian ({} outer iterations, to max |U.V| {:.1e})",
            report.outer_iterations, report.max_violation
        ));
        seconds.push(("relaxation".to_string(), t1.elapsed().as_secs_f64()));
    }
    // Some(converged) once branch Newton has run.
    let mut branch_newton = None;
    if params.branch_newton != BranchNewtonMode::Off {
        let t1 = Instant::now();
        let zs = problem.model.vars.block_values(z).to_vec();
        let (branches, mut t): (Vec<HyperbolaBranch>, Vec<f64>) = (0..n)
            .map(|k| {
                let c = u[2 * k] * v[2 * k] + u[2 * k + 1] * v[2 * k + 1];
                HyperbolaBranch::through(c, zs[2 * k], zs[2 * k + 1])
            })
            .unzip();
        let positions = (0..n as u32)
            .map(|k| {
                let [c, r] = graph.pixel(k);
                [c as f32, r as f32]
            })
            .collect();
        let branch_linear = branch_linear(params)?;
        // Spec terms on other blocks make the reduction inapplicable: the augmented
        // Lagrangian then goes on alone.
        if let Ok(report) = minimize_on_branches(
            &mut problem,
            z,
            &branches,
            &mut t,
            positions,
            BranchNewtonParams {
                rel_tol: params.branch_tol,
                exact_hessian_below: params.branch_exact_hessian,
                linear: branch_linear,
                backtracking_steps: params.branch_backtracking as usize,
                ..Default::default()
            },
        ) {
            solver_name.push(if branch_linear.is_direct() {
                format!(
                    "branch-newton ({} iterations, {} factorizations{})",
                    report.iterations,
                    report.factorizations,
                    shortened(report.backtracked)
                )
            } else {
                format!(
                    "branch-newton ({} iterations, {} AMG-CG solves, {} CG iterations{})",
                    report.iterations,
                    report.factorizations,
                    report.cg_iterations,
                    shortened(report.backtracked)
                )
            });
            seconds.push(("branch_newton".to_string(), t1.elapsed().as_secs_f64()));
            branch_newton = Some(report.converged);
        }
    }
    let violation = orthogonality_violation(u, v, problem.model.vars.block_values(z));
    let confirmed = branch_newton == Some(true) && violation <= params.al.tol;
    let (problem, mut report) = if confirmed && !params.confirm {
        // Branch Newton minimized Eq. 4 with the constraint eliminated, its point is
        // feasible to rounding and stationary on the branches: the augmented Lagrangian
        // would only confirm it (vacuum l1: 3 outer iterations, 8 s, Eq. 4's energy 1e-9
        // lower relatively; the ground-truth cylinder 3e-6), so it is skipped unless
        // `confirm` asks for it.
        let report = AlReport {
            outer_iterations: 0,
            objective: problem.model.energy_at(&problem.model.vars.values),
            max_violation: violation,
            converged: true,
            termination: "branch Newton converged on feasible branches".into(),
        };
        (problem, report)
    } else {
        let t1 = Instant::now();
        let mut solver = AugmentedLagrangian::new(params.al).with_restoration(restoration());
        if branch_newton.is_some() {
            // At branch Newton's minimizer the multipliers follow per node in closed form.
            let x = problem.model.vars.values.clone();
            problem.assembler.assemble(&problem.model, &x);
            let gradient = problem.assembler.gradient().to_vec();
            solver = solver.with_multipliers(vec![hyperbola_multipliers(&problem, z, &gradient)]);
        }
        let (problem, report) =
            minimize_constrained_with(problem, solver, params.max_outer, Some(log.clone()))?;
        solver_name.push(format!(
            "augmented-lagrangian ({} outer iterations) + levenberg-marquardt",
            report.outer_iterations
        ));
        seconds.push((
            "augmented_lagrangian".to_string(),
            t1.elapsed().as_secs_f64(),
        ));
        (problem, report)
    };
    report.outer_iterations += outer_before;
    // The augmented Lagrangian's inner Levenberg-Marquardt steps (relaxation and confirmation).
    let timings = problem.timings;
    seconds.extend([
        ("al_assemble".to_string(), timings.assemble),
        ("al_linear_setup".to_string(), timings.linear_setup),
        ("al_linear_solve".to_string(), timings.linear_solve),
        ("al_energy".to_string(), timings.energy),
        // A count: the linear solves tried (rejected steps included).
        ("al_linear_solves".to_string(), timings.linear_solves as f64),
    ]);
    if timings.cg_iterations > 0 {
        // Counts: CG iterations of the multigrid-preconditioned solves.
        seconds.extend([
            ("al_cg_iterations".to_string(), timings.cg_iterations as f64),
            (
                "al_cg_iterations_max".to_string(),
                timings.cg_iterations_max as f64,
            ),
        ]);
    }
    let solver_name = solver_name.join(" + ");
    if !(report.max_violation <= ORTHOGONALITY_TOL) {
        let zs = problem.model.vars.block_values(z);
        let worst = (0..n)
            .max_by(|&a, &b| {
                let c = |k: usize| {
                    (u[2 * k] * v[2 * k] + u[2 * k + 1] * v[2 * k + 1] + zs[2 * k] * zs[2 * k + 1])
                        .abs()
                };
                c(a).total_cmp(&c(b))
            })
            .unwrap_or(0);
        let k = worst;
        return Err(Error::solver(
            "bend3d",
            format!(
                "the augmented Lagrangian stopped after outer iteration {} ({}) with max |U.V| = {:.3e} at pixel {:?} (u = ({:.3}, {:.3}), v = ({:.3}, {:.3}), u_z = {:.3e}, v_z = {:.3e}), above the tolerance {ORTHOGONALITY_TOL:e}; no normals were written",
                report.outer_iterations, report.termination, report.max_violation,
                graph.pixel(k as u32), u[2 * k], u[2 * k + 1], v[2 * k], v[2 * k + 1], zs[2 * k], zs[2 * k + 1]
            ),
        ));
    }
    let zs = problem.model.vars.block_values(z);
    let uu = (0..n)
        .map(|k| [u[2 * k], u[2 * k + 1], zs[2 * k]])
        .collect();
    let vv = (0..n)
        .map(|k| [v[2 * k], v[2 * k + 1], zs[2 * k + 1]])
        .collect();
    let record = StageRecord {
        name: "bend3d".into(),
        solver: solver_name,
        unknowns: 2 * n,
        energy_before,
        energy_after: without_penalties(&problem.model),
        iterations: report.outer_iterations,
        max_constraint_violation: Some(report.max_violation),
        coarse_levels: coarse.map(|c| c.levels).unwrap_or_default(),
        seconds: seconds
            .into_iter()
            .chain([("total".to_string(), t0.elapsed().as_secs_f64())])
            .collect(),
        single_level: None,
    };
    Ok(Bend3dResult {
        uu,
        vv,
        record,
        history: log.snapshot(),
        report,
    })
}

/// What the coarse levels give the full-resolution solve: its (u_z, v_z) start.
struct CoarseStart {
    z: Vec<f64>,
    levels: Vec<LevelRecord>,
    seconds: f64,
}

/// Coarse relaxation (issue 12): the relaxation of [`BranchNewtonMode::AfterRelaxation`]
/// is where nodes change branch of their hyperbola u_z v_z = -u.v, and it costs one sparse
/// factorization of the (u_z, v_z) system per Levenberg-Marquardt step. Here it runs on
/// the first 2x2 coarsening of the pixel graph instead (a quarter of the unknowns),
/// itself solved by this stage with one level fewer, and its result, prolongated with the
/// transitions ([`crate::domain::hierarchy`]), gives every fine node the branch and the
/// start of branch Newton.
///
/// The coarse lift is the fine lift restricted (3D vectors averaged in the aggregate's
/// chart) with its (u_z, v_z) moved onto the coarse node's own hyperbola, so the coarse
/// stage starts feasible as the fine one does. `None` when the graph does not coarsen.
fn coarse_start(
    graph: &PixelGraph,
    uu0: &[[f64; 3]],
    vv0: &[[f64; 3]],
    params: &Bend3dParams,
    terms: &StageModel,
    select_in: usize,
) -> Result<Option<CoarseStart>> {
    let t0 = Instant::now();
    let h = Hierarchy::build(graph, &[], Coarsening::levels(2));
    let Some(agg) = h.aggregations.first() else {
        return Ok(None);
    };
    let flat = |w: &[[f64; 3]]| w.iter().flatten().copied().collect::<Vec<f64>>();
    let (fine_u3, fine_v3) = (flat(uu0), flat(vv0));
    let (cu3, cv3) = agg.restrict::<3>(&fine_u3, &fine_v3);
    let nc = agg.n_coarse();
    let xy = |w: &[f64]| -> Vec<f64> { (0..nc).flat_map(|k| [w[3 * k], w[3 * k + 1]]).collect() };
    let (cu, cv) = (xy(&cu3), xy(&cv3));
    let (mut cuu, mut cvv) = (Vec::with_capacity(nc), Vec::with_capacity(nc));
    for k in 0..nc {
        let c = cu[2 * k] * cv[2 * k] + cu[2 * k + 1] * cv[2 * k + 1];
        let (branch, t) = HyperbolaBranch::through(c, cu3[3 * k + 2], cv3[3 * k + 2]);
        let [uz, vz] = branch.eval(t).z;
        cuu.push([cu[2 * k], cu[2 * k + 1], uz]);
        cvv.push([cv[2 * k], cv[2 * k + 1], vz]);
    }
    let total = crate::model::total_energy;
    // Where the depths are compared: one solve of the next coarser level per depth tried
    // (K, K - 1, ...; `coarse_starts` of them, at least one coarse level each), the lowest
    // energy there wins, ties (to 1e-9 relative) to the deeper. Elsewhere one solve of the
    // next coarser level, which compares them further down.
    let compare_here = select_in <= 1 || params.coarse_levels <= 1;
    let depths: Vec<(u64, u64)> = if compare_here {
        (1..=params.coarse_levels)
            .rev()
            .take(params.coarse_starts.max(1) as usize)
            .map(|depth| (depth, 1))
            .collect()
    } else {
        vec![(params.coarse_levels, params.coarse_starts)]
    };
    // The depths are independent solves: side by side on the pool's threads, compared in
    // their order afterwards, so the choice does not depend on the thread count. When every
    // iteration is shown they run in turn on this thread, whose stage reports them.
    let t_solves = Instant::now();
    let solve_depth = |(depth, starts): (u64, u64)| {
        let coarse_params = Bend3dParams {
            coarse_levels: depth - 1,
            coarse_starts: starts,
            ..params.clone()
        };
        solve(
            &h.levels[1].graph,
            &cu,
            &cv,
            &cuu,
            &cvv,
            &coarse_params,
            terms,
            select_in.saturating_sub(1),
        )
        .map_err(|e| match e {
            Error::Solver { stage, msg } => Error::Solver {
                stage,
                msg: deeper_level(&msg),
            },
            e => e,
        })
    };
    let solved: Vec<Result<Bend3dResult>> = if crate::progress::every_iteration_shown() {
        depths.into_iter().map(solve_depth).collect()
    } else {
        depths.into_par_iter().map(solve_depth).collect()
    };
    let mut best: Option<(f64, Bend3dResult)> = None;
    for solved in solved {
        let solved = solved?;
        let energy = total(&solved.record.energy_after);
        // Lower by more than rounding: depths that reach the same minimum tie.
        if best
            .as_ref()
            .is_none_or(|(e, _)| energy < *e - 1e-9 * e.abs())
        {
            best = Some((energy, solved));
        }
    }
    let (_, solved) = best.expect("at least one depth is tried");
    // Wall seconds of the solves on this coarse level (every depth tried, side by side),
    // without the coarser levels below the one kept.
    let below = solved.record.seconds.get("coarse").copied().unwrap_or(0.0);
    let level_seconds = (t_solves.elapsed().as_secs_f64() - below).max(0.0);
    // This level first, then the coarser ones the recursion solved (their levels shifted).
    let mut levels = vec![LevelRecord {
        level: 1,
        nodes: h.levels[1].graph.n_nodes(),
        iterations: solved.record.iterations,
        energy_before: total(&solved.record.energy_before),
        energy_after: total(&solved.record.energy_after),
        strokes_on_v: 0,
        seconds: level_seconds,
    }];
    levels.extend(solved.record.coarse_levels.iter().map(|l| LevelRecord {
        level: l.level + 1,
        ..l.clone()
    }));
    let (mut fu3, mut fv3) = (fine_u3, fine_v3);
    agg.prolongate::<3>(&flat(&solved.uu), &flat(&solved.vv), &mut fu3, &mut fv3);
    let z = (0..graph.n_nodes())
        .flat_map(|k| [fu3[3 * k + 2], fv3[3 * k + 2]])
        .collect();
    Ok(Some(CoarseStart {
        z,
        levels,
        seconds: t0.elapsed().as_secs_f64(),
    }))
}

/// A coarse level's error message as the next finer level reports it: "coarse level 1: "
/// in front, or the level a coarser failure named, one deeper.
fn deeper_level(msg: &str) -> String {
    let level = msg
        .strip_prefix("coarse level ")
        .and_then(|rest| rest.split_once(": "))
        .and_then(|(k, rest)| Some((k.parse::<usize>().ok()?, rest)));
    match level {
        Some((k, rest)) => format!("coarse level {}: {rest}", k + 1),
        None => format!("coarse level 1: {msg}"),
    }
}
