//! The pixel graph's hierarchy (issue 12): restriction and prolongation carry the
//! transitions. A smooth field comes back to second order, a singularity stays one
//! singularity of the same index on every level, a block that straddles a p != 0 edge
//! does not flip the prolongated field, strokes are restricted into the aggregate's chart,
//! and everything is deterministic.

mod common;

use bendfield::cross::singularities;
use bendfield::cross::transition::permute;
use bendfield::domain::hierarchy::Aggregation;
use bendfield::domain::{
    Coarsening, CrossStroke, CrossVector, Hierarchy, Lattice, Mask, PixelGraph, StrokeConstraint,
    Transition,
};
use common::Lcg;
use std::f64::consts::PI;

use common::disc;

/// A smooth free-length cross (u, v) at normalized coordinates (x, y) in [-1, 1]^2 (y up).
fn smooth_cross(x: f64, y: f64) -> ([f64; 2], [f64; 2]) {
    let a = 0.6 * (1.3 * x + 0.4).sin() + 0.5 * y * y;
    let b = a + 0.3 * x - 0.2 * y;
    let lu = 1.0 + 0.2 * x * y;
    let lv = 0.9 + 0.1 * x;
    ([lu * a.cos(), lu * a.sin()], [-lv * b.sin(), lv * b.cos()])
}

/// Random labels: node k's cross is stored as T_{s_k} of the smooth one and the edges
/// carry the consistent transitions p_ij = s_j - s_i (so no singularity). Returns the
/// labels and the stored (u, v).
fn scrambled_smooth(graph: &mut PixelGraph, seed: u64) -> (Vec<i32>, Vec<f64>, Vec<f64>) {
    let mut rng = Lcg(seed);
    let labels: Vec<i32> = (0..graph.n_nodes())
        .map(|_| (rng.next() * 4.0) as i32)
        .collect();
    scramble_with(graph, &labels)
}

fn scramble_with(graph: &mut PixelGraph, labels: &[i32]) -> (Vec<i32>, Vec<f64>, Vec<f64>) {
    let side = graph.width as f64;
    let c = (side - 1.0) / 2.0;
    let r = 0.45 * side;
    let (mut u, mut v) = (Vec::new(), Vec::new());
    for (k, &[col, row]) in graph.pixels().iter().enumerate() {
        let (x, y) = ((col as f64 - c) / r, (c - row as f64) / r);
        let (a, b) = smooth_cross(x, y);
        let (a, b) = permute(labels[k], a, b);
        u.extend(a);
        v.extend(b);
    }
    for (e, &[i, j]) in graph.edges().to_vec().iter().enumerate() {
        let p = labels[j as usize] - labels[i as usize];
        graph.set_transition(e as u32, Transition { p, fixed: true });
    }
    (labels.to_vec(), u, v)
}

fn err(a: &[f64], b: &[f64], k: usize) -> f64 {
    ((a[2 * k] - b[2 * k]).powi(2) + (a[2 * k + 1] - b[2 * k + 1]).powi(2)).sqrt()
}

/// Restriction then prolongation of the scrambled smooth field on a disc of `side` pixels:
/// (max error over the nodes whose bilinear stencil reads four full aggregates, RMS over
/// all nodes).
fn round_trip_error(side: usize) -> (f64, f64) {
    let mut graph = PixelGraph::new(&disc(side));
    let (_, u, v) = scrambled_smooth(&mut graph, 3);
    let h = Hierarchy::build(&graph, &[], Coarsening::levels(2));
    assert_eq!(h.n_levels(), 2);
    let agg = &h.aggregations[0];
    let (cu, cv) = agg.restrict::<2>(&u, &v);
    let (mut pu, mut pv) = (vec![0.0; u.len()], vec![0.0; v.len()]);
    agg.prolongate::<2>(&cu, &cv, &mut pu, &mut pv);
    let full = |c: u32| agg.members_of(c).len() == 4;
    let (mut max_inner, mut sum_sq) = (0.0f64, 0.0);
    for (k, s) in agg.stencils.iter().enumerate() {
        let e = err(&u, &pu, k).max(err(&v, &pv, k));
        sum_sq += e * e;
        if s.len == 4 && s.entries().all(|(c, _, _)| full(c)) {
            max_inner = max_inner.max(e);
        }
    }
    (max_inner, (sum_sq / graph.n_nodes() as f64).sqrt())
}

