//! Step 5: the bilateral filter of the structure tensor, evaluated only at the pixels that
//! need it, gathering only from the sparse set of pixels that carry a gradient.
//!
//! Two passes share one kernel ([`filter_at`]):
//!
//! 1. the **bilateral filter** of the paper: each pixel compares its neighbours' guide
//!    signatures with its own. Its output gives the minor eigenvalue, hence the weight.
//!    The same pass also builds, per pixel, a histogram of the orientations it accepted
//!    (each neighbour votes with its weight times its gradient energy times its
//!    coherence) and returns the histogram's peak: the pixel's **dominant orientation**.
//! 2. the **dominant-orientation pass**: the same filter with the pixel's own signature
//!    replaced by that of a clean stroke along its dominant orientation. Its output gives
//!    theta.
//!
//! Why the second pass: inside a crossing of two strokes the pixel's own (small-scale)
//! guide is a blend of the two directions, often near their bisector because the concave
//! corners of the crossing have diagonal gradients; pass 1 then averages the corners and
//! returns the bisector, wrong for both strokes. The histogram peak picks one of the two
//! directions (the one with more support in the window: the stroke whose centre line is
//! nearer), and pass 2 averages that stroke only. Along a single stroke the peak is the
//! stroke's own direction and pass 2 agrees with pass 1 while rejecting more of any
//! crossing stroke nearby. The weight keeps the paper's meaning (pass 1 at a junction
//! still mixes both directions, so its minor eigenvalue is large).

use rayon::prelude::*;

/// The spatial kernel is truncated to a disc of this many sigma_s.
pub const SPATIAL_TRUNCATION_SIGMAS: f64 = 3.0;
/// Pixels whose gradient energy (tensor trace) is below this fraction of the image's
/// largest carry no orientation and are left out of the filter (paper noise; a stroke at
/// the 0.8 darkness threshold is ~40x above it).
pub const ACTIVE_TRACE_FRACTION: f32 = 1e-3;
/// Concentration of the orientation-mode kernel `exp(kappa (cos 2d - 1))` (d the angle to
/// the current estimate): weight 0.82 at 5 deg, 0.46 at 10, 0.05 at 20, 0.0015 at 30, i.e.
/// about a Gaussian of 8 deg. Wide enough to average the wiggles of one stroke, narrow
/// enough to reject a stroke crossing at 20 deg or more and the corners of a crossing.
pub const MODE_KAPPA: f64 = 13.0;
/// Most mean-shift steps of the orientation mode (from the dominant pass's tangent, a few
/// degrees away at most; the step shrinks geometrically).
pub const MODE_ITERATIONS: usize = 8;
/// The orientation mode looks only at the taps within this angle of its start, rad (30
/// deg; the kernel weighs them 0.0015 there, and the mean shift moves a few degrees at
/// most): a crossing stroke and most of a crossing's corners are left out once.
pub const MODE_WINDOW_RAD: f64 = 30.0 * std::f64::consts::PI / 180.0;
/// The mean shift stops once a step turns the tangent by less than this, rad (1e-3 deg).
pub const MODE_STEP_TOL: f64 = 2e-5;
/// Bins of the orientation histogram over [0, pi) (10 degrees each, with linear
/// interpolation between neighbouring bins and a parabolic fit of the peak).
pub const MODE_BINS: usize = 18;
/// Range weights are tabulated for `d^2 / (2 sigma_r^2)` in [0, RANGE_TABLE_MAX] (weights
/// beyond are below 1e-7 and taken as 0).
const RANGE_TABLE_MAX: f32 = 16.0;
const RANGE_TABLE_SIZE: usize = 4096;

/// Which kernel smooths the tensor.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum TensorFilter {
    /// Bilateral weights, theta from the dominant-orientation pass (the default; see the
    /// module doc).
    DominantBilateral,
    /// The single bilateral pass: weights and theta from the same filtered tensor.
    Bilateral,
    /// Spatial Gaussian only (sigma_r ignored): the baseline the bilateral is measured
    /// against.
    Gaussian,
}

/// One pixel with a gradient: its column, tensor, guide signature and histogram vote.
#[derive(Debug, Clone, Copy)]
struct Tap {
    col: u32,
    s: [f32; 3],
    l: [f32; 3],
    /// Histogram position of its guide's tangent angle: lower bin and interpolation weight.
    bin: u16,
    frac: f32,
    /// Gradient energy times guide coherence.
    vote: f32,
    /// cos, sin of twice the tangent angle of its own (unsmoothed) tensor, for the
    /// orientation mode ([`orientation_mode`]).
    c2: f32,
    s2: f32,
}

