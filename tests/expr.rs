//! The `expr` term kind: residuals written as text give the same energies and Jacobians
//! as the built-in terms they re-express (charts included), autodiff through the stack
//! machine matches a hand residual and finite differences, and bad sources are refused
//! with the right byte spans.

use bendfield::cross::transition::{into_chart_of, permute};
use bendfield::domain::{Mask, PixelGraph, Transition};
use bendfield::expr::{compile, ExprError, Scope, Symbol};
use bendfield::model::{residual_values, squared_residuals};
use bendfield::term::{check_jacobian, Residual, Scalar, Term};
use bendfield::terms::expr::{
    ExprContext, ExprSpec, ExprTerm, FixedBlock, StencilKind, WeightScale,
};
use bendfield::terms::vector_strokes::StrokeConstraint;
use bendfield::terms::{CrossHarmonic, CrossSmooth, SquaredNorm, ZHarmonic};
use bendfield::variables::{Block, Variables};

mod common;
use common::Lcg;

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

/// A graph whose edges carry transitions of every residue mod 4, negative and large ones
/// included, so charts matter.
fn twisted_graph() -> PixelGraph {
    let mut graph = PixelGraph::new(&blob_mask());
    for e in 0..graph.n_edges() as u32 {
        let p = [0, 1, 2, 3, -1, -2, 5, -7][e as usize % 8];
        graph.set_transition(e, Transition { p, fixed: true });
    }
    graph
}

fn random_values(vars: &mut Variables, rng: &mut Lcg) {
    vars.values
        .iter_mut()
        .for_each(|v| *v = rng.range(-1.0, 1.0));
}

/// A split term (one element per residual), as a spec would build it.
fn build(
    name: &str,
    stencil: StencilKind,
    residuals: &str,
    scale: WeightScale,
    ctx: &ExprContext,
) -> ExprTerm {
    build_with(name, stencil, residuals, scale, true, ctx)
}

fn build_with(
    name: &str,
    stencil: StencilKind,
    residuals: &str,
    scale: WeightScale,
    split: bool,
    ctx: &ExprContext,
) -> ExprTerm {
    ExprTerm::new(
        &ExprSpec {
            name,
            stencil,
            residuals,
            scale,
            split,
        },
        ctx,
    )
    .unwrap_or_else(|e| panic!("{residuals}: {e} at {}+{}", e.offset, e.len))
}

fn error_of(residuals: &str, ctx: &ExprContext, stencil: StencilKind) -> ExprError {
    ExprTerm::new(
        &ExprSpec {
            name: "t",
            stencil,
            residuals,
            scale: WeightScale::None,
            split: true,
        },
        ctx,
    )
    .expect_err(residuals)
}

/// 2 J^T r over all elements: the gradient of sum |r|^2, in global variables.
fn gradient(term: &dyn Term, x: &[f64]) -> Vec<f64> {
    let (n, m) = (term.arity(), term.n_residuals());
    let mut g = vec![0.0; x.len()];
    let (mut vars, mut xl) = (vec![0u32; n], vec![0.0; n]);
    let (mut r, mut jac) = (vec![0.0; m], vec![0.0; n * m]);
    for e in 0..term.n_elements() {
        term.variables(e, &mut vars);
        for (l, &v) in xl.iter_mut().zip(&vars) {
            *l = x[v as usize];
        }
        term.jacobian(e, &xl, &mut r, &mut jac);
        for i in 0..m {
            for k in 0..n {
                g[vars[k] as usize] += 2.0 * jac[i * n + k] * r[i];
            }
        }
    }
    g
}

fn assert_close(a: f64, b: f64, rel: f64, what: &str) {
    assert!(
        (a - b).abs() <= rel * a.abs().max(b.abs()).max(1e-300),
        "{what}: {a} vs {b}"
    );
}

fn assert_vectors_close(a: &[f64], b: &[f64], tol: f64, what: &str) {
    let scale = a.iter().chain(b).fold(0.0f64, |m, v| m.max(v.abs()));
    for (k, (x, y)) in a.iter().zip(b).enumerate() {
        assert!((x - y).abs() <= tol * scale, "{what}[{k}]: {x} vs {y}");
    }
}

