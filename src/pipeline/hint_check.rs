//! Hints are kept, or the run says so: after the last 3D stage the normal at every hint
//! pixel should lean the way the hint says (Sec. 8, Fig. 13: a click fixes the convex /
//! concave choice of its patch). A later stage may still turn a patch over (the lift's
//! labeling honours hints, the 3D BendField only the energy), so each hint is checked.

use crate::domain::PixelGraph;
use crate::pipeline::inputs::Hint;

/// The largest angle, degrees, between a hint's lean and the image-plane part of the final
/// normal at its pixel before the run warns: beyond 45 deg the normal leans closer to the
/// perpendicular of the click than to the click.
pub const MAX_HINT_LEAN_DEG: f64 = 45.0;

/// One warning per hint whose pixel's final normal leans more than [`MAX_HINT_LEAN_DEG`]
/// away from it, naming the hint, its pixel and the angle. Hints on pixels that are not
/// nodes were refused before the run.
pub fn lean_warnings(
    graph: &PixelGraph,
    hints: &[Hint],
    uu: &[[f64; 3]],
    vv: &[[f64; 3]],
) -> Vec<String> {
    let mut out = Vec::new();
    for (k, h) in hints.iter().enumerate() {
        let [c, r] = h.pixel;
        let Some(node) = graph.node_at(c as usize, r as usize) else {
            continue;
        };
        let n = crate::lift::normal(uu[node as usize], vv[node as usize]);
        let planar = n[0].hypot(n[1]);
        let lean = h.lean[0].hypot(h.lean[1]);
        if !(planar > 1e-9 && lean > 0.0) {
            continue; // a normal facing the viewer leans nowhere: nothing to contradict
        }
        let cos = (n[0] * h.lean[0] + n[1] * h.lean[1]) / (planar * lean);
        let angle = cos.clamp(-1.0, 1.0).acos().to_degrees();
        if angle > MAX_HINT_LEAN_DEG {
            out.push(format!(
                "hint {k} at pixel [{c}, {r}] leans ({:.2}, {:.2}) but the final normal there leans {angle:.1} deg away from it (more than {MAX_HINT_LEAN_DEG} deg): the 3D stages did not keep it",
                h.lean[0], h.lean[1]
            ));
        }
    }
    out
}
