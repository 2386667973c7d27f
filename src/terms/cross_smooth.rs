//! E_smooth of Eq. 5: sum over edges (i, j) of
//! E_smooth^ij = 2 [(alpha_i + p_ij pi/2 - alpha_j)^2 + ((-1)^p_ij beta_i - beta_j)^2],
//! the unit-length harmonic energy of non-orthogonal crosses in the angle representation
//! (Sec. 6), with p_ij read from the pixel graph's edges. One element per (edge, part):
//! part 0 is the alpha residual, part 1 the beta residual, so the two decouple.

use crate::cross::{self, Cross};
use crate::domain::{PixelGraph, NONE};
use crate::term::cross_field::{
    CrossFieldState, CrossFieldTerm, LocalQuadratic, TransitionCoupling,
};
use crate::term::{HandJacobian, Residual, Scalar, Term};
use crate::term_kind::{SimpleKind, WeightScale};
use crate::variables::Block;
use std::f64::consts::{FRAC_PI_2, SQRT_2};

/// The closed-form cross smoothness over a chosen set of edges (the activated ones).
#[derive(Debug, Clone)]
pub struct CrossSmooth {
    alpha: Block,
    beta: Block,
    edges: Vec<[u32; 2]>,
    /// p_ij of each listed edge.
    p: Vec<i32>,
    /// a_ij of each listed edge: 1 when activated, 0 when its p_ij is still unknown
    /// (Sec. 6, "E_smooth = sum a_ij E_smooth^ij"); all ones unless built by
    /// [`Self::with_activation`].
    a: Vec<f64>,
}

impl CrossSmooth {
    /// Over every edge of the graph, with the transitions currently stored on it.
    pub fn new(graph: &PixelGraph, alpha: Block, beta: Block) -> Self {
        Self::over_edges(graph, alpha, beta, |_| true)
    }

    /// Over the edges for which `keep(edge)` holds (the greedy solver's activated set),
    /// with the transitions stored in the graph.
    pub fn over_edges(
        graph: &PixelGraph,
        alpha: Block,
        beta: Block,
        keep: impl Fn(u32) -> bool,
    ) -> Self {
        let p = graph.transitions();
        Self::with_transitions(graph, alpha, beta, keep, &p)
    }

    /// As [`Self::over_edges`] with p_ij taken from `p` (one per graph edge) instead of the
    /// graph, for solvers that hold tentative transitions.
    pub fn with_transitions(
        graph: &PixelGraph,
        alpha: Block,
        beta: Block,
        keep: impl Fn(u32) -> bool,
        p: &[i32],
    ) -> Self {
        let ids: Vec<u32> = (0..graph.n_edges() as u32).filter(|&e| keep(e)).collect();
        CrossSmooth {
            alpha,
            beta,
            edges: ids.iter().map(|&e| graph.edges()[e as usize]).collect(),
            p: ids.iter().map(|&e| p[e as usize]).collect(),
            a: vec![1.0; ids.len()],
        }
    }

    /// Over every edge with activation flags: inactive edges contribute nothing but stay
    /// in the element set, so the sparsity pattern is the same for every activation state
    /// and a solver can reuse its symbolic work while edges get activated.
    pub fn with_activation(
        graph: &PixelGraph,
        alpha: Block,
        beta: Block,
        p: &[i32],
        active: &[bool],
    ) -> Self {
        CrossSmooth {
            alpha,
            beta,
            edges: graph.edges().to_vec(),
            p: p.to_vec(),
            a: active
                .iter()
                .map(|&on| if on { 1.0 } else { 0.0 })
                .collect(),
        }
    }

    fn parity_sign(&self, edge: usize) -> f64 {
        if self.p[edge].rem_euclid(2) == 0 {
            1.0
        } else {
            -1.0
        }
    }
}

