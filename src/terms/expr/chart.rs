//! How neighbour values are brought into the center node's chart (see [`super`]).

use crate::cross::transition::{into_chart_of, permute};
use std::f64::consts::FRAC_PI_2;

/// How a block transforms from the neighbour's chart into the center's.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Chart {
    Plain,
    /// One of the (u, v) pair: indices of the u and v blocks in their list.
    Cross {
        u: usize,
        v: usize,
    },
    ZPair,
    Alpha,
    Beta,
}

/// The chart rule of each block of a list (see the module documentation).
pub(super) fn charts(list: &[(&str, usize)]) -> Vec<Chart> {
    let find = |name: &str| list.iter().position(|&(n, d)| n == name && d == 2);
    let pair = find("u").zip(find("v"));
    list.iter()
        .map(|&(name, dim)| match (name, dim, pair) {
            ("u" | "v", 2, Some((u, v))) => Chart::Cross { u, v },
            ("z", 2, _) => Chart::ZPair,
            ("alpha", 1, _) => Chart::Alpha,
            ("beta", 1, _) => Chart::Beta,
            _ => Chart::Plain,
        })
        .collect()
}

/// Component `comp` of block `block` at the neighbour j, expressed in the center i's chart
/// through the edge's transition p (stored i -> j): it is `sign * (block', comp') +
/// offset` of the stored values at j. Returns (block', comp', sign, offset).
pub(super) fn in_center_chart(
    chart: Chart,
    block: usize,
    comp: usize,
    p: i32,
) -> (usize, usize, f64, f64) {
    let q = into_chart_of(true, p);
    // permute on unit markers: slot 0 = first of the pair, slot 1 = second.
    let pick = |k: usize| {
        let (a, b) = permute(q, [1i32, 0], [0i32, 1]);
        let s = if k == 0 { a } else { b };
        if s[0] != 0 {
            (0, s[0] as f64)
        } else {
            (1, s[1] as f64)
        }
    };
    match chart {
        Chart::Plain => (block, comp, 1.0, 0.0),
        Chart::Cross { u, v } => {
            let (which, sign) = pick(usize::from(block == v));
            (if which == 0 { u } else { v }, comp, sign, 0.0)
        }
        Chart::ZPair => {
            let (c, sign) = pick(comp);
            (block, c, sign, 0.0)
        }
        Chart::Alpha => (block, comp, 1.0, q as f64 * FRAC_PI_2),
        Chart::Beta => (
            block,
            comp,
            if q.rem_euclid(2) == 0 { 1.0 } else { -1.0 },
            0.0,
        ),
    }
}