#[test]
fn a_smooth_field_comes_back_to_second_order() {
    let sides = [32, 64, 128];
    let errors: Vec<(f64, f64)> = sides.iter().map(|&s| round_trip_error(s)).collect();
    for (s, (inner, rms)) in sides.iter().zip(&errors) {
        eprintln!("side {s}: max error inside {inner:.3e}, RMS error over all nodes {rms:.3e}");
    }
    for w in errors.windows(2) {
        let ratio = w[0].0 / w[1].0;
        let ratio_rms = w[0].1 / w[1].1;
        eprintln!("2x resolution: inside error / {ratio:.2}, RMS / {ratio_rms:.2}");
        assert!(
            (3.5..4.5).contains(&ratio),
            "second order inside: the error drops by {ratio:.2}, not ~4"
        );
        // The one-pixel band along the boundary is first order (non-negative weights):
        // overall between first and second order.
        assert!(ratio_rms > 2.0, "RMS error drops by {ratio_rms:.2}");
    }
}

#[test]
fn the_round_trip_commutes_with_relabelling() {
    // The same field with two sets of labels: restriction then prolongation gives the
    // same crosses up to each node's own label, to rounding.
    let side = 40;
    let mut g1 = PixelGraph::new(&disc(side));
    let mut g2 = g1.clone();
    let zero = vec![0; g1.n_nodes()];
    let (_, u1, v1) = scramble_with(&mut g1, &zero);
    let (labels, u2, v2) = scrambled_smooth(&mut g2, 11);
    let round_trip = |g: &PixelGraph, u: &[f64], v: &[f64]| {
        let h = Hierarchy::build(g, &[], Coarsening::levels(3));
        let (cu, cv) = h.restrict_to::<2>(2, u, v);
        h.prolongate_from::<2>(2, &cu, &cv, u, v)
    };
    let (p1u, p1v) = round_trip(&g1, &u1, &v1);
    let (p2u, p2v) = round_trip(&g2, &u2, &v2);
    let mut worst = 0.0f64;
    for k in 0..g1.n_nodes() {
        let (a, b) = permute(
            labels[k],
            [p1u[2 * k], p1u[2 * k + 1]],
            [p1v[2 * k], p1v[2 * k + 1]],
        );
        for d in 0..2 {
            worst = worst
                .max((a[d] - p2u[2 * k + d]).abs())
                .max((b[d] - p2v[2 * k + d]).abs());
        }
    }
    assert!(
        worst < 1e-12,
        "labels changed the prolongated field: {worst:e}"
    );
}

/// A disc with a +1/4 singularity at (x0, y0) (image coordinates, rows down): alpha =
/// theta / 4 with a skew, random labels, transitions the best matchings (exact integers).
fn singular_field(side: usize, x0: f64, y0: f64, seed: u64) -> (PixelGraph, Vec<f64>, Vec<f64>) {
    let (graph, crosses) = common::quarter_singularity(&disc(side), x0, y0, seed);
    let (mut u, mut v) = (Vec::new(), Vec::new());
    for cr in &crosses {
        let [a, b] = cr.vectors();
        u.extend(a);
        v.extend(b);
    }
    (graph, u, v)
}

#[test]
fn a_singularity_stays_one_singularity_of_index_a_quarter_on_every_level() {
    let side = 48;
    // The singular cell's lower-left pixel at the four parities: inside a block, across a
    // vertical block boundary, across a horizontal one, and at a block corner.
    for (dc, dr) in [(0, 1), (1, 1), (0, 0), (1, 0)] {
        let (col, row) = (22 + dc, 24 + dr);
        let (graph, _, _) = singular_field(side, col as f64 + 0.5, row as f64 - 0.5, 5);
        let s0 = singularities::find(&graph);
        assert_eq!(s0.len(), 1, "the test field has one singularity: {s0:?}");
        assert_eq!((s0[0].col, s0[0].row), (col, row));
        let h = Hierarchy::build(&graph, &[], Coarsening::levels(4));
        assert_eq!(h.n_levels(), 4);
        for (l, level) in h.levels.iter().enumerate() {
            let s = singularities::find(&level.graph);
            assert_eq!(s.len(), 1, "cell ({col}, {row}), level {l}: {s:?}");
            assert_eq!(s[0].index, 0.25, "cell ({col}, {row}), level {l}");
            // It stays where it was, to a coarse cell.
            let scale = (1u32 << l) as f64;
            let (x, y) = (s[0].center[0] * scale, s[0].center[1] * scale);
            let (x0, y0) = (s0[0].center[0], s0[0].center[1]);
            assert!(
                (x - x0).abs() <= 3.0 * scale && (y - y0).abs() <= 3.0 * scale,
                "level {l}: at ({x}, {y}), was ({x0}, {y0})"
            );
        }
        let a = &h.aggregations[0];
        eprintln!(
            "singular cell ({col}, {row}): singular blocks {}, conflicting coarse edges {}, left out {}",
            a.n_singular_blocks, a.n_conflicting_edges, a.n_left_out
        );
        // Inside a block: the block is split. Across one block boundary: the two fine
        // edges between the blocks disagree. At a block corner: the cell's four edges
        // belong to four coarse edges, and the coarse cell is singular as it is.
        let expected = match (dc, dr) {
            (0, 1) => (1, 0),
            (1, 0) => (0, 0),
            _ => (0, 1),
        };
        assert_eq!((a.n_singular_blocks, a.n_conflicting_edges), expected);
    }
}

