//! The harmonic cross-field stage (paper Algorithm step 2(i), Eq. 5): from stroke
//! constraints to a unit-length non-orthogonal cross field with its transition functions
//! and singularities.

use crate::cross::{singularities, Cross};
use crate::domain::PixelGraph;
use crate::error::Result;
use crate::model::Model;
use crate::pipeline::StageRecord;
use crate::solvers::greedy_miq::{self, GreedyParams, GreedyReport};
use crate::terms::vector_strokes::StrokeConstraint;
use crate::terms::{AngleStrokes, CrossSmooth, SquaredNorm};
use crate::variables::Variables;
use serde::Serialize;

/// w_smooth of Eq. 5 (implicit in the paper): the weight the other two are relative to.
pub const W_SMOOTH: f64 = 1.0;
/// w_strokes of Eq. 5: smoothness and stroke constraints balanced equally.
pub const W_STROKES_ANGLE: f64 = 1.0;
/// w_beta of Eq. 5: just enough to regularize underdetermined non-orthogonality.
pub const W_BETA: f64 = 1e-6;

/// The harmonic stage's settings: the weights of Eq. 5 (relative to [`W_SMOOTH`]) and the
/// greedy solver's, serialized side by side as one table.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct CrossFieldParams {
    pub w_strokes: f64,
    pub w_beta: f64,
    #[serde(flatten)]
    pub solver: GreedyParams,
}

impl Default for CrossFieldParams {
    fn default() -> Self {
        CrossFieldParams {
            w_strokes: W_STROKES_ANGLE,
            w_beta: W_BETA,
            solver: GreedyParams::default(),
        }
    }
}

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

/// Runs the greedy mixed-integer solver on Eq. 5 with the weights of `params` (its edges
/// receive the transitions).
pub fn harmonic_cross_field(
    graph: &mut PixelGraph,
    constraints: &[StrokeConstraint],
    params: &CrossFieldParams,
) -> Result<CrossField> {
    let model = eq5_model(
        graph,
        constraints,
        W_SMOOTH,
        params.w_strokes,
        params.w_beta,
    );
    cross_field_of_model(graph, model, &params.solver)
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
        name: "harmonic".into(),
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
