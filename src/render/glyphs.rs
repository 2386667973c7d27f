//! A quick look at a 2D vector field: short line segments along the field on a regular
//! grid of pixels, drawn over a faded copy of the sketch.

/// Draws segments of `half_len` pixels either side of every `spacing`-th pixel along
/// `field` (per pixel [x, y], y up; NaN = none) in `color`, over `rgb` (3 bytes a pixel).
pub fn draw_segments(
    rgb: &mut [u8],
    width: usize,
    height: usize,
    field: &[[f32; 2]],
    spacing: usize,
    half_len: f64,
    color: [u8; 3],
) {
    let spacing = spacing.max(1);
    for row in (spacing / 2..height).step_by(spacing) {
        for col in (spacing / 2..width).step_by(spacing) {
            let [fx, fy] = field[row * width + col];
            let norm = ((fx * fx + fy * fy) as f64).sqrt();
            if !norm.is_finite() || norm < 1e-9 {
                continue;
            }
            // Image rows grow downward while y grows upward.
            let (dx, dy) = (fx as f64 / norm, -(fy as f64) / norm);
            let steps = (4.0 * half_len).ceil() as i64;
            for s in -steps..=steps {
                let t = s as f64 / 4.0;
                let (x, y) = (col as f64 + t * dx, row as f64 + t * dy);
                let (xi, yi) = (x.round() as i64, y.round() as i64);
                if xi >= 0 && yi >= 0 && (xi as usize) < width && (yi as usize) < height {
                    let p = 3 * (yi as usize * width + xi as usize);
                    rgb[p..p + 3].copy_from_slice(&color);
                }
            }
        }
    }
}

/// A faded gray copy of an RGB sketch (so the overlay reads), 3 bytes a pixel.
pub fn faded_background(sketch: &[[f32; 3]]) -> Vec<u8> {
    sketch
        .iter()
        .flat_map(|p| {
            let l = 0.2126 * p[0] + 0.7152 * p[1] + 0.0722 * p[2];
            let v = crate::io::png::to_u8(0.6 + 0.4 * l);
            [v, v, v]
        })
        .collect()
}
