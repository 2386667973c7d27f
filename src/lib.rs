//! # bendfield
//!
//! Regularized curvature fields from rough concept sketches, after *BendFields* (Iarussi,
//! Bommes, Bousseau, ACM TOG 2015), built as an optimization-modeling DSL: every energy of
//! the paper is a [`term::Term`] over a [`domain::PixelGraph`], combined in a
//! [`model::Model`], assembled by [`assembler::Assembler`] and minimized by the solvers in
//! [`solvers`], which know nothing about images or files.

pub mod domain;
pub mod error;
pub mod expr;
pub mod io;
pub mod synth;

pub use error::{Error, Result};
pub mod assembler;
#[cfg(feature = "cli")]
pub mod cli;
pub mod cross;
pub mod field;
pub mod height;
pub mod integrate;
pub mod lift;
pub mod memory;
pub mod model;
pub mod param;
pub mod pipeline;
pub mod prelude;
pub mod progress;
pub mod quadmesh;
pub mod record;
pub mod reduce;
pub mod render;
pub mod score;
pub mod sketch;
pub mod solvers;
pub mod sparse;
pub mod spec;
pub mod stencil;
pub mod term;
pub mod term_kind;
pub mod terms;
pub mod variables;
