//! The unit-length non-orthogonal cross field of Sec. 6: the closed form of E_smooth^ij,
//! the two-candidate rule, the greedy mixed-integer solver (on any model whose terms
//! expose their cross-field structure) and singularities.

use bendfield::cross::{best_transition, singularities, smooth_energy, Cross};
use bendfield::domain::{Mask, PixelGraph, Transition};
use bendfield::model::Model;
use bendfield::pipeline::cross_field::{self, eq5_model};
use bendfield::pipeline::unknown_pixels;
use bendfield::solvers::greedy_miq::{self, GreedyParams};
use bendfield::synth::{generate, SceneKind, SceneParams};
use bendfield::term::{Residual, Scalar};
use bendfield::terms::vector_strokes::StrokeConstraint;
use bendfield::terms::{AngleStrokes, CrossSmooth, SquaredNorm};
use bendfield::variables::Variables;
use std::f64::consts::{FRAC_PI_2, PI};

mod common;

/// The weights of Eq. 5 in the default spec (energies/bendfield.toml).
fn default_weight(kind: &str) -> f64 {
    bendfield::spec::default_params(bendfield::pipeline::run::Preset::Default)
        .cross_field
        .model
        .find(kind)
        .unwrap()
        .weight
}

/// The cross_field stage of the default spec with E_strokes weighted `w_strokes`.
fn pipeline_field(
    graph: &mut PixelGraph,
    c: &[StrokeConstraint],
    w_strokes: f64,
) -> cross_field::CrossField {
    let mut stage =
        bendfield::spec::default_params(bendfield::pipeline::run::Preset::Default).cross_field;
    stage.model.set_weight("angle_strokes", w_strokes).unwrap();
    cross_field::cross_field(graph, c, &stage.settings, &stage.model).unwrap()
}
use common::Lcg;

#[test]
fn smooth_energy_matches_the_permuted_angle_definition_and_the_term() {
    let mut rng = Lcg(1);
    let graph = PixelGraph::new(&Mask::full(2, 1));
    for _ in 0..50 {
        let ci = Cross {
            alpha: rng.range(-4.0, 4.0),
            beta: rng.range(-0.7, 0.7),
        };
        let cj = Cross {
            alpha: rng.range(-4.0, 4.0),
            beta: rng.range(-0.7, 0.7),
        };
        for p in -4..=4 {
            // || [phi_p^i, phi_{p+1}^i] - [phi_0^j, phi_1^j] ||^2
            let direct = (ci.phi(p) - cj.phi(0)).powi(2) + (ci.phi(p + 1) - cj.phi(1)).powi(2);
            let closed = smooth_energy(ci, cj, p);
            assert!(
                (direct - closed).abs() < 1e-9 * (1.0 + direct),
                "p {p}: {direct} vs {closed}"
            );
            // The DSL term over the single edge gives the same number.
            let mut g = graph.clone();
            g.set_transition(0, Transition { p, fixed: true });
            let mut vars = Variables::new(2);
            let (a, b) = (vars.add_block("alpha", 1), vars.add_block("beta", 1));
            vars.values = vec![ci.alpha, cj.alpha, ci.beta, cj.beta];
            let mut m = Model::new(vars);
            m.add_term(1.0, CrossSmooth::new(&g, a, b));
            assert!((m.energy_at(&m.vars.values.clone()) - closed).abs() < 1e-9 * (1.0 + closed));
        }
    }
}

