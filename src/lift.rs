//! The local 3D lift of a 2D cross field (Sec. 5.3, Appendix).
//!
//! Orthogonality U.V = u.v + u_z v_z = 0 plus minimal foreshortening (u_z = -v_z when
//! u.v > 0, u_z = v_z otherwise) leave two candidates per pixel, u_z = +-sqrt(|u.v|): the
//! convex / concave ambiguity. The sign is chosen per pixel by a binary labeling over the
//! pixel graph (TRW-S, [`crate::solvers::trws`]) whose pairwise cost is the absolute
//! difference of the candidates' z components (U_z and V_z) across each edge, with the
//! neighbour's cross brought into the pixel's chart by the edge's transition function.
//! Hints are unary costs (0 for the label whose normal leans toward the hint, 1 for the
//! other, as in the Appendix).
//!
//! The pairwise cost cannot order two sign regions of u.v against each other: where u.v
//! changes sign both candidates have |u_z| = |v_z| -> 0 and the two relative labelings cost
//! the same (the lift cannot tell whether U or V crosses the image plane there). So after
//! TRW-S every region over which u.v keeps its sign is a unit: an unhinted region is flipped
//! when that lowers E_bend3D (Eq. 4) of the lifted candidates across its border (greedy,
//! deterministic order, regions holding hints stay as the hints say). A patch without any
//! hint finally gets the convex default: the labels of the whole patch are flipped when that
//! makes the normals near its border lean outward (away from the patch's centroid) on
//! balance.

use crate::cross::transition::{into_chart_of, permute};
use crate::domain::{PixelGraph, NONE};
use crate::error::{Error, Result};
use crate::solvers::trws::{trws, BinaryMrf, TrwsParams, TrwsReport};
use crate::term::Residual;
use crate::terms::Bend3d;
use crate::variables::Variables;
use serde::Serialize;

/// Unary cost of the label a hint rejects (the Appendix uses 1).
pub const HINT_COST: f64 = 1.0;
/// Pixels within this distance (in graph steps) of the patch border vote for the convex
/// default.
pub const BORDER_BAND: usize = 3;
/// Default of [`LiftOptions::silhouette_cost`]: off. At an occluding contour the normal
/// points out of the silhouette, so a unary cost on the label leaning into the mask near
/// its border is a cue the pairwise costs lack. Measured at 0.03, 0.2 and 1.0 over the 11
/// sketch layers (docs/bend3d.md, "Silhouette cost in the lift"): it breaks the labeling's
/// ties (TRW-S then ends near its lower bound) and fixes water_jug l1's lid (17.8 -> 11.4
/// deg median) and vacuum l1 (11.9 -> 10.7), but turns water_jug l2's handle (18.8 ->
/// 43.2) and worsens bag l2, vacuum l4 and the clicked chair l1: not every mask border is
/// a contour, so it stays opt-in.
pub const SILHOUETTE_COST: f64 = 0.0;
/// Default of [`LiftOptions::silhouette_tangency`]: 0, the silhouette cost unweighted. With
/// the cost at 0.2, p = 4 keeps the cost off bag l2's cut borders (14.5 -> 12.6 deg median)
/// and gains more on stool l1 (13.7 against 15.4 unweighted, 16.2 without the cost), but
/// water_jug l2 and vacuum l4 stay worse than without the cost (docs/bend3d.md, "The contour
/// weight"), so like the cost it is opt-in.
pub const SILHOUETTE_TANGENCY: f64 = 0.0;
/// TRW-S iterations (the lift's costs are smooth; a handful suffices, see labeling docs).
pub const LIFT_TRWS_ITERS: usize = 20;
/// Passes of the greedy region-flip search (each pass tries every region once).
pub const MAX_REGION_PASSES: usize = 20;

/// A hint at a node: the normal's image-plane part should point toward `lean`.
#[derive(Debug, Clone, Copy)]
pub struct NodeHint {
    pub node: u32,
    pub lean: [f64; 2],
}

