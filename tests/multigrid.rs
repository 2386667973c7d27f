//! The geometric multigrid preconditioner of the bend2d systems (issue 12): its
//! prolongation matrix is the hierarchy's prolongation, multigrid-preconditioned CG gives
//! the direct solution of a Levenberg-Marquardt system across transitions and a
//! singularity, its iteration count stays bounded when the grid is refined, and
//! `linear = "multigrid"` in the bend2d stage ends at the energy of the Cholesky run; the
//! same for the angle system of Eq. 5 (the cross_field stage), whose transitions negate beta.

mod common;

use bendfield::assembler::Assembler;

use bendfield::domain::{Coarsening, Hierarchy, PixelGraph, StrokeConstraint};
use bendfield::model::Model;
use bendfield::solvers::multigrid::{
    Multigrid, MultigridGeometry, MultigridParams, Smoother, Transfer,
};
use bendfield::solvers::{Pcg, SparseCholesky};
use bendfield::sparse::Pattern;
use bendfield::terms::cross_harmonic::CrossHarmonic;
use bendfield::terms::vector_strokes::VectorStrokes;
use bendfield::terms::{Bend2d, Bend2dMode};
use bendfield::variables::Variables;
use common::Lcg;

use common::disc;

/// A disc with a +1/4 singularity off its centre, every node's cross stored under a
/// random label (so most edges carry p != 0), transitions the best matchings.
fn singular_scene(side: usize, seed: u64) -> (PixelGraph, Vec<f64>, Vec<f64>) {
    let (x0, y0) = (0.45 * side as f64 + 0.5, 0.55 * side as f64 - 0.5);
    let (graph, crosses) = common::quarter_singularity(&disc(side), x0, y0, seed);
    let (mut u, mut v) = (Vec::new(), Vec::new());
    for (k, cr) in crosses.iter().enumerate() {
        let [a, b] = cr.vectors();
        // Free lengths, as the bend2d stage sees them after a step.
        let s = 1.0 + 0.2 * ((k % 7) as f64 / 7.0);
        u.extend(a.map(|x| s * x));
        v.extend(b.map(|x| x / s));
    }
    (graph, u, v)
}

/// One Levenberg-Marquardt system of E_vector (Eq. 6) at (u, v): the damped J^T W J,
/// -J^T W r and the numbering of each node's (u_x, u_y, v_x, v_y).
struct System {
    pattern: Pattern,
    matrix: Vec<f64>,
    rhs: Vec<f64>,
    node_unknowns: Vec<u32>,
    strokes: Vec<StrokeConstraint>,
}

/// The model of [`system`] and its (u, v) blocks and strokes.
fn model(
    graph: &PixelGraph,
    u0: &[f64],
    v0: &[f64],
) -> (
    Model,
    bendfield::variables::Block,
    bendfield::variables::Block,
    Vec<StrokeConstraint>,
) {
    let n = graph.n_nodes();
    let mut vars = Variables::new(n);
    let u = vars.add_block("u", 2);
    let v = vars.add_block("v", 2);
    vars.block_values_mut(u).copy_from_slice(u0);
    vars.block_values_mut(v).copy_from_slice(v0);
    // Strokes along the middle row, on u, toward its current direction.
    let mid = graph.height as u32 / 2;
    let strokes: Vec<StrokeConstraint> = (0..n as u32)
        .filter(|&k| graph.pixel(k)[1] == mid && k % 3 == 0)
        .map(|k| StrokeConstraint {
            node: k,
            theta: u0[2 * k as usize + 1].atan2(u0[2 * k as usize]),
            weight: 1.0,
        })
        .collect();
    let mut model = Model::new(vars);
    model.add_named(
        "bend2d",
        1.0,
        Box::new(Bend2d::new(graph, u, v, Bend2dMode::Bilinear)),
    );
    model.add_named("strokes", 0.1, Box::new(VectorStrokes::new(u, &strokes)));
    model.add_named("h", 0.1, Box::new(CrossHarmonic::new(graph, u, v)));
    (model, u, v, strokes)
}

fn system(graph: &PixelGraph, u0: &[f64], v0: &[f64]) -> System {
    let n = graph.n_nodes();
    let (model, u, v, strokes) = model(graph, u0, v0);
    let mut asm = Assembler::new(&model);
    let x = model.vars.values.clone();
    asm.assemble(&model, &x);
    let mut matrix = asm.matrix().to_vec();
    for &d in &asm.pattern().diag {
        matrix[d] += 1e-4 * matrix[d].abs().max(1e-12);
    }
    let rhs = asm.gradient().iter().map(|g| -g).collect();
    let free = asm.free_of_var();
    let node_unknowns = (0..n as u32)
        .flat_map(|k| [u.index(k, 0), u.index(k, 1), v.index(k, 0), v.index(k, 1)])
        .map(|var| free[var as usize])
        .collect();
    System {
        pattern: asm.pattern().clone(),
        matrix,
        rhs,
        node_unknowns,
        strokes,
    }
}

fn direct(s: &System) -> Vec<f64> {
    let mut chol = SparseCholesky::new();
    chol.factorize(&s.pattern, &s.matrix).unwrap();
    let mut x = s.rhs.clone();
    chol.solve_in_place(&mut x).unwrap();
    x
}

