//! E_bend2D of Eq. 3 / Eq. 6: int |grad_u v|^2 + |grad_v u|^2 dA, with the covariant
//! derivative grad_u v = (J v) u (Sec. 5.1) discretized by finite differences on the
//! lattice and the transition functions held fixed.
//!
//! Discretization: at each node, the four quadrant stencils (right-up, up-left, left-down,
//! down-right) that lie inside the mask each give one-sided differences along the two
//! lattice directions, and each counts with weight 1/4. Averaging the four quadrants makes
//! the discrete energy invariant under rotations of the image by 90 degrees (a single
//! forward stencil is not), and using only stencils inside the mask is the Neumann
//! boundary of Sec. 6. Neighbour values are first expressed in the node's chart with the
//! edge's transition function.
//!
//! Three residual modes serve the three solvers compared in docs/: the true bilinear
//! residuals (Gauss-Newton / Levenberg-Marquardt), and the two readings of the paper's
//! iterated quadratic approximation, where either the direction fields (u in grad_u v and
//! v in grad_v u) or the differentiated fields are frozen at the previous iterate.

use crate::cross::transition::{into_chart_of, permute};
use crate::domain::{PixelGraph, NONE};
use crate::term::{HandJacobian, Residual, Scalar};
use crate::term_kind::{SimpleKind, WeightScale};
use crate::variables::Block;

/// Which factor of the bilinear residual is a constant.
#[derive(Debug, Clone, PartialEq)]
pub enum Bend2dMode {
    /// Both factors are unknowns: grad_u v with u and v variables.
    Bilinear,
    /// The direction fields are frozen: grad_{u0} v + grad_{v0} u, linear in (u, v).
    FrozenDirections {
        u0: Vec<[f64; 2]>,
        v0: Vec<[f64; 2]>,
    },
    /// The differentiated fields are frozen: (J v0) u + (J u0) v, linear in (u, v).
    FrozenDerivatives {
        u0: Vec<[f64; 2]>,
        v0: Vec<[f64; 2]>,
    },
}

/// One quadrant stencil at a node: neighbours along the two lattice directions, the sign
/// of each one-sided difference and the transition into the node's chart.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Quadrant {
    pub node: u32,
    pub n1: u32,
    pub n2: u32,
    pub s1: f64,
    pub s2: f64,
    pub q1: i32,
    pub q2: i32,
}

/// The quadrant stencils of every node that has them (directions: 0 right, 1 up,
/// 2 left, 3 down; quadrants (0,1), (2,1), (2,3), (0,3)).
pub fn quadrants(graph: &PixelGraph) -> Vec<Quadrant> {
    let (nb, ne) = (graph.neighbours(), graph.node_edges());
    let mut out = Vec::new();
    for i in 0..graph.n_nodes() {
        for (dx, dy) in [(0usize, 1usize), (2, 1), (2, 3), (0, 3)] {
            let (a, b) = (nb[i][dx], nb[i][dy]);
            if a == NONE || b == NONE {
                continue;
            }
            let (ea, eb) = (ne[i][dx], ne[i][dy]);
            let first = |e: u32| graph.edges()[e as usize][0] == i as u32;
            out.push(Quadrant {
                node: i as u32,
                n1: a,
                n2: b,
                s1: if dx == 0 { 1.0 } else { -1.0 },
                s2: if dy == 1 { 1.0 } else { -1.0 },
                q1: into_chart_of(first(ea), graph.transition(ea).p),
                q2: into_chart_of(first(eb), graph.transition(eb).p),
            });
        }
    }
    out
}

/// The 2D BendField energy over blocks `u`, `v` (2 components each). A [`crate::term::Term`]
/// through its hand-written Jacobian ([`HandJacobian`]), the hot term of Eq. 6.
#[derive(Debug, Clone)]
pub struct Bend2d {
    u: Block,
    v: Block,
    quads: Vec<Quadrant>,
    /// Lattice gradient matrix G (grad f = G (d1, d2)) times sqrt(cell area / 4).
    grad: [[f64; 2]; 2],
    scale: f64,
    mode: Bend2dMode,
}

impl Bend2d {
    pub fn new(graph: &PixelGraph, u: Block, v: Block, mode: Bend2dMode) -> Self {
        Bend2d {
            u,
            v,
            quads: quadrants(graph),
            grad: graph.lattice.gradient_matrix(),
            scale: (graph.lattice.cell_area() / 4.0).sqrt(),
            mode,
        }
    }

    /// The same stencils with another mode (cheap: the stencils are copied, not rebuilt).
    pub fn with_mode(&self, mode: Bend2dMode) -> Self {
        Bend2d {
            mode,
            ..self.clone()
        }
    }

