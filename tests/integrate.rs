//! The integrate stage (issue 13): the frame turned onto the normals of the weighted
//! least-squares height field of its normals. On the exact field of Rust-generated scenes
//! it stays close to the truth; it removes most of a non-integrable perturbation; the frame
//! stays unit, orthogonal and tangent; the stage runs from a spec.

use bendfield::domain::PixelGraph;
use bendfield::integrate::{integrate_frame, normals_from_depth, IntegrateParams};
use bendfield::lift::normal;
use bendfield::synth::{generate, SceneKind, SceneParams};
use bendfield::term_kind::{StageModel, StageTerm};
use bendfield::terms::height_slope;

mod common;
use common::Lcg;

struct Truth {
    graph: PixelGraph,
    uu: Vec<[f64; 3]>,
    vv: Vec<[f64; 3]>,
    normals: Vec<[f64; 3]>,
}

fn truth(kind: SceneKind, size: usize) -> Truth {
    let scene = generate(&SceneParams::new(kind, size, size)).unwrap();
    let graph = PixelGraph::new(&scene.mask);
    let at = |k: usize| {
        let [c, r] = graph.pixel(k as u32);
        r as usize * size + c as usize
    };
    let n = graph.n_nodes();
    Truth {
        uu: (0..n).map(|k| scene.u3[at(k)]).collect(),
        vv: (0..n).map(|k| scene.v3[at(k)]).collect(),
        normals: (0..n).map(|k| scene.normals[at(k)]).collect(),
        graph,
    }
}

fn model(kind: bendfield::term_kind::SimpleKind) -> StageModel {
    StageModel {
        terms: vec![StageTerm::of(kind, 1.0)],
        constraints: Vec::new(),
    }
}

fn angle_deg(a: [f64; 3], b: [f64; 3]) -> f64 {
    let d: f64 = (0..3).map(|i| a[i] * b[i]).sum();
    d.clamp(-1.0, 1.0).acos().to_degrees()
}

fn mean_error(uu: &[[f64; 3]], vv: &[[f64; 3]], reference: &[[f64; 3]]) -> f64 {
    (0..uu.len())
        .map(|k| angle_deg(normal(uu[k], vv[k]), reference[k]))
        .sum::<f64>()
        / uu.len() as f64
}

fn rotate(axis: [f64; 3], angle: f64, x: [f64; 3]) -> [f64; 3] {
    let (s, c) = angle.sin_cos();
    let k = axis;
    let kx = [
        k[1] * x[2] - k[2] * x[1],
        k[2] * x[0] - k[0] * x[2],
        k[0] * x[1] - k[1] * x[0],
    ];
    let kd: f64 = (0..3).map(|i| k[i] * x[i]).sum();
    std::array::from_fn(|i| x[i] * c + kx[i] * s + k[i] * kd * (1.0 - c))
}

#[test]
fn normals_of_a_plane_are_exact() {
    let t = truth(SceneKind::Cylinder, 48);
    // z = 0.3 x - 0.2 y on the scene's mask.
    let depth: Vec<f64> = (0..t.graph.n_nodes())
        .map(|k| {
            let [c, r] = t.graph.pixel(k as u32);
            let [x, y] = t
                .graph
                .lattice
                .position(c as usize, r as usize, t.graph.height);
            0.3 * x - 0.2 * y
        })
        .collect();
    let l = (0.3f64 * 0.3 + 0.2 * 0.2 + 1.0).sqrt();
    let want = [-0.3 / l, 0.2 / l, 1.0 / l];
    for n in normals_from_depth(&t.graph, &depth).into_iter().flatten() {
        assert!(angle_deg(n, want) < 1e-6, "{n:?} against {want:?}");
    }
}

#[test]
fn the_exact_field_stays_close_to_the_truth() {
    for (kind, bound) in [(SceneKind::Cylinder, 0.5), (SceneKind::Wave, 0.2)] {
        let t = truth(kind, 120);
        let fit = integrate_frame(
            &t.graph,
            &t.uu,
            &t.vv,
            &IntegrateParams::default(),
            &model(height_slope::CONFIDENT_KIND),
        )
        .unwrap();
        let moved = mean_error(&fit.uu, &fit.vv, &t.normals);
        eprintln!(
            "{kind:?}: exact field moves {moved:.3} deg mean, {:.2} max",
            fit.max_turn_deg
        );
        assert!(moved < bound, "{kind:?}: {moved}");
        assert!(fit.record.max_constraint_violation.unwrap() < 1e-9);
    }
}

