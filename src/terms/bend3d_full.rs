//! The 3D bend energy of Eq. 2 with alpha = 0 over the whole 3D cross, the energy of the
//! refine3d stage: int (N . grad_U V)^2 + (N . grad_V U)^2 dA, N = U x V, with all six
//! components of U and V unknown (Eq. 4 fixes their image-plane parts).
//!
//! Why alpha = 0: with unit, orthogonal U and V, N . grad_U V is the geodesic torsion of
//! the streamlines of U (and -N . grad_V U that of V), which vanishes exactly on the
//! curvature lines of any surface (Sec. 5.2), so the true field is a zero of the energy
//! whatever its scene. The alpha terms (geodesic curvature) do not vanish there: on a
//! wave the curvature lines are not geodesics, so alpha > 0 would pull the truth away.
//! The regularization alpha plays in isotropic regions is left to the stroke and data
//! terms of the stage (`projected_strokes`, `projected_directions`).
//!
//! The derivative along U is taken in the image, as in Eq. 4: grad_U V = [dV/dx dV/dy] u
//! with u = (U_x, U_y), U's own projection (not a fixed 2D field). For a surface seen as a
//! height field over the image this is the exact 3D directional derivative: moving along
//! the tangent U moves by u in the image.
//!
//! The integral is over the image domain, as Eq. 4's; [`Bend3dFull::with_surface_area`]
//! integrates over the surface as Eq. 2 states (dA = dA_image / |N_z|, clamped at
//! [`MIN_NZ`]), which measured worse on the ground-truth cylinder (docs/refine3d.md).
//!
//! Discretization as in [`super::bend2d`] and [`super::bend3d`]: four quadrant stencils per
//! node, one-sided lattice differences, weight 1/4 each, neighbours brought into the
//! node's chart by the edges' transitions, which permute and negate (U, V) exactly as
//! (u, v).

use super::bend2d::{quadrants, Quadrant};
use crate::cross::transition::permute;
use crate::domain::PixelGraph;
use crate::term::{autodiff_jacobian, HandJacobian, Residual, Scalar};
use crate::term_kind::{SimpleKind, WeightScale};
use crate::variables::Block;

/// E_alpha=0 of Eq. 2 over blocks `uu`, `vv` (3 components each per node).
#[derive(Debug, Clone)]
pub struct Bend3dFull {
    uu: Block,
    vv: Block,
    quads: Vec<Quadrant>,
    /// Lattice gradient matrix G (grad f = G (d1, d2)).
    grad: [[f64; 2]; 2],
    /// sqrt(cell area / 4): the quadrant weight inside the residual.
    scale: f64,
    /// Integrate over the surface (dA = dA_image / |N_z|) rather than the image.
    surface_area: bool,
}

/// Smallest |N_z| the surface area element divides by (tilt below ~87 deg): silhouette
/// pixels would otherwise dominate the energy.
pub const MIN_NZ: f64 = 0.05;

impl Bend3dFull {
    pub fn new(graph: &PixelGraph, uu: Block, vv: Block) -> Self {
        assert!(
            uu.dim == 3 && vv.dim == 3,
            "the full 3D cross has 3D blocks"
        );
        Bend3dFull {
            uu,
            vv,
            quads: quadrants(graph),
            grad: graph.lattice.gradient_matrix(),
            scale: (graph.lattice.cell_area() / 4.0).sqrt(),
            surface_area: false,
        }
    }

    /// The same energy over the surface, Eq. 2's dA = dA_image / |N_z| (an option: it
    /// measured worse on the ground-truth cylinder, docs/refine3d.md).
    pub fn with_surface_area(self) -> Self {
        Bend3dFull {
            surface_area: true,
            ..self
        }
    }

