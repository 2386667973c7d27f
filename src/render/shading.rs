//! Local shading from surface normals (the paper's Fig. 1d, Fig. 21) and a color-coded
//! normal map.
//!
//! Normals are given per pixel (`row * width + col`) in the crate's view frame: x to the
//! right, y **up**, z toward the viewer; NaN (or a zero vector) marks a pixel outside the
//! mask. Normals are normalized before use.

/// A directional light for [`shading`].
#[derive(Clone, Debug, PartialEq)]
pub struct Light {
    /// Toward the light (x right, y up, z toward the viewer); normalized internally.
    pub direction: [f64; 3],
    /// Ambient term in [0, 1]: the brightness of a surface facing away from the light.
    pub ambient: f64,
    /// Surface color, RGB in [0, 1].
    pub albedo: [f64; 3],
}

impl Default for Light {
    /// Light from the upper left front, direction (-0.4, 0.5, 0.77), ambient 0.15, and a
    /// warm light gray albedo (0.93, 0.9, 0.84).
    fn default() -> Self {
        Light {
            direction: [-0.4, 0.5, 0.77],
            ambient: 0.15,
            albedo: [0.93, 0.9, 0.84],
        }
    }
}

fn unit(n: [f64; 3]) -> Option<[f64; 3]> {
    let l = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
    if l.is_finite() && l > 1e-12 {
        Some([n[0] / l, n[1] / l, n[2] / l])
    } else {
        None
    }
}

fn normal_at(normals: &[[f32; 3]], i: usize) -> Option<[f64; 3]> {
    let n = normals[i];
    unit([n[0] as f64, n[1] as f64, n[2] as f64])
}

/// The Lambert brightness of a unit normal: `ambient + (1 - ambient) * max(0, n . l)`, so it
/// stays in [ambient, 1].
pub fn lambert(n: [f64; 3], light: &Light) -> f64 {
    let l = unit(light.direction).unwrap_or([0.0, 0.0, 1.0]);
    let a = light.ambient.clamp(0.0, 1.0);
    let d = (n[0] * l[0] + n[1] * l[1] + n[2] * l[2]).max(0.0);
    a + (1.0 - a) * d
}

/// Shading: inside the mask (finite, non-zero normals) `albedo * lambert(n)` with the
/// sketch multiplied on top, so its strokes stay visible; outside, the sketch itself.
/// `background` is the sketch, RGB in [0, 1]. Returns RGB8, `3 * width * height` bytes,
/// row 0 at the top.
///
/// Inputs are expected validated (`normals` and `background` both `width * height` long): a
/// mismatch trips a `debug_assert!`; in release builds it gives a white picture.
pub fn shading(
    width: usize,
    height: usize,
    normals: &[[f32; 3]],
    background: &[[f32; 3]],
    light: &Light,
) -> Vec<u8> {
    let n = width.saturating_mul(height);
    let ok = normals.len() == n && background.len() == n;
    debug_assert!(ok, "shading: input sizes do not match {width}x{height}");
    if !ok {
        return vec![255; 3 * n];
    }
    let mut out = Vec::with_capacity(3 * n);
    for (i, sketch) in background.iter().enumerate() {
        match normal_at(normals, i) {
            Some(nv) => {
                let b = lambert(nv, light);
                for (albedo, s) in light.albedo.iter().zip(sketch) {
                    let v = albedo.clamp(0.0, 1.0) * b * s.clamp(0.0, 1.0) as f64;
                    out.push(crate::io::png::to_u8(v as f32));
                }
            }
            None => out.extend(sketch.map(crate::io::png::to_u8)),
        }
    }
    out
}

/// Color-coded normals: `rgb = (n + 1) / 2 * 255` of the unit normal (x -> red, y up ->
/// green, z toward the viewer -> blue), white where the normal is NaN or zero. Returns RGB8,
/// `3 * width * height` bytes.
///
/// `normals` is expected `width * height` long: a mismatch trips a `debug_assert!`; in
/// release builds it gives a white picture.
pub fn normal_map(width: usize, height: usize, normals: &[[f32; 3]]) -> Vec<u8> {
    normal_map_rgba(width, height, normals)
        .chunks(4)
        .flat_map(|p| {
            if p[3] == 0 {
                [255; 3]
            } else {
                [p[0], p[1], p[2]]
            }
        })
        .collect()
}

/// [`normal_map`] with alpha: opaque where the normal is defined, fully transparent
/// (and white) outside the mask. This is `normal_map.png` (OpenGL convention: +y up).
/// Returns RGBA8, `4 * width * height` bytes.
pub fn normal_map_rgba(width: usize, height: usize, normals: &[[f32; 3]]) -> Vec<u8> {
    let n = width.saturating_mul(height);
    debug_assert_eq!(
        normals.len(),
        n,
        "normal_map: size does not match {width}x{height}"
    );
    if normals.len() != n {
        return [255, 255, 255, 0].repeat(n);
    }
    let mut out = Vec::with_capacity(4 * n);
    for i in 0..n {
        match normal_at(normals, i) {
            Some(nv) => {
                out.extend(nv.map(|c| crate::io::png::to_u8(((c + 1.0) * 0.5) as f32)));
                out.push(255);
            }
            None => out.extend([255, 255, 255, 0]),
        }
    }
    out
}
