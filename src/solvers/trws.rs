//! Binary labeling by convergent tree-reweighted message passing (TRW-S, Kolmogorov 2006),
//! used by the lift to 3D (Sec. 5.3 and Appendix): each pixel picks one of its two
//! candidates u_z or -u_z. This module knows nothing about images: it minimizes a generic
//! pairwise energy over labels x_s in {0, 1},
//!
//! ```text
//! E(x) = sum_s theta_s(x_s) + sum_(s,t) theta_st(x_s, x_t).
//! ```
//!
//! # Decomposition and messages
//! Nodes are visited in index order. Every edge is stored as (s, t) with s < t. For a node
//! s let n_in(s) / n_out(s) be its number of edges to earlier / later nodes; the graph is
//! covered by monotonic chains (each edge in exactly one chain) with
//! n_s = max(n_in(s), n_out(s), 1) chains through s, and gamma_s = 1 / n_s.
//!
//! Messages M_st(x_t) (from s to t) define the reparametrization
//!
//! ```text
//! theta^_s(x_s)       = theta_s(x_s) + sum_(u ~ s) M_us(x_s)
//! theta^_st(x_s, x_t) = theta_st(x_s, x_t) - M_st(x_t) - M_ts(x_s),
//! ```
//!
//! which has the same energy as theta for every labeling. A pass visits the nodes in order
//! (forward: increasing, backward: decreasing) and, at node s, sends to each neighbour t
//! that comes after s in the pass's direction
//!
//! ```text
//! M_st(x_t) <- min_(x_s) [ gamma_s theta^_s(x_s) - M_ts(x_s) + theta_st(x_s, x_t) ] - delta_st,
//! ```
//!
//! where the normalization constant delta_st is the unnormalized message's value at
//! x_t = 0: messages are stored as one number, M(1) - M(0), with M(0) = 0.
//!
//! # Lower bound
//! Give every chain T the share theta^_s / n_s of each of its nodes and theta^_st of each
//! of its edges: the chains sum to theta^, so sum_T min_x E_T(x) <= min_x E(x). At the end
//! of a backward pass each chain's backward dynamic program collapses (by induction from its
//! last node) to min_x theta^_first(T)(x) / n_first(T) plus the deltas of its edges, so
//!
//! ```text
//! LB = sum_e delta_e + sum_s (n_s - n_in(s)) min_x theta^_s(x) / n_s,
//! ```
//!
//! (n_s - n_in(s) chains start at s), and symmetrically at the end of a forward pass with
//! n_out. Both are computed on the fly, whatever the pairing of edges into chains.
//!
//! # Decoding
//! In a forward pass node s takes the label minimizing
//! theta_s(x) + sum_(u < s) theta_us(x_u, x) + sum_(t > s) M_ts(x) with the labels x_u
//! already chosen in this pass (symmetrically in the backward pass). The labeling of lowest
//! energy over all passes is kept, then polished by iterated conditional modes (single label
//! flips that lower the energy, every node in index order and then the neighbours of flipped
//! nodes, until none is left).
//!
//! # Guarantees
//! On trees (chains included) the bound converges to min_x E(x) and the decoded labeling is
//! a global minimum. For submodular costs (theta(0,0) + theta(1,1) <= theta(0,1) +
//! theta(1,0)) the LP relaxation is tight and the bound converges to min_x E(x) too; the
//! paper's |a - b| costs are submodular when no transition flips a candidate's sign, or more
//! generally when the flips leave no frustrated cycle (relabeling the nodes then makes them
//! submodular, and TRW-S does not depend on how each node's labels are named). Otherwise
//! there is no a priori guarantee on the energy; what always holds is
//! - `lower_bound <= min_x E(x) <= energy` (up to rounding), so `energy - lower_bound`
//!   is an a posteriori certificate: `energy - min_x E(x) <= energy - lower_bound`;
//! - the labeling is a local minimum for single flips: changing any one label does not
//!   lower the energy (unless [`MAX_POLISH_VISITS_PER_NODE`] ran out, which takes
//!   pathological costs);
//! - its energy is no higher than that of any labeling decoded during the passes.

use crate::error::{Error, Result};
use std::collections::VecDeque;

