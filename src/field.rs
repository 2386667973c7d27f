//! Per-pixel fields and their conversion to image-shaped arrays (NaN outside the mask).

use crate::domain::{PixelGraph, NONE};

/// Scatters per-node vectors of `dim` components into an (H, W, dim) float32 array, NaN
/// where there is no node.
pub fn to_image_array(graph: &PixelGraph, dim: usize, node_values: &[f64]) -> Vec<f32> {
    assert_eq!(node_values.len(), graph.n_nodes() * dim, "field size");
    let mut out = vec![f32::NAN; graph.width * graph.height * dim];
    for (p, &n) in graph.node_of_pixel().iter().enumerate() {
        if n != NONE {
            for c in 0..dim {
                out[p * dim + c] = node_values[n as usize * dim + c] as f32;
            }
        }
    }
    out
}

/// Unit vector along angle theta (x right, y up).
pub fn direction(theta: f64) -> [f64; 2] {
    [theta.cos(), theta.sin()]
}
