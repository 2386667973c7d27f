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
//! LB = sum_e delta_e + sum_s max(0, n_s - n_in(s)) min_x theta^_s(x) / n_s,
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
//! flips that lower the energy, in index order, until none is left).
//!
//! # Guarantees
//! On trees (and chains) the bound reaches the optimum and the decoded labeling is a global
//! minimum. For submodular costs (theta(0,0) + theta(1,1) <= theta(0,1) + theta(1,0), e.g.
//! the |a - b| costs of the paper whenever the two candidates keep their sign) the LP
//! relaxation is tight and TRW-S converges to the optimum. Otherwise there is no a priori
//! guarantee on the energy; what always holds is
//! - `lower_bound <= min_x E(x) <= energy` (up to rounding), so `energy - lower_bound`
//!   is an a posteriori certificate: `energy - min_x E(x) <= energy - lower_bound`;
//! - the labeling is a local minimum for single flips: changing any one label does not
//!   lower the energy (unless [`MAX_POLISH_SWEEPS`] ran out, which needs pathological costs);
//! - its energy is no higher than that of any labeling decoded during the passes.

use crate::error::{Error, Result};

/// Default cap on forward + backward iterations.
pub const DEFAULT_MAX_ITERS: usize = 100;
/// Default relative tolerance on the improvement of the lower bound.
pub const DEFAULT_TOL: f64 = 1e-9;
/// Iterations with a stalled bound and no better labeling after which TRW-S stops even if
/// the messages still move (they may wander on a plateau of the bound).
pub const STALL_PATIENCE: usize = 10;
/// Cap on the sweeps of the final single-flip polishing (each sweep lowers the energy).
pub const MAX_POLISH_SWEEPS: usize = 100;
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
        let mut mrf = BinaryMrf { unary: vec![[0.0; 2]; n_nodes], ..Default::default() };
        if n_nodes > u32::MAX as usize {
            mrf.record(format!("labeling: {n_nodes} nodes exceed the supported {}", u32::MAX));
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
            self.record(format!("labeling: unary on node {node} of {}", self.n_nodes()));
        } else if !costs.iter().all(|c| c.is_finite()) {
            self.record(format!("labeling: non-finite unary cost {costs:?} on node {node}"));
        } else {
            self.unary[node] = costs;
        }
    }

    /// Adds the edge (i, j) with costs[label_i][label_j]. Parallel edges add up.
    pub fn add_edge(&mut self, i: usize, j: usize, costs: Pairwise) {
        let n = self.n_nodes();
        if i >= n || j >= n {
            self.record(format!("labeling: edge ({i}, {j}) out of range for {n} nodes"));
        } else if i == j {
            self.record(format!("labeling: self-loop on node {i}"));
        } else if !costs.iter().flatten().all(|c| c.is_finite()) {
            self.record(format!("labeling: non-finite pairwise cost {costs:?} on edge ({i}, {j})"));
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
        let unary: f64 = self.unary.iter().zip(labels).map(|(u, &l)| u[l as usize]).sum();
        let pairwise: f64 = (0..self.n_edges())
            .map(|e| self.cost[e][labels[self.lo[e] as usize] as usize][labels[self.hi[e] as usize] as usize])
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
        TrwsParams { max_iters: DEFAULT_MAX_ITERS, tol: DEFAULT_TOL }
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
        return Ok((Vec::new(), TrwsReport { iterations: 0, energy: 0.0, lower_bound: 0.0 }));
    }
    let mut solver = Trws::new(mrf);
    let mut best = Best::new();
    let mut stop = Stopping::new(params.tol, max_abs_cost(mrf));
    let mut iterations = 0;
    while iterations < params.max_iters {
        iterations += 1;
        let forward = solver.forward_pass();
        let improved_fwd = best.offer(mrf, &solver.labels, forward.bound);
        let backward = solver.backward_pass();
        let improved_bwd = best.offer(mrf, &solver.labels, backward.bound);
        let change = forward.max_change.max(backward.max_change);
        if stop.done(&best, backward.bound, change, improved_fwd || improved_bwd) {
            break;
        }
    }
    solver.polish(&mut best.labels);
    best.energy = mrf.energy(&best.labels);
    let report = TrwsReport { iterations, energy: best.energy, lower_bound: best.bound };
    Ok((best.labels, report))
}

fn check_params(params: &TrwsParams) -> Result<()> {
    if params.max_iters == 0 {
        return Err(Error::input("labeling: TRW-S needs max_iters >= 1"));
    }
    if !(params.tol.is_finite() && params.tol >= 0.0) {
        return Err(Error::input(format!("labeling: TRW-S tolerance {} must be finite and >= 0", params.tol)));
    }
    Ok(())
}

