//! The DSL: assembler against finite differences, J^T W J properties, one-step linear
//! solves, autodiff against hand Jacobians, symbolic reuse, determinism across threads.

use bendfield::assembler::Assembler;
use bendfield::domain::{Mask, PixelGraph};
use bendfield::model::Model;
use bendfield::solvers::gauss_newton::minimize;
use bendfield::solvers::{EnergyLog, GaussNewton, LinearMethod, LinearSolver, ModelProblem};
use bendfield::stencil::Stencils;
use bendfield::term::{check_jacobian, Residual, Scalar};
use bendfield::terms::vector_strokes::StrokeConstraint;
use bendfield::terms::{Harmonic, SquaredNorm, VectorStrokes};
use bendfield::variables::{Block, Variables};

mod common;
use common::{Lcg, Saturating, Xorshift};

/// A nonlinear test term over forward cells: r = (u_right . u_up) - sin(u_i[0]) * u_i[1].
struct CellCoupling {
    cells: Stencils,
    u: Block,
}
impl Residual for CellCoupling {
    fn name(&self) -> &str {
        "coupling"
    }
    fn n_elements(&self) -> usize {
        self.cells.len()
    }
    fn arity(&self) -> usize {
        6
    }
    fn n_residuals(&self) -> usize {
        2
    }
    fn variables(&self, e: usize, out: &mut [u32]) {
        for (k, &n) in self.cells.element(e).iter().enumerate() {
            out[2 * k] = self.u.index(n, 0);
            out[2 * k + 1] = self.u.index(n, 1);
        }
    }
    fn eval<D: Scalar>(&self, _e: usize, x: &[D], r: &mut [D]) {
        r[0] = x[2] * x[4] + x[3] * x[5] - x[0].sin() * x[1];
        r[1] = (x[0] - x[2]) * (x[0] - x[2]) * 0.5 + x[5];
    }
}

fn blob_mask() -> Mask {
    Mask::from_ascii(
        "
.#####..
#######.
########
.######.
..###...",
    )
}

fn nonlinear_model(rng: &mut Lcg) -> Model {
    let graph = PixelGraph::new(&blob_mask());
    let mut vars = Variables::new(graph.n_nodes());
    let u = vars.add_block("u", 2);
    vars.values
        .iter_mut()
        .for_each(|v| *v = rng.range(-1.0, 1.0));
    let constraints: Vec<StrokeConstraint> = (0..graph.n_nodes() as u32)
        .step_by(3)
        .map(|n| StrokeConstraint {
            node: n,
            theta: n as f64 * 0.3,
            weight: 0.5 + 0.1 * n as f64,
        })
        .collect();
    let mut model = Model::new(vars);
    model.add_term(1.0, Harmonic::new(&graph, u));
    model.add_term(0.7, VectorStrokes::new(u, &constraints));
    model.add_residual(
        0.3,
        CellCoupling {
            cells: Stencils::forward_cells(&graph),
            u,
        },
    );
    model
}

#[test]
fn gradient_and_gauss_newton_matrix_match_finite_differences() {
    let mut rng = Lcg(7);
    for _trial in 0..3 {
        let model = nonlinear_model(&mut rng);
        assert_assembly_matches_finite_differences(&model, &mut rng, 5);
    }
}