#[test]
fn cross_term_jacobians_match_autodiff() {
    let mut g = PixelGraph::new(&Mask::full(4, 3));
    for e in 0..g.n_edges() as u32 {
        g.set_transition(
            e,
            Transition {
                p: (e as i32 % 5) - 2,
                fixed: true,
            },
        );
    }
    let mut vars = Variables::new(g.n_nodes());
    let (a, b) = (vars.add_block("alpha", 1), vars.add_block("beta", 1));
    let mut rng = Lcg(2);
    let x: Vec<f64> = (0..vars.len()).map(|_| rng.range(-2.0, 2.0)).collect();
    let s = CrossSmooth::new(&g, a, b);
    assert!(bendfield::term::check_jacobian(&s, &s, &x) < 1e-14);
    let c: Vec<StrokeConstraint> = (0..4)
        .map(|n| StrokeConstraint {
            node: n,
            theta: 0.3 * n as f64,
            weight: 0.4,
        })
        .collect();
    let st = AngleStrokes::new(a, b, &c);
    assert!(bendfield::term::check_jacobian(&st, &st, &x) < 1e-14);
}

#[test]
fn two_candidates_find_the_true_minimizer() {
    let mut rng = Lcg(3);
    for _ in 0..2000 {
        let ci = Cross {
            alpha: rng.range(-10.0, 10.0),
            beta: rng.range(-1.0, 1.0),
        };
        let cj = Cross {
            alpha: ci.alpha + rng.range(-6.0, 6.0),
            beta: rng.range(-1.0, 1.0),
        };
        let (_, best) = best_transition(ci, cj);
        let p0 = ((cj.alpha - ci.alpha) / FRAC_PI_2).round() as i32;
        let brute = (p0 - 8..=p0 + 8)
            .map(|p| smooth_energy(ci, cj, p))
            .fold(f64::INFINITY, f64::min);
        assert!((best - brute).abs() < 1e-12, "{best} vs {brute}");
    }
    // p* integer: both neighbours of p* are equally good; checking {p*, p*+1} suffices.
    let ci = Cross {
        alpha: 0.0,
        beta: 0.3,
    };
    let cj = Cross {
        alpha: FRAC_PI_2,
        beta: 0.3,
    };
    assert!((smooth_energy(ci, cj, 0) - smooth_energy(ci, cj, 2)).abs() < 1e-12);
}

/// The greedy solver on Eq. 5 with the default weights, as the pipeline runs it.
/// Eq. 5 with the default spec's weights.
fn default_eq5(graph: &PixelGraph, c: &[StrokeConstraint]) -> Model {
    eq5_model(
        graph,
        c,
        1.0,
        default_weight("angle_strokes"),
        default_weight("beta"),
    )
}

fn greedy(graph: &mut PixelGraph, c: &[StrokeConstraint]) -> Vec<Cross> {
    let model = default_eq5(graph, c);
    let (crosses, _) = greedy_miq::solve(
        graph,
        model,
        &GreedyParams::default(),
        Some(&unknown_pixels),
    )
    .unwrap();
    crosses
}

/// Total E_angle after re-solving the continuous variables with the transitions fixed.
fn resolved_energy(graph: &PixelGraph, c: &[StrokeConstraint]) -> f64 {
    let mut m = default_eq5(graph, c);
    let mut asm = bendfield::assembler::Assembler::new(&m);
    bendfield::solvers::LinearSolver::new(bendfield::solvers::LinearMethod::Cholesky)
        .minimize_linear(&mut m, &mut asm)
        .unwrap();
    m.energy_at(&m.vars.values.clone())
}

#[test]
fn greedy_result_is_a_local_optimum_in_every_transition() {
    for seed in 0..4 {
        let mut rng = Lcg(10 + seed);
        let mask = Mask::from_ascii("######\n######\n######\n######\n#####.\n####..");
        let mut g = PixelGraph::new(&mask);
        let mut c = Vec::new();
        for n in 0..g.n_nodes() as u32 {
            if rng.next() < 0.3 {
                c.push(StrokeConstraint {
                    node: n,
                    theta: rng.range(0.0, PI),
                    weight: rng.range(0.3, 1.0),
                });
            }
        }
        if c.is_empty() {
            continue;
        }
        greedy(&mut g, &c);
        let e0 = resolved_energy(&g, &c);
        for e in 0..g.n_edges() as u32 {
            let p = g.transition(e).p;
            for q in [p - 2, p - 1, p + 1, p + 2] {
                let mut h = g.clone();
                h.set_transition(e, Transition { p: q, fixed: true });
                let e1 = resolved_energy(&h, &c);
                assert!(
                    e1 >= e0 - 1e-9,
                    "seed {seed} edge {e}: p {p} -> {q} lowers {e0} to {e1}"
                );
            }
        }
    }
}

