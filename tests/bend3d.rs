//! The 3D BendField (Eq. 4): residuals against hand-computed differences, invariance
//! under a quarter turn of the image, the augmented Lagrangian against a closed-form
//! constrained optimum, and normals of synthetic scenes from their exact projections.

use bendfield::domain::{Mask, PixelGraph};
use bendfield::lift::{lift, normal, NodeHint};
use bendfield::model::Model;
use bendfield::pipeline::bend3d::{bend3d, Bend3dParams, BranchNewtonMode, EPS_F_EXACT_2D};
use bendfield::solvers::augmented_lagrangian::{
    minimize_constrained, minimize_constrained_with, AlParams, AugmentedLagrangian,
};
use bendfield::solvers::branch_newton::{
    minimize_on_branches, multipliers, BranchNewtonParams, HyperbolaBranch, BACKTRACKING_STEPS,
};
use bendfield::solvers::gauss_newton::ModelProblem;
use bendfield::solvers::LinearMethod;
use bendfield::synth::{generate, SceneKind, SceneParams};
use bendfield::term::{Residual, Term};
use bendfield::terms::{Bend3d, Orthogonality};
use bendfield::variables::Variables;

mod common;
use common::{Lcg, Saturating};

fn field(n: usize, rng: &mut Lcg) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let r = |rng: &mut Lcg| rng.range(-1.0, 1.0);
    let u = (0..2 * n).map(|_| r(rng)).collect();
    let v = (0..2 * n).map(|_| r(rng)).collect();
    let z = (0..2 * n).map(|_| r(rng)).collect();
    (u, v, z)
}

/// E_bend3D summed by hand: every quadrant (right/left x up/down) of every node, one-sided
/// differences along x and y (y up, rows down), weight 1/4.
fn hand_energy(mask: &Mask, graph: &PixelGraph, u: &[f64], v: &[f64], z: &[f64]) -> f64 {
    let node = |c: i64, r: i64| -> Option<usize> {
        if c < 0 || r < 0 || c as usize >= mask.width || r as usize >= mask.height {
            return None;
        }
        graph.node_at(c as usize, r as usize).map(|n| n as usize)
    };
    let uu = |k: usize| [u[2 * k], u[2 * k + 1], z[2 * k]];
    let vv = |k: usize| [v[2 * k], v[2 * k + 1], z[2 * k + 1]];
    let mut total = 0.0;
    for k in 0..graph.n_nodes() {
        let [c, r] = graph.pixel(k as u32);
        let (c, r) = (c as i64, r as i64);
        for (dx, dy) in [(1i64, 1i64), (-1, 1), (-1, -1), (1, -1)] {
            // dy = +1 is up, i.e. the row above.
            let (Some(a), Some(b)) = (node(c + dx, r), node(c, r - dy)) else {
                continue;
            };
            let d = |f: &dyn Fn(usize) -> [f64; 3], dir: [f64; 2]| -> [f64; 3] {
                let (f0, fa, fb) = (f(k), f(a), f(b));
                [0, 1, 2].map(|i| {
                    let gx = (fa[i] - f0[i]) * dx as f64;
                    let gy = (fb[i] - f0[i]) * dy as f64;
                    gx * dir[0] + gy * dir[1]
                })
            };
            let (u0, v0) = (uu(k), vv(k));
            let n0 = [
                u0[1] * v0[2] - u0[2] * v0[1],
                u0[2] * v0[0] - u0[0] * v0[2],
                u0[0] * v0[1] - u0[1] * v0[0],
            ];
            let dv = d(&vv, [u0[0], u0[1]]);
            let du = d(&uu, [v0[0], v0[1]]);
            let r1: f64 = (0..3).map(|i| n0[i] * dv[i]).sum();
            let r2: f64 = (0..3).map(|i| n0[i] * du[i]).sum();
            total += 0.25 * (r1 * r1 + r2 * r2);
        }
    }
    total
}

fn energy_of(graph: &PixelGraph, u: &[f64], v: &[f64], z: &[f64]) -> f64 {
    let mut vars = Variables::new(graph.n_nodes());
    let zb = vars.add_block("z", 2);
    vars.block_values_mut(zb).copy_from_slice(z);
    let mut model = Model::new(vars);
    model.add_residual(1.0, Bend3d::new(graph, zb, u, v));
    model.energies()[0].energy
}

const NOTCHED: &str = "\
.######.
########
###..###
########
.######.
";