/// The pixels that carry a gradient, row by row, sorted by column.
pub struct SparseTensors {
    width: usize,
    height: usize,
    row_start: Vec<usize>,
    taps: Vec<Tap>,
}

impl SparseTensors {
    /// Keeps the pixels whose tensor trace exceeds [`ACTIVE_TRACE_FRACTION`] of the largest;
    /// `guide` gives the range-kernel signature of every pixel (see
    /// [`super::tensor::log_signature`]).
    pub fn new(width: usize, height: usize, tensors: &[[f32; 3]], guide: &[[f32; 3]]) -> Self {
        let max_tr = tensors.iter().map(|s| s[0] + s[2]).fold(0.0f32, f32::max);
        let floor = ACTIVE_TRACE_FRACTION * max_tr;
        let mut row_start = Vec::with_capacity(height + 1);
        let mut taps = Vec::new();
        let pi = std::f64::consts::PI;
        for row in 0..height {
            row_start.push(taps.len());
            for col in 0..width {
                let i = row * width + col;
                let s = tensors[i];
                let tr = s[0] + s[2];
                if tr.is_nan() || tr <= floor {
                    continue;
                }
                let l = guide[i];
                let (c2, s2) = doubled_tangent(s);
                // Signature [m, p, q]: (p, q) = half log-anisotropy * (cos 2phi, sin 2phi),
                // phi the major direction; the tangent is phi + pi/2.
                let coherence = (l[1] * l[1] + l[2] * l[2]).sqrt();
                let tangent = 0.5 * (l[2] as f64).atan2(l[1] as f64) + 0.5 * pi;
                let x = (tangent / pi * MODE_BINS as f64).rem_euclid(MODE_BINS as f64);
                let b = x.floor();
                taps.push(Tap {
                    col: col as u32,
                    s,
                    l,
                    bin: (b as usize % MODE_BINS) as u16,
                    frac: (x - b) as f32,
                    vote: tr * coherence,
                    c2,
                    s2,
                });
            }
        }
        row_start.push(taps.len());
        SparseTensors {
            width,
            height,
            row_start,
            taps,
        }
    }

    /// Number of pixels that carry a gradient.
    pub fn len(&self) -> usize {
        self.taps.len()
    }

    pub fn is_empty(&self) -> bool {
        self.taps.is_empty()
    }
}

/// The output of the filter at one pixel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Filtered {
    /// Filtered tensor `[xx, xy, yy]`; zeros when no gradient is within reach.
    pub tensor: [f64; 3],
    /// Peak of the histogram of accepted orientations, in [0, pi); NaN when not asked for
    /// or when nothing voted.
    pub dominant: f64,
}

/// The radius of the truncated spatial Gaussian of `sigma_s` and its weights at distances
/// 0..=radius (one axis; the disc's weight is the product of two).
fn spatial_kernel(sigma_s: f64) -> (i64, Vec<f32>) {
    let radius = (SPATIAL_TRUNCATION_SIGMAS * sigma_s).ceil() as i64;
    let spatial = (0..=radius)
        .map(|k| (-((k * k) as f64) / (2.0 * sigma_s * sigma_s)).exp() as f32)
        .collect();
    (radius, spatial)
}