fn line_angle(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(PI);
    d.min(PI - d)
}

#[test]
fn rotating_every_theta_by_a_quarter_turn_rotates_the_field() {
    let scene = generate(&SceneParams::new(SceneKind::Wave, 80, 64)).unwrap();
    let base = PixelGraph::new(&scene.mask);
    let c = bendfield::pipeline::inputs::constraints_from_theta(&base, &scene.theta);
    let keep = bendfield::pipeline::inputs::pixels_of_unconstrained(
        &base,
        &c.iter().map(|k| k.node).collect::<Vec<_>>(),
    );
    let graph = PixelGraph::build(&scene.mask, Some(&keep), base.lattice);
    let c = bendfield::pipeline::inputs::constraints_from_theta(&graph, &scene.theta);
    let rotated: Vec<StrokeConstraint> = c
        .iter()
        .map(|k| StrokeConstraint {
            theta: k.theta + FRAC_PI_2,
            ..*k
        })
        .collect();
    let (mut g1, mut g2) = (graph.clone(), graph.clone());
    let x1 = greedy(&mut g1, &c);
    let x2 = greedy(&mut g2, &rotated);
    assert_eq!(g1.transitions(), g2.transitions());
    for (a, b) in x1.iter().zip(&x2) {
        // Lines {phi0, phi1} rotated by pi/2 as a set.
        let (l1, l2) = (
            [a.phi(0) + FRAC_PI_2, a.phi(1) + FRAC_PI_2],
            [b.phi(0), b.phi(1)],
        );
        let d = (line_angle(l1[0], l2[0]) + line_angle(l1[1], l2[1]))
            .min(line_angle(l1[0], l2[1]) + line_angle(l1[1], l2[0]));
        assert!(d < 1e-8, "{d}");
    }
}

#[test]
fn singularity_index_has_the_sign_of_the_turning() {
    // alpha = angle around the centre / 4: the cross turns by +pi/2 counterclockwise.
    let (w, h) = (21, 21);
    let mut g = PixelGraph::new(&Mask::full(w, h));
    let alpha = |n: u32, g: &PixelGraph| {
        let [c, r] = g.pixel(n);
        let (x, y) = (c as f64 - 10.5, 9.5 - r as f64);
        y.atan2(x) / 4.0
    };
    for e in 0..g.n_edges() as u32 {
        let [i, j] = g.edges()[e as usize];
        let (ci, cj) = (
            Cross {
                alpha: alpha(i, &g),
                beta: 0.0,
            },
            Cross {
                alpha: alpha(j, &g),
                beta: 0.0,
            },
        );
        let (p, _) = best_transition(ci, cj);
        g.set_transition(e, Transition { p, fixed: true });
    }
    let s = singularities::find(&g);
    assert_eq!(s.len(), 1, "{s:?}");
    assert_eq!(s[0].index, 0.25);
    assert!(
        (s[0].center[0] - 10.5).abs() <= 1.0 && (s[0].center[1] - 10.5).abs() <= 1.0,
        "{s:?}"
    );
}