#[test]
fn bend3d_residuals_match_hand_computed_differences() {
    let mask = Mask::from_ascii(NOTCHED);
    let graph = PixelGraph::new(&mask);
    let mut rng = Lcg(7);
    for _ in 0..5 {
        let (u, v, z) = field(graph.n_nodes(), &mut rng);
        let ours = energy_of(&graph, &u, &v, &z);
        let hand = hand_energy(&mask, &graph, &u, &v, &z);
        assert!(
            (ours - hand).abs() <= 1e-12 * hand.max(1.0),
            "{ours} vs {hand}"
        );
    }
}

#[test]
fn bend3d_is_affine_in_z_and_its_jacobian_is_exact() {
    let mask = Mask::from_ascii(NOTCHED);
    let graph = PixelGraph::new(&mask);
    let mut rng = Lcg(11);
    let (u, v, z) = field(graph.n_nodes(), &mut rng);
    let mut vars = Variables::new(graph.n_nodes());
    let zb = vars.add_block("z", 2);
    let term = bendfield::term::AutoDiff(Bend3d::new(&graph, zb, &u, &v));
    assert!(Term::is_linear(&term));
    // Affine: r(z0 + t dz) is linear in t for every element.
    let (_, _, dz) = field(graph.n_nodes(), &mut rng);
    let mut idx = [0u32; 6];
    for e in 0..Term::n_elements(&term) {
        Term::variables(&term, e, &mut idx);
        let at = |t: f64| {
            let x: Vec<f64> = idx
                .iter()
                .map(|&i| z[i as usize] + t * dz[i as usize])
                .collect();
            let mut r = [0.0; 2];
            Term::residuals(&term, e, &x, &mut r);
            r
        };
        let (a, b, c) = (at(0.0), at(1.0), at(2.0));
        for k in 0..2 {
            assert!((c[k] - 2.0 * b[k] + a[k]).abs() < 1e-12);
        }
    }
    // The orthogonality constraint's hand Jacobian equals autodiff.
    let ortho = Orthogonality::new(zb, &u, &v);
    assert!(bendfield::term::check_jacobian(&ortho, &ortho, &z) < 1e-14);
}

#[test]
fn bend3d_energy_is_invariant_under_a_quarter_turn_of_the_image() {
    let mask = Mask::from_ascii(NOTCHED);
    let graph = PixelGraph::new(&mask);
    // The image turned by 90 degrees counter-clockwise: pixel (c, r) goes to (r, W-1-c),
    // vectors (x, y) to (-y, x).
    let w = mask.width;
    let turned = common::turned_a_quarter(&mask);
    let graph2 = PixelGraph::new(&turned);
    let mut rng = Lcg(3);
    let (u, v, z) = field(graph.n_nodes(), &mut rng);
    let (u2, v2, z2) = common::turned_z_field(&graph, &graph2, w, (&u, &v, &z));
    let (a, b) = (
        energy_of(&graph, &u, &v, &z),
        energy_of(&graph2, &u2, &v2, &z2),
    );
    assert!((a - b).abs() <= 1e-12 * a.max(1.0), "{a} vs {b}");
}

/// min (x - 2)^2 + (y - 1)^2 subject to x y = 1 (one node; the Orthogonality constraint
/// with u.v = -1 reads x y - 1 = 0), started at (1, 1). Eliminating y = 1/x leaves the 1D
/// problem f(x) = (x - 2)^2 + (1/x - 1)^2, whose minimizer on [1, 3] is the root of f'(x),
/// found by bisection. Returns the problem, x* and f(x*).
fn closed_form_problem() -> (ModelProblem, bendfield::variables::Block, f64, f64) {
    let reduced = |x: f64| (x - 2.0).powi(2) + (1.0 / x - 1.0).powi(2);
    let d = |x: f64| 2.0 * (x - 2.0) - 2.0 * (1.0 / x - 1.0) / (x * x);
    let (mut lo, mut hi) = (1.0, 3.0);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if d(mid) > 0.0 {
            hi = mid
        } else {
            lo = mid
        }
    }
    let x_star = 0.5 * (lo + hi);
    let mut vars = Variables::new(1);
    let zb = vars.add_block("z", 2);
    vars.block_values_mut(zb).copy_from_slice(&[1.0, 1.0]);
    let mut model = Model::new(vars);
    struct Target;
    impl Residual for Target {
        fn name(&self) -> &str {
            "target"
        }
        fn n_elements(&self) -> usize {
            1
        }
        fn arity(&self) -> usize {
            2
        }
        fn n_residuals(&self) -> usize {
            2
        }
        fn variables(&self, _e: usize, out: &mut [u32]) {
            out[0] = 0;
            out[1] = 1;
        }
        fn eval<D: bendfield::term::Scalar>(&self, _e: usize, x: &[D], r: &mut [D]) {
            r[0] = x[0] - 2.0;
            r[1] = x[1] - 1.0;
        }
        fn is_linear(&self) -> bool {
            true
        }
    }
    model.add_residual(1.0, Target);
    model.add_constraint(Orthogonality::new(zb, &[1.0, 0.0], &[-1.0, 0.0]));
    let problem = ModelProblem::new(model, LinearMethod::Cholesky);
    (problem, zb, x_star, reduced(x_star))
}

