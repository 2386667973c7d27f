//! Combing a cross field over a spanning tree (Bommes et al. 2009, as used by the
//! parametrization of Sec. 8).
//!
//! Each edge i -> j carries a transition p_ij: the cross at i in the chart of j is
//! T_p [u_i, v_i] ([`crate::cross::transition::permute`]). Combing picks one rotation r_k
//! (mod 4) per node so that the combed crosses T_{r_k} [u_k, v_k] agree along the edges of
//! a breadth-first spanning tree of every patch: from i to j, r_j = r_i - p_ij. What is
//! left on an edge is p'_ij = p_ij + r_j - r_i (mod 4). It is zero on tree edges and on
//! every edge whose loops enclose no singularity; the edges where it is not zero are the
//! *cut*: across them the combed crosses differ by a quarter or half turn, so the
//! parametrization may not be continuous there (a seam).

use crate::cross::transition::permute;
use crate::domain::PixelGraph;
use std::collections::VecDeque;

/// The rotation of every node and the edges left with a nonzero transition.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Combing {
    /// r_k in 0..4 per node.
    pub rotation: Vec<u8>,
    /// Per edge: p'_ij mod 4 is not zero.
    pub cut: Vec<bool>,
}

impl Combing {
    pub fn n_cut(&self) -> usize {
        self.cut.iter().filter(|&&c| c).count()
    }
}

/// Combs the transitions of `graph` over a breadth-first tree from the first node of each
/// patch (deterministic: neighbours in right, up, left, down order).
pub fn comb(graph: &PixelGraph) -> Combing {
    let n = graph.n_nodes();
    let (offsets, nbrs, edges) = graph.csr();
    let ends = graph.edges();
    let mut rotation = vec![0i32; n];
    let mut seen = vec![false; n];
    let mut queue = VecDeque::new();
    for root in 0..n {
        if seen[root] {
            continue;
        }
        seen[root] = true;
        queue.push_back(root as u32);
        while let Some(a) = queue.pop_front() {
            let range = offsets[a as usize] as usize..offsets[a as usize + 1] as usize;
            for k in range {
                let (b, e) = (nbrs[k], edges[k]);
                if seen[b as usize] {
                    continue;
                }
                seen[b as usize] = true;
                let p = graph.transition(e).p;
                // Stored as (first, second) = (i, j): r_j = r_i - p, so r_i = r_j + p.
                rotation[b as usize] = if ends[e as usize][0] == a {
                    rotation[a as usize] - p
                } else {
                    rotation[a as usize] + p
                }
                .rem_euclid(4);
                queue.push_back(b);
            }
        }
    }
    let cut = ends
        .iter()
        .enumerate()
        .map(|(e, &[i, j])| {
            let p = graph.transition(e as u32).p;
            (p + rotation[j as usize] - rotation[i as usize]).rem_euclid(4) != 0
        })
        .collect();
    Combing {
        rotation: rotation.into_iter().map(|r| r as u8).collect(),
        cut,
    }
}

/// The combed cross per node: T_{r_k} [u_k, v_k], from flat (x, y) per node arrays.
pub fn combed_frames(combing: &Combing, u: &[f64], v: &[f64]) -> Vec<([f64; 2], [f64; 2])> {
    combing
        .rotation
        .iter()
        .enumerate()
        .map(|(k, &r)| permute(r as i32, [u[2 * k], u[2 * k + 1]], [v[2 * k], v[2 * k + 1]]))
        .collect()
}

/// Combs `graph` ([`comb`]) and rewrites its transitions for the combed crosses:
/// p'_ij = p_ij + r_j - r_i, kept as the exact integer (not mod 4) so that the loop sums
/// of [`crate::cross::singularities::find`] and with them the singularities are unchanged.
/// Afterwards a second [`comb`] finds every rotation 0 and the same cut.
///
/// Apply the returned rotations to the node frames with [`rotate_frames`]: graph and
/// frames must be combed together, or the transitions no longer describe the field.
pub fn comb_in_place(graph: &mut PixelGraph) -> Combing {
    let combing = comb(graph);
    for (e, &[i, j]) in graph.edges().to_vec().iter().enumerate() {
        let mut t = graph.transition(e as u32);
        t.p += combing.rotation[j as usize] as i32 - combing.rotation[i as usize] as i32;
        graph.set_transition(e as u32, t);
    }
    combing
}

/// Replaces every node frame (u_k, v_k) by T_{r_k} (u_k, v_k): `u`, `v` hold `N`
/// components per node (2 for the 2D cross, 3 for the lifted one).
pub fn rotate_frames<const N: usize>(rotation: &[u8], u: &mut [f64], v: &mut [f64]) {
    for (k, &r) in rotation.iter().enumerate() {
        let range = N * k..N * k + N;
        let a: [f64; N] = u[range.clone()].try_into().expect("N components per node");
        let b: [f64; N] = v[range.clone()].try_into().expect("N components per node");
        let (a, b) = permute(r as i32, a, b);
        u[range.clone()].copy_from_slice(&a);
        v[range].copy_from_slice(&b);
    }
}