/// Default cap on forward + backward iterations.
pub const DEFAULT_MAX_ITERS: usize = 100;
/// Default relative tolerance on the improvement of the lower bound.
pub const DEFAULT_TOL: f64 = 1e-9;
/// Iterations with a stalled bound and no better labeling after which TRW-S stops even if
/// the messages still move (they may wander on a plateau of the bound).
pub const STALL_PATIENCE: usize = 10;
/// Cap on the visits per node of the final single-flip polishing (every flip lowers the
/// energy, so it ends long before in practice).
pub const MAX_POLISH_VISITS_PER_NODE: usize = 100;
/// Largest graph [`brute_force`] accepts (2^20 labelings).
pub const MAX_BRUTE_FORCE_NODES: usize = 20;

/// Unary costs [theta(0), theta(1)].
pub type Unary = [f64; 2];
/// Pairwise costs indexed [label_i][label_j].
pub type Pairwise = [[f64; 2]; 2];

/// A pairwise Markov random field with 2 labels per node.
///
/// Invalid input (out-of-range node, self-loop, non-finite cost) is not stored: the first
/// problem is remembered and reported by [`BinaryMrf::validate`] and [`trws`].
#[derive(Debug, Clone, Default)]
pub struct BinaryMrf {
    unary: Vec<Unary>,
    /// Edge endpoints, always lo < hi.
    lo: Vec<u32>,
    hi: Vec<u32>,
    /// Costs indexed [label_lo][label_hi].
    cost: Vec<Pairwise>,
    error: Option<String>,
}

impl BinaryMrf {
    /// `n_nodes` nodes with zero unary costs and no edge.
    pub fn new(n_nodes: usize) -> Self {
        let mut mrf = BinaryMrf {
            unary: vec![[0.0; 2]; n_nodes],
            ..Default::default()
        };
        if n_nodes > u32::MAX as usize {
            mrf.record(format!(
                "labeling: {n_nodes} nodes exceed the supported {}",
                u32::MAX
            ));
        }
        mrf
    }

    /// Number of nodes.
    pub fn n_nodes(&self) -> usize {
        self.unary.len()
    }

    /// Number of (valid) edges.
    pub fn n_edges(&self) -> usize {
        self.cost.len()
    }

    /// Sets theta_node = costs.
    pub fn set_unary(&mut self, node: usize, costs: Unary) {
        if node >= self.n_nodes() {
            self.record(format!(
                "labeling: unary on node {node} of {}",
                self.n_nodes()
            ));
        } else if !costs.iter().all(|c| c.is_finite()) {
            self.record(format!(
                "labeling: non-finite unary cost {costs:?} on node {node}"
            ));
        } else {
            self.unary[node] = costs;
        }
    }

    /// Adds the edge (i, j) with costs[label_i][label_j]. Parallel edges add up.
    pub fn add_edge(&mut self, i: usize, j: usize, costs: Pairwise) {
        let n = self.n_nodes();
        if i >= n || j >= n {
            self.record(format!(
                "labeling: edge ({i}, {j}) out of range for {n} nodes"
            ));
        } else if i == j {
            self.record(format!("labeling: self-loop on node {i}"));
        } else if self.n_edges() >= u32::MAX as usize {
            self.record(format!("labeling: more than {} edges", u32::MAX));
        } else if !costs.iter().flatten().all(|c| c.is_finite()) {
            self.record(format!(
                "labeling: non-finite pairwise cost {costs:?} on edge ({i}, {j})"
            ));
        } else if i < j {
            self.push_edge(i, j, costs);
        } else {
            self.push_edge(j, i, transpose(costs));
        }
    }

    /// E(labels); NaN when `labels` does not have one entry in {0, 1} per node.
    pub fn energy(&self, labels: &[u8]) -> f64 {
        if labels.len() != self.n_nodes() || labels.iter().any(|&l| l > 1) {
            return f64::NAN;
        }
        let unary: f64 = self
            .unary
            .iter()
            .zip(labels)
            .map(|(u, &l)| u[l as usize])
            .sum();
        let pairwise: f64 = (0..self.n_edges())
            .map(|e| {
                self.cost[e][labels[self.lo[e] as usize] as usize]
                    [labels[self.hi[e] as usize] as usize]
            })
            .sum();
        unary + pairwise
    }