#[test]
fn augmented_lagrangian_matches_a_closed_form_constrained_optimum() {
    let (problem, _, x_star, f_star) = closed_form_problem();
    let params = AlParams {
        tol: 1e-10,
        rel_tol: 1e-12,
        ..Default::default()
    };
    let (problem, report) = minimize_constrained(problem, params, 50, None).unwrap();
    let x = problem.model.vars.values.clone();
    assert!(report.converged, "{report:?}");
    assert!((x[0] - x_star).abs() < 1e-6, "x = {} vs {x_star}", x[0]);
    assert!((x[1] - 1.0 / x_star).abs() < 1e-6);
    assert!((report.objective - f_star).abs() < 1e-9);
    assert!(report.max_violation < 1e-10);
}

/// Branch Newton on a one-node problem from `start`, on the branch of u_z v_z = 1
/// (u.v = -1) through it.
fn one_node_on_its_branch(
    problem: &mut ModelProblem,
    zb: bendfield::variables::Block,
    start: [f64; 2],
    params: BranchNewtonParams,
) -> bendfield::solvers::branch_newton::BranchNewtonReport {
    problem.model.vars.values.copy_from_slice(&start);
    let (branch, t0) = HyperbolaBranch::through(-1.0, start[0], start[1]);
    let mut t = vec![t0];
    minimize_on_branches(problem, zb, &[branch], &mut t, vec![[0.0, 0.0]], params).unwrap()
}

/// Branch Newton on the closed-form problem from (1, 1).
fn closed_form_on_its_branch(
    problem: &mut ModelProblem,
    zb: bendfield::variables::Block,
    params: BranchNewtonParams,
) -> bendfield::solvers::branch_newton::BranchNewtonReport {
    one_node_on_its_branch(problem, zb, [1.0, 1.0], params)
}

#[test]
fn branch_newton_and_its_multipliers_match_the_closed_form_optimum() {
    let (mut problem, zb, x_star, f_star) = closed_form_problem();
    let report = closed_form_on_its_branch(
        &mut problem,
        zb,
        BranchNewtonParams {
            max_iters: 100,
            rel_tol: 1e-15,
            ..Default::default()
        },
    );
    let x = problem.model.vars.values.clone();
    assert!(
        (x[0] - x_star).abs() < 1e-6,
        "x = {} vs {x_star} ({report:?})",
        x[0]
    );
    assert!(
        (x[0] * x[1] - 1.0).abs() < 1e-12,
        "feasible at every iterate"
    );
    assert!((report.energy_after - f_star).abs() < 1e-9);
    // The multiplier of grad E + lambda grad c = 0, then the augmented Lagrangian started
    // there confirms the KKT point at once.
    problem.assembler.assemble(&problem.model, &x);
    let gradient = problem.assembler.gradient().to_vec();
    let lambda = multipliers(&problem, zb, &gradient);
    let expected = -2.0 * (x[0] - 2.0) / x[1];
    assert!(
        (lambda[0] - expected).abs() < 1e-6,
        "{} vs {expected}",
        lambda[0]
    );
    let params = AlParams {
        tol: 1e-10,
        rel_tol: 1e-12,
        ..Default::default()
    };
    let solver = AugmentedLagrangian::new(params).with_multipliers(vec![lambda]);
    let (problem, warm) = minimize_constrained_with(problem, solver, 50, None).unwrap();
    let (_, cold) = minimize_constrained(closed_form_problem().0, params, 50, None).unwrap();
    eprintln!(
        "outer iterations: {} from the branch optimum, {} from the start",
        warm.outer_iterations, cold.outer_iterations
    );
    assert!(warm.converged, "{warm:?}");
    assert!(
        warm.outer_iterations < cold.outer_iterations,
        "{warm:?} vs {cold:?}"
    );
    assert!((problem.model.vars.values[0] - x_star).abs() < 1e-6);
}