#[test]
fn cross_harmonic_as_an_edge_expression_has_the_same_energy_and_gradient() {
    let graph = twisted_graph();
    let mut vars = Variables::new(graph.n_nodes());
    let (u, v) = (vars.add_block("u", 2), vars.add_block("v", 2));
    let blocks = [("u", u), ("v", v)];
    let ctx = ExprContext {
        graph: &graph,
        blocks: &blocks,
        fixed: &[],
        strokes: &[],
    };
    let e_h = "u_j.x - u.x; u_j.y - u.y; v_j.x - v.x; v_j.y - v.y";
    let joined = build_with(
        "my_h",
        StencilKind::Edge,
        e_h,
        WeightScale::None,
        false,
        &ctx,
    );
    let split = build("my_h", StencilKind::Edge, e_h, WeightScale::None, &ctx);
    assert!(joined.is_linear() && split.is_linear());
    assert_eq!(joined.weight_scale(), 1.0);
    // Joined: one element per edge reading u and v at both ends. Split: one per
    // (edge, residual) reading two unknowns, the layout of CrossHarmonic.
    assert_eq!(
        (
            joined.n_elements(),
            Residual::arity(&joined),
            Residual::n_residuals(&joined)
        ),
        (graph.n_edges(), 8, 4)
    );
    assert_eq!(
        (
            split.n_elements(),
            Residual::arity(&split),
            Residual::n_residuals(&split)
        ),
        (4 * graph.n_edges(), 2, 1)
    );
    let builtin = CrossHarmonic::new(&graph, u, v);
    let mut rng = Lcg(11);
    for expr in [joined.into_term(), split.into_term()] {
        for _ in 0..3 {
            random_values(&mut vars, &mut rng);
            let x = &vars.values;
            let (a, b) = (squared_residuals(&builtin, x), squared_residuals(&expr, x));
            assert_close(a, b, 1e-12, "E_h");
            assert_vectors_close(&gradient(&builtin, x), &gradient(&expr, x), 1e-12, "grad");
        }
    }
}

#[test]
fn neighbour_values_are_in_the_center_chart() {
    let graph = twisted_graph();
    let mut vars = Variables::new(graph.n_nodes());
    let (u, v) = (vars.add_block("u", 2), vars.add_block("v", 2));
    let blocks = [("u", u), ("v", v)];
    let ctx = ExprContext {
        graph: &graph,
        blocks: &blocks,
        fixed: &[],
        strokes: &[],
    };
    let term = build(
        "chart",
        StencilKind::Edge,
        "u_j.x; u_j.y; v_j.x; v_j.y; u.x",
        WeightScale::None,
        &ctx,
    )
    .into_term();
    random_values(&mut vars, &mut Lcg(5));
    let x = &vars.values;
    let got = residual_values(&term, x);
    let at = |b: Block, n: u32| [x[b.index(n, 0) as usize], x[b.index(n, 1) as usize]];
    for (e, &[i, j]) in graph.edges().iter().enumerate() {
        let q = into_chart_of(true, graph.transition(e as u32).p);
        let (uj, vj) = permute(q, at(u, j), at(v, j));
        let want = [uj[0], uj[1], vj[0], vj[1], at(u, i)[0]];
        assert_eq!(&got[5 * e..5 * e + 5], &want, "edge {e}");
    }
}

#[test]
fn angle_and_z_smoothness_as_edge_expressions_match_the_builtins() {
    let graph = twisted_graph();
    let mut vars = Variables::new(graph.n_nodes());
    let alpha = vars.add_block("alpha", 1);
    let beta = vars.add_block("beta", 1);
    let z = vars.add_block("z", 2);
    let blocks = [("alpha", alpha), ("beta", beta), ("z", z)];
    let ctx = ExprContext {
        graph: &graph,
        blocks: &blocks,
        fixed: &[],
        strokes: &[],
    };
    let smooth = build(
        "s",
        StencilKind::Edge,
        "sqrt(2) * (alpha - alpha_j)\nsqrt(2) * (beta - beta_j)",
        WeightScale::None,
        &ctx,
    );
    // `u_z` is an alias of z.x, `v_z_j` of z_j.y.
    let zh = build(
        "zh",
        StencilKind::Edge,
        "z_j.x - u_z; v_z_j - z.y",
        WeightScale::None,
        &ctx,
    );
    assert!(smooth.is_linear() && zh.is_linear());
    let (smooth, zh) = (smooth.into_term(), zh.into_term());
    let builtin_smooth = CrossSmooth::new(&graph, alpha, beta);
    let builtin_zh = ZHarmonic::new(&graph, z);
    let mut rng = Lcg(3);
    for _ in 0..3 {
        random_values(&mut vars, &mut rng);
        let x = &vars.values;
        assert_close(
            squared_residuals(&builtin_smooth, x),
            squared_residuals(&smooth, x),
            1e-12,
            "E_smooth",
        );
        assert_close(
            squared_residuals(&builtin_zh, x),
            squared_residuals(&zh, x),
            1e-12,
            "z harmonic",
        );
        assert_vectors_close(
            &gradient(&builtin_smooth, x),
            &gradient(&smooth, x),
            1e-12,
            "grad E_smooth",
        );
    }
}

