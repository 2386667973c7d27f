//! The extrusion surfaces and exact ray casting against them.
//!
//! Both are `P(a, t) = (p_x(a), t, p_z(a))` in object coordinates: a planar profile curve in
//! the object xz plane (parameter `a`), extruded along the object y axis (parameter `t`).
//! The profile curves (constant `t`) and the rulings (constant `a`) are the lines of
//! curvature, so the unit profile tangent `U` and the extrusion direction `V` are the
//! principal directions, and they are orthogonal.

use super::roots;
use nalgebra::{Matrix3, Vector3};
use std::f64::consts::{PI, TAU};

/// Cylinder radius of the reference scene.
pub const CYLINDER_RADIUS: f64 = 1.0;
/// Extrusion extent of the reference cylinder (an open tube).
pub const CYLINDER_T_RANGE: [f64; 2] = [-1.4, 1.4];
/// Angle of the first cylinder ruling, as in the reference scene: keeps the rulings off the
/// silhouettes of the default view (at about 0.34 and 3.48 rad).
pub const CYLINDER_RULING_PHASE: f64 = PI / 8.0;
/// Wave amplitude of the reference scene.
pub const WAVE_AMPLITUDE: f64 = 0.28;
/// Wave wavelength of the reference scene.
pub const WAVE_WAVELENGTH: f64 = 2.0;
/// Profile extent (object x) of the reference wave.
pub const WAVE_X_RANGE: [f64; 2] = [-1.6, 1.6];
/// Extrusion extent of the reference wave.
pub const WAVE_T_RANGE: [f64; 2] = [-1.2, 1.2];
/// Apex height of the reference arch.
pub const ARCH_HEIGHT: f64 = 0.9;
/// Half the span of the reference arch: its feet are at object x = +-half width. The
/// profile slope at the feet is `2 h / a` = 1.5 (56 deg), so the sides are steep but not
/// vertical.
pub const ARCH_HALF_WIDTH: f64 = 1.2;
/// Extrusion extent of the reference arch.
pub const ARCH_T_RANGE: [f64; 2] = [-1.2, 1.2];

/// Profile samples used for the view-plane bounding box. Extremes of a linear function over
/// an extrusion lie on the end profiles, so sampling those is enough; the error is of order
/// `(pi / BBOX_SAMPLES)^2`, far below a pixel.
const BBOX_SAMPLES: usize = 4096;
/// Below this the quadratic of the cylinder ray has no usable leading coefficient (view
/// along the axis: the tube has no front-facing area).
const DEGENERATE: f64 = 1e-14;

/// Unit extrusion direction in object coordinates.
pub fn extrusion_axis() -> Vector3<f64> {
    Vector3::new(0.0, 1.0, 0.0)
}

/// One of the scene surfaces with its parameter domain.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Surface {
    /// Open tube `(r cos a, t, r sin a)`, `a` in [0, 2 pi); only its outside is drawn.
    Cylinder { radius: f64, t_range: [f64; 2] },
    /// Sheet `(a, t, A sin(2 pi a / wavelength))`, seen from either side.
    Wave {
        amplitude: f64,
        wavelength: f64,
        x_range: [f64; 2],
        t_range: [f64; 2],
    },
    /// Parabolic arch `(a, t, h (1 - (a / w)^2))`, `a` in [-w, w] (w the half width), seen
    /// from either side. The profile is a parabola, whose curvature `2 h / w^2 /
    /// (1 + p'^2)^(3/2)` never vanishes, so the arch bends one way everywhere (a barrel
    /// vault); as for every extrusion its lines of curvature are the profile curves and
    /// the rulings.
    Arch {
        height: f64,
        half_width: f64,
        t_range: [f64; 2],
    },
}

/// A line of curvature: a profile curve (constant `t`, runs over `a`) or a ruling
/// (constant `a`, runs over `t`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Curve {
    Profile { t: f64 },
    Ruling { a: f64 },
}

/// The visible-or-not surface point nearest the viewer along a view ray.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    /// View-frame z of the hit (larger is nearer the viewer).
    pub depth: f64,
    /// Profile parameter.
    pub a: f64,
    /// Extrusion parameter.
    pub t: f64,
    /// False only for the inside of a one-sided surface (the inside of the tube).
    pub front_facing: bool,
}

