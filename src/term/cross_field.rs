//! What the greedy mixed-integer solver of Eq. 5 (Sec. 6) needs to know of an energy over
//! crosses [alpha, beta], term by term, so that it works on any such model rather than on
//! three named terms.
//!
//! With the transitions p_ij and activations a_ij fixed, an Eq.-5-like energy is quadratic
//! in (alpha, beta); restricted to one node k it is a 2x2 quadratic, which the solver's local
//! Gauss-Seidel minimizes ([`CrossFieldTerm::add_local`]). One term couples the nodes across
//! edges through p_ij (E_smooth): it also gives the activation cost of an edge and builds
//! itself for given (p, a) for the global solves ([`TransitionCoupling`]).

use crate::cross::Cross;
use crate::domain::PixelGraph;
use crate::term::Term;
use crate::variables::Block;

/// The greedy solver's current state, as a term sees it when it adds to a local system.
pub struct CrossFieldState<'a> {
    pub graph: &'a PixelGraph,
    pub alpha: Block,
    pub beta: Block,
    /// The current cross of every node.
    pub crosses: &'a [Cross],
    /// p_ij of every graph edge (meaningful where active).
    pub p: &'a [i32],
    /// a_ij of every graph edge: whether its p_ij is fixed yet.
    pub active: &'a [bool],
}

/// The energy as a function of (alpha_k, beta_k) alone, every other unknown held fixed:
/// x^T A x - 2 b^T x + const with A = [[a11, a12], [a12, a22]] and b = (b1, b2), i.e. half
/// its Hessian and minus half its gradient at x = 0. Terms add their weighted parts.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LocalQuadratic {
    pub a11: f64,
    pub a12: f64,
    pub a22: f64,
    pub b1: f64,
    pub b2: f64,
}

/// Below this |det A| the local system is singular (no term constrains the node, e.g. all
/// its edges are still inactive and it holds no stroke): the node keeps its cross.
const SINGULAR_DET: f64 = 1e-300;

impl LocalQuadratic {
    /// The minimizer A^-1 b, or `None` when A is singular.
    pub fn minimizer(&self) -> Option<Cross> {
        let det = self.a11 * self.a22 - self.a12 * self.a12;
        if det.abs() < SINGULAR_DET {
            return None;
        }
        Some(Cross {
            alpha: (self.b1 * self.a22 - self.a12 * self.b2) / det,
            beta: (self.a11 * self.b2 - self.a12 * self.b1) / det,
        })
    }
}

/// A term of an Eq.-5-like energy over the blocks "alpha" and "beta" (dim 1), exposing the
/// structure the greedy mixed-integer solver works with (see [`Term::cross_field`]).
pub trait CrossFieldTerm: Send + Sync {
    /// Adds `weight` times this term's part of the local quadratic of node `k`, given the
    /// crosses of the other nodes and the transitions/activations of `state`.
    fn add_local(&self, k: u32, state: &CrossFieldState, weight: f64, local: &mut LocalQuadratic);

    /// The nodes where this term prescribes a direction, with the angle that alpha takes
    /// there (beta = 0) before any solve, in the term's order: the roots of the forest
    /// initialization (Fig. 11b).
    fn anchors(&self) -> Vec<(u32, f64)> {
        Vec::new()
    }

    /// For the term that couples neighbours through transition functions (E_smooth).
    fn coupling(&self) -> Option<&dyn TransitionCoupling> {
        None
    }
}

/// A term summing per-edge energies E^ij(c_i, c_j, p_ij) over the activated edges of the
/// graph (E_smooth = sum a_ij E_smooth^ij, Sec. 6). All values are unweighted.
pub trait TransitionCoupling: Send + Sync {
    /// The activation cost A_ij = min_p E^ij with the crosses held fixed, and its minimizer.
    fn best_transition(&self, ci: Cross, cj: Cross) -> (i32, f64);

    /// E^ij for the transition `p`.
    fn edge_energy(&self, ci: Cross, cj: Cross, p: i32) -> f64;

    /// This term over every edge of `graph` with transitions `p` and activations `active`
    /// (one per edge), for the global solves. Inactive edges must stay in the element set,
    /// contributing nothing, so that the sparsity pattern does not depend on the activation.
    fn activated(&self, graph: &PixelGraph, p: &[i32], active: &[bool]) -> Box<dyn Term>;
}
