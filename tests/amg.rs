//! The smoothed-aggregation AMG preconditioner: AMG-PCG against sparse Cholesky on
//! problems built from the crate's terms, iteration counts, symmetry of the V-cycle,
//! determinism across thread counts, hierarchy reuse, and errors instead of panics.
//!
//!     cargo test --release --test amg

use bendfield::assembler::Assembler;
use bendfield::domain::{Mask, PixelGraph};
use bendfield::model::Model;
use bendfield::solvers::{
    Amg, AmgHints, AmgParams, LinearMethod, LinearSolver, Pcg, Preconditioner,
};
use bendfield::sparse::Pattern;
use bendfield::term::{Residual, Scalar};
use bendfield::terms::vector_strokes::StrokeConstraint;
use bendfield::terms::{Harmonic, SquaredNorm, VectorStrokes};
use bendfield::variables::{Block, Variables};

mod common;
use common::Lcg;

/// A mask with round holes and vertical cuts, so the graph has several patches with holes.
fn holey_mask(w: usize, h: usize, rng: &mut Lcg) -> Mask {
    let holes: Vec<(f64, f64, f64)> = (0..6)
        .map(|_| {
            (
                rng.range(0.0, w as f64),
                rng.range(0.0, h as f64),
                rng.range(2.0, 0.12 * w as f64),
            )
        })
        .collect();
    let cuts = [w / 3, (2 * w) / 3 + 1];
    let inside = (0..w * h)
        .map(|p| {
            let (c, r) = ((p % w) as f64, (p / w) as f64);
            !cuts.contains(&(p % w))
                && holes
                    .iter()
                    .all(|&(x, y, rad)| (c - x).powi(2) + (r - y).powi(2) > rad * rad)
        })
        .collect();
    Mask::new(w, h, inside)
}

/// Random stroke constraints on about 1 node in `every`, plus one on the first node of
/// every patch (so every patch is anchored and the system is positive definite).
fn strokes(graph: &PixelGraph, every: u32, rng: &mut Lcg) -> Vec<StrokeConstraint> {
    let mut seen = vec![false; graph.n_components()];
    let mut out = Vec::new();
    for node in 0..graph.n_nodes() as u32 {
        let c = graph.components()[node as usize] as usize;
        let first = !seen[c];
        seen[c] = true;
        if first || (rng.next() * every as f64) < 1.0 {
            out.push(StrokeConstraint {
                node,
                theta: rng.range(0.0, std::f64::consts::TAU),
                weight: rng.range(0.3, 3.0),
            });
        }
    }
    out
}

/// Anisotropic edge coupling (u_i - u_j) . (cos a, sin a): with the per-node term below it
/// makes the system a genuinely coupled 2x2 block per node and per edge.
struct DirectionalEdge {
    edges: Vec<[u32; 2]>,
    angles: Vec<f64>,
    u: Block,
}
impl Residual for DirectionalEdge {
    fn name(&self) -> &str {
        "directional_edge"
    }
    fn n_elements(&self) -> usize {
        self.edges.len()
    }
    fn arity(&self) -> usize {
        4
    }
    fn n_residuals(&self) -> usize {
        1
    }
    fn variables(&self, e: usize, out: &mut [u32]) {
        let [i, j] = self.edges[e];
        out.copy_from_slice(&[
            self.u.index(i, 0),
            self.u.index(i, 1),
            self.u.index(j, 0),
            self.u.index(j, 1),
        ]);
    }
    fn eval<D: Scalar>(&self, e: usize, x: &[D], r: &mut [D]) {
        let (c, s) = (self.angles[e].cos(), self.angles[e].sin());
        r[0] = (x[0] - x[2]) * c + (x[1] - x[3]) * s;
    }
    fn is_linear(&self) -> bool {
        true
    }
}

/// Per-node coupling u_i[0] cos b + u_i[1] sin b - 1 (a rank-one 2x2 block per node).
struct NodeMix {
    angles: Vec<f64>,
    u: Block,
}
impl Residual for NodeMix {
    fn name(&self) -> &str {
        "node_mix"
    }
    fn n_elements(&self) -> usize {
        self.angles.len()
    }
    fn arity(&self) -> usize {
        2
    }
    fn n_residuals(&self) -> usize {
        1
    }
    fn variables(&self, e: usize, out: &mut [u32]) {
        out.copy_from_slice(&[self.u.index(e as u32, 0), self.u.index(e as u32, 1)]);
    }
    fn eval<D: Scalar>(&self, e: usize, x: &[D], r: &mut [D]) {
        r[0] = x[0] * self.angles[e].cos() + x[1] * self.angles[e].sin() - 1.0;
    }
    fn is_linear(&self) -> bool {
        true
    }
}