/// What the lift did.
#[derive(Debug, Clone, Serialize)]
pub struct LiftReport {
    pub trws: TrwsReportView,
    /// Regions of constant sign of u.v, and how many the E_bend3D search flipped.
    pub sign_regions: usize,
    pub regions_flipped: usize,
    pub patches_flipped_to_convex: usize,
    pub patches_with_hints: usize,
}

#[derive(Debug, Clone, Serialize)]
pub struct TrwsReportView {
    pub iterations: usize,
    pub energy: f64,
    pub lower_bound: f64,
}

impl From<&TrwsReport> for TrwsReportView {
    fn from(r: &TrwsReport) -> Self {
        TrwsReportView {
            iterations: r.iterations,
            energy: r.energy,
            lower_bound: r.lower_bound,
        }
    }
}

/// The 3D cross (U, V) of a node for label `label` (0: u_z = +m, 1: u_z = -m).
fn candidate(u: [f64; 2], v: [f64; 2], label: u8) -> ([f64; 3], [f64; 3]) {
    let dot = u[0] * v[0] + u[1] * v[1];
    let m = dot.abs().sqrt();
    let uz = if label == 0 { m } else { -m };
    let vz = if dot > 0.0 { -uz } else { uz };
    ([u[0], u[1], uz], [v[0], v[1], vz])
}

/// N = U x V, turned to face the viewer (z > 0).
pub fn normal(uu: [f64; 3], vv: [f64; 3]) -> [f64; 3] {
    let n = [
        uu[1] * vv[2] - uu[2] * vv[1],
        uu[2] * vv[0] - uu[0] * vv[2],
        uu[0] * vv[1] - uu[1] * vv[0],
    ];
    let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt().max(1e-300);
    let s = if n[2] < 0.0 { -1.0 } else { 1.0 };
    n.map(|c| s * c / len)
}

/// Lifts (u, v) (per node, (x, y) pairs) to 3D: returns U and V per node (3 components
/// each) and the report.
pub fn lift(
    graph: &PixelGraph,
    u: &[f64],
    v: &[f64],
    hints: &[NodeHint],
) -> Result<(Vec<[f64; 3]>, Vec<[f64; 3]>, LiftReport)> {
    lift_with(graph, u, v, hints, &LiftOptions::default())
}

/// How the lift labels its candidates.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LiftOptions {
    /// Give one node of every sign region of u.v without a hint (the one with the largest
    /// |u.v|) a unary cost on one label. The pairwise costs are symmetric under flipping
    /// all labels and nearly vanish across region borders, so without it TRW-S's messages
    /// tie and its decoding leaves scan-order seams (the labeling's energy stays well
    /// above its lower bound); with it the labeling reaches the bound. The orientation of
    /// each region is then left to the region flips and the convex default.
    pub anchor_sign_regions: bool,
    /// Per node, the unit outward direction of the mask border within [`BORDER_BAND`]
    /// pixels (field frame, y up), zero elsewhere ([`silhouette_outward`]); empty: none.
    pub outward: Vec<[f64; 2]>,
    /// Unary cost per node with an outward direction o on the label whose normal leans into
    /// the mask: `silhouette_cost * max(0, -n_xy . o)` ([`SILHOUETTE_COST`]). Hints replace
    /// it at their nodes.
    pub silhouette_cost: f64,
    /// Exponent p of the contour weight of the silhouette cost: at an occluding contour
    /// the tangent plane holds the view direction, so both directions of the cross project
    /// onto the border's tangent t; the cost at a node is scaled by (|u^ . t| |v^ . t|)^p
    /// (u^, v^ the unit 2D directions). 0: every border node counts alike.
    pub silhouette_tangency: f64,
}

