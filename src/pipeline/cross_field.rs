//! The cross_field stage (paper Algorithm step 2(i), Eq. 5): from stroke
//! constraints to a unit-length non-orthogonal cross field with its transition functions
//! and singularities.

use crate::cross::{singularities, Cross};
use crate::domain::hierarchy::{Aggregation, Coarsening, Hierarchy};
use crate::domain::{PixelGraph, NONE};
use crate::error::Result;
use crate::model::Model;
use crate::record::{LevelRecord, StageRecord};
use crate::solvers::greedy_miq::{self, GreedyParams, GreedyReport, GreedyStart};
use crate::term_kind::{StageContext, StageModel};
use crate::terms::vector_strokes::StrokeConstraint;
use crate::terms::{AngleStrokes, CrossSmooth, SquaredNorm};
use crate::variables::Variables;
use std::time::Instant;

/// E_angle of Eq. 5 over the blocks alpha and beta of `graph`'s nodes:
/// w_smooth E_smooth + w_strokes E_strokes + w_beta E_beta, in that term order (the greedy
/// solver sums the node-local systems in term order).
pub fn eq5_model(
    graph: &PixelGraph,
    constraints: &[StrokeConstraint],
    w_smooth: f64,
    w_strokes: f64,
    w_beta: f64,
) -> Model {
    let mut vars = Variables::new(graph.n_nodes());
    let alpha = vars.add_block("alpha", 1);
    let beta = vars.add_block("beta", 1);
    let mut model = Model::new(vars);
    model.add_term(w_smooth, CrossSmooth::new(graph, alpha, beta));
    model.add_term(w_strokes, AngleStrokes::new(alpha, beta, constraints));
    model.add_term(w_beta, SquaredNorm::new("beta", beta));
    model
}

/// The solved cross field of one graph.
pub struct CrossField {
    pub crosses: Vec<Cross>,
    /// w0 and w1 per node, (x, y) pairs.
    pub u: Vec<f64>,
    pub v: Vec<f64>,
    pub singularities: Vec<singularities::Singularity>,
    pub report: GreedyReport,
    pub record: StageRecord,
}

/// The cross_field stage: the greedy mixed-integer solver on the model of the spec's
/// terms over the blocks alpha and beta (the order of the terms is the order in which the
/// solver sums their node-local systems). With `settings.coarse_levels > 0` the greedy
/// phase starts from a coarse level's transitions ([`coarse_start`]).
pub fn cross_field(
    graph: &mut PixelGraph,
    constraints: &[StrokeConstraint],
    settings: &GreedyParams,
    terms: &StageModel,
) -> Result<CrossField> {
    let coarse = if settings.coarse_levels > 0 {
        coarse_start(graph, constraints, settings, terms)?
    } else {
        None
    };
    let model = stage_model(graph, constraints, terms)?;
    let (start, levels, coarse_seconds) = match coarse {
        Some(c) => (Some(c.start), c.levels, Some(c.seconds)),
        None => (None, Vec::new(), None),
    };
    let mut field = solve_model(graph, model, settings, start)?;
    field.record.coarse_levels = levels;
    if let Some(s) = coarse_seconds {
        for seconds in [&mut field.record.seconds, &mut field.report.seconds] {
            seconds.insert("coarse".into(), s);
            *seconds.entry("total".into()).or_default() += s;
        }
    }
    Ok(field)
}

/// The spec's cross_field terms built on `graph` with `constraints`.
fn stage_model(
    graph: &PixelGraph,
    constraints: &[StrokeConstraint],
    terms: &StageModel,
) -> Result<Model> {
    let mut vars = Variables::new(graph.n_nodes());
    let alpha = vars.add_block("alpha", 1);
    let beta = vars.add_block("beta", 1);
    let mut model = Model::new(vars);
    let ctx = StageContext {
        stage: "cross_field",
        name: "",
        graph,
        blocks: &[("alpha", alpha), ("beta", beta)],
        constraints,
        u: &[],
        v: &[],
        normals: &[],
        param: None,
    };
    terms.build_into(&mut model, &ctx)?;
    Ok(model)
}

/// Runs the greedy mixed-integer solver on an Eq.-5-like `model` over `graph`'s nodes
/// (see [`greedy_miq::solve`]); the graph's edges receive the transitions.
pub fn cross_field_of_model(
    graph: &mut PixelGraph,
    model: Model,
    params: &GreedyParams,
) -> Result<CrossField> {
    solve_model(graph, model, params, None)
}

