//! The mask boundary as sub-pixel line segments: marching squares on the grid of pixel
//! centres, with every crossing of a cell edge located exactly by bisection of the inside
//! test (a ray cast), so the black outline follows the true silhouette, not the pixel
//! staircase.

use rayon::prelude::*;

/// Bisection steps per cell-edge crossing (a 1 px edge is resolved to about 1e-9 px).
const EDGE_BISECTIONS: usize = 30;

/// A boundary segment in pixel coordinates [col, row].
pub type Segment = [[f64; 2]; 2];

/// Boundary segments of the region `inside(col, row)` (pixel coordinates), whose value at
/// the pixel centres of the image is `mask` (row-major `width` x `height`). The one-pixel
/// ring around the image is evaluated with `inside` too, so the region may touch the border.
pub fn boundary_segments<F>(mask: &[bool], width: usize, height: usize, inside: F) -> Vec<Segment>
where
    F: Fn(f64, f64) -> bool + Sync,
{
    let value = |c: i64, r: i64| -> bool {
        if c >= 0 && r >= 0 && (c as usize) < width && (r as usize) < height {
            mask[r as usize * width + c as usize]
        } else {
            inside(c as f64, r as f64)
        }
    };
    // Crossing on the edge from grid point p (value vp) to q (value != vp).
    let crossing = |p: [f64; 2], vp: bool, q: [f64; 2]| -> [f64; 2] {
        let (mut a, mut b) = (0.0, 1.0);
        for _ in 0..EDGE_BISECTIONS {
            let m = 0.5 * (a + b);
            let x = [p[0] + m * (q[0] - p[0]), p[1] + m * (q[1] - p[1])];
            if inside(x[0], x[1]) == vp {
                a = m;
            } else {
                b = m;
            }
        }
        let m = 0.5 * (a + b);
        [p[0] + m * (q[0] - p[0]), p[1] + m * (q[1] - p[1])]
    };
    let rows: Vec<Vec<Segment>> = (-1..height as i64)
        .into_par_iter()
        .map(|r| {
            let mut out = Vec::new();
            for c in -1..width as i64 {
                // Corners in order top-left, top-right, bottom-right, bottom-left.
                let pts = [
                    [c as f64, r as f64],
                    [c as f64 + 1.0, r as f64],
                    [c as f64 + 1.0, r as f64 + 1.0],
                    [c as f64, r as f64 + 1.0],
                ];
                let v = [
                    value(c, r),
                    value(c + 1, r),
                    value(c + 1, r + 1),
                    value(c, r + 1),
                ];
                let n_in = v.iter().filter(|&&b| b).count();
                if n_in == 0 || n_in == 4 {
                    continue;
                }
                // Edge k joins corner k and corner k + 1 (top, right, bottom, left).
                let edge = |k: usize| crossing(pts[k], v[k], pts[(k + 1) % 4]);
                let saddle = v[0] == v[2] && v[1] == v[3];
                if saddle {
                    // Cut off the two corners that disagree with the cell centre.
                    let centre = inside(c as f64 + 0.5, r as f64 + 0.5);
                    for (k, &corner) in v.iter().enumerate() {
                        if corner != centre {
                            out.push([edge((k + 3) % 4), edge(k)]);
                        }
                    }
                } else {
                    let crossed: Vec<usize> = (0..4).filter(|&k| v[k] != v[(k + 1) % 4]).collect();
                    debug_assert_eq!(crossed.len(), 2);
                    out.push([edge(crossed[0]), edge(crossed[1])]);
                }
            }
            out
        })
        .collect();
    rows.into_iter().flatten().collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn disc_boundary_lies_on_the_circle() {
        let (w, h) = (20usize, 20usize);
        let inside = |c: f64, r: f64| (c - 9.3).hypot(r - 10.1) < 6.0;
        let mask: Vec<bool> = (0..w * h)
            .map(|i| inside((i % w) as f64, (i / w) as f64))
            .collect();
        let segs = boundary_segments(&mask, w, h, inside);
        assert!(segs.len() > 30);
        for s in &segs {
            for p in s {
                assert!(((p[0] - 9.3).hypot(p[1] - 10.1) - 6.0).abs() < 1e-6);
            }
        }
    }
}
