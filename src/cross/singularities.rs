//! Singularities of a cross field from its transition functions: around each 2x2 cell of
//! pixels, the cross turns by -(pi/2) times the signed sum of the p_ij met along the loop,
//! so the cell's index is -sum(p)/4; a nonzero sum marks a singularity of index +-1/4
//! (larger sums, never seen in smooth fields, are reported as they are).

use crate::domain::{PixelGraph, NONE};
use serde::Serialize;

/// A singular cell: the 2x2 block whose lower-left pixel is [col, row] (row of the lower
/// pixels); its centre is at (col + 0.5, row - 0.5) in image coordinates.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Singularity {
    pub col: u32,
    pub row: u32,
    /// Index in quarter turns: +0.25 or -0.25 for the usual singularities.
    pub index: f64,
    /// Cell centre in image coordinates (col, row as floats, row down).
    pub center: [f64; 2],
}

/// All cells whose four edges exist and whose loop sum of transitions is nonzero.
/// The loop runs counterclockwise in the field frame (y up): node -> right -> up-right ->
/// up -> node. Edges are stored from a node to its right or upper neighbour, so the two
/// edges walked backwards contribute -p.
pub fn find(graph: &PixelGraph) -> Vec<Singularity> {
    let nb = graph.neighbours();
    let ne = graph.node_edges();
    let mut out = Vec::new();
    for i in 0..graph.n_nodes() {
        let (r, u) = (nb[i][0], nb[i][1]);
        if r == NONE || u == NONE {
            continue;
        }
        let (e_ir, e_iu) = (ne[i][0], ne[i][1]);
        let (e_r_ur, e_u_ur) = (ne[r as usize][1], ne[u as usize][0]);
        if e_r_ur == NONE || e_u_ur == NONE {
            continue;
        }
        let sum = graph.transition(e_ir).p + graph.transition(e_r_ur).p
            - graph.transition(e_u_ur).p
            - graph.transition(e_iu).p;
        if sum != 0 {
            let [col, row] = graph.pixel(i as u32);
            out.push(Singularity {
                col,
                row,
                index: -(sum as f64) / 4.0,
                center: [col as f64 + 0.5, row as f64 - 0.5],
            });
        }
    }
    out
}