/// Per node of `graph`, the unit direction from the node toward the pixels outside `mask`
/// (or the image) within a disc of `radius` px, the sum of their offsets normalized (a
/// disc, not a square, which would pull the directions toward the diagonals)
/// (field frame, y up); zero where the window lies inside. Pixels of discontinuity strokes
/// or dropped patches are inside the mask, so their borders are not taken for contours.
pub fn silhouette_outward(
    graph: &PixelGraph,
    mask: &crate::domain::Mask,
    radius: usize,
) -> Vec<[f64; 2]> {
    let (w, h) = (mask.width as i64, mask.height as i64);
    let rr = radius as i64;
    graph
        .pixels()
        .iter()
        .map(|&[c, r]| {
            let (mut ox, mut oy) = (0.0f64, 0.0f64);
            for dr in -rr..=rr {
                for dc in -rr..=rr {
                    if dc * dc + dr * dr > rr * rr + rr {
                        continue;
                    }
                    let (cc, rw) = (c as i64 + dc, r as i64 + dr);
                    let outside = cc < 0
                        || rw < 0
                        || cc >= w
                        || rw >= h
                        || !mask.inside[(rw * w + cc) as usize];
                    if outside {
                        ox += dc as f64;
                        oy -= dr as f64;
                    }
                }
            }
            let len = ox.hypot(oy);
            if len > 0.0 {
                [ox / len, oy / len]
            } else {
                [0.0, 0.0]
            }
        })
        .collect()
}

/// (|u^ . t| |v^ . t|)^p with t the border tangent (o turned a quarter), u^, v^ the unit
/// directions: 1 where both families run along the border (an occluding contour), small
/// where they cross it (a cut). p = 0 gives 1.
pub fn contour_weight(u: [f64; 2], v: [f64; 2], o: [f64; 2], p: f64) -> f64 {
    if p == 0.0 {
        return 1.0;
    }
    let t = [-o[1], o[0]];
    let along = |a: [f64; 2]| {
        let len = a[0].hypot(a[1]);
        if len > 0.0 {
            (a[0] * t[0] + a[1] * t[1]).abs() / len
        } else {
            0.0
        }
    };
    (along(u) * along(v)).powf(p)
}

/// [`lift`] with options.
pub fn lift_with(
    graph: &PixelGraph,
    u: &[f64],
    v: &[f64],
    hints: &[NodeHint],
    options: &LiftOptions,
) -> Result<(Vec<[f64; 3]>, Vec<[f64; 3]>, LiftReport)> {
    let n = graph.n_nodes();
    let uv = |k: usize| ([u[2 * k], u[2 * k + 1]], [v[2 * k], v[2 * k + 1]]);
    let mut mrf = BinaryMrf::new(n);
    for (e, &[i, j]) in graph.edges().iter().enumerate() {
        let q = into_chart_of(true, graph.transition(e as u32).p); // j into i's chart
        let mut costs = [[0.0; 2]; 2];
        for li in 0..2u8 {
            let (ui, vi) = {
                let (a, b) = uv(i as usize);
                candidate(a, b, li)
            };
            for lj in 0..2u8 {
                let (uj, vj) = {
                    let (a, b) = uv(j as usize);
                    candidate(a, b, lj)
                };
                let (uj, vj) = permute(q, uj, vj);
                costs[li as usize][lj as usize] = (ui[2] - uj[2]).abs() + (vi[2] - vj[2]).abs();
            }
        }
        mrf.add_edge(i as usize, j as usize, costs);
    }
    if options.silhouette_cost > 0.0 {
        for (k, o) in options.outward.iter().enumerate() {
            if o[0] == 0.0 && o[1] == 0.0 {
                continue;
            }
            let (a, b) = uv(k);
            let contour = contour_weight(a, b, *o, options.silhouette_tangency);
            let mut unary = [0.0; 2];
            for label in 0..2u8 {
                let (uu, vv) = candidate(a, b, label);
                let nn = normal(uu, vv);
                let lean = nn[0] * o[0] + nn[1] * o[1];
                unary[label as usize] = options.silhouette_cost * contour * (-lean).max(0.0);
            }
            mrf.set_unary(k, unary);
        }
    }
    let mut hinted = vec![false; graph.n_components()];
    for h in hints {
        let k = h.node as usize;
        let (a, b) = uv(k);
        let mut unary = [0.0; 2];
        for label in 0..2u8 {
            let (uu, vv) = candidate(a, b, label);
            let nn = normal(uu, vv);
            if nn[0] * h.lean[0] + nn[1] * h.lean[1] < 0.0 {
                unary[label as usize] += HINT_COST;
            }
        }
        mrf.set_unary(k, unary);
        hinted[graph.components()[k] as usize] = true;
    }
    // Every pairwise cost is symmetric under flipping all labels, and across the border of
    // two sign regions of u.v both candidates have |u_z| = |v_z| -> 0, so the regions are
    // all but decoupled. Without a unary term TRW-S's messages then carry nothing (both
    // labels tie) and its decoding is a greedy scan that leaves axis-aligned seams.
    // Anchoring one node of each region without a hint (the one with the largest |u.v|,
    // whose lift is surest) breaks the symmetry without choosing anything: each region's
    // orientation is decided afterwards (hints, region flips, convex default).
    let (region, n_regions) = sign_regions(graph, u, v);
    if options.anchor_sign_regions {
        let mut region_hinted = vec![false; n_regions];
        for h in hints {
            region_hinted[region[h.node as usize] as usize] = true;
        }
        for k in symmetry_anchors(u, v, &region, &region_hinted)
            .into_iter()
            .flatten()
        {
            mrf.set_unary(k, [0.0, HINT_COST]);
        }
    }
    let (mut labels, report) = trws(
        &mrf,
        &TrwsParams {
            max_iters: LIFT_TRWS_ITERS,
            ..Default::default()
        },
    )?;
    let anchored = enforce_hints(graph, u, v, hints, &region, n_regions, &mut labels)?;
    let regions_flipped = flip_regions(graph, u, v, &region, n_regions, &anchored, &mut labels);
    // Convex default for patches without a hint.
    let flipped = convex_default(graph, u, v, &mut labels, &hinted);
    let (mut uu, mut vv) = (Vec::with_capacity(n), Vec::with_capacity(n));
    for k in 0..n {
        let (a, b) = uv(k);
        let (x, y) = candidate(a, b, labels[k]);
        uu.push(x);
        vv.push(y);
    }
    let lift_report = LiftReport {
        trws: (&report).into(),
        sign_regions: n_regions,
        regions_flipped,
        patches_flipped_to_convex: flipped,
        patches_with_hints: hinted.iter().filter(|h| **h).count(),
    };
    Ok((uu, vv, lift_report))
}

