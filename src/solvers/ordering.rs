//! Fill-reducing orderings for sparse Cholesky.
//!
//! Geometric nested dissection: when every unknown has a position (its pixel), split the
//! unknowns at the median line of the longer axis of their bounding box, order the two
//! halves recursively and the line itself last. On pixel stencils that couple only pixels
//! at Chebyshev distance 1 (4- and 8-neighbour terms), a line of pixels separates the
//! halves, and the factor's fill grows like n log n instead of AMD's larger constant; the
//! ordering also costs a fraction of AMD's time. It is only an ordering: any coupling
//! pattern still factorizes correctly, just with more fill.

/// Unknowns per leaf of the recursion, ordered as they come.
pub const ND_LEAF: usize = 64;

/// The new-to-old permutation of geometric nested dissection over `coords`. Unknowns of
/// different `class` (e.g. the x and y components of a vector, which terms often keep
/// decoupled) at the same place are ordered class by class inside each separator and
/// leaf, so the factor's columns group into large supernodes.
pub fn nested_dissection(coords: &[[f32; 2]], class: &[u32]) -> Vec<usize> {
    let mut ids: Vec<usize> = (0..coords.len()).collect();
    let mut out = Vec::with_capacity(coords.len());
    dissect(&mut ids, coords, class, &mut out);
    out
}

/// Appends `ids` grouped by class, then along the longer axis.
fn emit(ids: &[usize], coords: &[[f32; 2]], class: &[u32], out: &mut Vec<usize>) {
    let mut sorted = ids.to_vec();
    sorted.sort_by(|&a, &b| {
        class[a]
            .cmp(&class[b])
            .then(coords[a][1].total_cmp(&coords[b][1]))
            .then(coords[a][0].total_cmp(&coords[b][0]))
            .then(a.cmp(&b))
    });
    out.extend_from_slice(&sorted);
}

fn dissect(ids: &mut [usize], coords: &[[f32; 2]], class: &[u32], out: &mut Vec<usize>) {
    if ids.len() <= ND_LEAF {
        emit(ids, coords, class, out);
        return;
    }
    let (mut lo, mut hi) = ([f32::INFINITY; 2], [f32::NEG_INFINITY; 2]);
    for &i in ids.iter() {
        for a in 0..2 {
            lo[a] = lo[a].min(coords[i][a]);
            hi[a] = hi[a].max(coords[i][a]);
        }
    }
    let axis = if hi[0] - lo[0] >= hi[1] - lo[1] { 0 } else { 1 };
    if hi[axis] - lo[axis] < 2.0 {
        emit(ids, coords, class, out); // too thin to cut: a strip of at most two lines
        return;
    }
    let mid = ids.len() / 2;
    ids.select_nth_unstable_by(mid, |&a, &b| {
        coords[a][axis].total_cmp(&coords[b][axis]).then(a.cmp(&b))
    });
    let m = coords[ids[mid]][axis];
    // Partition into < m, > m, == m (the separator line), keeping a deterministic order.
    let (mut left, mut right, mut sep) = (Vec::new(), Vec::new(), Vec::new());
    for &i in ids.iter() {
        let c = coords[i][axis];
        if c < m {
            left.push(i);
        } else if c > m {
            right.push(i);
        } else {
            sep.push(i);
        }
    }
    for part in [&mut left, &mut right, &mut sep] {
        part.sort_unstable();
    }
    if left.is_empty() || right.is_empty() {
        emit(ids, coords, class, out);
        return;
    }
    dissect(&mut left, coords, class, out);
    dissect(&mut right, coords, class, out);
    emit(&sep, coords, class, out);
}
