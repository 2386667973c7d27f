//! The names most programs need, in one import: `use bendfield::prelude::*;`.

pub use crate::domain::{Lattice, Mask, PixelGraph, StrokeConstraint};
pub use crate::error::{Error, Result};
pub use crate::field::FieldImage;
pub use crate::io::run_outputs::RunOutputs;
pub use crate::model::{Model, TermEnergy, TermId};
pub use crate::solvers::gauss_newton::{minimize, GaussNewton, ModelProblem};
pub use crate::solvers::LinearMethod;
pub use crate::spec::Registry;
pub use crate::stencil::Stencils;
pub use crate::term::{AutoDiff, HandJacobian, Residual, Scalar, Term};
pub use crate::term_kind::{
    SimpleKind, StageContext, StageModel, StageTerm, TermKind, TermParams, WeightScale,
};
pub use crate::terms::{
    AngleStrokes, Bend2d, Bend2dMode, Bend3d, CrossHarmonic, CrossSmooth, Harmonic, Orthogonality,
    SquaredNorm, VectorStrokes, ZHarmonic,
};
pub use crate::variables::{Block, Variables};