/// Assembles `model` at its values and checks, over the free unknowns, grad E = 2 J^T W r
/// against central differences of the energy and, along `directions` random v,
/// v^T (J^T W J) v against the second derivative of the Gauss-Newton model
/// q(t) = sum w |r + t J v|^2, with J v from central differences of the residuals (J^T W J
/// is not the Hessian of E for nonlinear terms, so the energy cannot check it).
fn assert_assembly_matches_finite_differences(model: &Model, rng: &mut Lcg, directions: usize) {
    let x = model.vars.values.clone();
    let mut asm = Assembler::new(model);
    asm.assemble(model, &x);
    let free = asm.free_vars().to_vec();
    let h = 1e-6;
    for (k, &var) in free.iter().enumerate() {
        let (mut xp, mut xm) = (x.clone(), x.clone());
        xp[var as usize] += h;
        xm[var as usize] -= h;
        let fd = (model.energy_at(&xp) - model.energy_at(&xm)) / (2.0 * h);
        let g = 2.0 * asm.gradient()[k];
        assert!(
            (fd - g).abs() < 1e-6 * (1.0 + g.abs()),
            "grad of unknown {var}: fd {fd} vs {g}"
        );
    }
    let dense = asm.pattern().to_dense(asm.matrix());
    let weights = residual_weights(model);
    for _ in 0..directions {
        let v: Vec<f64> = free.iter().map(|_| rng.range(-1.0, 1.0)).collect();
        let quad: f64 = (0..free.len())
            .map(|i| {
                (0..free.len())
                    .map(|j| v[i] * dense[i][j] * v[j])
                    .sum::<f64>()
            })
            .sum();
        let t = 1e-5;
        let (mut xp, mut xm) = (x.clone(), x.clone());
        for (i, &var) in free.iter().enumerate() {
            xp[var as usize] += t * v[i];
            xm[var as usize] -= t * v[i];
        }
        let (rp, rm) = (residual_vector(model, &xp), residual_vector(model, &xm));
        let jv2: f64 = rp
            .iter()
            .zip(&rm)
            .zip(&weights)
            .map(|((a, b), w)| w * ((a - b) / (2.0 * t)).powi(2))
            .sum();
        assert!(
            (jv2 - quad).abs() < 1e-5 * (1.0 + quad.abs()),
            "v^T JtWJ v: fd {jv2} vs {quad}"
        );
    }
}

/// All residuals of all terms, in order (for finite differences).
fn residual_vector(model: &Model, x: &[f64]) -> Vec<f64> {
    let mut out = Vec::new();
    for wt in model.terms() {
        let t = wt.term.as_ref();
        let (a, m) = (t.arity(), t.n_residuals());
        let mut vars = vec![0u32; a];
        let mut r = vec![0.0; m];
        for e in 0..t.n_elements() {
            t.variables(e, &mut vars);
            let xl: Vec<f64> = vars.iter().map(|&v| x[v as usize]).collect();
            t.residuals(e, &xl, &mut r);
            out.extend_from_slice(&r);
        }
    }
    out
}

fn residual_weights(model: &Model) -> Vec<f64> {
    model
        .terms()
        .iter()
        .flat_map(|wt| {
            std::iter::repeat(wt.weight).take(wt.term.n_elements() * wt.term.n_residuals())
        })
        .collect()
}

#[test]
fn gauss_newton_matrix_is_symmetric_positive_semidefinite() {
    let mut rng = Lcg(11);
    let model = nonlinear_model(&mut rng);
    let mut asm = Assembler::new(&model);
    asm.assemble(&model, &model.vars.values.clone());
    let a = asm.pattern().to_dense(asm.matrix());
    let n = a.len();
    for i in 0..n {
        for j in 0..n {
            assert_eq!(a[i][j], a[j][i], "asymmetric at ({i},{j})");
        }
    }
    for _ in 0..200 {
        let v: Vec<f64> = (0..n).map(|_| rng.range(-1.0, 1.0)).collect();
        let q: f64 = (0..n)
            .map(|i| (0..n).map(|j| v[i] * a[i][j] * v[j]).sum::<f64>())
            .sum();
        assert!(q >= -1e-10, "v^T A v = {q}");
    }
}

/// Dense normal equations by Gaussian elimination with partial pivoting.
fn dense_solve(mut a: Vec<Vec<f64>>, mut b: Vec<f64>) -> Vec<f64> {
    let n = b.len();
    for c in 0..n {
        let p = (c..n)
            .max_by(|&i, &j| a[i][c].abs().total_cmp(&a[j][c].abs()))
            .unwrap();
        a.swap(c, p);
        b.swap(c, p);
        for r in c + 1..n {
            let f = a[r][c] / a[c][c];
            for k in c..n {
                a[r][k] -= f * a[c][k];
            }
            b[r] -= f * b[c];
        }
    }
    let mut x = vec![0.0; n];
    for r in (0..n).rev() {
        x[r] = (b[r] - (r + 1..n).map(|k| a[r][k] * x[k]).sum::<f64>()) / a[r][r];
    }
    x
}

