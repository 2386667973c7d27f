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
use crate::solvers::{EnergyLog, IterationRecord, LinearMethod};
use crate::terms::{Bend3d, Orthogonality, SquaredNorm};
use crate::variables::Variables;
use serde::Serialize;
use std::time::Instant;

/// eps_f of Eq. 4 as the paper states it (Sec. 5.3), in units it does not give.
pub const EPS_F_PAPER: f64 = 0.005;
/// eps_f of Eq. 4 as used here: on the domain scaled to unit area (the layer's graph of
/// A nodes), so the weight per pixel is eps_f / A and the balance with E_bend3D (which is
/// scale invariant) does not depend on the resolution. Measured on the synthetic cylinder
/// and wave at 120 and 240 px from their exact 2D projections (docs/bend3d.md): the normal
/// error is lowest for eps_f / A between 1e-5 and 1e-4 per pixel, i.e. eps_f of 0.14 to
/// 0.35 on the unit-area domain; 0.25 is used. The paper's 0.005 read in pixel units pins
/// the result to the local lift (9.2 deg on the cylinder instead of about 1).
pub const EPS_F: f64 = 0.25;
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
            extra: Vec::new(),
        }
    }
}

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
    let solver = AugmentedLagrangian::new(params.al).with_restoration(restore_to_lift(
        z.offset,
        u,
        v,
        uu0,
        vv0,
        ORTHOGONALITY_TOL,
    ));
    let (problem, report) =
        minimize_constrained_with(problem, solver, params.max_outer, Some(log.clone()))?;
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
        solver: "augmented-lagrangian + levenberg-marquardt".into(),
        unknowns: 2 * n,
        energy_before,
        energy_after: without_penalties(&problem.model),
        iterations: report.outer_iterations,
        max_constraint_violation: Some(report.max_violation),
        seconds: [("total".to_string(), t0.elapsed().as_secs_f64())]
            .into_iter()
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
