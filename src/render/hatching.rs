//! Hatching pictures of a 2D cross field (the paper's Fig. 1b, Fig. 4c): short streamlines
//! traced through the cross, in two colors (one per line family), over a faded copy of the
//! sketch, with optional singularity marks.
//!
//! # Coordinates
//!
//! The field is given per pixel (`row * width + col`) as two vectors `u`, `v` with x to the
//! right and y **up** (the crate's convention); NaN (or a zero vector) marks a pixel outside
//! the mask. Streamlines, seeds and singularity marks live in *image* coordinates
//! `[x, y] = [col, row]` (floats, y down), and the centre of pixel `(col, row)` is the point
//! `(col, row)`: a point belongs to the pixel it rounds to.
//!
//! # The cross is unsigned and unordered
//!
//! At each pixel the field offers the four directions {u, -u, v, -v}. A streamline keeps a
//! heading and, at each sample, takes among those four the one closest to its heading. This
//! is what lets a line that follows `u` on one side of a permutation (a transition p_ij that
//! swaps u and v, as around a singularity) continue along `v` on the other side without a
//! jump. Bilinear sampling applies the same rule at each of the four pixels around the
//! sample before averaging, so the average never mixes opposite or crossing directions.
//!
//! # Algorithm
//!
//! 1. Seeds: one per cell of a regular grid of [`HatchingStyle::spacing`] pixels and per
//!    family, jittered inside its cell by a fixed-seed hash (deterministic, no lattice look).
//!    The jitter is mostly *along* the family's direction at the cell and small across it,
//!    so parallel strokes stay evenly spaced while their ends do not line up. A seed whose
//!    pixel is outside the mask is dropped.
//! 2. From each seed, trace half of [`HatchingStyle::length`] forward and half backward,
//!    with midpoint (RK2) steps of [`STEP`] pixels. A line stops at the image or mask border,
//!    at a NaN, or when the chosen direction turns by more than [`MAX_TURN_DEG`] degrees in
//!    one step (near a singularity, where the cross rotates too fast to follow).
//! 3. Even spacing (after Jobard and Lefer's evenly spaced streamlines): a seed closer than
//!    [`SEED_SEPARATION`] x spacing to an accepted stroke *parallel* to it (tangents within
//!    [`PARALLEL_DEG`], either sign, so the test ignores the u/v labels) is dropped, and a
//!    stroke stops before coming closer than [`STOP_SEPARATION`] x spacing to one. Without
//!    this, strokes 1.5-2 x spacing long seeded one per cell overlap their neighbours along
//!    the line and read as doubled, slightly offset lines; with it, each line of the picture
//!    is a row of dashes with small gaps, and lines that converge (toward a singularity, or
//!    radial lines toward a centre) end instead of crowding.
//! 4. Rasterize each polyline as an anti-aliased line of [`HatchingStyle::width`] pixels
//!    (coverage from the exact distance of the pixel centre to the segments, slightly
//!    tapered at the ends), composited with `max` per pixel so that overlapping segments of
//!    one line do not darken their joints. Ink is laid only on mask pixels.
//! 5. Singularity marks: a filled disc with a white outline, red for a positive index
//!    (+1/4), blue for a negative one (-1/4), gray for zero.
//!
//! Everything is sequential and uses no hash map, so equal inputs give equal bytes.