fn linear_model(rng: &mut Lcg) -> (Model, PixelGraph) {
    let graph = PixelGraph::new(&blob_mask());
    let mut vars = Variables::new(graph.n_nodes());
    let u = vars.add_block("u", 2);
    vars.values
        .iter_mut()
        .for_each(|v| *v = rng.range(-2.0, 2.0));
    let constraints: Vec<StrokeConstraint> = (0..graph.n_nodes() as u32)
        .step_by(4)
        .map(|n| StrokeConstraint {
            node: n,
            theta: rng.range(0.0, 3.0),
            weight: rng.range(0.2, 1.0),
        })
        .collect();
    let mut model = Model::new(vars);
    model.add_term(1.0, Harmonic::new(&graph, u));
    model.add_term(0.5, VectorStrokes::new(u, &constraints));
    model.add_term(1e-3, SquaredNorm::new("tikhonov", u));
    (model, graph)
}

#[test]
fn linear_model_solved_in_one_step_equals_normal_equations() {
    let mut rng = Lcg(3);
    let (mut model, _) = linear_model(&mut rng);
    let x0 = model.vars.values.clone();
    // Normal equations at x0, solved densely: x* = x0 - A^{-1} J^T W r(x0).
    let mut asm = Assembler::new(&model);
    asm.assemble(&model, &x0);
    let a = asm.pattern().to_dense(asm.matrix());
    let b: Vec<f64> = asm.gradient().iter().map(|g| -g).collect();
    let dx = dense_solve(a, b);
    let expected: Vec<f64> = x0.iter().zip(&dx).map(|(x, d)| x + d).collect();
    let mut solver = LinearSolver::new(LinearMethod::Cholesky);
    let mut asm2 = Assembler::new(&model);
    solver.minimize_linear(&mut model, &mut asm2).unwrap();
    for (got, want) in model.vars.values.iter().zip(&expected) {
        assert!((got - want).abs() < 1e-9, "{got} vs {want}");
    }
    // At the optimum the gradient vanishes.
    let x = model.vars.values.clone();
    asm2.assemble(&model, &x);
    let gmax = asm2.gradient().iter().fold(0.0f64, |m, g| m.max(g.abs()));
    assert!(gmax < 1e-9, "gradient at optimum {gmax}");
    // PCG reaches the same point.
    let (mut model_pcg, _) = linear_model(&mut Lcg(3));
    let mut asm3 = Assembler::new(&model_pcg);
    LinearSolver::new(LinearMethod::Pcg {
        tol: 1e-12,
        max_iters: 1000,
    })
    .minimize_linear(&mut model_pcg, &mut asm3)
    .unwrap();
    for (got, want) in model_pcg.vars.values.iter().zip(&expected) {
        assert!((got - want).abs() < 1e-7, "pcg {got} vs {want}");
    }
}

#[test]
fn hand_jacobians_match_autodiff() {
    let mut rng = Lcg(5);
    let graph = PixelGraph::new(&blob_mask());
    let mut vars = Variables::new(graph.n_nodes());
    let u = vars.add_block("u", 2);
    let x: Vec<f64> = (0..vars.len()).map(|_| rng.range(-1.0, 1.0)).collect();
    let h = Harmonic::new(&graph, u);
    assert_eq!(check_jacobian(&h, &h, &x), 0.0);
    let c: Vec<StrokeConstraint> = (0..5)
        .map(|n| StrokeConstraint {
            node: n,
            theta: 0.4 * n as f64,
            weight: 0.3,
        })
        .collect();
    let s = VectorStrokes::new(u, &c);
    assert!(check_jacobian(&s, &s, &x) < 1e-15);
    let q = SquaredNorm::new("beta", u);
    assert_eq!(check_jacobian(&q, &q, &x), 0.0);
}