/// Per sign region without a hint, the node with the largest |u.v| (the first such in
/// node order); `None` for hinted regions.
fn symmetry_anchors(u: &[f64], v: &[f64], region: &[u32], hinted: &[bool]) -> Vec<Option<usize>> {
    let mut best: Vec<Option<(usize, f64)>> = vec![None; hinted.len()];
    for (k, &r) in region.iter().enumerate() {
        if hinted[r as usize] {
            continue;
        }
        let d = (u[2 * k] * v[2 * k] + u[2 * k + 1] * v[2 * k + 1]).abs();
        let slot = &mut best[r as usize];
        if slot.map_or(true, |(_, b)| d > b) {
            *slot = Some((k, d));
        }
    }
    best.into_iter().map(|b| b.map(|(k, _)| k)).collect()
}

/// Flips every unhinted patch whose border normals lean inward on balance; returns how
/// many were flipped.
fn convex_default(
    graph: &PixelGraph,
    u: &[f64],
    v: &[f64],
    labels: &mut [u8],
    hinted: &[bool],
) -> usize {
    let n = graph.n_nodes();
    let comps = graph.components();
    // Distance (graph steps) to the patch border: breadth first from nodes with < 4 neighbours.
    let mut dist = vec![usize::MAX; n];
    let mut queue = std::collections::VecDeque::new();
    for k in 0..n {
        if graph.neighbours()[k].contains(&NONE) {
            dist[k] = 0;
            queue.push_back(k);
        }
    }
    while let Some(k) = queue.pop_front() {
        if dist[k] >= BORDER_BAND {
            continue;
        }
        for &m in &graph.neighbours()[k] {
            if m != NONE && dist[m as usize] == usize::MAX {
                dist[m as usize] = dist[k] + 1;
                queue.push_back(m as usize);
            }
        }
    }
    let nc = graph.n_components();
    let mut centroid = vec![[0.0f64; 2]; nc];
    for k in 0..n {
        let [c, r] = graph.pixel(k as u32);
        let cc = &mut centroid[comps[k] as usize];
        cc[0] += c as f64;
        cc[1] += r as f64;
    }
    for (c, size) in centroid.iter_mut().zip(graph.component_sizes()) {
        c[0] /= *size as f64;
        c[1] /= *size as f64;
    }
    let mut score = vec![0.0f64; nc];
    for k in 0..n {
        if dist[k] > BORDER_BAND {
            continue;
        }
        let p = comps[k] as usize;
        let [c, r] = graph.pixel(k as u32);
        // Outward direction in the field frame (y up: rows grow downward).
        let (ox, oy) = (c as f64 - centroid[p][0], centroid[p][1] - r as f64);
        let len = ox.hypot(oy).max(1e-9);
        let (uu, vv) = candidate(
            [u[2 * k], u[2 * k + 1]],
            [v[2 * k], v[2 * k + 1]],
            labels[k],
        );
        let nn = normal(uu, vv);
        score[p] += (nn[0] * ox + nn[1] * oy) / len;
    }
    let mut flipped = 0;
    for p in 0..nc {
        if !hinted[p] && score[p] < 0.0 {
            flipped += 1;
            for k in 0..n {
                if comps[k] as usize == p {
                    labels[k] ^= 1;
                }
            }
        }
    }
    flipped
}