fn multigrid(
    graph: &PixelGraph,
    s: &System,
    params: &MultigridParams,
    tol: f64,
) -> (Vec<f64>, usize, usize) {
    let geometry = MultigridGeometry::new(graph, &s.strokes, s.node_unknowns.clone(), params);
    let mut mg = Multigrid::new(&s.pattern, &geometry, params).unwrap();
    mg.refresh(&s.pattern, &s.matrix).unwrap();
    let mut x = vec![0.0; s.rhs.len()];
    let pcg = Pcg {
        tol,
        max_iters: 500,
    };
    let r = mg.solve(&pcg, &s.pattern, &s.matrix, &s.rhs, &mut x);
    assert!(r.converged, "multigrid-PCG did not converge: {r:?}");
    (x, r.iterations, mg.stats().levels)
}

fn relative_difference(a: &[f64], b: &[f64]) -> f64 {
    let d: f64 = a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum();
    let n: f64 = b.iter().map(|y| y * y).sum();
    (d / n).sqrt()
}

/// Bands of 256 nodes, so that the finer levels of the small test scenes are cut into
/// several bands.
const BANDED: Smoother = Smoother::BandedGaussSeidel { band_nodes: 256 };

/// Small levels, so that a 48 x 48 scene has several.
fn params(smoother: Smoother) -> MultigridParams {
    MultigridParams {
        smoother,
        coarsest_nodes: 40,
        ..Default::default()
    }
}

#[test]
fn the_prolongation_matrix_is_the_hierarchys_prolongation() {
    let (graph, u, v) = singular_scene(48, 3);
    let h = Hierarchy::build(&graph, &[], Coarsening::levels(4));
    assert_eq!(h.n_levels(), 4);
    let mut rng = Lcg(9);
    for (l, agg) in h.aggregations.iter().enumerate() {
        assert!(
            (0..h.levels[l].graph.n_edges() as u32).any(|e| h.levels[l].graph.transition(e).p != 0),
            "level {l} has p != 0 edges"
        );
        let t = Transfer::new(agg);
        let (nf, nc) = (agg.n_fine(), agg.n_coarse());
        assert_eq!((t.n_fine(), t.n_coarse()), (nf, nc));
        let cu: Vec<f64> = (0..2 * nc).map(|_| rng.range(-1.0, 1.0)).collect();
        let cv: Vec<f64> = (0..2 * nc).map(|_| rng.range(-1.0, 1.0)).collect();
        let (mut fu, mut fv) = (vec![0.0; 2 * nf], vec![0.0; 2 * nf]);
        agg.prolongate::<2>(&cu, &cv, &mut fu, &mut fv);
        let coarse: Vec<f64> = (0..nc)
            .flat_map(|c| [cu[2 * c], cu[2 * c + 1], cv[2 * c], cv[2 * c + 1]])
            .collect();
        let mut fine = vec![0.0; 4 * nf];
        for (i, j, w) in t.matrix() {
            fine[i] += w * coarse[j];
        }
        let mut worst = 0.0f64;
        for k in 0..nf {
            let want = [fu[2 * k], fu[2 * k + 1], fv[2 * k], fv[2 * k + 1]];
            for c in 0..4 {
                worst = worst.max((fine[4 * k + c] - want[c]).abs());
            }
        }
        eprintln!(
            "level {l} -> {}: {nf} -> {nc} nodes, max |P c - prolongate(c)| = {worst:e}",
            l + 1
        );
        assert!(
            worst < 1e-14,
            "level {l}: P differs from the prolongation by {worst:e}"
        );
    }
    let _ = (u, v);
}

#[test]
fn multigrid_pcg_gives_the_direct_solution() {
    let (graph, u, v) = singular_scene(48, 5);
    assert!(
        bendfield::cross::singularities::find(&graph).len() == 1,
        "the scene has one singularity"
    );
    let s = system(&graph, &u, &v);
    let exact = direct(&s);
    for smoother in [
        Smoother::SymmetricGaussSeidel,
        Smoother::MulticolorGaussSeidel,
        Smoother::Jacobi { damping: 0.6 },
        BANDED,
    ] {
        let (x, iterations, levels) = multigrid(&graph, &s, &params(smoother), 1e-13);
        let d = relative_difference(&x, &exact);
        eprintln!(
            "{smoother:?}: {levels} levels, {iterations} CG iterations to 1e-13, |x - x_direct| / |x_direct| = {d:.2e}"
        );
        assert!(levels >= 3, "{levels} levels");
        assert!(d < 1e-8, "{smoother:?}: relative difference {d:e}");
    }
}

#[test]
fn cg_iterations_stay_bounded_when_the_grid_is_refined() {
    for smoother in [
        Smoother::SymmetricGaussSeidel,
        Smoother::MulticolorGaussSeidel,
        BANDED,
    ] {
        let mut counts = Vec::new();
        for side in [48, 96] {
            let (graph, u, v) = singular_scene(side, 7);
            let s = system(&graph, &u, &v);
            let (x, iterations, levels) = multigrid(&graph, &s, &params(smoother), 1e-8);
            let d = relative_difference(&x, &direct(&s));
            eprintln!(
                "{smoother:?}, side {side}: {} unknowns, {levels} levels, {iterations} CG iterations to 1e-8 (|x - x_direct| rel. {d:.1e})",
                s.rhs.len()
            );
            counts.push(iterations);
        }
        assert!(
            counts[1] <= counts[0] * 3 / 2 + 2,
            "{smoother:?}: iterations grow from {} to {} when h halves",
            counts[0],
            counts[1]
        );
    }
}

