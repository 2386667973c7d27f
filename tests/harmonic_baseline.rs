//! The harmonic vector-field baseline on Rust-generated inputs.

use bendfield::domain::{Mask, PixelGraph};
use bendfield::pipeline::{harmonic_vector_field, HarmonicParams};
use bendfield::solvers::LinearMethod;
use bendfield::synth::{generate, SceneKind, SceneParams};
use bendfield::terms::vector_strokes::StrokeConstraint;

#[test]
fn constant_constraints_give_the_constant_field() {
    let graph = PixelGraph::new(&Mask::full(40, 30));
    let c: Vec<StrokeConstraint> = (0..graph.n_nodes() as u32)
        .step_by(37)
        .map(|n| StrokeConstraint {
            node: n,
            theta: 0.7,
            weight: 1.0,
        })
        .collect();
    // Exact with the direct solver...
    let exact = HarmonicParams {
        linear: LinearMethod::Cholesky,
        ..Default::default()
    };
    let r = harmonic_vector_field(&graph, &c, &exact).unwrap();
    for u in r.u.chunks(2) {
        assert!((u[0] - 0.7f64.cos()).abs() < 1e-9 && (u[1] - 0.7f64.sin()).abs() < 1e-9);
    }
    assert!(r.record.energy_after.iter().all(|e| e.energy < 1e-16));
    // ... and to the CG tolerance with the default AMG-preconditioned solver.
    let r = harmonic_vector_field(&graph, &c, &HarmonicParams::default()).unwrap();
    for u in r.u.chunks(2) {
        assert!((u[0] - 0.7f64.cos()).abs() < 1e-6 && (u[1] - 0.7f64.sin()).abs() < 1e-6);
    }
}

#[test]
fn a_strip_interpolates_linearly_between_strongly_weighted_ends() {
    // 1 x 11 strip, u = (1, 0) at the left end and (0, 1) at the right end.
    let graph = PixelGraph::new(&Mask::full(11, 1));
    let c = [
        StrokeConstraint {
            node: 0,
            theta: 0.0,
            weight: 1e8,
        },
        StrokeConstraint {
            node: 10,
            theta: std::f64::consts::FRAC_PI_2,
            weight: 1e8,
        },
    ];
    let r = harmonic_vector_field(&graph, &c, &HarmonicParams::default()).unwrap();
    for k in 0..11 {
        let t = k as f64 / 10.0;
        assert!(
            (r.u[2 * k] - (1.0 - t)).abs() < 1e-6 && (r.u[2 * k + 1] - t).abs() < 1e-6,
            "{k}"
        );
    }
}

#[test]
fn cholesky_and_pcg_agree_on_a_synthetic_wave() {
    let scene = generate(&SceneParams::new(SceneKind::Wave, 96, 80)).unwrap();
    let graph = PixelGraph::new(&scene.mask);
    let c = bendfield::pipeline::inputs::constraints_from_theta(&graph, &scene.theta);
    assert!(c.len() > 100);
    let a = harmonic_vector_field(&graph, &c, &HarmonicParams::default()).unwrap();
    let p = HarmonicParams {
        linear: LinearMethod::Pcg {
            tol: 1e-12,
            max_iters: 20_000,
        },
        ..Default::default()
    };
    let b = harmonic_vector_field(&graph, &c, &p).unwrap();
    let worst =
        a.u.iter()
            .zip(&b.u)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max);
    assert!(worst < 1e-7, "{worst}");
    // The stroke term decreased from its value at u = 0 (= number of constraints).
    let before: f64 = a.record.energy_before.iter().map(|e| e.energy).sum();
    let after: f64 = a.record.energy_after.iter().map(|e| e.energy).sum();
    assert!(
        (before - c.len() as f64).abs() < 1e-9 && after < 0.5 * before,
        "{before} -> {after}"
    );
}
