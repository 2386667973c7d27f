//! The constraints of Sec. 5.2 on the full 3D cross: |U| = |V| = 1 and U . V = 0 at every
//! node (N = U x V then is the unit normal). Equality constraints of the refine3d model,
//! solved by [`crate::solvers::augmented_lagrangian`]; hand Jacobians (checked against
//! autodiff in tests/refine3d.rs).

use crate::term::{HandJacobian, Residual, Scalar};
use crate::term_kind::SimpleConstraint;
use crate::variables::Block;

/// Which of the frame's conditions a [`FrameConstraint`] states.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameCondition {
    /// |U|^2 - 1 and |V|^2 - 1: two residuals per node.
    UnitLength,
    /// U . V: one residual per node.
    Orthogonal,
}

/// Per node, U then V (6 local variables).
#[derive(Debug, Clone)]
pub struct FrameConstraint {
    uu: Block,
    vv: Block,
    condition: FrameCondition,
}

impl FrameConstraint {
    pub fn new(uu: Block, vv: Block, condition: FrameCondition) -> Self {
        assert!(uu.dim == 3 && vv.dim == 3, "the frame has 3D blocks");
        FrameConstraint { uu, vv, condition }
    }
}

impl Residual for FrameConstraint {
    fn name(&self) -> &str {
        match self.condition {
            FrameCondition::UnitLength => "unit_length",
            FrameCondition::Orthogonal => "frame_orthogonality",
        }
    }
    fn n_elements(&self) -> usize {
        self.uu.n_nodes
    }
    fn arity(&self) -> usize {
        6
    }
    fn n_residuals(&self) -> usize {
        match self.condition {
            FrameCondition::UnitLength => 2,
            FrameCondition::Orthogonal => 1,
        }
    }
    fn variables(&self, e: usize, out: &mut [u32]) {
        for c in 0..3 {
            out[c] = self.uu.index(e as u32, c);
            out[3 + c] = self.vv.index(e as u32, c);
        }
    }
    fn eval<D: Scalar>(&self, _e: usize, x: &[D], r: &mut [D]) {
        match self.condition {
            FrameCondition::UnitLength => {
                r[0] = x[0] * x[0] + x[1] * x[1] + x[2] * x[2] - 1.0;
                r[1] = x[3] * x[3] + x[4] * x[4] + x[5] * x[5] - 1.0;
            }
            FrameCondition::Orthogonal => r[0] = x[0] * x[3] + x[1] * x[4] + x[2] * x[5],
        }
    }
}

impl HandJacobian for FrameConstraint {
    fn hand_jacobian(&self, e: usize, x: &[f64], r: &mut [f64], jac: &mut [f64]) {
        self.eval(e, x, r);
        jac.fill(0.0);
        match self.condition {
            FrameCondition::UnitLength => {
                for c in 0..3 {
                    jac[c] = 2.0 * x[c];
                    jac[6 + 3 + c] = 2.0 * x[3 + c];
                }
            }
            FrameCondition::Orthogonal => {
                for c in 0..3 {
                    jac[c] = x[3 + c];
                    jac[3 + c] = x[c];
                }
            }
        }
    }
}

/// The spec's constraint `unit_length`: |U|^2 = |V|^2 = 1 per node (Sec. 5.2).
pub const UNIT_LENGTH: SimpleConstraint = SimpleConstraint {
    kind: "unit_length",
    equation: "Sec. 5.2 (|U| = |V| = 1)",
    doc: "|U|^2 - 1 = 0 and |V|^2 - 1 = 0 per node",
    stages: &["refine3d"],
    variables: &["U", "V"],
    build: |ctx| {
        Ok(Box::new(FrameConstraint::new(
            ctx.block("U")?,
            ctx.block("V")?,
            FrameCondition::UnitLength,
        )))
    },
};

/// The spec's constraint `frame_orthogonality`: U . V = 0 per node over all six
/// components (Sec. 5.2; Eq. 4's `orthogonality` holds the image-plane parts fixed).
pub const ORTHOGONALITY: SimpleConstraint = SimpleConstraint {
    kind: "frame_orthogonality",
    equation: "Sec. 5.2 (U . V = 0)",
    doc: "U . V = 0 per node over all six components",
    stages: &["refine3d"],
    variables: &["U", "V"],
    build: |ctx| {
        Ok(Box::new(FrameConstraint::new(
            ctx.block("U")?,
            ctx.block("V")?,
            FrameCondition::Orthogonal,
        )))
    },
};
