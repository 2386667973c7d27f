//! Built-in terms. Each file holds one energy of the paper, named after it, with its
//! residual, its hand-written Jacobian where the term is hot, and the equation it
//! discretizes.

pub mod angle_strokes;
pub mod bend2d;
pub mod bend3d;
pub mod bend3d_full;
pub mod cross_harmonic;
pub mod cross_smooth;
pub mod expr;
pub mod harmonic;
pub mod height_slope;
pub mod integrability;
pub mod orthogonality;
pub mod orthonormal_frame;
pub mod param;
pub mod projected_alignment;
pub mod rotation_chart;
pub mod squared_norm;
pub mod vector_strokes;
pub mod z_harmonic;

pub use angle_strokes::AngleStrokes;
pub use bend2d::{Bend2d, Bend2dMode};
pub use bend3d::Bend3d;
pub use bend3d_full::Bend3dFull;
pub use cross_harmonic::CrossHarmonic;
pub use cross_smooth::CrossSmooth;
pub use expr::ExprTerm;
pub use harmonic::Harmonic;
pub use height_slope::HeightSlope;
pub use orthogonality::Orthogonality;
pub use orthonormal_frame::{FrameCondition, FrameConstraint};
pub use param::ParamGradient;
pub use projected_alignment::{ProjectedAlignment, ProjectedTarget};
pub use squared_norm::SquaredNorm;
pub use vector_strokes::VectorStrokes;
pub use z_harmonic::ZHarmonic;

use crate::term_kind::{ConstraintKind, TermKind};
use std::sync::Arc;

/// Every term kind of the crate, in the order `bendfield energies` lists them. A new term
/// kind of the crate is its file in this folder plus one line here.
pub fn builtin_kinds() -> Vec<Arc<dyn TermKind>> {
    vec![
        Arc::new(cross_smooth::KIND),
        Arc::new(angle_strokes::KIND),
        Arc::new(squared_norm::BETA_KIND),
        Arc::new(bend2d::KIND),
        Arc::new(vector_strokes::KIND),
        Arc::new(cross_harmonic::KIND),
        Arc::new(bend3d::KIND),
        Arc::new(squared_norm::FORESHORTENING_KIND),
        Arc::new(integrability::KIND),
        Arc::new(integrability::SLOPE_CURL_KIND),
        Arc::new(z_harmonic::KIND),
        Arc::new(bend3d_full::KIND),
        Arc::new(projected_alignment::STROKES_KIND),
        Arc::new(projected_alignment::DIRECTIONS_KIND),
        Arc::new(squared_norm::FRAME_FORESHORTENING_KIND),
        Arc::new(height_slope::KIND),
        Arc::new(height_slope::CONFIDENT_KIND),
        Arc::new(param::KIND),
        Arc::new(expr::EXPR),
    ]
}

/// Every constraint kind of the crate.
pub fn builtin_constraints() -> Vec<Arc<dyn ConstraintKind>> {
    vec![
        Arc::new(orthogonality::CONSTRAINT),
        Arc::new(orthonormal_frame::UNIT_LENGTH),
        Arc::new(orthonormal_frame::ORTHOGONALITY),
    ]
}
