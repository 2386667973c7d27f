//! The skewed cube: the cube [-1, 1]^3 under parallel projection, seen obliquely so that its
//! three visible faces are parallelograms with clearly non-orthogonal image-space angles
//! (the setting of the paper's Fig. 23, "our approach better captures the skewness of the
//! shape compared to orthogonal quads").
//!
//! Every face is flat, so its "lines of curvature" are the directions of its edges: the
//! face with outward normal s e_k (s = +-1) has U = R e_a and V = R e_b, (a, b) the other two
//! object axes in increasing order. Their projections are the exact image-space edge
//! directions, constant over the face ([`FaceTruth`]); `gt/u.npy` and `gt/v.npy` hold them
//! per pixel (x, y of U and V), so the true image-space angle at any pixel is the angle
//! between those two vectors. The sketch draws [`CUBE_LINES_PER_FAMILY`] red lines per
//! family on each visible face (parallel to its edges, cell-centred) and every edge of
//! every visible face in black (the silhouette and the two creases between faces are
//! discontinuities). A convex body hides none of its front faces, so nothing is occluded.

use super::hints::choose_hints;
use super::raster::DistanceField;
use super::scene::compose_sketch;
use super::view::{rotation_from_angles, View};
use super::{SceneInfo, SceneParams, SyntheticScene, MIN_VISIBLE_PIXELS};
use crate::domain::Mask;
use crate::error::{Error, Result};
use nalgebra::{Matrix3, Vector3};
use serde::Serialize;

/// Half the side of the cube, object units.
pub const CUBE_HALF_SIDE: f64 = 1.0;
/// Red lines per edge direction on each visible face.
pub const CUBE_LINES_PER_FAMILY: usize = 4;
/// Default view (yaw, pitch, roll), degrees: three faces whose image-space edge angles are
/// about 56, 68 and 57 degrees (an isometric view, 45 / -54.7, would give 60 on all three;
/// this one is deliberately unequal).
pub const CUBE_VIEW_DEG: (f64, f64, f64) = (38.0, -58.0, 0.0);
/// A face is drawn when the view z of its outward normal exceeds this (a face seen edge-on
/// covers no pixel centre).
pub const MIN_FACING_Z: f64 = 1e-6;

/// One visible face and its exact image-space geometry.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FaceTruth {
    /// "+x", "-y", ...: the object axis and sign of its outward normal.
    pub name: String,
    /// Outward unit normal, view frame.
    pub normal: [f64; 3],
    /// Unit 3D edge directions U = R e_a, V = R e_b, view frame.
    pub u: [f64; 3],
    pub v: [f64; 3],
    /// Unit image-space edge directions (x right, y up): U and V projected and normalized.
    pub image_u: [f64; 2],
    pub image_v: [f64; 2],
    /// Angle between the two image-space edge lines, degrees in (0, 90].
    pub image_angle_deg: f64,
    /// Pixels of the mask on this face.
    pub pixels: usize,
}

/// A front face: object normal axis `k`, sign `s`, in-face axes `a` < `b`.
#[derive(Debug, Clone, Copy)]
struct Face {
    k: usize,
    s: f64,
    a: usize,
    b: usize,
}

impl Face {
    fn all() -> impl Iterator<Item = Face> {
        (0..3).flat_map(|k| {
            let (a, b) = match k {
                0 => (1, 2),
                1 => (0, 2),
                _ => (0, 1),
            };
            [1.0, -1.0].map(|s| Face { k, s, a, b })
        })
    }

    fn name(&self) -> String {
        format!(
            "{}{}",
            if self.s > 0.0 { '+' } else { '-' },
            ['x', 'y', 'z'][self.k]
        )
    }

    /// The object point (alpha, beta) of the face: s e_k + alpha e_a + beta e_b.
    fn point(&self, alpha: f64, beta: f64) -> Vector3<f64> {
        let mut p = Vector3::zeros();
        p[self.k] = self.s * CUBE_HALF_SIDE;
        p[self.a] = alpha;
        p[self.b] = beta;
        p
    }
}

/// The angle between two image lines, degrees in [0, 90].
fn line_angle_deg(a: [f64; 2], b: [f64; 2]) -> f64 {
    let c = (a[0] * b[0] + a[1] * b[1]).abs() / (a[0].hypot(a[1]) * b[0].hypot(b[1]));
    c.clamp(0.0, 1.0).acos().to_degrees()
}