fn solve_model(
    graph: &mut PixelGraph,
    model: Model,
    params: &GreedyParams,
    start: Option<GreedyStart>,
) -> Result<CrossField> {
    let (crosses, report) = greedy_miq::solve_from(
        graph,
        model,
        params,
        Some(&crate::pipeline::unknown_pixels),
        start,
    )?;
    let mut u = Vec::with_capacity(2 * crosses.len());
    let mut v = Vec::with_capacity(2 * crosses.len());
    for c in &crosses {
        let [w0, w1] = c.vectors();
        u.extend_from_slice(&w0);
        v.extend_from_slice(&w1);
    }
    let singularities = singularities::find(graph);
    let record = StageRecord {
        name: "cross_field".into(),
        solver: "greedy-mixed-integer".into(),
        unknowns: 2 * graph.n_nodes(),
        energy_before: Vec::new(),
        energy_after: report.energy.clone(),
        iterations: report.greedy_activations as u64,
        seconds: report.seconds.clone(),
        ..Default::default()
    };
    Ok(CrossField {
        crosses,
        u,
        v,
        singularities,
        report,
        record,
    })
}

/// What the coarse levels hand the full-resolution greedy solve.
struct CoarseStart {
    start: GreedyStart,
    levels: Vec<LevelRecord>,
    seconds: f64,
}

/// Coarse-to-fine start of the greedy solver (issue 12): the hierarchy of the pixel graph
/// (built before any transition is known, so every aggregate's rotations are 0), Eq. 5 solved
/// on the coarsest level from the forest, and each finer level started from the coarser
/// level's solution: its members take their aggregate's cross, and every fine edge between
/// two aggregates (or inside one) takes the coarse transition between them (0 inside), fixed;
/// only the edges of nodes no aggregate holds are left to the greedy activation. Each level
/// then runs the whole solver (final solve, polishing, dipole cancellation), so the
/// full-resolution result is again a local optimum in every p_ij.
///
/// Strokes on a coarse level ([`restrict_angle_strokes`]): those of one member per
/// aggregate, their weights scaled to the aggregate's total, so E_strokes keeps its balance
/// with the scale-invariant E_smooth. The coarsest level used is the deepest one whose
/// patches all hold a stroke (`None` if level 1 already has one without).
fn coarse_start(
    graph: &PixelGraph,
    constraints: &[StrokeConstraint],
    settings: &GreedyParams,
    terms: &StageModel,
) -> Result<Option<CoarseStart>> {
    let t0 = Instant::now();
    let h = Hierarchy::build(graph, &[], Coarsening::levels(settings.coarse_levels + 1));
    let mut strokes = vec![constraints.to_vec()];
    for agg in &h.aggregations {
        let last = strokes.last().expect("level 0");
        strokes.push(restrict_angle_strokes(agg, last));
    }
    // Eq. 5 needs a stroke in every patch: the restriction can leave a small patch of a
    // coarse level without one (its strokes were on a block's other piece), and then the
    // coarse-to-fine start begins on the coarsest level below it.
    let top = (1..h.n_levels())
        .take_while(|&l| every_patch_has_a_stroke(&h.levels[l].graph, &strokes[l]))
        .last()
        .unwrap_or(0);
    if top == 0 {
        return Ok(None);
    }
    let single = GreedyParams {
        coarse_levels: 0,
        ..*settings
    };
    let mut start: Option<GreedyStart> = None;
    let mut records = Vec::new();
    for l in (1..=top).rev() {
        let t = Instant::now();
        let mut level_graph = h.levels[l].graph.clone();
        let model = stage_model(&level_graph, &strokes[l], terms)?;
        let (crosses, report) = greedy_miq::solve_from(
            &mut level_graph,
            model,
            &single,
            Some(&crate::pipeline::unknown_pixels),
            start.take(),
        )
        .map_err(|e| e.at_coarse_level(l, top))?;
        let total = crate::model::total_energy(&report.energy);
        records.push(LevelRecord {
            level: l,
            nodes: level_graph.n_nodes(),
            iterations: report.greedy_activations as u64,
            energy_before: 0.0,
            energy_after: total,
            strokes_on_v: 0,
            seconds: t.elapsed().as_secs_f64(),
        });
        start = Some(prolongate_start(
            &h.aggregations[l - 1],
            &h.levels[l - 1].graph,
            &strokes[l - 1],
            &level_graph,
            &crosses,
        ));
    }
    Ok(Some(CoarseStart {
        start: start.expect("top >= 1: at least one coarse level was solved"),
        levels: records,
        seconds: t0.elapsed().as_secs_f64(),
    }))
}

/// Whether every connected component of `graph` holds a node of `strokes`.
fn every_patch_has_a_stroke(graph: &PixelGraph, strokes: &[StrokeConstraint]) -> bool {
    let mut anchored = vec![false; graph.n_components()];
    for c in strokes {
        if let Some(&comp) = graph.components().get(c.node as usize) {
            anchored[comp as usize] = true;
        }
    }
    anchored.iter().all(|&a| a)
}

