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
//! # Algorithm (evenly spaced streamlines, Jobard and Lefer 1997)
//!
//! 1. Seeds: first one per cell of a regular grid of [`HatchingStyle::spacing`] pixels and
//!    per family, jittered inside its cell by a fixed-seed hash (deterministic); then, as
//!    soon as a line is accepted, candidate seeds at one spacing on either side of it, every
//!    spacing along it (the queue of Jobard and Lefer), so that neighbouring lines are
//!    parallel at the chosen distance. The grid only starts regions the queue did not reach.
//!    A seed whose pixel is outside the field is dropped.
//! 2. From each seed, trace forward and backward with midpoint (RK2) steps of [`STEP`]
//!    pixels, up to [`HatchingStyle::length`] in all (unlimited by default: lines are as
//!    long as the field lets them be). A line stops at the image or mask border, at a NaN,
//!    at a discontinuity (two pixels not joined by an edge of the field's transitions, when
//!    given: discontinuity strokes and layer borders), within [`SINGULARITY_STOP`] x spacing
//!    of a singularity, and when the chosen direction turns by more than [`MAX_TURN_DEG`]
//!    degrees in one step.
//! 3. Separation: a seed closer than [`SEED_SEPARATION`] x spacing to an accepted line
//!    *parallel* to it (tangents within [`PARALLEL_DEG`], either sign, so the two families
//!    do not block each other) is dropped, and a line stops before coming closer than
//!    [`STOP_SEPARATION`] x spacing to one. Lines shorter than [`MIN_LINE`] x spacing are
//!    dropped.
//! 4. Colour: a line keeps the colour of its seed's label (0 = u, 1 = v). On a combed field
//!    (u.npy, v.npy) the labels agree within each cut patch, so each family has one colour
//!    there; around a +-1/4 singularity no consistent two-colouring exists, and the colours
//!    meet at the cut.
//! 5. Rasterize each polyline as an anti-aliased line of [`HatchingStyle::width`] pixels
//!    (coverage from the exact distance of the pixel centre to the segments, slightly
//!    tapered at the ends), composited with `max` per pixel so that overlapping segments of
//!    one line do not darken their joints. Ink is laid only on mask pixels.
//! 6. Singularity marks: a filled disc with a white outline, red for a positive index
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
/// A seed closer than this to a parallel line already drawn is dropped (fraction of the
/// spacing; below 1 so that the candidates placed one spacing from their parent pass).
pub const SEED_SEPARATION: f64 = 0.8;
/// A line stops before coming closer than this to a parallel line already drawn
/// (fraction of the spacing; Jobard and Lefer's d_test = d_sep / 2).
pub const STOP_SEPARATION: f64 = 0.5;
/// A line stops this close to a singularity (fraction of the spacing).
pub const SINGULARITY_STOP: f64 = 0.3;
/// Lines shorter than this are dropped (fraction of the spacing).
pub const MIN_LINE: f64 = 0.5;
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
    /// Longest line (traced both ways from its seed), in pixels; `f64::INFINITY` (the
    /// default) lets lines run until they stop (capped at four times width + height).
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
    /// Spacing [`SPACING`] (11 px), lines of any length, 1.15 px wide, dark blue for the
    /// `u` family and dark red for the `v` family.
    fn default() -> Self {
        HatchingStyle {
            spacing: SPACING,
            length: f64::INFINITY,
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

/// What the streamlines follow: the cross per pixel, and optionally where it is joined.
#[derive(Clone, Copy, Debug)]
pub struct HatchingField<'a> {
    pub width: usize,
    pub height: usize,
    /// `width * height` vectors each, x right, y up, NaN outside the mask (u.npy, v.npy).
    pub u: &'a [[f32; 2]],
    pub v: &'a [[f32; 2]],
    /// `width * height * 2` transitions as in `transitions.npy` (right and upper edge of
    /// each pixel, [`crate::cross::export::NO_EDGE`] where there is none): lines do not
    /// pass between pixels that no edge joins. `None`: every two mask pixels are joined.
    pub transitions: Option<&'a [i8]>,
    /// Lines stop near these (they are not drawn by [`trace_field`]).
    pub singularities: &'a [SingularityMark],
}

/// The cross field in image coordinates: unit directions (x right, y down) per pixel, or
/// `None` outside the mask.
struct Field<'a> {
    width: usize,
    height: usize,
    u: &'a [[f32; 2]],
    v: &'a [[f32; 2]],
    transitions: Option<&'a [i8]>,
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

    /// Whether an edge joins 4-neighbours `a` -> `b` (any order).
    fn edge(&self, t: &[i8], a: usize, b: usize) -> bool {
        let (lo, hi) = (a.min(b), a.max(b));
        let slot = if hi == lo + 1 && hi % self.width != 0 {
            2 * lo // lo's right edge
        } else if hi == lo + self.width {
            2 * hi + 1 // the lower pixel's upper edge
        } else {
            return false;
        };
        t[slot] != crate::cross::export::NO_EDGE
    }

    /// Whether pixels `a` and `b` (equal, 4- or 8-neighbours) are joined by the field's
    /// edges (a diagonal through either pixel between them). Always true without
    /// transitions.
    fn joined(&self, a: usize, b: usize) -> bool {
        let Some(t) = self.transitions else {
            return true;
        };
        if a == b {
            return true;
        }
        let (ca, ra) = (a % self.width, a / self.width);
        let (cb, rb) = (b % self.width, b / self.width);
        if ca.abs_diff(cb) > 1 || ra.abs_diff(rb) > 1 {
            return false;
        }
        if ca == cb || ra == rb {
            return self.edge(t, a, b);
        }
        let (via1, via2) = (ra * self.width + cb, rb * self.width + ca);
        (self.edge(t, a, via1) && self.edge(t, via1, b))
            || (self.edge(t, a, via2) && self.edge(t, via2, b))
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
        let home = self.pixel(p)?;
        self.cross(home)?;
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
            if c >= self.width || r >= self.height || !self.joined(home, r * self.width + c) {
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
        let cap = 4.0 * (self.width + self.height) as f64;
        let steps = (length.min(cap) / STEP + 1e-9).floor() as usize;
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
            let joined = match (self.pixel(p), self.pixel(next)) {
                (Some(a), Some(b)) => self.joined(a, b),
                _ => false,
            };
            if !joined || !self.inside(next) || blocked(next, d2) {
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

/// The streamlines [`hatching`] draws without transitions or singularities
/// ([`trace_field`] with every mask pixel joined). Strokes shorter than [`MIN_LINE`] x
/// spacing are dropped.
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
    trace_field(
        &HatchingField {
            width,
            height,
            u,
            v,
            transitions: None,
            singularities: &[],
        },
        style,
    )
}

/// A seed waiting in the queue: where, along which image direction, and its label.
struct Seed {
    at: [f64; 2],
    heading: [f64; 2],
    family: usize,
}

/// The evenly spaced streamlines of `field` (see the module docs), in drawing order:
/// family 0's grid seeds and the lines grown from them first, then family 1's.
pub fn trace_field(field: &HatchingField, style: &HatchingStyle) -> Vec<Stroke> {
    let (width, height) = (field.width, field.height);
    let sizes = sizes_ok(width, height, field.u, field.v)
        && field
            .transitions
            .is_none_or(|t| Some(t.len()) == (width * height).checked_mul(2));
    debug_assert!(sizes, "hatching: field sizes do not match {width}x{height}");
    if !sizes
        || style.spacing.is_nan()
        || style.spacing < 1.0
        || style.length.is_nan()
        || style.length <= 0.0
    {
        return Vec::new();
    }
    let f = Field {
        width,
        height,
        u: field.u,
        v: field.v,
        transitions: field.transitions,
    };
    let s = style.spacing;
    let (nx, ny) = (
        (width as f64 / s).ceil() as usize,
        (height as f64 / s).ceil() as usize,
    );
    let half = 0.5 * style.length;
    let stop_r2 = (SINGULARITY_STOP * s).powi(2);
    let near_singularity = |p: [f64; 2]| {
        field
            .singularities
            .iter()
            .any(|m| (p[0] - m.x).powi(2) + (p[1] - m.y).powi(2) < stop_r2)
    };
    let mut strokes = Vec::new();
    let mut occupied = Occupancy::new(width, height, SEED_SEPARATION * s);
    let mut queue = std::collections::VecDeque::new();
    for family in 0..2 {
        for j in 0..ny {
            for i in 0..nx {
                let centre = [(i as f64 + 0.5) * s, (j as f64 + 0.5) * s];
                let Some(ci) = f.pixel(centre) else {
                    continue;
                };
                // The family's direction at the cell decides what "along" means; a cell whose
                // centre is outside the mask jitters in plain x, y.
                let along = f.cross(ci).map(|c| c[family]).unwrap_or([1.0, 0.0]);
                let across = [-along[1], along[0]];
                let a = (2.0 * hash01(i, j, 2 * family as u64) - 1.0) * JITTER_ALONG * s;
                let b = (2.0 * hash01(i, j, 2 * family as u64 + 1) - 1.0) * JITTER_ACROSS * s;
                let at = [
                    centre[0] + a * along[0] + b * across[0],
                    centre[1] + a * along[1] + b * across[1],
                ];
                let Some(cross) = f.pixel(at).and_then(|si| f.cross(si)) else {
                    continue;
                };
                queue.push_back(Seed {
                    at,
                    heading: cross[family],
                    family,
                });
                while let Some(seed) = queue.pop_front() {
                    let Some(stroke) = grow(&f, &seed, half, s, &occupied, &near_singularity)
                    else {
                        continue;
                    };
                    let mut prev: Option<[f64; 2]> = None;
                    for (k, w) in stroke.points.windows(2).enumerate() {
                        let t = [(w[1][0] - w[0][0]) / STEP, (w[1][1] - w[0][1]) / STEP];
                        occupied.insert(w[0], t);
                        prev = Some(t);
                        // Candidates one spacing to each side, every spacing along.
                        if k % ((s / STEP).round().max(1.0) as usize) == 0 {
                            for side in [-1.0, 1.0] {
                                let at = [w[0][0] - side * s * t[1], w[0][1] + side * s * t[0]];
                                let Some(cross) = f.pixel(at).and_then(|i| f.cross(i)) else {
                                    continue;
                                };
                                // The label of the direction closest to the parent's.
                                let family = if dot(cross[0], t).abs() >= dot(cross[1], t).abs() {
                                    0
                                } else {
                                    1
                                };
                                queue.push_back(Seed {
                                    at,
                                    heading: t,
                                    family,
                                });
                            }
                        }
                    }
                    if let (Some(t), Some(&last)) = (prev, stroke.points.last()) {
                        occupied.insert(last, t);
                    }
                    strokes.push(stroke);
                }
            }
        }
    }
    strokes
}

/// The line through `seed`, unless the seed is blocked or the line comes out shorter than
/// [`MIN_LINE`] x spacing.
fn grow(
    f: &Field,
    seed: &Seed,
    half: f64,
    s: f64,
    occupied: &Occupancy,
    near_singularity: &impl Fn([f64; 2]) -> bool,
) -> Option<Stroke> {
    let d0 = f.sample(seed.at, seed.heading)?;
    if occupied.near_parallel(seed.at, d0, SEED_SEPARATION * s) || near_singularity(seed.at) {
        return None;
    }
    let stop = |p: [f64; 2], t: [f64; 2]| {
        occupied.near_parallel(p, t, STOP_SEPARATION * s) || near_singularity(p)
    };
    let fwd = f.trace(seed.at, d0, half, stop);
    let bwd = f.trace(seed.at, [-d0[0], -d0[1]], half, stop);
    if ((fwd.len() + bwd.len()) as f64 * STEP) < (MIN_LINE * s).max(1.0) {
        return None;
    }
    let mut points: Vec<[f64; 2]> = bwd.into_iter().rev().map(|(p, _)| p).collect();
    points.push(seed.at);
    points.extend(fwd.into_iter().map(|(p, _)| p));
    Some(Stroke {
        family: seed.family,
        points,
    })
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
pub(crate) fn draw_singularities(
    rgb: &mut [u8],
    width: usize,
    height: usize,
    marks: &[SingularityMark],
) {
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

/// Hatching of `field` over `background` (see [`hatching`]); its singularities are marked
/// and stop the lines, its transitions keep lines from crossing discontinuities.
pub fn hatching_field(
    background: &[[f32; 3]],
    field: &HatchingField,
    style: &HatchingStyle,
) -> Vec<u8> {
    let (width, height) = (field.width, field.height);
    let n = width.saturating_mul(height);
    let ok = sizes_ok(width, height, field.u, field.v) && background.len() == n;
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
        for s in trace_field(field, style) {
            ink.stroke(&s, style.width);
        }
    }
    let f = Field {
        width,
        height,
        u: field.u,
        v: field.v,
        transitions: field.transitions,
    };
    for i in 0..n {
        if ink.alpha[i] > 0.0 && f.cross(i).is_some() {
            blend(
                &mut rgb,
                i,
                style.colors[ink.family[i] as usize],
                ink.alpha[i] as f64,
            );
        }
    }
    draw_singularities(&mut rgb, width, height, field.singularities);
    rgb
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
    hatching_field(
        background,
        &HatchingField {
            width,
            height,
            u,
            v,
            transitions: None,
            singularities,
        },
        style,
    )
}