/// `bendfield run --preset clean` on a synthetic scene with its hints, up to `stop_after`,
/// with `--set` for each of `settings`.
fn run_scene(scene: &std::path::Path, stop_after: &str, settings: &[&str], out: &std::path::Path) {
    let mut cmd = common::bin();
    cmd.args(["run", "--preset", "clean", "--sketch"])
        .arg(scene.join("sketch.png"))
        .arg("--mask")
        .arg(scene.join("mask.png"))
        .arg("--hints")
        .arg(scene.join("hints.json"))
        .args(["--stop-after", stop_after]);
    for s in settings {
        cmd.args(["--set", s]);
    }
    common::ok(cmd.arg("--out").arg(out).output().unwrap());
}

/// The synthetic scene `kind` (`size`, generated under `tag`) run up to `stop_after` once per
/// entry of `variants` (its `--set` values); the output folders, in that order.
fn run_variants(
    tag: &str,
    kind: &str,
    size: &str,
    stop_after: &str,
    variants: &[Vec<String>],
) -> Vec<common::TestDir> {
    let scene = common::tmp("multigrid", &format!("{tag}-scene"));
    common::synth(kind, size, &scene);
    variants
        .iter()
        .enumerate()
        .map(|(k, settings)| {
            let out = common::tmp("multigrid", &format!("{tag}-{k}"));
            let settings: Vec<&str> = settings.iter().map(String::as_str).collect();
            run_scene(&scene, stop_after, &settings, &out);
            out
        })
        .collect()
}

/// One variant per value: `--set KEY=VALUE`.
fn one_setting(key: &str, values: &[&str]) -> Vec<Vec<String>> {
    values.iter().map(|v| vec![format!("{key}={v}")]).collect()
}

fn run_json(dir: &std::path::Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("run.json")).unwrap()).unwrap()
}

/// The record of the stage `name` in a run.json.
fn stage(run: &serde_json::Value, name: &str) -> serde_json::Value {
    run["stages"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["name"] == name)
        .unwrap()
        .clone()
}

fn bend2d_stage(run: &serde_json::Value) -> serde_json::Value {
    stage(run, "bend2d")
}

use common::total_energy as total;

/// The largest difference between the u.npy of two runs (pixels defined in both).
fn max_u_difference(a: &std::path::Path, b: &std::path::Path) -> f32 {
    let field = |out: &std::path::Path| {
        bendfield::io::npy::read_f32(&out.join("u.npy"))
            .unwrap()
            .data
    };
    field(a)
        .iter()
        .zip(&field(b))
        .filter(|(a, b)| a.is_finite() && b.is_finite())
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f32, f32::max)
}

#[test]
fn the_bend2d_stage_with_multigrid_ends_at_the_cholesky_energy() {
    let variants: Vec<Vec<String>> = ["cholesky", "multigrid"]
        .iter()
        .map(|linear| {
            vec![
                format!("bend2d.solver.linear={linear}"),
                "bend2d.solver.linear_tol=1e-10".into(),
            ]
        })
        .collect();
    let stages: Vec<serde_json::Value> =
        run_variants("linear", "cylinder", "80x80", "bend2d", &variants)
            .iter()
            .map(|out| bend2d_stage(&run_json(out)))
            .collect();
    let (e_chol, e_mg) = (
        total(&stages[0]["energy_after"]),
        total(&stages[1]["energy_after"]),
    );
    let cg = &stages[1]["seconds"];
    eprintln!(
        "cholesky: {} iterations, E {e_chol}; multigrid: {} iterations, E {e_mg}, CG iterations {} over {} solves (max {})",
        stages[0]["iterations"], stages[1]["iterations"], cg["cg_iterations"], cg["linear_solves"], cg["cg_iterations_max"]
    );
    assert!(
        ((e_mg - e_chol) / e_chol).abs() < 1e-6,
        "E_vector {e_mg} with multigrid, {e_chol} with cholesky"
    );
    assert_eq!(stages[0]["iterations"], stages[1]["iterations"]);
}

#[test]
fn coarse_operators_kept_from_an_earlier_step_still_give_the_direct_solution() {
    let (graph, u, v) = singular_scene(48, 5);
    let first = system(&graph, &u, &v);
    // The next step's system: the same pattern, values at a moved point.
    let moved: Vec<f64> = u
        .iter()
        .enumerate()
        .map(|(i, x)| x * (1.0 + 0.1 * ((i % 5) as f64 - 2.0)))
        .collect();
    let second = system(&graph, &moved, &v);
    let params = MultigridParams {
        keep_coarse: Some(10.0),
        ..params(Smoother::SymmetricGaussSeidel)
    };
    let geometry =
        MultigridGeometry::new(&graph, &first.strokes, first.node_unknowns.clone(), &params);
    let mut mg = Multigrid::new(&first.pattern, &geometry, &params).unwrap();
    let pcg = Pcg {
        tol: 1e-13,
        max_iters: 500,
    };
    let mut iterations = Vec::new();
    for s in [&first, &second] {
        mg.refresh(&s.pattern, &s.matrix).unwrap();
        let mut x = vec![0.0; s.rhs.len()];
        let r = mg.solve(&pcg, &s.pattern, &s.matrix, &s.rhs, &mut x);
        assert!(r.converged, "{r:?}");
        let d = relative_difference(&x, &direct(s));
        assert!(d < 1e-8, "relative difference {d:e}");
        iterations.push(r.iterations);
    }
    assert_eq!((mg.stats().setups, mg.stats().coarse_setups), (2, 1));
    eprintln!(
        "CG iterations to 1e-13: {} with fresh, {} with kept coarse operators",
        iterations[0], iterations[1]
    );
}

