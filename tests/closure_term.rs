//! Closure terms (`Model::add_elements`): the local layout of the unknowns, Jacobians
//! against hand-written and autodiff ones, and the same energies and Gauss-Newton
//! solution as the equivalent `Residual` structs.
//!
//!     cargo test --release --test closure_term

use bendfield::domain::{Mask, PixelGraph};
use bendfield::model::Model;
use bendfield::solvers::gauss_newton::minimize;
use bendfield::solvers::{GaussNewton, LinearMethod, ModelProblem};
use bendfield::stencil::Stencils;
use bendfield::term::{check_jacobian, ClosureTerm, DualNum, HandJacobian, Residual, Scalar, Term};
use bendfield::terms::vector_strokes::StrokeConstraint;
use bendfield::terms::{Harmonic, VectorStrokes};
use bendfield::variables::{Block, Variables};

mod common;
use common::Lcg;

fn blob_graph() -> PixelGraph {
    PixelGraph::new(&Mask::from_ascii(
        "
.#####..
#######.
########
.######.
..###...",
    ))
}

/// |u_i|^2 - 1 per node, with its Jacobian [2 u_x, 2 u_y] written by hand.
struct UnitLength {
    nodes: Stencils,
    u: Block,
}

impl Residual for UnitLength {
    fn name(&self) -> &str {
        "unit_length"
    }
    fn n_elements(&self) -> usize {
        self.nodes.len()
    }
    fn arity(&self) -> usize {
        2
    }
    fn n_residuals(&self) -> usize {
        1
    }
    fn variables(&self, e: usize, out: &mut [u32]) {
        let n = self.nodes.element(e)[0];
        out[0] = self.u.index(n, 0);
        out[1] = self.u.index(n, 1);
    }
    fn eval<D: Scalar>(&self, _e: usize, x: &[D], r: &mut [D]) {
        r[0] = x[0] * x[0] + x[1] * x[1] - 1.0;
    }
}

impl HandJacobian for UnitLength {
    fn hand_jacobian(&self, e: usize, x: &[f64], r: &mut [f64], jac: &mut [f64]) {
        self.eval(e, x, r);
        jac[0] = 2.0 * x[0];
        jac[1] = 2.0 * x[1];
    }
}

/// A nonlinear coupling of two 2-blocks along edges [i, j], with the layout the closure
/// terms use: [u_i.x, u_i.y, v_i.x, v_i.y, u_j.x, u_j.y, v_j.x, v_j.y].
struct EdgeCoupling {
    edges: Stencils,
    u: Block,
    v: Block,
    scale: Vec<f64>,
}

impl Residual for EdgeCoupling {
    fn name(&self) -> &str {
        "coupling"
    }
    fn n_elements(&self) -> usize {
        self.edges.len()
    }
    fn arity(&self) -> usize {
        8
    }
    fn n_residuals(&self) -> usize {
        2
    }
    fn variables(&self, e: usize, out: &mut [u32]) {
        let mut k = 0;
        for &n in self.edges.element(e) {
            for b in [self.u, self.v] {
                for c in 0..2 {
                    out[k] = b.index(n, c);
                    k += 1;
                }
            }
        }
    }
    fn eval<D: Scalar>(&self, e: usize, x: &[D], r: &mut [D]) {
        coupling(x, self.scale[self.edges.id(e) as usize], r);
    }
}

/// The coupling residuals; the closure in [`model`] writes the same operations in the
/// same order, so both agree bit for bit.
fn coupling<D: Scalar>(x: &[D], scale: f64, r: &mut [D]) {
    r[0] = x[4] * x[3] - x[1] * scale;
    r[1] = (x[0] - x[6]).sin() + x[2] * 0.5 - (x[5] * x[5] + 1.0).sqrt();
}

/// The same problem twice: `closures` picks closure terms or `Residual` structs for the
/// unit length and the coupling; the rest (harmonic smoothing, a few strokes) is shared.
fn model(closures: bool) -> Model {
    let graph = blob_graph();
    let mut vars = Variables::new(graph.n_nodes());
    let u = vars.add_block("u", 2);
    let v = vars.add_block("v", 2);
    let mut rng = Lcg(17);
    vars.values
        .iter_mut()
        .for_each(|x| *x = rng.range(-1.0, 1.0));
    let scale: Vec<f64> = (0..graph.n_edges())
        .map(|e| 0.5 + 0.01 * e as f64)
        .collect();
    let strokes: Vec<StrokeConstraint> = (0..graph.n_nodes() as u32)
        .step_by(4)
        .map(|node| StrokeConstraint {
            node,
            theta: node as f64 * 0.2,
            weight: 1.0,
        })
        .collect();
    let (nodes, edges) = (Stencils::nodes(&graph), Stencils::edges(&graph));
    let mut m = Model::new(vars);
    m.add_term(1.0, Harmonic::new(&graph, u));
    m.add_term(1.0, Harmonic::new(&graph, v));
    m.add_term(0.5, VectorStrokes::new(u, &strokes));
    if closures {
        m.add_elements("unit_length", 0.8, &nodes, &[u], |x, _| {
            [x[0] * x[0] + x[1] * x[1] - 1.0]
        });
        // The formula of `coupling`, written inline on Dual64.
        m.add_elements("coupling", 0.3, &edges, &[u, v], move |x, ctx| {
            [
                x[4] * x[3] - x[1] * scale[ctx.id as usize],
                (x[0] - x[6]).sin() + x[2] * 0.5 - (x[5] * x[5] + 1.0).sqrt(),
            ]
        });
    } else {
        m.add_residual(0.8, UnitLength { nodes, u });
        m.add_residual(0.3, EdgeCoupling { edges, u, v, scale });
    }
    m
}

