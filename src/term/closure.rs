//! Terms written as closures, in the style of TinyAD: the element's local unknowns in,
//! an array of residuals out; arity, variable indices and Jacobians follow.
//!
//! For a stencil of width w and blocks b_1..b_B of dims d_1..d_B, element e reads
//! n = w (d_1 + ... + d_B) local unknowns, ordered node by node of the element, then
//! block by block, then component:
//!
//! x = [b_1(v_1), .., b_B(v_1), b_1(v_2), .., b_B(v_w)],  b(v) = [b(v).0, .., b(v).(d-1)].
//!
//! For an edge [i, j] and blocks [u, v] of dim 2: [u_i.x, u_i.y, v_i.x, v_i.y, u_j.x,
//! u_j.y, v_j.x, v_j.y]. The closure returns r_e(x) as `[Dual64; M]`, so the term has M
//! residuals per element and energy `weight * sum_e |r_e(x_e)|^2`.
//!
//! Closures cannot be generic over the number type, so they are written for [`Dual64`]
//! and derivatives come from forward mode: J[:, k] = eps part of r(x + eps e_k), one
//! evaluation per local unknown (as [`super::autodiff_jacobian`]). A whole-gradient dual
//! (`DualSVec64<N>`) would need the arity at compile time, but it follows from the
//! stencil width and the blocks at run time. Values are evaluated with eps = 0.
//!
//! Per-element data (targets, weights, directions) enters by capture, looked up with
//! [`ElementContext::id`] or [`ElementContext::element`]. For a hand-written Jacobian,
//! implement [`super::Residual`] and [`super::HandJacobian`] instead.

use super::{Term, MAX_ARITY};
use crate::stencil::Stencils;
use crate::variables::Block;
use num_dual::Dual64;

/// Which element a closure is evaluating.
#[derive(Debug, Clone, Copy)]
pub struct ElementContext<'a> {
    /// Index of the element in its [`Stencils`].
    pub element: usize,
    /// The node or edge the element was built from ([`Stencils::id`]).
    pub id: u32,
    /// The element's nodes ([`Stencils::element`]).
    pub nodes: &'a [u32],
}

/// A [`Term`] from a closure `f(x, ctx) -> [Dual64; M]` over stencil elements; see the
/// module doc for the layout of `x`.
pub struct ClosureTerm<F, const M: usize> {
    name: String,
    stencils: Stencils,
    blocks: Vec<Block>,
    arity: usize,
    f: F,
}

impl<F, const M: usize> ClosureTerm<F, M>
where
    F: Fn(&[Dual64], ElementContext<'_>) -> [Dual64; M] + Send + Sync,
{
    /// The term `f` over `stencils`, reading `blocks` at every node of an element.
    ///
    /// Panics if the arity or M exceeds [`MAX_ARITY`] or a stencil node lies outside a
    /// block (a programming error, like a wrong stencil buffer).
    pub fn new(name: &str, stencils: Stencils, blocks: &[Block], f: F) -> Self {
        let arity = stencils.width() * blocks.iter().map(|b| b.dim).sum::<usize>();
        assert!(
            arity <= MAX_ARITY && M <= MAX_ARITY,
            "term {name}: {arity} unknowns and {M} residuals per element, at most {MAX_ARITY}"
        );
        let n_nodes = (0..stencils.len())
            .flat_map(|e| stencils.element(e))
            .map(|&n| n as usize + 1)
            .max()
            .unwrap_or(0);
        assert!(
            blocks.iter().all(|b| n_nodes <= b.n_nodes),
            "term {name}: a stencil node lies outside a block"
        );
        ClosureTerm {
            name: name.to_string(),
            stencils,
            blocks: blocks.to_vec(),
            arity,
            f,
        }
    }

    fn context(&self, e: usize) -> ElementContext<'_> {
        ElementContext {
            element: e,
            id: self.stencils.id(e),
            nodes: self.stencils.element(e),
        }
    }
}

impl<F, const M: usize> Term for ClosureTerm<F, M>
where
    F: Fn(&[Dual64], ElementContext<'_>) -> [Dual64; M] + Send + Sync,
{
    fn name(&self) -> &str {
        &self.name
    }

    fn n_elements(&self) -> usize {
        self.stencils.len()
    }

    fn arity(&self) -> usize {
        self.arity
    }

    fn n_residuals(&self) -> usize {
        M
    }

    fn variables(&self, e: usize, out: &mut [u32]) {
        let mut k = 0;
        for &node in self.stencils.element(e) {
            for block in &self.blocks {
                for comp in 0..block.dim {
                    out[k] = block.index(node, comp);
                    k += 1;
                }
            }
        }
    }

    fn residuals(&self, e: usize, x: &[f64], r: &mut [f64]) {
        let mut xd = [Dual64::from(0.0); MAX_ARITY];
        for (d, &v) in xd.iter_mut().zip(x) {
            *d = Dual64::from(v);
        }
        let rd = (self.f)(&xd[..x.len()], self.context(e));
        for (ri, d) in r.iter_mut().zip(&rd) {
            *ri = d.re;
        }
    }

    fn jacobian(&self, e: usize, x: &[f64], r: &mut [f64], jac: &mut [f64]) {
        let n = x.len();
        let ctx = self.context(e);
        let mut xd = [Dual64::from(0.0); MAX_ARITY];
        for (d, &v) in xd.iter_mut().zip(x) {
            *d = Dual64::from(v);
        }
        let mut last_pass = None;
        for k in 0..n {
            xd[k].eps = 1.0;
            let rd = (self.f)(&xd[..n], ctx);
            xd[k].eps = 0.0;
            for (i, d) in rd.iter().enumerate() {
                jac[i * n + k] = d.eps;
            }
            last_pass = Some(rd);
        }
        // Every pass has the exact values in its real parts.
        let rd = last_pass.unwrap_or_else(|| (self.f)(&xd[..0], ctx));
        for (ri, d) in r.iter_mut().zip(&rd) {
            *ri = d.re;
        }
    }
}
