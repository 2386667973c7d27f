//! Assembly of a synthetic scene: ray-cast ground truth at every pixel centre, the sketch
//! (red curvature lines under black outline and rims), the stroke angles and the hints.

use super::contour;
use super::curves::{visible_runs, Visibility};
use super::hints::choose_hints;
use super::raster::{DistanceField, Nearest};
use super::surface::{Curve, Hit, Surface};
use super::view::{rotation_from_angles, View};
use super::{SceneInfo, SceneParams, SyntheticScene, MIN_VISIBLE_PIXELS};
use crate::domain::Mask;
use crate::error::{Error, Result};
use crate::io::png::to_u8;
use rayon::prelude::*;
use std::f64::consts::PI;

/// A pixel carries a stroke angle when the red stroke covers at least this much of it...
pub const THETA_MIN_RED_COVERAGE: f64 = 0.5;
/// ...and the black outline covers no more than this (none at all).
pub const THETA_MAX_BLACK_COVERAGE: f64 = 0.0;

const NAN3: [f64; 3] = [f64::NAN; 3];

/// Generates the scene described by `params`. Errors (never panics) on out-of-range
/// parameters and on views where fewer than [`MIN_VISIBLE_PIXELS`] pixel centres see the
/// front of the surface.
pub fn generate(params: &SceneParams) -> Result<SyntheticScene> {
    params.validate()?;
    let Some(surface) = Surface::reference(params.kind) else {
        return super::cube::generate(params);
    };
    let (w, h) = (params.width, params.height);
    let rotation = rotation_from_angles(params.yaw_deg, params.pitch_deg, params.roll_deg);
    let view = View::fit(rotation, surface.view_bbox(&rotation), w, h).ok_or_else(|| {
        Error::input(format!(
            "synthetic {} scene: the surface projects to a degenerate box",
            params.kind
        ))
    })?;
    let cast = |col: f64, row: f64| -> Option<Hit> {
        let [x, y] = view.from_pixel(col, row);
        surface.cast(&view.rotation, x, y)
    };

    // Ground truth at the pixel centres.
    let hits: Vec<Option<Hit>> = (0..h)
        .into_par_iter()
        .map(|r| (0..w).map(|c| cast(c as f64, r as f64)).collect::<Vec<_>>())
        .collect::<Vec<_>>()
        .concat();
    let inside: Vec<bool> = hits
        .iter()
        .map(|h| h.is_some_and(|h| h.front_facing))
        .collect();
    let back_facing_pixels = hits
        .iter()
        .filter(|h| h.is_some_and(|h| !h.front_facing))
        .count();
    let mut mask = Mask::new(w, h, inside);
    if mask.count() < MIN_VISIBLE_PIXELS {
        return Err(Error::input(format!(
            "synthetic {} scene: only {} front-facing pixels are visible at yaw {}, pitch {}, roll {} (at least {MIN_VISIBLE_PIXELS} needed); choose another view",
            params.kind,
            mask.count(),
            params.yaw_deg,
            params.pitch_deg,
            params.roll_deg
        )));
    }
    let (mut normals, mut u3, mut v3) = (vec![NAN3; w * h], vec![NAN3; w * h], vec![NAN3; w * h]);
    let mut depth = vec![f64::NAN; w * h];
    let mut max_abs_u_dot_v: f64 = 0.0;
    for (i, hit) in hits.iter().enumerate() {
        let Some(hit) = hit.filter(|h| h.front_facing) else {
            continue;
        };
        let (uo, vo) = surface.frame(hit.a);
        let (u, v) = (rotation * uo, rotation * vo);
        let mut n = u.cross(&v).normalize();
        if n.z < 0.0 {
            n = -n;
        }
        max_abs_u_dot_v = max_abs_u_dot_v.max(u.dot(&v).abs());
        normals[i] = [n.x, n.y, n.z];
        u3[i] = [u.x, u.y, u.z];
        v3[i] = [v.x, v.y, v.z];
        depth[i] = hit.depth;
    }

    // Black: the mask boundary (silhouettes and front rims) and every unoccluded rim.
    let mut black = DistanceField::new(w, h, params.black_width_px);
    let outline = contour::boundary_segments(&mask.inside, w, h, |c, r| {
        cast(c, r).is_some_and(|h| h.front_facing)
    });
    for s in &outline {
        black.add_segment(s[0], s[1], usize::MAX, 0.0, 0.0);
    }
    let rims = surface.rims();
    let rim_runs: Vec<_> = rims
        .par_iter()
        .map(|c| visible_runs(&surface, &view, c, Visibility::Unoccluded))
        .collect();
    for (k, runs) in rim_runs.iter().enumerate() {
        for run in runs {
            black.add_polyline(run, k);
        }
    }

    // Red: profile curves, then rulings, where they are the visible front surface.
    let profiles = surface.profile_lines(params.profile_lines);
    let rulings = surface.ruling_lines(params.ruling_lines);
    let strokes: Vec<Curve> = profiles.iter().chain(&rulings).copied().collect();
    let stroke_runs: Vec<_> = strokes
        .par_iter()
        .map(|c| visible_runs(&surface, &view, c, Visibility::FrontSurface))
        .collect();
    let mut red = DistanceField::new(w, h, params.red_width_px);
    for (k, runs) in stroke_runs.iter().enumerate() {
        for run in runs {
            red.add_polyline(run, k);
        }
    }
    let visible_profiles = stroke_runs[..profiles.len()]
        .iter()
        .filter(|r| !r.is_empty())
        .count();
    let visible_rulings = stroke_runs[profiles.len()..]
        .iter()
        .filter(|r| !r.is_empty())
        .count();

    // Compose the sketch and read the stroke angles off the nearest red curve.
    let (sketch_rgb, mut theta, mut clear) = compose_sketch(&red, &black, &mask, params, |near| {
        let t = rotation * strokes[near.curve].tangent(&surface, near.param);
        t.y.atan2(t.x)
    });
    super::specks::drop_specks(
        &mut mask,
        &sketch_rgb,
        [&mut normals, &mut u3, &mut v3],
        [&mut depth, &mut theta],
        &mut clear,
    );
    let stroke_pixels = theta.iter().filter(|t| !t.is_nan()).count();
    let hints = choose_hints(&mask.inside, &clear, &normals, w, h);

    Ok(SyntheticScene {
        params: params.clone(),
        width: w,
        height: h,
        sketch_rgb,
        mask,
        normals,
        u3,
        v3,
        depth,
        theta,
        hints,
        view,
        info: SceneInfo {
            visible_lines: [visible_profiles, visible_rulings],
            back_facing_pixels,
            stroke_pixels,
            max_abs_u_dot_v,
            faces: Vec::new(),
        },
    })
}