    /// The first invalid input given to this field, if any.
    pub fn validate(&self) -> Result<()> {
        match &self.error {
            Some(msg) => Err(Error::input(msg.clone())),
            None => Ok(()),
        }
    }

    fn push_edge(&mut self, lo: usize, hi: usize, costs: Pairwise) {
        self.lo.push(lo as u32);
        self.hi.push(hi as u32);
        self.cost.push(costs);
    }

    fn record(&mut self, msg: String) {
        self.error.get_or_insert(msg);
    }
}

fn transpose(c: Pairwise) -> Pairwise {
    [[c[0][0], c[1][0]], [c[0][1], c[1][1]]]
}

/// Settings of [`trws`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrwsParams {
    /// Maximum number of iterations (one forward and one backward pass each), >= 1.
    pub max_iters: usize,
    /// Stop when the best energy is within `tol * max(|energy|, |bound|)` of the bound
    /// (optimal), or when an iteration raised the lower bound by at most `tol * |bound|`
    /// and either no message moved by more than `tol * max|cost|` (a fixed point) or the
    /// bound has stalled [`STALL_PATIENCE`] iterations without a better labeling.
    pub tol: f64,
}

impl Default for TrwsParams {
    fn default() -> Self {
        TrwsParams {
            max_iters: DEFAULT_MAX_ITERS,
            tol: DEFAULT_TOL,
        }
    }
}

/// Outcome of [`trws`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrwsReport {
    /// Iterations run (forward + backward passes).
    pub iterations: usize,
    /// Energy of the returned labeling (the lowest found).
    pub energy: f64,
    /// Highest lower bound on min_x E(x) found (up to rounding).
    pub lower_bound: f64,
}

/// Minimizes `mrf`'s energy by TRW-S; returns the best labeling found and a report.
/// Errors on invalid input or parameters; an empty graph gives empty labels.
pub fn trws(mrf: &BinaryMrf, params: &TrwsParams) -> Result<(Vec<u8>, TrwsReport)> {
    mrf.validate()?;
    check_params(params)?;
    if mrf.n_nodes() == 0 {
        return Ok((
            Vec::new(),
            TrwsReport {
                iterations: 0,
                energy: 0.0,
                lower_bound: 0.0,
            },
        ));
    }
    let cost_scale = cost_scale(mrf)?;
    let mut solver = Trws::new(mrf);
    let mut best = Best::new();
    let mut stop = Stopping::new(params.tol, cost_scale);
    let mut iterations = 0;
    while iterations < params.max_iters {
        iterations += 1;
        let forward = solver.forward_pass();
        let improved_fwd = best.offer(&solver.labels, &forward);
        let backward = solver.backward_pass();
        let improved_bwd = best.offer(&solver.labels, &backward);
        let change = forward.max_change.max(backward.max_change);
        if stop.done(&best, backward.bound, change, improved_fwd || improved_bwd) {
            break;
        }
    }
    solver.polish(&mut best.labels);
    best.energy = mrf.energy(&best.labels);
    let report = TrwsReport {
        iterations,
        energy: best.energy,
        lower_bound: best.bound,
    };
    Ok((best.labels, report))
}

fn check_params(params: &TrwsParams) -> Result<()> {
    if params.max_iters == 0 {
        return Err(Error::input("labeling: TRW-S needs max_iters >= 1"));
    }
    if !(params.tol.is_finite() && params.tol >= 0.0) {
        return Err(Error::input(format!(
            "labeling: TRW-S tolerance {} must be finite and >= 0",
            params.tol
        )));
    }
    Ok(())
}

/// Largest |cost| of the field, the scale of the messages; errors when the costs are so
/// large that energies and messages (bounded by the sum of all |costs|) would overflow.
fn cost_scale(mrf: &BinaryMrf) -> Result<f64> {
    let costs = || {
        mrf.unary
            .iter()
            .flatten()
            .chain(mrf.cost.iter().flatten().flatten())
    };
    let total: f64 = costs().map(|c| c.abs()).sum();
    if !total.is_finite() {
        return Err(Error::input(
            "labeling: costs too large, their sum overflows",
        ));
    }
    Ok(costs().fold(0.0, |m, c| m.max(c.abs())))
}