/// The q in 0..4 for which T_q (u_i, v_i) matches (u_j, v_j) best.
fn best_matching(u: &[f64], v: &[f64], i: usize, j: usize) -> i32 {
    let d = |a: &[f64], k: usize, b: &[f64], l: usize| {
        a[2 * k] * b[2 * l] + a[2 * k + 1] * b[2 * l + 1]
    };
    let scores = [
        d(u, i, u, j) + d(v, i, v, j),
        d(v, i, u, j) - d(u, i, v, j),
        -d(u, i, u, j) - d(v, i, v, j),
        -d(v, i, u, j) + d(u, i, v, j),
    ];
    (0..4)
        .max_by(|&a, &b| scores[a].total_cmp(&scores[b]))
        .unwrap() as i32
}

#[test]
fn a_block_across_a_cut_does_not_flip_the_prolongated_field() {
    // 8x8, labels 0 except pixel (3, 2): the edge (2, 2) -> (3, 2) inside block [1, 1]
    // carries p = 1 (and so do the other edges at (3, 2)).
    let mut graph = PixelGraph::new(&Mask::full(8, 8));
    let mut labels = vec![0; graph.n_nodes()];
    let (a, b) = (graph.node_at(2, 2).unwrap(), graph.node_at(3, 2).unwrap());
    labels[b as usize] = 1;
    let (_, u, v) = scramble_with(&mut graph, &labels);
    let e = graph
        .edges()
        .iter()
        .position(|&x| x == [a, b])
        .expect("edge (2, 2) -> (3, 2)") as u32;
    assert_eq!(graph.transition(e).p, 1);
    let h = Hierarchy::build(&graph, &[], Coarsening::levels(2));
    let agg = &h.aggregations[0];
    let coarse = h.levels[1].graph.node_at(1, 1).unwrap();
    assert!(agg.members_of(coarse).contains(&a) && agg.members_of(coarse).contains(&b));
    assert_eq!(
        (agg.rotation[b as usize] - agg.rotation[a as usize]).rem_euclid(4),
        3,
        "T_r (3, 2) is (3, 2) in the root's chart"
    );
    let (cu, cv) = agg.restrict::<2>(&u, &v);
    for prolongate in [
        Aggregation::prolongate::<2>,
        Aggregation::prolongate_constant::<2>,
    ] {
        let (mut pu, mut pv) = (vec![0.0; u.len()], vec![0.0; v.len()]);
        prolongate(agg, &cu, &cv, &mut pu, &mut pv);
        for (e, &[i, j]) in graph.edges().iter().enumerate() {
            let p = graph.transition(e as u32).p.rem_euclid(4);
            assert_eq!(
                best_matching(&pu, &pv, i as usize, j as usize),
                p,
                "edge {i} -> {j}: the prolongated crosses no longer match through p"
            );
        }
    }
    // Without the rotations the block's average mixes u at (2, 2) with v at (3, 2), and
    // the prolongated crosses match through 0 instead of 1: the flip this prevents.
    let members = agg.members_of(coarse);
    let mut mean = [0.0f64; 4];
    for &k in members {
        let k = k as usize;
        for (m, x) in [u[2 * k], u[2 * k + 1], v[2 * k], v[2 * k + 1]]
            .iter()
            .enumerate()
        {
            mean[m] += x / members.len() as f64;
        }
    }
    let (mut nu, mut nv) = (u.clone(), v.clone());
    for &k in [a, b].iter() {
        let k = k as usize;
        nu[2 * k..2 * k + 2].copy_from_slice(&mean[..2]);
        nv[2 * k..2 * k + 2].copy_from_slice(&mean[2..]);
    }
    assert_ne!(best_matching(&nu, &nv, a as usize, b as usize), 1);
}

