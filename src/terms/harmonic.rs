//! The harmonic energy E_h = int |grad u|^2 dA (Sec. 5.1, Eq. 6), on the 4-neighbour
//! stencil: sum over right/upper edges (i, j) and components c of (u_i[c] - u_j[c])^2.
//! Natural (Neumann) boundary: edges only join masked pixels.

use crate::domain::PixelGraph;
use crate::term::Scalar;
use crate::term::{HandJacobian, Residual};
use crate::variables::Block;

/// Harmonic smoothness of one variable block, one element per (edge, component), so the
/// components decouple in the assembled system.
#[derive(Debug, Clone)]
pub struct Harmonic {
    block: Block,
    edges: Vec<[u32; 2]>,
}

impl Harmonic {
    pub fn new(graph: &PixelGraph, block: Block) -> Self {
        Harmonic {
            block,
            edges: graph.edges().to_vec(),
        }
    }
}

impl Residual for Harmonic {
    fn name(&self) -> &str {
        "harmonic"
    }
    fn n_elements(&self) -> usize {
        self.edges.len() * self.block.dim
    }
    fn arity(&self) -> usize {
        2
    }
    fn n_residuals(&self) -> usize {
        1
    }
    fn variables(&self, e: usize, out: &mut [u32]) {
        let (edge, comp) = (e / self.block.dim, e % self.block.dim);
        let [i, j] = self.edges[edge];
        out[0] = self.block.index(i, comp);
        out[1] = self.block.index(j, comp);
    }
    fn eval<D: Scalar>(&self, _e: usize, x: &[D], r: &mut [D]) {
        r[0] = x[0] - x[1];
    }
    fn is_linear(&self) -> bool {
        true
    }
}

impl HandJacobian for Harmonic {
    fn hand_jacobian(&self, _e: usize, x: &[f64], r: &mut [f64], jac: &mut [f64]) {
        r[0] = x[0] - x[1];
        jac[0] = 1.0;
        jac[1] = -1.0;
    }
}