#[test]
fn foreshortening_as_a_unit_area_node_expression_matches_squared_norm() {
    let graph = twisted_graph();
    let n = graph.n_nodes();
    let mut vars = Variables::new(n);
    let z = vars.add_block("z", 2);
    let mut rng = Lcg(17);
    random_values(&mut vars, &mut rng);
    // bend3d's context: u, v are fixed data.
    let fixed_u: Vec<f64> = (0..2 * n).map(|_| rng.range(-1.0, 1.0)).collect();
    let fixed_v: Vec<f64> = (0..2 * n).map(|_| rng.range(-1.0, 1.0)).collect();
    let fixed = [
        FixedBlock {
            name: "u",
            dim: 2,
            values: &fixed_u,
        },
        FixedBlock {
            name: "v",
            dim: 2,
            values: &fixed_v,
        },
    ];
    let blocks = [("z", z)];
    let ctx = ExprContext {
        graph: &graph,
        blocks: &blocks,
        fixed: &fixed,
        strokes: &[],
    };
    let term = build(
        "fs",
        StencilKind::Node,
        "z.x; z.y",
        WeightScale::UnitArea,
        &ctx,
    );
    assert_eq!(term.weight_scale(), 1.0 / n as f64);
    assert!(term.is_linear());
    let eps = 4.0;
    let w_expr = eps * term.weight_scale();
    let term = term.into_term();
    let builtin = SquaredNorm::new("foreshortening", z);
    let x = &vars.values;
    assert_close(
        eps / n as f64 * squared_residuals(&builtin, x),
        w_expr * squared_residuals(&term, x),
        1e-12,
        "foreshortening",
    );

    // The fixed parts are constants: u . (u_z, v_z) is affine and reads only z.
    let dot = build(
        "dot",
        StencilKind::Node,
        "u.x * z.x + u.y * z.y - v.x",
        WeightScale::None,
        &ctx,
    );
    assert!(dot.is_linear());
    assert_eq!(Residual::arity(&dot), 2);
    let got = residual_values(&dot.into_term(), x);
    for i in 0..n {
        let zi = [
            x[z.index(i as u32, 0) as usize],
            x[z.index(i as u32, 1) as usize],
        ];
        let want = fixed_u[2 * i] * zi[0] + fixed_u[2 * i + 1] * zi[1] - fixed_v[2 * i];
        assert_close(got[i], want, 1e-14, "u . z");
    }
}

#[test]
fn fixed_neighbour_data_and_strokes_are_visible() {
    let graph = twisted_graph();
    let n = graph.n_nodes();
    let mut vars = Variables::new(n);
    let z = vars.add_block("z", 2);
    let fu: Vec<f64> = (0..2 * n).map(|k| k as f64).collect();
    let fv: Vec<f64> = (0..2 * n).map(|k| -(k as f64) - 0.5).collect();
    let fixed = [
        FixedBlock {
            name: "u",
            dim: 2,
            values: &fu,
        },
        FixedBlock {
            name: "v",
            dim: 2,
            values: &fv,
        },
    ];
    let strokes = [
        StrokeConstraint {
            node: 3,
            theta: 0.7,
            weight: 2.5,
        },
        StrokeConstraint {
            node: 4,
            theta: -1.0,
            weight: 1.5,
        },
    ];
    let blocks = [("z", z)];
    let ctx = ExprContext {
        graph: &graph,
        blocks: &blocks,
        fixed: &fixed,
        strokes: &strokes,
    };
    let term = build(
        "data",
        StencilKind::Edge,
        "u_j.x; v_j.y; theta; w_stroke; has_stroke; theta_j; pi",
        WeightScale::None,
        &ctx,
    );
    assert_eq!(Residual::arity(&term), 0);
    let got = residual_values(&term.into_term(), &vars.values);
    let pair = |a: &[f64], k: u32| [a[2 * k as usize], a[2 * k as usize + 1]];
    let stroke = |k: u32| {
        strokes
            .iter()
            .find(|s| s.node == k)
            .map_or([0.0, 0.0, 0.0], |s| [s.theta, s.weight, 1.0])
    };
    for (e, &[i, j]) in graph.edges().iter().enumerate() {
        let q = into_chart_of(true, graph.transition(e as u32).p);
        let (uj, vj) = permute(q, pair(&fu, j), pair(&fv, j));
        let si = stroke(i);
        let want = [
            uj[0],
            vj[1],
            si[0],
            si[1],
            si[2],
            stroke(j)[0],
            std::f64::consts::PI,
        ];
        assert_eq!(&got[7 * e..7 * e + 7], &want, "edge {e}");
    }
}