/// A triangular patch drawn like the paper's Fig. 12: split into three quads around its
/// corners (each pixel belongs to the corner of largest barycentric coordinate), each quad
/// hatched with curvature lines parallel to the two sides that meet at its corner. The
/// line family along a side runs through two quads, so the three quads cannot agree on a
/// cross without one interior singularity.
fn triangle_scene(size: usize) -> (Mask, Vec<f64>) {
    let v = [[0.1, 0.12], [0.9, 0.2], [0.45, 0.88]]
        .map(|p: [f64; 2]| [p[0] * size as f64, p[1] * size as f64]);
    let side = |k: usize| (v[k], v[(k + 1) % 3]);
    // Signed distance to side k (counterclockwise vertices: inside is on the left).
    let dist = |k: usize, x: f64, y: f64| {
        let (a, b) = side(k);
        let (ex, ey) = (b[0] - a[0], b[1] - a[1]);
        (ex * (y - a[1]) - ey * (x - a[0])) / (ex * ex + ey * ey).sqrt()
    };
    let angle = |k: usize| {
        let (a, b) = side(k);
        (b[1] - a[1]).atan2(b[0] - a[0]).rem_euclid(PI)
    };
    let mut inside = vec![false; size * size];
    let mut theta = vec![f64::NAN; size * size];
    let spacing = size as f64 / 12.0;
    for row in 0..size {
        for col in 0..size {
            let (x, y) = (col as f64 + 0.5, (size - 1 - row) as f64 + 0.5);
            let d = [dist(0, x, y), dist(1, x, y), dist(2, x, y)];
            if d.iter().any(|&di| di < 0.0) {
                continue;
            }
            inside[row * size + col] = true;
            // Corner k sits opposite side k + 1; its barycentric weight grows with d[k + 1].
            let heights = [
                dist(1, v[0][0], v[0][1]),
                dist(2, v[1][0], v[1][1]),
                dist(0, v[2][0], v[2][1]),
            ];
            let bary = [d[1] / heights[0], d[2] / heights[1], d[0] / heights[2]];
            let corner = (0..3).max_by(|&a, &b| bary[a].total_cmp(&bary[b])).unwrap();
            // Sides meeting at corner k: k (from it) and k + 2 (into it).
            for s in [corner, (corner + 2) % 3] {
                let phase = (d[s] - 2.0).rem_euclid(spacing);
                if d[s] >= 2.0 && phase < 2.5 {
                    theta[row * size + col] = angle(s);
                }
            }
        }
    }
    (Mask::new(size, size, inside), theta)
}

#[test]
fn triangular_patch_gets_exactly_one_interior_singularity() {
    let (mask, theta) = triangle_scene(160);
    let mut g = PixelGraph::new(&mask);
    let c = bendfield::pipeline::inputs::constraints_from_theta(&g, &theta);
    greedy(&mut g, &c);
    let s = singularities::find(&g);
    assert_eq!(s.len(), 1, "{s:?}");
    // Interior: far from the sides (the triangle's centroid is near (46, 41) in pixels).
    let [x, y] = s[0].center;
    assert!(
        (x - 77.0).abs() < 30.0 && (y - (160.0 - 69.0)).abs() < 30.0,
        "{s:?}"
    );
    assert_eq!(s[0].index.abs(), 0.25);
}

#[test]
fn a_rejected_dipole_trial_reports_the_kept_state() {
    // The triangle's one singularity is genuine: pushing it out through the border (in
    // reach with a wide dipole radius) is tried and rejected, and the state is put back
    // without solving it again. The reported energies must then be the kept field's, not
    // the rejected trial's.
    let (mask, theta) = triangle_scene(160);
    let mut g = PixelGraph::new(&mask);
    let c = bendfield::pipeline::inputs::constraints_from_theta(&g, &theta);
    let model = default_eq5(&g, &c);
    let params = GreedyParams {
        dipole_radius: 160,
        ..Default::default()
    };
    let (crosses, report) =
        greedy_miq::solve(&mut g, model, &params, Some(&unknown_pixels)).unwrap();
    assert_eq!(singularities::find(&g).len(), 1);
    assert!(
        report.dipoles_tried > report.dipoles_cancelled,
        "no trial was rejected: {report:?}"
    );
    // E_angle of the returned crosses under the transitions the solver left in the graph.
    let mut kept = default_eq5(&g, &c);
    let (a, b) = (
        kept.vars.block("alpha").unwrap(),
        kept.vars.block("beta").unwrap(),
    );
    for (k, x) in crosses.iter().enumerate() {
        kept.vars.values[a.index(k as u32, 0) as usize] = x.alpha;
        kept.vars.values[b.index(k as u32, 0) as usize] = x.beta;
    }
    let expected = kept.energies();
    assert_eq!(report.energy.len(), expected.len());
    for (r, e) in report.energy.iter().zip(&expected) {
        assert_eq!(r.name, e.name);
        assert!(
            (r.energy - e.energy).abs() <= 1e-12 * e.energy.abs().max(1e-12),
            "{}: reported {} for a kept state of {}",
            r.name,
            r.energy,
            e.energy
        );
    }
}

