//! Alignment of the image-plane projection of a 3D direction with a 2D line: the stroke
//! constraint of Sec. 5.2 ("the 2D strokes locally align to the 2D projection of U or V")
//! and the weak data term toward the 2D BendField of the refine3d stage.
//!
//! Residual sqrt(w) (X_x t_y - X_y t_x) for a 3D vector X and a unit 2D direction t: the
//! cross product of (X_x, X_y) with t, zero when the projection is parallel to the line
//! (either sign: strokes are lines, mod pi). It is affine in X, so the term is assembled
//! once, and it measures the angle error times the projected length |P(X)|, which makes
//! strongly foreshortened vectors (whose image angle is ill-defined) count less.

use crate::term::{HandJacobian, Residual, Scalar};
use crate::term_kind::{SimpleKind, WeightScale};
use crate::variables::Block;

/// One element per (node, vector): the x and y variables of the vector, its target line
/// and sqrt(w).
#[derive(Debug, Clone)]
pub struct ProjectedAlignment {
    name: String,
    vars: Vec<[u32; 2]>,
    targets: Vec<[f64; 2]>,
    sqrt_w: Vec<f64>,
}

impl ProjectedAlignment {
    /// The projection of `block` at `nodes[k]` parallel to `directions[k]` (any length but
    /// zero; a zero direction gives no element), weight `weights[k]`.
    pub fn new(
        name: &str,
        block: Block,
        nodes: &[u32],
        directions: &[[f64; 2]],
        weights: &[f64],
    ) -> Self {
        let mut out = ProjectedAlignment {
            name: name.to_string(),
            vars: Vec::new(),
            targets: Vec::new(),
            sqrt_w: Vec::new(),
        };
        out.extend(block, nodes, directions, weights);
        out
    }

    /// Adds elements on another block (the data term holds both U and V).
    pub fn extend(
        &mut self,
        block: Block,
        nodes: &[u32],
        directions: &[[f64; 2]],
        weights: &[f64],
    ) {
        assert!(
            block.dim >= 2,
            "projected alignment needs x and y components"
        );
        for ((&n, d), &w) in nodes.iter().zip(directions).zip(weights) {
            let len = d[0].hypot(d[1]);
            if !(len > 1e-12) || !(w > 0.0) {
                continue;
            }
            self.vars.push([block.index(n, 0), block.index(n, 1)]);
            self.targets.push([d[0] / len, d[1] / len]);
            self.sqrt_w.push(w.sqrt());
        }
    }
}

impl Residual for ProjectedAlignment {
    fn name(&self) -> &str {
        &self.name
    }
    fn n_elements(&self) -> usize {
        self.vars.len()
    }
    fn arity(&self) -> usize {
        2
    }
    fn n_residuals(&self) -> usize {
        1
    }
    fn variables(&self, e: usize, out: &mut [u32]) {
        out.copy_from_slice(&self.vars[e]);
    }
    fn eval<D: Scalar>(&self, e: usize, x: &[D], r: &mut [D]) {
        let t = self.targets[e];
        r[0] = (x[0] * t[1] - x[1] * t[0]) * self.sqrt_w[e];
    }
    fn is_linear(&self) -> bool {
        true
    }
}

impl HandJacobian for ProjectedAlignment {
    fn hand_jacobian(&self, e: usize, x: &[f64], r: &mut [f64], jac: &mut [f64]) {
        self.eval(e, x, r);
        let t = self.targets[e];
        jac[0] = t[1] * self.sqrt_w[e];
        jac[1] = -t[0] * self.sqrt_w[e];
    }
}

/// The spec's `projected_strokes`: at every stroke pixel, the projection of U or V
/// parallel to (cos theta_i, sin theta_i) with the constraint's weight w_i. Which vector
/// carries the stroke is read from the stage's start (`StageContext::u`, `v`): the one
/// whose projection is closer to the stroke's line (U wherever the cross field's
/// transitions put the stroke on u, as Eq. 5 / 6 do; either on a field without them).
pub const STROKES_KIND: SimpleKind = SimpleKind {
    kind: "projected_strokes",
    equation: "Sec. 5.2 (strokes align to the projection of U or V)",
    doc: "w_i (X_x sin theta_i - X_y cos theta_i)^2 at stroke pixels, X the one of U, V whose start projection is closer to the stroke",
    stages: &["refine3d"],
    variables: &["U", "V"],
    weight: WeightScale::PerPixel,
    build: |ctx| {
        let (ub, vb) = (ctx.block("U")?, ctx.block("V")?);
        let mut term = ProjectedAlignment::new("projected_strokes", ub, &[], &[], &[]);
        for c in ctx.constraints {
            let t = [c.theta.cos(), c.theta.sin()];
            let k = c.node as usize;
            // |sin| of the angle between a start projection and the stroke line.
            let off = |f: &[f64]| {
                let (x, y) = (f.get(2 * k).copied().unwrap_or(0.0), f.get(2 * k + 1).copied().unwrap_or(0.0));
                (x * t[1] - y * t[0]).abs() / x.hypot(y).max(1e-300)
            };
            let block = if off(ctx.v) < off(ctx.u) { vb } else { ub };
            term.extend(block, &[c.node], &[t], &[c.weight.max(0.0)]);
        }
        Ok(Box::new(term))
    },
};

