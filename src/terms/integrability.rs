//! Integrability priors on the normal field of bend3d (issue 13). The normals of a surface
//! z(x, y) are n ~ (-p, -q, 1) with (p, q) = grad z, and a unit field n is the normal field
//! of some surface exactly when it satisfies Frobenius' condition
//!
//!   n . (curl n) = 0,   for n = s (-p, -q, 1): n . curl n = s^2 (p_y - q_x),
//!
//! i.e. the implied gradient field (p, q) has no curl. With the image-plane parts (u, v) of
//! Eq. 4 fixed, each node's normal N = U x V keeps one degree of freedom along its branch
//! of U . V = 0 (its tilt), which E_bend3D determines only weakly; a scaled surface k z
//! stays integrable but breaks U . V = 0, so with the constraint the prior ties the tilts
//! of neighbouring nodes to one surface. Two forms ([`IntegrabilityForm`]):
//!
//! - `integrability`: n . curl n on the unit normals, weighted by n_z^2 through the formula
//!   itself (a normal error dn moves the slope by about dn / n_z^2, the weight of the
//!   `integrate` stage's `confident_slope`). Not linear (the normalization).
//! - `slope_curl`: p_y - q_x with (p, q) = -(N_x, N_y) / N_z. N_z = u x v is fixed and N_x,
//!   N_y are linear in (u_z, v_z), so it is affine, and it has no pull toward grazing
//!   normals (n_z^2 (p_y - q_x) shrinks as the normals tilt). Its weight per stencil is
//!   fixed from the 2D field: the smallest sin^2 of the angle between u and v over the three
//!   nodes (the projected cross degenerates where the normal grazes; for a unit orthogonal
//!   frame sin(u, v) >= n_z).
//!
//! Both on the quadrant stencils of [`super::bend2d`] (one-sided differences along the
//! lattice, weight sqrt(A/4) as [`super::bend3d`]). N = U x V does not change under the
//! cross's symmetries ((U, V) -> (V, -U), (-U, -V)), so neither needs the transitions.
//! Measured on the ground-truth scenes and the sketches in docs/refine3d.md
//! ("Integrability inside Eq. 4"): neither is in a shipped spec.

use super::bend2d::{quadrants, Quadrant};
use super::bend3d::{cross, lift3, quadrant_z_variables};
use crate::domain::PixelGraph;
use crate::error::Result;
use crate::term::{AutoDiff, Residual, Scalar, Term};
use crate::term_kind::{SimpleKind, StageContext, WeightScale};
use crate::variables::Block;

/// Which integrability residual [`Integrability`] evaluates.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IntegrabilityForm {
    /// Frobenius' n . curl n on the unit normals.
    Frobenius,
    /// The implied slopes' curl p_y - q_x, affine in (u_z, v_z).
    SlopeCurl,
}

/// An integrability prior over the block `z` = (u_z, v_z), the image-plane parts fixed.
#[derive(Debug, Clone)]
pub struct Integrability {
    form: IntegrabilityForm,
    z: Block,
    u: Vec<[f64; 2]>,
    v: Vec<[f64; 2]>,
    quads: Vec<Quadrant>,
    grad: [[f64; 2]; 2],
    /// Per quadrant: sqrt(A/4), times the fixed 2D weight for [`IntegrabilityForm::SlopeCurl`].
    weight: Vec<f64>,
}

/// sin^2 of the angle between a and b (0 for a zero vector).
fn sin2(a: [f64; 2], b: [f64; 2]) -> f64 {
    let c = a[0] * b[1] - a[1] * b[0];
    let l = (a[0] * a[0] + a[1] * a[1]) * (b[0] * b[0] + b[1] * b[1]);
    if l > 0.0 {
        c * c / l
    } else {
        0.0
    }
}

impl Integrability {
    /// `u`, `v`: image-plane parts per node as (x, y) pairs, in each node's chart.
    pub fn new(
        graph: &PixelGraph,
        z: Block,
        u: &[f64],
        v: &[f64],
        form: IntegrabilityForm,
    ) -> Self {
        let pairs = |a: &[f64]| a.chunks(2).map(|c| [c[0], c[1]]).collect::<Vec<[f64; 2]>>();
        let (u, v) = (pairs(u), pairs(v));
        let quads = quadrants(graph);
        let scale = (graph.lattice.cell_area() / 4.0).sqrt();
        let weight = quads
            .iter()
            .map(|q| match form {
                IntegrabilityForm::Frobenius => scale,
                IntegrabilityForm::SlopeCurl => {
                    let s = |n: u32| sin2(u[n as usize], v[n as usize]);
                    scale * s(q.node).min(s(q.n1)).min(s(q.n2))
                }
            })
            .collect();
        Integrability {
            form,
            z,
            u,
            v,
            quads,
            grad: graph.lattice.gradient_matrix(),
            weight,
        }
    }

