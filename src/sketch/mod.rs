//! Sketch analysis: stroke orientations and constraint weights (paper Sec. 4, with the
//! pre-processing of Sec. 8).
//!
//! # Pipeline
//!
//! 1. **Split** ([`split`]). A *colored* sketch (red curvature strokes, black or other dark
//!    discontinuity strokes, white paper) gives a curvature-ink intensity `1 - redness`,
//!    redness = `clamp(r - max(g, b), 0, 1)` (so black lines are *not* curvature ink), and
//!    a discontinuity mask of the dark non-red pixels (`max(r, g, b) < 0.5`). A *gray*
//!    sketch (the paper's published layers: every stroke is a curvature line) gives its
//!    luminance and no discontinuity pixels. An optional discontinuity image adds its dark
//!    pixels (< 0.5). The kind is detected ([`SketchKind::Auto`]: colored when at least
//!    [`split::RED_DETECT_MIN_PIXELS`] pixels have red exceeding green and blue by
//!    [`split::RED_DETECT_EXCESS`]) or forced by the caller.
//! 2. **Blur** the curvature intensity by a Gaussian of [`SIGMA_BLUR`] px (Sec. 8).
//! 3. **Curvature-stroke pixels**: blurred intensity below [`DARKNESS_THRESHOLD`] (Sec. 8's
//!    permissive 0.8), inside the mask, not discontinuity pixels. These, and only these,
//!    become constraints.
//! 4. **Structure tensor** `S = [Ix^2, IxIy; IxIy, Iy^2]` of the blurred intensity
//!    (Scharr gradients, x right, y up). Discontinuity pixels carry no tensor, so the
//!    edges of discontinuity strokes do not leak into nearby curvature strokes.
//! 5. **Bilateral filter** of the tensor ([`bilateral`]): a spatial Gaussian of `sigma_s`
//!    (presets clean 3, default 13, sketchy 23), truncated to a disc of
//!    [`bilateral::SPATIAL_TRUNCATION_SIGMAS`] sigma_s, times a range kernel of
//!    `sigma_r` (2, the paper's value), normalized by the sum of the weights. It runs only
//!    at the curvature-stroke pixels, in parallel (each pixel summed in a fixed order, so
//!    the result is bit-identical whatever the thread count), and gathers only from the
//!    pixels that carry a gradient (a sparse row-by-row list), which is what makes a large
//!    `sigma_s` affordable. A second pass of the same filter, centred on each pixel's
//!    dominant orientation, gives the tangent (see [`bilateral`] and below).
//! 6. **Tangent and weight**: theta = angle of the minor eigenvector, in `[0, pi)` (x right,
//!    y up); `w_i = 1 - lambda2(i) / max lambda2` over the constrained pixels (Sec. 4),
//!    `lambda2` from the bilateral filter of the paper (the first pass).
//!    6b. **Orientation mode** ([`bilateral::orientation_mode`], `orientation_kappa`, not in
//!    the paper): theta is moved to the nearest mode of the tangents of the pixels' own
//!    tensors around it (mean shift with a von Mises kernel of about 8 deg, spatial weights
//!    of `sigma_s`). Below.
//! 7. A Fig. 5-style picture ([`orientation_picture`]).
//!
//! # What the range kernel compares (the paper does not say)
//!
//! The range kernel compares the **local orientation structure** of the two pixels, not
//! their intensities: `g_r(i, j) = exp(-d_ij^2 / (2 sigma_r^2))` with `d_ij` the
//! log-Euclidean distance `|log T_i - log T_j|_F` between *guide* tensors `T`, where the
//! guide of a pixel is its structure tensor smoothed by a small Gaussian of
//! [`RANGE_GUIDE_SIGMA`] px (so that the centre line of a stroke, where the gradient
//! vanishes, has an orientation too), divided by its trace (the shape only: faint and dark
//! strokes of the same direction are averaged together) and with its eigenvalues floored
//! at [`tensor::LOG_EIGEN_FLOOR`] of the trace.
//!
//! Why: the paper wants a filter that smooths while "preserving abrupt changes of
//! direction", i.e. one that does not average across a corner, a junction or a crossing
//! stroke. Intensity differences do not separate two crossing strokes of the same ink;
//! orientation differences do. The log-Euclidean metric (Arsigny et al. 2006) on
//! unit-trace tensors has two properties a plain angle difference lacks: for two coherent
//! tensors of eigenvalues `(a, b)` at angle `delta` it is `sqrt(2) ln(a / b) |sin delta|`,
//! so the more clearly oriented both pixels are, the more a direction change separates
//! them; and a pixel with no clear orientation (a junction, where the eigenvalues are
//! close) is near to every direction, so it averages all of them and its minor eigenvalue,
//! hence its low weight, is kept. It also gives the paper's `sigma_r = 2` a useful scale:
//! with the 0.01 floor, two clean stroke pixels `delta` apart are weighted
//! `exp(-(6.5 sin delta)^2 / 8)`: 0.96 at 5 deg, 0.85 at 10 deg, 0.54 at 20 deg, 0.07 at
//! 45 deg and 0.005 at 90 deg: neighbouring parts of one stroke are averaged, a crossing
//! stroke is not.
//!
//! # Measured (reference scenes `gt/scenes/{cylinder,wave}`, 400x400, sigma_s = 3)
//!
//! Angle error at the ground-truth stroke pixels (all of which are constrained), median /
//! mean in degrees, for the three [`TensorFilter`]s:
//!
//! | filter | cylinder | wave |
//! |---|---|---|
//! | `Gaussian` (no range kernel) | 0.38 / 4.53 | 0.59 / 5.71 |
//! | `Bilateral` (the paper's single pass) | 0.21 / 3.16 | 0.34 / 3.93 |
//! | `DominantBilateral` (default) | 0.21 / 1.85 | 0.32 / 2.18 |
//!
//! At sigma_s = 13 the Gaussian smears crossing strokes together (medians 20.6 / 31.2
//! deg) while the default stays at 0.85 / 1.48 (means 3.3 / 3.2). Mean error of the
//! default filter for sigma_r = 0.5 / 1 / **2** / 4 / 8:
//!
//! | sigma_s | cylinder | wave |
//! |---|---|---|
//! | 3 | 2.34 / 2.33 / **1.85** / 3.15 / 4.06 | 2.88 / 3.07 / **2.18** / 3.53 / 4.91 |
//! | 13 | 3.15 / 2.65 / **3.29** / 9.41 / 16.3 | 3.94 / 3.52 / **3.20** / 11.1 / 23.6 |
//!
//! so on this scale the paper's 2 is at or near the best. What remains is at the
//! crossings themselves, where the ground truth takes the nearer of the two strokes.
//!
//! # The pull of a crossing stroke, and the orientation mode (step 6b, 2026-12-23)
//!
//! That remainder is not noise: it is a bias toward the other stroke. Signed error at the
//! reference scenes' stroke pixels, positive toward the crossing stroke's direction, by
//! distance to the nearest crossing (sigma_s = 3, default filter without / with 6b):
//!
//! | distance to a crossing | cylinder | wave |
//! |---|---|---|
//! | < 1 px | +6.63 / +2.44 | +6.58 / +2.34 |
//! | 1-2 px | +2.35 / +0.61 | +1.94 / +0.31 |
//! | 2-4 px | +0.62 / +0.09 | +0.31 / -0.06 |
//! | 4-8 px | +0.11 / +0.01 | -0.09 / -0.09 |
//!
//! The tensor mean of the dominant pass still takes in the crossing's corners, whose
//! gradients are diagonal and pass the range kernel in part. Every crossing pulls both
//! strokes toward each other, so the interpolated cross is more skewed than the drawing:
//! after Eq. 5 and Eq. 6 the angle between the two families was 1.6 (cylinder) and 1.9 deg
//! (wave) too small on average, and Eq. 4 turns a too small angle into too much tilt
//! (u_z v_z = -u.v). Step 6b replaces the mean by the mode: the pixels' own tensors (not the
//! smoothed guides, which already blend the two strokes near a crossing) within 30 deg of
//! the dominant tangent vote with spatial weight times gradient energy times coherence, and
//! a von Mises kernel exp(kappa (cos 2d - 1)) on the angle d to the current estimate
//! (kappa = 13: about a Gaussian of 8 deg) rejects the corners. Inside the ink two
//! strokes share (the first pixel or two) the tangent is not defined and the start is too
//! far off for the mode to help.
//!
//! Error at the stroke pixels with 6b, median / mean in degrees: sigma_s = 3, cylinder
//! 0.17 / 1.23 (0.21 / 1.85 without), wave 0.22 / 1.58 (0.32 / 2.18); sigma_s = 13,
//! cylinder 0.54 / 2.91 (0.85 / 3.29), wave 0.75 / 3.03 (1.48 / 3.20). Downstream, on the
//! same scenes (clean preset, hints, normals / directions mean): cylinder 4.82 / 2.27 ->
//! 3.85 / 1.51, wave 3.14 / 1.11 -> 2.65 / 0.67 deg (docs/refine3d.md has the sketches and
//! the other scenes). Cost: one more pass over the disc per stroke pixel and up to
//! [`bilateral::MODE_ITERATIONS`] passes over the kept taps (vacuum l1, sigma_s = 13:
//! stroke analysis 0.32-0.40 -> 0.63-0.76 s, bench medians). `orientation_kappa = 0` turns
//! it off.
//!
//! Scenes generated by [`crate::synth`] with the reference line counts (default filter,
//! sigma_s = 3, median / mean): 400x400 cylinder 0.19 / 1.64, wave 0.29 / 1.92; 300x300
//! 0.29 / 2.24 and 0.72 / 2.99; 200x200 0.94 / 3.91 and 1.96 / 5.68, where the grid cells
//! shrink to ~8 px for 2.5 px strokes and crossings cover a large share of the stroke
//! pixels.

