//! The cross_field stage (paper Algorithm step 2(i), Eq. 5): from stroke
//! constraints to a unit-length non-orthogonal cross field with its transition functions
//! and singularities.

use crate::cross::{singularities, Cross};
use crate::domain::PixelGraph;
use crate::error::Result;
use crate::model::Model;
use crate::record::StageRecord;
use crate::solvers::greedy_miq::{self, GreedyParams, GreedyReport};
use crate::term_kind::{StageContext, StageModel};
use crate::terms::vector_strokes::StrokeConstraint;
use crate::terms::{AngleStrokes, CrossSmooth, SquaredNorm};
use crate::variables::Variables;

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
/// solver sums their node-local systems).
pub fn cross_field(
    graph: &mut PixelGraph,
    constraints: &[StrokeConstraint],
    settings: &GreedyParams,
    terms: &StageModel,
) -> Result<CrossField> {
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
    cross_field_of_model(graph, model, settings)
}

/// Runs the greedy mixed-integer solver on an Eq.-5-like `model` over `graph`'s nodes
/// (see [`greedy_miq::solve`]); the graph's edges receive the transitions.
pub fn cross_field_of_model(
    graph: &mut PixelGraph,
    model: Model,
    params: &GreedyParams,
) -> Result<CrossField> {
    let (crosses, report) =
        greedy_miq::solve(graph, model, params, Some(&crate::pipeline::unknown_pixels))?;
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
