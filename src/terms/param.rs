//! The texture-mapping energy of Sec. 8 (after Bommes et al. 2009, for non-orthogonal
//! crosses with anisotropic sizing):
//!
//! E_param = int_I | [grad s, grad t]^T [u, v] - I_2 |^2 dA,
//!
//! discretized on the triangles of the pixel grid ([`crate::domain::triangles`]): on each
//! triangle grad s and grad t are constant (P1 elements), [u, v] is the mean of the
//! (combed) cross at its three nodes, and the four entries of the 2x2 matrix are the
//! residuals. Row c of the matrix only involves the c-th texture coordinate f = s or t, so
//! E_param is the sum of two terms, one per coordinate, each with one element per triangle
//! (3 variables, 2 residuals):
//!
//! r = [u, v]^T grad f - e_c,  grad f = G (d1, d2),
//!
//! with G the lattice gradient matrix and d1, d2 the triangle's forward differences. Both
//! are linear in the three node values, so each triangle stores its 2x3 matrix B with
//! r = B f - e_c once. The two terms have the same B, hence the same normal matrix: a
//! solver can factor it once for both coordinates. The weight should carry dA (a triangle
//! is half a cell).

use crate::domain::PixelTriangle;
use crate::error::Error;
use crate::term::Scalar;
use crate::term::{HandJacobian, Residual};
use crate::term_kind::{SimpleKind, WeightScale};
use crate::variables::Block;

/// The part of E_param that reads texture coordinate `coordinate` (0: s, 1: t) over a
/// list of triangles. `block` holds that coordinate: either both (dim 2, component
/// `coordinate` is read) or that one alone (dim 1).
#[derive(Debug, Clone)]
pub struct ParamGradient {
    block: Block,
    coordinate: usize,
    nodes: Vec<[u32; 3]>,
    /// Per triangle, B (row-major 2x3): r = B f - e_c.
    b: Vec<[f64; 6]>,
}

impl ParamGradient {
    /// `frames[k]` is the cross [u, v] of node k in the triangles' common chart (the combed
    /// field, already scaled to texture units); `grad` is the lattice gradient matrix G.
    ///
    /// # Panics
    /// If `coordinate` is not 0 or 1, or `block` has neither 1 nor 2 components.
    pub fn new(
        block: Block,
        coordinate: usize,
        triangles: &[PixelTriangle],
        frames: &[([f64; 2], [f64; 2])],
        grad: [[f64; 2]; 2],
    ) -> Self {
        assert!(coordinate < 2 && (block.dim == 1 || block.dim == 2));
        let mut nodes = Vec::with_capacity(triangles.len());
        let mut b = Vec::with_capacity(triangles.len());
        for t in triangles {
            let (mut u, mut v) = ([0.0; 2], [0.0; 2]);
            for &n in &t.nodes {
                let (un, vn) = frames[n as usize];
                for c in 0..2 {
                    u[c] += un[c] / 3.0;
                    v[c] += vn[c] / 3.0;
                }
            }
            // A = [u v]^T G maps (d1, d2) to the two residual rows.
            let a = [
                [
                    u[0] * grad[0][0] + u[1] * grad[1][0],
                    u[0] * grad[0][1] + u[1] * grad[1][1],
                ],
                [
                    v[0] * grad[0][0] + v[1] * grad[1][0],
                    v[0] * grad[0][1] + v[1] * grad[1][1],
                ],
            ];
            // (d1, d2) = sign (f1 - f0, f2 - f0) = C f with C = sign [[-1, 1, 0], [-1, 0, 1]].
            let s = t.sign();
            let mut bt = [0.0; 6];
            for row in 0..2 {
                bt[3 * row] = -s * (a[row][0] + a[row][1]);
                bt[3 * row + 1] = s * a[row][0];
                bt[3 * row + 2] = s * a[row][1];
            }
            nodes.push(t.nodes);
            b.push(bt);
        }
        ParamGradient {
            block,
            coordinate,
            nodes,
            b,
        }
    }
}

impl Residual for ParamGradient {
    fn name(&self) -> &str {
        ["param_s", "param_t"][self.coordinate]
    }
    fn n_elements(&self) -> usize {
        self.nodes.len()
    }
    fn arity(&self) -> usize {
        3
    }
    fn n_residuals(&self) -> usize {
        2
    }
    fn variables(&self, e: usize, out: &mut [u32]) {
        let comp = if self.block.dim == 2 {
            self.coordinate
        } else {
            0
        };
        for (o, &n) in out.iter_mut().zip(&self.nodes[e]) {
            *o = self.block.index(n, comp);
        }
    }
    fn eval<D: Scalar>(&self, e: usize, x: &[D], r: &mut [D]) {
        let (b, c) = (&self.b[e], self.coordinate);
        for row in 0..2 {
            let target = if row == c { 1.0 } else { 0.0 };
            r[row] = x[0] * b[3 * row] + x[1] * b[3 * row + 1] + x[2] * b[3 * row + 2] - target;
        }
    }
    fn is_linear(&self) -> bool {
        true
    }
}

impl HandJacobian for ParamGradient {
    fn hand_jacobian(&self, e: usize, x: &[f64], r: &mut [f64], jac: &mut [f64]) {
        let (b, c) = (&self.b[e], self.coordinate);
        for row in 0..2 {
            let target = if row == c { 1.0 } else { 0.0 };
            r[row] = x[0] * b[3 * row] + x[1] * b[3 * row + 1] + x[2] * b[3 * row + 2] - target;
        }
        jac[..6].copy_from_slice(b);
    }
}

/// The spec's `param`: E_param of Sec. 8 for the coordinate the param stage solves for, its
/// weight times the triangle area dA.
pub const KIND: SimpleKind = SimpleKind {
    kind: "param",
    equation: "Sec. 8 (E_param, after Bommes et al. 2009)",
    doc: "|[grad s, grad t]^T [u, v] - I|^2 dA on the grid's triangles: the texture coordinates follow the foreshortened cross",
    stages: &["param"],
    variables: &["st"],
    weight: WeightScale::TriangleArea,
    build: |ctx| {
        let data = ctx.param.ok_or_else(|| {
            Error::input(format!("term {}: E_param needs the param stage's triangles", ctx.name))
        })?;
        Ok(Box::new(ParamGradient::new(
            ctx.block("st")?,
            data.coordinate,
            data.triangles,
            data.frames,
            ctx.graph.lattice.gradient_matrix(),
        )))
    },
};
