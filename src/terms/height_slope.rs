//! The normal-integration energy of the height fields of Fig. 22 (after Nehab et al. 2005):
//! E_z = sum over graph edges (i, j) of (z_j - z_i - g_ij)^2, the 4-neighbour least-squares
//! discretization of int |grad z - g|^2 dA, where g = (-n_x / n_z, -n_y / n_z) is the
//! gradient of the depth z(x, y) that the normals imply and g_ij its value along the edge
//! (see [`crate::height::edge_slopes`]). Affine in z.

use crate::term::Scalar;
use crate::term::{HandJacobian, Residual};
use crate::variables::Block;

/// One element per edge [i, j] (j the right or upper neighbour of i), residual
/// z_j - z_i - g_ij.
#[derive(Debug, Clone)]
pub struct HeightSlope {
    block: Block,
    edges: Vec<[u32; 2]>,
    slopes: Vec<f64>,
}

impl HeightSlope {
    /// `edges` and `slopes` have one entry per element; `block` has one component.
    pub fn new(block: Block, edges: Vec<[u32; 2]>, slopes: Vec<f64>) -> Self {
        debug_assert_eq!(edges.len(), slopes.len());
        debug_assert_eq!(block.dim, 1);
        HeightSlope {
            block,
            edges,
            slopes,
        }
    }
}

impl Residual for HeightSlope {
    fn name(&self) -> &str {
        "height_slope"
    }
    fn n_elements(&self) -> usize {
        self.edges.len()
    }
    fn arity(&self) -> usize {
        2
    }
    fn n_residuals(&self) -> usize {
        1
    }
    fn variables(&self, e: usize, out: &mut [u32]) {
        let [i, j] = self.edges[e];
        out[0] = self.block.index(i, 0);
        out[1] = self.block.index(j, 0);
    }
    fn eval<D: Scalar>(&self, e: usize, x: &[D], r: &mut [D]) {
        r[0] = x[1] - x[0] - self.slopes[e];
    }
    fn is_linear(&self) -> bool {
        true
    }
}

impl HandJacobian for HeightSlope {
    fn hand_jacobian(&self, e: usize, x: &[f64], r: &mut [f64], jac: &mut [f64]) {
        r[0] = x[1] - x[0] - self.slopes[e];
        jac[0] = -1.0;
        jac[1] = 1.0;
    }
}