/// sin(u.x) * u_j.y / (2 + u.y^2) - atan2(u_j.x, u.x) * hypot(u.y, u_j.y), by hand, over
/// the same local variables [u.x, u.y, u_j.x, u_j.y].
struct HandNonlinear<'a>(&'a ExprTerm);
impl Residual for HandNonlinear<'_> {
    fn name(&self) -> &str {
        "hand"
    }
    fn n_elements(&self) -> usize {
        self.0.n_elements()
    }
    fn arity(&self) -> usize {
        Residual::arity(self.0)
    }
    fn n_residuals(&self) -> usize {
        2
    }
    fn variables(&self, e: usize, out: &mut [u32]) {
        Residual::variables(self.0, e, out)
    }
    fn eval<D: Scalar>(&self, _e: usize, x: &[D], r: &mut [D]) {
        let (ux, uy, ujx, ujy) = (x[0], x[1], x[2], x[3]);
        r[0] = ux.sin() * ujy / (uy * uy + 2.0) - ujx.atan2(ux) * (uy * uy + ujy * ujy).sqrt();
        r[1] = (ux - ujx).exp() * uy.cos() + (ujy * 0.5).powi(3);
    }
}

#[test]
fn autodiff_through_the_program_matches_a_hand_residual_and_finite_differences() {
    // No transitions here: the hand residual reads raw neighbour values.
    let graph = PixelGraph::new(&blob_mask());
    let mut vars = Variables::new(graph.n_nodes());
    let u = vars.add_block("u", 2);
    let blocks = [("u", u)];
    let ctx = ExprContext {
        graph: &graph,
        blocks: &blocks,
        fixed: &[],
        strokes: &[],
    };
    // Joined, so the hand residual sees both residuals over the same unknowns.
    let term = build_with(
        "nl",
        StencilKind::Edge,
        "sin(u.x) * u_j.y / (2 + u.y^2) - atan2(u_j.x, u.x) * hypot(u.y, u_j.y)
         exp(u.x - u_j.x) * cos(u.y) + pow(u_j.y / 2, 3)",
        WeightScale::None,
        false,
        &ctx,
    );
    assert!(!term.is_linear());
    let mut rng = Lcg(23);
    random_values(&mut vars, &mut rng);
    let worst = check_jacobian(
        &term.clone().into_term(),
        &HandNonlinear(&term),
        &vars.values,
    );
    assert!(worst < 1e-13, "autodiff vs hand: {worst}");

    assert_jacobian_matches_differences(&term.into_term(), &vars.values);

    // Split, with residuals of different arity (padded) and one that reads no unknown.
    let split = build(
        "nl_split",
        StencilKind::Edge,
        "u.x * sin(u_j.y); theta + pi; u.y / (3 + u_j.x^2) - u.x",
        WeightScale::None,
        &ctx,
    );
    assert_eq!(
        (Residual::arity(&split), split.n_elements()),
        (3, 3 * graph.n_edges())
    );
    assert!(!split.is_linear());
    // Padding repeats a part's own unknowns: the third part reads u.x, u.y, u_j.x only.
    let edge = 5;
    let mut vs = [0u32; 3];
    let [i, j] = graph.edges()[edge];
    Residual::variables(&split, 3 * edge, &mut vs);
    assert_eq!(vs, [u.index(i, 0), u.index(j, 1), u.index(i, 0)]);
    Residual::variables(&split, 3 * edge + 2, &mut vs);
    assert_eq!(vs, [u.index(i, 0), u.index(i, 1), u.index(j, 0)]);
    assert_jacobian_matches_differences(&split.into_term(), &vars.values);
}

