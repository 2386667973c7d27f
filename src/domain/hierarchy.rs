//! A hierarchy of the pixel graph (issue 12): coarse levels by 2x2 aggregation that carry
//! the transition functions, so that a cross field can be restricted to a coarse level
//! and prolongated back without flipping across a cut (the paper's conclusion: multigrid
//! "with care for transition functions between levels", Bommes et al. 2013).
//!
//! **Aggregation.** Coarse pixel [C, R] stands for the 2x2 block of fine pixels
//! [2C..2C+1, 2R..2R+1]. Its aggregate is one connected piece of the block's fine nodes
//! (connected through fine edges inside the block), grown breadth-first from a root: the
//! first member that carries a stroke, else the first member in row-major order. Every
//! member k gets an exact integer rotation r_k with r_root = 0 and, along an edge i -> j
//! with transition p, r_j = r_i - p (the combing rule of [`crate::param::comb`]): the
//! member's cross in the aggregate's chart is T_{r_k} (u_k, v_k). The aggregate has no
//! transition loop: if the block's 4-cycle does not compose to zero (the block's cell is
//! singular, loop sum != 0), the node that closes the loop (the last one reached) is
//! left out of the aggregate, so the members form a path. Nodes left out (that one, and
//! the members of the block's other pieces) are not averaged by the restriction; every
//! coarse pixel holds at most one node, so each coarse level is again a [`PixelGraph`]
//! and the terms, assemblers and [`crate::cross::singularities::find`] run on it as is.
//!
//! **Coarse edges.** Neighbouring coarse pixels are joined only where a fine edge joins
//! their aggregates (a discontinuity stroke that separates the fine pixels also separates
//! the coarse ones). Each fine edge i -> j between aggregates I -> J proposes
//! p_IJ = p_ij + r_j - r_i (exact integers). They agree unless a singular fine cell lies
//! between two of them; then the coarse edge takes the value most of them propose, ties
//! to the first fine edge in edge order, and the disagreement is counted
//! ([`Aggregation::n_conflicting_edges`]). With exact integers the loop sum of a coarse
//! cell is the loop sum of a closed fine path through the four aggregates, so each
//! singular fine cell is counted in exactly one coarse cell: singularities move by at
//! most a coarse cell and their indices are kept.
//!
//! **Restriction** of per-node crosses: the mean over the members of T_{r_k} (u_k, v_k).
//! Every pixel is one lattice cell of the same area, so the area-weighted mean is the
//! plain mean. The coarse level's lattice has twice the steps, so the integrals of the
//! terms (E_bend2D, E_h, which scale with the lattice's cell area and gradient matrix)
//! approximate the same integrals on the coarse level.
//!
//! **Restriction of strokes**: a stroke on fine node k pulls one of its cross vectors,
//! w_0 = u or w_1 = v, toward a direction d. The coarse cross W = T_{r_k} w has
//! W_m = w_{m + r_k}, so w_s is W_{s - r_k}: the stroke lands on U or V (odd shifts swap
//! them, shifts by two reverse d). A coarse node is constrained on U (or V) if any member
//! is; the weight is the members' sum and the direction the weight-averaged one. Summing
//! keeps E_strokes (a sum over pixels, not an integral) equal on both levels for a
//! piecewise constant field: sum_k w_k |W - d|^2 = (sum_k w_k) |W - d|^2.
//!
//! **Prolongation**: fine node k takes the cell-centred bilinear interpolation of its
//! aggregate's value and of the coarse neighbours toward its own quadrant of the block
//! (weights 9/16, 3/16, 3/16, 1/16), each neighbour's value first mapped into the
//! aggregate's chart through the coarse edge's transition, and the mix is mapped back
//! into the node's chart by T_{-r_k}. The diagonal neighbour is used only where both
//! paths to it exist and compose to the same transition (a complete, non-singular coarse
//! cell), else the three-point planar weights 1/2, 1/4, 1/4 apply; a missing neighbour
//! drops its direction (weight 3/4 to the own value and 1/4 to the other). The weights
//! are never negative, so the prolongated cross stays within the coarse values (no
//! overshoot near singularities), at the price of first order accuracy in the one-pixel
//! band along the mask's boundary; inside, restriction then prolongation is second order.
//! The node a singular block leaves out is prolongated like a member, with its rotation
//! composed along its first in-block edge; other nodes left out take the value of a
//! neighbour (breadth-first from the nodes that have one) through the fine edge's
//! transition, and nodes that no aggregate reaches keep the values they had.

