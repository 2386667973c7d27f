//! E_strokes of Eq. 5 in angle form: sum_{i in S_c} w_i ((alpha_i + beta_i) - theta_i)^2.
//! Thanks to the transition functions the constraint always acts on phi_0 = alpha + beta.

use crate::term_kind::{SimpleKind, WeightScale};
use crate::term::{HandJacobian, Residual, Scalar};
use crate::terms::vector_strokes::StrokeConstraint;
use crate::variables::Block;

/// Pulls phi_0 = alpha + beta toward the stroke angle at each constrained node.
#[derive(Debug, Clone)]
pub struct AngleStrokes {
    alpha: Block,
    beta: Block,
    nodes: Vec<u32>,
    theta: Vec<f64>,
    sqrt_w: Vec<f64>,
}

impl AngleStrokes {
    pub fn new(alpha: Block, beta: Block, constraints: &[StrokeConstraint]) -> Self {
        AngleStrokes {
            alpha,
            beta,
            nodes: constraints.iter().map(|c| c.node).collect(),
            theta: constraints.iter().map(|c| c.theta).collect(),
            sqrt_w: constraints
                .iter()
                .map(|c| c.weight.max(0.0).sqrt())
                .collect(),
        }
    }
}

impl Residual for AngleStrokes {
    fn name(&self) -> &str {
        "strokes"
    }
    fn n_elements(&self) -> usize {
        self.nodes.len()
    }
    fn arity(&self) -> usize {
        2
    }
    fn n_residuals(&self) -> usize {
        1
    }
    fn variables(&self, e: usize, out: &mut [u32]) {
        out[0] = self.alpha.index(self.nodes[e], 0);
        out[1] = self.beta.index(self.nodes[e], 0);
    }
    fn eval<D: Scalar>(&self, e: usize, x: &[D], r: &mut [D]) {
        r[0] = (x[0] + x[1] - self.theta[e]) * self.sqrt_w[e];
    }
    fn is_linear(&self) -> bool {
        true
    }
}

impl HandJacobian for AngleStrokes {
    fn hand_jacobian(&self, e: usize, x: &[f64], r: &mut [f64], jac: &mut [f64]) {
        self.eval(e, x, r);
        jac[0] = self.sqrt_w[e];
        jac[1] = self.sqrt_w[e];
    }
}

/// The spec's `angle_strokes`: E_strokes of Eq. 5.
pub const KIND: SimpleKind = SimpleKind {
    kind: "angle_strokes",
    equation: "Eq. 5 (E_strokes)",
    doc: "w_i ((alpha_i + beta_i) - theta_i)^2 at stroke pixels (the weight is w_strokes)",
    stages: &["cross_field"],
    variables: &["alpha", "beta"],
    weight: WeightScale::PerPixel,
    build: |ctx| {
        Ok(Box::new(AngleStrokes::new(
            ctx.block("alpha")?,
            ctx.block("beta")?,
            ctx.constraints,
        )))
    },
};