    /// (Jacobian of f) times d: the derivative of field f along d, from the node value and
    /// the two neighbour values already in the node's chart.
    fn along<D: Scalar>(
        &self,
        q: &Quadrant,
        f0: [D; 2],
        f1: [D; 2],
        f2: [D; 2],
        d: [D; 2],
    ) -> [D; 2] {
        let g = self.grad;
        let mut out = [D::from(0.0); 2];
        for k in 0..2 {
            let d1 = (f1[k] - f0[k]) * q.s1;
            let d2 = (f2[k] - f0[k]) * q.s2;
            let gx = d1 * g[0][0] + d2 * g[0][1];
            let gy = d1 * g[1][0] + d2 * g[1][1];
            out[k] = gx * d[0] + gy * d[1];
        }
        out
    }
}

fn c2<D: Scalar>(a: [f64; 2]) -> [D; 2] {
    a.map(D::from)
}

impl Residual for Bend2d {
    fn name(&self) -> &str {
        "bend2d"
    }
    fn n_elements(&self) -> usize {
        self.quads.len()
    }
    fn arity(&self) -> usize {
        12
    }
    fn n_residuals(&self) -> usize {
        4
    }
    /// u then v at node, n1, n2: [u0x u0y v0x v0y  u1x u1y v1x v1y  u2x u2y v2x v2y].
    fn variables(&self, e: usize, out: &mut [u32]) {
        let q = &self.quads[e];
        for (k, n) in [q.node, q.n1, q.n2].into_iter().enumerate() {
            out[4 * k] = self.u.index(n, 0);
            out[4 * k + 1] = self.u.index(n, 1);
            out[4 * k + 2] = self.v.index(n, 0);
            out[4 * k + 3] = self.v.index(n, 1);
        }
    }
    fn eval<D: Scalar>(&self, e: usize, x: &[D], r: &mut [D]) {
        let q = &self.quads[e];
        let get = |k: usize| ([x[4 * k], x[4 * k + 1]], [x[4 * k + 2], x[4 * k + 3]]);
        let (u0, v0) = get(0);
        let (u1, v1) = {
            let (a, b) = get(1);
            permute(q.q1, a, b)
        };
        let (u2, v2) = {
            let (a, b) = get(2);
            permute(q.q2, a, b)
        };
        let (dv_du, du_dv) = match &self.mode {
            Bend2dMode::Bilinear => (self.along(q, v0, v1, v2, u0), self.along(q, u0, u1, u2, v0)),
            Bend2dMode::FrozenDirections { u0: uf, v0: vf } => {
                let i = q.node as usize;
                (
                    self.along(q, v0, v1, v2, c2(uf[i])),
                    self.along(q, u0, u1, u2, c2(vf[i])),
                )
            }
            Bend2dMode::FrozenDerivatives { u0: uf, v0: vf } => {
                let frozen =
                    |f: &Vec<[f64; 2]>, g: &Vec<[f64; 2]>, n: u32, t: i32, first: bool| -> [D; 2] {
                        let (a, b) = permute(t, f[n as usize], g[n as usize]);
                        c2(if first { a } else { b })
                    };
                let (fv0, fv1, fv2) = (
                    c2(vf[q.node as usize]),
                    frozen(uf, vf, q.n1, q.q1, false),
                    frozen(uf, vf, q.n2, q.q2, false),
                );
                let (fu0, fu1, fu2) = (
                    c2(uf[q.node as usize]),
                    frozen(uf, vf, q.n1, q.q1, true),
                    frozen(uf, vf, q.n2, q.q2, true),
                );
                (
                    self.along(q, fv0, fv1, fv2, u0),
                    self.along(q, fu0, fu1, fu2, v0),
                )
            }
        };
        r[0] = dv_du[0] * self.scale;
        r[1] = dv_du[1] * self.scale;
        r[2] = du_dv[0] * self.scale;
        r[3] = du_dv[1] * self.scale;
    }
    fn is_linear(&self) -> bool {
        !matches!(self.mode, Bend2dMode::Bilinear)
    }
}

/// For a transition q, where each chart value of a neighbour comes from: (local slot of the
/// raw vector, sign) for the chart u and the chart v (local slot 0 = raw u, 2 = raw v).
fn chart_sources(q: i32) -> [(usize, f64); 2] {
    // permute on unit markers, as in CrossHarmonic: [+-1, 0] is raw u, [0, +-1] raw v.
    let (a, b) = permute(q, [1i32, 0], [0i32, 1]);
    let src = |m: [i32; 2]| {
        if m[0] != 0 {
            (0, m[0] as f64)
        } else {
            (2, m[1] as f64)
        }
    };
    [src(a), src(b)]
}

/// c(d) = (s1 (G^T d)_0, s2 (G^T d)_1): (J f) d = c_1 (f1 - f0) + c_2 (f2 - f0) per
/// component of f.
fn direction_weights(g: &[[f64; 2]; 2], q: &Quadrant, d: [f64; 2]) -> [f64; 2] {
    [
        q.s1 * (g[0][0] * d[0] + g[1][0] * d[1]),
        q.s2 * (g[0][1] * d[0] + g[1][1] * d[1]),
    ]
}