use super::{EdgeDir, Lattice, Mask, PixelGraph, StrokeConstraint, Transition, NONE};
use crate::cross::transition::{into_chart_of, permute};
use std::collections::VecDeque;

/// 1D cell-centred linear interpolation: a fine pixel centre lies a quarter of a coarse
/// step from its block's centre, toward one neighbour: weight 3/4 to the own coarse value.
const NEAR: f64 = 0.75;
/// ... and 1/4 to the neighbour's.
const FAR: f64 = 0.25;
/// Planar (three-point) interpolation where the diagonal neighbour is not usable: the
/// linear function through the own value and the two side neighbours, at a quarter step
/// along both axes: 1 - 1/4 - 1/4 to the own value.
const PLANAR_OWN: f64 = 0.5;
/// The most coarse nodes one fine node is interpolated from (bilinear: four).
const MAX_STENCIL: usize = 4;
/// Coarsest level's size by default: below this many nodes a direct solve costs nothing.
pub const DEFAULT_MIN_NODES: usize = 64;
/// At most this many levels by default, level 0 included (a 4096 x 4096 mask reaches 8 x 8).
pub const DEFAULT_MAX_LEVELS: usize = 10;

/// When [`Hierarchy::build`] stops coarsening.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Coarsening {
    /// The most levels, level 0 (the pixel graph) included; 1 builds no coarse level.
    pub max_levels: usize,
    /// No level is coarsened further once it has at most this many nodes.
    pub min_nodes: usize,
}

impl Default for Coarsening {
    fn default() -> Self {
        Coarsening {
            max_levels: DEFAULT_MAX_LEVELS,
            min_nodes: DEFAULT_MIN_NODES,
        }
    }
}

impl Coarsening {
    /// Exactly `levels` levels (fewer only if the graph stops shrinking).
    pub fn levels(levels: usize) -> Self {
        Coarsening {
            max_levels: levels,
            min_nodes: 0,
        }
    }
}

/// Which cross vector a stroke pulls: u = w_0 or v = w_1 (the other two are -u, -v).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum CrossVector {
    U,
    V,
}

/// A stroke constraint on a level: `vector` of the cross at `node` is pulled toward
/// (cos theta, sin theta) with weight `weight`. On level 0 every stroke is on U (the
/// bend2d stage's [`StrokeConstraint`]); coarser levels may also constrain V.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CrossStroke {
    pub node: u32,
    pub theta: f64,
    pub weight: f64,
    pub vector: CrossVector,
}

/// One level: its graph (transitions included) and its strokes.
#[derive(Debug, Clone)]
pub struct Level {
    pub graph: PixelGraph,
    /// Sorted by node, U before V; at most one per node and vector.
    pub strokes: Vec<CrossStroke>,
}

impl Level {
    /// The strokes on `vector`, as the stroke terms read them.
    pub fn strokes_on(&self, vector: CrossVector) -> Vec<StrokeConstraint> {
        self.strokes
            .iter()
            .filter(|s| s.vector == vector)
            .map(|s| StrokeConstraint {
                node: s.node,
                theta: s.theta,
                weight: s.weight,
            })
            .collect()
    }
}

/// The prolongation of one fine node: c_k = sum_e weight_e T_{q_e} C_{node_e}.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Stencil {
    pub len: u8,
    pub nodes: [u32; MAX_STENCIL],
    pub weights: [f64; MAX_STENCIL],
    pub q: [i32; MAX_STENCIL],
}

impl Stencil {
    fn push(&mut self, node: u32, weight: f64, q: i32) {
        let k = self.len as usize;
        self.nodes[k] = node;
        self.weights[k] = weight;
        self.q[k] = q;
        self.len += 1;
    }

    /// The same stencil for a node whose cross is T_shift of this node's.
    fn shifted(&self, shift: i32) -> Stencil {
        let mut s = *self;
        for q in &mut s.q[..s.len as usize] {
            *q += shift;
        }
        s
    }