/// Cell-centred samples of `[lo, hi]`: `lo + (i + 1/2) (hi - lo) / n`.
fn cell_centres(range: [f64; 2], n: usize) -> Vec<f64> {
    (0..n)
        .map(|i| range[0] + (i as f64 + 0.5) * (range[1] - range[0]) / n as f64)
        .collect()
}

impl Surface {
    /// The reference surface of a scene kind; `None` for the cube, which is no extrusion
    /// ([`super::cube`]).
    pub fn reference(kind: super::SceneKind) -> Option<Surface> {
        Some(match kind {
            super::SceneKind::SkewedCube => return None,
            super::SceneKind::Cylinder => Surface::Cylinder {
                radius: CYLINDER_RADIUS,
                t_range: CYLINDER_T_RANGE,
            },
            super::SceneKind::Wave => Surface::Wave {
                amplitude: WAVE_AMPLITUDE,
                wavelength: WAVE_WAVELENGTH,
                x_range: WAVE_X_RANGE,
                t_range: WAVE_T_RANGE,
            },
            super::SceneKind::Arch => Surface::Arch {
                height: ARCH_HEIGHT,
                half_width: ARCH_HALF_WIDTH,
                t_range: ARCH_T_RANGE,
            },
        })
    }

    /// Range of the profile parameter `a`.
    pub fn profile_range(&self) -> [f64; 2] {
        match *self {
            Surface::Cylinder { .. } => [0.0, TAU],
            Surface::Wave { x_range, .. } => x_range,
            Surface::Arch { half_width, .. } => [-half_width, half_width],
        }
    }

    /// Range of the extrusion parameter `t`.
    pub fn extrusion_range(&self) -> [f64; 2] {
        match *self {
            Surface::Cylinder { t_range, .. }
            | Surface::Wave { t_range, .. }
            | Surface::Arch { t_range, .. } => t_range,
        }
    }

    /// Whether the profile is a closed curve (then it has no end rulings).
    pub fn profile_is_closed(&self) -> bool {
        matches!(self, Surface::Cylinder { .. })
    }

    /// Whether both sides of the surface are drawn; a one-sided surface (the tube) drops
    /// pixels that see its inside.
    pub fn two_sided(&self) -> bool {
        matches!(self, Surface::Wave { .. } | Surface::Arch { .. })
    }

    /// Profile point `(p_x(a), p_z(a))` and its derivative with respect to `a`.
    fn profile(&self, a: f64) -> ([f64; 2], [f64; 2]) {
        match *self {
            Surface::Cylinder { radius, .. } => {
                let (s, c) = a.sin_cos();
                ([radius * c, radius * s], [-radius * s, radius * c])
            }
            Surface::Wave {
                amplitude,
                wavelength,
                ..
            } => {
                let k = TAU / wavelength;
                let (s, c) = (k * a).sin_cos();
                ([a, amplitude * s], [1.0, amplitude * k * c])
            }
            Surface::Arch {
                height, half_width, ..
            } => {
                let k = height / (half_width * half_width);
                ([a, height - k * a * a], [1.0, -2.0 * k * a])
            }
        }
    }

    /// Surface point in object coordinates.
    pub fn point(&self, a: f64, t: f64) -> Vector3<f64> {
        let (p, _) = self.profile(a);
        Vector3::new(p[0], t, p[1])
    }

    /// Sign that orients the profile tangent so that `U x V` is the outer normal: the
    /// cylinder's profile runs counter-clockwise in `a`, so its `U` runs against `a` (as in
    /// the reference scenes); the wave's and the arch's `U` run with `a`, and `U x V`
    /// points up (+z; for the arch, out of its convex side).
    fn tangent_sign(&self) -> f64 {
        match self {
            Surface::Cylinder { .. } => -1.0,
            Surface::Wave { .. } | Surface::Arch { .. } => 1.0,
        }
    }

    /// Unit principal directions `(U, V)` at profile parameter `a` in object coordinates:
    /// `U` the profile tangent, `V` the extrusion axis, oriented so that `U x V` is the
    /// outer normal.
    pub fn frame(&self, a: f64) -> (Vector3<f64>, Vector3<f64>) {
        let (_, d) = self.profile(a);
        let u = self.tangent_sign() * Vector3::new(d[0], 0.0, d[1]).normalize();
        (u, extrusion_axis())
    }

