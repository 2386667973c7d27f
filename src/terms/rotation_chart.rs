//! A term over an orthonormal 3D cross (U, V) rewritten over one rotation per node.
//!
//! Each node's frame is U = Exp(omega) U0, V = Exp(omega) V0 with omega in R^3 and (U0, V0)
//! the node's start frame (unit, orthogonal). Unit length and U . V = 0 then hold exactly,
//! so a refinement needs no constraints and half the unknowns of the six components (3
//! per node instead of 6). This is Ceres' manifold idea done as a term adapter: any term
//! over the U, V blocks is wrapped unchanged and the chain rule maps its Jacobian,
//!
//!   d Exp(omega) x / d omega = -[Exp(omega) x]_x J_l(omega),
//!   J_l(omega) = I + (1 - cos t) / t^2 [omega]_x + (t - sin t) / t^3 [omega]_x^2,  t = |omega|,
//!
//! the left Jacobian of SO(3) (exact at every omega, so the Levenberg-Marquardt loop needs
//! no retraction). Transitions need nothing either: a node's permutation of (U, V) acts
//! inside the wrapped term, and both vectors of a node turn with the same rotation.

use crate::error::{Error, Result};
use crate::term::{Term, MAX_ARITY};
use crate::variables::Block;
use std::sync::Arc;

/// Below this |omega| the series of the exponential map's coefficients is used.
const SMALL_ANGLE: f64 = 1e-4;