    pub fn entries(&self) -> impl Iterator<Item = (u32, f64, i32)> + '_ {
        (0..self.len as usize).map(|k| (self.nodes[k], self.weights[k], self.q[k]))
    }
}

/// The map between level k (fine) and level k + 1 (coarse).
#[derive(Debug, Clone, PartialEq)]
pub struct Aggregation {
    /// Per fine node: the coarse node whose chart `rotation` refers to, [`NONE`] for a node
    /// no aggregate has a chart for (another piece of its block).
    pub chart: Vec<u32>,
    /// Per fine node: r_k, T_{r_k} (u_k, v_k) is its cross in `chart`'s chart (exact
    /// integer; 0 for roots and where `chart` is [`NONE`]).
    pub rotation: Vec<i32>,
    /// Members of each coarse node (the fine nodes its restriction averages), compressed:
    /// those of node I are `members[member_offsets[I]..member_offsets[I + 1]]`, root first.
    pub member_offsets: Vec<u32>,
    pub members: Vec<u32>,
    /// Per fine node: how it is prolongated (empty for nodes no aggregate reaches).
    pub stencils: Vec<Stencil>,
    /// Blocks whose 4-cycle of transitions does not compose to zero (singular cells).
    pub n_singular_blocks: usize,
    /// Fine nodes outside every aggregate (not averaged by the restriction).
    pub n_left_out: usize,
    /// Fine nodes with no prolongation (they keep their values).
    pub n_unreached: usize,
    /// Coarse edges whose fine edges proposed different transitions.
    pub n_conflicting_edges: usize,
}

impl Aggregation {
    pub fn n_fine(&self) -> usize {
        self.chart.len()
    }
    pub fn n_coarse(&self) -> usize {
        self.member_offsets.len() - 1
    }
    /// The members of coarse node `c`, root first.
    pub fn members_of(&self, c: u32) -> &[u32] {
        let c = c as usize;
        &self.members[self.member_offsets[c] as usize..self.member_offsets[c + 1] as usize]
    }

    /// Coarse crosses from fine ones (`N` components per node and vector, flat): the mean
    /// over each aggregate's members of T_{r_k} (u_k, v_k).
    ///
    /// # Panics
    /// If `u` or `v` does not hold `N` values per fine node (a programming error).
    pub fn restrict<const N: usize>(&self, u: &[f64], v: &[f64]) -> (Vec<f64>, Vec<f64>) {
        assert_eq!(u.len(), N * self.n_fine(), "restrict: u size");
        assert_eq!(v.len(), N * self.n_fine(), "restrict: v size");
        let (mut cu, mut cv) = (
            vec![0.0; N * self.n_coarse()],
            vec![0.0; N * self.n_coarse()],
        );
        for c in 0..self.n_coarse() {
            let members = self.members_of(c as u32);
            let inv = 1.0 / members.len() as f64;
            for &k in members {
                let (a, b) = permute(self.rotation[k as usize], at::<N>(u, k), at::<N>(v, k));
                for d in 0..N {
                    cu[N * c + d] += inv * a[d];
                    cv[N * c + d] += inv * b[d];
                }
            }
        }
        (cu, cv)
    }

    /// Fine crosses from coarse ones by the stencils (module docs); fine nodes without a
    /// stencil keep the values `u`, `v` hold.
    ///
    /// # Panics
    /// If the slices do not hold `N` values per node of their level (a programming error).
    pub fn prolongate<const N: usize>(&self, cu: &[f64], cv: &[f64], u: &mut [f64], v: &mut [f64]) {
        assert_eq!(cu.len(), N * self.n_coarse(), "prolongate: coarse u size");
        assert_eq!(cv.len(), N * self.n_coarse(), "prolongate: coarse v size");
        assert_eq!(u.len(), N * self.n_fine(), "prolongate: u size");
        assert_eq!(v.len(), N * self.n_fine(), "prolongate: v size");
        for (k, s) in self.stencils.iter().enumerate() {
            if s.len == 0 {
                continue;
            }
            let (mut a, mut b) = ([0.0; N], [0.0; N]);
            for (c, w, q) in s.entries() {
                let (x, y) = permute(q, at::<N>(cu, c), at::<N>(cv, c));
                for d in 0..N {
                    a[d] += w * x[d];
                    b[d] += w * y[d];
                }
            }
            u[N * k..N * k + N].copy_from_slice(&a);
            v[N * k..N * k + N].copy_from_slice(&b);
        }
    }