/// E_h + strokes (optionally + the coupled 2x2 terms) on a holey multi-patch mask.
fn model(w: usize, h: usize, coupled: bool, rng: &mut Lcg) -> Model {
    let graph = PixelGraph::new(&holey_mask(w, h, rng));
    let mut vars = Variables::new(graph.n_nodes());
    let u = vars.add_block("u", 2);
    vars.values
        .iter_mut()
        .for_each(|v| *v = rng.range(-1.0, 1.0));
    let mut m = Model::new(vars);
    m.add_term(1.0, Harmonic::new(&graph, u));
    m.add_term(
        rng.range(0.5, 2.0),
        VectorStrokes::new(u, &strokes(&graph, 20, rng)),
    );
    if coupled {
        let edges = graph.edges().to_vec();
        let angles = edges
            .iter()
            .map(|_| rng.range(0.0, std::f64::consts::PI))
            .collect();
        m.add_residual(0.7, DirectionalEdge { edges, angles, u });
        let angles = (0..graph.n_nodes())
            .map(|_| rng.range(0.0, std::f64::consts::PI))
            .collect();
        m.add_residual(0.05, NodeMix { angles, u });
    }
    m
}

/// The assembled system A dx = b of a model at its current values.
fn system(m: &Model) -> (Pattern, Vec<f64>, Vec<f64>) {
    let mut asm = Assembler::new(m);
    asm.assemble(m, &m.vars.values.clone());
    let b = asm.gradient().iter().map(|g| -g).collect();
    (asm.pattern().clone(), asm.matrix().to_vec(), b)
}

fn relative_difference(x: &[f64], y: &[f64]) -> f64 {
    let d: f64 = x.iter().zip(y).map(|(a, b)| (a - b).powi(2)).sum();
    let n: f64 = y.iter().map(|b| b * b).sum();
    (d / n).sqrt()
}

fn solve_with(method: LinearMethod, pattern: &Pattern, a: &[f64], b: &[f64]) -> Vec<f64> {
    LinearSolver::new(method).solve(pattern, a, b).unwrap().0
}

const TIGHT: LinearMethod = LinearMethod::AmgPcg {
    tol: 1e-12,
    max_iters: 500,
};

#[test]
fn amg_pcg_equals_cholesky_on_holey_multi_patch_problems() {
    let mut rng = Lcg(17);
    for (w, h, coupled) in [
        (150, 110, false),
        (97, 131, false),
        (120, 90, true),
        (70, 60, true),
    ] {
        let m = model(w, h, coupled, &mut rng);
        let (pattern, a, b) = system(&m);
        let direct = solve_with(LinearMethod::Cholesky, &pattern, &a, &b);
        let mut solver = LinearSolver::new(TIGHT);
        let (x, report) = solver.solve(&pattern, &a, &b).unwrap();
        let pcg = report.pcg.unwrap();
        let levels = solver.amg.as_ref().unwrap().stats().rows.len();
        assert!(pcg.converged, "{w}x{h} coupled={coupled}: {pcg:?}");
        let err = relative_difference(&x, &direct);
        assert!(
            err < 1e-7,
            "{w}x{h} coupled={coupled}: relative difference {err:e}, {pcg:?}"
        );
        assert!(
            levels >= 2 || pattern.n <= AmgParams::default().coarse_size,
            "{w}x{h}: {levels} levels"
        );
        eprintln!(
            "{w}x{h} coupled={coupled}: n {}, {} iterations, difference {err:.1e}",
            pattern.n, pcg.iterations
        );
    }
}

