//! E_strokes of Eq. 5 in angle form: sum_{i in S_c} w_i ((alpha_i + beta_i) - theta_i)^2.
//! Thanks to the transition functions the constraint always acts on phi_0 = alpha + beta.

use crate::term::cross_field::{CrossFieldState, CrossFieldTerm, LocalQuadratic};
use crate::term::{HandJacobian, Residual, Scalar};
use crate::term_kind::{SimpleKind, WeightScale};
use crate::terms::vector_strokes::StrokeConstraint;
use crate::variables::Block;

/// Pulls phi_0 = alpha + beta toward the stroke angle at each constrained node.
#[derive(Debug, Clone)]
pub struct AngleStrokes {
    alpha: Block,
    beta: Block,
    nodes: Vec<u32>,
    theta: Vec<f64>,
    /// w_i (negative weights count as 0) and its square root, the residual's factor.
    w: Vec<f64>,
    sqrt_w: Vec<f64>,
    /// The constraints of node n are `by_node[node_start[n]..node_start[n + 1]]`, for the
    /// node-local systems of the greedy solver.
    node_start: Vec<u32>,
    by_node: Vec<u32>,
}

impl AngleStrokes {
    pub fn new(alpha: Block, beta: Block, constraints: &[StrokeConstraint]) -> Self {
        let w: Vec<f64> = constraints.iter().map(|c| c.weight.max(0.0)).collect();
        // Counting sort of the constraints by node.
        let mut node_start = vec![0u32; alpha.n_nodes + 1];
        for c in constraints {
            node_start[c.node as usize + 1] += 1;
        }
        for n in 0..alpha.n_nodes {
            node_start[n + 1] += node_start[n];
        }
        let mut fill = node_start.clone();
        let mut by_node = vec![0u32; constraints.len()];
        for (k, c) in constraints.iter().enumerate() {
            by_node[fill[c.node as usize] as usize] = k as u32;
            fill[c.node as usize] += 1;
        }
        AngleStrokes {
            alpha,
            beta,
            nodes: constraints.iter().map(|c| c.node).collect(),
            theta: constraints.iter().map(|c| c.theta).collect(),
            sqrt_w: w.iter().map(|w| w.sqrt()).collect(),
            w,
            node_start,
            by_node,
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
    fn cross_field(&self) -> Option<&dyn CrossFieldTerm> {
        Some(self)
    }
}

impl CrossFieldTerm for AngleStrokes {
    /// w_i ((alpha_k + beta_k) - theta_i)^2 for each constraint i at node k.
    fn add_local(&self, k: u32, _state: &CrossFieldState, weight: f64, local: &mut LocalQuadratic) {
        let range = self.node_start[k as usize] as usize..self.node_start[k as usize + 1] as usize;
        for &i in &self.by_node[range] {
            let c = weight * self.w[i as usize];
            local.a11 += c;
            local.a12 += c;
            local.a22 += c;
            local.b1 += c * self.theta[i as usize];
            local.b2 += c * self.theta[i as usize];
        }
    }

    /// Every constrained node, with phi_0 = alpha = theta (beta = 0).
    fn anchors(&self) -> Vec<(u32, f64)> {
        self.nodes
            .iter()
            .copied()
            .zip(self.theta.iter().copied())
            .collect()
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