impl Residual for CrossSmooth {
    fn name(&self) -> &str {
        "smooth"
    }
    fn n_elements(&self) -> usize {
        2 * self.edges.len()
    }
    fn arity(&self) -> usize {
        2
    }
    fn n_residuals(&self) -> usize {
        1
    }
    fn variables(&self, e: usize, out: &mut [u32]) {
        let [i, j] = self.edges[e / 2];
        let block = if e % 2 == 0 { self.alpha } else { self.beta };
        out[0] = block.index(i, 0);
        out[1] = block.index(j, 0);
    }
    fn eval<D: Scalar>(&self, e: usize, x: &[D], r: &mut [D]) {
        let edge = e / 2;
        let scale = SQRT_2 * self.a[edge];
        r[0] = if e % 2 == 0 {
            (x[0] + self.p[edge] as f64 * FRAC_PI_2 - x[1]) * scale
        } else {
            (x[0] * self.parity_sign(edge) - x[1]) * scale
        };
    }
    fn is_linear(&self) -> bool {
        true
    }
    fn cross_field(&self) -> Option<&dyn CrossFieldTerm> {
        Some(self)
    }
}

impl CrossFieldTerm for CrossSmooth {
    /// Over the activated edges of node k, with the other end fixed:
    /// E_smooth^ij = 2 [(alpha_k - target_alpha)^2 + (beta_k - target_beta)^2], where the
    /// targets are the neighbour's angles carried across the edge by p_ij.
    fn add_local(&self, k: u32, state: &CrossFieldState, weight: f64, local: &mut LocalQuadratic) {
        let (mut n, mut sum_alpha, mut sum_beta) = (0.0, 0.0, 0.0);
        for &e in &state.graph.node_edges()[k as usize] {
            if e == NONE || !state.active[e as usize] {
                continue;
            }
            let [i, j] = state.graph.edges()[e as usize];
            let p = state.p[e as usize];
            let parity_sign = if p.rem_euclid(2) == 0 { 1.0 } else { -1.0 };
            let (target_alpha, other) = if i == k {
                (state.crosses[j as usize].alpha - p as f64 * FRAC_PI_2, j)
            } else {
                (state.crosses[i as usize].alpha + p as f64 * FRAC_PI_2, i)
            };
            n += 1.0;
            sum_alpha += target_alpha;
            sum_beta += parity_sign * state.crosses[other as usize].beta;
        }
        // The factor 2 of E_smooth^ij; alpha and beta decouple.
        let scale = 2.0 * weight;
        local.a11 += scale * n;
        local.a22 += scale * n;
        local.b1 += scale * sum_alpha;
        local.b2 += scale * sum_beta;
    }

    fn coupling(&self) -> Option<&dyn TransitionCoupling> {
        Some(self)
    }
}

impl TransitionCoupling for CrossSmooth {
    fn best_transition(&self, ci: Cross, cj: Cross) -> (i32, f64) {
        cross::best_transition(ci, cj)
    }

    fn edge_energy(&self, ci: Cross, cj: Cross, p: i32) -> f64 {
        cross::smooth_energy(ci, cj, p)
    }

    fn activated(&self, graph: &PixelGraph, p: &[i32], active: &[bool]) -> Box<dyn Term> {
        Box::new(Self::with_activation(
            graph, self.alpha, self.beta, p, active,
        ))
    }
}

impl HandJacobian for CrossSmooth {
    fn hand_jacobian(&self, e: usize, x: &[f64], r: &mut [f64], jac: &mut [f64]) {
        self.eval(e, x, r);
        let scale = SQRT_2 * self.a[e / 2];
        jac[0] = if e % 2 == 0 {
            scale
        } else {
            scale * self.parity_sign(e / 2)
        };
        jac[1] = -scale;
    }
}

/// The spec's `cross_smooth`: E_smooth of Eq. 5 over the cross field stage's (alpha, beta),
/// the transitions p_ij read from the graph (the greedy solver sets them).
pub const KIND: SimpleKind = SimpleKind {
    kind: "cross_smooth",
    equation: "Eq. 5 (E_smooth)",
    doc: "harmonic smoothness of the unit cross [alpha, beta] across the transitions p_ij, which the greedy mixed-integer solver chooses",
    stages: &["cross_field"],
    variables: &["alpha", "beta"],
    weight: WeightScale::PerPixel,
    build: |ctx| {
        Ok(Box::new(CrossSmooth::new(
            ctx.graph,
            ctx.block("alpha")?,
            ctx.block("beta")?,
        )))
    },
};
