//! Coarse-to-fine greedy cross field (issue 12, `cross_field.solver.coarse_levels`): the
//! coarse levels' strokes, the start they give the pixel graph, and the result against the
//! single-level greedy solver on Rust-generated scenes.

use bendfield::cross::{singularities, Cross};
use bendfield::domain::hierarchy::{Coarsening, Hierarchy};
use bendfield::domain::{Mask, PixelGraph, Transition};
use bendfield::pipeline::cross_field::{self, restrict_angle_strokes};
use bendfield::pipeline::params::StagePlan;
use bendfield::pipeline::run::Preset;
use bendfield::solvers::greedy_miq::GreedyParams;
use bendfield::terms::vector_strokes::StrokeConstraint;
use std::f64::consts::PI;

mod common;
use common::{run_stage, total_energy};

/// The default spec's cross_field stage with `coarse_levels` coarse levels.
fn stage(coarse_levels: usize) -> StagePlan<GreedyParams> {
    let mut stage = bendfield::spec::default_params(Preset::Default).cross_field;
    stage.settings.coarse_levels = coarse_levels;
    stage
}

#[test]
fn coarse_strokes_keep_one_members_angles_and_the_aggregates_weight() {
    // Two pixels of one 2x2 block carry strokes of one line drawn in opposite senses
    // (theta and theta + pi): a mean of the two would point nowhere.
    let graph = PixelGraph::new(&Mask::full(4, 2));
    let node = |c: usize, r: usize| graph.node_at(c, r).unwrap();
    let fine = vec![
        StrokeConstraint {
            node: node(0, 0),
            theta: 0.3,
            weight: 1.0,
        },
        StrokeConstraint {
            node: node(1, 1),
            theta: 0.3 + PI,
            weight: 2.0,
        },
        StrokeConstraint {
            node: node(3, 0),
            theta: -1.0,
            weight: 0.5,
        },
    ];
    let h = Hierarchy::build(&graph, &[], Coarsening::levels(2));
    let agg = &h.aggregations[0];
    let coarse = restrict_angle_strokes(agg, &fine);
    assert_eq!(coarse.len(), 2, "{coarse:?}");
    let total: f64 = coarse.iter().map(|c| c.weight).sum();
    assert!(
        (total - 3.5).abs() < 1e-12,
        "the weights sum to the fine ones: {total}"
    );
    for c in &coarse {
        let members = agg.members_of(c.node);
        let from = fine
            .iter()
            .find(|f| members.contains(&f.node) && f.theta == c.theta)
            .unwrap_or_else(|| panic!("{c:?} keeps no member's angle"));
        assert!(from.theta == 0.3 || from.theta == -1.0, "{c:?}");
    }
}

/// Constraints sampled from a +1/4 singularity at the centre of a disc, everywhere but a
/// ring-shaped gap around it (so the solver must place the singularity itself).
fn singular_scene(side: usize) -> (PixelGraph, Vec<StrokeConstraint>) {
    let mask = common::disc(side);
    let c0 = (side as f64 - 1.0) / 2.0;
    let (graph, crosses) = common::quarter_singularity(&mask, c0 + 0.5, c0 + 0.5, 7);
    let mut fresh = PixelGraph::new(&mask);
    for e in 0..fresh.n_edges() as u32 {
        fresh.set_transition(e, Transition { p: 0, fixed: false });
    }
    let constraints = graph
        .pixels()
        .iter()
        .zip(&crosses)
        .enumerate()
        .filter(|(_, (&[col, row], _))| {
            let (x, y) = (col as f64 - c0, row as f64 - c0);
            let r = (x * x + y * y).sqrt();
            r > 0.25 * side as f64 && (col + row) % 3 == 0
        })
        .map(
            |(k, (_, c)): (usize, (&[u32; 2], &Cross))| StrokeConstraint {
                node: k as u32,
                theta: c.phi(0),
                weight: 1.0,
            },
        )
        .collect();
    (fresh, constraints)
}