/// Branch Newton on tanh(u_z - 1)^2 along u_z v_z = 1 from u_z = 3: the first steps raise
/// the energy; shortening them along their direction reaches the same optimum (u_z = 1)
/// with fewer factorizations than raising the damping alone.
#[test]
fn branch_newton_shortens_a_step_that_raises_the_energy() {
    let run = |backtracking_steps: usize| {
        let mut vars = Variables::new(1);
        let zb = vars.add_block("z", 2);
        vars.block_values_mut(zb).copy_from_slice(&[3.0, 1.0 / 3.0]);
        let mut model = Model::new(vars);
        model.add_term(1.0, Saturating(1.0));
        model.add_constraint(Orthogonality::new(zb, &[1.0, 0.0], &[-1.0, 0.0]));
        let mut problem = ModelProblem::new(model, LinearMethod::Cholesky);
        let params = BranchNewtonParams {
            max_iters: 100,
            rel_tol: 1e-12,
            exact_hessian_below: 0.0,
            backtracking_steps,
            ..Default::default()
        };
        let report = one_node_on_its_branch(&mut problem, zb, [3.0, 1.0 / 3.0], params);
        let x = problem.model.vars.values.clone();
        eprintln!("backtracking {backtracking_steps}: {report:?}, z {x:?}");
        assert!((x[0] - 1.0).abs() < 1e-5, "{x:?} ({report:?})");
        assert!((x[0] * x[1] - 1.0).abs() < 1e-12, "feasible");
        report
    };
    let (plain, shortened) = (run(0), run(BACKTRACKING_STEPS));
    assert!(shortened.backtracked > 0, "{shortened:?}");
    assert_eq!(plain.backtracked, 0);
    assert!(
        shortened.factorizations < plain.factorizations,
        "{shortened:?} vs {plain:?}"
    );
}

fn exact_projection_error(kind: SceneKind, size: usize, params: &Bend3dParams) -> (f64, f64, f64) {
    let scene = generate(&SceneParams::new(kind, size, size)).unwrap();
    let graph = PixelGraph::new(&scene.mask);
    let n = graph.n_nodes();
    let (mut u, mut v, mut truth) = (vec![0.0; 2 * n], vec![0.0; 2 * n], vec![[0.0; 3]; n]);
    for k in 0..n {
        let [c, r] = graph.pixel(k as u32);
        let p = r as usize * size + c as usize;
        u[2 * k..2 * k + 2].copy_from_slice(&scene.u3[p][..2]);
        v[2 * k..2 * k + 2].copy_from_slice(&scene.v3[p][..2]);
        truth[k] = scene.normals[p];
    }
    let hints: Vec<NodeHint> = scene
        .hints
        .iter()
        .filter_map(|h| {
            graph
                .node_at(h.pixel[0] as usize, h.pixel[1] as usize)
                .map(|node| NodeHint { node, lean: h.lean })
        })
        .collect();
    let (uu, vv, _) = lift(&graph, &u, &v, &hints).unwrap();
    let mean = |uu: &[[f64; 3]], vv: &[[f64; 3]]| {
        (0..n)
            .map(|k| {
                let m = normal(uu[k], vv[k]);
                let d: f64 = (0..3).map(|i| m[i] * truth[k][i]).sum();
                d.clamp(-1.0, 1.0).acos().to_degrees()
            })
            .sum::<f64>()
            / n as f64
    };
    let refined = bend3d(&graph, &u, &v, &uu, &vv, params, &exact_model()).unwrap();
    let max_dot = (0..n)
        .map(|k| {
            let (a, b) = (refined.uu[k], refined.vv[k]);
            (a[0] * b[0] + a[1] * b[1] + a[2] * b[2]).abs()
        })
        .fold(0.0, f64::max);
    (mean(&uu, &vv), mean(&refined.uu, &refined.vv), max_dot)
}

/// The stage on exact 2D projections.
fn exact_params(mode: BranchNewtonMode) -> Bend3dParams {
    Bend3dParams {
        branch_newton: mode,
        ..Default::default()
    }
}

