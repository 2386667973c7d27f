//! The domain: which pixels are unknowns and how they neighbour each other. Knows no term.

pub mod hierarchy;
pub mod lattice;
pub mod mask;
pub mod pixel_graph;
pub mod strokes;
pub mod triangles;

pub use hierarchy::{Coarsening, CrossStroke, CrossVector, Hierarchy, Level};
pub use lattice::Lattice;
pub use mask::{grid_neighbours, Mask};
pub use pixel_graph::{EdgeDir, NodeId, PixelGraph, Transition, NONE};
pub use strokes::StrokeConstraint;
pub use triangles::{triangles, PixelTriangle, TriangleKind};