#[test]
fn a_singularity_of_the_strokes_is_kept_by_the_coarse_levels() {
    let side = 48;
    let (graph, c) = singular_scene(side);
    let centre = (side as f64 - 1.0) / 2.0;
    for levels in [0, 1, 2, 3] {
        let mut g = graph.clone();
        let s = stage(levels);
        let field = cross_field::cross_field(&mut g, &c, &s.settings, &s.model).unwrap();
        let found = singularities::find(&g);
        assert_eq!(found.len(), 1, "levels {levels}: {found:?}");
        assert_eq!(found[0].index, 0.25, "levels {levels}: {found:?}");
        // Inside the unconstrained disc, give or take one cell of the coarsest level.
        let [x, y] = found[0].center;
        let r = ((x - centre).powi(2) + (y - centre).powi(2)).sqrt();
        let gap = 0.25 * side as f64 + (1 << levels) as f64;
        assert!(
            r <= gap,
            "levels {levels}: the singularity at {:?}, {r:.1} px from the centre",
            found[0].center
        );
        assert_eq!(field.record.coarse_levels.len(), levels);
    }
}

#[test]
fn coarse_levels_decide_the_transitions_of_generated_sketches() {
    for kind in ["cylinder", "wave", "arch"] {
        let dir = common::tmp("coarse_cross", kind);
        common::synth(kind, "160x160", &dir);
        let single = dir.join("single");
        let coarse = dir.join("coarse");
        let args = ["--preset", "clean", "--stop-after", "cross_field"];
        common::run_scene(&dir, &single, &args);
        let mut with = args.to_vec();
        with.extend(["--set", "cross_field.solver.coarse_levels=3"]);
        common::run_scene(&dir, &coarse, &with);
        let (a, b) = (
            run_stage(&single, "cross_field"),
            run_stage(&coarse, "cross_field"),
        );
        let levels = b["coarse_levels"].as_array().unwrap();
        assert_eq!(levels.len(), 3, "{kind}: {levels:?}");
        let nodes: Vec<u64> = levels
            .iter()
            .map(|l| l["nodes"].as_u64().unwrap())
            .collect();
        assert!(
            nodes.windows(2).all(|w| w[0] < w[1]),
            "{kind}: coarsest first {nodes:?}"
        );
        assert!(
            a.get("coarse_levels").is_none(),
            "{kind}: a single level records none"
        );
        // The coarse levels fix every transition: the pixel graph activates none.
        assert_eq!(
            b["iterations"].as_u64(),
            Some(0),
            "{kind}: greedy activations at full resolution"
        );
        assert!(
            a["iterations"].as_u64().unwrap() > 1000,
            "{kind}: the single level activates"
        );
        let singular = |out: &std::path::Path| -> usize {
            let run: serde_json::Value =
                serde_json::from_str(&std::fs::read_to_string(out.join("run.json")).unwrap())
                    .unwrap();
            run["singularities"].as_array().unwrap().len()
        };
        assert_eq!(
            singular(&coarse),
            singular(&single),
            "{kind}: singularities"
        );
        assert!(total_energy(&b["energy_after"]).is_finite());
    }
}

#[test]
fn a_coarse_level_with_a_patch_without_strokes_is_not_used() {
    // A one-pixel patch A at (0, 0) and a 5x5 patch B below-right of it, whose only stroke
    // is at (1, 1): the 2x2 block of both keeps A's piece as its aggregate (its first pixel
    // with a stroke) and leaves (1, 1) out, so on level 1 patch B has no stroke, and Eq. 5
    // could not be solved there. The run goes on with the pixel graph alone.
    let (w, h) = (6, 6);
    let inside: Vec<bool> = (0..w * h)
        .map(|p| {
            let (c, r) = (p % w, p / w);
            (c == 0 && r == 0) || (c >= 1 && r >= 1)
        })
        .collect();
    let graph = PixelGraph::new(&Mask::new(w, h, inside));
    let strokes: Vec<StrokeConstraint> = [(0, 0), (1, 1)]
        .iter()
        .map(|&(c, r)| StrokeConstraint {
            node: graph.node_at(c, r).unwrap(),
            theta: 0.2,
            weight: 1.0,
        })
        .collect();
    for levels in [1, 2] {
        let mut g = graph.clone();
        let s = stage(levels);
        let field = cross_field::cross_field(&mut g, &strokes, &s.settings, &s.model).unwrap();
        assert!(
            field.record.coarse_levels.is_empty(),
            "{:?}",
            field.record.coarse_levels
        );
        assert!(field.u.iter().all(|x| x.is_finite()));
    }
}
