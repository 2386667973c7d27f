//! Newton's method on the feasible set of the orthogonality constraint of Eq. 4: at every
//! node u_z v_z = -c with c = u . v fixed, a hyperbola in the (u_z, v_z) plane. Each node
//! keeps the branch it starts on (the one the lift's labeling chose, Sec. 5.3) and moves
//! along it by one parameter t, so the constrained problem in 2n unknowns becomes an
//! unconstrained one in n unknowns whose iterates are feasible to rounding.
//!
//! In the rotated coordinates a = (u_z + v_z)/sqrt 2, b = (u_z - v_z)/sqrt 2 the constraint
//! reads a^2 - b^2 = -2c:
//! - c >= 0: t = a, b = sigma sqrt(t^2 + 2c);
//! - c < 0: t = b, a = sigma sqrt(t^2 + 2|c|);
//!
//! with sigma = +-1 the branch. Both are smooth for c != 0; |c| is kept above [`C_MIN`] so
//! that the branch's corner at c = 0 stays differentiable (the violation this leaves is
//! below C_MIN).
//!
//! With z(t) the map and E the model's energy (a sum of squared residuals), the step solves
//! the reduced Newton system
//!
//!   (P^T (J^T W J) P + diag(max(0, (J^T W r) . z''))) dt = -P^T J^T W r,  P = dz/dt,
//!
//! Levenberg-Marquardt damped (a step that raises the energy is first shortened along its
//! direction, [`BranchNewtonParams::backtracking_steps`]), on the node adjacency pattern
//! (a quarter of the nonzeros of the (u_z, v_z) system, so each sparse Cholesky costs far
//! less). E_bend3D's residuals are
//! linear in z, so the only second-order term the Gauss-Newton part lacks is the map's
//! curvature (J^T W r) . z''; its positive part keeps the system positive definite far
//! from the minimum, and near it (once a step gains less than
//! [`BranchNewtonParams::exact_hessian_below`]) the steps take the whole term, the exact
//! Hessian, falling back to the positive part where that is not positive definite or does
//! not descend. It is the feasible start
//! of the augmented Lagrangian ([`super::augmented_lagrangian`]), which then only has to
//! confirm the KKT point; [`multipliers`] gives it the matching Lagrange multipliers.

use super::amg::{Amg, AmgParams};
use super::backtracking::next_trial_length;
use super::cholesky::SparseCholesky;
use super::gauss_newton::ModelProblem;
use super::pcg::Pcg;
use crate::domain::NONE;
use crate::error::{Error, Result};
use crate::sparse::Pattern;
use crate::variables::Block;
use serde::{Deserialize, Serialize};

/// Smallest |u . v| a branch is built for: below it the hyperbola is that of +-C_MIN.
pub const C_MIN: f64 = 1e-12;

/// One node's branch of u_z v_z = -c.
#[derive(Debug, Clone, Copy)]
pub struct HyperbolaBranch {
    /// |c| (at least C_MIN).
    c: f64,
    /// Whether c < 0 (then t = b and a is the square root).
    negative: bool,
    sigma: f64,
}

/// A point of a branch with its first and second derivatives in t.
#[derive(Debug, Clone, Copy)]
pub struct BranchPoint {
    pub z: [f64; 2],
    pub dz: [f64; 2],
    pub ddz: [f64; 2],
}

impl HyperbolaBranch {
    /// The branch of u_z v_z = -c nearest to (u_z, v_z) and the parameter of the point on
    /// it with the same free coordinate (the point itself when it is feasible).
    pub fn through(c: f64, uz: f64, vz: f64) -> (Self, f64) {
        let a = (uz + vz) * std::f64::consts::FRAC_1_SQRT_2;
        let b = (uz - vz) * std::f64::consts::FRAC_1_SQRT_2;
        let negative = c < 0.0;
        let (t, root) = if negative { (b, a) } else { (a, b) };
        let sigma = if root < 0.0 { -1.0 } else { 1.0 };
        (
            HyperbolaBranch {
                c: c.abs().max(C_MIN),
                negative,
                sigma,
            },
            t,
        )
    }

    pub fn eval(&self, t: f64) -> BranchPoint {
        let s = (t * t + 2.0 * self.c).sqrt();
        let ds = t / s;
        let dds = 2.0 * self.c / (s * s * s);
        let h = std::f64::consts::FRAC_1_SQRT_2;
        let sg = self.sigma;
        if self.negative {
            // a = sigma s, b = t.
            BranchPoint {
                z: [h * (sg * s + t), h * (sg * s - t)],
                dz: [h * (sg * ds + 1.0), h * (sg * ds - 1.0)],
                ddz: [h * sg * dds, h * sg * dds],
            }
        } else {
            // a = t, b = sigma s.
            BranchPoint {
                z: [h * (t + sg * s), h * (t - sg * s)],
                dz: [h * (1.0 + sg * ds), h * (1.0 - sg * ds)],
                ddz: [h * sg * dds, -h * sg * dds],
            }
        }
    }
}