#[test]
fn symbolic_factorization_is_computed_once_per_pattern() {
    let mut rng = Lcg(9);
    let model = nonlinear_model(&mut rng);
    let problem = ModelProblem::new(model, LinearMethod::Cholesky);
    let log = EnergyLog::new(
        problem
            .model
            .terms()
            .iter()
            .map(|t| t.term.name().to_string())
            .collect(),
    );
    let (problem, report) =
        minimize(problem, GaussNewton::default(), 30, Some(log.clone())).unwrap();
    assert!(report.iterations >= 2, "{report:?}");
    assert_eq!(problem.linear.cholesky.symbolic_factorizations, 1);
    assert_eq!(
        problem.linear.cholesky.numeric_factorizations as u64,
        report.iterations
    );
    assert_eq!(problem.assembler.stats().pattern_builds, 1);
    // Linear terms are filled once although the matrix is refilled every iteration.
    assert_eq!(problem.assembler.stats().linear_fills, 1);
    // The observer logged energies per term, and they never increase (LM accepts descent only).
    let records = log.snapshot();
    assert_eq!(records.len() as u64, report.iterations + 1);
    for w in records.windows(2) {
        assert!(
            w[1].total <= w[0].total + 1e-12,
            "{} -> {}",
            w[0].total,
            w[1].total
        );
        let sum: f64 = w[1].terms.iter().map(|t| t.1).sum();
        assert!((sum - w[1].total).abs() < 1e-9 * (1.0 + sum.abs()));
    }
    assert!(records.last().unwrap().total < records[0].total);
}

#[test]
fn gauss_newton_on_a_linear_model_converges_in_one_step() {
    let (model, _) = linear_model(&mut Lcg(21));
    let problem = ModelProblem::new(model, LinearMethod::Cholesky);
    let (problem, _) = minimize(problem, GaussNewton::gauss_newton(), 3, None).unwrap();
    let e1 = problem.model.energy_at(&problem.model.vars.values);
    let (mut lin, _) = linear_model(&mut Lcg(21));
    let mut asm = Assembler::new(&lin);
    LinearSolver::new(LinearMethod::Cholesky)
        .minimize_linear(&mut lin, &mut asm)
        .unwrap();
    let e2 = lin.energy_at(&lin.vars.values);
    assert!((e1 - e2).abs() <= 1e-12 * e2.abs().max(1.0), "{e1} vs {e2}");
}

#[test]
fn fixed_variables_are_not_unknowns() {
    let (mut model, graph) = linear_model(&mut Lcg(4));
    let u = model.vars.block("u").unwrap();
    model.vars.set_fixed(u.index(0, 0), true);
    model.vars.values[u.index(0, 0) as usize] = 42.0;
    let mut asm = Assembler::new(&model);
    assert_eq!(asm.n_free(), 2 * graph.n_nodes() - 1);
    LinearSolver::new(LinearMethod::Cholesky)
        .minimize_linear(&mut model, &mut asm)
        .unwrap();
    assert_eq!(model.vars.values[u.index(0, 0) as usize], 42.0);
}

#[test]
fn assembly_is_bitwise_identical_across_thread_counts() {
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            // Large enough for several reduction chunks.
            let graph = PixelGraph::new(&Mask::full(120, 90));
            let mut vars = Variables::new(graph.n_nodes());
            let u = vars.add_block("u", 2);
            let mut rng = Lcg(1);
            vars.values
                .iter_mut()
                .for_each(|v| *v = rng.range(-1.0, 1.0));
            let mut model = Model::new(vars);
            model.add_term(1.0, Harmonic::new(&graph, u));
            model.add_residual(
                0.2,
                CellCoupling {
                    cells: Stencils::forward_cells(&graph),
                    u,
                },
            );
            let x = model.vars.values.clone();
            let mut asm = Assembler::new(&model);
            asm.assemble(&model, &x);
            (
                asm.matrix().to_vec(),
                asm.gradient().to_vec(),
                model.energy_at(&x),
            )
        })
    };
    let (a1, g1, e1) = run(1);
    let (a2, g2, e2) = run(2);
    let (a3, g3, e3) = run(3);
    assert!(a1
        .iter()
        .zip(&a2)
        .chain(a1.iter().zip(&a3))
        .all(|(p, q)| p.to_bits() == q.to_bits()));
    assert!(g1
        .iter()
        .zip(&g2)
        .chain(g1.iter().zip(&g3))
        .all(|(p, q)| p.to_bits() == q.to_bits()));
    assert_eq!(e1.to_bits(), e2.to_bits());
    assert_eq!(e1.to_bits(), e3.to_bits());
}