/// Default distance between seeds, in pixels.
pub const SPACING: f64 = 11.0;
/// Integration step of the streamlines, in pixels.
pub const STEP: f64 = 0.5;
/// A streamline stops when its direction turns by more than this in one step (degrees).
pub const MAX_TURN_DEG: f64 = 45.0;
/// Radius of a singularity disc, in pixels (its white outline comes on top of it).
pub const SINGULARITY_RADIUS: f64 = 4.0;
/// Width of the white outline of a singularity disc, in pixels.
pub const SINGULARITY_OUTLINE: f64 = 1.5;
/// A seed closer than this to a parallel stroke already drawn is dropped (fraction of the
/// spacing).
pub const SEED_SEPARATION: f64 = 0.45;
/// A stroke stops before coming closer than this to a parallel stroke already drawn
/// (fraction of the spacing; at most [`SEED_SEPARATION`]).
pub const STOP_SEPARATION: f64 = 0.3;
/// Two tangents within this angle (degrees, either sign) count as parallel for the
/// separation tests.
pub const PARALLEL_DEG: f64 = 30.0;
/// Fixed seed of the jitter hash.
const JITTER_SEED: u64 = 0x0005_eedb_e0df_1e1d;
/// Jitter of a seed along its family's direction, as a fraction of the spacing (±).
const JITTER_ALONG: f64 = 0.5;
/// Jitter of a seed across its family's direction, as a fraction of the spacing (±).
const JITTER_ACROSS: f64 = 0.08;
/// Length over which a stroke tapers at each end, in pixels.
const TAPER: f64 = 3.0;
/// Width of a stroke at its very end, as a fraction of its full width.
const TAPER_MIN: f64 = 0.4;

/// How hatching is drawn.
#[derive(Clone, Debug, PartialEq)]
pub struct HatchingStyle {
    /// Distance between seeds (and so between parallel strokes), in pixels.
    pub spacing: f64,
    /// Total length of one stroke (half traced each way from its seed), in pixels.
    pub length: f64,
    /// Line width, in pixels.
    pub width: f64,
    /// Ink of the strokes seeded along `u` (index 0) and along `v` (index 1). A stroke keeps
    /// the color of its seed's label, so the colors swap across a permutation of the cross
    /// (around a +-1/4 singularity no consistent two-coloring exists: the labels must swap
    /// along some cut). For the paper's look, give both the same dark gray.
    pub colors: [[u8; 3]; 2],
}

impl Default for HatchingStyle {
    /// Spacing [`SPACING`] (11 px), strokes 1.8 x spacing long, 1.15 px wide, dark blue for
    /// the `u` family and dark red for the `v` family.
    fn default() -> Self {
        HatchingStyle {
            spacing: SPACING,
            length: 1.8 * SPACING,
            width: 1.15,
            colors: [[25, 55, 150], [165, 30, 30]],
        }
    }
}

/// A singularity to mark: `x` = col, `y` = row (image coordinates, floats), `index` its
/// index (+1/4 or -1/4 for a cross field).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SingularityMark {
    pub x: f64,
    pub y: f64,
    pub index: f64,
}

/// One traced streamline: `family` 0 was seeded along `u`, 1 along `v` (it may continue
/// along the other vector past a permutation); `points` in image coordinates `[col, row]`,
/// [`STEP`] pixels apart, in order along the line.
#[derive(Clone, Debug, PartialEq)]
pub struct Stroke {
    pub family: usize,
    pub points: Vec<[f64; 2]>,
}

/// The cross field in image coordinates: unit directions (x right, y down) per pixel, or
/// `None` outside the mask.
struct Field<'a> {
    width: usize,
    height: usize,
    u: &'a [[f32; 2]],
    v: &'a [[f32; 2]],
}

/// A field vector (x right, y up) as a unit image direction (x right, y down).
fn image_dir(f: [f32; 2]) -> Option<[f64; 2]> {
    let (x, y) = (f[0] as f64, -(f[1] as f64));
    let n = (x * x + y * y).sqrt();
    if n.is_finite() && n > 1e-12 {
        Some([x / n, y / n])
    } else {
        None
    }
}

fn dot(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}