/// Settings of [`minimize_on_branches`].
#[derive(Debug, Clone, Copy, Serialize)]
pub struct BranchNewtonParams {
    pub max_iters: usize,
    /// Stop when one accepted step lowers the energy by less than this fraction.
    pub rel_tol: f64,
    /// Once an accepted step lowers the energy by less than this fraction, the steps try
    /// the exact Hessian, whose curvature term may be negative, before the safeguarded one
    /// ([`EXACT_HESSIAN_BELOW`]); 0: the safeguarded Hessian always.
    pub exact_hessian_below: f64,
    /// How each step's reduced system is solved.
    pub linear: BranchLinear,
    /// Shortened trials along a safeguarded step that raised the energy, before the
    /// damping is raised and the system solved again ([`BACKTRACKING_STEPS`]; 0: none).
    pub backtracking_steps: usize,
}

/// Default of [`BranchNewtonParams::backtracking_steps`]. On water_jug l1 the first
/// safeguarded step at full resolution raises Eq. 4's energy (the branch map's curvature:
/// gain ratio -0.02); raising the damping by 10x five times did not change that step, so
/// it cost five factorizations (0.3 s each), where one shortened step (to 0.49) gains 95%
/// of its prediction: 17 -> 7 factorizations, branch Newton 10.0 -> 3.9 s (bench medians),
/// Eq. 4's energy 1e-6 lower (docs/bend3d.md, "Shortened steps"). The other inputs of the
/// quality set keep their figures.
pub const BACKTRACKING_STEPS: usize = 4;

/// The linear solver of branch Newton's reduced systems (one unknown per node).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BranchLinear {
    /// Sparse Cholesky (nested dissection on the node positions): exact steps, and a
    /// failed factorization is the test of positive definiteness.
    Cholesky,
    /// CG preconditioned by smoothed-aggregation AMG ([`super::amg`]), built for each
    /// damped matrix, to relative residual `tol`: an inexact Newton step. CG's breakdown
    /// (p^T A p <= 0) or an AMG setup failure stands for a failed factorization.
    Amg { tol: f64 },
}

/// Iteration cap of [`BranchLinear::Amg`]'s CG (water_jug l1's reduced systems took about
/// 104): hitting it counts as a failed factorization.
pub const BRANCH_AMG_MAX_ITERS: usize = 200;

impl BranchLinear {
    /// Whether each step's system is solved exactly (up to rounding).
    pub fn is_direct(&self) -> bool {
        matches!(self, BranchLinear::Cholesky)
    }
}

/// Default of [`BranchNewtonParams::exact_hessian_below`]. With the curvature term's
/// negative part dropped the steps converge linearly near the minimum (each lowers the
/// energy by about a fifth of the last); the exact Hessian converges quadratically there.
/// Far from it the exact Hessian is often indefinite (vacuum l1: five failed
/// factorizations on the first step), hence the switch once steps gain less than 10%, and
/// a failed exact step (not positive definite, or gaining less than
/// [`EXACT_STEP_MIN_RATIO`] of its prediction) ends the exact steps of that run.
/// Vacuum l1: 5 instead of 8 full-resolution factorizations, Eq. 4's energy 42.71038
/// against 42.71099 (docs/bend3d.md, "Exact Hessian near the minimum").
pub const EXACT_HESSIAN_BELOW: f64 = 0.1;
/// The least fraction of its predicted decrease an exact-Hessian step must gain to be
/// taken (a trust-region ratio test); otherwise the step is solved again with the
/// safeguarded Hessian, which branch Newton then keeps.
pub const EXACT_STEP_MIN_RATIO: f64 = 0.25;

impl Default for BranchNewtonParams {
    fn default() -> Self {
        BranchNewtonParams {
            max_iters: 50,
            rel_tol: 1e-9,
            exact_hessian_below: EXACT_HESSIAN_BELOW,
            linear: BranchLinear::Cholesky,
            backtracking_steps: BACKTRACKING_STEPS,
        }
    }
}

