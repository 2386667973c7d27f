//! Pictures of fields for people: glyphs over the sketch.

#[cfg(feature = "cli")]
pub mod convergence;
pub mod cuts;
pub mod glyphs;
pub mod hatching;
pub mod quads;
pub mod shading;
pub mod texture;