pub mod bilateral;
pub mod blur;
pub mod picture;
pub mod split;
pub mod tensor;

pub use bilateral::TensorFilter;
pub use picture::orientation_picture;

use crate::domain::Mask;
use crate::error::{Error, Result};
use crate::io::png::{GrayImage, RgbImage};
use rayon::prelude::*;

/// Standard deviation of the pre-processing blur of the curvature intensity, px (Sec. 8).
pub const SIGMA_BLUR: f64 = 1.0;
/// Permissive darkness threshold on the blurred intensity (Sec. 8).
pub const DARKNESS_THRESHOLD: f64 = 0.8;
/// Range parameter of the bilateral filter (Sec. 4).
pub const SIGMA_R: f64 = 2.0;
/// Spatial sigma of the bilateral filter, presets of Sec. 9, px.
pub const SIGMA_S_CLEAN: f64 = 3.0;
pub const SIGMA_S_DEFAULT: f64 = 13.0;
pub const SIGMA_S_SKETCHY: f64 = 23.0;
/// Standard deviation of the Gaussian that smooths the tensor into the range-kernel guide.
pub const RANGE_GUIDE_SIGMA: f64 = 1.0;
/// Largest accepted sigma_s and sigma_blur, px (the kernel grows with its square).
pub const MAX_SIGMA_PX: f64 = 200.0;
/// A sketch whose every pixel has luminance within this of white (or of black) is refused
/// as blank (or as all black).
pub const BLANK_TOLERANCE: f32 = 0.02;