/// The sketch (red strokes under black ones, anti-aliased, on white), the stroke angle
/// theta in [0, pi) at mask pixels the red covers by [`THETA_MIN_RED_COVERAGE`] and the
/// black by no more than [`THETA_MAX_BLACK_COVERAGE`] (`angle_of` gives the image-plane
/// angle of the nearest red curve, any branch), and the mask pixels no black touches
/// (where hints may go).
pub fn compose_sketch(
    red: &DistanceField,
    black: &DistanceField,
    mask: &Mask,
    params: &SceneParams,
    angle_of: impl Fn(Nearest) -> f64,
) -> (Vec<u8>, Vec<f64>, Vec<bool>) {
    let n = mask.width * mask.height;
    let mut sketch_rgb = vec![0u8; 3 * n];
    let mut theta = vec![f64::NAN; n];
    let mut clear = vec![false; n];
    for i in 0..n {
        let cr = red.coverage_at(i, params.red_width_px);
        let cb = black.coverage_at(i, params.black_width_px);
        clear[i] = mask.inside[i] && cb <= 0.0;
        let keep = 1.0 - cb;
        let rgb = [keep, (1.0 - cr) * keep, (1.0 - cr) * keep];
        for (k, v) in rgb.into_iter().enumerate() {
            sketch_rgb[3 * i + k] = to_u8(v as f32);
        }
        if mask.inside[i] && cr >= THETA_MIN_RED_COVERAGE && cb <= THETA_MAX_BLACK_COVERAGE {
            if let Some(near) = red.nearest[i] {
                let mut a = angle_of(near).rem_euclid(PI);
                if a >= PI {
                    a -= PI;
                }
                theta[i] = a;
            }
        }
    }
    (sketch_rgb, theta, clear)
}
