//! Specks a person would not leave in a mask: after the outline is inked, a few mask pixels
//! at a silhouette's tip can end up cut off from the rest by the outline strokes (or be a
//! lone front-facing pixel). The pipeline rightly warns about such patches (no stroke
//! constrains them) and leaves them out; a drawn mask would not contain them, so the
//! generator drops them from the mask and the ground truth.

use crate::domain::Mask;
use crate::sketch::split::DISCONTINUITY_MAX_CHANNEL;
use std::collections::VecDeque;

/// Patches (4-connected mask pixels that are not outline ink) smaller than this are specks.
pub const SPECK_MAX_PX: usize = 16;

/// The mask pixels of specks: patches of fewer than [`SPECK_MAX_PX`] pixels, where a pixel
/// is ink when every channel of `sketch_rgb` is below the pipeline's discontinuity threshold
/// (what its stroke analysis will call a discontinuity stroke); and the ink pixels that no
/// remaining patch reaches.
pub fn specks(mask: &Mask, sketch_rgb: &[u8]) -> Vec<usize> {
    let (w, h) = (mask.width, mask.height);
    let ink = |i: usize| {
        sketch_rgb[3 * i..3 * i + 3]
            .iter()
            .all(|&c| (c as f32 / 255.0) < DISCONTINUITY_MAX_CHANNEL)
    };
    let open: Vec<bool> = (0..w * h).map(|i| mask.inside[i] && !ink(i)).collect();
    let mut seen = vec![false; w * h];
    let mut out = Vec::new();
    for start in 0..w * h {
        if !open[start] || seen[start] {
            continue;
        }
        seen[start] = true;
        let mut patch = vec![start];
        let mut queue = VecDeque::from([start]);
        while let Some(p) = queue.pop_front() {
            for q in crate::domain::grid_neighbours(p, w, h) {
                if open[q] && !seen[q] {
                    seen[q] = true;
                    patch.push(q);
                    queue.push_back(q);
                }
            }
        }
        if patch.len() < SPECK_MAX_PX {
            out.extend(patch);
        }
    }
    // Ink pixels of the mask that only touched a speck would be left without a value (the
    // pipeline fills ink pixels from the nodes they reach): keep the mask pixels reachable
    // (8-neighbours, through the mask) from the open pixels that stay.
    let mut dropped = vec![false; w * h];
    out.iter().for_each(|&i| dropped[i] = true);
    let mut reached = vec![false; w * h];
    let mut queue: VecDeque<usize> = (0..w * h).filter(|&i| open[i] && !dropped[i]).collect();
    queue.iter().for_each(|&i| reached[i] = true);
    while let Some(p) = queue.pop_front() {
        let (c, r) = ((p % w) as isize, (p / w) as isize);
        for (dc, dr) in [
            (1, 0),
            (-1, 0),
            (0, 1),
            (0, -1),
            (1, 1),
            (1, -1),
            (-1, 1),
            (-1, -1),
        ] {
            let (cc, rr) = (c + dc, r + dr);
            if cc < 0 || rr < 0 || cc >= w as isize || rr >= h as isize {
                continue;
            }
            let q = rr as usize * w + cc as usize;
            if mask.inside[q] && !dropped[q] && !reached[q] {
                reached[q] = true;
                queue.push_back(q);
            }
        }
    }
    out.extend((0..w * h).filter(|&i| mask.inside[i] && !dropped[i] && !reached[i]));
    out.sort_unstable();
    out
}

/// Removes the [`specks`] from `mask` and from the scene's per-pixel arrays: the 3-vectors
/// (normals, U, V) and scalars (depth, theta) become NaN there, `clear` false.
pub fn drop_specks(
    mask: &mut Mask,
    sketch_rgb: &[u8],
    vectors: [&mut [[f64; 3]]; 3],
    scalars: [&mut [f64]; 2],
    clear: &mut [bool],
) {
    let [normals, u3, v3] = vectors;
    let [depth, theta] = scalars;
    for i in specks(mask, sketch_rgb) {
        mask.inside[i] = false;
        (normals[i], u3[i], v3[i]) = ([f64::NAN; 3], [f64::NAN; 3], [f64::NAN; 3]);
        (depth[i], theta[i], clear[i]) = (f64::NAN, f64::NAN, false);
    }
}