/// How to read the sketch's colors.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, Default, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "lowercase")]
pub enum SketchKind {
    /// Colored if enough pixels are saturated red, gray otherwise.
    #[default]
    Auto,
    /// Red strokes are curvature lines; other dark strokes are discontinuity lines.
    Colored,
    /// Every stroke is a curvature line (the paper's published gray layers).
    Gray,
}

/// Parameters of the stroke analysis: the spec's `[strokes]` table, on top of the
/// preset's (which sets `sigma_s`).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StrokeParams {
    /// Spatial sigma of the bilateral filter, px (presets 3 / 13 / 23).
    pub sigma_s: f64,
    /// Range sigma of the bilateral filter (log-Euclidean units, see the module doc).
    pub sigma_r: f64,
    /// Pre-processing blur of the curvature intensity, px.
    pub sigma_blur: f64,
    /// Blurred intensity below which a pixel is a curvature-stroke pixel, in (0, 1].
    #[serde(rename = "threshold")]
    pub darkness_threshold: f64,
    pub sketch_kind: SketchKind,
    /// Concentration of the orientation-mode step (step 6b); 0 keeps the tangent of the
    /// dominant pass's tensor.
    pub orientation_kappa: f64,
}

impl Default for StrokeParams {
    fn default() -> Self {
        StrokeParams {
            sigma_s: SIGMA_S_DEFAULT,
            sigma_r: SIGMA_R,
            sigma_blur: SIGMA_BLUR,
            darkness_threshold: DARKNESS_THRESHOLD,
            sketch_kind: SketchKind::Auto,
            orientation_kappa: bilateral::MODE_KAPPA,
        }
    }
}