/// Sign of u.v of node `j` seen from the chart of its neighbour across an edge with
/// transition `q`: a quarter turn maps (u, v) to (v, -u) and flips the sign of u.v.
fn dot_sign_factor(q: i32) -> f64 {
    if q.rem_euclid(2) == 1 {
        -1.0
    } else {
        1.0
    }
}

/// Connected sets of nodes over which u.v keeps its sign (compared in a common chart);
/// returns the region of every node and their number. Breadth first from the lowest node,
/// so the numbering is deterministic.
fn sign_regions(graph: &PixelGraph, u: &[f64], v: &[f64]) -> (Vec<u32>, usize) {
    let n = graph.n_nodes();
    let dot = |k: usize| u[2 * k] * v[2 * k] + u[2 * k + 1] * v[2 * k + 1];
    let (nb, ne) = (graph.neighbours(), graph.node_edges());
    let mut region = vec![u32::MAX; n];
    let mut count = 0u32;
    let mut queue = std::collections::VecDeque::new();
    for start in 0..n {
        if region[start] != u32::MAX {
            continue;
        }
        region[start] = count;
        queue.push_back(start);
        while let Some(k) = queue.pop_front() {
            for d in 0..4 {
                let m = nb[k][d];
                if m == NONE || region[m as usize] != u32::MAX {
                    continue;
                }
                let e = ne[k][d];
                let first = graph.edges()[e as usize][0] == k as u32;
                let q = into_chart_of(first, graph.transition(e).p);
                if (dot(k) > 0.0) == (dot_sign_factor(q) * dot(m as usize) > 0.0) {
                    region[m as usize] = count;
                    queue.push_back(m as usize);
                }
            }
        }
        count += 1;
    }
    (region, count as usize)
}

