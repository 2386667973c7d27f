//! Pipelines: the only layer (with the CLI) that touches files and names parameters. Each
//! stage builds a model from terms, hands it to a solver and records what happened.

pub mod bend2d;
pub mod bend3d;
pub mod cross_field;
pub mod gt_error;
pub mod harmonic_baseline;
pub mod inputs;
pub mod provenance;
pub mod record;
pub mod run;

pub use harmonic_baseline::{harmonic_vector_field, HarmonicBaseline, HarmonicParams};
pub use record::{RunRecord, StageRecord};

/// The pixel and class of every unknown of an assembled system, for the nested-dissection
/// ordering of the sparse Cholesky solver.
pub fn unknown_pixels(
    graph: &crate::domain::PixelGraph,
    vars: &crate::variables::Variables,
    free_vars: &[u32],
) -> (Vec<[f32; 2]>, Vec<u32>) {
    let coords = free_vars
        .iter()
        .map(|&v| {
            let [c, r] = graph.pixel(vars.node_of(v));
            [c as f32, r as f32]
        })
        .collect();
    (
        coords,
        free_vars.iter().map(|&v| vars.class_of(v)).collect(),
    )
}