impl Field<'_> {
    /// The two unit image directions at pixel `i`, or `None` outside the mask.
    fn cross(&self, i: usize) -> Option<[[f64; 2]; 2]> {
        Some([image_dir(self.u[i])?, image_dir(self.v[i])?])
    }

    /// The pixel a point rounds to, if it is in the image.
    fn pixel(&self, p: [f64; 2]) -> Option<usize> {
        let (c, r) = (p[0].round(), p[1].round());
        if c >= 0.0 && r >= 0.0 && (c as usize) < self.width && (r as usize) < self.height {
            Some(r as usize * self.width + c as usize)
        } else {
            None
        }
    }

    fn inside(&self, p: [f64; 2]) -> bool {
        self.pixel(p).is_some_and(|i| self.cross(i).is_some())
    }

    /// Among {u, -u, v, -v} at pixel `i`, the direction closest to `heading`.
    fn aligned(&self, i: usize, heading: [f64; 2]) -> Option<[f64; 2]> {
        let [a, b] = self.cross(i)?;
        let mut best = a;
        let mut best_dot = f64::NEG_INFINITY;
        for d in [a, [-a[0], -a[1]], b, [-b[0], -b[1]]] {
            let s = dot(d, heading);
            if s > best_dot {
                best_dot = s;
                best = d;
            }
        }
        Some(best)
    }

    /// The cross direction at point `p` closest to `heading`: bilinear over the (up to four)
    /// mask pixels around `p`, each first aligned with `heading`. `None` when `p` is outside
    /// the mask or the neighbours cancel out.
    fn sample(&self, p: [f64; 2], heading: [f64; 2]) -> Option<[f64; 2]> {
        if !self.inside(p) {
            return None;
        }
        let (x0, y0) = (p[0].floor(), p[1].floor());
        let (tx, ty) = (p[0] - x0, p[1] - y0);
        let mut sum = [0.0, 0.0];
        for (dc, dr, w) in [
            (0.0, 0.0, (1.0 - tx) * (1.0 - ty)),
            (1.0, 0.0, tx * (1.0 - ty)),
            (0.0, 1.0, (1.0 - tx) * ty),
            (1.0, 1.0, tx * ty),
        ] {
            let (c, r) = (x0 + dc, y0 + dr);
            if w <= 0.0 || c < 0.0 || r < 0.0 {
                continue;
            }
            let (c, r) = (c as usize, r as usize);
            if c >= self.width || r >= self.height {
                continue;
            }
            if let Some(d) = self.aligned(r * self.width + c, heading) {
                sum[0] += w * d[0];
                sum[1] += w * d[1];
            }
        }
        let n = (sum[0] * sum[0] + sum[1] * sum[1]).sqrt();
        if n > 1e-9 {
            Some([sum[0] / n, sum[1] / n])
        } else {
            None
        }
    }

    /// Traces from `start` with initial `heading` for at most `length` pixels, stopping
    /// before a point that `blocked` rejects; returns the points after `start` with their
    /// unit tangents (the direction of the step that reached them).
    fn trace(
        &self,
        start: [f64; 2],
        heading: [f64; 2],
        length: f64,
        blocked: impl Fn([f64; 2], [f64; 2]) -> bool,
    ) -> Vec<([f64; 2], [f64; 2])> {
        let cos_max = MAX_TURN_DEG.to_radians().cos();
        let steps = (length / STEP + 1e-9).floor() as usize;
        let mut out = Vec::with_capacity(steps);
        let (mut p, mut h) = (start, heading);
        for _ in 0..steps {
            let Some(d1) = self.sample(p, h) else { break };
            if dot(d1, h) < cos_max {
                break;
            }
            let mid = [p[0] + 0.5 * STEP * d1[0], p[1] + 0.5 * STEP * d1[1]];
            let Some(d2) = self.sample(mid, d1) else {
                break;
            };
            if dot(d2, h) < cos_max {
                break;
            }
            let next = [p[0] + STEP * d2[0], p[1] + STEP * d2[1]];
            if !self.inside(next) || blocked(next, d2) {
                break;
            }
            out.push((next, d2));
            p = next;
            h = d2;
        }
        out
    }
}

/// The points of the strokes accepted so far, with their tangents, bucketed on a grid, to
/// keep parallel strokes apart (after Jobard and Lefer's evenly spaced streamlines).
struct Occupancy {
    cell: f64,
    nx: usize,
    ny: usize,
    buckets: Vec<Vec<([f64; 2], [f64; 2])>>,
}