impl StrokeParams {
    /// One line per setting, for `bendfield energies` and docs/spec_reference.md.
    pub const DOCS: &'static [(&'static str, &'static str)] = &[
        (
            "sigma_s",
            "spatial sigma of the bilateral tensor filter, px (the preset's unless given: clean 3, default 13, sketchy 23)",
        ),
        ("sigma_r", "range sigma of the bilateral tensor filter"),
        ("sigma_blur", "pre-blur of the sketch, px (Sec. 8)"),
        ("threshold", "darkness threshold of stroke pixels, (0, 1]"),
        (
            "sketch_kind",
            "how colors are read: auto, colored (red = curvature, other dark = discontinuity) or gray (every stroke a curvature line)",
        ),
        (
            "orientation_kappa",
            "concentration of the orientation-mode step that removes the pull of a crossing stroke on the tangent (about a Gaussian of 1 / (2 sqrt(kappa)) rad; 13: 8 deg); 0 = the dominant pass's tensor alone",
        ),
    ];

    /// The default parameters with another spatial sigma (e.g. [`SIGMA_S_CLEAN`]).
    pub fn with_sigma_s(sigma_s: f64) -> Self {
        StrokeParams {
            sigma_s,
            ..StrokeParams::default()
        }
    }

    /// Refuses non-finite or non-positive sigmas and thresholds outside (0, 1].
    pub fn validate(&self) -> Result<()> {
        for (name, v, max) in [
            ("sigma_s", self.sigma_s, MAX_SIGMA_PX),
            ("sigma_r", self.sigma_r, f64::MAX),
            ("sigma_blur", self.sigma_blur, MAX_SIGMA_PX),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::input(format!(
                    "stroke analysis: {name} must be a finite positive number, got {v}"
                )));
            }
            if v > max {
                return Err(Error::input(format!(
                    "stroke analysis: {name} {v} px is too large (at most {max})"
                )));
            }
        }
        let k = self.orientation_kappa;
        if !(k.is_finite() && k >= 0.0) {
            return Err(Error::input(format!(
                "stroke analysis: orientation_kappa must be a finite number >= 0, got {k}"
            )));
        }
        let t = self.darkness_threshold;
        if !(t.is_finite() && t > 0.0 && t <= 1.0) {
            return Err(Error::input(format!(
                "stroke analysis: darkness_threshold must be in (0, 1], got {t}"
            )));
        }
        Ok(())
    }
}

/// The result of the stroke analysis. Per-pixel arrays are row-major, `height` x `width`.
#[derive(Debug, Clone, PartialEq)]
pub struct StrokeAnalysis {
    pub width: usize,
    pub height: usize,
    /// Stroke tangent angle in [0, pi) (x right, y up) at the constrained curvature-stroke
    /// pixels inside the mask; NaN elsewhere.
    pub theta: Vec<f64>,
    /// Constraint weight `w_i` in [0, 1] where `theta` is set; NaN elsewhere.
    pub weight: Vec<f64>,
    /// Discontinuity-stroke pixels (they leave the pixel graph).
    pub discontinuity: Vec<bool>,
    /// The kind used (never `Auto`).
    pub kind: SketchKind,
    /// Number of pixels where `theta` is set.
    pub constrained_pixels: usize,
}

/// Stroke orientations and weights of `sketch` inside `mask` (see the module doc), with
/// the bilateral filter of the paper.
pub fn analyze(
    sketch: &RgbImage,
    mask: &Mask,
    discontinuity: Option<&GrayImage>,
    params: &StrokeParams,
) -> Result<StrokeAnalysis> {
    analyze_with_filter(
        sketch,
        mask,
        discontinuity,
        params,
        TensorFilter::DominantBilateral,
    )
}

fn check_size(what: &str, w: usize, h: usize, len: usize, sw: usize, sh: usize) -> Result<()> {
    if len != w * h {
        return Err(Error::input(format!(
            "{what}: {len} values for a {w}x{h} image"
        )));
    }
    if (w, h) != (sw, sh) {
        return Err(Error::input(format!(
            "{what} is {w}x{h} but the sketch is {sw}x{sh}; they must have the same size"
        )));
    }
    Ok(())
}