/// Lattice gradient of component k of f: G (s1 (f1 - f0), s2 (f2 - f0)), the derivative of
/// (J f) d with respect to d.
fn field_gradient(g: &[[f64; 2]; 2], q: &Quadrant, f: &[[f64; 2]; 3], k: usize) -> [f64; 2] {
    let d1 = (f[1][k] - f[0][k]) * q.s1;
    let d2 = (f[2][k] - f[0][k]) * q.s2;
    [g[0][0] * d1 + g[0][1] * d2, g[1][0] * d1 + g[1][1] * d2]
}

impl HandJacobian for Bend2d {
    /// The residual pair sc (J f) d is linear in f (weights [`direction_weights`]) and in d
    /// (weights [`field_gradient`]); which of f and d are unknowns depends on the mode. The
    /// Jacobian is first written in chart coordinates (node u, v, then each neighbour's
    /// u, v in the node's chart), then mapped to the raw variables through the transitions.
    fn hand_jacobian(&self, e: usize, x: &[f64], r: &mut [f64], jac: &mut [f64]) {
        // The residuals from eval, so that they match the energies bit for bit.
        self.eval(e, x, r);
        let q = &self.quads[e];
        let at = |k: usize| [x[k], x[k + 1]];
        let src = [chart_sources(q.q1), chart_sources(q.q2)];
        // Chart values [node, n1, n2] of u and v.
        let mut cu = [at(0); 3];
        let mut cv = [at(2); 3];
        for n in 0..2 {
            let base = 4 * (n + 1);
            let [(su, gu), (sv, gv)] = src[n];
            cu[n + 1] = at(base + su).map(|c| c * gu);
            cv[n + 1] = at(base + sv).map(|c| c * gv);
        }
        // (differentiated field, direction, field is unknown, direction is unknown) for
        // residual pair 0 (grad_u v) and pair 1 (grad_v u).
        let (node, n1, n2) = (q.node as usize, q.n1 as usize, q.n2 as usize);
        let frozen_pair =
            |f: &Vec<[f64; 2]>, g: &Vec<[f64; 2]>, n: usize, t: i32| permute(t, f[n], g[n]);
        let pairs: [([[f64; 2]; 3], [f64; 2], bool, bool); 2] = match &self.mode {
            Bend2dMode::Bilinear => [(cv, cu[0], true, true), (cu, cv[0], true, true)],
            Bend2dMode::FrozenDirections { u0, v0 } => {
                [(cv, u0[node], true, false), (cu, v0[node], true, false)]
            }
            Bend2dMode::FrozenDerivatives { u0, v0 } => {
                let (a1, b1) = frozen_pair(u0, v0, n1, q.q1);
                let (a2, b2) = frozen_pair(u0, v0, n2, q.q2);
                [
                    ([v0[node], b1, b2], cu[0], false, true),
                    ([u0[node], a1, a2], cv[0], false, true),
                ]
            }
        };
        // Chart columns: u at 0, v at 2 of each of the 3 nodes (node 4 k + 0 / 2).
        let mut jc = [[0.0f64; 12]; 4];
        let sc = self.scale;
        for (p, (f, d, f_free, d_free)) in pairs.iter().enumerate() {
            // Pair 0 differentiates v along u, pair 1 u along v.
            let (f_col, d_col) = if p == 0 { (2, 0) } else { (0, 2) };
            let c = direction_weights(&self.grad, q, *d);
            for k in 0..2 {
                let row = 2 * p + k;
                if *f_free {
                    jc[row][f_col + k] = -sc * (c[0] + c[1]);
                    jc[row][4 + f_col + k] = sc * c[0];
                    jc[row][8 + f_col + k] = sc * c[1];
                }
                if *d_free {
                    let gk = field_gradient(&self.grad, q, f, k);
                    jc[row][d_col] += sc * gk[0];
                    jc[row][d_col + 1] += sc * gk[1];
                }
            }
        }
        // Raw columns: the node's are the chart's; a neighbour's chart u (v) is a signed
        // copy of its raw u or v.
        for row in 0..4 {
            let out = &mut jac[row * 12..(row + 1) * 12];
            out[..4].copy_from_slice(&jc[row][..4]);
            for n in 0..2 {
                let base = 4 * (n + 1);
                let [(su, gu), (sv, gv)] = src[n];
                for k in 0..2 {
                    out[base + su + k] = gu * jc[row][base + k];
                    out[base + sv + k] = gv * jc[row][base + 2 + k];
                }
            }
        }
    }
}

/// The spec's `bend2d`: E_bend2D of Eq. 3 / Eq. 6 with its true bilinear residuals (the
/// frozen solvers of the bend2d stage replace it by its quadratic approximations).
pub const KIND: SimpleKind = SimpleKind {
    kind: "bend2d",
    equation: "Eq. 3 / Eq. 6 (E_bend2D)",
    doc: "|grad_u v|^2 + |grad_v u|^2: u smooth along the streamlines of v and vice versa",
    stages: &["bend2d"],
    variables: &["u", "v"],
    weight: WeightScale::PerPixel,
    build: |ctx| {
        Ok(Box::new(Bend2d::new(
            ctx.graph,
            ctx.block("u")?,
            ctx.block("v")?,
            Bend2dMode::Bilinear,
        )))
    },
};