/// The same preconditioner on bend3d's (u_z, v_z) systems (2 unknowns per node, the
/// transitions acting on the z parts): Eq. 4's augmented Lagrangian ends at the Cholesky
/// run's energies and normals.
#[test]
fn the_bend3d_stage_with_multigrid_ends_at_the_cholesky_result() {
    // At full resolution: the augmented Lagrangian's steps are what the multigrid solves
    // (the coarse relaxation leaves none there).
    let variants: Vec<Vec<String>> = ["cholesky", "multigrid"]
        .iter()
        .map(|linear| {
            vec![
                format!("bend3d.solver.linear={linear}"),
                "bend3d.solver.coarse_levels=0".into(),
            ]
        })
        .collect();
    let outs = run_variants("bend3d", "cylinder", "80x80", "bend3d", &variants);
    let stage = |out: &std::path::Path| {
        run_json(out)["stages"]
            .as_array()
            .unwrap()
            .iter()
            .find(|s| s["name"] == "bend3d")
            .unwrap()
            .clone()
    };
    let (chol, mg) = (stage(&outs[0]), stage(&outs[1]));
    let (e_chol, e_mg) = (total(&chol["energy_after"]), total(&mg["energy_after"]));
    assert!(
        ((e_mg - e_chol) / e_chol).abs() < 1e-6,
        "Eq. 4 energy {e_mg} with multigrid, {e_chol} with cholesky"
    );
    assert!(
        mg["seconds"]["al_cg_iterations"].as_f64().unwrap() > 0.0,
        "{mg}"
    );
    assert!(mg["max_constraint_violation"].as_f64().unwrap() <= 1e-6);
    let normals = |out: &std::path::Path| {
        bendfield::io::npy::read_f32(&out.join("normals.npy"))
            .unwrap()
            .data
    };
    let (a, b) = (normals(&outs[0]), normals(&outs[1]));
    assert_eq!(a.len(), b.len());
    let worst = a
        .iter()
        .zip(&b)
        .filter(|(x, y)| x.is_finite() && y.is_finite())
        .map(|(x, y)| (x - y).abs())
        .fold(0.0f32, f32::max);
    assert!(worst < 1e-4, "normals differ by {worst}");
}

/// Inexact Newton (`bend2d.solver.linear_forcing`): the early steps' CG stops at a looser
/// residual, the last ones as tight as before, so the stage ends at the exact-step result
/// with fewer CG iterations: 1e-4 (the default until 2026-12-24) and 1e-2 (the default).
#[test]
fn forcing_terms_end_at_the_exact_step_result_with_fewer_cg_iterations() {
    let variants = one_setting("bend2d.solver.linear_forcing", &["0", "1e-4", "1e-2"]);
    let runs = run_variants("forcing", "wave", "120x120", "bend2d", &variants);
    let stages: Vec<serde_json::Value> = runs.iter().map(|r| bend2d_stage(&run_json(r))).collect();
    let cg = |s: &serde_json::Value| s["seconds"]["cg_iterations"].as_f64().unwrap();
    let e0 = total(&stages[0]["energy_after"]);
    eprintln!(
        "exact steps: {} iterations, {} CG, E {e0}",
        stages[0]["iterations"],
        cg(&stages[0])
    );
    for (k, (eta, energy_tol, field_tol)) in [(1e-4, 1e-7, 1e-5), (1e-2, 1e-7, 1e-4)]
        .into_iter()
        .enumerate()
    {
        let inexact = &stages[k + 1];
        let e1 = total(&inexact["energy_after"]);
        let worst = max_u_difference(&runs[0], &runs[k + 1]);
        eprintln!(
            "forcing {eta}: {} iterations, {} CG, E {e1}, u differs by {worst}",
            inexact["iterations"],
            cg(inexact)
        );
        assert!(
            ((e1 - e0) / e0).abs() < energy_tol,
            "forcing {eta}: E_bend2d {e1}, {e0} without"
        );
        assert_eq!(
            stages[0]["iterations"], inexact["iterations"],
            "forcing {eta}"
        );
        assert!(
            cg(inexact) < cg(&stages[k]),
            "forcing {eta}: {} CG iterations against {}",
            cg(inexact),
            cg(&stages[k])
        );
        assert!(
            worst < field_tol as f32,
            "forcing {eta}: u differs by {worst}"
        );
    }
}

#[test]
fn rediscretized_coarse_operators_end_at_the_galerkin_result() {
    let variants: Vec<Vec<String>> = ["galerkin", "rediscretized"]
        .iter()
        .map(|op| {
            vec![
                format!("bend2d.solver.coarse_operator=\"{op}\""),
                "bend2d.solver.linear_forcing=0".into(),
            ]
        })
        .collect();
    let runs: Vec<serde_json::Value> =
        run_variants("coarse-operator", "wave", "120x120", "bend2d", &variants)
            .iter()
            .map(|out| bend2d_stage(&run_json(out)))
            .collect();
    let (e_g, e_r) = (
        total(&runs[0]["energy_after"]),
        total(&runs[1]["energy_after"]),
    );
    let cg = |s: &serde_json::Value| s["seconds"]["cg_iterations"].as_f64().unwrap();
    eprintln!(
        "galerkin: {} CG, E {e_g}; rediscretized: {} CG, E {e_r}",
        cg(&runs[0]),
        cg(&runs[1])
    );
    assert!(
        ((e_r - e_g) / e_g).abs() < 1e-7,
        "E {e_r} rediscretized, {e_g} Galerkin"
    );
    assert_eq!(runs[0]["iterations"], runs[1]["iterations"]);
    // A preconditioner, not a solver: CG still converges in a bounded number of steps.
    assert!(cg(&runs[1]) > 0.0 && cg(&runs[1]) <= 4.0 * cg(&runs[0]));
}