#[test]
fn strokes_are_restricted_into_the_aggregate_chart_with_summed_weights() {
    // Two blocks side by side (4 x 2 pixels). Labels: 1 at (1, 0), else 0.
    let mut graph = PixelGraph::new(&Mask::full(4, 2));
    let node = |g: &PixelGraph, c, r| g.node_at(c, r).unwrap();
    let mut labels = vec![0; graph.n_nodes()];
    labels[node(&graph, 1, 0) as usize] = 1;
    scramble_with(&mut graph, &labels);
    let strokes = [
        // Block 0: the first stroked member (1, 0) is the root; (0, 1) has r = 1, so its
        // u is -V of the root's chart.
        StrokeConstraint {
            node: node(&graph, 1, 0),
            theta: 0.3,
            weight: 2.0,
        },
        StrokeConstraint {
            node: node(&graph, 0, 1),
            theta: 1.2,
            weight: 1.0,
        },
        // Block 1: two strokes on U, weights summed, direction averaged with the weights.
        StrokeConstraint {
            node: node(&graph, 2, 0),
            theta: 0.1,
            weight: 1.0,
        },
        StrokeConstraint {
            node: node(&graph, 3, 1),
            theta: 0.5,
            weight: 3.0,
        },
    ];
    let h = Hierarchy::build(&graph, &strokes, Coarsening::levels(2));
    let agg = &h.aggregations[0];
    assert_eq!(agg.members_of(0)[0], node(&graph, 1, 0), "a stroked root");
    assert_eq!(agg.rotation[node(&graph, 0, 1) as usize].rem_euclid(4), 1);
    let coarse = &h.levels[1].strokes;
    assert_eq!(coarse.len(), 3, "{coarse:?}");
    let same_angle = |a: f64, b: f64| ((a - b + PI).rem_euclid(2.0 * PI) - PI).abs() < 1e-12;
    assert_eq!(
        (coarse[0].node, coarse[0].vector, coarse[0].weight),
        (0, CrossVector::U, 2.0)
    );
    assert!(same_angle(coarse[0].theta, 0.3));
    assert_eq!(
        (coarse[1].node, coarse[1].vector, coarse[1].weight),
        (0, CrossVector::V, 1.0)
    );
    assert!(
        same_angle(coarse[1].theta, 1.2 + PI),
        "u = -V: {}",
        coarse[1].theta
    );
    assert_eq!(
        (coarse[2].node, coarse[2].vector, coarse[2].weight),
        (1, CrossVector::U, 4.0)
    );
    let avg = (0.1f64.sin() + 3.0 * 0.5f64.sin()).atan2(0.1f64.cos() + 3.0 * 0.5f64.cos());
    assert!(same_angle(coarse[2].theta, avg));
    assert_eq!(h.levels[1].strokes_on(CrossVector::U).len(), 2);

    // Where the members' strokes agree the restriction is exact: for any coarse cross and
    // its piecewise constant prolongation, E_strokes is the same on both levels.
    let energy = |strokes: &[CrossStroke], u: &[f64], v: &[f64]| -> f64 {
        strokes
            .iter()
            .map(|s| {
                let x = if s.vector == CrossVector::U { u } else { v };
                let k = 2 * s.node as usize;
                s.weight * ((x[k] - s.theta.cos()).powi(2) + (x[k + 1] - s.theta.sin()).powi(2))
            })
            .sum()
    };
    let agreeing: Vec<CrossStroke> = h.levels[0]
        .strokes
        .iter()
        .map(|s| CrossStroke {
            theta: if s.node == node(&graph, 3, 1) {
                0.1
            } else {
                s.theta
            },
            ..*s
        })
        .collect();
    let coarse_strokes = agg.restrict_strokes(&agreeing);
    let (cu, cv) = ([0.3, -0.8, 1.1, 0.2], [0.5, 0.9, -0.4, 0.7]);
    let (mut fu, mut fv) = (vec![0.0; 16], vec![0.0; 16]);
    agg.prolongate_constant::<2>(&cu, &cv, &mut fu, &mut fv);
    let (ef, ec) = (
        energy(&agreeing, &fu, &fv),
        energy(&coarse_strokes, &cu, &cv),
    );
    assert!((ef - ec).abs() < 1e-12, "fine {ef}, coarse {ec}");
}