/// What [`minimize_on_branches`] did.
#[derive(Debug, Clone, Serialize)]
pub struct BranchNewtonReport {
    pub iterations: usize,
    pub factorizations: usize,
    /// CG iterations summed over the steps ([`BranchLinear::Amg`]; 0 for Cholesky).
    pub cg_iterations: usize,
    /// Steps taken shortened ([`BranchNewtonParams::backtracking_steps`]).
    pub backtracked: usize,
    pub energy_before: f64,
    pub energy_after: f64,
    /// Stopped because a step lowered the energy by less than `rel_tol` (not by the
    /// iteration cap or the damping limit).
    pub converged: bool,
}

/// The reduced system's pattern and where each entry of the (u_z, v_z) pattern goes in it.
struct Reduction {
    pattern: Pattern,
    /// Per entry of the full pattern: its position in the reduced one.
    target: Vec<usize>,
    /// Per unknown of the full system: (node, component).
    node_comp: Vec<(u32, u8)>,
}

fn reduction(full: &Pattern, node_comp: Vec<(u32, u8)>, n: usize) -> Reduction {
    let mut upper: Vec<Vec<u32>> = vec![Vec::new(); n];
    for col in 0..full.n {
        let j = node_comp[col].0;
        for &row in &full.row_idx[full.col_ptr[col]..full.col_ptr[col + 1]] {
            let i = node_comp[row as usize].0;
            if i <= j {
                upper[j as usize].push(i);
            }
        }
    }
    let mut ptr = vec![0usize; n + 1];
    let mut rows = Vec::new();
    for (j, col) in upper.iter_mut().enumerate() {
        col.push(j as u32);
        col.sort_unstable();
        col.dedup();
        rows.extend_from_slice(col);
        ptr[j + 1] = rows.len();
    }
    let pattern = Pattern::from_upper(n, &ptr, &rows);
    let mut target = vec![0usize; full.row_idx.len()];
    for col in 0..full.n {
        let j = node_comp[col].0 as usize;
        let range = pattern.col_ptr[j]..pattern.col_ptr[j + 1];
        for k in full.col_ptr[col]..full.col_ptr[col + 1] {
            let i = node_comp[full.row_idx[k] as usize].0;
            let at = pattern.row_idx[range.clone()]
                .binary_search(&i)
                .expect("every coupled node pair is in the reduced pattern");
            target[k] = range.start + at;
        }
    }
    Reduction {
        pattern,
        target,
        node_comp,
    }
}

