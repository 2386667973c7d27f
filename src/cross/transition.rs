//! Transition functions on vector pairs: T_q [w0, w1] = [w_q, w_{q+1}] with w2 = -w0 and
//! w3 = -w1 (Sec. 6, Fig. 9). Works on any number type so terms can differentiate it.

use std::ops::Neg;

/// (u, v) expressed after q permutations: q mod 4 = 0: (u, v); 1: (v, -u); 2: (-u, -v);
/// 3: (-v, u). Components are permuted as whole vectors, so this holds for 2D and 3D.
pub fn permute<T: Copy + Neg<Output = T>, const N: usize>(
    q: i32,
    u: [T; N],
    v: [T; N],
) -> ([T; N], [T; N]) {
    let neg = |a: [T; N]| a.map(|x| -x);
    match q.rem_euclid(4) {
        0 => (u, v),
        1 => (v, neg(u)),
        2 => (neg(u), neg(v)),
        _ => (neg(v), u),
    }
}

/// The transition that expresses node `other`'s cross in the chart of `node`, for an edge
/// stored as (first, second) with transition p (the cross at `first` in the chart of
/// `second` is T_p): from second to first it is -p, from first to second +p.
pub fn into_chart_of(node_is_first: bool, p: i32) -> i32 {
    if node_is_first {
        -p
    } else {
        p
    }
}