/// Central differences of every residual against the term's Jacobian.
fn assert_jacobian_matches_differences(t: &dyn Term, x: &[f64]) {
    let (n, m) = (t.arity(), t.n_residuals());
    let (mut vs, mut xl) = (vec![0u32; n], vec![0.0; n]);
    let (mut r, mut jac) = (vec![0.0; m], vec![0.0; n * m]);
    let (mut rp, mut rm) = (vec![0.0; m], vec![0.0; m]);
    let h = 1e-6;
    for e in 0..t.n_elements() {
        t.variables(e, &mut vs);
        for (l, &v) in xl.iter_mut().zip(&vs) {
            *l = x[v as usize];
        }
        t.jacobian(e, &xl, &mut r, &mut jac);
        for k in 0..n {
            let (mut xp, mut xm) = (xl.clone(), xl.clone());
            xp[k] += h;
            xm[k] -= h;
            t.residuals(e, &xp, &mut rp);
            t.residuals(e, &xm, &mut rm);
            for i in 0..m {
                let fd = (rp[i] - rm[i]) / (2.0 * h);
                assert!(
                    (fd - jac[i * n + k]).abs() < 1e-6,
                    "{}: element {e} d r{i} / dx{k}: fd {fd} vs {}",
                    t.name(),
                    jac[i * n + k]
                );
            }
        }
    }
}

#[test]
fn atan2_derivative_stays_finite_on_the_y_axis() {
    let mut scope = Scope::new();
    scope.define("x", Symbol::Var(0));
    scope.define("y", Symbol::Var(1));
    let p = compile("atan2(y, x)", &scope).unwrap();
    // At x = 0 the derivative is (-y / r^2, x / r^2) = (-1, 0) for y = 1.
    use num_dual::Dual64;
    let mut out = [Dual64::new(0.0, 0.0)];
    p.eval(
        &[Dual64::new(0.0, 1.0), Dual64::new(1.0, 0.0)],
        &[],
        &mut out,
    );
    assert_close(out[0].re, std::f64::consts::FRAC_PI_2, 1e-15, "atan2 value");
    assert_close(out[0].eps, -1.0, 1e-15, "d atan2 / dx");
    p.eval(
        &[Dual64::new(-1.0, 0.0), Dual64::new(1e-3, 1.0)],
        &[],
        &mut out,
    );
    assert_close(out[0].eps, -1.0 / (1.0 + 1e-6), 1e-12, "d atan2 / dy");
}

/// Evaluates a constant program's residuals.
fn constants(src: &str) -> Vec<f64> {
    let p = compile(src, &Scope::new()).unwrap_or_else(|e| panic!("{src}: {e}"));
    let mut out = vec![0.0; p.n_residuals()];
    p.eval::<f64>(&[], &[], &mut out);
    out
}

#[test]
fn precedence_numbers_separators_and_comments() {
    assert_eq!(constants("-2^2"), [-4.0]);
    assert_eq!(constants("2^3^2"), [512.0]);
    assert_eq!(constants("2 * 3 + 4 / 8 - -1"), [7.5]);
    assert_eq!(constants("1e-3; .5; 2.5E2"), [1e-3, 0.5, 250.0]);
    assert_eq!(
        constants("(1 +\n 2) * 3 # a comment\n\n4;;5\n"),
        [9.0, 4.0, 5.0]
    );
    assert_eq!(constants("1 +\n2"), [3.0]);
    assert_eq!(
        constants("min(1, 2); max(1, 2); abs(-3); pow(4, 0.5)"),
        [1.0, 2.0, 3.0, 2.0]
    );
    // Constants fold: the whole program is one push per residual.
    let p = compile("sqrt(2) * 3", &Scope::new()).unwrap();
    assert_eq!(p.ops().len(), 2);
}

