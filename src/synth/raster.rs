//! Anti-aliased rasterization of polylines through a per-pixel distance field.
//!
//! Every pixel keeps the distance from its centre to the nearest segment drawn so far and
//! what that segment belongs to (curve index and the curve parameter of the nearest point).
//! A stroke of width `w` then covers a pixel by `clamp(w / 2 + 1/2 - d, 0, 1)`: a box filter
//! one pixel wide across the stroke edge.

use super::curves::CurvePoint;

/// The curve and curve parameter of the nearest point of a drawn polyline.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Nearest {
    pub curve: usize,
    pub param: f64,
}

/// Nearest-polyline distance per pixel, row-major.
#[derive(Debug, Clone)]
pub struct DistanceField {
    pub width: usize,
    pub height: usize,
    /// Pixel-centre distance to the nearest drawn segment (infinite where none is near).
    pub dist: Vec<f64>,
    /// What the nearest segment belongs to.
    pub nearest: Vec<Option<Nearest>>,
    /// Distances beyond this are not tracked (they cover nothing).
    reach: f64,
}

/// Coverage of a pixel whose centre lies `distance` pixels from the centre line of a stroke
/// `width_px` wide.
#[inline]
pub fn coverage(distance: f64, width_px: f64) -> f64 {
    (0.5 * width_px + 0.5 - distance).clamp(0.0, 1.0)
}

impl DistanceField {
    /// An empty field for strokes up to `max_width_px` wide.
    pub fn new(width: usize, height: usize, max_width_px: f64) -> Self {
        DistanceField {
            width,
            height,
            dist: vec![f64::INFINITY; width * height],
            nearest: vec![None; width * height],
            reach: 0.5 * max_width_px + 1.0,
        }
    }

    /// Draws the segment `a`-`b` (pixel coordinates) with curve parameters `pa`, `pb`.
    /// A pixel takes the segment only when strictly nearer than what it has, so the result
    /// depends on the drawing order only through exact ties, which is deterministic.
    pub fn add_segment(&mut self, a: [f64; 2], b: [f64; 2], curve: usize, pa: f64, pb: f64) {
        let r = self.reach;
        let c0 = (a[0].min(b[0]) - r).floor().max(0.0);
        let c1 = (a[0].max(b[0]) + r).ceil().min(self.width as f64 - 1.0);
        let r0 = (a[1].min(b[1]) - r).floor().max(0.0);
        let r1 = (a[1].max(b[1]) + r).ceil().min(self.height as f64 - 1.0);
        if !(c0 <= c1 && r0 <= r1) {
            return;
        }
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let len2 = dx * dx + dy * dy;
        for row in r0 as usize..=r1 as usize {
            for col in c0 as usize..=c1 as usize {
                let (px, py) = (col as f64 - a[0], row as f64 - a[1]);
                let s = if len2 > 0.0 {
                    ((px * dx + py * dy) / len2).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                let d = (px - s * dx).hypot(py - s * dy);
                let i = row * self.width + col;
                if d < self.dist[i] && d <= r {
                    self.dist[i] = d;
                    self.nearest[i] = Some(Nearest {
                        curve,
                        param: pa + s * (pb - pa),
                    });
                }
            }
        }
    }

    /// Draws a polyline of curve samples.
    pub fn add_polyline(&mut self, points: &[CurvePoint], curve: usize) {
        for w in points.windows(2) {
            self.add_segment(w[0].pixel, w[1].pixel, curve, w[0].param, w[1].param);
        }
    }

    /// Coverage at pixel index `i` of a stroke `width_px` wide along the drawn polylines.
    #[inline]
    pub fn coverage_at(&self, i: usize, width_px: f64) -> f64 {
        coverage(self.dist[i], width_px)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn horizontal_segment_covers_its_row() {
        let mut f = DistanceField::new(10, 5, 2.5);
        f.add_segment([1.0, 2.0], [8.0, 2.0], 0, 0.0, 1.0);
        assert_eq!(f.coverage_at(2 * 10 + 4, 2.5), 1.0);
        assert!((f.coverage_at(3 * 10 + 4, 2.5) - 0.75).abs() < 1e-12);
        assert_eq!(f.coverage_at(0, 2.5), 0.0);
        let n = f.nearest[2 * 10 + 8].unwrap();
        assert!((n.param - 1.0).abs() < 1e-12);
    }
}
