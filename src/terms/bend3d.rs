//! E_bend3D of Eq. 4: int (N . grad_u V)^2 + (N . grad_v U)^2 dA over the z components
//! (u_z, v_z) of a 3D cross field whose image-plane parts (u, v) are held fixed, with
//! N = U x V (not normalized) and the hybrid covariant derivative of Sec. 5.3:
//! grad_u V = [dV/dx dV/dy] u, a 3x2 Jacobian of V times the 2D vector u.
//!
//! With u and v constant both residuals are affine in the z unknowns (N_x, N_y are linear
//! in u_z, v_z; N_z is constant; the z row of the Jacobian is linear in the neighbours'
//! v_z), so the term is linear and the assembler fills it once.
//!
//! Discretization as in [`super::bend2d`]: four quadrant stencils per node with one-sided
//! differences along the lattice directions, weight 1/4 each, only stencils inside the
//! mask (Neumann boundary), neighbour crosses brought into the node's chart by the edge's
//! transition function. The 3D cross transforms like the 2D one: a quarter turn maps
//! (U, V) to (V, -U).

use super::bend2d::{quadrants, Quadrant};
use crate::cross::transition::permute;
use crate::domain::PixelGraph;
use crate::term::AutoDiff;
use crate::term::{Residual, Scalar};
use crate::term_kind::{SimpleKind, WeightScale};
use crate::variables::Block;

/// The 3D BendField energy over a block `z` of 2 components per node: (u_z, v_z).
#[derive(Debug, Clone)]
pub struct Bend3d {
    z: Block,
    /// Fixed image-plane parts per node, in the node's chart.
    u: Vec<[f64; 2]>,
    v: Vec<[f64; 2]>,
    quads: Vec<Quadrant>,
    /// Lattice gradient matrix G (grad f = G (d1, d2)).
    grad: [[f64; 2]; 2],
    /// sqrt(cell area / 4): the quadrant weight inside the residual.
    scale: f64,
}

impl Bend3d {
    /// `u`, `v`: image-plane parts per node as (x, y) pairs, in each node's chart.
    pub fn new(graph: &PixelGraph, z: Block, u: &[f64], v: &[f64]) -> Self {
        let pairs = |a: &[f64]| a.chunks(2).map(|c| [c[0], c[1]]).collect();
        Bend3d {
            z,
            u: pairs(u),
            v: pairs(v),
            quads: quadrants(graph),
            grad: graph.lattice.gradient_matrix(),
            scale: (graph.lattice.cell_area() / 4.0).sqrt(),
        }
    }

    /// Derivative of the 3D field f along the 2D direction d at the quadrant's node.
    fn along<D: Scalar>(&self, q: &Quadrant, f: [[D; 3]; 3], d: [f64; 2]) -> [D; 3] {
        let g = self.grad;
        let mut out = [D::from(0.0); 3];
        for k in 0..3 {
            let d1 = (f[1][k] - f[0][k]) * q.s1;
            let d2 = (f[2][k] - f[0][k]) * q.s2;
            let gx = d1 * g[0][0] + d2 * g[0][1];
            let gy = d1 * g[1][0] + d2 * g[1][1];
            out[k] = gx * d[0] + gy * d[1];
        }
        out
    }
}

pub(crate) fn lift3<D: Scalar>(a: [f64; 2], z: D) -> [D; 3] {
    [D::from(a[0]), D::from(a[1]), z]
}

/// The quadrant's (u_z, v_z) unknowns at node, n1, n2: the 6 local variables of every
/// term over bend3d's block `z` on the quadrant stencils.
pub(crate) fn quadrant_z_variables(z: &Block, q: &Quadrant, out: &mut [u32]) {
    for (k, n) in [q.node, q.n1, q.n2].into_iter().enumerate() {
        out[2 * k] = z.index(n, 0);
        out[2 * k + 1] = z.index(n, 1);
    }
}

pub(crate) fn cross<D: Scalar>(a: [D; 3], b: [D; 3]) -> [D; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn dot<D: Scalar>(a: [D; 3], b: [D; 3]) -> D {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

impl Residual for Bend3d {
    fn name(&self) -> &str {
        "bend3d"
    }
    fn n_elements(&self) -> usize {
        self.quads.len()
    }
    fn arity(&self) -> usize {
        6
    }
    fn n_residuals(&self) -> usize {
        2
    }
    /// (u_z, v_z) at node, n1, n2.
    fn variables(&self, e: usize, out: &mut [u32]) {
        quadrant_z_variables(&self.z, &self.quads[e], out);
    }
    /// r = sqrt(A/4) (N . grad_u V, N . grad_v U) at the node, from one quadrant.
    fn eval<D: Scalar>(&self, e: usize, x: &[D], r: &mut [D]) {
        let q = &self.quads[e];
        let cross_at = |k: usize, n: u32| {
            let n = n as usize;
            (lift3(self.u[n], x[2 * k]), lift3(self.v[n], x[2 * k + 1]))
        };
        let (u0, v0) = cross_at(0, q.node);
        let (u1, v1) = {
            let (a, b) = cross_at(1, q.n1);
            permute(q.q1, a, b)
        };
        let (u2, v2) = {
            let (a, b) = cross_at(2, q.n2);
            permute(q.q2, a, b)
        };
        let n0 = cross(u0, v0);
        let i = q.node as usize;
        let dv_du = self.along(q, [v0, v1, v2], self.u[i]);
        let du_dv = self.along(q, [u0, u1, u2], self.v[i]);
        r[0] = dot(n0, dv_du) * self.scale;
        r[1] = dot(n0, du_dv) * self.scale;
    }
    fn is_linear(&self) -> bool {
        true
    }
}

/// The spec's `bend3d`: E_bend3D of Eq. 4 over (u_z, v_z), the image-plane parts fixed;
/// Jacobian by autodiff (the residuals are affine, so it is assembled once).
pub const KIND: SimpleKind = SimpleKind {
    kind: "bend3d",
    equation: "Eq. 4 (E_bend3D)",
    doc: "(N . grad_u V)^2 + (N . grad_v U)^2 over (u_z, v_z), image-plane parts fixed",
    stages: &["bend3d"],
    variables: &["z"],
    weight: WeightScale::PerPixel,
    build: |ctx| {
        Ok(Box::new(AutoDiff(Bend3d::new(
            ctx.graph,
            ctx.block("z")?,
            ctx.u,
            ctx.v,
        ))))
    },
};
