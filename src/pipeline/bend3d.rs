//! The 3D BendField stage (Algorithm step 3(ii), Eq. 4): from the local lift, minimize
//! E_bend3D + eps_f (u_z^2 + v_z^2) over (u_z, v_z) with the image-plane parts fixed,
//! subject to U . V = 0 at every node, by the augmented Lagrangian solver. Then U and V
//! are normalized and N = U x V faces the viewer.

use crate::domain::PixelGraph;
use crate::error::{Error, Result};
use crate::model::Model;
use crate::pipeline::StageRecord;
use crate::solvers::augmented_lagrangian::{
    minimize_constrained_with, AlParams, AlReport, AugmentedLagrangian, PENALTY_PREFIX,
};
use crate::solvers::gauss_newton::ModelProblem;
use crate::solvers::hyperbola::{
    minimize_on_branches, multipliers as hyperbola_multipliers, BranchNewtonParams, HyperbolaBranch,
};
use crate::solvers::{EnergyLog, IterationRecord, LinearMethod};
use crate::terms::{Bend3d, Orthogonality, SquaredNorm};
use crate::variables::Variables;
use serde::Serialize;
use std::time::Instant;

/// eps_f of Eq. 4 as the paper states it (Sec. 5.3), in units it does not give.
pub const EPS_F_PAPER: f64 = 0.005;
/// eps_f of Eq. 4 as used here: on the domain scaled to unit area (the layer's graph of
/// A nodes), so the weight per pixel is eps_f / A and the balance with E_bend3D (which is
/// scale invariant) does not depend on the resolution. The paper's 0.005 read in pixel
/// units pins the result to the local lift. Measured over the full pipeline on both
/// ground-truth scenes (estimated and `--theta` constraints) and the paper's sketches
/// (docs/bend3d.md): 4 gives the lowest normal error; smaller values leave a nearly flat
/// valley of Eq. 4 in which the minimum wanders away from the truth when the 2D field is
/// not exact (cylinder 17.6 deg at 0.25 against 4.8 at 4).
pub const EPS_F: f64 = 4.0;
/// The eps_f that suits exact 2D input (the projections of the true field): lowest normal
/// error from exact projections at 120 and 240 px (docs/bend3d.md); with exact input
/// there is no noise to regularize and the larger [`EPS_F`] only biases (3.3 deg instead
/// of 1.0 on the cylinder).
pub const EPS_F_EXACT_2D: f64 = 0.25;
/// Target of max |U . V| before normalization (the tolerance).
pub const ORTHOGONALITY_TOL: f64 = 1e-6;

#[derive(Debug, Clone, Serialize)]
pub struct Bend3dParams {
    /// Weight of E_bend3D (1; 0 in the harmonic-only comparison, energies/harmonic.toml).
    pub w_bend: f64,
    pub eps_f: f64,
    /// Outer iterations of the augmented Lagrangian.
    pub max_outer: u64,
    pub al: AlParams,
    pub linear: LinearMethod,
    /// Lift the unit 2D directions instead of the free-length 2D BendField (see
    /// [`unit_directions`]).
    pub unit_2d: bool,
    /// Where Newton on the branches of U.V = 0 ([`crate::solvers::hyperbola`]) takes over.
    pub branch_newton: BranchNewtonMode,
    /// max |U.V| at which [`BranchNewtonMode::AfterRelaxation`] hands over.
    pub branch_switch: f64,
    /// Generic terms of an energy spec, added beside the stage's own (src/spec/).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub extra: Vec<crate::spec::ExtraTerm>,
}

impl Default for Bend3dParams {
    fn default() -> Self {
        Bend3dParams {
            w_bend: 1.0,
            eps_f: EPS_F,
            max_outer: 20,
            al: AlParams {
                tol: ORTHOGONALITY_TOL / 10.0,
                ..Default::default()
            },
            linear: LinearMethod::Cholesky,
            unit_2d: false,
            branch_newton: BranchNewtonMode::AfterRelaxation,
            branch_switch: BRANCH_SWITCH_VIOLATION,
            extra: Vec::new(),
        }
    }
}

