//! The visible parts of a surface curve, as image-space polylines.
//!
//! A curve is sampled finely enough that consecutive points are at most
//! [`MAX_SEGMENT_PX`] apart on the image; each sample is tested for visibility by casting the
//! view ray through its image position and comparing the hit depth with the sample's depth.
//! Where visibility changes between two samples the exact change is located by bisection on
//! the curve parameter, so visible runs end on the silhouette or the occluding rim, not on
//! the sampling grid.

use super::surface::{Curve, Surface};
use super::view::View;

/// Longest image-space step between two curve samples, in pixels. The chord error of a
/// curve of radius rho pixels is `step^2 / (8 rho)`, negligible at this step.
pub const MAX_SEGMENT_PX: f64 = 0.25;
/// Two depths closer than this (object units) are the same surface point.
pub const DEPTH_TOLERANCE: f64 = 1e-6;
/// Samples of the coarse pass that estimates the curve's image length.
const COARSE_SAMPLES: usize = 256;
/// Safety factor on the coarse length estimate (a polyline underestimates arc length).
const LENGTH_SAFETY: f64 = 1.1;
/// Bisection steps that locate a visibility change on the curve parameter.
const VISIBILITY_BISECTIONS: usize = 48;

/// Which surface points count as visible.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Visibility {
    /// The point is the front-facing surface point nearest the viewer (curvature strokes).
    FrontSurface,
    /// Nothing lies in front of the point; either side of the surface counts (rims).
    Unoccluded,
}

/// One sample of a visible run: curve parameter and image position [col, row].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CurvePoint {
    pub param: f64,
    pub pixel: [f64; 2],
}

fn sample(surface: &Surface, view: &View, curve: &Curve, p: f64) -> (CurvePoint, f64) {
    let q = view.to_view(&curve.point(surface, p));
    (
        CurvePoint {
            param: p,
            pixel: view.to_pixel(q.x, q.y),
        },
        q.z,
    )
}

/// Whether the curve point at parameter `p` is visible.
pub fn is_visible(surface: &Surface, view: &View, curve: &Curve, p: f64, rule: Visibility) -> bool {
    let q = view.to_view(&curve.point(surface, p));
    let hit = surface.cast(&view.rotation, q.x, q.y);
    match rule {
        Visibility::FrontSurface => {
            hit.is_some_and(|h| h.front_facing && (h.depth - q.z).abs() <= DEPTH_TOLERANCE)
        }
        Visibility::Unoccluded => hit.is_none_or(|h| h.depth <= q.z + DEPTH_TOLERANCE),
    }
}

/// Number of segments that keeps image steps below [`MAX_SEGMENT_PX`].
fn segment_count(surface: &Surface, view: &View, curve: &Curve) -> usize {
    let [p0, p1] = curve.range(surface);
    let mut length = 0.0;
    let mut prev = sample(surface, view, curve, p0).0.pixel;
    for i in 1..=COARSE_SAMPLES {
        let p = p0 + (p1 - p0) * i as f64 / COARSE_SAMPLES as f64;
        let cur = sample(surface, view, curve, p).0.pixel;
        length += (cur[0] - prev[0]).hypot(cur[1] - prev[1]);
        prev = cur;
    }
    ((length * LENGTH_SAFETY / MAX_SEGMENT_PX).ceil() as usize).max(COARSE_SAMPLES)
}

/// Parameter of the visibility change between `p_vis` (visible) and `p_hidden` (not).
fn visibility_change(
    surface: &Surface,
    view: &View,
    curve: &Curve,
    rule: Visibility,
    mut p_vis: f64,
    mut p_hidden: f64,
) -> f64 {
    for _ in 0..VISIBILITY_BISECTIONS {
        let m = 0.5 * (p_vis + p_hidden);
        if is_visible(surface, view, curve, m, rule) {
            p_vis = m;
        } else {
            p_hidden = m;
        }
    }
    p_vis
}

/// The visible runs of `curve`, in parameter order, each with at least two points.
pub fn visible_runs(
    surface: &Surface,
    view: &View,
    curve: &Curve,
    rule: Visibility,
) -> Vec<Vec<CurvePoint>> {
    let [p0, p1] = curve.range(surface);
    let n = segment_count(surface, view, curve);
    let mut runs = Vec::new();
    let mut run: Vec<CurvePoint> = Vec::new();
    let mut prev: Option<(f64, bool)> = None;
    for i in 0..=n {
        let p = p0 + (p1 - p0) * i as f64 / n as f64;
        let vis = is_visible(surface, view, curve, p, rule);
        if let Some((pp, pvis)) = prev {
            if vis && !pvis {
                let start = visibility_change(surface, view, curve, rule, p, pp);
                run.push(sample(surface, view, curve, start).0);
            } else if !vis && pvis {
                let end = visibility_change(surface, view, curve, rule, pp, p);
                run.push(sample(surface, view, curve, end).0);
                runs.push(std::mem::take(&mut run));
            }
        }
        if vis {
            run.push(sample(surface, view, curve, p).0);
        }
        prev = Some((p, vis));
    }
    if !run.is_empty() {
        runs.push(run);
    }
    runs.retain(|r| r.len() >= 2);
    runs
}