/// Makes every region holding hints follow them (flipping it when its hints all disagree
/// with the labeling) and returns which regions are anchored by hints. Hints of one region
/// that ask for opposite orientations are an error.
fn enforce_hints(
    graph: &PixelGraph,
    u: &[f64],
    v: &[f64],
    hints: &[NodeHint],
    region: &[u32],
    n_regions: usize,
    labels: &mut [u8],
) -> Result<Vec<bool>> {
    // Per region: the first hint seen and whether it wants the region flipped.
    let mut want: Vec<Option<(usize, bool)>> = vec![None; n_regions];
    for (h_index, h) in hints.iter().enumerate() {
        let k = h.node as usize;
        let (uu, vv) = candidate(
            [u[2 * k], u[2 * k + 1]],
            [v[2 * k], v[2 * k + 1]],
            labels[k],
        );
        let nn = normal(uu, vv);
        let flip = nn[0] * h.lean[0] + nn[1] * h.lean[1] < 0.0;
        let r = region[k] as usize;
        match want[r] {
            None => want[r] = Some((h_index, flip)),
            Some((other, f)) if f != flip => {
                let (a, b) = (graph.pixel(hints[other].node), graph.pixel(h.node));
                return Err(Error::input(format!(
                    "hints at pixels {a:?} and {b:?} contradict each other: they lie on one surface patch (same sign of u.v, connected) but ask for opposite convex/concave orientations"
                )));
            }
            _ => {}
        }
    }
    for k in 0..labels.len() {
        if let Some((_, true)) = want[region[k] as usize] {
            labels[k] ^= 1;
        }
    }
    Ok(want.iter().map(|w| w.is_some()).collect())
}

/// Greedy region flips that lower E_bend3D of the lifted candidates; returns the number of
/// flips. Only stencils spanning several regions change under a flip (E_bend3D's residual
/// is linear and homogeneous in the z components), so each trial costs its region's border.
fn flip_regions(
    graph: &PixelGraph,
    u: &[f64],
    v: &[f64],
    region: &[u32],
    n_regions: usize,
    anchored: &[bool],
    labels: &mut [u8],
) -> usize {
    let n = graph.n_nodes();
    let mut vars = Variables::new(n);
    let zb = vars.add_block("z", 2);
    let term = Bend3d::new(graph, zb, u, v);
    let node_of_var = |var: u32| (var as usize - zb.offset) / 2;
    // Border stencils of every region.
    let mut border: Vec<Vec<u32>> = vec![Vec::new(); n_regions];
    let mut vidx = [0u32; 6];
    for e in 0..Residual::n_elements(&term) {
        Residual::variables(&term, e, &mut vidx);
        let rs = [0, 2, 4].map(|k| region[node_of_var(vidx[k])]);
        if rs[0] == rs[1] && rs[1] == rs[2] {
            continue;
        }
        let mut seen: Vec<u32> = Vec::with_capacity(3);
        for r in rs {
            if !seen.contains(&r) {
                seen.push(r);
                border[r as usize].push(e as u32);
            }
        }
    }
    let z_of = |k: usize, label: u8| {
        let (a, b) = candidate([u[2 * k], u[2 * k + 1]], [v[2 * k], v[2 * k + 1]], label);
        [a[2], b[2]]
    };
    // Energy of stencils `elems` with region `flipped` (if any) flipped.
    let energy = |labels: &[u8], elems: &[u32], flipped: Option<u32>| -> f64 {
        let mut total = 0.0;
        let (mut x, mut r) = ([0.0; 6], [0.0; 2]);
        for &e in elems {
            let mut vi = [0u32; 6];
            Residual::variables(&term, e as usize, &mut vi);
            for k in 0..3 {
                let node = node_of_var(vi[2 * k]);
                let mut label = labels[node];
                if Some(region[node]) == flipped {
                    label ^= 1;
                }
                let z = z_of(node, label);
                x[2 * k] = z[0];
                x[2 * k + 1] = z[1];
            }
            term.eval::<f64>(e as usize, &x, &mut r);
            total += r[0] * r[0] + r[1] * r[1];
        }
        total
    };
    let mut members: Vec<Vec<u32>> = vec![Vec::new(); n_regions];
    for k in 0..n {
        members[region[k] as usize].push(k as u32);
    }
    let mut flips = 0;
    for _pass in 0..MAX_REGION_PASSES {
        let mut changed = false;
        for r in 0..n_regions {
            if anchored[r] || border[r].is_empty() {
                continue;
            }
            let now = energy(labels, &border[r], None);
            let then = energy(labels, &border[r], Some(r as u32));
            if then < now * (1.0 - 1e-9) {
                for &k in &members[r] {
                    labels[k as usize] ^= 1;
                }
                flips += 1;
                changed = true;
            }
        }
        if !changed {
            break;
        }
    }
    flips
}
