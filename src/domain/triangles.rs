//! The triangulation of the pixel grid that the parametrization (Sec. 8, E_param) and the
//! height-field mesh (Fig. 22) share: every 2x2 block of pixels is split along the
//! diagonal from its lower-right to its upper-left pixel, and a triangle exists wherever
//! its three pixels are nodes. A gradient is constant on a triangle, so a per-triangle
//! residual of grad f is the P1 finite-element discretization of an integral of grad f
//! (the one of Bommes et al. 2009, which E_param adapts), with no checkerboard null space.

use super::{PixelGraph, NONE};

/// Which half of its 2x2 block a triangle is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum TriangleKind {
    /// Nodes [i, right(i), up(i)]: the corner at the lower-left pixel.
    LowerLeft,
    /// Nodes [up-right, up(i), right(i)]: the corner at the upper-right pixel.
    UpperRight,
}

/// One triangle of the pixel grid.
///
/// Its nodes are ordered so that, with `sign` = +1 (lower-left) or -1 (upper-right), the
/// forward differences along the lattice vectors are d1 = sign (f[1] - f[0]) (along a1,
/// image right) and d2 = sign (f[2] - f[0]) (along a2, image up); then grad f = G (d1, d2)
/// with G = [`crate::domain::Lattice::gradient_matrix`]. Seen from +z (toward the viewer,
/// y up) both kinds wind counterclockwise.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PixelTriangle {
    pub nodes: [u32; 3],
    pub kind: TriangleKind,
    /// The two graph edges the triangle is made of: (n0, n1) and (n0, n2). The third side
    /// is a diagonal, which is no graph edge; the triangle's nodes share one chart of the
    /// cross field when these two edges do.
    pub edges: [u32; 2],
}

impl PixelTriangle {
    /// +1 for [`TriangleKind::LowerLeft`], -1 for [`TriangleKind::UpperRight`].
    pub fn sign(&self) -> f64 {
        match self.kind {
            TriangleKind::LowerLeft => 1.0,
            TriangleKind::UpperRight => -1.0,
        }
    }
}

/// All triangles of the graph, block by block in row-major order of the blocks'
/// lower-left pixels, the lower-left triangle of a block before its upper-right one.
pub fn triangles(graph: &PixelGraph) -> Vec<PixelTriangle> {
    let ne = graph.node_edges();
    let mut out = Vec::with_capacity(2 * graph.n_nodes());
    for row in 1..graph.height {
        for col in 0..graph.width.saturating_sub(1) {
            let node = |c, r| graph.node_at(c, r).unwrap_or(NONE);
            let (ll, lr) = (node(col, row), node(col + 1, row));
            let (ul, ur) = (node(col, row - 1), node(col + 1, row - 1));
            if ll != NONE && lr != NONE && ul != NONE {
                out.push(PixelTriangle {
                    nodes: [ll, lr, ul],
                    kind: TriangleKind::LowerLeft,
                    edges: [ne[ll as usize][0], ne[ll as usize][1]],
                });
            }
            if ur != NONE && ul != NONE && lr != NONE {
                out.push(PixelTriangle {
                    nodes: [ur, ul, lr],
                    kind: TriangleKind::UpperRight,
                    edges: [ne[ul as usize][0], ne[lr as usize][1]],
                });
            }
        }
    }
    out
}