/// Largest |cost| of the field, the scale of the messages.
fn max_abs_cost(mrf: &BinaryMrf) -> f64 {
    let unary = mrf.unary.iter().flatten();
    let pairwise = mrf.cost.iter().flatten().flatten();
    unary.chain(pairwise).fold(0.0, |m, c| m.max(c.abs()))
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
        Stopping { tol, cost_scale, prev_bound: f64::NEG_INFINITY, stalled: 0 }
    }

    /// Whether to stop after an iteration that ended with `bound`, changed no message by
    /// more than `change` and found a better labeling or not (`improved`).
    fn done(&mut self, best: &Best, bound: f64, change: f64, improved: bool) -> bool {
        let gap_scale = best.energy.abs().max(best.bound.abs());
        if best.energy - best.bound <= self.tol * gap_scale {
            return true;
        }
        let bound_stalled = self.prev_bound.is_finite() && bound - self.prev_bound <= self.tol * bound.abs();
        self.prev_bound = bound;
        self.stalled = if bound_stalled && !improved { self.stalled + 1 } else { 0 };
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
        Best { labels: Vec::new(), energy: f64::INFINITY, bound: f64::NEG_INFINITY }
    }

    /// Keeps `labels` if better; returns whether they were.
    fn offer(&mut self, mrf: &BinaryMrf, labels: &[u8], bound: f64) -> bool {
        self.bound = self.bound.max(bound);
        let energy = mrf.energy(labels);
        let better = energy < self.energy;
        if better {
            self.energy = energy;
            self.labels.clear();
            self.labels.extend_from_slice(labels);
        }
        better
    }
}

/// Compressed adjacency: the edges of node s are `edges[start[s]..start[s + 1]]`.
struct Csr {
    start: Vec<u32>,
    edges: Vec<u32>,
}

impl Csr {
    /// Groups the edge ids by `owner[e]`, keeping insertion order within a node.
    fn group(n_nodes: usize, owner: &[u32]) -> Self {
        let mut start = vec![0u32; n_nodes + 1];
        for &s in owner {
            start[s as usize + 1] += 1;
        }
        for s in 0..n_nodes {
            start[s + 1] += start[s];
        }
        let mut next = start.clone();
        let mut edges = vec![0u32; owner.len()];
        for (e, &s) in owner.iter().enumerate() {
            edges[next[s as usize] as usize] = e as u32;
            next[s as usize] += 1;
        }
        Csr { start, edges }
    }

    fn of(&self, s: usize) -> &[u32] {
        &self.edges[self.start[s] as usize..self.start[s + 1] as usize]
    }

    fn degree(&self, s: usize) -> usize {
        (self.start[s + 1] - self.start[s]) as usize
    }
}