    /// Normal on the drawn ("outer") side in object coordinates, used to tell the inside of
    /// a one-sided surface; for the cylinder it points away from the axis.
    fn outward_normal(&self, a: f64) -> Vector3<f64> {
        let (u, v) = self.frame(a);
        u.cross(&v)
    }

    /// The `n` profile curves drawn as strokes: cell-centred in `t`.
    pub fn profile_lines(&self, n: usize) -> Vec<Curve> {
        cell_centres(self.extrusion_range(), n)
            .into_iter()
            .map(|t| Curve::Profile { t })
            .collect()
    }

    /// The `n` rulings drawn as strokes: cell-centred in `a` (the closed cylinder profile is
    /// shifted by [`CYLINDER_RULING_PHASE`]).
    pub fn ruling_lines(&self, n: usize) -> Vec<Curve> {
        let params = match *self {
            Surface::Cylinder { .. } => (0..n)
                .map(|i| (CYLINDER_RULING_PHASE + TAU * i as f64 / n as f64).rem_euclid(TAU))
                .collect(),
            Surface::Wave { .. } | Surface::Arch { .. } => cell_centres(self.profile_range(), n),
        };
        params.into_iter().map(|a| Curve::Ruling { a }).collect()
    }

    /// The boundary curves of the parameter domain (the rims).
    pub fn rims(&self) -> Vec<Curve> {
        let [t0, t1] = self.extrusion_range();
        let mut rims = vec![Curve::Profile { t: t0 }, Curve::Profile { t: t1 }];
        if !self.profile_is_closed() {
            let [a0, a1] = self.profile_range();
            rims.push(Curve::Ruling { a: a0 });
            rims.push(Curve::Ruling { a: a1 });
        }
        rims
    }

    /// Bounding box `[[x_min, x_max], [y_min, y_max]]` of the whole surface (both sides,
    /// hidden parts included) projected on the view plane.
    pub fn view_bbox(&self, rotation: &Matrix3<f64>) -> [[f64; 2]; 2] {
        let [a0, a1] = self.profile_range();
        let n = BBOX_SAMPLES;
        let mut bbox = [[f64::INFINITY, f64::NEG_INFINITY]; 2];
        for t in self.extrusion_range() {
            for i in 0..=n {
                let a = a0 + (a1 - a0) * i as f64 / n as f64;
                let q = rotation * self.point(a, t);
                for k in 0..2 {
                    bbox[k][0] = bbox[k][0].min(q[k]);
                    bbox[k][1] = bbox[k][1].max(q[k]);
                }
            }
        }
        bbox
    }

    /// Casts the view ray through the view-plane point (x, y) (travelling away from the
    /// viewer) and returns the surface hit nearest the viewer, either side.
    pub fn cast(&self, rotation: &Matrix3<f64>, x: f64, y: f64) -> Option<Hit> {
        // Object point at view depth z: P(z) = base + z * dir, with dir = R^T e_z.
        let base = rotation.transpose() * Vector3::new(x, y, 0.0);
        let dir = rotation.transpose() * Vector3::z();
        let (depth, a, t) = match *self {
            Surface::Cylinder { radius, t_range } => cast_cylinder(radius, t_range, &base, &dir)?,
            Surface::Wave {
                amplitude,
                wavelength,
                x_range,
                t_range,
            } => cast_wave(amplitude, wavelength, x_range, t_range, &base, &dir)?,
            Surface::Arch {
                height,
                half_width,
                t_range,
            } => cast_arch(height, half_width, t_range, &base, &dir)?,
        };
        let front_facing = self.two_sided() || (rotation * self.outward_normal(a)).z > 0.0;
        Some(Hit {
            depth,
            a,
            t,
            front_facing,
        })
    }
}