/// [`analyze`] with a choice of tensor filter ([`TensorFilter::Gaussian`] is the baseline
/// the bilateral filter is compared with).
pub fn analyze_with_filter(
    sketch: &RgbImage,
    mask: &Mask,
    discontinuity: Option<&GrayImage>,
    params: &StrokeParams,
    filter: TensorFilter,
) -> Result<StrokeAnalysis> {
    params.validate()?;
    let (w, h) = (sketch.width, sketch.height);
    if w == 0 || h == 0 {
        return Err(Error::input("the sketch has zero size"));
    }
    check_size("sketch", w, h, sketch.data.len(), w, h)?;
    check_size("mask", mask.width, mask.height, mask.inside.len(), w, h)?;
    if let Some(d) = discontinuity {
        check_size("discontinuity image", d.width, d.height, d.data.len(), w, h)?;
    }
    if sketch.data.iter().any(|p| p.iter().any(|c| !c.is_finite())) {
        return Err(Error::input("the sketch has non-finite pixel values"));
    }
    if is_blank(sketch) {
        return Err(Error::input(
            "the sketch is blank (all white): there are no strokes to analyse",
        ));
    }
    if sketch
        .data
        .iter()
        .all(|p| split::luminance(p) < BLANK_TOLERANCE)
    {
        return Err(Error::input(
            "the sketch is all black: strokes cannot be told from the paper",
        ));
    }
    if mask.count() == 0 {
        return Err(Error::input(
            "the mask is empty: no pixel belongs to the object",
        ));
    }

    // 1. Split.
    let kind = match params.sketch_kind {
        SketchKind::Auto => split::detect_kind(sketch),
        k => k,
    };
    let (intensity, disc) = split::split(sketch, kind, discontinuity);

    // 2-3. Blur and select the curvature-stroke pixels.
    let blurred = blur::gaussian_blur(&intensity, w, h, params.sigma_blur);
    let thr = params.darkness_threshold as f32;
    let stroke = |i: usize| blurred[i] < thr && !disc[i];
    let anywhere = (0..w * h).filter(|&i| stroke(i)).count();
    if anywhere == 0 {
        let what = match kind {
            SketchKind::Colored => "no red curvature strokes",
            _ => "no curvature strokes (outside the discontinuity strokes)",
        };
        return Err(Error::input(format!(
            "the {} sketch has {what} darker than the threshold {}",
            kind_name(kind),
            params.darkness_threshold
        )));
    }
    let candidates: Vec<usize> = (0..w * h)
        .filter(|&i| mask.inside[i] && stroke(i))
        .collect();
    if candidates.is_empty() {
        return Err(Error::input(format!(
            "all {anywhere} curvature-stroke pixels lie outside the mask: nothing constrains \
             the field (is the mask the right one, or inverted?)"
        )));
    }

    // 4. Structure tensor; discontinuity pixels carry none.
    let (gx, gy) = tensor::gradients(&blurred, w, h);
    let mut tensors = tensor::structure_tensors(&gx, &gy);
    for (t, &d) in tensors.iter_mut().zip(&disc) {
        if d {
            *t = [0.0; 3];
        }
    }

    // 5. Guide signatures, then the filter at the candidates only.
    let range = filter != TensorFilter::Gaussian;
    let guide: Vec<[f32; 3]> = if range {
        let ch: Vec<Vec<f32>> = (0..3)
            .into_par_iter()
            .map(|k| {
                let c: Vec<f32> = tensors.iter().map(|t| t[k]).collect();
                blur::gaussian_blur(&c, w, h, RANGE_GUIDE_SIGMA)
            })
            .collect();
        (0..w * h)
            .into_par_iter()
            .with_min_len(4096)
            .map(|i| tensor::log_signature([ch[0][i], ch[1][i], ch[2][i]]))
            .collect()
    } else {
        vec![[0.0; 3]; w * h]
    };
    let sparse = bilateral::SparseTensors::new(w, h, &tensors, &guide);
    let dominant = filter == TensorFilter::DominantBilateral;
    let own: Vec<[f32; 3]> = candidates.iter().map(|&i| guide[i]).collect();
    let (s, r) = (params.sigma_s, params.sigma_r);
    let first = bilateral::filter_at(&sparse, &own, &candidates, s, r, range, dominant);
    let oriented: Vec<[f64; 3]> = if dominant {
        let centre: Vec<[f32; 3]> = first
            .iter()
            .zip(&own)
            .map(|(f, &o)| {
                if f.dominant.is_finite() {
                    tensor::stroke_signature(f.dominant)
                } else {
                    o
                }
            })
            .collect();
        bilateral::filter_at(&sparse, &centre, &candidates, s, r, true, false)
            .into_iter()
            .map(|f| f.tensor)
            .collect()
    } else {
        first.iter().map(|f| f.tensor).collect()
    };

    // 6. Tangents and weights.
    let mut theta = vec![f64::NAN; w * h];
    let mut lambda2 = vec![f64::NAN; w * h];
    let mut max_l2: f64 = 0.0;
    let mut constrained = 0;
    for ((&i, f), o) in candidates.iter().zip(&first).zip(&oriented) {
        let t = tensor::Tensor {
            xx: f.tensor[0],
            xy: f.tensor[1],
            yy: f.tensor[2],
        };
        if t.trace().is_nan() || t.trace() <= 0.0 {
            continue; // no gradient in reach: no orientation
        }
        let e = t.eigen();
        let to = tensor::Tensor {
            xx: o[0],
            xy: o[1],
            yy: o[2],
        };
        // The dominant pass may reject everything (no neighbour near the peak): keep pass 1.
        theta[i] = if to.trace() > 0.0 {
            to.eigen().minor_angle
        } else {
            e.minor_angle
        };
        lambda2[i] = e.minor;
        max_l2 = max_l2.max(e.minor);
        constrained += 1;
    }
    if constrained == 0 {
        return Err(Error::input(
            "the curvature strokes inside the mask have no orientation (uniform ink, no edges)",
        ));
    }
    // 6b. The orientation mode (the dominant filter only; the other filters are baselines).
    if dominant && params.orientation_kappa > 0.0 {
        let at: Vec<usize> = candidates
            .iter()
            .copied()
            .filter(|&i| theta[i].is_finite())
            .collect();
        let start: Vec<f64> = at.iter().map(|&i| theta[i]).collect();
        let mode = bilateral::orientation_mode(
            &sparse,
            &at,
            &start,
            s,
            params.orientation_kappa,
            bilateral::MODE_ITERATIONS,
        );
        for (&i, m) in at.iter().zip(mode) {
            if m.is_finite() {
                theta[i] = m;
            }
        }
    }
    let weight: Vec<f64> = lambda2
        .iter()
        .map(|&l| {
            if l.is_nan() {
                f64::NAN
            } else if max_l2 > 0.0 {
                (1.0 - l / max_l2).clamp(0.0, 1.0)
            } else {
                1.0
            }
        })
        .collect();
    Ok(StrokeAnalysis {
        width: w,
        height: h,
        theta,
        weight,
        discontinuity: disc,
        kind,
        constrained_pixels: constrained,
    })
}

fn kind_name(kind: SketchKind) -> &'static str {
    match kind {
        SketchKind::Colored => "colored",
        SketchKind::Gray => "gray",
        SketchKind::Auto => "auto",
    }
}

/// Converts an RGB8 buffer (`3 * width * height` bytes, e.g. a synthetic scene's sketch)
/// into an [`RgbImage`].
pub fn rgb_image_from_bytes(width: usize, height: usize, bytes: &[u8]) -> Result<RgbImage> {
    if bytes.len() != 3 * width * height {
        return Err(Error::input(format!(
            "RGB8 buffer of {} bytes for a {width}x{height} image",
            bytes.len()
        )));
    }
    Ok(RgbImage {
        width,
        height,
        data: bytes
            .chunks_exact(3)
            .map(|p| [0, 1, 2].map(|k| p[k] as f32 / 255.0))
            .collect(),
    })
}

/// Whether a sketch has no stroke at all (every pixel white within the blank tolerance).
pub fn is_blank(sketch: &crate::io::png::RgbImage) -> bool {
    sketch
        .data
        .iter()
        .all(|p| split::luminance(p) > 1.0 - BLANK_TOLERANCE)
}