/// Largest difference between two terms' residuals and Jacobians over all elements.
fn jacobian_difference(a: &dyn Term, b: &dyn Term, x: &[f64]) -> f64 {
    assert_eq!((a.arity(), a.n_residuals()), (b.arity(), b.n_residuals()));
    let (n, m) = (a.arity(), a.n_residuals());
    let (mut va, mut vb) = (vec![0; n], vec![0; n]);
    let mut xl = vec![0.0; n];
    let (mut ra, mut rb) = (vec![0.0; m], vec![0.0; m]);
    let (mut ja, mut jb) = (vec![0.0; n * m], vec![0.0; n * m]);
    let mut worst: f64 = 0.0;
    for e in 0..a.n_elements() {
        a.variables(e, &mut va);
        b.variables(e, &mut vb);
        assert_eq!(va, vb, "element {e}: different local unknowns");
        for (l, &v) in xl.iter_mut().zip(&va) {
            *l = x[v as usize];
        }
        a.jacobian(e, &xl, &mut ra, &mut ja);
        b.jacobian(e, &xl, &mut rb, &mut jb);
        for (p, q) in ra.iter().zip(&rb).chain(ja.iter().zip(&jb)) {
            worst = worst.max((p - q).abs());
        }
    }
    worst
}

#[test]
fn arity_residuals_and_layout_follow_the_stencil_and_the_blocks() {
    let graph = blob_graph();
    let mut vars = Variables::new(graph.n_nodes());
    let u = vars.add_block("u", 2);
    let s = vars.add_block("s", 1);
    let v = vars.add_block("v", 2);
    let edges = Stencils::edges(&graph);
    let term = ClosureTerm::new("t", edges.clone(), &[u, s, v], |x, _| [x[0], x[1], x[2]]);
    assert_eq!(term.arity(), 10);
    assert_eq!(term.n_residuals(), 3);
    assert_eq!(term.n_elements(), graph.n_edges());
    let mut out = [0u32; 10];
    term.variables(3, &mut out);
    let [i, j] = [edges.element(3)[0], edges.element(3)[1]];
    let expected = [
        u.index(i, 0),
        u.index(i, 1),
        s.index(i, 0),
        v.index(i, 0),
        v.index(i, 1),
        u.index(j, 0),
        u.index(j, 1),
        s.index(j, 0),
        v.index(j, 0),
        v.index(j, 1),
    ];
    assert_eq!(out, expected);
}

#[test]
fn the_context_names_the_element_its_id_and_its_nodes() {
    let graph = blob_graph();
    let mut vars = Variables::new(graph.n_nodes());
    let u = vars.add_block("u", 1);
    let cells = Stencils::forward_cells(&graph);
    // Residuals that encode the context, read back through `residuals`.
    let term = ClosureTerm::new("ctx", cells.clone(), &[u], |x, ctx| {
        [
            x[0] * 0.0 + ctx.element as f64,
            x[0] * 0.0 + ctx.id as f64,
            x[0] * 0.0 + (ctx.nodes[0] + 1000 * ctx.nodes[2]) as f64,
        ]
    });
    for e in 0..cells.len() {
        let mut r = [0.0; 3];
        term.residuals(e, &[0.0; 3], &mut r);
        let nodes = cells.element(e);
        assert_eq!(
            r,
            [
                e as f64,
                cells.id(e) as f64,
                (nodes[0] + 1000 * nodes[2]) as f64
            ]
        );
    }
}

#[test]
fn closure_jacobians_match_hand_written_and_autodiff_ones() {
    let (closures, structs) = (model(true), model(false));
    let x = closures.vars.values.clone();
    // Unit length: closure against the hand-written Jacobian, and both against autodiff.
    let graph = blob_graph();
    let u = closures.vars.block("u").unwrap();
    let hand = UnitLength {
        nodes: Stencils::nodes(&graph),
        u,
    };
    let closure = closures.terms()[3].term.as_ref();
    assert_eq!(closure.name(), "unit_length");
    assert!(jacobian_difference(closure, &hand, &x) < 1e-14);
    assert!(check_jacobian(closure, &hand, &x) < 1e-14);
    assert!(check_jacobian(&hand, &hand, &x) < 1e-14);
    // Coupling: closure against the autodiff of the equivalent struct, bit for bit.
    let coupling = closures.terms()[4].term.as_ref();
    let reference = structs.terms()[4].term.as_ref();
    assert_eq!(jacobian_difference(coupling, reference, &x), 0.0);
}

#[test]
fn closure_terms_give_the_energies_and_gauss_newton_solution_of_residual_structs() {
    let (closures, structs) = (model(true), model(false));
    let x = closures.vars.values.clone();
    assert_eq!(closures.energies_at(&x), structs.energies_at(&x));
    let solve = |m: Model| {
        let problem = ModelProblem::new(m, LinearMethod::Cholesky);
        let (problem, report) = minimize(problem, GaussNewton::default(), 30, None).unwrap();
        (problem.model.vars.values.clone(), report)
    };
    let (xc, rc) = solve(closures);
    let (xs, rs) = solve(structs);
    assert!(rc.iterations >= 2 && rc.energy < model(true).energy_at(&x));
    assert_eq!(rc.iterations, rs.iterations);
    assert_eq!(rc.energy, rs.energy);
    assert_eq!(xc, xs);
}