    /// The lattice derivatives (d/dx, d/dy) of the per-node values f over the quadrant.
    fn derivatives<D: Scalar>(&self, q: &Quadrant, f: [D; 3]) -> (D, D) {
        let g = self.grad;
        let d1 = (f[1] - f[0]) * q.s1;
        let d2 = (f[2] - f[0]) * q.s2;
        (d1 * g[0][0] + d2 * g[0][1], d1 * g[1][0] + d2 * g[1][1])
    }
}

impl Residual for Integrability {
    fn name(&self) -> &str {
        match self.form {
            IntegrabilityForm::Frobenius => "integrability",
            IntegrabilityForm::SlopeCurl => "slope_curl",
        }
    }
    fn n_elements(&self) -> usize {
        self.quads.len()
    }
    fn arity(&self) -> usize {
        6
    }
    fn n_residuals(&self) -> usize {
        1
    }
    /// (u_z, v_z) at node, n1, n2.
    fn variables(&self, e: usize, out: &mut [u32]) {
        quadrant_z_variables(&self.z, &self.quads[e], out);
    }
    fn eval<D: Scalar>(&self, e: usize, x: &[D], r: &mut [D]) {
        let q = &self.quads[e];
        let w = self.weight[e];
        if w == 0.0 {
            r[0] = D::from(0.0);
            return;
        }
        // N = U x V at the three nodes, each in its own chart (N is the same in all).
        let nodes = [q.node, q.n1, q.n2];
        let big_n: [[D; 3]; 3] = std::array::from_fn(|k| {
            let n = nodes[k] as usize;
            cross(lift3(self.u[n], x[2 * k]), lift3(self.v[n], x[2 * k + 1]))
        });
        let comp = |f: &dyn Fn(&[D; 3]) -> D| -> [D; 3] { std::array::from_fn(|k| f(&big_n[k])) };
        r[0] = match self.form {
            IntegrabilityForm::Frobenius => {
                let unit = big_n.map(|a| {
                    let len = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
                    [a[0] / len, a[1] / len, a[2] / len]
                });
                let d = |c: usize| self.derivatives(q, [unit[0][c], unit[1][c], unit[2][c]]);
                let ((_, nx_y), (ny_x, _), (nz_x, nz_y)) = (d(0), d(1), d(2));
                let n0 = unit[0];
                n0[0] * nz_y - n0[1] * nz_x + n0[2] * (ny_x - nx_y)
            }
            IntegrabilityForm::SlopeCurl => {
                // The slopes (p, q) = -(N_x, N_y) / N_z at the three nodes.
                let slope_x = comp(&|a| -a[0] / a[2]);
                let slope_y = comp(&|a| -a[1] / a[2]);
                let (_, p_y) = self.derivatives(q, slope_x);
                let (q_x, _) = self.derivatives(q, slope_y);
                p_y - q_x
            }
        } * w;
    }
    fn is_linear(&self) -> bool {
        self.form == IntegrabilityForm::SlopeCurl
    }
}

fn build(ctx: &StageContext, form: IntegrabilityForm) -> Result<Box<dyn Term>> {
    let term = Integrability::new(ctx.graph, ctx.block("z")?, ctx.u, ctx.v, form);
    Ok(Box::new(AutoDiff(term)))
}

/// The spec's `integrability`: n . curl n over (u_z, v_z), the image-plane parts fixed.
pub const KIND: SimpleKind = SimpleKind {
    kind: "integrability",
    equation: "Frobenius' condition n . curl n = 0 (issue 13's integrability prior)",
    doc: "(n . curl n)^2 with n = U x V / |U x V|: the curl of the implied gradient field weighted by n_z^2, over (u_z, v_z)",
    stages: &["bend3d"],
    variables: &["z"],
    weight: WeightScale::PerPixel,
    build: |ctx| build(ctx, IntegrabilityForm::Frobenius),
};

/// The spec's `slope_curl`: (p_y - q_x)^2 of the implied slopes over (u_z, v_z), affine.
pub const SLOPE_CURL_KIND: SimpleKind = SimpleKind {
    kind: "slope_curl",
    equation: "curl of the implied gradient field, p_y - q_x (issue 13's integrability prior)",
    doc: "(p_y - q_x)^2 with (p, q) = -(N_x, N_y) / N_z, N = U x V, weighted by the smallest sin^2 of the 2D cross's angle over each stencil; affine in (u_z, v_z)",
    stages: &["bend3d"],
    variables: &["z"],
    weight: WeightScale::PerPixel,
    build: |ctx| build(ctx, IntegrabilityForm::SlopeCurl),
};