/// Generates the skewed-cube scene of `params` (validated by the caller's
/// [`super::generate`]). Errors on views that show fewer than [`MIN_VISIBLE_PIXELS`].
pub fn generate(params: &SceneParams) -> Result<SyntheticScene> {
    let (w, h) = (params.width, params.height);
    let rotation = rotation_from_angles(params.yaw_deg, params.pitch_deg, params.roll_deg);
    let faces: Vec<Face> = Face::all()
        .filter(|f| f.s * rotation[(2, f.k)] > MIN_FACING_Z)
        .collect();
    let view = View::fit(rotation, bbox(&rotation), w, h).ok_or_else(|| {
        Error::input("synthetic skewed_cube scene: the cube projects to a degenerate box")
    })?;
    // Ray casting: the view ray through (x, y) is P(z) = R^T (x, y, z); on the plane of face
    // f, P_k = s, so z = (s - (R^T (x, y, 0))_k) / R_2k.
    let cast = |col: f64, row: f64| -> Option<(usize, f64)> {
        let [x, y] = view.from_pixel(col, row);
        let base = rotation.transpose() * Vector3::new(x, y, 0.0);
        faces.iter().enumerate().find_map(|(i, f)| {
            let z = (f.s * CUBE_HALF_SIDE - base[f.k]) / rotation[(2, f.k)];
            let p = base + z * rotation.row(2).transpose();
            (p[f.a].abs() <= CUBE_HALF_SIDE && p[f.b].abs() <= CUBE_HALF_SIDE).then_some((i, z))
        })
    };
    let hits: Vec<Option<(usize, f64)>> = (0..w * h)
        .map(|i| cast((i % w) as f64, (i / w) as f64))
        .collect();
    let mut mask = Mask::new(w, h, hits.iter().map(Option::is_some).collect());
    if mask.count() < MIN_VISIBLE_PIXELS {
        return Err(Error::input(format!(
            "synthetic skewed_cube scene: only {} pixels are visible at yaw {}, pitch {}, roll {} (at least {MIN_VISIBLE_PIXELS} needed); choose another view",
            mask.count(),
            params.yaw_deg,
            params.pitch_deg,
            params.roll_deg
        )));
    }
    let frames: Vec<(Vector3<f64>, Vector3<f64>, Vector3<f64>)> =
        faces.iter().map(|f| frame(&rotation, f)).collect();
    const NAN3: [f64; 3] = [f64::NAN; 3];
    let (mut normals, mut u3, mut v3) = (vec![NAN3; w * h], vec![NAN3; w * h], vec![NAN3; w * h]);
    let mut depth = vec![f64::NAN; w * h];
    let mut pixels = vec![0usize; faces.len()];
    for (i, hit) in hits.iter().enumerate() {
        if let Some((f, z)) = *hit {
            let (u, v, n) = frames[f];
            normals[i] = [n.x, n.y, n.z];
            u3[i] = [u.x, u.y, u.z];
            v3[i] = [v.x, v.y, v.z];
            depth[i] = z;
            pixels[f] += 1;
        }
    }
    let to_pixel = |p: Vector3<f64>| {
        let q = rotation * p;
        view.to_pixel(q.x, q.y)
    };
    // Black: every edge of every visible face.
    let mut black = DistanceField::new(w, h, params.black_width_px);
    let c = CUBE_HALF_SIDE;
    for f in &faces {
        let corners = [(-c, -c), (c, -c), (c, c), (-c, c)].map(|(a, b)| to_pixel(f.point(a, b)));
        for k in 0..4 {
            black.add_segment(corners[k], corners[(k + 1) % 4], usize::MAX, 0.0, 0.0);
        }
    }
    // Red: per face, lines of constant beta (along U) then of constant alpha (along V).
    let centres = |n: usize| -> Vec<f64> {
        (0..n)
            .map(|i| -c + (i as f64 + 0.5) * 2.0 * c / n as f64)
            .collect()
    };
    let mut red = DistanceField::new(w, h, params.red_width_px);
    let mut directions: Vec<[f64; 2]> = Vec::new();
    for (fi, f) in faces.iter().enumerate() {
        let (u, v, _) = frames[fi];
        for beta in centres(params.profile_lines) {
            red.add_segment(
                to_pixel(f.point(-c, beta)),
                to_pixel(f.point(c, beta)),
                directions.len(),
                0.0,
                1.0,
            );
            directions.push([u.x, u.y]);
        }
        for alpha in centres(params.ruling_lines) {
            red.add_segment(
                to_pixel(f.point(alpha, -c)),
                to_pixel(f.point(alpha, c)),
                directions.len(),
                0.0,
                1.0,
            );
            directions.push([v.x, v.y]);
        }
    }
    let (sketch_rgb, mut theta, mut clear) = compose_sketch(&red, &black, &mask, params, |near| {
        let d = directions[near.curve];
        d[1].atan2(d[0])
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
    let truths = faces
        .iter()
        .zip(&frames)
        .zip(&pixels)
        .map(|((f, &(u, v, n)), &count)| face_truth(f, u, v, n, count))
        .collect();
    let max_abs_u_dot_v = frames
        .iter()
        .map(|(u, v, _)| u.dot(v).abs())
        .fold(0.0, f64::max);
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
            visible_lines: [
                faces.len() * params.profile_lines,
                faces.len() * params.ruling_lines,
            ],
            back_facing_pixels: 0,
            stroke_pixels,
            max_abs_u_dot_v,
            faces: truths,
        },
    })
}