impl Occupancy {
    fn new(width: usize, height: usize, cell: f64) -> Self {
        let nx = (width as f64 / cell).ceil() as usize + 1;
        let ny = (height as f64 / cell).ceil() as usize + 1;
        Occupancy {
            cell,
            nx,
            ny,
            buckets: vec![Vec::new(); nx * ny],
        }
    }

    fn bucket(&self, p: [f64; 2]) -> (usize, usize) {
        let bx = (p[0].max(0.0) / self.cell) as usize;
        let by = (p[1].max(0.0) / self.cell) as usize;
        (bx.min(self.nx - 1), by.min(self.ny - 1))
    }

    fn insert(&mut self, p: [f64; 2], t: [f64; 2]) {
        let (bx, by) = self.bucket(p);
        self.buckets[by * self.nx + bx].push((p, t));
    }

    /// Whether a stored point closer than `dist` (at most `cell`) has a tangent within
    /// [`PARALLEL_DEG`] of `t` (either sign: the cross is unsigned).
    fn near_parallel(&self, p: [f64; 2], t: [f64; 2], dist: f64) -> bool {
        let cos_par = PARALLEL_DEG.to_radians().cos();
        let (bx, by) = self.bucket(p);
        for y in by.saturating_sub(1)..=(by + 1).min(self.ny - 1) {
            for x in bx.saturating_sub(1)..=(bx + 1).min(self.nx - 1) {
                for &(q, tq) in &self.buckets[y * self.nx + x] {
                    let d = [p[0] - q[0], p[1] - q[1]];
                    if dot(d, d) < dist * dist && dot(t, tq).abs() > cos_par {
                        return true;
                    }
                }
            }
        }
        false
    }
}

/// A deterministic hash of a cell and a salt to [0, 1) (splitmix64 finalizer).
fn hash01(i: usize, j: usize, salt: u64) -> f64 {
    let mut z = JITTER_SEED
        ^ (i as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15)
        ^ (j as u64).wrapping_mul(0xc2b2_ae3d_27d4_eb4f)
        ^ salt.wrapping_mul(0x1656_67b1_9e37_79f9);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^= z >> 31;
    (z >> 11) as f64 / (1u64 << 53) as f64
}

fn sizes_ok(width: usize, height: usize, u: &[[f32; 2]], v: &[[f32; 2]]) -> bool {
    width
        .checked_mul(height)
        .is_some_and(|n| u.len() == n && v.len() == n)
}

