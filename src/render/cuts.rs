//! `cuts.png`: where the combed field's labels jump. Over the faded sketch, both pixels of
//! every cut edge (transition p' != 0 mod 4) are inked, one colour per kind of jump, and
//! the singularities are marked as in the hatching picture. Pixels without a field (outside
//! the mask, discontinuity strokes) are left as the background.

use super::hatching::{draw_singularities, SingularityMark};
use crate::cross::export::NO_EDGE;

/// Ink of a quarter-turn jump (p' = 1 or 3) and of a half turn (p' = 2).
pub const QUARTER_TURN_INK: [u8; 3] = [200, 40, 160];
pub const HALF_TURN_INK: [u8; 3] = [230, 140, 20];

/// RGB8 picture (row 0 at the top) of the cut of `transitions` ((H, W, 2) as in
/// `transitions.npy`) over `background` (the sketch, RGB in [0, 1]).
pub fn cuts_picture(
    width: usize,
    height: usize,
    background: &[[f32; 3]],
    transitions: &[i8],
    singularities: &[SingularityMark],
) -> Vec<u8> {
    let mut rgb = super::glyphs::faded_background(background);
    let mut paint = |p: usize, ink: [u8; 3]| rgb[3 * p..3 * p + 3].copy_from_slice(&ink);
    for r in 0..height {
        for c in 0..width {
            let p = r * width + c;
            for (slot, q) in [
                (0, (c + 1 < width).then(|| p + 1)),
                (1, (r > 0).then(|| p - width)),
            ] {
                let t = transitions[2 * p + slot];
                let Some(q) = q else { continue };
                if t == NO_EDGE || t == 0 {
                    continue;
                }
                let ink = if t == 2 {
                    HALF_TURN_INK
                } else {
                    QUARTER_TURN_INK
                };
                paint(p, ink);
                paint(q, ink);
            }
        }
    }
    draw_singularities(&mut rgb, width, height, singularities);
    rgb
}