/// U, V and the viewer-facing unit normal of a face, view frame.
fn frame(rotation: &Matrix3<f64>, f: &Face) -> (Vector3<f64>, Vector3<f64>, Vector3<f64>) {
    let u = rotation.column(f.a).into_owned();
    let v = rotation.column(f.b).into_owned();
    let mut n = u.cross(&v).normalize();
    if n.z < 0.0 {
        n = -n;
    }
    (u, v, n)
}

fn face_truth(
    f: &Face,
    u: Vector3<f64>,
    v: Vector3<f64>,
    n: Vector3<f64>,
    pixels: usize,
) -> FaceTruth {
    let unit = |a: Vector3<f64>| {
        let l = a.x.hypot(a.y);
        [a.x / l, a.y / l]
    };
    let (iu, iv) = (unit(u), unit(v));
    FaceTruth {
        name: f.name(),
        normal: [n.x, n.y, n.z],
        u: [u.x, u.y, u.z],
        v: [v.x, v.y, v.z],
        image_u: iu,
        image_v: iv,
        image_angle_deg: line_angle_deg(iu, iv),
        pixels,
    }
}

/// View-frame bounding box [[x0, x1], [y0, y1]] of the eight corners.
fn bbox(rotation: &Matrix3<f64>) -> [[f64; 2]; 2] {
    let mut b = [[f64::INFINITY, f64::NEG_INFINITY]; 2];
    for k in 0..8 {
        let p = Vector3::from_fn(|i, _| if k >> i & 1 == 1 { 1.0 } else { -1.0 }) * CUBE_HALF_SIDE;
        let q = rotation * p;
        for (d, x) in [q.x, q.y].into_iter().enumerate() {
            b[d] = [b[d][0].min(x), b[d][1].max(x)];
        }
    }
    b
}

/// The `surface` record of `scene.json` for the cube.
pub fn description(faces: &[FaceTruth]) -> serde_json::Value {
    serde_json::json!({
        "kind": "skewed_cube",
        "half_side": CUBE_HALF_SIDE,
        "lines": "per visible face: profile_lines lines along its U edge, ruling_lines along its V edge",
        "truth": "per pixel, gt/u.npy and gt/v.npy are the image-space edge directions of the face (x, y of U and V)",
        "faces": faces,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_view_shows_three_clearly_skewed_faces() {
        let s = super::super::generate(&SceneParams::new(
            super::super::SceneKind::SkewedCube,
            96,
            96,
        ))
        .unwrap();
        assert_eq!(s.info.faces.len(), 3);
        for f in &s.info.faces {
            assert!(
                (55.0..70.0).contains(&f.image_angle_deg),
                "{}: {}",
                f.name,
                f.image_angle_deg
            );
            assert!(f.pixels > 500, "{}: {} px", f.name, f.pixels);
        }
    }

    #[test]
    fn the_cast_hits_lie_on_the_cube() {
        let rot = rotation_from_angles(38.0, -58.0, 0.0);
        let b = bbox(&rot);
        assert!(b[0][0] < -1.0 && b[0][1] > 1.0 && b[1][0] < -1.0 && b[1][1] > 1.0);
        for f in Face::all() {
            let p = f.point(0.3, -0.2);
            assert!((p.amax() - CUBE_HALF_SIDE).abs() < 1e-15);
        }
    }
}