/// The strokes of the coarse level of `agg`: per aggregate, the constraints of its first
/// member that has any (members are listed root first, and the root is the first member
/// carrying a stroke), each weight scaled by the aggregate's total stroke weight over that
/// member's (one fine pixel stands for the aggregate's stroke pixels). Angles are not
/// averaged: two strokes in one block may be of different families (a crossing), whose
/// mean angle would fit neither.
pub fn restrict_angle_strokes(
    agg: &Aggregation,
    fine: &[StrokeConstraint],
) -> Vec<StrokeConstraint> {
    let mut by_node: Vec<Vec<usize>> = vec![Vec::new(); agg.n_fine()];
    for (k, c) in fine.iter().enumerate() {
        if let Some(list) = by_node.get_mut(c.node as usize) {
            list.push(k);
        }
    }
    let weight_of = |k: u32| -> f64 {
        by_node[k as usize]
            .iter()
            .map(|&c| fine[c].weight.max(0.0))
            .sum()
    };
    let mut out = Vec::new();
    for c in 0..agg.n_coarse() as u32 {
        let members = agg.members_of(c);
        let Some(&first) = members.iter().find(|&&k| !by_node[k as usize].is_empty()) else {
            continue;
        };
        let total: f64 = members.iter().map(|&k| weight_of(k)).sum();
        let own = weight_of(first);
        let scale = if own > 0.0 { total / own } else { 1.0 };
        for &k in &by_node[first as usize] {
            out.push(StrokeConstraint {
                node: c,
                theta: fine[k].theta,
                weight: fine[k].weight * scale,
            });
        }
    }
    out
}

/// The start of the finer level of `agg` from the coarse solution (`coarse` holds its
/// transitions). A member takes its aggregate's cross C, transported by the quarter turns q
/// that bring phi_0 nearest its own first stroke angle (0 without a stroke): the angles are
/// absolute, and two strokes of one block may differ by pi (the same line) or pi/2 (a
/// crossing). An edge i -> j between members is fixed at p_ij = q_j + p_IJ - q_i (p_II = 0);
/// nodes outside every aggregate take a neighbour's cross (breadth-first) and their edges
/// stay free.
fn prolongate_start(
    agg: &Aggregation,
    fine: &PixelGraph,
    fine_strokes: &[StrokeConstraint],
    coarse: &PixelGraph,
    crosses: &[Cross],
) -> GreedyStart {
    let n = fine.n_nodes();
    let mut first_stroke: Vec<Option<f64>> = vec![None; n];
    for c in fine_strokes {
        if let Some(slot) = first_stroke.get_mut(c.node as usize) {
            slot.get_or_insert(c.theta);
        }
    }
    let mut held = vec![false; n];
    let mut shift = vec![0i32; n];
    let mut fine_crosses = vec![
        Cross {
            alpha: 0.0,
            beta: 0.0
        };
        n
    ];
    let mut queue = std::collections::VecDeque::new();
    for c in 0..agg.n_coarse() as u32 {
        let cross = crosses[c as usize];
        for &k in agg.members_of(c) {
            let q = first_stroke[k as usize].map_or(0, |theta| nearest_quarter_turn(cross, theta));
            held[k as usize] = true;
            shift[k as usize] = q;
            fine_crosses[k as usize] = cross.transported(q);
            queue.push_back(k);
        }
    }
    let mut reached = held.clone();
    while let Some(i) = queue.pop_front() {
        for &m in &fine.neighbours()[i as usize] {
            if m != NONE && !reached[m as usize] {
                reached[m as usize] = true;
                fine_crosses[m as usize] = fine_crosses[i as usize];
                queue.push_back(m);
            }
        }
    }
    let fixed = fine
        .edges()
        .iter()
        .map(|&[i, j]| {
            if !held[i as usize] || !held[j as usize] {
                return None;
            }
            let (ci, cj) = (agg.chart[i as usize], agg.chart[j as usize]);
            let p = if ci == cj {
                0
            } else {
                coarse_transition(coarse, ci, cj)?
            };
            Some(shift[j as usize] + p - shift[i as usize])
        })
        .collect();
    GreedyStart {
        crosses: fine_crosses,
        fixed,
    }
}

/// The number of quarter turns q for which phi_0 of `cross` transported by q is nearest
/// `theta` (ties to the smaller q).
fn nearest_quarter_turn(cross: Cross, theta: f64) -> i32 {
    let centre = ((theta - cross.alpha) / std::f64::consts::FRAC_PI_2).round() as i32;
    (centre - 2..=centre + 2)
        .min_by(|&a, &b| {
            let da = (cross.transported(a).phi(0) - theta).abs();
            let db = (cross.transported(b).phi(0) - theta).abs();
            da.total_cmp(&db)
        })
        .unwrap_or(0)
}

/// The transition from coarse node `a` to its neighbour `b` (p_ba = -p_ab), if they are joined.
fn coarse_transition(coarse: &PixelGraph, a: u32, b: u32) -> Option<i32> {
    (0..4).find_map(|d| {
        if coarse.neighbours()[a as usize][d] != b {
            return None;
        }
        let e = coarse.node_edges()[a as usize][d];
        let p = coarse.transition(e).p;
        Some(if coarse.edges()[e as usize][0] == a {
            p
        } else {
            -p
        })
    })
}
