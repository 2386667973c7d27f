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

/// An (H, W, C) float32 array in the layout of every `.npy` output: row-major, row 0 at
/// the top of the picture, C values per pixel; vectors have x to the right and y **up**
/// (so a vector's y and the row index run opposite ways); NaN where there is no value
/// (outside the mask, dropped patches).
#[derive(Debug, Clone, PartialEq)]
pub struct FieldImage {
    pub height: usize,
    pub width: usize,
    pub channels: usize,
    pub data: Vec<f32>,
}

impl FieldImage {
    /// Per-node values (`channels` per node, in node order) scattered over the picture.
    pub fn from_nodes(graph: &PixelGraph, channels: usize, node_values: &[f64]) -> Self {
        FieldImage {
            height: graph.height,
            width: graph.width,
            channels,
            data: to_image_array(graph, channels, node_values),
        }
    }

    /// A `.npy` output (2D arrays read as one channel), e.g. `u.npy`, `normals.npy`.
    pub fn read_npy(path: &std::path::Path) -> crate::Result<Self> {
        let a = crate::io::npy::read_f32(path)?;
        let (height, width, channels) = match a.shape[..] {
            [h, w] => (h, w, 1),
            [h, w, c] => (h, w, c),
            _ => {
                return Err(crate::Error::bad_file(
                    path,
                    format!("shape {:?}: expected (H, W) or (H, W, C)", a.shape),
                ))
            }
        };
        Ok(FieldImage {
            height,
            width,
            channels,
            data: a.data,
        })
    }

    /// Writes the array as an (H, W, C) `.npy` (for the (H, W) layout of `depth.npy` use
    /// [`crate::io::npy::write_f32`] with the shape you want).
    pub fn write_npy(&self, path: &std::path::Path) -> crate::Result<()> {
        crate::io::npy::write_f32(path, &[self.height, self.width, self.channels], &self.data)
    }

    /// (H, W, C), numpy's `shape`.
    pub fn shape(&self) -> [usize; 3] {
        [self.height, self.width, self.channels]
    }

    /// The C values at (row, col), or `None` outside the picture or where they are NaN.
    pub fn at(&self, row: usize, col: usize) -> Option<&[f32]> {
        if row >= self.height || col >= self.width {
            return None;
        }
        let k = (row * self.width + col) * self.channels;
        let v = &self.data[k..k + self.channels];
        v.iter().all(|x| !x.is_nan()).then_some(v)
    }

    /// A 2-vector (u, v, st) at (row, col), if defined there.
    pub fn vec2(&self, row: usize, col: usize) -> Option<[f32; 2]> {
        (self.channels == 2)
            .then(|| self.at(row, col).map(|v| [v[0], v[1]]))
            .flatten()
    }

    /// A 3-vector (normals) at (row, col), if defined there.
    pub fn vec3(&self, row: usize, col: usize) -> Option<[f32; 3]> {
        (self.channels == 3)
            .then(|| self.at(row, col).map(|v| [v[0], v[1], v[2]]))
            .flatten()
    }
}