/// The streamlines [`hatching`] draws, in drawing order (family 0 first, then family 1;
/// cells row by row). Strokes shorter than one pixel are dropped.
///
/// `u`, `v`: `width * height` vectors each (x right, y up; NaN outside the mask). Inputs are
/// expected validated: mismatched sizes are caught by a `debug_assert!`, and in release
/// builds give no strokes.
pub fn trace_strokes(
    width: usize,
    height: usize,
    u: &[[f32; 2]],
    v: &[[f32; 2]],
    style: &HatchingStyle,
) -> Vec<Stroke> {
    debug_assert!(
        sizes_ok(width, height, u, v),
        "hatching: field sizes do not match {width}x{height}"
    );
    if !sizes_ok(width, height, u, v)
        || style.spacing.is_nan()
        || style.spacing < 1.0
        || style.length.is_nan()
        || style.length <= 0.0
    {
        return Vec::new();
    }
    let field = Field {
        width,
        height,
        u,
        v,
    };
    let s = style.spacing;
    let (nx, ny) = (
        (width as f64 / s).ceil() as usize,
        (height as f64 / s).ceil() as usize,
    );
    let half = 0.5 * style.length;
    let mut strokes = Vec::new();
    let mut occupied = Occupancy::new(width, height, SEED_SEPARATION * s);
    for family in 0..2 {
        for j in 0..ny {
            for i in 0..nx {
                let centre = [(i as f64 + 0.5) * s, (j as f64 + 0.5) * s];
                let Some(ci) = field.pixel(centre) else {
                    continue;
                };
                // The family's direction at the cell decides what "along" means; a cell whose
                // centre is outside the mask jitters in plain x, y.
                let along = field.cross(ci).map(|c| c[family]).unwrap_or([1.0, 0.0]);
                let across = [-along[1], along[0]];
                let a = (2.0 * hash01(i, j, 2 * family as u64) - 1.0) * JITTER_ALONG * s;
                let b = (2.0 * hash01(i, j, 2 * family as u64 + 1) - 1.0) * JITTER_ACROSS * s;
                let seed = [
                    centre[0] + a * along[0] + b * across[0],
                    centre[1] + a * along[1] + b * across[1],
                ];
                let Some(si) = field.pixel(seed) else {
                    continue;
                };
                let Some(cross) = field.cross(si) else {
                    continue;
                };
                let d0 = cross[family];
                let Some(d0) = field.sample(seed, d0) else {
                    continue;
                };
                if occupied.near_parallel(seed, d0, SEED_SEPARATION * s) {
                    continue;
                }
                let stop =
                    |p: [f64; 2], t: [f64; 2]| occupied.near_parallel(p, t, STOP_SEPARATION * s);
                let fwd = field.trace(seed, d0, half, stop);
                let bwd = field.trace(seed, [-d0[0], -d0[1]], half, stop);
                if (fwd.len() + bwd.len()) as f64 * STEP < 1.0 {
                    continue;
                }
                occupied.insert(seed, d0);
                for &(p, t) in fwd.iter().chain(&bwd) {
                    occupied.insert(p, t);
                }
                let mut points: Vec<[f64; 2]> = bwd.into_iter().rev().map(|(p, _)| p).collect();
                points.push(seed);
                points.extend(fwd.into_iter().map(|(p, _)| p));
                strokes.push(Stroke { family, points });
            }
        }
    }
    strokes
}

/// Per-pixel ink: the largest coverage seen so far and the family that laid it.
struct Ink {
    width: usize,
    height: usize,
    alpha: Vec<f32>,
    family: Vec<u8>,
}

impl Ink {
    fn put(&mut self, c: usize, r: usize, cov: f64, family: usize) {
        let i = r * self.width + c;
        let cov = cov as f32;
        if cov > self.alpha[i] {
            self.alpha[i] = cov;
            self.family[i] = family as u8;
        }
    }

    /// Anti-aliased polyline: coverage of a pixel centre at distance `d` from the line of
    /// local width `w` is `clamp(w / 2 + 1/2 - d, 0, 1)` (a box filter of one pixel).
    fn stroke(&mut self, s: &Stroke, width: f64) {
        let pts = &s.points;
        let total = (pts.len() - 1) as f64 * STEP;
        let taper = |t: f64| {
            let e = t.min(total - t).max(0.0);
            width * (TAPER_MIN + (1.0 - TAPER_MIN) * (e / TAPER).min(1.0))
        };
        let reach = 0.5 * width + 0.5;
        for k in 0..pts.len() - 1 {
            let (a, b) = (pts[k], pts[k + 1]);
            let ab = [b[0] - a[0], b[1] - a[1]];
            let len2 = dot(ab, ab).max(1e-18);
            let c0 = (a[0].min(b[0]) - reach).floor().max(0.0) as usize;
            let r0 = (a[1].min(b[1]) - reach).floor().max(0.0) as usize;
            let c1 = ((a[0].max(b[0]) + reach).ceil().max(0.0) as usize).min(self.width - 1);
            let r1 = ((a[1].max(b[1]) + reach).ceil().max(0.0) as usize).min(self.height - 1);
            for r in r0..=r1 {
                for c in c0..=c1 {
                    let ap = [c as f64 - a[0], r as f64 - a[1]];
                    let t = (dot(ap, ab) / len2).clamp(0.0, 1.0);
                    let q = [ap[0] - t * ab[0], ap[1] - t * ab[1]];
                    let d = dot(q, q).sqrt();
                    let w = taper((k as f64 + t) * STEP);
                    let cov = (0.5 * w + 0.5 - d).clamp(0.0, 1.0);
                    if cov > 0.0 {
                        self.put(c, r, cov, s.family);
                    }
                }
            }
        }
    }
}

