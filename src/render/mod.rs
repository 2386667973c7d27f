//! Pictures of fields for people: glyphs over the sketch.

pub mod convergence;
pub mod glyphs;
pub mod hatching;
pub mod shading;
pub mod texture;