#[test]
fn synthetic_cylinder_and_wave_have_no_singularity() {
    for kind in [SceneKind::Cylinder, SceneKind::Wave] {
        let scene = generate(&SceneParams::new(kind, 200, 200)).unwrap();
        let base = PixelGraph::new(&scene.mask);
        let c = bendfield::pipeline::inputs::constraints_from_theta(&base, &scene.theta);
        let keep = bendfield::pipeline::inputs::pixels_of_unconstrained(
            &base,
            &c.iter().map(|k| k.node).collect::<Vec<_>>(),
        );
        let mut g = PixelGraph::build(&scene.mask, Some(&keep), base.lattice);
        let c = bendfield::pipeline::inputs::constraints_from_theta(&g, &scene.theta);
        greedy(&mut g, &c);
        let s = singularities::find(&g);
        assert!(s.is_empty(), "{kind}: {s:?}");
    }
}

/// The wave scene's graph (patches without strokes dropped) and its exact stroke angles.
fn wave_graph() -> (PixelGraph, Vec<StrokeConstraint>) {
    let scene = generate(&SceneParams::new(SceneKind::Wave, 80, 64)).unwrap();
    let base = PixelGraph::new(&scene.mask);
    let c = bendfield::pipeline::inputs::constraints_from_theta(&base, &scene.theta);
    let keep = bendfield::pipeline::inputs::pixels_of_unconstrained(
        &base,
        &c.iter().map(|k| k.node).collect::<Vec<_>>(),
    );
    let graph = PixelGraph::build(&scene.mask, Some(&keep), base.lattice);
    let c = bendfield::pipeline::inputs::constraints_from_theta(&graph, &scene.theta);
    (graph, c)
}

/// E_smooth + E_strokes + w_beta E_beta built here from the terms, with the stroke term's
/// weight `w_strokes` and every constraint weight multiplied by `scale_w_i`.
fn model_from_terms(
    graph: &PixelGraph,
    c: &[StrokeConstraint],
    w_strokes: f64,
    scale_w_i: f64,
) -> Model {
    let mut vars = Variables::new(graph.n_nodes());
    let (a, b) = (vars.add_block("alpha", 1), vars.add_block("beta", 1));
    let scaled: Vec<StrokeConstraint> = c
        .iter()
        .map(|k| StrokeConstraint {
            weight: k.weight * scale_w_i,
            ..*k
        })
        .collect();
    let mut m = Model::new(vars);
    m.add_term(1.0, CrossSmooth::new(graph, a, b));
    m.add_term(w_strokes, AngleStrokes::new(a, b, &scaled));
    m.add_term(default_weight("beta"), SquaredNorm::new("beta", b));
    m
}