    /// Piecewise constant prolongation: each member takes T_{-r_k} of its aggregate's value
    /// (the transpose of the restriction up to the 1/|I| factors); other nodes keep theirs.
    pub fn prolongate_constant<const N: usize>(
        &self,
        cu: &[f64],
        cv: &[f64],
        u: &mut [f64],
        v: &mut [f64],
    ) {
        for c in 0..self.n_coarse() {
            for &k in self.members_of(c as u32) {
                let (a, b) = permute(
                    -self.rotation[k as usize],
                    at::<N>(cu, c as u32),
                    at::<N>(cv, c as u32),
                );
                let k = k as usize;
                u[N * k..N * k + N].copy_from_slice(&a);
                v[N * k..N * k + N].copy_from_slice(&b);
            }
        }
    }

    /// The strokes of the coarse level (module docs): each fine stroke mapped into its
    /// node's chart, then summed per coarse node and vector.
    pub fn restrict_strokes(&self, strokes: &[CrossStroke]) -> Vec<CrossStroke> {
        // Each stroke in its coarse node's chart: (coarse node, vector, weight, direction).
        let mut mapped: Vec<(u32, CrossVector, f64, [f64; 2])> = strokes
            .iter()
            .filter_map(|s| {
                let k = s.node as usize;
                let &c = self.chart.get(k).filter(|&&c| c != NONE)?;
                let from = match s.vector {
                    CrossVector::U => 0,
                    CrossVector::V => 1,
                };
                // w_from = W_{from - r}; W_2 = -U, W_3 = -V.
                let slot = (from - self.rotation[k]).rem_euclid(4);
                let sign = if slot >= 2 { -1.0 } else { 1.0 };
                let vector = if slot % 2 == 0 {
                    CrossVector::U
                } else {
                    CrossVector::V
                };
                let d = [sign * s.theta.cos(), sign * s.theta.sin()];
                Some((c, vector, s.weight.max(0.0), d))
            })
            .collect();
        // A stable sort keeps the input order inside each group: the sums are deterministic.
        mapped.sort_by_key(|m| (m.0, m.1));
        let mut out: Vec<CrossStroke> = Vec::new();
        for group in mapped.chunk_by(|a, b| (a.0, a.1) == (b.0, b.1)) {
            let weight: f64 = group.iter().map(|m| m.2).sum();
            // The weighted mean direction; the plain mean where all weights are zero.
            let dir = group.iter().fold([0.0, 0.0], |acc, m| {
                let w = if weight > 0.0 { m.2 } else { 1.0 };
                [acc[0] + w * m.3[0], acc[1] + w * m.3[1]]
            });
            out.push(CrossStroke {
                node: group[0].0,
                theta: dir[1].atan2(dir[0]),
                weight,
                vector: group[0].1,
            });
        }
        out
    }
}

fn at<const N: usize>(x: &[f64], node: u32) -> [f64; N] {
    let k = N * node as usize;
    let mut out = [0.0; N];
    out.copy_from_slice(&x[k..k + N]);
    out
}

/// Level 0 (the pixel graph) and its coarsenings; `aggregations[k]` maps level k to k + 1.
#[derive(Debug, Clone)]
pub struct Hierarchy {
    pub levels: Vec<Level>,
    pub aggregations: Vec<Aggregation>,
}

impl Hierarchy {
    /// Coarsens `graph` (with its transitions) and its stroke constraints (all on u, as
    /// the bend2d stage has them) until `coarsening` says stop or a level stops shrinking.
    pub fn build(
        graph: &PixelGraph,
        strokes: &[StrokeConstraint],
        coarsening: Coarsening,
    ) -> Hierarchy {
        let strokes0: Vec<CrossStroke> = strokes
            .iter()
            .filter(|s| (s.node as usize) < graph.n_nodes())
            .map(|s| CrossStroke {
                node: s.node,
                theta: s.theta,
                weight: s.weight,
                vector: CrossVector::U,
            })
            .collect();
        let mut levels = vec![Level {
            graph: graph.clone(),
            strokes: strokes0,
        }];
        let mut aggregations = Vec::new();
        while levels.len() < coarsening.max_levels {
            let last = levels.last().expect("level 0 exists");
            let n = last.graph.n_nodes();
            if n <= coarsening.min_nodes || n <= 1 {
                break;
            }
            let (agg, coarse) = aggregate(last);
            if coarse.graph.n_nodes() >= n {
                break;
            }
            aggregations.push(agg);
            levels.push(coarse);
        }
        Hierarchy {
            levels,
            aggregations,
        }
    }