#[test]
fn affinity_is_read_from_the_expression() {
    let mut scope = Scope::new();
    scope.define("a", Symbol::Var(0));
    scope.define("b", Symbol::Var(1));
    scope.define("w", Symbol::Data(0));
    let affine = |src: &str| compile(src, &scope).unwrap().is_affine();
    assert!(affine("2 * a - b / 3 + w * a + sin(w) + (a - b) * 4 + a^1"));
    assert!(affine("a / w - (a + b) * w"));
    assert!(!affine("a * b"));
    assert!(!affine("a^2"));
    assert!(!affine("1 / a"));
    assert!(!affine("abs(a)"));
    assert!(!affine("a; sin(b)"));
}

fn spans(src: &str, scope: &Scope) -> (usize, usize, String) {
    let e = compile(src, scope).expect_err(src);
    (e.offset, e.len, e.message)
}

#[test]
fn malformed_sources_are_refused_with_their_spans() {
    let mut scope = Scope::new();
    for (k, name) in ["u.x", "u.y", "u_j.x", "u_j.y", "theta"].iter().enumerate() {
        scope.define(name, Symbol::Var(k));
    }
    let (o, l, m) = spans("u.x + * 2", &scope);
    assert_eq!((o, l), (6, 1), "{m}");
    assert!(m.contains("expected a number, a name or `(`"), "{m}");
    let (o, l, m) = spans("(u.x + 1", &scope);
    assert_eq!((o, l), (8, 0), "{m}");
    assert!(m.contains("end of input"), "{m}");
    let (o, l, m) = spans("u.x 2", &scope);
    assert_eq!((o, l), (4, 1), "{m}");
    let (o, l, _) = spans("u.x + $", &scope);
    assert_eq!((o, l), (6, 1));
    let (o, l, _) = spans("u. + 1", &scope);
    assert_eq!((o, l), (0, 2));
    let (o, l, m) = spans("  ", &scope);
    assert_eq!((o, l, m.as_str()), (0, 2, "no residuals"));

    // Unknown names list the nearest known ones.
    let (o, l, m) = spans("u.x - u_j.w", &scope);
    assert_eq!((o, l), (6, 5), "{m}");
    assert!(
        m.starts_with("unknown name `u_j.w`") && m.contains("u_j.x"),
        "{m}"
    );
    let (o, l, m) = spans("1; thta * 2", &scope);
    assert_eq!((o, l), (3, 4));
    assert!(m.contains("theta"), "{m}");
    let (o, l, m) = spans("sinn(u.x)", &scope);
    assert_eq!((o, l), (0, 4));
    assert!(
        m.contains("unknown function `sinn`") && m.contains("sin"),
        "{m}"
    );
    let (_, _, m) = spans("sin + 1", &scope);
    assert!(m.contains("is a function"), "{m}");

    // Arity: the span covers the call.
    let (o, l, m) = spans("2 * sin(u.x, 1)", &scope);
    assert_eq!((o, l), (4, 11), "{m}");
    assert_eq!(m, "sin takes 1 argument, found 2");
    let (o, l, m) = spans("atan2(u.y)", &scope);
    assert_eq!(
        (o, l, m.as_str()),
        (0, 10, "atan2 takes 2 arguments, found 1")
    );

    // Division by a constant zero, literal or folded.
    let (o, l, m) = spans("u.x / 0", &scope);
    assert_eq!((o, l, m.as_str()), (6, 1, "division by zero"));
    let (o, l, _) = spans("u.y;\nu.x / (1 - 1)", &scope);
    assert_eq!((o, l), (11, 7));
    let (o, l, m) = spans("ln(0) * u.x", &scope);
    assert_eq!((o, l), (0, 5), "{m}");

    // Exponents must be constants.
    let (o, l, m) = spans("u.x ^ u.y", &scope);
    assert_eq!((o, l), (6, 3), "{m}");
    let (o, l, _) = spans("pow(u.x, theta)", &scope);
    assert_eq!((o, l), (9, 5));

    // line_col turns a span into a position for "FILE line L, column C".
    let src = "u.x\n  u_j.w";
    let e = compile(src, &scope).unwrap_err();
    assert_eq!(e.line_col(src), (2, 3));
}

