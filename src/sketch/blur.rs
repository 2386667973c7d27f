//! Separable Gaussian smoothing of single-channel float images (replicated borders).

/// Kernel half-width in standard deviations for the pre-processing blurs.
pub const BLUR_TRUNCATION_SIGMAS: f64 = 3.0;

/// Normalized 1D Gaussian taps `g[0..=radius]` (index = distance), radius = ceil(3 sigma).
pub fn gaussian_taps(sigma: f64) -> Vec<f32> {
    let radius = (BLUR_TRUNCATION_SIGMAS * sigma).ceil().max(1.0) as usize;
    let mut g: Vec<f64> = (0..=radius)
        .map(|k| (-((k * k) as f64) / (2.0 * sigma * sigma)).exp())
        .collect();
    let sum: f64 = g[0] + 2.0 * g[1..].iter().sum::<f64>();
    for v in &mut g {
        *v /= sum;
    }
    g.into_iter().map(|v| v as f32).collect()
}

/// Gaussian blur of a `width` x `height` row-major image, borders replicated.
pub fn gaussian_blur(img: &[f32], width: usize, height: usize, sigma: f64) -> Vec<f32> {
    let g = gaussian_taps(sigma);
    let r = g.len() as isize - 1;
    let (w, h) = (width as isize, height as isize);
    // Horizontal pass.
    let mut tmp = vec![0.0f32; img.len()];
    for row in 0..height {
        let src = &img[row * width..(row + 1) * width];
        let dst = &mut tmp[row * width..(row + 1) * width];
        for (c, out) in dst.iter_mut().enumerate() {
            let c = c as isize;
            let mut acc = g[0] * src[c as usize];
            for k in 1..=r {
                let a = (c - k).clamp(0, w - 1) as usize;
                let b = (c + k).clamp(0, w - 1) as usize;
                acc += g[k as usize] * (src[a] + src[b]);
            }
            *out = acc;
        }
    }
    // Vertical pass.
    let mut out = vec![0.0f32; img.len()];
    for row in 0..height as isize {
        let o = &mut out[row as usize * width..(row as usize + 1) * width];
        for (c, v) in o.iter_mut().enumerate() {
            *v = g[0] * tmp[row as usize * width + c];
        }
        for k in 1..=r {
            let a = (row - k).clamp(0, h - 1) as usize;
            let b = (row + k).clamp(0, h - 1) as usize;
            let gk = g[k as usize];
            let (ra, rb) = (
                &tmp[a * width..(a + 1) * width],
                &tmp[b * width..(b + 1) * width],
            );
            for c in 0..width {
                o[c] += gk * (ra[c] + rb[c]);
            }
        }
    }
    out
}