#[test]
fn iterations_on_a_300x300_laplacian_plus_diagonal_stay_below_40() {
    let graph = PixelGraph::new(&Mask::full(300, 300));
    let constraints: Vec<StrokeConstraint> = (0..graph.n_nodes() as u32)
        .filter(|&n| {
            let [c, r] = graph.pixel(n);
            c % 20 == 0 || r % 20 == 0
        })
        .map(|node| StrokeConstraint {
            node,
            theta: node as f64 * 0.01,
            weight: 1.0,
        })
        .collect();
    let mut vars = Variables::new(graph.n_nodes());
    let u = vars.add_block("u", 2);
    let mut m = Model::new(vars);
    m.add_term(1.0, Harmonic::new(&graph, u));
    m.add_term(1.0, VectorStrokes::new(u, &constraints));
    let (pattern, a, b) = system(&m);
    let pcg = Pcg {
        tol: 1e-8,
        max_iters: 5000,
    };
    let mut amg = Amg::new(&pattern, &a, &AmgParams::default()).unwrap();
    let mut x = vec![0.0; b.len()];
    let r = amg.solve(&pcg, &pattern, &a, &b, &mut x);
    assert!(
        r.converged && r.iterations < 40,
        "AMG-PCG: {r:?}, hierarchy {:?}",
        amg.stats()
    );
    let mut xj = vec![0.0; b.len()];
    let rj = pcg.solve(&pattern, &a, &b, &mut xj);
    assert!(rj.iterations > 100, "Jacobi-PCG took only {rj:?}");
    eprintln!(
        "300x300: AMG-PCG {} iterations, Jacobi-PCG {}; levels {:?}",
        r.iterations,
        rj.iterations,
        amg.stats().rows
    );
}

#[test]
fn the_v_cycle_is_a_symmetric_positive_definite_operator() {
    let mut rng = Lcg(5);
    for coupled in [false, true] {
        let m = model(90, 80, coupled, &mut rng);
        let (pattern, a, _) = system(&m);
        let params = AmgParams {
            coarse_size: 200,
            ..Default::default()
        };
        let mut amg = Amg::new(&pattern, &a, &params).unwrap();
        assert!(amg.stats().rows.len() >= 3, "{:?}", amg.stats());
        let n = pattern.n;
        for _ in 0..4 {
            let u: Vec<f64> = (0..n).map(|_| rng.range(-1.0, 1.0)).collect();
            let v: Vec<f64> = (0..n).map(|_| rng.range(-1.0, 1.0)).collect();
            let (mut mu, mut mv) = (vec![0.0; n], vec![0.0; n]);
            amg.apply(&u, &mut mu);
            amg.apply(&v, &mut mv);
            let dot = |p: &[f64], q: &[f64]| p.iter().zip(q).map(|(a, b)| a * b).sum::<f64>();
            let (uv, vu) = (dot(&mu, &v), dot(&u, &mv));
            assert!(
                (uv - vu).abs() <= 1e-10 * (uv.abs() + vu.abs()),
                "<Mu,v> {uv} vs <u,Mv> {vu}"
            );
            assert!(dot(&mu, &u) > 0.0);
        }
    }
}

#[test]
fn results_are_bitwise_identical_for_1_2_and_3_threads() {
    let m = model(160, 120, true, &mut Lcg(23));
    let (pattern, a, b) = system(&m);
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mut amg = Amg::new(&pattern, &a, &AmgParams::default()).unwrap();
            let mut x = vec![0.0; b.len()];
            let r = amg.solve(
                &Pcg {
                    tol: 1e-10,
                    max_iters: 500,
                },
                &pattern,
                &a,
                &b,
                &mut x,
            );
            (x, r, amg.stats().clone())
        })
    };
    let (x1, r1, s1) = run(1);
    assert!(s1.rows.len() >= 3, "{s1:?}");
    for threads in [2, 3] {
        let (x2, r2, s2) = run(threads);
        assert_eq!((&s1.rows, &s1.nonzeros), (&s2.rows, &s2.nonzeros));
        assert_eq!(r1.iterations, r2.iterations);
        assert_eq!(
            r1.relative_residual.to_bits(),
            r2.relative_residual.to_bits()
        );
        let same = x1.iter().zip(&x2).all(|(p, q)| p.to_bits() == q.to_bits());
        assert!(same, "{threads} threads: solutions differ");
    }
}