/// Minimizes the model's energy over the branches: node k's (u_z, v_z) = the `z` block's
/// two components = `branches[k].eval(t[k])`. `t` holds the start and receives the result;
/// the model's variables are left at z(t). `positions` (one per node) order the Cholesky
/// factorization by nested dissection.
///
/// Every variable of the model must be a free component of `z`.
pub fn minimize_on_branches(
    problem: &mut ModelProblem,
    z: Block,
    branches: &[HyperbolaBranch],
    t: &mut [f64],
    positions: Vec<[f32; 2]>,
    params: BranchNewtonParams,
) -> Result<BranchNewtonReport> {
    let n = branches.len();
    let free = problem.assembler.free_of_var().to_vec();
    if problem.assembler.n_free() != 2 * n || z.dim != 2 || z.n_nodes != n {
        return Err(Error::solver(
            "branch-newton",
            "the model's unknowns are not exactly the (u_z, v_z) block",
        ));
    }
    let mut node_comp = vec![(0u32, 0u8); 2 * n];
    for k in 0..n {
        for c in 0..2 {
            let f = free[z.index(k as u32, c) as usize];
            if f == NONE {
                return Err(Error::solver("branch-newton", "a z component is fixed"));
            }
            node_comp[f as usize] = (k as u32, c as u8);
        }
    }
    let red = reduction(problem.assembler.pattern(), node_comp, n);
    let mut cholesky = SparseCholesky::new();
    cholesky.set_coordinates(positions, vec![0; n]);

    let mut x = problem.model.vars.values.clone();
    let place = |x: &mut [f64], t: &[f64]| -> Vec<BranchPoint> {
        let points: Vec<BranchPoint> = branches.iter().zip(t).map(|(b, &t)| b.eval(t)).collect();
        for (k, p) in points.iter().enumerate() {
            x[z.index(k as u32, 0) as usize] = p.z[0];
            x[z.index(k as u32, 1) as usize] = p.z[1];
        }
        points
    };
    let mut points = place(&mut x, t);
    let energy_before = problem.model.energy_at(&x);
    let mut energy = energy_before;
    let mut damping = 1e-6;
    let mut report = BranchNewtonReport {
        iterations: 0,
        factorizations: 0,
        cg_iterations: 0,
        backtracked: 0,
        energy_before,
        energy_after: energy_before,
        converged: false,
    };
    let mut matrix = vec![0.0; red.pattern.row_idx.len()];
    let mut rhs = vec![0.0; n];
    // Whether steps try the exact Hessian (the map's curvature of either sign), and whether
    // an exact step has failed: then the safeguarded Hessian for the rest of the run, so
    // the switch costs at most one factorization over it. (Trying again a decade of gains
    // later was measured: water_jug l1's exact Hessian stays indefinite at the same node,
    // and each retry cost a factorization; docs/bend3d.md.)
    let (mut full_curvature, mut exact_failed) = (false, false);
    'outer: for _ in 0..params.max_iters {
        report.iterations += 1;
        problem.assembler.assemble(&problem.model, &x);
        let full = problem.assembler.pattern();
        let (m, g) = (problem.assembler.matrix(), problem.assembler.gradient());
        matrix.iter_mut().for_each(|v| *v = 0.0);
        rhs.iter_mut().for_each(|v| *v = 0.0);
        let d = |f: usize| {
            let (k, c) = red.node_comp[f];
            points[k as usize].dz[c as usize]
        };
        for col in 0..full.n {
            let dc = d(col);
            for k in full.col_ptr[col]..full.col_ptr[col + 1] {
                matrix[red.target[k]] += d(full.row_idx[k] as usize) * m[k] * dc;
            }
            let (node, c) = red.node_comp[col];
            let p = &points[node as usize];
            rhs[node as usize] -= p.dz[c as usize] * g[col];
        }
        // The map's curvature (J^T W r) . z'' per node, kept where it is positive so the
        // system stays positive definite.
        let mut curvature = vec![0.0; n];
        for col in 0..full.n {
            let (node, c) = red.node_comp[col];
            curvature[node as usize] += g[col] * points[node as usize].ddz[c as usize];
        }
        for (k, &dk) in red.pattern.diag.iter().enumerate() {
            matrix[dk] += curvature[k].max(0.0);
        }
        let mut use_full = full_curvature;
        loop {
            let mut damped = matrix.clone();
            if use_full {
                for (k, &dk) in red.pattern.diag.iter().enumerate() {
                    damped[dk] += curvature[k].min(0.0);
                }
            }
            for &dk in &red.pattern.diag {
                damped[dk] += damping * matrix[dk].abs().max(1e-12);
            }
            // A diagonal entry <= 0 rules out positive definiteness, so the exact Hessian
            // fails without a factorization (water_jug l1: a node whose Gauss-Newton
            // diagonal is 0 and whose curvature is negative).
            if use_full
                && red
                    .pattern
                    .diag
                    .iter()
                    .any(|&dk| damped[dk] <= 0.0 || damped[dk].is_nan())
            {
                (use_full, full_curvature, exact_failed) = (false, false, true);
                continue;
            }
            report.factorizations += 1;
            let solved = match params.linear {
                BranchLinear::Cholesky => {
                    cholesky.factorize(&red.pattern, &damped).and_then(|_| {
                        let mut dt = rhs.clone();
                        cholesky.solve_in_place(&mut dt).map(|_| dt)
                    })
                }
                BranchLinear::Amg { tol } => Amg::new(&red.pattern, &damped, &AmgParams::default())
                    .and_then(|mut amg| {
                        let pcg = Pcg {
                            tol,
                            max_iters: BRANCH_AMG_MAX_ITERS,
                        };
                        let mut dt = vec![0.0; n];
                        let r = amg.solve(&pcg, &red.pattern, &damped, &rhs, &mut dt);
                        report.cg_iterations += r.iterations;
                        if r.converged {
                            Ok(dt)
                        } else {
                            Err(Error::solver("branch-newton", "CG did not converge"))
                        }
                    }),
            };
            let Ok(dt) = solved else {
                if use_full {
                    (use_full, full_curvature, exact_failed) = (false, false, true);
                    continue;
                }
                damping *= 10.0;
                if damping > 1e12 {
                    break 'outer;
                }
                continue;
            };
            // An exact step counts only where its quadratic model held: it gained at least
            // EXACT_STEP_MIN_RATIO of the decrease the model predicted (rhs . dt for
            // E = r^T W r).
            let predicted: f64 = rhs.iter().zip(&dt).map(|(a, b)| a * b).sum();
            let mut t_new: Vec<f64> = t.iter().zip(&dt).map(|(a, b)| a + b).collect();
            let mut x_new = x.clone();
            let mut points_new = place(&mut x_new, &t_new);
            let mut e_new = problem.model.energy_at(&x_new);
            // A safeguarded step that raises the energy is shortened along its direction
            // (a descent direction: the safeguarded Hessian is positive definite) before
            // the damping is raised ([`super::backtracking`]).
            let mut step = 1.0;
            if !use_full && e_new > energy {
                let mut e_trial = e_new;
                for _ in 0..params.backtracking_steps {
                    step = next_trial_length(energy, predicted, step, e_trial);
                    let t_try: Vec<f64> = t.iter().zip(&dt).map(|(a, b)| a + step * b).collect();
                    let mut x_try = x.clone();
                    let points_try = place(&mut x_try, &t_try);
                    let e_try = problem.model.energy_at(&x_try);
                    e_trial = e_try;
                    if e_try < energy {
                        (t_new, x_new, points_new, e_new) = (t_try, x_try, points_try, e_try);
                        break;
                    }
                }
            }
            if use_full && !(energy - e_new >= EXACT_STEP_MIN_RATIO * predicted) {
                (use_full, full_curvature, exact_failed) = (false, false, true);
                continue;
            }
            if e_new <= energy {
                // A shortened step's small gain says nothing of convergence.
                let done = step == 1.0 && energy - e_new <= params.rel_tol * energy.abs();
                if !exact_failed && energy - e_new <= params.exact_hessian_below * energy.abs() {
                    full_curvature = true;
                }
                t.copy_from_slice(&t_new);
                x = x_new;
                points = points_new;
                energy = e_new;
                if step < 1.0 {
                    report.backtracked += 1;
                } else {
                    damping = (damping / 10.0).max(1e-9);
                }
                if done {
                    report.converged = true;
                    break 'outer;
                }
                break;
            }
            damping *= 10.0;
            if damping > 1e12 {
                break 'outer;
            }
        }
    }
    report.energy_after = energy;
    problem.model.vars.values = x;
    Ok(report)
}