#[test]
fn greedy_solver_takes_its_weights_from_the_model() {
    let (graph, c) = wave_graph();
    // The pipeline with w_strokes = 2 ...
    let mut g_pipeline = graph.clone();
    let field = pipeline_field(&mut g_pipeline, &c, 2.0);
    let params = GreedyParams::default();
    // ... is the same field, bit for bit, as a model built here with stroke weight 2.
    let mut g_model = graph.clone();
    let (x_model, report) = greedy_miq::solve(
        &mut g_model,
        model_from_terms(&graph, &c, 2.0, 1.0),
        &params,
        Some(&unknown_pixels),
    )
    .unwrap();
    assert_eq!(g_model.transitions(), g_pipeline.transitions());
    assert_eq!(x_model, field.crosses);
    let strokes = report.energy.iter().find(|e| e.name == "strokes").unwrap();
    assert_eq!(strokes.weight, 2.0);
    // The weight moved into the w_i gives the same minimizer up to rounding (sqrt(2 w_i)
    // enters the assembled system instead of sqrt(w_i)), also without the caller's ordering.
    let mut g_moved = graph.clone();
    let (x_moved, _) = greedy_miq::solve(
        &mut g_moved,
        model_from_terms(&graph, &c, 1.0, 2.0),
        &params,
        None,
    )
    .unwrap();
    assert_eq!(g_moved.transitions(), g_pipeline.transitions());
    for (a, b) in x_moved.iter().zip(&field.crosses) {
        assert!(
            (a.alpha - b.alpha).abs() < 1e-9 && (a.beta - b.beta).abs() < 1e-9,
            "{a:?} vs {b:?}"
        );
    }
    // A different stroke weight is a different field: the weight is not ignored.
    let default = pipeline_field(&mut graph.clone(), &c, default_weight("angle_strokes"));
    assert_ne!(default.crosses, field.crosses);
}

/// A term over alpha that does not expose the cross-field structure.
struct AlphaPin;

impl Residual for AlphaPin {
    fn name(&self) -> &str {
        "alpha_pin"
    }
    fn n_elements(&self) -> usize {
        1
    }
    fn arity(&self) -> usize {
        1
    }
    fn n_residuals(&self) -> usize {
        1
    }
    fn variables(&self, _e: usize, out: &mut [u32]) {
        out[0] = 0;
    }
    fn eval<D: Scalar>(&self, _e: usize, x: &[D], r: &mut [D]) {
        r[0] = x[0];
    }
}

#[test]
fn greedy_solver_refuses_a_model_it_cannot_work_on() {
    let (graph, c) = wave_graph();
    let refusal = |model: Model| {
        let mut g = graph.clone();
        match greedy_miq::solve(&mut g, model, &GreedyParams::default(), None) {
            Ok(_) => panic!("accepted"),
            Err(e) => e.to_string(),
        }
    };
    // A term without the structure, named in the message.
    let mut m = model_from_terms(&graph, &c, 1.0, 1.0);
    m.add_residual(1.0, AlphaPin);
    let msg = refusal(m);
    assert!(
        msg.contains("\"alpha_pin\"") && msg.contains("cross_field"),
        "{msg}"
    );
    // No term coupling the nodes through transitions.
    let mut vars = Variables::new(graph.n_nodes());
    let (a, b) = (vars.add_block("alpha", 1), vars.add_block("beta", 1));
    let mut m = Model::new(vars);
    m.add_term(1.0, AngleStrokes::new(a, b, &c));
    let msg = refusal(m);
    assert!(msg.contains("transitions"), "{msg}");
    // Unknowns that are not cross angles.
    let mut vars = Variables::new(graph.n_nodes());
    let (a, b) = (vars.add_block("alpha", 1), vars.add_block("beta", 1));
    vars.add_block("u", 2);
    let mut m = Model::new(vars);
    m.add_term(1.0, CrossSmooth::new(&graph, a, b));
    let msg = refusal(m);
    assert!(msg.contains("\"u\""), "{msg}");
}

#[test]
fn intermediate_global_solves_rebuild_the_coupling_term() {
    // Global solves during the greedy phase (off by default) rebuild E_smooth in the model,
    // after which the solver gathers the terms for its local updates again.
    let (mut g, c) = wave_graph();
    let params = GreedyParams {
        global_cost_budget: 0.0,
        global_solve_fraction: 0.05,
        ..Default::default()
    };
    let model = default_eq5(&g, &c);
    let (_, report) = greedy_miq::solve(&mut g, model, &params, Some(&unknown_pixels)).unwrap();
    assert!(report.global_solves > 0, "{report:?}");
    assert!(singularities::find(&g).is_empty());
}