/// Message-passing state. Messages are stored as M(1) - M(0) (with M(0) = 0).
struct Trws<'a> {
    mrf: &'a BinaryMrf,
    /// Edges to earlier nodes (node is the edge's `hi`).
    earlier: Csr,
    /// Edges to later nodes (node is the edge's `lo`).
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
        let earlier = Csr::group(n, &mrf.hi);
        let later = Csr::group(n, &mrf.lo);
        let gamma = (0..n)
            .map(|s| 1.0 / earlier.degree(s).max(later.degree(s)).max(1) as f64)
            .collect();
        let m = mrf.n_edges();
        Trws { mrf, earlier, later, gamma, to_hi: vec![0.0; m], to_lo: vec![0.0; m], labels: vec![0; n] }
    }

    /// theta^_s = theta_s + all incoming messages.
    fn belief(&self, s: usize) -> Unary {
        let incoming: f64 = self.earlier.of(s).iter().map(|&e| self.to_hi[e as usize]).sum::<f64>()
            + self.later.of(s).iter().map(|&e| self.to_lo[e as usize]).sum::<f64>();
        let u = self.mrf.unary[s];
        [u[0], u[1] + incoming]
    }

    /// Share of the lower bound of the chains that start (or end) at s, of which there are
    /// n_s - n_other.
    fn chain_ends_bound(&self, s: usize, belief: Unary, n_other: usize) -> f64 {
        let n_s = self.earlier.degree(s).max(self.later.degree(s)).max(1);
        let ends = (n_s - n_other) as f64;
        ends * self.gamma[s] * belief[0].min(belief[1])
    }

    /// Increasing order: decode, send messages to later nodes.
    fn forward_pass(&mut self) -> PassResult {
        let (mut bound, mut max_change) = (0.0, 0.0f64);
        for s in 0..self.mrf.n_nodes() {
            let belief = self.belief(s);
            self.labels[s] = self.decode_forward(s);
            bound += self.chain_ends_bound(s, belief, self.later.degree(s));
            let g = self.gamma[s];
            for &e in self.later.of(s) {
                let e = e as usize;
                let h = [g * belief[0], g * belief[1] - self.to_lo[e]];
                let (delta, msg) = send(h, &self.mrf.cost[e]);
                max_change = max_change.max((msg - self.to_hi[e]).abs());
                self.to_hi[e] = msg;
                bound += delta;
            }
        }
        PassResult { bound, max_change }
    }

    /// Decreasing order: decode, send messages to earlier nodes.
    fn backward_pass(&mut self) -> PassResult {
        let (mut bound, mut max_change) = (0.0, 0.0f64);
        for s in (0..self.mrf.n_nodes()).rev() {
            let belief = self.belief(s);
            self.labels[s] = self.decode_backward(s);
            bound += self.chain_ends_bound(s, belief, self.earlier.degree(s));
            let g = self.gamma[s];
            for &e in self.earlier.of(s) {
                let e = e as usize;
                let h = [g * belief[0], g * belief[1] - self.to_hi[e]];
                let (delta, msg) = send(h, &transpose(self.mrf.cost[e]));
                max_change = max_change.max((msg - self.to_lo[e]).abs());
                self.to_lo[e] = msg;
                bound += delta;
            }
        }
        PassResult { bound, max_change }
    }

    /// argmin_x theta_s(x) + sum_(u < s) theta_us(x_u, x) + sum_(t > s) M_ts(x).
    fn decode_forward(&self, s: usize) -> u8 {
        let mut c = self.mrf.unary[s];
        for &e in self.earlier.of(s) {
            let row = self.mrf.cost[e as usize][self.labels[self.mrf.lo[e as usize] as usize] as usize];
            c[0] += row[0];
            c[1] += row[1];
        }
        for &e in self.later.of(s) {
            c[1] += self.to_lo[e as usize];
        }
        argmin(c)
    }

    /// argmin_x theta_s(x) + sum_(t > s) theta_st(x, x_t) + sum_(u < s) M_us(x).
    fn decode_backward(&self, s: usize) -> u8 {
        let mut c = self.mrf.unary[s];
        for &e in self.later.of(s) {
            let cost = &self.mrf.cost[e as usize];
            let t_label = self.labels[self.mrf.hi[e as usize] as usize] as usize;
            c[0] += cost[0][t_label];
            c[1] += cost[1][t_label];
        }
        for &e in self.earlier.of(s) {
            c[1] += self.to_hi[e as usize];
        }
        argmin(c)
    }
}

impl Trws<'_> {
    /// Iterated conditional modes: sweeps the nodes in order, flipping any label whose
    /// flip lowers the energy, until a sweep flips none (at most [`MAX_POLISH_SWEEPS`]).
    fn polish(&self, labels: &mut [u8]) {
        for _ in 0..MAX_POLISH_SWEEPS {
            let mut flipped = false;
            for s in 0..labels.len() {
                let c = self.local_costs(s, labels);
                let l = labels[s] as usize;
                if c[1 - l] < c[l] {
                    labels[s] = 1 - labels[s];
                    flipped = true;
                }
            }
            if !flipped {
                return;
            }
        }
    }

    /// theta_s(x) + sum over all neighbours t of theta_st(x, x_t), for x = 0, 1.
    fn local_costs(&self, s: usize, labels: &[u8]) -> Unary {
        let mut c = self.mrf.unary[s];
        for &e in self.earlier.of(s) {
            let row = self.mrf.cost[e as usize][labels[self.mrf.lo[e as usize] as usize] as usize];
            c[0] += row[0];
            c[1] += row[1];
        }
        for &e in self.later.of(s) {
            let cost = &self.mrf.cost[e as usize];
            let t_label = labels[self.mrf.hi[e as usize] as usize] as usize;
            c[0] += cost[0][t_label];
            c[1] += cost[1][t_label];
        }
        c
    }
}

/// Lower bound and largest message change of one pass.
struct PassResult {
    bound: f64,
    max_change: f64,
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
    assert!(n <= MAX_BRUTE_FORCE_NODES, "brute_force: {n} nodes > {MAX_BRUTE_FORCE_NODES}");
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
