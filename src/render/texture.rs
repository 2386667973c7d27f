//! Texture mapping pictures (the bag and chair of Fig. 21): a pattern looked up at the
//! parametrization (s, t) of each pixel, shaded with the normals like [`super::shading`].

use super::shading::{lambert, Light};
use crate::io::png::{to_u8, RgbImage};

/// What is mapped onto the surface.
#[derive(Debug, Clone)]
pub enum TexturePattern {
    /// Unit squares of (s, t) in two alternating colors (RGB in [0, 1]).
    Checkerboard { colors: [[f64; 3]; 2] },
    /// An image repeated over the (s, t) plane: one copy per unit square, t up, nearest
    /// pixel.
    Image(RgbImage),
}

impl Default for TexturePattern {
    /// A cream and blue-gray checkerboard.
    fn default() -> Self {
        TexturePattern::Checkerboard {
            colors: [[0.95, 0.93, 0.88], [0.32, 0.42, 0.62]],
        }
    }
}

impl TexturePattern {
    /// Color of the pattern at (s, t); `None` for an empty image.
    pub fn color(&self, s: f64, t: f64) -> Option<[f64; 3]> {
        match self {
            TexturePattern::Checkerboard { colors } => {
                let parity = (s.floor() as i64 + t.floor() as i64).rem_euclid(2);
                Some(colors[parity as usize])
            }
            TexturePattern::Image(img) => {
                if img.width == 0 || img.height == 0 || img.data.len() != img.width * img.height {
                    return None;
                }
                let (fs, ft) = (s.rem_euclid(1.0), t.rem_euclid(1.0));
                let col = ((fs * img.width as f64) as usize).min(img.width - 1);
                let row = (((1.0 - ft) * img.height as f64) as usize).min(img.height - 1);
                Some(img.data[row * img.width + col].map(|c| c as f64))
            }
        }
    }
}

/// The textured picture: where (s, t) and the normal are finite, `pattern(s, t) *
/// lambert(n)` with the sketch multiplied on top (its strokes stay visible, as in
/// [`super::shading::shading`]); elsewhere the sketch. `st`, `normals` and `background`
/// are per pixel (row-major, row 0 at the top); RGB8 out, `3 * width * height` bytes.
/// Mismatched sizes give a white picture (inputs are validated by the caller).
pub fn texture(
    width: usize,
    height: usize,
    st: &[[f32; 2]],
    normals: &[[f32; 3]],
    background: &[[f32; 3]],
    light: &Light,
    pattern: &TexturePattern,
) -> Vec<u8> {
    let n = width.saturating_mul(height);
    if st.len() != n || normals.len() != n || background.len() != n {
        return vec![255; 3 * n];
    }
    let mut out = Vec::with_capacity(3 * n);
    for i in 0..n {
        let [s, t] = st[i].map(|c| c as f64);
        let nv = normals[i].map(|c| c as f64);
        let len = (nv[0] * nv[0] + nv[1] * nv[1] + nv[2] * nv[2]).sqrt();
        let color = (s.is_finite() && t.is_finite() && len.is_finite() && len > 1e-12)
            .then(|| pattern.color(s, t))
            .flatten();
        match color {
            Some(c) => {
                let b = lambert(nv.map(|x| x / len), light);
                for (k, sk) in background[i].iter().enumerate() {
                    out.push(to_u8(
                        (c[k].clamp(0.0, 1.0) * b * sk.clamp(0.0, 1.0) as f64) as f32,
                    ));
                }
            }
            None => out.extend(background[i].map(to_u8)),
        }
    }
    out
}

/// Pixels per (s, t) unit of the checkerboard tile written for surface.obj.
pub const TILE_PX_PER_UNIT: usize = 64;

impl TexturePattern {
    /// (s, t) units covered by one period of the pattern: 2 for the checkerboard (two
    /// squares each way), 1 for an image.
    pub fn period(&self) -> f64 {
        match self {
            TexturePattern::Checkerboard { .. } => 2.0,
            TexturePattern::Image(_) => 1.0,
        }
    }

    /// One period of the pattern as an RGB8 image (width, height, bytes), row 0 at the top
    /// and t up: mapped with texture coordinates (s, t) / [`Self::period`] and repeat
    /// wrapping, it shows what texture.png shows. An image pattern is returned as it is.
    pub fn tile(&self) -> (usize, usize, Vec<u8>) {
        if let TexturePattern::Image(img) = self {
            let bytes = img
                .data
                .iter()
                .flat_map(|p| p.map(crate::io::png::to_u8))
                .collect();
            return (img.width, img.height, bytes);
        }
        let side = (self.period() as usize) * TILE_PX_PER_UNIT;
        let mut out = Vec::with_capacity(3 * side * side);
        for r in 0..side {
            for c in 0..side {
                let s = (c as f64 + 0.5) / TILE_PX_PER_UNIT as f64;
                let t = (side as f64 - r as f64 - 0.5) / TILE_PX_PER_UNIT as f64;
                let rgb = self.color(s, t).unwrap_or([1.0; 3]);
                out.extend(rgb.map(|x| crate::io::png::to_u8(x as f32)));
            }
        }
        (side, side, out)
    }
}
