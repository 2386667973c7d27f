//! Lean hints of a synthetic scene: a couple of pixels well inside the mask where the true
//! normal leans strongly in the image plane, with the direction it leans toward. Chosen by
//! a fixed rule (no randomness) so that a scene always has the same hints.

use super::Hint;

/// Hint pixels lie at least this fraction of the smaller image side from the mask boundary
/// (or as deep as the mask allows, if it is thinner).
pub const HINT_INTERIOR_FRACTION: f64 = 0.06;
/// When no pixel leans against the first hint, the second hint lies at least this fraction
/// of the smaller image side away from the first.
pub const HINT_SEPARATION_FRACTION: f64 = 0.25;
/// Scenes whose smaller side is below this get one hint only: on so few pixels the
/// estimated field can put both hints in one sign region of u.v with opposite leans, and
/// the run refuses them as contradicting (seen at 16 and 32 px); one hint cannot contradict.
pub const SMALL_SCENE_SIDE: usize = 40;
/// Image-plane normal lengths below this give no usable lean direction.
const MIN_LEAN: f64 = 1e-6;
/// Squared distance standing for "infinitely far" in the distance transform.
const FAR: f64 = 1e12;

/// One-dimensional squared Euclidean distance transform of a sampled function
/// (Felzenszwalb and Huttenlocher, lower envelope of parabolas).
fn edt_1d(f: &[f64]) -> Vec<f64> {
    let n = f.len();
    let mut d = vec![0.0; n];
    if n == 0 {
        return d;
    }
    let mut v = vec![0usize; n];
    let mut z = vec![0.0f64; n + 1];
    let mut k = 0usize;
    z[0] = f64::NEG_INFINITY;
    z[1] = f64::INFINITY;
    for q in 1..n {
        let qf = q as f64;
        loop {
            let vk = v[k] as f64;
            let s = ((f[q] + qf * qf) - (f[v[k]] + vk * vk)) / (2.0 * (qf - vk));
            if s <= z[k] && k > 0 {
                k -= 1;
            } else {
                k += 1;
                v[k] = q;
                z[k] = s;
                z[k + 1] = f64::INFINITY;
                break;
            }
        }
    }
    k = 0;
    for (q, dq) in d.iter_mut().enumerate() {
        while z[k + 1] < q as f64 {
            k += 1;
        }
        let diff = q as f64 - v[k] as f64;
        *dq = diff * diff + f[v[k]];
    }
    d
}

/// Euclidean distance (pixels) from every pixel centre to the nearest pixel outside the
/// mask, the outside of the image counting as outside.
pub fn interior_distance(mask: &[bool], width: usize, height: usize) -> Vec<f64> {
    // Pad by one outside pixel on each side.
    let (pw, ph) = (width + 2, height + 2);
    let mut g = vec![0.0; pw * ph];
    for r in 0..height {
        for c in 0..width {
            if mask[r * width + c] {
                g[(r + 1) * pw + c + 1] = FAR;
            }
        }
    }
    for r in 0..ph {
        let row = edt_1d(&g[r * pw..(r + 1) * pw]);
        g[r * pw..(r + 1) * pw].copy_from_slice(&row);
    }
    for c in 0..pw {
        let col: Vec<f64> = (0..ph).map(|r| g[r * pw + c]).collect();
        for (r, v) in edt_1d(&col).into_iter().enumerate() {
            g[r * pw + c] = v;
        }
    }
    (0..width * height)
        .map(|i| g[(i / width + 1) * pw + i % width + 1].sqrt())
        .collect()
}

/// Picks the hints: the deepest-enough pixel with the largest image-plane normal, then the
/// best one leaning against it (or, if none does, the best one far from it). Only pixels
/// where `clear` holds are candidates: a hint on a black outline or rim stroke lies on a
/// discontinuity, which the pipeline refuses (at small sizes the deepest pixels are there).
pub fn choose_hints(
    mask: &[bool],
    clear: &[bool],
    normals: &[[f64; 3]],
    width: usize,
    height: usize,
) -> Vec<Hint> {
    let depth = interior_distance(mask, width, height);
    let deepest = depth
        .iter()
        .zip(mask)
        .filter(|(_, &m)| m)
        .map(|(&d, _)| d)
        .fold(0.0, f64::max);
    let min_side = width.min(height) as f64;
    let threshold = (HINT_INTERIOR_FRACTION * min_side).min(deepest);
    let lean = |i: usize| -> Option<([f64; 2], f64)> {
        let n = normals[i];
        let len = n[0].hypot(n[1]);
        (mask[i] && clear[i] && depth[i] >= threshold && len > MIN_LEAN)
            .then(|| ([n[0] / len, n[1] / len], len))
    };
    let best = |accept: &dyn Fn(usize, [f64; 2]) -> bool| -> Option<usize> {
        let mut found: Option<(usize, f64)> = None;
        for i in 0..width * height {
            if let Some((l, len)) = lean(i) {
                if accept(i, l) && found.is_none_or(|(_, b)| len > b) {
                    found = Some((i, len));
                }
            }
        }
        found.map(|(i, _)| i)
    };
    let hint = |i: usize| Hint {
        pixel: [(i % width) as u32, (i / width) as u32],
        lean: lean(i).expect("chosen hints are eligible").0,
    };
    let Some(first) = best(&|_, _| true) else {
        return Vec::new();
    };
    if width.min(height) < SMALL_SCENE_SIDE {
        return vec![hint(first)];
    }
    let l1 = lean(first).expect("eligible").0;
    let (c1, r1) = ((first % width) as f64, (first / width) as f64);
    let separation = HINT_SEPARATION_FRACTION * min_side;
    let second = best(&|_, l| l[0] * l1[0] + l[1] * l1[1] < 0.0).or_else(|| {
        best(&|i, _| ((i % width) as f64 - c1).hypot((i / width) as f64 - r1) >= separation)
    });
    std::iter::once(first).chain(second).map(hint).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distance_of_a_square() {
        let (w, h) = (7usize, 7usize);
        let mask: Vec<bool> = (0..w * h)
            .map(|i| (1..6).contains(&(i % w)) && (1..6).contains(&(i / w)))
            .collect();
        let d = interior_distance(&mask, w, h);
        assert_eq!(d[3 * w + 3], 3.0);
        assert_eq!(d[w + 1], 1.0);
        assert_eq!(d[0], 0.0);
    }
}
