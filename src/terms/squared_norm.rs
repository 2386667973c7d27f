//! Squared norm of a block, sum_i |x_i|^2: the paper's E_beta (Eq. 5, on the beta block)
//! and the foreshortening regularizer eps_f (u_z^2 + v_z^2) of Eq. 4.

use crate::term::cross_field::{CrossFieldState, CrossFieldTerm, LocalQuadratic};
use crate::term::Scalar;
use crate::term::{HandJacobian, Residual};
use crate::term_kind::{SimpleKind, WeightScale};
use crate::variables::Block;

/// One element per variable of the block, residual x.
#[derive(Debug, Clone)]
pub struct SquaredNorm {
    name: String,
    block: Block,
}

impl SquaredNorm {
    pub fn new(name: &str, block: Block) -> Self {
        SquaredNorm {
            name: name.to_string(),
            block,
        }
    }
}

impl Residual for SquaredNorm {
    fn name(&self) -> &str {
        &self.name
    }
    fn n_elements(&self) -> usize {
        self.block.dim * self.block.n_nodes
    }
    fn arity(&self) -> usize {
        1
    }
    fn n_residuals(&self) -> usize {
        1
    }
    fn variables(&self, e: usize, out: &mut [u32]) {
        out[0] = (self.block.offset + e) as u32;
    }
    fn eval<D: Scalar>(&self, _e: usize, x: &[D], r: &mut [D]) {
        r[0] = x[0];
    }
    fn is_linear(&self) -> bool {
        true
    }
    fn cross_field(&self) -> Option<&dyn CrossFieldTerm> {
        Some(self)
    }
}

impl CrossFieldTerm for SquaredNorm {
    /// E_beta = sum beta_i^2 adds beta_k^2 (or alpha_k^2 on the alpha block).
    fn add_local(&self, _k: u32, state: &CrossFieldState, weight: f64, local: &mut LocalQuadratic) {
        if self.block == state.beta {
            local.a22 += weight;
        } else if self.block == state.alpha {
            local.a11 += weight;
        }
    }
}

impl HandJacobian for SquaredNorm {
    fn hand_jacobian(&self, _e: usize, x: &[f64], r: &mut [f64], jac: &mut [f64]) {
        r[0] = x[0];
        jac[0] = 1.0;
    }
}

/// The spec's `beta`: E_beta of Eq. 5.
pub const BETA_KIND: SimpleKind = SimpleKind {
    kind: "beta",
    equation: "Eq. 5 (E_beta)",
    doc: "sum_i beta_i^2: favours orthogonal crosses (the weight is w_beta; larger for quad meshing, Sec. 6)",
    stages: &["cross_field"],
    variables: &["beta"],
    weight: WeightScale::PerPixel,
    build: |ctx| Ok(Box::new(SquaredNorm::new("beta", ctx.block("beta")?))),
};

/// The spec's `foreshortening`: the minimal-foreshortening regularizer of Eq. 4, its weight
/// eps_f on the domain scaled to unit area (eps_f / A per pixel, docs/bend3d.md).
pub const FORESHORTENING_KIND: SimpleKind = SimpleKind {
    kind: "foreshortening",
    equation: "Eq. 4 (eps_f (u_z^2 + v_z^2))",
    doc: "minimal foreshortening; the weight is eps_f on the domain scaled to unit area (eps_f / A per pixel, docs/bend3d.md)",
    stages: &["bend3d"],
    variables: &["z"],
    weight: WeightScale::UnitArea,
    build: |ctx| Ok(Box::new(SquaredNorm::new("foreshortening", ctx.block("z")?))),
};

/// The spec's `frame_foreshortening`: eps_f (U_z^2 + V_z^2) of Eq. 4 on the full 3D cross
/// of the refine3d stage (the z components of the unit vectors: minimal foreshortening),
/// its weight on the domain scaled to unit area as bend3d's.
pub const FRAME_FORESHORTENING_KIND: SimpleKind = SimpleKind {
    kind: "frame_foreshortening",
    equation: "Eq. 4 (eps_f (U_z^2 + V_z^2)) on the full cross",
    doc: "minimal foreshortening of the unit U, V; the weight is eps_f on the domain scaled to unit area",
    stages: &["refine3d"],
    variables: &["U", "V"],
    weight: WeightScale::UnitArea,
    build: |ctx| {
        let stencils = crate::stencil::Stencils::nodes(ctx.graph);
        let blocks = [ctx.block("U")?, ctx.block("V")?];
        Ok(Box::new(crate::term::ClosureTerm::new(
            "frame_foreshortening",
            stencils,
            &blocks,
            |x, _| [x[2], x[5]],
        )))
    },
};
