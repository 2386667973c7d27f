//! Built-in terms. Each file holds one energy of the paper, named after it, with its
//! residual, its hand-written Jacobian where the term is hot, and the equation it
//! discretizes.

pub mod angle_strokes;
pub mod bend2d;
pub mod bend3d;
pub mod cross_harmonic;
pub mod cross_smooth;
pub mod expr;
pub mod harmonic;
pub mod height_slope;
pub mod orthogonality;
pub mod param;
pub mod squared_norm;
pub mod vector_strokes;
pub mod z_harmonic;

pub use angle_strokes::AngleStrokes;
pub use bend2d::{Bend2d, Bend2dMode};
pub use bend3d::Bend3d;
pub use cross_harmonic::CrossHarmonic;
pub use cross_smooth::CrossSmooth;
pub use expr::ExprTerm;
pub use harmonic::Harmonic;
pub use height_slope::HeightSlope;
pub use orthogonality::Orthogonality;
pub use param::ParamGradient;
pub use squared_norm::SquaredNorm;
pub use vector_strokes::VectorStrokes;
pub use z_harmonic::ZHarmonic;