#[test]
fn term_names_follow_the_stencil_and_blocks() {
    let graph = PixelGraph::new(&blob_mask());
    let mut vars = Variables::new(graph.n_nodes());
    let u = vars.add_block("u", 2);
    let blocks = [("u", u)];
    let ctx = ExprContext {
        graph: &graph,
        blocks: &blocks,
        fixed: &[],
        strokes: &[],
    };
    // A node stencil has no neighbour names; the suggestion points at the center one.
    let e = error_of("u_j.x - u.x", &ctx, StencilKind::Node);
    assert_eq!((e.offset, e.len), (0, 5));
    assert!(e.message.contains("u.x"), "{}", e.message);
    let e = error_of("u.x - thet", &ctx, StencilKind::Edge);
    assert_eq!((e.offset, e.len), (6, 4));
    assert!(e.message.contains("theta"), "{}", e.message);
    // Only the names read become variables.
    let t = build(
        "one",
        StencilKind::Edge,
        "u_j.y * theta",
        WeightScale::None,
        &ctx,
    );
    assert_eq!(Residual::arity(&t), 1);
    let mut vs = [0u32];
    Residual::variables(&t, 0, &mut vs);
    assert_eq!(vs[0], u.index(graph.edges()[0][1], 1));
}

#[test]
fn a_residual_that_is_infinite_at_one_node_is_named_by_its_pixel() {
    let graph = PixelGraph::new(&blob_mask());
    let mut vars = Variables::new(graph.n_nodes());
    let u = vars.add_block("u", 2);
    vars.values.iter_mut().for_each(|v| *v = 1.0);
    let node = 13u32;
    vars.values[u.index(node, 0) as usize] = 0.5;
    let blocks = [("u", u)];
    let ctx = ExprContext {
        graph: &graph,
        blocks: &blocks,
        fixed: &[],
        strokes: &[],
    };
    let t = build(
        "my_h",
        StencilKind::Node,
        "u.y; 1 / (u.x - 0.5)",
        WeightScale::None,
        &ctx,
    );
    let [c, r] = graph.pixel(node);
    let msg = t.check_finite(&vars.values, &graph).unwrap_err();
    assert!(
        msg.starts_with(&format!(
            "term my_h: residual 2 of 2 is inf at pixel [{c}, {r}]"
        )),
        "{msg}"
    );
    assert!(msg.contains("division by zero?"), "{msg}");
    vars.values[u.index(node, 0) as usize] = 0.25;
    assert_eq!(t.check_finite(&vars.values, &graph), Ok(()));

    // On an edge stencil the center pixel is named, with the neighbour.
    let t = build(
        "sq",
        StencilKind::Edge,
        "sqrt(u_j.x - u.x)",
        WeightScale::None,
        &ctx,
    );
    let msg = t.check_finite(&vars.values, &graph).unwrap_err();
    assert!(
        msg.contains("is NaN at pixel [") && msg.contains("(edge to ["),
        "{msg}"
    );
}

/// Rough cost of the interpreted residuals against the hand-written E_h (run with
/// `--ignored --nocapture`; the machine is shared, so only the ratio means anything).
#[test]
#[ignore]
fn timing_against_cross_harmonic() {
    let mut graph = PixelGraph::new(&Mask::full(256, 256));
    for e in 0..graph.n_edges() as u32 {
        graph.set_transition(
            e,
            Transition {
                p: (e % 4) as i32,
                fixed: true,
            },
        );
    }
    let mut vars = Variables::new(graph.n_nodes());
    let (u, v) = (vars.add_block("u", 2), vars.add_block("v", 2));
    random_values(&mut vars, &mut Lcg(1));
    let blocks = [("u", u), ("v", v)];
    let ctx = ExprContext {
        graph: &graph,
        blocks: &blocks,
        fixed: &[],
        strokes: &[],
    };
    let expr = build(
        "my_h",
        StencilKind::Edge,
        "u_j.x - u.x; u_j.y - u.y; v_j.x - v.x; v_j.y - v.y",
        WeightScale::None,
        &ctx,
    )
    .into_term();
    let builtin = CrossHarmonic::new(&graph, u, v);
    let time = |term: &dyn Term| {
        let t = std::time::Instant::now();
        let e = squared_residuals(term, &vars.values);
        let t_e = t.elapsed().as_secs_f64();
        let t = std::time::Instant::now();
        let g = gradient(term, &vars.values);
        (e + g[0], t_e, t.elapsed().as_secs_f64())
    };
    let (_, be, bj) = time(&builtin);
    let (_, _, aj) = time(&bendfield::term::AutoDiff(builtin.clone()));
    let (_, ee, ej) = time(&expr);
    println!(
        "{} edges: energy builtin {:.2} ms, expr {:.2} ms; jacobians builtin {:.2} ms \
         (by autodiff {:.2} ms), expr {:.2} ms",
        graph.n_edges(),
        be * 1e3,
        ee * 1e3,
        bj * 1e3,
        aj * 1e3,
        ej * 1e3
    );
}

