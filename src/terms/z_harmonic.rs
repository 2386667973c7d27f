//! Harmonic smoothness of the z components of a 3D cross: sum over edges (i, j) of
//! |T_{p_ij}(u_z, v_z)_i - (u_z, v_z)_j|^2, the E_h of Eq. 6 applied to the unknowns of
//! Eq. 4. Not an energy of the paper's Algorithm: it stands in for E_bend3D in the
//! harmonic-only comparison of Fig. 14 (`energies/harmonic.toml`). The 3D cross transforms
//! like the 2D one (a quarter turn maps (U, V) to (V, -U)), so the transition acts on
//! (u_z, v_z) as it acts on (u, v).

use crate::cross::transition::permute;
use crate::domain::PixelGraph;
use crate::term::{HandJacobian, Residual, Scalar};
use crate::term_kind::{SimpleKind, WeightScale};
use crate::variables::Block;

/// Harmonic smoothness of a block `z` holding (u_z, v_z) per node, across transitions.
#[derive(Debug, Clone)]
pub struct ZHarmonic {
    z: Block,
    edges: Vec<[u32; 2]>,
    p: Vec<i32>,
}

impl ZHarmonic {
    pub fn new(graph: &PixelGraph, z: Block) -> Self {
        ZHarmonic {
            z,
            edges: graph.edges().to_vec(),
            p: graph.transitions(),
        }
    }

    /// Element e = 2 edge + k: component k (0 = u_z, 1 = v_z) of T_p(z_i) is a signed copy
    /// of one component of z_i; returns (that component, sign).
    fn source(&self, e: usize) -> (usize, f64) {
        let (edge, k) = (e / 2, e % 2);
        let (a, b) = permute(self.p[edge], [1i32, 0], [0i32, 1]);
        let picked = if k == 0 { a } else { b };
        if picked[0] != 0 {
            (0, picked[0] as f64)
        } else {
            (1, picked[1] as f64)
        }
    }
}

impl Residual for ZHarmonic {
    fn name(&self) -> &str {
        "z_harmonic"
    }
    fn n_elements(&self) -> usize {
        2 * self.edges.len()
    }
    fn arity(&self) -> usize {
        2
    }
    fn n_residuals(&self) -> usize {
        1
    }
    fn variables(&self, e: usize, out: &mut [u32]) {
        let [i, j] = self.edges[e / 2];
        out[0] = self.z.index(i, self.source(e).0);
        out[1] = self.z.index(j, e % 2);
    }
    fn eval<D: Scalar>(&self, e: usize, x: &[D], r: &mut [D]) {
        r[0] = x[0] * self.source(e).1 - x[1];
    }
    fn is_linear(&self) -> bool {
        true
    }
}

impl HandJacobian for ZHarmonic {
    fn hand_jacobian(&self, e: usize, x: &[f64], r: &mut [f64], jac: &mut [f64]) {
        self.eval(e, x, r);
        jac[0] = self.source(e).1;
        jac[1] = -1.0;
    }
}

/// The spec's `z_harmonic`: E_h on (u_z, v_z), the bend3d stage of the harmonic-only
/// comparison of Fig. 14.
pub const KIND: SimpleKind = SimpleKind {
    kind: "z_harmonic",
    equation: "Eq. 6 (E_h) on the unknowns of Eq. 4",
    doc: "harmonic smoothness of (u_z, v_z) across transitions; replaces E_bend3D in the harmonic-only comparison of Fig. 14",
    stages: &["bend3d"],
    variables: &["z"],
    weight: WeightScale::PerPixel,
    build: |ctx| Ok(Box::new(ZHarmonic::new(ctx.graph, ctx.block("z")?))),
};