/// Nearest hit of `P(z) = base + z dir` on the tube `x^2 + z^2 = r^2`, `y` in `t_range`:
/// the larger root of the quadratic in `z` whose point lies on the tube's extent.
fn cast_cylinder(
    radius: f64,
    t_range: [f64; 2],
    base: &Vector3<f64>,
    dir: &Vector3<f64>,
) -> Option<(f64, f64, f64)> {
    let qa = dir.x * dir.x + dir.z * dir.z;
    if qa < DEGENERATE {
        return None;
    }
    let qb = 2.0 * (base.x * dir.x + base.z * dir.z);
    let qc = base.x * base.x + base.z * base.z - radius * radius;
    let disc = qb * qb - 4.0 * qa * qc;
    if disc < 0.0 {
        return None;
    }
    // Numerically stable roots.
    let q = -0.5 * (qb + qb.signum() * disc.sqrt());
    let (r1, r2) = if q != 0.0 {
        (q / qa, qc / q)
    } else {
        (0.0, 0.0)
    };
    let (near, far) = if r1 >= r2 { (r1, r2) } else { (r2, r1) };
    for z in [near, far] {
        let p = base + z * dir;
        if p.y >= t_range[0] && p.y <= t_range[1] {
            return Some((z, p.z.atan2(p.x).rem_euclid(TAU), p.y));
        }
    }
    None
}

/// Nearest hit of `P(z) = base + z dir` on the arch `z_obj = h - k x_obj^2`
/// (`k = h / w^2`), `x_obj` in [-w, w], `y_obj` in `t_range`. Substituting the ray gives
/// the quadratic
///
/// `k dir_x^2 z^2 + (2 k base_x dir_x + dir_z) z + (k base_x^2 + base_z - h) = 0`,
///
/// and the hit is its larger root (nearer the viewer) whose point lies on the patch. When
/// the ray has no object-x component (`dir_x = 0`) the equation is linear: the stable root formula then gives the single root as `qc / q` and an infinite
/// `q / qa`, which is rejected.
fn cast_arch(
    height: f64,
    half_width: f64,
    t_range: [f64; 2],
    base: &Vector3<f64>,
    dir: &Vector3<f64>,
) -> Option<(f64, f64, f64)> {
    let k = height / (half_width * half_width);
    let qa = k * dir.x * dir.x;
    let qb = 2.0 * k * base.x * dir.x + dir.z;
    let qc = k * base.x * base.x + base.z - height;
    let disc = qb * qb - 4.0 * qa * qc;
    if disc < 0.0 {
        return None;
    }
    let q = -0.5 * (qb + qb.signum() * disc.sqrt());
    // q = 0 needs qb = 0 and qa qc = 0: a double root at z = 0 when qa != 0, no equation
    // at all when the ray runs along the extrusion axis (qa = qb = 0).
    let (r1, r2) = if q != 0.0 {
        (q / qa, qc / q)
    } else if qa != 0.0 {
        (0.0, 0.0)
    } else {
        return None;
    };
    let (near, far) = if r1 >= r2 { (r1, r2) } else { (r2, r1) };
    for z in [near, far] {
        if !z.is_finite() {
            continue;
        }
        let p = base + z * dir;
        if p.x >= -half_width && p.x <= half_width && p.y >= t_range[0] && p.y <= t_range[1] {
            return Some((z, p.x, p.y));
        }
    }
    None
}

/// Interval of `z` where `lo <= base_k + z dir_k <= hi`; `None` when empty.
fn slab(base_k: f64, dir_k: f64, lo: f64, hi: f64) -> Option<[f64; 2]> {
    if dir_k == 0.0 {
        return (base_k >= lo && base_k <= hi).then_some([f64::NEG_INFINITY, f64::INFINITY]);
    }
    let z0 = (lo - base_k) / dir_k;
    let z1 = (hi - base_k) / dir_k;
    Some([z0.min(z1), z0.max(z1)])
}