#[test]
fn rediscretized_coarse_operators_are_ignored_by_a_direct_solver() {
    let scene = common::tmp("multigrid", "rediscretized-cholesky");
    common::synth("cylinder", "40x40", &scene);
    // With a direct solver the setting has nothing to do: the run is the Cholesky run.
    let out = common::tmp("multigrid", "rediscretized-cholesky-out");
    run_scene(
        &scene,
        "bend2d",
        &[
            "bend2d.solver.linear=\"cholesky\"",
            "bend2d.solver.coarse_operator=\"rediscretized\"",
        ],
        &out,
    );
    let stage = bend2d_stage(&run_json(&out));
    assert!(stage["seconds"].get("cg_iterations").is_none(), "{stage}");
}

/// The banded smoother's cycle is a symmetric operator (CG needs one) and its result does
/// not depend on the number of threads (the bands are fixed by the level's size).
#[test]
fn the_banded_cycle_is_symmetric_and_independent_of_the_threads() {
    let (graph, u, v) = singular_scene(48, 5);
    let s = system(&graph, &u, &v);
    let params = params(BANDED);
    let geometry = MultigridGeometry::new(&graph, &s.strokes, s.node_unknowns.clone(), &params);
    let mut mg = Multigrid::new(&s.pattern, &geometry, &params).unwrap();
    mg.refresh(&s.pattern, &s.matrix).unwrap();
    let mut rng = Lcg(17);
    let n = s.rhs.len();
    let r1: Vec<f64> = (0..n).map(|_| rng.range(-1.0, 1.0)).collect();
    let r2: Vec<f64> = (0..n).map(|_| rng.range(-1.0, 1.0)).collect();
    let apply = |r: &[f64], threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let mut z = vec![0.0; n];
        pool.install(|| mg.apply(r, &mut z));
        z
    };
    let (z1, z2) = (apply(&r1, 2), apply(&r2, 2));
    let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
    let (a, b) = (dot(&r2, &z1), dot(&r1, &z2));
    eprintln!("r2 . M r1 = {a:.15e}, r1 . M r2 = {b:.15e}");
    assert!(
        (a - b).abs() <= 1e-10 * a.abs().max(b.abs()),
        "the cycle is not symmetric: {a:e} against {b:e}"
    );
    assert!(dot(&r1, &z1) > 0.0, "the cycle is not positive");
    let z1_serial = apply(&r1, 1);
    assert!(
        z1.iter()
            .zip(&z1_serial)
            .all(|(x, y)| x.to_bits() == y.to_bits()),
        "one thread and two threads give different cycles"
    );
}

/// Node k's (u_x, u_y, v_x, v_y) variables, node-major.
fn node_major_vars(
    n: usize,
    u: bendfield::variables::Block,
    v: bendfield::variables::Block,
) -> Vec<u32> {
    (0..n as u32)
        .flat_map(|k| [u.index(k, 0), u.index(k, 1), v.index(k, 0), v.index(k, 1)])
        .collect()
}

#[test]
fn the_block_assembler_fills_the_scalar_assemblers_system() {
    let (graph, u0, v0) = singular_scene(24, 7);
    let (mut model, u, v, _) = model(&graph, &u0, &v0);
    let n = graph.n_nodes();
    let mut scalar = Assembler::new(&model);
    let mut blocks = Assembler::with_node_blocks(&model, 4, &node_major_vars(n, u, v)).unwrap();
    let structure = blocks.structure();
    assert!(matches!(structure, bendfield::sparse::Structure::Blocks(_)));
    // 16 values per block and no more blocks than 3x3 neighbours per node.
    assert_eq!(structure.nnz() % 16, 0);
    assert!(structure.nnz() <= 16 * 9 * n, "{} values", structure.nnz());
    let mut rng = Lcg(23);
    // Two fills: the second adds the linear terms' cached part (strokes, harmonic).
    for fill in 0..2 {
        let x = model.vars.values.clone();
        scalar.assemble(&model, &x);
        blocks.assemble(&model, &x);
        let to_block: Vec<usize> = scalar
            .free_vars()
            .iter()
            .map(|&var| blocks.free_of_var()[var as usize] as usize)
            .collect();
        let a = scalar.pattern().to_dense(scalar.matrix());
        let b = blocks.structure().to_dense(blocks.matrix());
        let scale = a.iter().flatten().fold(0.0f64, |m, x| m.max(x.abs()));
        let mut worst = 0.0f64;
        for i in 0..a.len() {
            for j in 0..a.len() {
                worst = worst.max((a[i][j] - b[to_block[i]][to_block[j]]).abs());
            }
            let g = (scalar.gradient()[i] - blocks.gradient()[to_block[i]]).abs();
            worst = worst.max(g);
        }
        eprintln!("fill {fill}: max difference {worst:.2e} (largest entry {scale:.2e})");
        assert!(
            worst <= 1e-12 * scale,
            "fill {fill}: block and scalar systems differ by {worst:e}"
        );
        // The product of the block structure is the dense product.
        let x: Vec<f64> = (0..b.len()).map(|_| rng.range(-1.0, 1.0)).collect();
        let mut y = vec![0.0; b.len()];
        blocks.structure().spmv(blocks.matrix(), &x, &mut y);
        for (i, row) in b.iter().enumerate() {
            let want: f64 = row.iter().zip(&x).map(|(a, x)| a * x).sum();
            assert!((y[i] - want).abs() <= 1e-12 * scale * b.len() as f64);
        }
        for val in model.vars.values.iter_mut() {
            *val += rng.range(-0.05, 0.05);
        }
    }
    assert_eq!(
        blocks.stats().linear_fills,
        1,
        "the linear terms are filled once"
    );
}

