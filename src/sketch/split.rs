//! Step 1: from the sketch to a curvature-ink intensity (white = 1, ink = 0) and a
//! discontinuity mask, after deciding whether the sketch is colored or gray.

use super::SketchKind;
use crate::io::png::{GrayImage, RgbImage};

/// A pixel is "saturated red" when its red channel exceeds both others by this much...
pub const RED_DETECT_EXCESS: f32 = 0.25;
/// ...and a sketch is detected as colored when at least this many pixels are.
pub const RED_DETECT_MIN_PIXELS: usize = 16;
/// Colored sketches: a pixel whose brightest channel is below this is dark non-red ink,
/// i.e. a discontinuity stroke (red pixels have a bright red channel and never qualify).
pub const DISCONTINUITY_MAX_CHANNEL: f32 = 0.5;
/// Optional discontinuity image: a pixel darker than this marks a discontinuity stroke.
pub const DISCONTINUITY_IMAGE_THRESHOLD: f32 = 0.5;

/// Rec. 709 luminance of an RGB pixel.
#[inline]
pub fn luminance(p: &[f32; 3]) -> f32 {
    0.2126 * p[0] + 0.7152 * p[1] + 0.0722 * p[2]
}

/// Auto-detection: colored when enough pixels are saturated red.
pub fn detect_kind(sketch: &RgbImage) -> SketchKind {
    let red = sketch
        .data
        .iter()
        .filter(|p| p[0] - p[1].max(p[2]) > RED_DETECT_EXCESS)
        .count();
    if red >= RED_DETECT_MIN_PIXELS {
        SketchKind::Colored
    } else {
        SketchKind::Gray
    }
}

/// Redness of a colored pixel in [0, 1]: how much the red channel exceeds the brighter
/// of green and blue, `clamp(r - max(g, b), 0, 1)`. White paper, gray and black ink give
/// 0; a full red stroke gives 1. (The chromatic ratio `(r - max(g, b)) / r`, which would
/// undo the darkening of red under black ink, measured the same on the reference scenes
/// and reads dark warm pencil as red, so the plain difference is used.)
#[inline]
pub fn redness(p: &[f32; 3]) -> f32 {
    (p[0] - p[1].max(p[2])).clamp(0.0, 1.0)
}

/// Curvature-ink intensity (1 = white, 0 = full ink) and discontinuity pixels.
pub fn split(
    sketch: &RgbImage,
    kind: SketchKind,
    discontinuity: Option<&GrayImage>,
) -> (Vec<f32>, Vec<bool>) {
    let (intensity, mut disc): (Vec<f32>, Vec<bool>) = match kind {
        SketchKind::Colored => sketch
            .data
            .iter()
            .map(|p| {
                let dark = p[0].max(p[1]).max(p[2]) < DISCONTINUITY_MAX_CHANNEL;
                (1.0 - redness(p), dark)
            })
            .unzip(),
        _ => sketch
            .data
            .iter()
            .map(|p| (luminance(p).clamp(0.0, 1.0), false))
            .unzip(),
    };
    if let Some(d) = discontinuity {
        for (flag, &v) in disc.iter_mut().zip(&d.data) {
            *flag |= v < DISCONTINUITY_IMAGE_THRESHOLD;
        }
    }
    (intensity, disc)
}