/// Lagrange multipliers of u_z v_z + c = 0 at a minimizer over the branches: at such a
/// point grad E is normal to each node's hyperbola, grad E + lambda grad c = 0, so per node
/// lambda = -(grad E . grad c) / |grad c|^2 with grad c = (v_z, u_z). `gradient` is the
/// assembler's J^T W r (half of grad E).
pub fn multipliers(problem: &ModelProblem, z: Block, gradient: &[f64]) -> Vec<f64> {
    let free = problem.assembler.free_of_var();
    let x = &problem.model.vars.values;
    (0..z.n_nodes as u32)
        .map(|k| {
            let (iu, iv) = (z.index(k, 0) as usize, z.index(k, 1) as usize);
            let (uz, vz) = (x[iu], x[iv]);
            let (gu, gv) = (
                2.0 * gradient[free[iu] as usize],
                2.0 * gradient[free[iv] as usize],
            );
            let norm2 = uz * uz + vz * vz;
            if norm2 > 0.0 {
                -(gu * vz + gv * uz) / norm2
            } else {
                0.0
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn branches_are_feasible_and_their_derivatives_match_differences() {
        for &(c, uz, vz) in &[
            (0.3, 0.7, -0.2),
            (0.3, -0.5, 0.6),
            (-0.2, 0.4, 0.5),
            (-0.2, -0.4, -0.5),
            (0.0, 0.0, 0.8),
        ] {
            let (b, t0) = HyperbolaBranch::through(c, uz, vz);
            for t in [t0, t0 + 0.3, t0 - 0.7] {
                let p = b.eval(t);
                assert!(
                    (p.z[0] * p.z[1] + c).abs() < 1e-11,
                    "c {c} t {t}: {:?}",
                    p.z
                );
                let h = 1e-5;
                let (p1, p0) = (b.eval(t + h), b.eval(t - h));
                for k in 0..2 {
                    let fd = (p1.z[k] - p0.z[k]) / (2.0 * h);
                    assert!((fd - p.dz[k]).abs() < 1e-6, "dz");
                    let fdd = (p1.dz[k] - p0.dz[k]) / (2.0 * h);
                    assert!(
                        (fdd - p.ddz[k]).abs() < 1e-4 * (1.0 + p.ddz[k].abs()),
                        "ddz"
                    );
                }
            }
        }
        // A feasible start is reproduced exactly.
        let (b, t) = HyperbolaBranch::through(0.25, 1.0, -0.25);
        let p = b.eval(t);
        assert!((p.z[0] - 1.0).abs() < 1e-12 && (p.z[1] + 0.25).abs() < 1e-12);
    }
}