#[test]
fn the_block_system_with_multigrid_gives_the_direct_solution() {
    use bendfield::solvers::{LinearMethod, LinearSolver};
    let (graph, u0, v0) = singular_scene(48, 5);
    let (model, u, v, strokes) = model(&graph, &u0, &v0);
    let n = graph.n_nodes();
    let mut asm = Assembler::with_node_blocks(&model, 4, &node_major_vars(n, u, v)).unwrap();
    let x = model.vars.values.clone();
    asm.assemble(&model, &x);
    let (structure, matrix) = asm.structure_and_matrix_mut();
    bendfield::solvers::gauss_newton::damp_diagonal(structure.diag(), matrix, 1e-4);
    let rhs: Vec<f64> = asm.gradient().iter().map(|g| -g).collect();
    let bendfield::sparse::Structure::Blocks(bp) = asm.structure() else {
        panic!("a block structure");
    };
    let (pattern, scalar) = bp.to_scalar(asm.matrix());
    let mut chol = SparseCholesky::new();
    chol.factorize(&pattern, &scalar).unwrap();
    let mut exact = rhs.clone();
    chol.solve_in_place(&mut exact).unwrap();
    for level0_copy in [false, true] {
        let params = MultigridParams {
            level0_copy,
            ..params(BANDED)
        };
        let identity: Vec<u32> = (0..4 * n as u32).collect();
        let mut linear = LinearSolver::new(LinearMethod::Multigrid {
            tol: 1e-12,
            max_iters: 500,
        });
        linear.multigrid_params = params;
        linear.multigrid_geometry =
            Some(MultigridGeometry::new(&graph, &strokes, identity, &params));
        let (dx, report) = linear
            .solve_system(asm.structure(), asm.matrix(), &rhs, None)
            .unwrap();
        let d = relative_difference(&dx, &exact);
        let r = report.pcg.unwrap();
        eprintln!(
            "level 0 {}: {} CG iterations, |x - x_direct| / |x_direct| = {d:.2e}",
            if level0_copy {
                "copied to f32"
            } else {
                "read in place"
            },
            r.iterations
        );
        assert!(r.converged && r.iterations < 60, "{r:?}");
        assert!(d < 1e-8, "relative difference {d:e}");
    }
}

#[test]
fn an_f32_block_assembler_stores_the_f64_system_rounded_once() {
    let (graph, u0, v0) = singular_scene(24, 7);
    let (mut model, u, v, _) = model(&graph, &u0, &v0);
    let vars = node_major_vars(graph.n_nodes(), u, v);
    let mut exact = Assembler::with_node_blocks(&model, 4, &vars).unwrap();
    let mut single = Assembler::with_node_blocks(&model, 4, &vars)
        .unwrap()
        .with_f32_values();
    let mut rng = Lcg(29);
    // Two fills: the second adds the linear terms' cached part to the f32 values.
    for fill in 0..2 {
        let x = model.vars.values.clone();
        exact.assemble(&model, &x);
        single.assemble(&model, &x);
        let bendfield::sparse::Values::F32(v32) = single.values() else {
            panic!("f32 values");
        };
        let v64 = exact.matrix();
        assert_eq!(v32.len(), v64.len());
        // Each entry a_ij is within a few f32 roundings of its f64 value, relative to
        // sqrt(a_ii a_jj) (a bound on it and on its terms' partial sums, J^T W J being
        // positive semidefinite; an entry alone may be a small difference of large ones).
        let bendfield::sparse::Structure::Blocks(bp) = exact.structure() else {
            panic!("a block structure");
        };
        let diag: Vec<f64> = bp.diag.iter().map(|&d| v64[d]).collect();
        let mut worst = 0.0f64;
        for k in 0..bp.n_nodes() {
            for s in bp.ptr[k]..bp.ptr[k + 1] {
                for f in 0..4 {
                    for g in 0..4 {
                        let p = 16 * s + 4 * f + g;
                        let (i, j) = (4 * k + f, 4 * bp.col[s] as usize + g);
                        let scale = (diag[i] * diag[j]).sqrt();
                        worst = worst.max((v64[p] - f64::from(v32[p])).abs() / scale);
                    }
                }
            }
        }
        eprintln!("fill {fill}: worst |a32 - a64| / sqrt(a_ii a_jj) = {worst:.2e}");
        assert!(worst < 8.0 * f64::from(f32::EPSILON), "{worst:e}");
        assert!(worst > 0.0, "the values were not rounded");
        // The gradient is assembled in f64 either way (the f32 assembler evaluates the
        // linear terms' part instead of multiplying with their rounded cached entries).
        let g_scale = exact.gradient().iter().fold(0.0f64, |m, g| m.max(g.abs()));
        let g_worst = exact
            .gradient()
            .iter()
            .zip(single.gradient())
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f64, f64::max);
        eprintln!("fill {fill}: gradients differ by {g_worst:.2e} (largest {g_scale:.2e})");
        assert!(g_worst <= 1e-13 * g_scale, "{g_worst:e}");
        for val in model.vars.values.iter_mut() {
            *val += rng.range(-0.05, 0.05);
        }
    }
}