#[test]
fn coarse_edges_exist_only_where_fine_edges_join_the_aggregates() {
    // A discontinuity stroke (excluded column 3) splits an 8 x 4 mask: no coarse edge
    // may join coarse columns 1 and 2, and the two halves stay two patches.
    let mask = Mask::full(8, 4);
    let excluded: Vec<bool> = (0..32).map(|p| p % 8 == 3).collect();
    let graph = PixelGraph::build(&mask, Some(&excluded), Lattice::default());
    assert_eq!(graph.n_components(), 2);
    let h = Hierarchy::build(&graph, &[], Coarsening::levels(2));
    let coarse = &h.levels[1].graph;
    assert_eq!(coarse.n_nodes(), 8);
    assert_eq!(coarse.n_components(), 2);
    assert_eq!(coarse.lattice.a1, [2.0, 0.0]);
    for &[i, j] in coarse.edges() {
        let (a, b) = (coarse.pixel(i), coarse.pixel(j));
        assert!(
            !(a[0] == 1 && b[0] == 2),
            "edge across the stroke: {a:?} -> {b:?}"
        );
    }
}

#[test]
fn a_singular_block_leaves_out_the_node_that_closes_the_loop() {
    // The singularity inside block [11, 12] of a 48-pixel disc: three members, and the
    // fourth node is still prolongated (like a member), so no node is unreached.
    let (graph, u, v) = singular_field(48, 22.5, 24.5, 5);
    let h = Hierarchy::build(&graph, &[], Coarsening::levels(2));
    let agg = &h.aggregations[0];
    let c = h.levels[1].graph.node_at(11, 12).unwrap();
    assert_eq!(agg.members_of(c).len(), 3);
    assert_eq!(agg.n_left_out, 1);
    assert_eq!(agg.n_unreached, 0);
    let (cu, cv) = agg.restrict::<2>(&u, &v);
    let (mut pu, mut pv) = (vec![f64::NAN; u.len()], vec![f64::NAN; v.len()]);
    agg.prolongate::<2>(&cu, &cv, &mut pu, &mut pv);
    assert!(pu.iter().chain(&pv).all(|x| x.is_finite()));
    // Away from the singular cell the prolongated crosses still match through p.
    let sing = singularities::find(&graph)[0];
    let mut bad_far = 0;
    for (e, &[i, j]) in graph.edges().iter().enumerate() {
        let [ci, ri] = graph.pixel(i);
        let near =
            (ci as f64 - sing.center[0]).abs() < 4.0 && (ri as f64 - sing.center[1]).abs() < 4.0;
        let p = graph.transition(e as u32).p.rem_euclid(4);
        if !near && best_matching(&pu, &pv, i as usize, j as usize) != p {
            bad_far += 1;
        }
    }
    assert_eq!(bad_far, 0);
}

#[test]
fn the_hierarchy_is_deterministic() {
    let (graph, u, v) = singular_field(40, 19.5, 20.5, 9);
    let strokes: Vec<StrokeConstraint> = (0..graph.n_nodes() as u32)
        .step_by(37)
        .map(|k| StrokeConstraint {
            node: k,
            theta: 0.01 * k as f64,
            weight: 1.0 + (k % 3) as f64,
        })
        .collect();
    let run = || {
        let h = Hierarchy::build(
            &graph,
            &strokes,
            Coarsening {
                max_levels: 10,
                min_nodes: 16,
            },
        );
        let last = h.n_levels() - 1;
        let (cu, cv) = h.restrict_to::<2>(last, &u, &v);
        let (pu, pv) = h.prolongate_from::<2>(last, &cu, &cv, &u, &v);
        let transitions: Vec<Vec<i32>> = h.levels.iter().map(|l| l.graph.transitions()).collect();
        let strokes: Vec<Vec<(u32, u64, u64, CrossVector)>> = h
            .levels
            .iter()
            .map(|l| {
                l.strokes
                    .iter()
                    .map(|s| (s.node, s.theta.to_bits(), s.weight.to_bits(), s.vector))
                    .collect()
            })
            .collect();
        let bits = |x: &[f64]| x.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        (
            h.aggregations.clone(),
            transitions,
            strokes,
            bits(&cu),
            bits(&cv),
            bits(&pu),
            bits(&pv),
        )
    };
    let first = run();
    assert!(first.0.len() >= 2, "at least three levels");
    assert_eq!(first, run());
}

