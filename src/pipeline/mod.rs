//! Pipelines: the only layer (with the CLI) that touches files and names parameters. Each
//! stage builds a model from terms, hands it to a solver and records what happened.

pub mod bend2d;
pub mod bend3d;
pub mod cross_field;
pub mod gt_error;
pub mod hint_check;
pub mod inputs;
pub mod layers;
pub mod outputs;
pub mod params;
pub mod provenance;
pub mod refine3d;
pub mod run;
pub mod vector_harmonic;
pub mod warm_start;

pub use crate::record::{self, RunRecord, StageRecord};
pub use crate::variables::unknown_pixels;
pub use vector_harmonic::{harmonic_vector_field, HarmonicBaseline, HarmonicParams};