/// Pulls the projection (X_x, X_y) of a 3D vector toward a 2D target vector: residual
/// sqrt(w) ((X_x, X_y) - t), affine in X. Unlike [`ProjectedAlignment`] it holds the
/// projected length too, which the refine3d stage needs: a line residual alone vanishes
/// when the projection does, and so does the bend energy measured along it (the vector
/// turned toward the viewer is a zero of every term), so without it the stage drifts to
/// that degenerate frame (measured in docs/refine3d.md).
#[derive(Debug, Clone)]
pub struct ProjectedTarget {
    name: String,
    vars: Vec<[u32; 2]>,
    targets: Vec<[f64; 2]>,
}

impl ProjectedTarget {
    /// The projection of `block` at every node toward `targets` ((x, y) pairs per node).
    pub fn new(name: &str, block: Block, targets: &[f64]) -> Self {
        let mut out = ProjectedTarget {
            name: name.to_string(),
            vars: Vec::new(),
            targets: Vec::new(),
        };
        out.extend(block, targets);
        out
    }

    /// Adds the elements of another block (the data term holds both U and V).
    pub fn extend(&mut self, block: Block, targets: &[f64]) {
        assert!(
            block.dim >= 2,
            "a projected target needs x and y components"
        );
        for (n, t) in targets.chunks(2).enumerate().take(block.n_nodes) {
            self.vars
                .push([block.index(n as u32, 0), block.index(n as u32, 1)]);
            self.targets.push([t[0], t[1]]);
        }
    }
}

impl Residual for ProjectedTarget {
    fn name(&self) -> &str {
        &self.name
    }
    fn n_elements(&self) -> usize {
        self.vars.len()
    }
    fn arity(&self) -> usize {
        2
    }
    fn n_residuals(&self) -> usize {
        2
    }
    fn variables(&self, e: usize, out: &mut [u32]) {
        out.copy_from_slice(&self.vars[e]);
    }
    fn eval<D: Scalar>(&self, e: usize, x: &[D], r: &mut [D]) {
        let t = self.targets[e];
        r[0] = x[0] - t[0];
        r[1] = x[1] - t[1];
    }
    fn is_linear(&self) -> bool {
        true
    }
}

impl HandJacobian for ProjectedTarget {
    fn hand_jacobian(&self, e: usize, x: &[f64], r: &mut [f64], jac: &mut [f64]) {
        self.eval(e, x, r);
        jac.copy_from_slice(&[1.0, 0.0, 0.0, 1.0]);
    }
}

/// The spec's `projected_directions`: a weak pull of the projections (U_x, U_y), (V_x, V_y)
/// toward those of the stage's start: the 2D BendField's directions with bend3d's
/// foreshortening (Eq. 4 keeps u, v fixed, so the start's projections are parallel to
/// them). Its weight is on the domain scaled to unit area (as eps_f of Eq. 4), so its
/// balance with the scale-invariant bend energy does not depend on the resolution.
pub const DIRECTIONS_KIND: SimpleKind = SimpleKind {
    kind: "projected_directions",
    equation: "refine3d data term (toward the 2D BendField of Eq. 6 as lifted by Eq. 4)",
    doc: "|(U_x, U_y) - P(U_0)|^2 + |(V_x, V_y) - P(V_0)|^2 toward the start's projections (the 2D BendField's directions with bend3d's foreshortening); the weight is on the unit-area domain",
    stages: &["refine3d"],
    variables: &["U", "V"],
    weight: WeightScale::UnitArea,
    build: |ctx| {
        let mut term = ProjectedTarget::new("projected_directions", ctx.block("U")?, ctx.u);
        term.extend(ctx.block("V")?, ctx.v);
        Ok(Box::new(term))
    },
};
