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
            ..Default::default()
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

/// The lift's silhouette directions point out of the mask: on a disc, along the radius at
/// the border, and nowhere deeper inside than the window.
#[test]
fn silhouette_directions_point_out_of_a_disc() {
    let (size, radius) = (61usize, 25.0f64);
    let centre = (size / 2) as f64;
    let inside: Vec<bool> = (0..size * size)
        .map(|p| {
            let (c, r) = ((p % size) as f64, (p / size) as f64);
            (c - centre).hypot(r - centre) <= radius
        })
        .collect();
    let mask = bendfield::domain::Mask::new(size, size, inside);
    let graph = PixelGraph::new(&mask);
    let outward = bendfield::lift::silhouette_outward(&graph, &mask, bendfield::lift::BORDER_BAND);
    let (mut border, mut cos_sum) = (0, 0.0);
    for (k, o) in outward.iter().enumerate() {
        let [c, r] = graph.pixel(k as u32);
        let (dx, dy) = (c as f64 - centre, centre - r as f64);
        let dist = dx.hypot(dy);
        if dist < radius - 5.0 {
            assert_eq!(*o, [0.0, 0.0], "pixel [{c}, {r}] is deep inside");
        } else if o != &[0.0, 0.0] {
            border += 1;
            let cos = (o[0] * dx + o[1] * dy) / dist;
            cos_sum += cos;
            // A 3 px disc window on a digital circle: within about 25 deg at every pixel.
            assert!(
                cos > 0.9,
                "pixel [{c}, {r}]: outward {o:?} against the radius ({dx}, {dy})"
            );
        }
    }
    assert!(border > 400, "{border} border nodes");
    let mean_cos = cos_sum / border as f64;
    assert!(mean_cos > 0.98, "mean cosine {mean_cos}");
}

/// The silhouette cost gives the unhinted labeling something to propagate: TRW-S ends
/// nearer its lower bound than without it, and the cylinder's lift stays oriented.
#[test]
fn silhouette_cost_breaks_the_labeling_ties() {
    let (scene, graph, u, v) = estimated_field(SceneKind::Cylinder, 160);
    let options = LiftOptions {
        outward: bendfield::lift::silhouette_outward(
            &graph,
            &scene.mask,
            bendfield::lift::BORDER_BAND,
        ),
        silhouette_cost: 0.2,
        ..Default::default()
    };
    let (uu, vv, report) = lift_with(&graph, &u, &v, &[], &options).unwrap();
    let (_, _, plain) = lift(&graph, &u, &v, &[]).unwrap();
    let gap = |r: &bendfield::lift::LiftReport| r.trws.energy - r.trws.lower_bound;
    eprintln!("gap with {} without {}", gap(&report), gap(&plain));
    assert!(
        gap(&report) < gap(&plain),
        "gap {} against {}",
        gap(&report),
        gap(&plain)
    );
    let mut sum = 0.0;
    for (k, (a, b)) in uu.iter().zip(&vv).enumerate() {
        let [col, row] = graph.pixel(k as u32);
        sum += angle(
            normal(*a, *b),
            scene.normals[row as usize * scene.width + col as usize],
        );
    }
    let mean = sum / uu.len() as f64;
    eprintln!("mean normal error {mean}");
    assert!(mean < 20.0, "mean normal error {mean}");
}

/// The contour weight of the silhouette cost: at the cylinder's sides (occluding contours,
/// the true normal in the image plane) both directions of the cross run along the border;
/// at its two ends (cuts along a circle, the rulings crossing the border) they do not.
#[test]
fn contour_weight_separates_silhouettes_from_cuts() {
    let (scene, graph, u, v) = estimated_field(SceneKind::Cylinder, 160);
    let outward = bendfield::lift::silhouette_outward(&graph, &scene.mask, 2);
    let (mut sides, mut ends) = (Vec::new(), Vec::new());
    for (k, o) in outward.iter().enumerate() {
        if o == &[0.0, 0.0] {
            continue;
        }
        let [c, r] = graph.pixel(k as u32);
        let n = scene.normals[r as usize * scene.width + c as usize];
        let w = bendfield::lift::contour_weight(
            [u[2 * k], u[2 * k + 1]],
            [v[2 * k], v[2 * k + 1]],
            *o,
            1.0,
        );
        if n[2] < 0.3 {
            sides.push(w);
        } else if n[2] > 0.6 {
            ends.push(w);
        }
    }
    let mean = |a: &[f64]| a.iter().sum::<f64>() / a.len() as f64;
    eprintln!(
        "sides {} nodes mean {}, ends {} nodes mean {}",
        sides.len(),
        mean(&sides),
        ends.len(),
        mean(&ends)
    );
    assert!(
        sides.len() > 50 && ends.len() > 50,
        "{} / {}",
        sides.len(),
        ends.len()
    );
    assert!(
        mean(&sides) > 0.6 && mean(&ends) < 0.3,
        "sides {} ends {}",
        mean(&sides),
        mean(&ends)
    );
}