/// Rodrigues' rotation of `x` by the rotation vector `w`.
pub fn rotate(w: [f64; 3], x: [f64; 3]) -> [f64; 3] {
    let t2 = w[0] * w[0] + w[1] * w[1] + w[2] * w[2];
    let (s, c) = if t2 < SMALL_ANGLE * SMALL_ANGLE {
        // sin t / t and (1 - cos t) / t^2 to O(t^4).
        (1.0 - t2 / 6.0, 0.5 - t2 / 24.0)
    } else {
        let t = t2.sqrt();
        (t.sin() / t, (1.0 - t.cos()) / t2)
    };
    let wx = cross(w, x);
    let wwx = cross(w, wx);
    [0, 1, 2].map(|i| x[i] + s * wx[i] + c * wwx[i])
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// J_l(w), row-major.
fn left_jacobian(w: [f64; 3]) -> [[f64; 3]; 3] {
    let t2 = w[0] * w[0] + w[1] * w[1] + w[2] * w[2];
    let (a, b) = if t2 < SMALL_ANGLE * SMALL_ANGLE {
        (0.5 - t2 / 24.0, 1.0 / 6.0 - t2 / 120.0)
    } else {
        let t = t2.sqrt();
        ((1.0 - t.cos()) / t2, (t - t.sin()) / (t2 * t))
    };
    // [w]_x and [w]_x^2 = w w^T - t^2 I.
    let k = [[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]];
    let mut j = [[0.0; 3]; 3];
    for r in 0..3 {
        for c in 0..3 {
            let k2 = w[r] * w[c] - if r == c { t2 } else { 0.0 };
            j[r][c] = if r == c { 1.0 } else { 0.0 } + a * k[r][c] + b * k2;
        }
    }
    j
}

/// d Exp(w) x / d w = -[y]_x J_l(w), y = Exp(w) x (row-major 3x3), from `jl` = J_l(w).
fn rotate_derivative(jl: &[[f64; 3]; 3], y: [f64; 3]) -> [[f64; 3]; 3] {
    // -[y]_x rows: (0, y2, -y1), (-y2, 0, y0), (y1, -y0, 0).
    let m = [[0.0, y[2], -y[1]], [-y[2], 0.0, y[0]], [y[1], -y[0], 0.0]];
    let mut d = [[0.0; 3]; 3];
    for r in 0..3 {
        for c in 0..3 {
            d[r][c] = (0..3).map(|k| m[r][k] * jl[k][c]).sum();
        }
    }
    d
}

/// The start frames and the variable layouts a [`RotationChart`] maps between.
#[derive(Debug, Clone)]
pub struct FrameLayout {
    /// The wrapped terms' blocks (3 components per node each).
    pub uu: Block,
    pub vv: Block,
    /// The rotation vectors (3 per node).
    pub omega: Block,
    /// U0 then V0 per node.
    pub start: Arc<Vec<[f64; 6]>>,
}

impl FrameLayout {
    /// Which node, vector (0: U, 1: V) and component the wrapped variable `var` is.
    fn locate(&self, var: u32) -> Option<(u32, usize, usize)> {
        for (which, b) in [self.uu, self.vv].into_iter().enumerate() {
            if b.range().contains(&(var as usize)) {
                let k = var as usize - b.offset;
                return Some(((k / 3) as u32, which, k % 3));
            }
        }
        None
    }

    /// The frame of `node` turned by `w`: U then V.
    pub fn frame(&self, node: u32, w: [f64; 3]) -> ([f64; 3], [f64; 3]) {
        let s = &self.start[node as usize];
        (rotate(w, [s[0], s[1], s[2]]), rotate(w, [s[3], s[4], s[5]]))
    }
}

/// Most nodes one wrapped element may read.
pub const MAX_NODES: usize = 8;

/// A term over (U, V) evaluated at the frames Exp(omega) (U0, V0); see the module docs.
pub struct RotationChart {
    inner: Box<dyn Term>,
    layout: FrameLayout,
    /// Nodes each element reads (the same count for every element).
    nodes_per_element: usize,
    /// Per element, its nodes in order of first appearance.
    nodes: Vec<u32>,
    /// Per element and wrapped variable: slot * 6 + vector * 3 + component.
    slots: Vec<u8>,
}

impl RotationChart {
    /// Wraps `inner`, whose variables must all lie in `layout.uu` or `layout.vv` and whose
    /// elements must each read the same number of nodes (at most [`MAX_NODES`]).
    pub fn new(inner: Box<dyn Term>, layout: FrameLayout) -> Result<Self> {
        let (n_el, n_in) = (inner.n_elements(), inner.arity());
        let mut vars = vec![0u32; n_in];
        let mut nodes_per_element = None;
        let mut all_nodes = Vec::new();
        let mut slots = Vec::with_capacity(n_el * n_in);
        for e in 0..n_el {
            inner.variables(e, &mut vars);
            let mut nodes: Vec<u32> = Vec::with_capacity(MAX_NODES);
            for &var in &vars {
                let Some((node, which, comp)) = layout.locate(var) else {
                    return Err(Error::input(format!(
                        "term {}: a rotation per node can only carry terms over the U and V blocks (variable {var} is outside them)",
                        inner.name()
                    )));
                };
                let slot = match nodes.iter().position(|&m| m == node) {
                    Some(s) => s,
                    None => {
                        nodes.push(node);
                        nodes.len() - 1
                    }
                };
                if slot >= MAX_NODES {
                    return Err(Error::input(format!(
                        "term {}: an element reads more than {MAX_NODES} nodes",
                        inner.name()
                    )));
                }
                slots.push((slot * 6 + which * 3 + comp) as u8);
            }
            match nodes_per_element {
                None => nodes_per_element = Some(nodes.len()),
                Some(k) if k != nodes.len() => {
                    return Err(Error::input(format!(
                        "term {}: its elements read different numbers of nodes ({k} and {}), which a rotation chart cannot carry",
                        inner.name(),
                        nodes.len()
                    )))
                }
                _ => {}
            }
            all_nodes.extend_from_slice(&nodes);
        }
        Ok(RotationChart {
            inner,
            layout,
            nodes_per_element: nodes_per_element.unwrap_or(1),
            nodes: all_nodes,
            slots,
        })
    }

    fn element_nodes(&self, e: usize) -> &[u32] {
        let k = self.nodes_per_element;
        &self.nodes[e * k..(e + 1) * k]
    }

    fn element_slots(&self, e: usize) -> &[u8] {
        let n = self.inner.arity();
        &self.slots[e * n..(e + 1) * n]
    }

    /// The rotated frames of the element's nodes at the rotations `x` (3 per slot), and the
    /// wrapped term's local values.
    fn inner_values(&self, e: usize, x: &[f64], xin: &mut [f64], frames: &mut [[[f64; 3]; 2]]) {
        for (s, &node) in self.element_nodes(e).iter().enumerate() {
            let (u, v) = self
                .layout
                .frame(node, [x[3 * s], x[3 * s + 1], x[3 * s + 2]]);
            frames[s] = [u, v];
        }
        for (i, &code) in self.element_slots(e).iter().enumerate() {
            let code = code as usize;
            xin[i] = frames[code / 6][(code / 3) % 2][code % 3];
        }
    }
}

impl Term for RotationChart {
    fn name(&self) -> &str {
        self.inner.name()
    }
    fn n_elements(&self) -> usize {
        self.inner.n_elements()
    }
    fn arity(&self) -> usize {
        3 * self.nodes_per_element
    }
    fn n_residuals(&self) -> usize {
        self.inner.n_residuals()
    }
    fn variables(&self, e: usize, out: &mut [u32]) {
        for (s, &node) in self.element_nodes(e).iter().enumerate() {
            for c in 0..3 {
                out[3 * s + c] = self.layout.omega.index(node, c);
            }
        }
    }
    fn residuals(&self, e: usize, x: &[f64], r: &mut [f64]) {
        let mut xin = [0.0; MAX_ARITY];
        let mut frames = [[[0.0; 3]; 2]; MAX_NODES];
        self.inner_values(e, x, &mut xin, &mut frames);
        self.inner.residuals(e, &xin[..self.inner.arity()], r);
    }
    fn jacobian(&self, e: usize, x: &[f64], r: &mut [f64], jac: &mut [f64]) {
        let (n_in, m) = (self.inner.arity(), self.inner.n_residuals());
        let n_out = self.arity();
        let mut xin = [0.0; MAX_ARITY];
        let mut frames = [[[0.0; 3]; 2]; MAX_NODES];
        self.inner_values(e, x, &mut xin, &mut frames);
        // The wrapped Jacobian on the stack for the usual sizes (bend3d_full: 2 x 18).
        let mut stack = [0.0; 256];
        let mut heap = Vec::new();
        let jin: &mut [f64] = if m * n_in <= stack.len() {
            &mut stack[..m * n_in]
        } else {
            heap.resize(m * n_in, 0.0);
            &mut heap
        };
        self.inner.jacobian(e, &xin[..n_in], r, jin);
        // d x_in[i] / d omega_slot = row `comp` of -[X]_x J_l(omega_slot).
        let mut d = [[[[0.0; 3]; 3]; 2]; MAX_NODES];
        for (s, ds) in d.iter_mut().enumerate().take(self.nodes_per_element) {
            // One J_l per node: U and V turn by the same rotation.
            let jl = left_jacobian([x[3 * s], x[3 * s + 1], x[3 * s + 2]]);
            for which in 0..2 {
                ds[which] = rotate_derivative(&jl, frames[s][which]);
            }
        }
        jac[..m * n_out].fill(0.0);
        let slots = self.element_slots(e);
        for row in 0..m {
            let out = &mut jac[row * n_out..(row + 1) * n_out];
            for (i, &code) in slots.iter().enumerate() {
                let a = jin[row * n_in + i];
                if a != 0.0 {
                    let code = code as usize;
                    let (s, which, comp) = (code / 6, (code / 3) % 2, code % 3);
                    for k in 0..3 {
                        out[3 * s + k] += a * d[s][which][comp][k];
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_derivative_of_the_rotation_matches_finite_differences() {
        let x = [0.3, -0.5, 0.8];
        for w in [
            [0.0, 0.0, 0.0],
            [1e-6, -2e-6, 3e-7],
            [0.2, -0.4, 0.1],
            [1.5, 0.3, -2.0],
        ] {
            let d = rotate_derivative(&left_jacobian(w), rotate(w, x));
            for c in 0..3 {
                let h = 1e-6;
                let (mut wp, mut wm) = (w, w);
                wp[c] += h;
                wm[c] -= h;
                let (p, q) = (rotate(wp, x), rotate(wm, x));
                for r in 0..3 {
                    let fd = (p[r] - q[r]) / (2.0 * h);
                    assert!(
                        (fd - d[r][c]).abs() < 1e-8,
                        "w {w:?} ({r},{c}): {fd} vs {}",
                        d[r][c]
                    );
                }
            }
        }
    }

    #[test]
    fn a_rotation_keeps_length_and_angle() {
        let w = [0.7, -0.2, 1.1];
        let (u, v) = ([1.0, 0.0, 0.0], [0.0, 0.6, 0.8]);
        let (ru, rv) = (rotate(w, u), rotate(w, v));
        let dot = |a: [f64; 3], b: [f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
        assert!((dot(ru, ru) - 1.0).abs() < 1e-15);
        assert!((dot(rv, rv) - 1.0).abs() < 1e-15);
        assert!(dot(ru, rv).abs() < 1e-15);
    }
}