    /// Derivative of the 3D field f (node, n1, n2 in the node's chart) along the image
    /// direction d.
    fn along<D: Scalar>(&self, q: &Quadrant, f: [[D; 3]; 3], d: [D; 2]) -> [D; 3] {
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

/// (U, V) of the quadrant's node, n1 and n2 from the local values [U0 V0 U1 V1 U2 V2], the
/// neighbours brought into the node's chart by their transitions.
fn frames_in_chart<D: Scalar>(q: &Quadrant, x: &[D]) -> [([D; 3], [D; 3]); 3] {
    let at = |k: usize| {
        let b = 6 * k;
        ([x[b], x[b + 1], x[b + 2]], [x[b + 3], x[b + 4], x[b + 5]])
    };
    let (a1, b1) = at(1);
    let (a2, b2) = at(2);
    [at(0), permute(q.q1, a1, b1), permute(q.q2, a2, b2)]
}

pub(crate) fn cross<D: Scalar>(a: [D; 3], b: [D; 3]) -> [D; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

pub(crate) fn dot<D: Scalar>(a: [D; 3], b: [D; 3]) -> D {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

impl Residual for Bend3dFull {
    fn name(&self) -> &str {
        "bend3d_full"
    }
    fn n_elements(&self) -> usize {
        self.quads.len()
    }
    fn arity(&self) -> usize {
        18
    }
    fn n_residuals(&self) -> usize {
        2
    }
    /// U then V at node, n1, n2: [U0 V0 U1 V1 U2 V2], 3 components each.
    fn variables(&self, e: usize, out: &mut [u32]) {
        let q = &self.quads[e];
        for (k, n) in [q.node, q.n1, q.n2].into_iter().enumerate() {
            for c in 0..3 {
                out[6 * k + c] = self.uu.index(n, c);
                out[6 * k + 3 + c] = self.vv.index(n, c);
            }
        }
    }
    /// r = sqrt(A/4) (N . grad_U V, N . grad_V U) at the node, from one quadrant.
    fn eval<D: Scalar>(&self, e: usize, x: &[D], r: &mut [D]) {
        let q = &self.quads[e];
        let [(u0, v0), (u1, v1), (u2, v2)] = frames_in_chart(q, x);
        let n0 = cross(u0, v0);
        let dv_du = self.along(q, [v0, v1, v2], [u0[0], u0[1]]);
        let du_dv = self.along(q, [u0, u1, u2], [v0[0], v0[1]]);
        let mut w = D::from(self.scale);
        if self.surface_area {
            // dA over S = dA_image / |N_z|: over the image, shrinking both projections
            // (tilting the frame away from the viewer) shrinks every residual; over S a
            // uniform shrink of (u, v) by s scales r^2 and |N_z| = |u x v| alike, by s^2.
            let nz = if n0[2].re() < 0.0 { -n0[2] } else { n0[2] };
            let nz = if nz.re() < MIN_NZ {
                D::from(MIN_NZ)
            } else {
                nz
            };
            w = w / nz.sqrt();
        }
        r[0] = dot(n0, dv_du) * w;
        r[1] = dot(n0, du_dv) * w;
    }
}

/// The image-plane weights (c1, c2) of a quadrant: along(f, d) = c1 (f1 - f0) + c2 (f2 - f0),
/// and their derivatives by d_x, d_y.
fn along_weights(g: [[f64; 2]; 2], q: &Quadrant, d: [f64; 2]) -> ([f64; 2], [[f64; 2]; 2]) {
    let dc = [
        [q.s1 * g[0][0], q.s1 * g[1][0]],
        [q.s2 * g[0][1], q.s2 * g[1][1]],
    ];
    let c = [0, 1].map(|i| dc[i][0] * d[0] + dc[i][1] * d[1]);
    (c, dc)
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// The hand Jacobian of the image measure (the hot case: the refine3d stage assembles it at
/// every step); the surface measure's clamp and square root go to autodiff. With
/// A = along(V, u0) = c1(u0) (v1 - v0) + c2(u0) (v2 - v0) and r0 = w (u0 x v0) . A:
///   dr0/dv1 = w c1 N0, dr0/dv2 = w c2 N0, dr0/dv0 = w (A x u0 - (c1 + c2) N0),
///   dr0/du0 = w (v0 x A + N0 . dA/du0), the last through c1, c2's dependence on u0's
///   projection; r1 likewise with u and v exchanged (N0 . B = v0 . (B x u0) ... below).
/// The neighbours' gradients go back to their own charts by the inverse transition.
impl HandJacobian for Bend3dFull {
    fn hand_jacobian(&self, e: usize, x: &[f64], r: &mut [f64], jac: &mut [f64]) {
        if self.surface_area {
            return autodiff_jacobian(self, e, x, r, jac);
        }
        let q = &self.quads[e];
        let [(u0, v0), (u1, v1), (u2, v2)] = frames_in_chart(q, x);
        let w = self.scale;
        let n0 = cross(u0, v0);
        let (cu, dcu) = along_weights(self.grad, q, [u0[0], u0[1]]);
        let (cv, dcv) = along_weights(self.grad, q, [v0[0], v0[1]]);
        let (dv1, dv2) = (sub(v1, v0), sub(v2, v0));
        let (du1, du2) = (sub(u1, u0), sub(u2, u0));
        let a = [0, 1, 2].map(|k| cu[0] * dv1[k] + cu[1] * dv2[k]);
        let b = [0, 1, 2].map(|k| cv[0] * du1[k] + cv[1] * du2[k]);
        r[0] = w * dot(n0, a);
        r[1] = w * dot(n0, b);
        // Gradients per residual: [u0, v0, u1, v1, u2, v2] in the node's chart.
        let mut g = [[[0.0; 3]; 6]; 2];
        // r0 = w u0 . (v0 x A) = w v0 . (A x u0).
        let (v0xa, axu0) = (cross(v0, a), cross(a, u0));
        // dA/du0_x, dA/du0_y: the weights' derivatives times the differences.
        let n_da = [0, 1].map(|j| {
            dot(
                n0,
                [0, 1, 2].map(|k| dcu[0][j] * dv1[k] + dcu[1][j] * dv2[k]),
            )
        });
        for k in 0..3 {
            g[0][0][k] = w * v0xa[k];
            g[0][1][k] = w * (axu0[k] - (cu[0] + cu[1]) * n0[k]);
            g[0][3][k] = w * cu[0] * n0[k];
            g[0][5][k] = w * cu[1] * n0[k];
        }
        g[0][0][0] += w * n_da[0];
        g[0][0][1] += w * n_da[1];
        // r1 = w u0 . (v0 x B) = w v0 . (B x u0).
        let (v0xb, bxu0) = (cross(v0, b), cross(b, u0));
        let n_db = [0, 1].map(|j| {
            dot(
                n0,
                [0, 1, 2].map(|k| dcv[0][j] * du1[k] + dcv[1][j] * du2[k]),
            )
        });
        for k in 0..3 {
            g[1][0][k] = w * (v0xb[k] - (cv[0] + cv[1]) * n0[k]);
            g[1][1][k] = w * bxu0[k];
            g[1][2][k] = w * cv[0] * n0[k];
            g[1][4][k] = w * cv[1] * n0[k];
        }
        g[1][1][0] += w * n_db[0];
        g[1][1][1] += w * n_db[1];
        for (row, gr) in g.iter().enumerate() {
            let out = &mut jac[row * 18..(row + 1) * 18];
            out[0..3].copy_from_slice(&gr[0]);
            out[3..6].copy_from_slice(&gr[1]);
            // (u_k, v_k) = permute(q_k, U_k, V_k): the gradient by (U_k, V_k) is the
            // inverse (transposed) signed permutation, permute(-q_k, .).
            for (slot, qk) in [(1usize, q.q1), (2, q.q2)] {
                let (gu, gv) = permute(-qk, gr[2 * slot], gr[2 * slot + 1]);
                out[6 * slot..6 * slot + 3].copy_from_slice(&gu);
                out[6 * slot + 3..6 * slot + 6].copy_from_slice(&gv);
            }
        }
    }
}

/// The spec's `bend3d_full`: Eq. 2 with alpha = 0 over all six components of (U, V);
/// hand Jacobian (tests/refine3d.rs compares it with autodiff).
pub const KIND: SimpleKind = SimpleKind {
    kind: "bend3d_full",
    equation: "Eq. 2, alpha = 0 (geodesic torsion of both families)",
    doc: "(N . grad_U V)^2 + (N . grad_V U)^2 over all six components of U and V, N = U x V, derivatives along the projections (u, v)",
    stages: &["refine3d"],
    variables: &["U", "V"],
    weight: WeightScale::PerPixel,
    build: |ctx| {
        Ok(Box::new(Bend3dFull::new(
            ctx.graph,
            ctx.block("U")?,
            ctx.block("V")?,
        )))
    },
};