/// The rows of the disc of `radius` around pixel (c, r): for each row within the image,
/// its spatial weight `spatial[|dy|]` and the taps of that row inside the disc, in column
/// order (the filters sum each row's taps, then the rows, in this order).
fn disc_rows<'a>(
    sparse: &'a SparseTensors,
    spatial: &'a [f32],
    c: i64,
    r: i64,
    radius: i64,
) -> impl Iterator<Item = (f32, &'a [Tap])> + 'a {
    let (w, h) = (sparse.width as i64, sparse.height as i64);
    let r2 = radius * radius;
    (-radius..=radius).filter_map(move |dy| {
        let rr = r + dy;
        if rr < 0 || rr >= h {
            return None;
        }
        // Half-width of the disc on this row.
        let half = ((r2 - dy * dy) as f64).sqrt().floor() as i64;
        let (lo, hi) = ((c - half).max(0), (c + half).min(w - 1));
        let row = &sparse.taps[sparse.row_start[rr as usize]..sparse.row_start[rr as usize + 1]];
        let first = row.partition_point(|t| (t.col as i64) < lo);
        let last = row.partition_point(|t| (t.col as i64) <= hi);
        Some((
            spatial[dy.unsigned_abs() as usize],
            &row[first..last.max(first)],
        ))
    })
}

/// Filters the tensor at each pixel of `at` (row-major indices), in the order of `at`:
///
/// `S'(i) = sum_j g_s(|p_i - p_j|) g_r(i, j) S(j) / sum_j g_s g_r`,
/// `g_r(i, j) = exp(-|log L_i - log L_j|_F^2 / (2 sigma_r^2))`,
///
/// over the pixels `j` that carry a gradient within the disc of radius
/// `SPATIAL_TRUNCATION_SIGMAS * sigma_s`; `L_j` is the sparse set's guide signature and
/// `L_i = centre[k]` for `i = at[k]`. With `range = false`, `g_r = 1` (a Gaussian).
/// With `modes`, also returns the dominant orientation (see the module doc). Each output
/// is summed in a fixed order, so the result does not depend on the thread count.
pub fn filter_at(
    sparse: &SparseTensors,
    centre: &[[f32; 3]],
    at: &[usize],
    sigma_s: f64,
    sigma_r: f64,
    range: bool,
    modes: bool,
) -> Vec<Filtered> {
    let (radius, spatial) = spatial_kernel(sigma_s);
    // Range weight exp(-x) tabulated on x = |dL|^2 / (2 sigma_r^2) (linear interpolation).
    let table: Vec<f32> = (0..=RANGE_TABLE_SIZE + 1)
        .map(|k| (-(k as f64) * RANGE_TABLE_MAX as f64 / RANGE_TABLE_SIZE as f64).exp() as f32)
        .collect();
    let scale =
        (2.0 / (2.0 * sigma_r * sigma_r)) as f32 * RANGE_TABLE_SIZE as f32 / RANGE_TABLE_MAX;
    let range_weight = |x: f32| -> f32 {
        // x is already in table units.
        if x >= RANGE_TABLE_SIZE as f32 {
            return 0.0;
        }
        let k = x as usize;
        let f = x - k as f32;
        table[k] + f * (table[k + 1] - table[k])
    };
    at.par_iter()
        .zip(centre.par_iter())
        .with_min_len(64)
        .map(|(&i, &li)| {
            let (c, r) = ((i % sparse.width) as i64, (i / sparse.width) as i64);
            let (mut a0, mut a1, mut a2, mut wsum) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
            let mut hist = [0.0f32; MODE_BINS];
            for (gy, taps) in disc_rows(sparse, &spatial, c, r, radius) {
                let (mut b0, mut b1, mut b2, mut bw) = (0.0f32, 0.0f32, 0.0f32, 0.0f32);
                for t in taps {
                    let col = t.col as i64;
                    let mut wgt = gy * spatial[(col - c).unsigned_abs() as usize];
                    if range {
                        let d0 = t.l[0] - li[0];
                        let d1 = t.l[1] - li[1];
                        let d2 = t.l[2] - li[2];
                        wgt *= range_weight((d0 * d0 + d1 * d1 + d2 * d2) * scale);
                    }
                    b0 += wgt * t.s[0];
                    b1 += wgt * t.s[1];
                    b2 += wgt * t.s[2];
                    bw += wgt;
                    if modes {
                        let v = wgt * t.vote;
                        let b = t.bin as usize;
                        hist[b] += v * (1.0 - t.frac);
                        hist[if b + 1 == MODE_BINS { 0 } else { b + 1 }] += v * t.frac;
                    }
                }
                a0 += b0 as f64;
                a1 += b1 as f64;
                a2 += b2 as f64;
                wsum += bw as f64;
            }
            let tensor = if wsum > 0.0 {
                [a0 / wsum, a1 / wsum, a2 / wsum]
            } else {
                [0.0; 3]
            };
            let dominant = if modes {
                histogram_peak(&hist)
            } else {
                f64::NAN
            };
            Filtered { tensor, dominant }
        })
        .collect()
}

/// (cos 2t, sin 2t) of the tangent angle t of tensor `[xx, xy, yy]` (the minor
/// eigenvector's angle; 2t = 2 phi + pi for the major direction phi).
fn doubled_tangent(s: [f32; 3]) -> (f32, f32) {
    let (a, b) = (s[0] - s[2], 2.0 * s[1]);
    let n = a.hypot(b);
    if n > 0.0 {
        (-a / n, -b / n)
    } else {
        (1.0, 0.0)
    }
}

/// The orientation mode near each pixel of `at`, started from `start` (radians, [0, pi)):
/// mean-shift on the doubled tangent angles of the taps within the spatial disc,
///
/// `w_j = g_s(|p_i - p_j|) vote_j exp(kappa (cos 2(theta_j - theta) - 1))`,
/// `theta <- atan2(sum w_j sin 2theta_j, sum w_j cos 2theta_j) / 2`,
///
/// over the taps within [`MODE_WINDOW_RAD`] of the start, at most `iters` times (until a
/// step is below [`MODE_STEP_TOL`]), theta_j the tangent of tap j's own tensor (not its
/// smoothed guide: near a crossing the guide already blends both strokes), vote_j its
/// gradient energy times guide coherence. A von Mises kernel of concentration
/// `kappa` on the doubled angle is about a Gaussian of `1 / (2 sqrt(kappa))` rad on the
/// angle: the taps of a crossing stroke and the diagonal gradients of a crossing's corners
/// fall outside it, where the tensor mean of the bilateral pass still gives them weight (a
/// bias toward the crossing stroke, measured in the module doc of [`super`]). A NaN start,
/// or a window with no weight, returns NaN.
pub fn orientation_mode(
    sparse: &SparseTensors,
    at: &[usize],
    start: &[f64],
    sigma_s: f64,
    kappa: f64,
    iters: usize,
) -> Vec<f64> {
    let (radius, spatial) = spatial_kernel(sigma_s);
    let pi = std::f64::consts::PI;
    let window = (2.0 * MODE_WINDOW_RAD).cos() as f32;
    at.par_iter()
        .zip(start.par_iter())
        .with_min_len(64)
        .map_init(Vec::<[f32; 3]>::new, |near, (&i, &t0)| {
            if !t0.is_finite() {
                return f64::NAN;
            }
            // The taps of the disc within MODE_WINDOW_RAD of the start, with their
            // spatial weight times vote (row by row, so the sums below run in one order).
            near.clear();
            let (c, r) = ((i % sparse.width) as i64, (i / sparse.width) as i64);
            let (c0, s0) = ((2.0 * t0).cos() as f32, (2.0 * t0).sin() as f32);
            for (gy, taps) in disc_rows(sparse, &spatial, c, r, radius) {
                for t in taps {
                    let col = t.col as i64;
                    if t.c2 * c0 + t.s2 * s0 > window {
                        let w0 = gy * spatial[(col - c).unsigned_abs() as usize] * t.vote;
                        near.push([w0, t.c2, t.s2]);
                    }
                }
            }
            let mut theta = t0;
            for _ in 0..iters {
                let (cc, ss) = ((2.0 * theta).cos() as f32, (2.0 * theta).sin() as f32);
                let (mut ac, mut as_) = (0.0f64, 0.0f64);
                for chunk in near.chunks(256) {
                    let (mut bc, mut bs) = (0.0f32, 0.0f32);
                    for &[w0, c2, s2] in chunk {
                        let wgt = w0 * ((kappa as f32) * (c2 * cc + s2 * ss - 1.0)).exp();
                        bc += wgt * c2;
                        bs += wgt * s2;
                    }
                    ac += bc as f64;
                    as_ += bs as f64;
                }
                if !(ac * ac + as_ * as_ > 0.0) {
                    return f64::NAN;
                }
                let next = (0.5 * as_.atan2(ac)).rem_euclid(pi);
                let step = (next - theta + 0.5 * pi).rem_euclid(pi) - 0.5 * pi;
                theta = next;
                if step.abs() < MODE_STEP_TOL {
                    break;
                }
            }
            // rem_euclid of a tiny negative angle rounds to pi itself.
            if theta >= pi {
                0.0
            } else {
                theta
            }
        })
        .collect()
}

/// Peak of a circular histogram over [0, pi), refined by a parabola through the peak bin
/// and its neighbours; NaN for an empty histogram.
fn histogram_peak(hist: &[f32; MODE_BINS]) -> f64 {
    let mut best = 0;
    for b in 1..MODE_BINS {
        if hist[b] > hist[best] {
            best = b;
        }
    }
    let h0 = hist[best] as f64;
    if h0.is_nan() || h0 <= 0.0 {
        return f64::NAN;
    }
    let hm = hist[(best + MODE_BINS - 1) % MODE_BINS] as f64;
    let hp = hist[(best + 1) % MODE_BINS] as f64;
    let den = hm - 2.0 * h0 + hp;
    let offset = if den < 0.0 {
        (0.5 * (hm - hp) / den).clamp(-0.5, 0.5)
    } else {
        0.0
    };
    let pi = std::f64::consts::PI;
    ((best as f64 + offset) / MODE_BINS as f64 * pi).rem_euclid(pi)
}