/// Nearest hit of `P(z) = base + z dir` on the height field `z_obj = A sin(k x_obj)` over
/// its domain: clip the ray to the domain slabs, then find the first root of
/// `h(z) = P_z - A sin(k P_x)` going away from the viewer.
fn cast_wave(
    amplitude: f64,
    wavelength: f64,
    x_range: [f64; 2],
    t_range: [f64; 2],
    base: &Vector3<f64>,
    dir: &Vector3<f64>,
) -> Option<(f64, f64, f64)> {
    let k = TAU / wavelength;
    let mut interval = [f64::NEG_INFINITY, f64::INFINITY];
    let slabs = [
        slab(base.x, dir.x, x_range[0], x_range[1])?,
        slab(base.y, dir.y, t_range[0], t_range[1])?,
        slab(base.z, dir.z, -amplitude, amplitude)?,
    ];
    for s in slabs {
        interval = [interval[0].max(s[0]), interval[1].min(s[1])];
    }
    if interval[0] > interval[1] || !interval[0].is_finite() || !interval[1].is_finite() {
        return None;
    }
    let z_near = interval[1];
    // h(s) at z = z_near - s, and dh/ds.
    let h = |s: f64| {
        let z = z_near - s;
        let (sin, cos) = (k * (base.x + z * dir.x)).sin_cos();
        (
            (base.z + z * dir.z) - amplitude * sin,
            -dir.z + amplitude * k * cos * dir.x,
        )
    };
    let bound_dh = dir.z.abs() + amplitude * k * dir.x.abs();
    let bound_d2h = amplitude * k * k * dir.x * dir.x;
    let s = roots::first_root(h, 0.0, interval[1] - interval[0], bound_dh, bound_d2h)?;
    let z = z_near - s;
    let p = base + z * dir;
    Some((z, p.x, p.y))
}

impl Curve {
    /// Parameter range of the curve on `surface`.
    pub fn range(&self, surface: &Surface) -> [f64; 2] {
        match self {
            Curve::Profile { .. } => surface.profile_range(),
            Curve::Ruling { .. } => surface.extrusion_range(),
        }
    }

    /// Surface parameters `(a, t)` at curve parameter `p`.
    pub fn params(&self, p: f64) -> (f64, f64) {
        match *self {
            Curve::Profile { t } => (p, t),
            Curve::Ruling { a } => (a, p),
        }
    }

    /// Object point at curve parameter `p`.
    pub fn point(&self, surface: &Surface, p: f64) -> Vector3<f64> {
        let (a, t) = self.params(p);
        surface.point(a, t)
    }

    /// Unit tangent (object frame) at curve parameter `p`: `U` on a profile, `V` on a ruling.
    pub fn tangent(&self, surface: &Surface, p: f64) -> Vector3<f64> {
        let (a, _) = self.params(p);
        let (u, v) = surface.frame(a);
        match self {
            Curve::Profile { .. } => u,
            Curve::Ruling { .. } => v,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::view::rotation_from_angles;
    use crate::synth::SceneKind;

    fn surfaces() -> [Surface; 3] {
        SceneKind::EXTRUSIONS.map(|k| Surface::reference(k).expect("an extrusion"))
    }

    #[test]
    fn frame_is_the_finite_difference_tangent_and_orthonormal() {
        const H: f64 = 1e-6;
        for s in surfaces() {
            for a in [0.3, 1.1, 2.5, -0.7] {
                let (u, v) = s.frame(a);
                let fd = (s.point(a + H, 0.2) - s.point(a - H, 0.2)).normalize();
                assert!((u.dot(&fd).abs() - 1.0).abs() < 1e-9, "{s:?}");
                assert!(u.dot(&v).abs() < 1e-15 && (u.norm() - 1.0).abs() < 1e-15);
            }
        }
        // The cylinder's outer normal points away from the axis.
        let c = Surface::reference(SceneKind::Cylinder).expect("an extrusion");
        let n = c.outward_normal(0.4);
        assert!((n - Vector3::new(0.4f64.cos(), 0.0, 0.4f64.sin())).norm() < 1e-15);
    }

    #[test]
    fn hits_lie_on_the_surface_under_the_ray() {
        let rot = rotation_from_angles(30.0, -35.0, 0.0);
        for s in surfaces() {
            let mut hits = 0;
            for i in 0..41 {
                for j in 0..41 {
                    let (x, y) = (-2.0 + 0.1 * i as f64, -2.0 + 0.1 * j as f64);
                    let Some(h) = s.cast(&rot, x, y) else {
                        continue;
                    };
                    let q = rot * s.point(h.a, h.t);
                    assert!(
                        (q - Vector3::new(x, y, h.depth)).norm() < 1e-9,
                        "{s:?} at {x}, {y}"
                    );
                    hits += 1;
                }
            }
            assert!(hits > 200, "{s:?}: {hits} hits");
        }
    }
}