#[test]
fn the_f32_block_system_with_multigrid_gives_its_direct_solution() {
    use bendfield::solvers::{LinearMethod, LinearSolver};
    let (graph, u0, v0) = singular_scene(48, 5);
    let (model, u, v, strokes) = model(&graph, &u0, &v0);
    let n = graph.n_nodes();
    let vars = node_major_vars(n, u, v);
    let x = model.vars.values.clone();
    let mut asm = Assembler::with_node_blocks(&model, 4, &vars)
        .unwrap()
        .with_f32_values();
    asm.assemble(&model, &x);
    asm.damp_diagonal(1e-4);
    let rhs: Vec<f64> = asm.gradient().iter().map(|g| -g).collect();
    let bendfield::sparse::Structure::Blocks(bp) = asm.structure() else {
        panic!("a block structure");
    };
    // The direct solution of the same (rounded) system, and of the f64 one.
    let direct = |values: &[f64]| {
        let (pattern, scalar) = bp.to_scalar(values);
        let mut chol = SparseCholesky::new();
        chol.factorize(&pattern, &scalar).unwrap();
        let mut x = rhs.clone();
        chol.solve_in_place(&mut x).unwrap();
        x
    };
    let exact_rounded = direct(&asm.values().to_f64());
    let mut asm64 = Assembler::with_node_blocks(&model, 4, &vars).unwrap();
    asm64.assemble(&model, &x);
    asm64.damp_diagonal(1e-4);
    let exact64 = direct(asm64.matrix());
    let identity: Vec<u32> = (0..4 * n as u32).collect();
    let params = params(BANDED);
    let mut linear = LinearSolver::new(LinearMethod::Multigrid {
        tol: 1e-12,
        max_iters: 500,
    });
    linear.multigrid_params = params;
    linear.multigrid_geometry = Some(MultigridGeometry::new(&graph, &strokes, identity, &params));
    let (dx, report) = linear
        .solve_values(asm.structure(), asm.values(), &rhs, None)
        .unwrap();
    let r = report.pcg.unwrap();
    let (d, d64) = (
        relative_difference(&dx, &exact_rounded),
        relative_difference(&dx, &exact64),
    );
    eprintln!(
        "{} CG iterations; |x - x_direct| / |x_direct| = {d:.2e} (the f64 system's: {d64:.2e})",
        r.iterations
    );
    assert!(r.converged && r.iterations < 60, "{r:?}");
    assert!(d < 1e-8, "relative difference {d:e}");
    assert!(
        d64 < 1e-4,
        "the rounded system's step is {d64:e} from the f64 one"
    );
}

#[test]
fn the_bend2d_stage_with_f32_values_ends_at_the_f64_result() {
    let variants = one_setting("bend2d.solver.matrix_precision", &["f64", "f32"]);
    let runs = run_variants("precision", "wave", "120x120", "bend2d", &variants);
    let (s64, s32) = (
        bend2d_stage(&run_json(&runs[0])),
        bend2d_stage(&run_json(&runs[1])),
    );
    let (e64, e32) = (total(&s64["energy_after"]), total(&s32["energy_after"]));
    eprintln!(
        "f64: {} iterations, E {e64}; f32: {} iterations, E {e32}",
        s64["iterations"], s32["iterations"]
    );
    assert!(
        ((e32 - e64) / e64).abs() < 1e-7,
        "E {e32} with f32, {e64} with f64"
    );
    assert_eq!(s64["iterations"], s32["iterations"]);
    let worst = max_u_difference(&runs[0], &runs[1]);
    assert!(worst < 1e-5, "u differs by {worst}");
}

#[test]
fn a_block_assembler_needs_every_free_variable_once() {
    let (graph, u0, v0) = singular_scene(16, 3);
    let (mut model, u, v, _) = model(&graph, &u0, &v0);
    let n = graph.n_nodes();
    let vars = node_major_vars(n, u, v);
    let err = |vars: &[u32], model: &Model| {
        Assembler::with_node_blocks(model, 4, vars)
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default()
    };
    let mut twice = vars.clone();
    twice[5] = twice[4];
    assert!(
        err(&twice, &model).contains("listed twice"),
        "{}",
        err(&twice, &model)
    );
    assert!(err(&vars[..vars.len() - 4], &model).contains("belongs to no node"));
    assert!(err(&vars[..vars.len() - 1], &model).contains("nodes of 4"));
    model.vars.set_fixed(vars[0], true);
    assert!(
        err(&vars, &model).contains("is fixed"),
        "{}",
        err(&vars, &model)
    );
}

