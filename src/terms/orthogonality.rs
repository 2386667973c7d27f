//! The orthogonality constraint of Eq. 4: U . V = u . v + u_z v_z = 0 at every node, with
//! the image-plane parts (u, v) fixed. Used as an equality constraint of a model (see
//! [`crate::solvers::augmented_lagrangian`]), one residual per node.

use crate::term::{HandJacobian, Residual, Scalar};
use crate::term_kind::SimpleConstraint;
use crate::variables::Block;

#[derive(Debug, Clone)]
pub struct Orthogonality {
    z: Block,
    /// u . v per node.
    dots: Vec<f64>,
}

impl Orthogonality {
    /// `u`, `v`: image-plane parts per node as (x, y) pairs.
    pub fn new(z: Block, u: &[f64], v: &[f64]) -> Self {
        let dots = u
            .chunks(2)
            .zip(v.chunks(2))
            .map(|(a, b)| a[0] * b[0] + a[1] * b[1])
            .collect();
        Orthogonality { z, dots }
    }
}

impl Residual for Orthogonality {
    fn name(&self) -> &str {
        "orthogonality"
    }
    fn n_elements(&self) -> usize {
        self.dots.len()
    }
    fn arity(&self) -> usize {
        2
    }
    fn n_residuals(&self) -> usize {
        1
    }
    fn variables(&self, e: usize, out: &mut [u32]) {
        out[0] = self.z.index(e as u32, 0);
        out[1] = self.z.index(e as u32, 1);
    }
    fn eval<D: Scalar>(&self, e: usize, x: &[D], r: &mut [D]) {
        r[0] = x[0] * x[1] + self.dots[e];
    }
}

impl HandJacobian for Orthogonality {
    fn hand_jacobian(&self, e: usize, x: &[f64], r: &mut [f64], jac: &mut [f64]) {
        r[0] = x[0] * x[1] + self.dots[e];
        jac[0] = x[1];
        jac[1] = x[0];
    }
}

/// The spec's constraint `orthogonality`: U . V = 0 at every node (Eq. 4).
pub const CONSTRAINT: SimpleConstraint = SimpleConstraint {
    kind: "orthogonality",
    equation: "Eq. 4 (U . V = 0)",
    doc: "u . v + u_z v_z = 0 per node: the lifted directions are orthogonal in 3D",
    stages: &["bend3d"],
    variables: &["z"],
    build: |ctx| Ok(Box::new(Orthogonality::new(ctx.block("z")?, ctx.u, ctx.v))),
};
