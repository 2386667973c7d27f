//! The harmonic cross-field stage (paper Algorithm step 2(i), Eq. 5): from stroke
//! constraints to a unit-length non-orthogonal cross field with its transition functions
//! and singularities.

use crate::cross::{singularities, Cross};
use crate::domain::PixelGraph;
use crate::error::Result;
use crate::pipeline::StageRecord;
use crate::solvers::greedy_miq::{self, GreedyParams, GreedyReport};
use crate::terms::vector_strokes::StrokeConstraint;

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

/// The cross_field stage: the greedy mixed-integer solver on the spec's terms.
pub fn cross_field(
    graph: &mut PixelGraph,
    constraints: &[StrokeConstraint],
    settings: &GreedyParams,
    model: &crate::term_kind::StageModel,
) -> Result<CrossField> {
    let weight = |kind: &str| model.find(kind).map_or(0.0, |t| t.weight);
    let smooth = weight("cross_smooth");
    let mut params = *settings;
    params.w_strokes = weight("angle_strokes") / smooth;
    params.w_beta = weight("beta") / smooth;
    harmonic_cross_field(graph, constraints, &params)
}

/// Runs the greedy mixed-integer solver on `graph` (its edges receive the transitions).
pub fn harmonic_cross_field(
    graph: &mut PixelGraph,
    constraints: &[StrokeConstraint],
    params: &GreedyParams,
) -> Result<CrossField> {
    let (crosses, report) = greedy_miq::solve(graph, constraints, params)?;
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