/// Blends `color` over the RGB8 pixel at `i` with coverage `a`.
fn blend(rgb: &mut [u8], i: usize, color: [u8; 3], a: f64) {
    let a = a.clamp(0.0, 1.0);
    for ch in 0..3 {
        let old = rgb[3 * i + ch] as f64;
        rgb[3 * i + ch] = (old + (color[ch] as f64 - old) * a).round() as u8;
    }
}

/// Draws the singularity discs (filled, white outline, anti-aliased) over `rgb`.
fn draw_singularities(rgb: &mut [u8], width: usize, height: usize, marks: &[SingularityMark]) {
    let outer = SINGULARITY_RADIUS + SINGULARITY_OUTLINE;
    for m in marks {
        if !(m.x.is_finite() && m.y.is_finite()) {
            continue;
        }
        let color = if m.index > 0.0 {
            [220, 30, 30]
        } else if m.index < 0.0 {
            [30, 80, 230]
        } else {
            [110, 110, 110]
        };
        let c0 = (m.x - outer - 1.0).floor().max(0.0) as usize;
        let r0 = (m.y - outer - 1.0).floor().max(0.0) as usize;
        let c1 = ((m.x + outer + 1.0).ceil().max(0.0) as usize).min(width.saturating_sub(1));
        let r1 = ((m.y + outer + 1.0).ceil().max(0.0) as usize).min(height.saturating_sub(1));
        if width == 0 || height == 0 || c0 > c1 || r0 > r1 {
            continue;
        }
        for r in r0..=r1 {
            for c in c0..=c1 {
                let d = ((c as f64 - m.x).powi(2) + (r as f64 - m.y).powi(2)).sqrt();
                let i = r * width + c;
                blend(rgb, i, [255, 255, 255], outer + 0.5 - d);
                blend(rgb, i, color, SINGULARITY_RADIUS + 0.5 - d);
            }
        }
    }
}

/// Hatching of the cross field (`u`, `v`, per pixel, x right, y up, NaN outside the mask)
/// over `background` (the sketch, RGB in [0, 1], faded toward white with
/// [`super::glyphs::faded_background`]), with `singularities` marked on top. Returns RGB8,
/// `3 * width * height` bytes, row 0 at the top. See the module documentation.
///
/// Inputs are expected validated (`background`, `u`, `v` all `width * height` long): a
/// mismatch trips a `debug_assert!`; in release builds it gives a white picture of the
/// requested size.
pub fn hatching(
    width: usize,
    height: usize,
    background: &[[f32; 3]],
    u: &[[f32; 2]],
    v: &[[f32; 2]],
    singularities: &[SingularityMark],
    style: &HatchingStyle,
) -> Vec<u8> {
    let n = width.saturating_mul(height);
    let ok = sizes_ok(width, height, u, v) && background.len() == n;
    debug_assert!(ok, "hatching: input sizes do not match {width}x{height}");
    if !ok {
        return vec![255; 3 * n];
    }
    let mut rgb = super::glyphs::faded_background(background);
    let mut ink = Ink {
        width,
        height,
        alpha: vec![0.0; n],
        family: vec![0; n],
    };
    if style.width > 0.0 {
        for s in trace_strokes(width, height, u, v, style) {
            ink.stroke(&s, style.width);
        }
    }
    let field = Field {
        width,
        height,
        u,
        v,
    };
    for i in 0..n {
        if ink.alpha[i] > 0.0 && field.cross(i).is_some() {
            blend(
                &mut rgb,
                i,
                style.colors[ink.family[i] as usize],
                ink.alpha[i] as f64,
            );
        }
    }
    draw_singularities(&mut rgb, width, height, singularities);
    rgb
}