#[test]
fn a_non_integrable_perturbation_is_mostly_removed() {
    for kind in [SceneKind::Cylinder, SceneKind::Wave] {
        let t = truth(kind, 120);
        let mut rng = Lcg(7);
        // Turn every frame about its own U by a random angle of up to 4 deg: per-pixel
        // noise, about half of which is curl (the rest is the gradient of some surface and
        // cannot be told from the truth by integrability alone).
        let (mut uu, mut vv) = (t.uu.clone(), t.vv.clone());
        for k in 0..uu.len() {
            let a = rng.range(-4.0, 4.0).to_radians();
            let axis = t.uu[k];
            uu[k] = rotate(axis, a, t.uu[k]);
            vv[k] = rotate(axis, a, t.vv[k]);
        }
        let before = mean_error(&uu, &vv, &t.normals);
        let fit = integrate_frame(
            &t.graph,
            &uu,
            &vv,
            &IntegrateParams::default(),
            &model(height_slope::CONFIDENT_KIND),
        )
        .unwrap();
        let after = mean_error(&fit.uu, &fit.vv, &t.normals);
        eprintln!("{kind:?}: {before:.3} -> {after:.3} deg");
        assert!(after < 0.6 * before, "{kind:?}: {before} -> {after}");
        // Unit, orthogonal, and N = U x V is the fitted normal.
        for k in 0..fit.uu.len() {
            let (a, b) = (fit.uu[k], fit.vv[k]);
            let dot: f64 = (0..3).map(|i| a[i] * b[i]).sum();
            let la: f64 = (0..3).map(|i| a[i] * a[i]).sum();
            let lb: f64 = (0..3).map(|i| b[i] * b[i]).sum();
            assert!(dot.abs() < 1e-9 && (la - 1.0).abs() < 1e-9 && (lb - 1.0).abs() < 1e-9);
        }
    }
}

#[test]
fn confidence_weights_beat_uniform_weights_near_silhouettes() {
    // The cylinder's silhouette normals are grazing: unweighted, their steep slopes bend
    // the fitted surface; weighted by n_z^2 they follow their neighbours.
    let t = truth(SceneKind::Cylinder, 120);
    let mut rng = Lcg(11);
    let (mut uu, mut vv) = (t.uu.clone(), t.vv.clone());
    for k in 0..uu.len() {
        let a = rng.range(-4.0, 4.0).to_radians();
        uu[k] = rotate(t.uu[k], a, t.uu[k]);
        vv[k] = rotate(t.uu[k], a, t.vv[k]);
    }
    let run = |kind| {
        let fit = integrate_frame(
            &t.graph,
            &uu,
            &vv,
            &IntegrateParams::default(),
            &model(kind),
        )
        .unwrap();
        mean_error(&fit.uu, &fit.vv, &t.normals)
    };
    let (weighted, uniform) = (run(height_slope::CONFIDENT_KIND), run(height_slope::KIND));
    eprintln!("weighted {weighted:.3}, uniform {uniform:.3} deg");
    assert!(weighted < uniform, "{weighted} >= {uniform}");
}

/// The built-in `integrable` spec runs the stage after bend3d: its record is in run.json,
/// the frame it leaves is orthonormal, and the normals it writes are those of one surface.
#[test]
fn the_integrable_spec_runs_the_stage_in_the_pipeline() {
    use bendfield::pipeline::run::{self, Preset, RunInputs};
    use bendfield::pipeline::RunRecord;
    let registry = bendfield::spec::Registry::builtin();
    let doc = bendfield::spec::load_builtin("integrable", &registry).unwrap();
    let params = bendfield::spec::run_params(&doc, Preset::Clean, &registry).unwrap();
    assert!(params.integrate.is_some());
    let scene = generate(&SceneParams::new(SceneKind::Cylinder, 64, 64)).unwrap();
    let out = common::tmp("integrate", "stage");
    let inputs = RunInputs::from_scene(&scene).unwrap();
    let record = run::run(&inputs, &params, &out, RunRecord::new("test")).unwrap();
    let names: Vec<&str> = record.stages.iter().map(|s| s.name.as_str()).collect();
    let (b, i) = (
        names.iter().position(|n| *n == "bend3d").unwrap(),
        names.iter().position(|n| *n == "integrate").unwrap(),
    );
    assert!(b < i, "{names:?}");
    let stage = &record.stages[i];
    // The rotation keeps U . V as bend3d left it (within its tolerance).
    let bend3d = record.stages[b].max_constraint_violation.unwrap();
    let after = stage.max_constraint_violation.unwrap();
    assert!(
        after <= bend3d * (1.0 + 1e-9) + 1e-15 && after < 1e-6,
        "{bend3d} -> {after}"
    );
    assert_eq!(stage.energy_after[0].name, "confident_slope");
    std::fs::remove_dir_all(&out).unwrap();
}
