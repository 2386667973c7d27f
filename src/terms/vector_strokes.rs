//! Stroke constraints in vector form (Eq. 6): E_strokes = sum_{i in S_c} w_i |u_i - (cos theta_i, sin theta_i)|^2.

use crate::term::Scalar;
use crate::term::{HandJacobian, Residual};
use crate::term_kind::{SimpleKind, WeightScale};
use crate::variables::Block;

pub use crate::domain::StrokeConstraint;

/// Pulls a 2-vector block toward the stroke directions; one element per (constraint,
/// component), residual sqrt(w_i) (u_i[c] - d_i[c]).
#[derive(Debug, Clone)]
pub struct VectorStrokes {
    block: Block,
    targets: Vec<[f64; 2]>,
    sqrt_w: Vec<f64>,
    nodes: Vec<u32>,
}

impl VectorStrokes {
    /// # Panics
    /// If the block is not 2-dimensional (a programming error).
    pub fn new(block: Block, constraints: &[StrokeConstraint]) -> Self {
        assert_eq!(block.dim, 2, "vector strokes act on a 2D block");
        VectorStrokes {
            block,
            targets: constraints
                .iter()
                .map(|c| [c.theta.cos(), c.theta.sin()])
                .collect(),
            sqrt_w: constraints
                .iter()
                .map(|c| c.weight.max(0.0).sqrt())
                .collect(),
            nodes: constraints.iter().map(|c| c.node).collect(),
        }
    }
}

impl Residual for VectorStrokes {
    fn name(&self) -> &str {
        "strokes"
    }
    fn n_elements(&self) -> usize {
        2 * self.nodes.len()
    }
    fn arity(&self) -> usize {
        1
    }
    fn n_residuals(&self) -> usize {
        1
    }
    fn variables(&self, e: usize, out: &mut [u32]) {
        out[0] = self.block.index(self.nodes[e / 2], e % 2);
    }
    fn eval<D: Scalar>(&self, e: usize, x: &[D], r: &mut [D]) {
        let (k, c) = (e / 2, e % 2);
        r[0] = (x[0] - self.targets[k][c]) * self.sqrt_w[k];
    }
    fn is_linear(&self) -> bool {
        true
    }
}

impl HandJacobian for VectorStrokes {
    fn hand_jacobian(&self, e: usize, x: &[f64], r: &mut [f64], jac: &mut [f64]) {
        self.eval(e, x, r);
        jac[0] = self.sqrt_w[e / 2];
    }
}

/// The spec's `vector_strokes`: E_strokes of Eq. 6 on u.
pub const KIND: SimpleKind = SimpleKind {
    kind: "vector_strokes",
    equation: "Eq. 6 (E_strokes)",
    doc: "w_i |u_i - (cos theta_i, sin theta_i)|^2 at stroke pixels (the weight is w_strokes; weight = \"preset\" takes the --preset value)",
    stages: &["bend2d"],
    variables: &["u"],
    weight: WeightScale::PerPixel,
    build: |ctx| Ok(Box::new(VectorStrokes::new(ctx.block("u")?, ctx.constraints))),
};