/// The quadratic system of Eq. 5 (E_smooth with the graph's transitions, E_strokes,
/// E_beta) at the crosses of `crosses`, with the numbering of each node's (alpha, beta).
fn angle_system(graph: &PixelGraph, crosses: &[bendfield::cross::Cross]) -> System {
    use bendfield::pipeline::cross_field::eq5_model;
    let n = graph.n_nodes();
    // Strokes along the middle row, family 0 along the cross's own phi_0, others off by 0.1.
    let mid = graph.height as u32 / 2;
    let strokes: Vec<StrokeConstraint> = (0..n as u32)
        .filter(|&k| graph.pixel(k)[1] == mid && k % 2 == 0)
        .map(|k| StrokeConstraint {
            node: k,
            theta: crosses[k as usize].phi(0) + 0.1 * (k % 3) as f64,
            weight: 1.0,
        })
        .collect();
    let mut model = eq5_model(graph, &strokes, 1.0, 0.1, 0.01);
    let alpha = model.vars.block("alpha").unwrap();
    let beta = model.vars.block("beta").unwrap();
    for (k, c) in crosses.iter().enumerate() {
        model.vars.values[alpha.index(k as u32, 0) as usize] = c.alpha;
        model.vars.values[beta.index(k as u32, 0) as usize] = c.beta;
    }
    let mut asm = Assembler::new(&model);
    let x = model.vars.values.clone();
    asm.assemble(&model, &x);
    let free = asm.free_of_var();
    let node_unknowns = (0..n as u32)
        .flat_map(|k| [alpha.index(k, 0), beta.index(k, 0)])
        .map(|var| free[var as usize])
        .collect();
    System {
        pattern: asm.pattern().clone(),
        matrix: asm.matrix().to_vec(),
        rhs: asm.gradient().iter().map(|g| -g).collect(),
        node_unknowns,
        strokes,
    }
}

/// Multigrid-PCG on the angle system with the transitions acting as `action` says.
fn angle_multigrid(
    graph: &PixelGraph,
    s: &System,
    action: bendfield::solvers::multigrid::TransitionAction,
) -> (Vec<f64>, usize, usize) {
    let params = params(BANDED);
    let mut geometry = MultigridGeometry::for_angles(graph, s.node_unknowns.clone(), &params);
    geometry.action = action;
    let mut mg = Multigrid::new(&s.pattern, &geometry, &params).unwrap();
    mg.refresh(&s.pattern, &s.matrix).unwrap();
    let mut x = vec![0.0; s.rhs.len()];
    let pcg = Pcg {
        tol: 1e-13,
        max_iters: 2000,
    };
    let r = mg.solve(&pcg, &s.pattern, &s.matrix, &s.rhs, &mut x);
    assert!(r.converged, "multigrid-PCG did not converge: {r:?}");
    (x, r.iterations, mg.stats().levels)
}

#[test]
fn the_angle_system_with_multigrid_gives_the_direct_solution() {
    use bendfield::solvers::multigrid::TransitionAction;
    // Crosses stored under random labels: about half the edges carry an odd p_ij, across
    // which beta changes sign.
    let (graph, crosses) = common::quarter_singularity(&disc(48), 22.1, 25.9, 11);
    let odd = graph
        .transitions()
        .iter()
        .filter(|p| p.rem_euclid(2) == 1)
        .count();
    assert!(odd * 4 > graph.n_edges(), "{odd} odd transitions");
    assert_eq!(bendfield::cross::singularities::find(&graph).len(), 1);
    let s = angle_system(&graph, &crosses);
    let exact = direct(&s);
    let (x, iterations, levels) = angle_multigrid(&graph, &s, TransitionAction::Angles);
    let d = relative_difference(&x, &exact);
    // The same cycle with the vector action (swaps alpha and beta on odd p_ij) is a valid
    // preconditioner too, but its coarse corrections mix the two angles.
    let (_, wrong, _) = angle_multigrid(&graph, &s, TransitionAction::Vectors);
    eprintln!(
        "{levels} levels, {iterations} CG iterations to 1e-13 ({wrong} with the vector action), |x - x_direct| / |x_direct| = {d:.2e}"
    );
    assert!(levels >= 3, "{levels} levels");
    assert!(d < 1e-8, "relative difference {d:e}");
    assert!(
        iterations < wrong,
        "{iterations} iterations with the angle action, {wrong} with the vector action"
    );
}

#[test]
fn the_cross_field_stage_with_multigrid_ends_at_the_cholesky_result() {
    let variants = one_setting("cross_field.solver.linear", &["cholesky", "multigrid"]);
    let outs = run_variants("angles", "cylinder", "96x96", "cross_field", &variants);
    let runs: Vec<serde_json::Value> = outs.iter().map(|o| run_json(o)).collect();
    let (e_chol, e_mg) = (
        total(&stage(&runs[0], "cross_field")["energy_after"]),
        total(&stage(&runs[1], "cross_field")["energy_after"]),
    );
    eprintln!("E_angle: cholesky {e_chol}, multigrid {e_mg}");
    assert!(
        ((e_mg - e_chol) / e_chol).abs() < 1e-9,
        "E_angle {e_mg} with multigrid, {e_chol} with cholesky"
    );
    assert_eq!(runs[0]["singularities"], runs[1]["singularities"]);
    let u: Vec<Vec<f32>> = outs
        .iter()
        .map(|o| bendfield::io::npy::read_f32(&o.join("u.npy")).unwrap().data)
        .collect();
    let worst = u[0]
        .iter()
        .zip(&u[1])
        .filter(|(a, b)| a.is_finite() && b.is_finite())
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f32::max);
    assert!(worst < 1e-5, "u differs by {worst:e}");
}