/// The bend2d stage's record in `dir`/run.json: (iterations, total energy after, the coarse
/// levels' records).
fn bend2d_record(dir: &std::path::Path) -> (u64, f64, Vec<serde_json::Value>) {
    let run: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("run.json")).unwrap()).unwrap();
    let stage = run["stages"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["name"] == "bend2d")
        .expect("a bend2d stage")
        .clone();
    let energy = stage["energy_after"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t["energy"].as_f64().unwrap())
        .sum();
    let levels = stage
        .get("coarse_levels")
        .and_then(|l| l.as_array().cloned())
        .unwrap_or_default();
    (stage["iterations"].as_u64().unwrap(), energy, levels)
}

#[test]
fn a_coarse_to_fine_bend2d_ends_within_a_thousandth_of_the_single_level_energy() {
    let dir = common::tmp("hierarchy", "c2f");
    common::synth("arch", "200x200", &dir.join("scene"));
    let run = |name: &str, levels: u64| {
        let out = dir.join(name);
        common::ok(
            common::bin()
                .args(["run", "--sketch"])
                .arg(dir.join("scene/sketch.png"))
                .arg("--mask")
                .arg(dir.join("scene/mask.png"))
                .args(["--stop-after", "bend2d", "-q", "--set"])
                .arg(format!("bend2d.solver.coarse_levels={levels}"))
                .arg("--out")
                .arg(&out)
                .output()
                .unwrap(),
        );
        bend2d_record(&out)
    };
    let (iters1, e1, none) = run("single", 0);
    let (iters2, e2, levels) = run("c2f", 2);
    assert!(none.is_empty(), "no coarse level by default");
    eprintln!("single level: {iters1} iterations, E {e1:.6}; coarse-to-fine: {iters2}, E {e2:.6}");
    assert_eq!(levels.len(), 2, "{levels:?}");
    assert_eq!(levels[0]["level"], 2, "coarsest first");
    assert!(
        levels[0]["nodes"].as_u64() < levels[1]["nodes"].as_u64(),
        "{levels:?}"
    );
    assert!(
        e2 <= e1 * 1.001,
        "coarse-to-fine ends at {e2}, single level {e1}"
    );
    assert!(
        iters2 <= iters1,
        "{iters2} full-resolution iterations, single level {iters1}"
    );
}

#[test]
fn degenerate_graphs_coarsen_without_panicking() {
    let skewed = Lattice::skewed([1.0, 0.0], [0.5, 1.0]).unwrap();
    let cases = [
        PixelGraph::new(&Mask::new(0, 0, vec![])),
        PixelGraph::new(&Mask::full(1, 1)),
        PixelGraph::new(&Mask::full(7, 1)),
        PixelGraph::new(&Mask::from_ascii("#.#\n.#.\n#.#\n")),
        PixelGraph::build(&Mask::full(5, 3), None, skewed),
    ];
    for g in &cases {
        let strokes: Vec<StrokeConstraint> = (0..g.n_nodes() as u32)
            .map(|node| StrokeConstraint {
                node,
                theta: 0.2,
                weight: 1.0,
            })
            .collect();
        let h = Hierarchy::build(g, &strokes, Coarsening::levels(6));
        let (u, v) = (vec![1.0; 2 * g.n_nodes()], vec![0.5; 2 * g.n_nodes()]);
        for l in 0..h.n_levels() {
            let (cu, cv) = h.restrict_to::<2>(l, &u, &v);
            let (pu, pv) = h.prolongate_from::<2>(l, &cu, &cv, &u, &v);
            assert_eq!((pu.len(), pv.len()), (u.len(), v.len()));
            // A constant field with transitions 0 comes back exactly.
            assert!(pu
                .iter()
                .chain(&pv)
                .zip(u.iter().chain(&v))
                .all(|(a, b)| (a - b).abs() < 1e-12));
        }
        for w in h.levels.windows(2) {
            assert!(w[1].graph.n_nodes() < w[0].graph.n_nodes());
            assert_eq!(
                w[1].graph.lattice.a2,
                w[0].graph.lattice.a2.map(|x| 2.0 * x)
            );
        }
    }
    // The diagonal pixels of a block are two pieces: one aggregate, the other node left out
    // and prolongated from a neighbour, or kept where nothing reaches it.
    let g = &cases[3];
    let h = Hierarchy::build(g, &[], Coarsening::levels(2));
    let a = &h.aggregations[0];
    assert_eq!(a.n_left_out + a.members.len(), g.n_nodes());
    assert!(a.n_left_out > 0);
}