/// A term whose elements name one unknown twice (x0 and x2 are the same variable): each
/// pair of the two occurrences is two entries of the symmetric sum, which the pattern
/// build must count from both sides.
struct RepeatedVariable {
    n: u32,
    u: Block,
}
impl Residual for RepeatedVariable {
    fn name(&self) -> &str {
        "repeated"
    }
    fn n_elements(&self) -> usize {
        self.n as usize - 1
    }
    fn arity(&self) -> usize {
        3
    }
    fn n_residuals(&self) -> usize {
        2
    }
    fn variables(&self, e: usize, out: &mut [u32]) {
        let e = e as u32;
        out.copy_from_slice(&[
            self.u.index(e, 0),
            self.u.index(e + 1, 1),
            self.u.index(e, 0),
        ]);
    }
    fn eval<D: Scalar>(&self, _e: usize, x: &[D], r: &mut [D]) {
        r[0] = x[0] * x[2] + x[1].sin();
        r[1] = x[2] * x[1] - x[0] * 0.5;
    }
}

#[test]
fn repeated_and_fixed_variables_assemble_as_the_finite_differences() {
    let mut rng = Lcg(19);
    let graph = PixelGraph::new(&blob_mask());
    let mut vars = Variables::new(graph.n_nodes());
    let u = vars.add_block("u", 2);
    vars.values
        .iter_mut()
        .for_each(|v| *v = rng.range(-1.0, 1.0));
    // Every fifth unknown fixed: elements then hold fixed slots among free ones.
    for v in (0..vars.len() as u32).step_by(5) {
        vars.set_fixed(v, true);
    }
    let mut model = Model::new(vars);
    model.add_term(1.0, Harmonic::new(&graph, u));
    model.add_residual(
        0.8,
        RepeatedVariable {
            n: graph.n_nodes() as u32,
            u,
        },
    );
    let n_free = Assembler::new(&model).n_free();
    assert!(n_free < model.vars.len() && n_free > 0);
    assert_assembly_matches_finite_differences(&model, &mut rng, 8);
}

/// Elements that all share one hub unknown and otherwise pick two pseudo-random unknowns:
/// every chunk of elements conflicts with every other, so the assembler's coloring runs
/// out of colors and fills the rest serially. r_e = x_hub x_a + 0.5 x_b^2.
struct HubTerm {
    pairs: Vec<[u32; 2]>,
    x: Block,
}
impl Residual for HubTerm {
    fn name(&self) -> &str {
        "hub"
    }
    fn n_elements(&self) -> usize {
        self.pairs.len()
    }
    fn arity(&self) -> usize {
        3
    }
    fn n_residuals(&self) -> usize {
        1
    }
    fn variables(&self, e: usize, out: &mut [u32]) {
        let [a, b] = self.pairs[e];
        out.copy_from_slice(&[self.x.index(0, 0), self.x.index(a, 0), self.x.index(b, 0)]);
    }
    fn eval<D: Scalar>(&self, _e: usize, x: &[D], r: &mut [D]) {
        r[0] = x[0] * x[1] + x[2] * x[2] * 0.5;
    }
}

