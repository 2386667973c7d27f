//! E_h of Eq. 6 in vector form for a cross field: sum over edges (i, j) of
//! |T_{p_ij}(u_i, v_i) - (u_j, v_j)|^2, the Frobenius smoothness of Sec. 6 with the
//! transition functions held fixed. One element per (edge, component) of the 2x2 pair.

use crate::cross::transition::permute;
use crate::domain::PixelGraph;
use crate::term::{HandJacobian, Residual, Scalar};
use crate::term_kind::{SimpleKind, WeightScale};
use crate::variables::Block;

/// Harmonic smoothness of a (u, v) cross field across transitions.
#[derive(Debug, Clone)]
pub struct CrossHarmonic {
    u: Block,
    v: Block,
    edges: Vec<[u32; 2]>,
    p: Vec<i32>,
}

impl CrossHarmonic {
    pub fn new(graph: &PixelGraph, u: Block, v: Block) -> Self {
        CrossHarmonic {
            u,
            v,
            edges: graph.edges().to_vec(),
            p: graph.transitions(),
        }
    }

    /// Element e = 4 edge + k: output component k of (u', v') = T_p(u_i, v_i) is a signed
    /// copy of one input component; returns (block index 0 = u / 1 = v, comp, sign) of it.
    fn source(&self, e: usize) -> (usize, usize, f64) {
        let (edge, k) = (e / 4, e % 4);
        let (which, comp) = (k / 2, k % 2);
        // permute on unit markers: u = +1 at slot 0, v = +1 at slot 1.
        let (a, b) = permute(self.p[edge], [1i32, 0], [0i32, 1]);
        let picked = if which == 0 { a } else { b };
        // picked[0] = +-1 means u, picked[1] = +-1 means v.
        if picked[0] != 0 {
            (0, comp, picked[0] as f64)
        } else {
            (1, comp, picked[1] as f64)
        }
    }
}

impl Residual for CrossHarmonic {
    fn name(&self) -> &str {
        "harmonic"
    }
    fn n_elements(&self) -> usize {
        4 * self.edges.len()
    }
    fn arity(&self) -> usize {
        2
    }
    fn n_residuals(&self) -> usize {
        1
    }
    fn variables(&self, e: usize, out: &mut [u32]) {
        let [i, j] = self.edges[e / 4];
        let (src_block, comp, _) = self.source(e);
        let k = e % 4;
        let blk = |b: usize| if b == 0 { self.u } else { self.v };
        out[0] = blk(src_block).index(i, comp);
        out[1] = blk(k / 2).index(j, k % 2);
    }
    fn eval<D: Scalar>(&self, e: usize, x: &[D], r: &mut [D]) {
        let (_, _, sign) = self.source(e);
        r[0] = x[0] * sign - x[1];
    }
    fn is_linear(&self) -> bool {
        true
    }
}

impl HandJacobian for CrossHarmonic {
    fn hand_jacobian(&self, e: usize, x: &[f64], r: &mut [f64], jac: &mut [f64]) {
        self.eval(e, x, r);
        jac[0] = self.source(e).2;
        jac[1] = -1.0;
    }
}

/// The spec's `cross_harmonic`: eps_h E_h of Eq. 6.
pub const KIND: SimpleKind = SimpleKind {
    kind: "cross_harmonic",
    equation: "Eq. 6 (eps_h E_h)",
    doc: "weak harmonic regularization |T_p(u_i, v_i) - (u_j, v_j)|^2 across the transitions (the weight is eps_h)",
    stages: &["bend2d"],
    variables: &["u", "v"],
    weight: WeightScale::PerPixel,
    build: |ctx| {
        Ok(Box::new(CrossHarmonic::new(
            ctx.graph,
            ctx.block("u")?,
            ctx.block("v")?,
        )))
    },
};