    pub fn n_levels(&self) -> usize {
        self.levels.len()
    }

    /// Level-0 crosses restricted to `level` (`N` components per node and vector).
    pub fn restrict_to<const N: usize>(
        &self,
        level: usize,
        u: &[f64],
        v: &[f64],
    ) -> (Vec<f64>, Vec<f64>) {
        let (mut u, mut v) = (u.to_vec(), v.to_vec());
        for agg in &self.aggregations[..level] {
            (u, v) = agg.restrict::<N>(&u, &v);
        }
        (u, v)
    }

    /// Crosses on `level` prolongated to level 0. Nodes no aggregate reaches take the
    /// values of `base_u`, `base_v` (level-0 crosses, restricted to the levels between).
    pub fn prolongate_from<const N: usize>(
        &self,
        level: usize,
        cu: &[f64],
        cv: &[f64],
        base_u: &[f64],
        base_v: &[f64],
    ) -> (Vec<f64>, Vec<f64>) {
        let mut bases = vec![(base_u.to_vec(), base_v.to_vec())];
        for agg in &self.aggregations[..level.saturating_sub(1)] {
            let (bu, bv) = bases.last().expect("level 0 base");
            let next = agg.restrict::<N>(bu, bv);
            bases.push(next);
        }
        let (mut u, mut v) = (cu.to_vec(), cv.to_vec());
        for l in (0..level).rev() {
            let (mut fu, mut fv) = bases.pop().expect("one base per level");
            self.aggregations[l].prolongate::<N>(&u, &v, &mut fu, &mut fv);
            (u, v) = (fu, fv);
        }
        (u, v)
    }
}

/// The block (coarse pixel) of a fine pixel.
fn block_of(px: [u32; 2]) -> [u32; 2] {
    [px[0] / 2, px[1] / 2]
}

/// Along edge e = (i, j) with transition p, from node `a` to its other end: the combing
/// rule r_j = r_i - p, read in either direction.
fn rotation_across(ends: [u32; 2], p: i32, a: u32, r_a: i32) -> i32 {
    if ends[0] == a {
        r_a - p
    } else {
        r_a + p
    }
}