/// Stopping rule of [`TrwsParams::tol`]; see [`TrwsParams`].
struct Stopping {
    tol: f64,
    cost_scale: f64,
    prev_bound: f64,
    /// Consecutive iterations with a stalled bound and no better labeling.
    stalled: usize,
}

impl Stopping {
    fn new(tol: f64, cost_scale: f64) -> Self {
        Stopping {
            tol,
            cost_scale,
            prev_bound: f64::NEG_INFINITY,
            stalled: 0,
        }
    }

    /// Whether to stop after an iteration that ended with `bound`, changed no message by
    /// more than `change` and found a better labeling or not (`improved`).
    fn done(&mut self, best: &Best, bound: f64, change: f64, improved: bool) -> bool {
        let gap_scale = best.energy.abs().max(best.bound.abs());
        if best.energy - best.bound <= self.tol * gap_scale {
            return true;
        }
        let bound_stalled =
            self.prev_bound.is_finite() && bound - self.prev_bound <= self.tol * bound.abs();
        self.prev_bound = bound;
        self.stalled = if bound_stalled && !improved {
            self.stalled + 1
        } else {
            0
        };
        let fixed_point = change <= self.tol * self.cost_scale;
        bound_stalled && (fixed_point || self.stalled >= STALL_PATIENCE)
    }
}

/// Best labeling and bound found so far.
struct Best {
    labels: Vec<u8>,
    energy: f64,
    bound: f64,
}

impl Best {
    fn new() -> Self {
        Best {
            labels: Vec::new(),
            energy: f64::INFINITY,
            bound: f64::NEG_INFINITY,
        }
    }

    /// Keeps the labels decoded by a pass if better; returns whether they were.
    fn offer(&mut self, labels: &[u8], pass: &PassResult) -> bool {
        self.bound = self.bound.max(pass.bound);
        let better = pass.energy < self.energy;
        if better {
            self.energy = pass.energy;
            self.labels.clear();
            self.labels.extend_from_slice(labels);
        }
        better
    }
}

/// Lower bound, energy of the decoded labeling and largest message change of one pass.
struct PassResult {
    bound: f64,
    energy: f64,
    max_change: f64,
}

/// One adjacency entry: an edge id and the node at its other end.
#[derive(Clone, Copy, Default)]
struct Slot {
    edge: u32,
    other: u32,
}

/// Compressed adjacency: the slots of node s are `slots[start[s]..start[s + 1]]`.
struct Csr {
    start: Vec<u32>,
    slots: Vec<Slot>,
}

impl Csr {
    /// Groups the edges by `owner[e]` (other end `other[e]`), in insertion order.
    fn group(n_nodes: usize, owner: &[u32], other: &[u32]) -> Self {
        let mut start = vec![0u32; n_nodes + 1];
        for &s in owner {
            start[s as usize + 1] += 1;
        }
        for s in 0..n_nodes {
            start[s + 1] += start[s];
        }
        let mut next = start.clone();
        let mut slots = vec![Slot::default(); owner.len()];
        for (e, (&s, &t)) in owner.iter().zip(other).enumerate() {
            slots[next[s as usize] as usize] = Slot {
                edge: e as u32,
                other: t,
            };
            next[s as usize] += 1;
        }
        Csr { start, slots }
    }

    #[inline]
    fn of(&self, s: usize) -> &[Slot] {
        &self.slots[self.start[s] as usize..self.start[s + 1] as usize]
    }

    #[inline]
    fn degree(&self, s: usize) -> usize {
        (self.start[s + 1] - self.start[s]) as usize
    }
}

/// Message-passing state. Messages are stored as M(1) - M(0) (with M(0) = 0).
struct Trws<'a> {
    mrf: &'a BinaryMrf,
    /// Edges to earlier nodes (the node is the edge's `hi`).
    earlier: Csr,
    /// Edges to later nodes (the node is the edge's `lo`).
    later: Csr,
    /// gamma_s = 1 / n_s.
    gamma: Vec<f64>,
    /// M_(lo -> hi), a function of x_hi.
    to_hi: Vec<f64>,
    /// M_(hi -> lo), a function of x_lo.
    to_lo: Vec<f64>,
    labels: Vec<u8>,
}

