//! The combed field's transitions and singularities as files (`transitions.npy`,
//! `singularities.json`), so that numpy code can follow a line family across a cut.
//!
//! `transitions.npy` is int8 of shape (H, W, 2): `[row, col, 0]` is the transition p' of
//! the edge from pixel (col, row) to its right neighbour (col + 1, row), `[row, col, 1]`
//! that of the edge to its upper neighbour (col, row - 1) (rows go down, the field's y goes
//! up), both mod 4, and [`NO_EDGE`] where the edge does not exist (an end outside the mask,
//! on a discontinuity stroke or in a dropped patch). For an edge i -> j,
//! T_{p'} (u_i, v_i) ~ (u_j, v_j) with T_1 (u, v) = (v, -u) ([`super::transition::permute`]):
//! 0 inside a cut patch, nonzero only on the cut.

use super::singularities::Singularity;
use crate::domain::{PixelGraph, NONE};
use serde::Serialize;

/// The value of `transitions.npy` where an edge does not exist.
pub const NO_EDGE: i8 = -1;

/// The (H, W, 2) transitions of `graph`'s right and upper edges, mod 4 (see the module docs).
pub fn transitions_image(graph: &PixelGraph) -> Vec<i8> {
    let (w, h) = (graph.width, graph.height);
    let mut out = vec![NO_EDGE; w * h * 2];
    let node_edges = graph.node_edges();
    for (k, &[c, r]) in graph.pixels().iter().enumerate() {
        let p = r as usize * w + c as usize;
        for (slot, dir) in [(0, 0), (1, 1)] {
            let e = node_edges[k][dir];
            if e != NONE {
                out[2 * p + slot] = graph.transition(e).p.rem_euclid(4) as i8;
            }
        }
    }
    out
}

/// One entry of `singularities.json`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SingularityEntry {
    /// [col, row] of the lower-left pixel of the singular 2x2 cell.
    pub pixel: [u32; 2],
    /// +0.25 or -0.25 (quarter turns of the cross around the cell, counterclockwise).
    pub index: f64,
    /// The cell's centre in image coordinates (x = col, y = row, rows down).
    pub center: [f64; 2],
    /// The layer (from 1) of a layered drawing; absent for a single layer.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub layer: Option<usize>,
}

impl SingularityEntry {
    pub fn new(s: &Singularity, layer: Option<usize>) -> Self {
        SingularityEntry {
            pixel: [s.col, s.row],
            index: s.index,
            center: s.center,
            layer,
        }
    }
}