/// How the stage combines the augmented Lagrangian with Newton on the feasible branches.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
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
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "off" => Some(Self::Off),
            "from_lift" => Some(Self::FromLift),
            "after_relaxation" => Some(Self::AfterRelaxation),
            _ => None,
        }
    }
}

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

/// Refines the lifted cross (`uu0`, `vv0`: U and V per node) by Eq. 4 with the image-plane
/// parts `u`, `v` ((x, y) pairs per node, each in its node's chart) held fixed.
pub fn bend3d(
    graph: &PixelGraph,
    u: &[f64],
    v: &[f64],
    uu0: &[[f64; 3]],
    vv0: &[[f64; 3]],
    params: &Bend3dParams,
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
    model.add_residual(params.w_bend, Bend3d::new(graph, z, u, v));
    let eps_per_pixel = params.eps_f / n.max(1) as f64;
    model.add_term(eps_per_pixel, SquaredNorm::new("foreshortening", z));
    let ctx = crate::spec::StageContext {
        stage: "bend3d",
        graph,
        blocks: &[("z", z)],
        constraints: &[],
        u,
        v,
    };
    crate::spec::registry::add_extra_terms(&mut model, &params.extra, &ctx)?;
    model.add_constraint(Orthogonality::new(z, u, v));
    let energy_before = model.energies();
    let log = EnergyLog::new(
        model
            .terms()
            .iter()
            .map(|t| t.term.name().to_string())
            .chain([format!("{PENALTY_PREFIX}orthogonality")])
            .collect(),
    );
    let mut problem = ModelProblem::new(model, params.linear);
    let (coords, class) =
        crate::pipeline::unknown_pixels(graph, &problem.model.vars, problem.assembler.free_vars());
    problem.linear.cholesky.set_coordinates(coords, class);
    let restoration = || restore_to_lift(z.offset, u, v, uu0, vv0, ORTHOGONALITY_TOL);
    let mut solver_name = Vec::new();
    let mut seconds = Vec::new();
    let mut outer_before = 0;
    let mut problem = problem;
    if params.branch_newton == BranchNewtonMode::AfterRelaxation {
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
    let mut multipliers = None;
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
        // Spec terms on other blocks make the reduction inapplicable: the augmented
        // Lagrangian then goes on alone.
        if let Ok(report) = minimize_on_branches(
            &mut problem,
            z,
            &branches,
            &mut t,
            positions,
            BranchNewtonParams::default(),
        ) {
            let x = problem.model.vars.values.clone();
            problem.assembler.assemble(&problem.model, &x);
            let gradient = problem.assembler.gradient().to_vec();
            multipliers = Some(vec![hyperbola_multipliers(&problem, z, &gradient)]);
            solver_name.push(format!(
                "branch-newton ({} iterations, {} factorizations)",
                report.iterations, report.factorizations
            ));
            seconds.push(("branch_newton".to_string(), t1.elapsed().as_secs_f64()));
        }
    }
    let t1 = Instant::now();
    let mut solver = AugmentedLagrangian::new(params.al).with_restoration(restoration());
    if let Some(lambda) = multipliers {
        solver = solver.with_multipliers(lambda);
    }
    let (problem, mut report) =
        minimize_constrained_with(problem, solver, params.max_outer, Some(log.clone()))?;
    solver_name.push(format!(
        "augmented-lagrangian ({} outer iterations) + levenberg-marquardt",
        report.outer_iterations
    ));
    seconds.push((
        "augmented_lagrangian".to_string(),
        t1.elapsed().as_secs_f64(),
    ));
    report.outer_iterations += outer_before;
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
        seconds: seconds
            .into_iter()
            .chain([("total".to_string(), t0.elapsed().as_secs_f64())])
            .collect(),
    };
    Ok(Bend3dResult {
        uu,
        vv,
        record,
        history: log.snapshot(),
        report,
    })
}