impl<'a> Trws<'a> {
    fn new(mrf: &'a BinaryMrf) -> Self {
        let n = mrf.n_nodes();
        let earlier = Csr::group(n, &mrf.hi, &mrf.lo);
        let later = Csr::group(n, &mrf.lo, &mrf.hi);
        let gamma = (0..n)
            .map(|s| 1.0 / chains_through(&earlier, &later, s) as f64)
            .collect();
        let m = mrf.n_edges();
        Trws {
            mrf,
            earlier,
            later,
            gamma,
            to_hi: vec![0.0; m],
            to_lo: vec![0.0; m],
            labels: vec![0; n],
        }
    }

    /// Increasing order: decode, send messages to later nodes.
    fn forward_pass(&mut self) -> PassResult {
        let mut pass = PassResult {
            bound: 0.0,
            energy: 0.0,
            max_change: 0.0,
        };
        for s in 0..self.mrf.n_nodes() {
            // local: unary + pairwise to the earlier nodes, labelled in this pass.
            let mut local = self.mrf.unary[s];
            let mut from_earlier = 0.0;
            for slot in self.earlier.of(s) {
                let e = slot.edge as usize;
                from_earlier += self.to_hi[e];
                add(
                    &mut local,
                    self.mrf.cost[e][self.labels[slot.other as usize] as usize],
                );
            }
            let from_later: f64 = self
                .later
                .of(s)
                .iter()
                .map(|slot| self.to_lo[slot.edge as usize])
                .sum();
            let label = argmin([local[0], local[1] + from_later]);
            self.labels[s] = label;
            pass.energy += local[label as usize];

            let belief = self.belief(s, from_earlier + from_later);
            let ends = chains_through(&self.earlier, &self.later, s) - self.later.degree(s);
            pass.bound += chain_ends_bound(ends, self.gamma[s], belief);
            let g = self.gamma[s];
            for slot in self.later.of(s) {
                let e = slot.edge as usize;
                let h = [g * belief[0], g * belief[1] - self.to_lo[e]];
                let (delta, msg) = send(h, &self.mrf.cost[e]);
                pass.max_change = pass.max_change.max((msg - self.to_hi[e]).abs());
                self.to_hi[e] = msg;
                pass.bound += delta;
            }
        }
        pass
    }

    /// Decreasing order: decode, send messages to earlier nodes.
    fn backward_pass(&mut self) -> PassResult {
        let mut pass = PassResult {
            bound: 0.0,
            energy: 0.0,
            max_change: 0.0,
        };
        for s in (0..self.mrf.n_nodes()).rev() {
            // local: unary + pairwise to the later nodes, labelled in this pass.
            let mut local = self.mrf.unary[s];
            let mut from_later = 0.0;
            for slot in self.later.of(s) {
                let e = slot.edge as usize;
                from_later += self.to_lo[e];
                add(
                    &mut local,
                    column(&self.mrf.cost[e], self.labels[slot.other as usize]),
                );
            }
            let from_earlier: f64 = self
                .earlier
                .of(s)
                .iter()
                .map(|slot| self.to_hi[slot.edge as usize])
                .sum();
            let label = argmin([local[0], local[1] + from_earlier]);
            self.labels[s] = label;
            pass.energy += local[label as usize];

            let belief = self.belief(s, from_earlier + from_later);
            let ends = chains_through(&self.earlier, &self.later, s) - self.earlier.degree(s);
            pass.bound += chain_ends_bound(ends, self.gamma[s], belief);
            let g = self.gamma[s];
            for slot in self.earlier.of(s) {
                let e = slot.edge as usize;
                let h = [g * belief[0], g * belief[1] - self.to_hi[e]];
                let (delta, msg) = send(h, &transpose(self.mrf.cost[e]));
                pass.max_change = pass.max_change.max((msg - self.to_lo[e]).abs());
                self.to_lo[e] = msg;
                pass.bound += delta;
            }
        }
        pass
    }

    /// theta^_s = theta_s + all incoming messages (their sum `incoming`, on label 1).
    #[inline]
    fn belief(&self, s: usize, incoming: f64) -> Unary {
        let u = self.mrf.unary[s];
        [u[0], u[1] + incoming]
    }