/// The default spec's bend3d terms with the eps_f that suits exact input.
fn exact_model() -> bendfield::term_kind::StageModel {
    let mut model = bendfield::spec::default_params(bendfield::pipeline::run::Preset::Clean)
        .bend3d
        .expect("the default spec has a bend3d stage")
        .model;
    model.set_weight("foreshortening", EPS_F_EXACT_2D).unwrap();
    model
}

#[test]
fn bend3d_recovers_synthetic_normals_from_exact_projections() {
    // Measured: cylinder 7.07 -> 0.96 deg, wave 7.36 -> 0.54 deg at 120 px, the same in
    // every branch Newton mode.
    for kind in [SceneKind::Cylinder, SceneKind::Wave] {
        let mut results = Vec::new();
        for mode in [
            BranchNewtonMode::Off,
            BranchNewtonMode::AfterRelaxation,
            BranchNewtonMode::FromLift,
        ] {
            let (lifted, refined, max_dot) = exact_projection_error(kind, 120, &exact_params(mode));
            eprintln!("{kind:?} {mode:?}: lift {lifted:.3} -> bend3d {refined:.3} deg");
            assert!(lifted > 5.0, "{kind:?}: the local lift alone is {lifted}");
            assert!(
                refined <= 1.2,
                "{kind:?} {mode:?}: bend3d normals {refined} deg"
            );
            assert!(max_dot <= 1e-6, "{kind:?} {mode:?}: max |U.V| = {max_dot}");
            results.push(refined);
        }
        assert!(
            (results[0] - results[1]).abs() < 0.01,
            "{kind:?}: branch Newton after the relaxation reaches the augmented Lagrangian's result: {results:?}"
        );
    }
}

/// Branch Newton's reduced systems solved by AMG-preconditioned CG (inexact steps) reach
/// the normals of the Cholesky steps; the default backtracking and none agree too.
#[test]
fn branch_newton_linear_solvers_and_backtracking_reach_the_same_normals() {
    use bendfield::solvers::LinearChoice;
    for kind in [SceneKind::Cylinder, SceneKind::Wave] {
        let base = exact_params(BranchNewtonMode::AfterRelaxation);
        let (_, cholesky, _) = exact_projection_error(kind, 120, &base);
        let amg = Bend3dParams {
            branch_linear: LinearChoice::Amg,
            ..base.clone()
        };
        let (_, by_amg, max_dot) = exact_projection_error(kind, 120, &amg);
        let plain = Bend3dParams {
            branch_backtracking: 0,
            ..base.clone()
        };
        let (_, no_backtracking, _) = exact_projection_error(kind, 120, &plain);
        eprintln!("{kind:?}: cholesky {cholesky:.5}, amg {by_amg:.5}, no backtracking {no_backtracking:.5}");
        assert!(
            (by_amg - cholesky).abs() < 0.01,
            "{kind:?}: {by_amg} vs {cholesky}"
        );
        assert!(max_dot <= 1e-6, "{kind:?}: max |U.V| = {max_dot}");
        assert!((no_backtracking - cholesky).abs() < 0.01);
    }
}

/// The closed-form problem started far out on its branch, where full steps overshoot
/// (docs/bend3d.md, "Shortened steps"): shortening them costs no more factorizations than
/// raising the damping alone.
#[test]
fn shortened_steps_cost_no_more_factorizations_far_out_on_the_branch() {
    for start in [8.0, 30.0, 100.0] {
        let mut counts = Vec::new();
        for backtracking_steps in [0, BACKTRACKING_STEPS] {
            let (mut problem, zb, x_star, f_star) = closed_form_problem();
            let params = BranchNewtonParams {
                max_iters: 1000,
                rel_tol: 1e-13,
                backtracking_steps,
                ..Default::default()
            };
            let report = one_node_on_its_branch(&mut problem, zb, [start, 1.0 / start], params);
            let x = problem.model.vars.values[0];
            eprintln!("from {start}, backtracking {backtracking_steps}: {report:?}");
            assert!(
                (x - x_star).abs() < 1e-6,
                "x = {x} vs {x_star} ({report:?})"
            );
            assert!((report.energy_after - f_star).abs() < 1e-10);
            counts.push(report.factorizations);
        }
        assert!(counts[1] <= counts[0], "from {start}: {counts:?}");
    }
}