#[test]
fn functions_of_data_alone_have_no_derivative_part() {
    let mut scope = Scope::new();
    scope.define("a", Symbol::Var(0));
    scope.define("w", Symbol::Data(0));
    // sqrt(w) at w = 0 on dual numbers would be 0 * inf = NaN in the derivative.
    let p = compile("sqrt(w) * (a - ln(w + 1))", &scope).unwrap();
    use num_dual::Dual64;
    let mut out = [Dual64::new(0.0, 0.0)];
    p.eval(&[Dual64::new(2.0, 1.0)], &[0.0], &mut out);
    assert_eq!((out[0].re, out[0].eps), (0.0, 0.0));
    p.eval(&[Dual64::new(2.0, 1.0)], &[4.0], &mut out);
    assert_close(out[0].re, 2.0 * (2.0 - 5f64.ln()), 1e-15, "value");
    assert_close(out[0].eps, 2.0, 1e-15, "derivative");
}

#[test]
fn a_model_written_in_expressions_solves_to_the_builtin_optimum() {
    use bendfield::assembler::Assembler;
    use bendfield::model::Model;
    use bendfield::solvers::{LinearMethod, LinearSolver};
    use bendfield::terms::VectorStrokes;
    let graph = twisted_graph();
    let strokes: Vec<StrokeConstraint> = (0..graph.n_nodes() as u32)
        .step_by(5)
        .map(|n| StrokeConstraint {
            node: n,
            theta: 0.4 * n as f64,
            weight: 0.3 + 0.05 * n as f64,
        })
        .collect();
    let solve = |with_expr: bool| {
        let mut vars = Variables::new(graph.n_nodes());
        let (u, v) = (vars.add_block("u", 2), vars.add_block("v", 2));
        random_values(&mut vars, &mut Lcg(9));
        let mut model = Model::new(vars);
        if with_expr {
            let blocks = [("u", u), ("v", v)];
            let ctx = ExprContext {
                graph: &graph,
                blocks: &blocks,
                fixed: &[],
                strokes: &strokes,
            };
            let term = |stencil, src: &str, scale| build("t", stencil, src, scale, &ctx);
            let h = term(
                StencilKind::Edge,
                "u_j.x - u.x; u_j.y - u.y; v_j.x - v.x; v_j.y - v.y",
                WeightScale::None,
            );
            let s = term(
                StencilKind::Node,
                "sqrt(w_stroke) * (u.x - cos(theta))\nsqrt(w_stroke) * (u.y - sin(theta))",
                WeightScale::None,
            );
            let t = term(
                StencilKind::Node,
                "u.x; u.y; v.x; v.y",
                WeightScale::UnitArea,
            );
            let wt = 0.01 * t.weight_scale();
            assert!(h.is_linear() && s.is_linear() && t.is_linear());
            model.add_residual(1.0, h);
            model.add_residual(0.5, s);
            model.add_residual(wt, t);
        } else {
            model.add_term(1.0, CrossHarmonic::new(&graph, u, v));
            model.add_term(0.5, VectorStrokes::new(u, &strokes));
            let wt = 0.01 / graph.n_nodes() as f64;
            model.add_term(wt, SquaredNorm::new("tikhonov", u));
            model.add_term(wt, SquaredNorm::new("tikhonov", v));
        }
        let mut asm = Assembler::new(&model);
        LinearSolver::new(LinearMethod::Cholesky)
            .minimize_linear(&mut model, &mut asm)
            .unwrap();
        let e = model.energy_at(&model.vars.values);
        (model.vars.values, e)
    };
    let (x_builtin, e_builtin) = solve(false);
    let (x_expr, e_expr) = solve(true);
    assert_close(e_builtin, e_expr, 1e-10, "optimal energy");
    assert_vectors_close(&x_builtin, &x_expr, 1e-9, "optimum");
}
