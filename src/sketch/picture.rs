//! Step 7: a Fig. 5-style picture of the stroke analysis for people.

use super::StrokeAnalysis;
use crate::io::png::{to_u8, RgbImage};

/// Glyphs (short segments along the estimated tangent) are drawn at one analysed pixel per
/// square cell of this many pixels.
pub const GLYPH_CELL_PX: usize = 16;
/// Half-length of a glyph, pixels.
pub const GLYPH_HALF_LEN_PX: f64 = 6.0;
/// Brightness of a pixel of weight 0 (weight 1 is full brightness).
pub const MIN_BRIGHTNESS: f64 = 0.15;

/// Hue (in [0, 1)) to a fully saturated RGB color of brightness `v`.
fn hue_rgb(hue: f64, v: f64) -> [f32; 3] {
    let h6 = hue.rem_euclid(1.0) * 6.0;
    let k = h6.floor() as i32;
    let f = h6 - k as f64;
    let (p, q, t) = (0.0, v * (1.0 - f), v * f);
    let rgb = match k {
        0 => [v, t, p],
        1 => [q, v, p],
        2 => [p, v, t],
        3 => [p, q, v],
        4 => [t, p, v],
        _ => [v, p, q],
    };
    rgb.map(|x| x as f32)
}

/// The analysis over a faded copy of the sketch, RGB8 (`3 * width * height` bytes):
/// every analysed pixel is colored by its tangent angle (hue = theta / pi: red at 0,
/// green at 60 deg, blue at 120 deg) with brightness growing with its weight (dark =
/// attenuated, e.g. at junctions), and one black segment along the tangent per
/// [`GLYPH_CELL_PX`] cell, at the cell's analysed pixel of highest weight.
///
/// `sketch` must have the analysis' size; a sketch of another size gets a white
/// background instead (the picture is for looking, never an error).
pub fn orientation_picture(sketch: &RgbImage, analysis: &StrokeAnalysis) -> Vec<u8> {
    let (w, h) = (analysis.width, analysis.height);
    let same = sketch.width == w && sketch.height == h && sketch.data.len() == w * h;
    let mut rgb = vec![255u8; 3 * w * h];
    for i in 0..w * h {
        let lum = if same {
            super::split::luminance(&sketch.data[i])
        } else {
            1.0
        };
        let mut v = [to_u8(0.7 + 0.3 * lum); 3];
        if analysis.discontinuity[i] {
            v = [to_u8(0.45); 3];
        }
        let t = analysis.theta[i];
        if t.is_finite() {
            let wt = analysis.weight[i].clamp(0.0, 1.0);
            let c = hue_rgb(
                t / std::f64::consts::PI,
                MIN_BRIGHTNESS + (1.0 - MIN_BRIGHTNESS) * wt,
            );
            v = c.map(to_u8);
        }
        rgb[3 * i..3 * i + 3].copy_from_slice(&v);
    }
    // Glyphs.
    let cell = GLYPH_CELL_PX;
    for cy in (0..h).step_by(cell) {
        for cx in (0..w).step_by(cell) {
            let mut best: Option<(f64, usize)> = None;
            for r in cy..(cy + cell).min(h) {
                for c in cx..(cx + cell).min(w) {
                    let i = r * w + c;
                    let wt = analysis.weight[i];
                    if analysis.theta[i].is_finite() && best.is_none_or(|(b, _)| wt > b) {
                        best = Some((wt, i));
                    }
                }
            }
            let Some((_, i)) = best else { continue };
            let t = analysis.theta[i];
            // y up in the field, rows grow downward.
            let (dx, dy) = (t.cos(), -t.sin());
            let (c0, r0) = ((i % w) as f64, (i / w) as f64);
            let steps = (4.0 * GLYPH_HALF_LEN_PX).ceil() as i64;
            for s in -steps..=steps {
                let u = s as f64 / 4.0;
                let (x, y) = ((c0 + u * dx).round(), (r0 + u * dy).round());
                if x >= 0.0 && y >= 0.0 && (x as usize) < w && (y as usize) < h {
                    let p = 3 * (y as usize * w + x as usize);
                    rgb[p..p + 3].copy_from_slice(&[0, 0, 0]);
                }
            }
        }
    }
    rgb
}
