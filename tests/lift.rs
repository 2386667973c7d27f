//! The local 3D lift (Sec. 5.3) with TRW-S labeling, hints and the convex default, on a
//! Rust-generated cylinder.

use bendfield::domain::PixelGraph;
use bendfield::lift::{lift, lift_with, normal, LiftOptions, NodeHint};
use bendfield::pipeline::cross_field;
use bendfield::pipeline::inputs;
use bendfield::synth::{generate, SceneKind, SceneParams};

fn angle(a: [f64; 3], b: [f64; 3]) -> f64 {
    let d = a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    let c = [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ];
    (c[0] * c[0] + c[1] * c[1] + c[2] * c[2])
        .sqrt()
        .atan2(d)
        .to_degrees()
}

#[test]
fn lift_orients_a_cylinder_with_and_without_hints() {
    let (scene, graph, field_u, field_v) = estimated_field(SceneKind::Cylinder, 200);
    let hints: Vec<NodeHint> = scene
        .hints
        .iter()
        .filter_map(|h| {
            graph
                .node_at(h.pixel[0] as usize, h.pixel[1] as usize)
                .map(|node| NodeHint { node, lean: h.lean })
        })
        .collect();
    assert!(!hints.is_empty());
    let mean_error = |hs: &[NodeHint], flip: bool| {
        let (uu, vv, _) = lift(&graph, &field_u, &field_v, hs).unwrap();
        let mut sum = 0.0;
        for (k, (a, b)) in uu.iter().zip(&vv).enumerate() {
            let mut n = normal(*a, *b);
            if flip {
                n = [-n[0], -n[1], n[2]];
            }
            let [col, row] = graph.pixel(k as u32);
            sum += angle(n, scene.normals[row as usize * scene.width + col as usize]);
        }
        sum / uu.len() as f64
    };
    let with_hints = mean_error(&hints, false);
    let convex_default = mean_error(&[], false);
    let flipped = mean_error(&[], true);
    // The local estimate is rough (the 3D BendField refines it) but oriented: the mirrored
    // interpretation is far worse.
    assert!(with_hints < 20.0, "with hints {with_hints}");
    assert!(convex_default < 20.0, "convex default {convex_default}");
    assert!(flipped > 45.0, "flipped {flipped}");
}

/// The estimated cross field of a Rust-generated scene (stroke constraints from its
/// exact angles, the default cross-field stage).
fn estimated_field(
    kind: SceneKind,
    size: usize,
) -> (
    bendfield::synth::SyntheticScene,
    PixelGraph,
    Vec<f64>,
    Vec<f64>,
) {
    let scene = generate(&SceneParams::new(kind, size, size)).unwrap();
    let base = PixelGraph::new(&scene.mask);
    let c = inputs::constraints_from_theta(&base, &scene.theta);
    let keep =
        inputs::pixels_of_unconstrained(&base, &c.iter().map(|k| k.node).collect::<Vec<_>>());
    let mut graph = PixelGraph::build(&scene.mask, Some(&keep), base.lattice);
    let c = inputs::constraints_from_theta(&graph, &scene.theta);
    let stage =
        bendfield::spec::default_params(bendfield::pipeline::run::Preset::Default).cross_field;
    let field = cross_field::cross_field(&mut graph, &c, &stage.settings, &stage.model).unwrap();
    (scene, graph, field.u, field.v)
}

/// The labeling's pairwise costs are symmetric under flipping every label, so without a
/// hint TRW-S has nothing to propagate unless the lift anchors each sign region: then its
/// labeling reaches its lower bound (a certified optimum, no scan-order seams).
#[test]
fn unhinted_labeling_is_a_certified_optimum() {
    for kind in [SceneKind::Cylinder, SceneKind::Wave, SceneKind::Arch] {
        let (_, graph, u, v) = estimated_field(kind, 160);
        let anchored = LiftOptions {
            anchor_sign_regions: true,
        };
        let (_, _, report) = lift_with(&graph, &u, &v, &[], &anchored).unwrap();
        let t = report.trws;
        let gap = t.energy - t.lower_bound;
        // Without the anchors the labeling stays above its bound (seams).
        let (_, _, plain) = lift(&graph, &u, &v, &[]).unwrap();
        let plain_gap = plain.trws.energy - plain.trws.lower_bound;
        eprintln!("{kind:?}: gap without anchors {plain_gap}");
        eprintln!(
            "{kind:?}: energy {} bound {} iterations {}",
            t.energy, t.lower_bound, t.iterations
        );
        assert!(
            gap <= 1e-9 * t.energy.abs().max(1.0),
            "{kind:?}: energy {} against lower bound {} after {} iterations",
            t.energy,
            t.lower_bound,
            t.iterations
        );
    }
}