#[test]
fn conflicting_element_chunks_assemble_every_contribution_once() {
    let (n_vars, n_elements) = (3000u32, 150_000usize);
    let mut rng = Xorshift(77);
    let pairs: Vec<[u32; 2]> = (0..n_elements)
        .map(|_| {
            let a = 1 + rng.below(n_vars as usize - 1) as u32;
            let b = 1 + rng.below(n_vars as usize - 1) as u32;
            [a, b]
        })
        .collect();
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mut vars = Variables::new(n_vars as usize);
            let x = vars.add_block("x", 1);
            let mut lcg = Lcg(5);
            vars.values
                .iter_mut()
                .for_each(|v| *v = lcg.range(-1.0, 1.0));
            let mut model = Model::new(vars);
            model.add_residual(
                0.7,
                HubTerm {
                    pairs: pairs.clone(),
                    x,
                },
            );
            let values = model.vars.values.clone();
            let mut asm = Assembler::new(&model);
            asm.assemble(&model, &values);
            let dense = asm.pattern().to_dense(asm.matrix());
            (dense, asm.gradient().to_vec(), values)
        })
    };
    let (a1, g1, x) = run(1);
    let (a2, g2, _) = run(2);
    assert!(a1
        .iter()
        .flatten()
        .zip(a2.iter().flatten())
        .chain(g1.iter().zip(&g2))
        .all(|(p, q)| p.to_bits() == q.to_bits()));
    // Reference sums, element by element (the variables are all free, index = unknown).
    let n = n_vars as usize;
    let mut h = vec![vec![0.0; n]; n];
    let mut g = vec![0.0; n];
    let mut scale = vec![vec![0.0; n]; n];
    for &[a, b] in &pairs {
        let (a, b) = (a as usize, b as usize);
        let r = x[0] * x[a] + 0.5 * x[b] * x[b];
        let jac = [(0, x[a]), (a, x[0]), (b, x[b])];
        for &(i, ji) in &jac {
            g[i] += 0.7 * ji * r;
            for &(j, jj) in &jac {
                h[i][j] += 0.7 * ji * jj;
                scale[i][j] += (0.7 * ji * jj).abs();
            }
        }
    }
    for i in 0..n {
        assert!(
            (g1[i] - g[i]).abs() <= 1e-12 * (1.0 + g[i].abs()),
            "gradient {i}"
        );
        for j in 0..n {
            assert!(
                (a1[i][j] - h[i][j]).abs() <= 1e-12 * (1.0 + scale[i][j]),
                "entry ({i}, {j}): {} vs {}",
                a1[i][j],
                h[i][j]
            );
        }
    }
}

fn saturating_run(lambda_min: f64, backtracking: usize) -> (f64, usize, Vec<f64>) {
    let mut vars = Variables::new(1);
    let b = vars.add_block("x", 1);
    vars.block_values_mut(b)[0] = 3.0;
    let mut model = Model::new(vars);
    model.add_term(1.0, Saturating(1.0));
    let problem = ModelProblem::new(model, LinearMethod::Cholesky);
    let log = EnergyLog::new(vec!["saturating".into()]);
    let solver = GaussNewton::default()
        .with_rel_tol(1e-14)
        .with_safeguards(lambda_min, backtracking);
    let (problem, _) = minimize(problem, solver, 200, Some(log.clone())).unwrap();
    let lambdas = log.snapshot().iter().map(|r| r.lambda).collect();
    (
        problem.model.vars.values[0],
        problem.linear.cholesky.numeric_factorizations,
        lambdas,
    )
}

#[test]
fn levenberg_marquardt_shortens_a_step_that_raises_the_energy() {
    use bendfield::solvers::gauss_newton::{BACKTRACKING_STEPS, LAMBDA_MIN};
    let (x_plain, plain, _) = saturating_run(LAMBDA_MIN, 0);
    let (x_short, short, _) = saturating_run(LAMBDA_MIN, BACKTRACKING_STEPS);
    eprintln!("factorizations: {plain} rejecting, {short} shortening");
    assert!((x_plain - 1.0).abs() < 1e-6 && (x_short - 1.0).abs() < 1e-6);
    assert!(short < plain, "{short} vs {plain}");
}

#[test]
fn levenberg_marquardt_damping_stays_above_its_floor() {
    use bendfield::solvers::gauss_newton::{BACKTRACKING_STEPS, LAMBDA_MIN};
    let (_, _, floored) = saturating_run(LAMBDA_MIN, BACKTRACKING_STEPS);
    let (_, _, unfloored) = saturating_run(0.0, BACKTRACKING_STEPS);
    assert!(floored.iter().all(|&l| l >= LAMBDA_MIN), "{floored:?}");
    assert!(unfloored.iter().any(|&l| l < LAMBDA_MIN), "{unfloored:?}");
}