#[test]
fn branch_newton_rejects_a_linear_solver_it_cannot_use() {
    use bendfield::solvers::LinearChoice;
    let scene = generate(&SceneParams::new(SceneKind::Cylinder, 32, 32)).unwrap();
    let graph = PixelGraph::new(&scene.mask);
    let n = graph.n_nodes();
    let (u, v) = (vec![1.0; 2 * n], vec![0.5; 2 * n]);
    let (uu, vv) = (vec![[1.0, 0.0, 0.0]; n], vec![[0.0, 1.0, 0.0]; n]);
    for choice in [LinearChoice::Pcg, LinearChoice::Multigrid] {
        let params = Bend3dParams {
            branch_linear: choice,
            ..Default::default()
        };
        let Err(e) = bend3d(&graph, &u, &v, &uu, &vv, &params, &exact_model()) else {
            panic!("{choice:?} accepted");
        };
        let m = e.to_string();
        assert!(
            m.contains("branch_linear") && m.contains("cholesky or amg"),
            "{m}"
        );
    }
}

#[test]
fn a_hint_the_3d_stages_turn_over_is_reported_and_kept_hints_are_not() {
    use bendfield::pipeline::run::{run, Preset, RunInputs};
    let scene = generate(&SceneParams::new(SceneKind::Cylinder, 96, 96)).unwrap();
    let params = bendfield::spec::default_params(Preset::Clean);
    let dir = common::tmp("hints", "kept");
    let inputs = RunInputs::from_scene(&scene).unwrap();
    let kept = run(
        &inputs,
        &params,
        &dir,
        bendfield::pipeline::RunRecord::new("t"),
    )
    .unwrap();
    assert!(
        !kept.warnings.iter().any(|w| w.starts_with("hint ")),
        "{:?}",
        kept.warnings
    );
    // The check itself: a normal leaning against a hint, or 60 deg off it, is reported with
    // the hint, its pixel and the angle; one within 45 deg is not.
    use bendfield::pipeline::hint_check::lean_warnings;
    use bendfield::pipeline::inputs::Hint;
    let graph = PixelGraph::new(&bendfield::domain::Mask::full(4, 3));
    let n = graph.n_nodes();
    // U = (1, 0, 0.5), V = (0, 1, 0): N = U x V = (-0.5, 0, 1) / |.|, leaning to -x.
    let (uu, vv) = (vec![[1.0, 0.0, 0.5]; n], vec![[0.0, 1.0, 0.0]; n]);
    let at = |lean: [f64; 2]| Hint {
        pixel: [1, 1],
        lean,
    };
    let angle = |deg: f64| {
        let r = (180.0f64 - deg).to_radians();
        [r.cos(), r.sin()]
    };
    assert!(lean_warnings(&graph, &[at(angle(0.0)), at(angle(40.0))], &uu, &vv).is_empty());
    let w = lean_warnings(
        &graph,
        &[at(angle(0.0)), at(angle(60.0)), at([1.0, 0.0])],
        &uu,
        &vv,
    );
    assert_eq!(w.len(), 2, "{w:?}");
    assert!(
        w[0].starts_with("hint 1 at pixel [1, 1]") && w[0].contains("60.0 deg"),
        "{}",
        w[0]
    );
    assert!(
        w[1].starts_with("hint 2 at pixel [1, 1]") && w[1].contains("180.0 deg"),
        "{}",
        w[1]
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// Near the minimum the exact Hessian (the map's curvature of either sign) converges
/// quadratically where its positive part alone converges linearly: the same optimum in
/// fewer steps.
#[test]
fn exact_hessian_steps_reach_the_optimum_in_fewer_iterations() {
    let run = |exact_hessian_below: f64| {
        let (mut problem, zb, x_star, f_star) = closed_form_problem();
        let report = closed_form_on_its_branch(
            &mut problem,
            zb,
            BranchNewtonParams {
                max_iters: 100,
                rel_tol: 1e-13,
                exact_hessian_below,
                ..Default::default()
            },
        );
        let x = problem.model.vars.values[0];
        assert!(
            (x - x_star).abs() < 1e-6,
            "x = {x} vs {x_star} ({report:?})"
        );
        assert!((report.energy_after - f_star).abs() < 1e-10);
        report.iterations
    };
    let (safeguarded, exact) = (
        run(0.0),
        run(bendfield::solvers::branch_newton::EXACT_HESSIAN_BELOW),
    );
    eprintln!("iterations: safeguarded {safeguarded}, exact near the minimum {exact}");
    assert!(exact < safeguarded, "{exact} against {safeguarded}");
}