/// Coarsens one level (module docs).
fn aggregate(level: &Level) -> (Aggregation, Level) {
    let fine = &level.graph;
    let n = fine.n_nodes();
    let (w, h) = (fine.width, fine.height);
    let (wc, hc) = (w.div_ceil(2), h.div_ceil(2));
    let (offsets, nbrs, edge_ids) = fine.csr();
    let ends = fine.edges();
    let mut has_stroke = vec![false; n];
    for s in &level.strokes {
        has_stroke[s.node as usize] = true;
    }

    // Aggregates, block by block in row-major order (the coarse graph numbers its nodes
    // in the same order).
    let mut chart = vec![NONE; n];
    let mut rotation = vec![0i32; n];
    let mut member_offsets = vec![0u32];
    let mut members = Vec::with_capacity(n);
    let mut inside = vec![false; wc * hc];
    // Nodes a singular block left out, with the block's aggregate index.
    let mut loop_closers: Vec<(u32, u32)> = Vec::new();
    let mut n_singular_blocks = 0;
    let mut in_block = Vec::with_capacity(4);
    let mut reached: Vec<u32> = Vec::with_capacity(4);
    for br in 0..hc {
        for bc in 0..wc {
            in_block.clear();
            for (dc, dr) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                if let Some(k) = fine.node_at(2 * bc + dc, 2 * br + dr) {
                    in_block.push(k);
                }
            }
            let Some(&first) = in_block.first() else {
                continue;
            };
            let root = in_block
                .iter()
                .copied()
                .find(|&k| has_stroke[k as usize])
                .unwrap_or(first);
            let block = [bc as u32, br as u32];
            let agg = (member_offsets.len() - 1) as u32;
            // Breadth-first over the block's internal edges.
            reached.clear();
            reached.push(root);
            rotation[root as usize] = 0;
            let mut head = 0;
            while head < reached.len() {
                let a = reached[head];
                head += 1;
                for s in offsets[a as usize] as usize..offsets[a as usize + 1] as usize {
                    let (b, e) = (nbrs[s], edge_ids[s]);
                    if block_of(fine.pixel(b)) != block || reached.contains(&b) {
                        continue;
                    }
                    let p = fine.transition(e).p;
                    rotation[b as usize] =
                        rotation_across(ends[e as usize], p, a, rotation[a as usize]);
                    reached.push(b);
                }
            }
            // A transition loop inside: leave out the node that closes it (the last one
            // reached) until the rest composes consistently.
            let consistent = |reached: &[u32], rotation: &[i32]| {
                reached.iter().all(|&a| {
                    (offsets[a as usize] as usize..offsets[a as usize + 1] as usize).all(|s| {
                        let (b, e) = (nbrs[s], edge_ids[s]);
                        if !reached.contains(&b) {
                            return true;
                        }
                        let [i, j] = ends[e as usize];
                        fine.transition(e).p + rotation[j as usize] - rotation[i as usize] == 0
                    })
                })
            };
            if !consistent(&reached, &rotation) {
                n_singular_blocks += 1;
                while reached.len() > 1 && !consistent(&reached, &rotation) {
                    let out = reached.pop().expect("more than one reached");
                    rotation[out as usize] = 0;
                    loop_closers.push((out, agg));
                }
            }
            for &k in &reached {
                chart[k as usize] = agg;
                members.push(k);
            }
            member_offsets.push(members.len() as u32);
            inside[br * wc + bc] = true;
        }
    }
    let n_members = members.len();

    // Coarse edge proposals, per (first block, direction): (p_IJ, fixed) per fine edge.
    let slot = |block: [u32; 2], dir: EdgeDir| {
        2 * (block[1] as usize * wc + block[0] as usize) + usize::from(dir == EdgeDir::Up)
    };
    let mut proposals: Vec<Vec<(i32, bool)>> = vec![Vec::new(); 2 * wc * hc];
    for (e, &[i, j]) in ends.iter().enumerate() {
        let (ci, cj) = (chart[i as usize], chart[j as usize]);
        if ci == NONE || cj == NONE || ci == cj {
            continue;
        }
        let t = fine.transition(e as u32);
        let p = t.p + rotation[j as usize] - rotation[i as usize];
        proposals[slot(block_of(fine.pixel(i)), fine.edge_dir(e as u32))].push((p, t.fixed));
    }
    let lattice = Lattice {
        a1: fine.lattice.a1.map(|x| 2.0 * x),
        a2: fine.lattice.a2.map(|x| 2.0 * x),
    };
    let mask = Mask::new(wc, hc, inside);
    let mut coarse = PixelGraph::with_edges(&mask, lattice, &|px, dir| {
        !proposals[slot(px, dir)].is_empty()
    });
    debug_assert_eq!(coarse.n_nodes(), member_offsets.len() - 1);
    let mut n_conflicting_edges = 0;
    for e in 0..coarse.n_edges() as u32 {
        let [i, _] = coarse.edges()[e as usize];
        let props = &proposals[slot(coarse.pixel(i), coarse.edge_dir(e))];
        // The most proposed value, ties to the first proposed.
        let mut best = props[0].0;
        let mut best_count = 0;
        for &(p, _) in props {
            let count = props.iter().filter(|x| x.0 == p).count();
            if count > best_count {
                (best, best_count) = (p, count);
            }
        }
        if best_count < props.len() {
            n_conflicting_edges += 1;
        }
        coarse.set_transition(
            e,
            Transition {
                p: best,
                fixed: props.iter().all(|x| x.1),
            },
        );
    }

    // Prolongation stencils of the members and of the nodes singular blocks left out.
    let mut stencils = vec![Stencil::default(); n];
    for (k, st) in stencils.iter_mut().enumerate() {
        if chart[k] != NONE {
            *st = bilinear(&coarse, chart[k], fine.pixel(k as u32), -rotation[k]);
        }
    }
    let n_left_out = n - n_members;
    for &(out, agg) in &loop_closers {
        let o = out as usize;
        let link = (offsets[o] as usize..offsets[o + 1] as usize)
            .find(|&s| chart[nbrs[s] as usize] == agg);
        if let Some(s) = link {
            let (a, e) = (nbrs[s], edge_ids[s]);
            rotation[o] = rotation_across(
                ends[e as usize],
                fine.transition(e).p,
                a,
                rotation[a as usize],
            );
            chart[o] = agg;
            stencils[o] = bilinear(&coarse, agg, fine.pixel(out), -rotation[o]);
        }
    }
    // The rest: breadth-first from the nodes that have a stencil, through the fine edges'
    // transitions (c_b = T_q c_a with q = p from i to j, -p from j to i).
    let mut queue: VecDeque<u32> = (0..n as u32)
        .filter(|&k| stencils[k as usize].len > 0)
        .collect();
    while let Some(a) = queue.pop_front() {
        for s in offsets[a as usize] as usize..offsets[a as usize + 1] as usize {
            let (b, e) = (nbrs[s], edge_ids[s]);
            if stencils[b as usize].len > 0 {
                continue;
            }
            let p = fine.transition(e).p;
            let q = if ends[e as usize][0] == a { p } else { -p };
            stencils[b as usize] = stencils[a as usize].shifted(q);
            queue.push_back(b);
        }
    }
    let n_unreached = stencils.iter().filter(|s| s.len == 0).count();

    let agg = Aggregation {
        chart,
        rotation,
        member_offsets,
        members,
        stencils,
        n_singular_blocks,
        n_left_out,
        n_unreached,
        n_conflicting_edges,
    };
    let strokes = agg.restrict_strokes(&level.strokes);
    (
        agg,
        Level {
            graph: coarse,
            strokes,
        },
    )
}