#[test]
fn a_zero_row_is_an_error_not_a_panic() {
    let graph = PixelGraph::new(&Mask::full(40, 30));
    let mut vars = Variables::new(graph.n_nodes());
    let u = vars.add_block("u", 2);
    let _unused = vars.add_block("w", 1); // free, but no term touches it: zero rows
    let mut m = Model::new(vars);
    m.add_term(1.0, Harmonic::new(&graph, u));
    m.add_term(
        1.0,
        VectorStrokes::new(u, &strokes(&graph, 10, &mut Lcg(3))),
    );
    let (pattern, a, b) = system(&m);
    let err = Amg::new(&pattern, &a, &AmgParams::default())
        .err()
        .expect("zero rows must be refused");
    assert!(err.to_string().contains("zero row"), "{err}");
    let method = LinearMethod::AmgPcg {
        tol: 1e-8,
        max_iters: 100,
    };
    let Err(err) = LinearSolver::new(method).solve(&pattern, &a, &b) else {
        panic!("zero rows must be refused")
    };
    assert!(err.to_string().contains("amg"), "{err}");
    // Non-finite values, too.
    let mut bad = a.clone();
    bad[pattern.diag[7]] = f64::NAN;
    assert!(Amg::new(&pattern, &bad, &AmgParams::default()).is_err());
    // A negative diagonal on a coarse-only (direct) problem.
    let small = PixelGraph::new(&Mask::full(5, 4));
    let mut vars = Variables::new(small.n_nodes());
    let u = vars.add_block("u", 2);
    let mut m = Model::new(vars);
    m.add_term(1.0, Harmonic::new(&small, u));
    m.add_term(1.0, VectorStrokes::new(u, &strokes(&small, 3, &mut Lcg(4))));
    let (pattern, mut a, _) = system(&m);
    a[pattern.diag[3]] = -1.0;
    assert!(Amg::new(&pattern, &a, &AmgParams::default()).is_err());
}

#[test]
fn an_empty_system_is_solved_trivially() {
    let pattern = Pattern::from_upper(0, &[0], &[]);
    let mut amg = Amg::new(&pattern, &[], &AmgParams::default()).unwrap();
    let r = amg.solve(&Pcg::default(), &pattern, &[], &[], &mut []);
    assert!(r.converged && r.iterations == 0, "{r:?}");
}

#[test]
fn nearly_singular_problems_do_not_panic() {
    // A patch without strokes, held only by a tiny Tikhonov term: coarse matrices are
    // numerically singular; the coarse solver must cope (shift or fall back).
    let graph = PixelGraph::new(&Mask::full(120, 100));
    let mut vars = Variables::new(graph.n_nodes());
    let u = vars.add_block("u", 2);
    let mut m = Model::new(vars);
    m.add_term(1.0, Harmonic::new(&graph, u));
    m.add_term(1e-13, SquaredNorm::new("tikhonov", u));
    m.vars
        .values
        .iter_mut()
        .enumerate()
        .for_each(|(i, v)| *v = (i as f64 * 0.37).sin());
    let (pattern, a, b) = system(&m);
    let mut amg = Amg::new(&pattern, &a, &AmgParams::default()).unwrap();
    let mut x = vec![0.0; b.len()];
    let r = amg.solve(
        &Pcg {
            tol: 1e-8,
            max_iters: 300,
        },
        &pattern,
        &a,
        &b,
        &mut x,
    );
    assert!(
        r.relative_residual.is_finite() && x.iter().all(|v| v.is_finite()),
        "{r:?} {:?}",
        amg.stats()
    );
}

#[test]
fn the_hierarchy_is_reused_for_the_same_values_and_rebuilt_for_new_ones() {
    let mut rng = Lcg(31);
    let mut m = model(100, 80, false, &mut rng);
    let (pattern, a, b) = system(&m);
    let mut solver = LinearSolver::new(LinearMethod::AmgPcg {
        tol: 1e-10,
        max_iters: 300,
    });
    let (x1, r1) = solver.solve(&pattern, &a, &b).unwrap();
    assert_eq!(solver.amg_setups, 1);
    assert!(r1.factor_seconds > 0.0);
    // Same pattern and values: reused; the warm start (the last step) is the solution.
    let (x2, r2) = solver.solve(&pattern, &a, &b).unwrap();
    assert_eq!(solver.amg_setups, 1);
    assert_eq!(r2.factor_seconds, 0.0);
    assert!(r2.pcg.unwrap().iterations <= 1, "{r2:?}");
    assert!(relative_difference(&x2, &x1) < 1e-9);
    // New values on the same pattern (another stroke weight): rebuilt.
    let id = bendfield::model::TermId(1);
    m.set_weight(id, 5.0);
    let mut asm = Assembler::new(&m);
    asm.assemble(&m, &m.vars.values.clone());
    let a2 = asm.matrix().to_vec();
    let b2: Vec<f64> = asm.gradient().iter().map(|g| -g).collect();
    let (x3, _) = solver.solve(&pattern, &a2, &b2).unwrap();
    assert_eq!(solver.amg_setups, 2);
    let direct = solve_with(LinearMethod::Cholesky, &pattern, &a2, &b2);
    assert!(relative_difference(&x3, &direct) < 1e-8);
}