    /// Iterated conditional modes: visits every node in index order, then the neighbours of
    /// flipped nodes first-in first-out, flipping any label whose flip lowers the energy,
    /// until no node is left to visit (or after [`MAX_POLISH_VISITS_PER_NODE`] visits per node).
    fn polish(&self, labels: &mut [u8]) {
        let n = labels.len();
        let mut queued = vec![true; n];
        let mut queue: VecDeque<u32> = (0..n as u32).collect();
        let mut visits_left = n.saturating_mul(MAX_POLISH_VISITS_PER_NODE);
        while let Some(s) = queue.pop_front() {
            let s = s as usize;
            queued[s] = false;
            if visits_left == 0 {
                return;
            }
            visits_left -= 1;
            let c = self.local_costs(s, labels);
            let l = labels[s] as usize;
            if c[1 - l] >= c[l] {
                continue;
            }
            labels[s] ^= 1;
            for slot in self.earlier.of(s).iter().chain(self.later.of(s)) {
                let t = slot.other as usize;
                if !queued[t] {
                    queued[t] = true;
                    queue.push_back(t as u32);
                }
            }
        }
    }

    /// theta_s(x) + sum over all neighbours t of theta_st(x, x_t), for x = 0, 1.
    fn local_costs(&self, s: usize, labels: &[u8]) -> Unary {
        let mut c = self.mrf.unary[s];
        for slot in self.earlier.of(s) {
            add(
                &mut c,
                self.mrf.cost[slot.edge as usize][labels[slot.other as usize] as usize],
            );
        }
        for slot in self.later.of(s) {
            add(
                &mut c,
                column(
                    &self.mrf.cost[slot.edge as usize],
                    labels[slot.other as usize],
                ),
            );
        }
        c
    }
}

/// n_s = max(n_in(s), n_out(s), 1), the number of monotonic chains through s.
#[inline]
fn chains_through(earlier: &Csr, later: &Csr, s: usize) -> usize {
    earlier.degree(s).max(later.degree(s)).max(1)
}

/// Share of the lower bound of the `ends` chains that start (backward pass) or end
/// (forward pass) at a node: ends * gamma_s * min_x theta^_s(x).
#[inline]
fn chain_ends_bound(ends: usize, gamma: f64, belief: Unary) -> f64 {
    if ends == 0 {
        return 0.0;
    }
    ends as f64 * gamma * belief[0].min(belief[1])
}

#[inline]
fn add(acc: &mut Unary, c: [f64; 2]) {
    acc[0] += c[0];
    acc[1] += c[1];
}

/// cost[.][label]: the costs of the row node's labels given the column node's label.
#[inline]
fn column(cost: &Pairwise, label: u8) -> [f64; 2] {
    [cost[0][label as usize], cost[1][label as usize]]
}

/// One message: m(y) = min_x h(x) + cost[x][y] with x the sender's label. Returns the
/// normalization constant delta = m(0) and the stored message m(1) - m(0).
#[inline]
fn send(h: Unary, cost: &Pairwise) -> (f64, f64) {
    let m0 = (h[0] + cost[0][0]).min(h[1] + cost[1][0]);
    let m1 = (h[0] + cost[0][1]).min(h[1] + cost[1][1]);
    (m0, m1 - m0)
}

/// Label of the smaller cost; ties go to 0.
#[inline]
fn argmin(c: Unary) -> u8 {
    u8::from(c[1] < c[0])
}

/// Exhaustive minimizer, for tests (at most [`MAX_BRUTE_FORCE_NODES`] nodes). Among equal
/// energies the labeling first in counting order (node 0 the lowest bit) wins.
///
/// # Panics
/// If the field has more than [`MAX_BRUTE_FORCE_NODES`] nodes.
pub fn brute_force(mrf: &BinaryMrf) -> Vec<u8> {
    let n = mrf.n_nodes();
    assert!(
        n <= MAX_BRUTE_FORCE_NODES,
        "brute_force: {n} nodes > {MAX_BRUTE_FORCE_NODES}"
    );
    let mut labels = vec![0u8; n];
    let mut best = (f64::INFINITY, labels.clone());
    for code in 0u32..(1u32 << n) {
        for (s, l) in labels.iter_mut().enumerate() {
            *l = ((code >> s) & 1) as u8;
        }
        let energy = mrf.energy(&labels);
        if energy < best.0 {
            best = (energy, labels.clone());
        }
    }
    best.1
}