/// The bilinear stencil (module docs) of a fine node at `pixel` in aggregate `c`, whose
/// cross is T_{shift} of the value interpolated in `c`'s chart.
fn bilinear(coarse: &PixelGraph, c: u32, pixel: [u32; 2], shift: i32) -> Stencil {
    let (nb, ne) = (coarse.neighbours(), coarse.node_edges());
    // Toward the node's quadrant of the block: left for even columns, up (row - 1) for
    // even rows. Directions index [right, up, left, down].
    let hdir = if pixel[0] % 2 == 0 { 2 } else { 0 };
    let vdir = if pixel[1] % 2 == 0 { 1 } else { 3 };
    // Neighbour of `a` in `dir` and the transition that maps its value into a's chart.
    let step = |a: u32, dir: usize| -> Option<(u32, i32)> {
        let b = nb[a as usize][dir];
        (b != NONE).then(|| {
            let e = ne[a as usize][dir];
            let first = coarse.edges()[e as usize][0] == a;
            (b, into_chart_of(first, coarse.transition(e).p))
        })
    };
    let hn = step(c, hdir);
    let vn = step(c, vdir);
    let mut s = Stencil::default();
    match (hn, vn) {
        (Some((hc, qh)), Some((vc, qv))) => {
            let via_h = step(hc, vdir).map(|(d, q)| (d, qh + q));
            let via_v = step(vc, hdir).map(|(d, q)| (d, qv + q));
            match (via_h, via_v) {
                (Some(a), Some(b)) if a == b => {
                    s.push(c, NEAR * NEAR, shift);
                    s.push(hc, FAR * NEAR, qh + shift);
                    s.push(vc, NEAR * FAR, qv + shift);
                    s.push(a.0, FAR * FAR, a.1 + shift);
                }
                _ => {
                    s.push(c, PLANAR_OWN, shift);
                    s.push(hc, FAR, qh + shift);
                    s.push(vc, FAR, qv + shift);
                }
            }
        }
        (Some((x, q)), None) | (None, Some((x, q))) => {
            s.push(c, NEAR, shift);
            s.push(x, FAR, q + shift);
        }
        (None, None) => s.push(c, 1.0, shift),
    }
    s
}