#[test]
fn warm_start_from_a_good_guess_needs_fewer_iterations() {
    let m = model(110, 90, false, &mut Lcg(41));
    let (pattern, a, b) = system(&m);
    let exact = solve_with(LinearMethod::Cholesky, &pattern, &a, &b);
    let mut amg = Amg::new(&pattern, &a, &AmgParams::default()).unwrap();
    let pcg = Pcg {
        tol: 1e-10,
        max_iters: 300,
    };
    let mut cold = vec![0.0; b.len()];
    let rc = amg.solve(&pcg, &pattern, &a, &b, &mut cold);
    let mut warm: Vec<f64> = exact
        .iter()
        .enumerate()
        .map(|(i, v)| v * (1.0 + 1e-6 * (i as f64).sin()))
        .collect();
    let rw = amg.solve(&pcg, &pattern, &a, &b, &mut warm);
    assert!(rc.converged && rw.converged);
    assert!(rw.iterations < rc.iterations, "warm {rw:?} vs cold {rc:?}");
}

#[test]
fn linear_method_amg_pcg_serializes_in_snake_case() {
    let m = LinearMethod::AmgPcg {
        tol: 1e-8,
        max_iters: 200,
    };
    let json = serde_json::to_string(&m).unwrap();
    assert_eq!(json, r#"{"amg_pcg":{"tol":1e-8,"max_iters":200}}"#);
    assert_eq!(serde_json::from_str::<LinearMethod>(&json).unwrap(), m);
    assert_eq!(m.name(), "amg_pcg");
}

#[test]
fn indefinite_matrices_do_not_panic() {
    // The 5-point Laplacian with its diagonal scaled by 0.3: positive diagonal but
    // indefinite. Coarsened, a coarse diagonal turns negative: an error, not a panic.
    // Small enough for a direct coarse solve, the Cholesky fails for every shift and the
    // coarse solver falls back to Jacobi sweeps; CG does not converge, but returns.
    for (w, h) in [(90, 70), (20, 15)] {
        let graph = PixelGraph::new(&Mask::full(w, h));
        let mut vars = Variables::new(graph.n_nodes());
        let u = vars.add_block("u", 2);
        let mut m = Model::new(vars);
        m.add_term(1.0, Harmonic::new(&graph, u));
        m.add_term(
            1.0,
            VectorStrokes::new(u, &strokes(&graph, 10, &mut Lcg(8))),
        );
        let (pattern, mut a, b) = system(&m);
        pattern.diag.iter().for_each(|&p| a[p] *= 0.3);
        match Amg::new(
            &pattern,
            &a,
            &AmgParams {
                coarse_size: 1000,
                ..Default::default()
            },
        ) {
            Err(e) => assert!(w > 20 && e.to_string().contains("positive definite"), "{e}"),
            Ok(mut amg) => {
                assert_eq!(amg.stats().coarse_solver, "jacobi", "{:?}", amg.stats());
                let mut x = vec![0.0; b.len()];
                let r = amg.solve(
                    &Pcg {
                        tol: 1e-8,
                        max_iters: 50,
                    },
                    &pattern,
                    &a,
                    &b,
                    &mut x,
                );
                assert!(!r.converged || r.relative_residual <= 1e-8);
            }
        }
    }
    // Slightly indefinite (Neumann Laplacian, diagonal scaled by 1 - 1e-3): a shifted
    // coarse Cholesky factorizes it.
    let graph = PixelGraph::new(&Mask::full(20, 15));
    let mut m = Model::new(Variables::new(graph.n_nodes()));
    let u = m.vars.add_block("u", 2);
    m.add_term(1.0, Harmonic::new(&graph, u));
    let (pattern, mut a, _) = system(&m);
    pattern.diag.iter().for_each(|&p| a[p] *= 1.0 - 1e-3);
    let amg = Amg::new(&pattern, &a, &AmgParams::default()).unwrap();
    assert_eq!(amg.stats().coarse_solver, "cholesky_shifted");
}

#[test]
fn component_labels_keep_aggregates_pure_and_speed_up_coupled_problems() {
    let m = model(200, 160, true, &mut Lcg(77));
    let (pattern, a, b) = system(&m);
    // Every free unknown belongs to the 2-vector block u: its component is index % 2.
    let labels: Vec<u32> = (0..pattern.n as u32).map(|i| i % 2).collect();
    let iterations = |labels: Option<&[u32]>| {
        let hints = AmgHints {
            labels,
            ..Default::default()
        };
        let mut amg = Amg::with_hints(&pattern, &a, &AmgParams::default(), hints).unwrap();
        let mut x = vec![0.0; b.len()];
        let r = amg.solve(
            &Pcg {
                tol: 1e-10,
                max_iters: 500,
            },
            &pattern,
            &a,
            &b,
            &mut x,
        );
        assert!(r.converged, "{r:?}");
        (r.iterations, x)
    };
    let (plain, _) = iterations(None);
    let (pure, x) = iterations(Some(&labels));
    assert!(
        pure < plain,
        "with labels {pure} iterations, without {plain}"
    );
    let direct = solve_with(LinearMethod::Cholesky, &pattern, &a, &b);
    assert!(relative_difference(&x, &direct) < 1e-7);
    // Through the linear solver.
    let mut solver = LinearSolver::new(LinearMethod::AmgPcg {
        tol: 1e-10,
        max_iters: 500,
    });
    solver.amg_labels = Some(labels.clone());
    let (_, report) = solver.solve(&pattern, &a, &b).unwrap();
    assert_eq!(report.pcg.unwrap().iterations, pure);
    eprintln!(
        "coupled {} unknowns: {plain} iterations without labels, {pure} with",
        pattern.n
    );
    // Wrong length: an error, not a panic.
    let hints = AmgHints {
        labels: Some(&labels[1..]),
        ..Default::default()
    };
    assert!(Amg::with_hints(&pattern, &a, &AmgParams::default(), hints).is_err());
}

#[test]
fn the_coarse_solver_follows_the_params_it_is_given() {
    // 60x50 with strokes and coarse_size above its 6000 rows: the hierarchy is the coarse
    // solver alone, Cholesky by default; direct_solve_limit 0 forces the Jacobi coarse
    // "solve", whose sweep count and damping must come from the params too.
    let graph = PixelGraph::new(&Mask::full(60, 50));
    let mut vars = Variables::new(graph.n_nodes());
    let u = vars.add_block("u", 2);
    let mut m = Model::new(vars);
    m.add_term(1.0, Harmonic::new(&graph, u));
    m.add_term(
        1.0,
        VectorStrokes::new(u, &strokes(&graph, 10, &mut Lcg(3))),
    );
    let (pattern, a, b) = system(&m);
    let pcg = Pcg {
        tol: 1e-8,
        max_iters: 500,
    };
    let solve = |params: AmgParams| {
        let mut amg = Amg::new(&pattern, &a, &params).unwrap();
        let mut x = vec![0.0; b.len()];
        let r = amg.solve(&pcg, &pattern, &a, &b, &mut x);
        assert!(r.converged, "{params:?}: {r:?}");
        (amg.stats().coarse_solver.clone(), x)
    };
    let single_level = AmgParams {
        coarse_size: 10_000,
        ..Default::default()
    };
    let (kind, _) = solve(single_level);
    assert_eq!(kind, "cholesky");
    let jacobi = AmgParams {
        direct_solve_limit: 0,
        ..single_level
    };
    let (kind, x_30) = solve(jacobi);
    assert_eq!(kind, "jacobi");
    let (_, x_3) = solve(AmgParams {
        coarse_jacobi_sweeps: 3,
        ..jacobi
    });
    let (_, x_damped) = solve(AmgParams {
        smoother_damping: 1.0,
        ..jacobi
    });
    assert_ne!(x_30, x_3, "coarse_jacobi_sweeps ignored");
    assert_ne!(
        x_30, x_damped,
        "smoother_damping ignored by the coarse solver"
    );
}
