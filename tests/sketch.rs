//! Stroke orientation and weights (paper Sec. 4): accuracy on drawn strokes and on the
//! synthetic ground-truth scenes, stroke kinds, weights, determinism and input errors.
//! Every input is generated here; nothing is read from disk.

use bendfield::domain::Mask;
use bendfield::io::png::{GrayImage, RgbImage};
use bendfield::sketch::{
    analyze, analyze_with_filter, orientation_picture, rgb_image_from_bytes, SketchKind,
    StrokeAnalysis, StrokeParams, TensorFilter, SIGMA_S_CLEAN,
};
use bendfield::synth::{generate, SceneKind, SceneParams};
use std::f64::consts::{FRAC_PI_2, PI};

const STROKE_WIDTH: f64 = 2.5;

/// Angle in degrees between the undirected lines at angles `a` and `b` (radians).
fn line_angle_deg(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(PI);
    d.min(PI - d).to_degrees()
}

fn sorted(mut v: Vec<f64>) -> Vec<f64> {
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    v
}

fn quantile(sorted: &[f64], q: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

/// Anti-aliased coverage of a stroke of `width` px at distance `d` from its centre line
/// (a one-pixel box filter).
fn coverage(d: f64, width: f64) -> f64 {
    (0.5 * width + 0.5 - d).clamp(0.0, 1.0)
}

/// A white canvas on which strokes are drawn by multiplying in their ink.
struct Canvas {
    w: usize,
    h: usize,
    rgb: Vec<[f32; 3]>,
}

impl Canvas {
    fn new(w: usize, h: usize) -> Self {
        Canvas {
            w,
            h,
            rgb: vec![[1.0; 3]; w * h],
        }
    }

    /// Draws ink of color `ink` wherever `dist(col, row)` (distance to the centre line,
    /// pixels) is within the stroke.
    fn draw(&mut self, ink: [f32; 3], width: f64, dist: impl Fn(f64, f64) -> f64) {
        for r in 0..self.h {
            for c in 0..self.w {
                let a = coverage(dist(c as f64, r as f64), width) as f32;
                let p = &mut self.rgb[r * self.w + c];
                for k in 0..3 {
                    p[k] *= 1.0 - a * (1.0 - ink[k]);
                }
            }
        }
    }

    /// A segment from `p0` to `p1` ([col, row]).
    fn segment(&mut self, ink: [f32; 3], p0: [f64; 2], p1: [f64; 2]) {
        self.draw(ink, STROKE_WIDTH, |c, r| seg_dist([c, r], p0, p1));
    }

    fn image(&self) -> RgbImage {
        RgbImage {
            width: self.w,
            height: self.h,
            data: self.rgb.clone(),
        }
    }
}

fn seg_dist(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let t = (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / (dx * dx + dy * dy)).clamp(0.0, 1.0);
    let (ex, ey) = (p[0] - a[0] - t * dx, p[1] - a[1] - t * dy);
    (ex * ex + ey * ey).sqrt()
}

const BLACK: [f32; 3] = [0.0; 3];
const RED: [f32; 3] = [1.0, 0.0, 0.0];
const GRAY: [f32; 3] = [0.35; 3];

fn clean() -> StrokeParams {
    StrokeParams::with_sigma_s(SIGMA_S_CLEAN)
}

/// Errors (degrees) against `truth(col, row)` at the constrained pixels for which
/// `keep(col, row)` holds.
fn errors(
    a: &StrokeAnalysis,
    truth: impl Fn(f64, f64) -> f64,
    keep: impl Fn(f64, f64) -> bool,
) -> Vec<f64> {
    let mut e = Vec::new();
    for r in 0..a.height {
        for c in 0..a.width {
            let t = a.theta[r * a.width + c];
            if t.is_finite() && keep(c as f64, r as f64) {
                e.push(line_angle_deg(t, truth(c as f64, r as f64)));
            }
        }
    }
    sorted(e)
}

#[test]
fn straight_strokes_are_recovered_within_a_degree() {
    let (w, h) = (96, 96);
    let centre = [47.5, 47.5];
    for deg in [0.0, 17.0, 30.0, 45.0, 60.0, 90.0, 123.0, 150.0f64] {
        let a = deg.to_radians();
        // Direction in pixel coordinates: x right, rows grow downward (y up).
        let (dc, dr) = (a.cos(), -a.sin());
        let p0 = [centre[0] - 80.0 * dc, centre[1] - 80.0 * dr];
        let p1 = [centre[0] + 80.0 * dc, centre[1] + 80.0 * dr];
        for (ink, kind) in [(GRAY, SketchKind::Gray), (RED, SketchKind::Colored)] {
            let mut canvas = Canvas::new(w, h);
            canvas.segment(ink, p0, p1);
            for sigma_s in [SIGMA_S_CLEAN, 13.0] {
                let params = StrokeParams::with_sigma_s(sigma_s);
                let an = analyze(&canvas.image(), &Mask::full(w, h), None, &params).unwrap();
                assert_eq!(an.kind, kind);
                // Away from the image border, where the stroke is cut.
                let e = errors(
                    &an,
                    |_, _| a,
                    |c, r| (c - centre[0]).hypot(r - centre[1]) < 30.0,
                );
                assert!(e.len() > 150, "{deg} deg: only {} stroke pixels", e.len());
                let (med, p90, max) = (quantile(&e, 0.5), quantile(&e, 0.9), e[e.len() - 1]);
                assert!(
                    med < 0.5 && p90 < 0.5 && max < 1.0,
                    "{deg} deg, {kind:?}, sigma_s {sigma_s}: median {med:.3}, p90 {p90:.3}, max {max:.3}"
                );
            }
        }
    }
}

#[test]
fn a_ring_is_recovered_within_a_degree() {
    let (w, h) = (128, 128);
    let (cc, cr, radius) = (63.7, 64.2, 45.0);
    let mut canvas = Canvas::new(w, h);
    canvas.draw(GRAY, STROKE_WIDTH, |c, r| {
        ((c - cc).hypot(r - cr) - radius).abs()
    });
    // Tangent of the circle through the pixel: perpendicular to the radius (y up).
    let tangent = |c: f64, r: f64| (-(r - cr)).atan2(c - cc) + PI / 2.0;
    for sigma_s in [SIGMA_S_CLEAN, 13.0] {
        let an = analyze(
            &canvas.image(),
            &Mask::full(w, h),
            None,
            &StrokeParams::with_sigma_s(sigma_s),
        )
        .unwrap();
        let e = errors(&an, tangent, |_, _| true);
        assert!(e.len() > 800, "{} ring pixels", e.len());
        let (med, p90, max) = (quantile(&e, 0.5), quantile(&e, 0.9), e[e.len() - 1]);
        assert!(
            med < 0.5 && p90 < 1.0 && max < 2.0,
            "ring, sigma_s {sigma_s}: median {med:.3}, p90 {p90:.3}, max {max:.3}"
        );
    }
}

fn scene_errors(kind: SceneKind, size: usize, filter: TensorFilter) -> Vec<f64> {
    let s = generate(&SceneParams::new(kind, size, size)).unwrap();
    let img = rgb_image_from_bytes(size, size, &s.sketch_rgb).unwrap();
    let an = analyze_with_filter(&img, &s.mask, None, &clean(), filter).unwrap();
    assert_eq!(an.kind, SketchKind::Colored);
    let mut e = Vec::new();
    let mut truth_pixels = 0;
    for i in 0..size * size {
        if s.theta[i].is_finite() {
            truth_pixels += 1;
            if an.theta[i].is_finite() {
                e.push(line_angle_deg(an.theta[i], s.theta[i]));
            }
        }
        // Constraints are inside the mask and off the black lines.
        if an.theta[i].is_finite() {
            assert!(s.mask.inside[i] && !an.discontinuity[i]);
        }
    }
    // Every red-stroke pixel of the ground truth is a constraint.
    assert_eq!(
        e.len(),
        truth_pixels,
        "{kind}: constrained pixels miss the ground truth"
    );
    sorted(e)
}

#[test]
fn synthetic_scenes_match_the_true_stroke_angles() {
    // The reference scenes' size: at 200x200 the same line counts make a grid of ~8 px
    // cells where crossings dominate (numbers in the module doc of bendfield::sketch).
    for kind in [SceneKind::Cylinder, SceneKind::Wave] {
        let e = scene_errors(kind, 400, TensorFilter::DominantBilateral);
        let (med, avg) = (quantile(&e, 0.5), mean(&e));
        assert!(
            med <= 1.0 && avg <= 3.0,
            "{kind}: median {med:.3}, mean {avg:.3} deg"
        );
    }
}

#[test]
fn the_bilateral_filter_beats_the_plain_gaussian_on_synthetic_scenes() {
    for kind in [SceneKind::Cylinder, SceneKind::Wave] {
        let dom = mean(&scene_errors(kind, 300, TensorFilter::DominantBilateral));
        let bil = mean(&scene_errors(kind, 300, TensorFilter::Bilateral));
        let gau = mean(&scene_errors(kind, 300, TensorFilter::Gaussian));
        assert!(
            dom < bil && bil < gau,
            "{kind}: mean errors {dom:.3} / {bil:.3} / {gau:.3}"
        );
    }
}

#[test]
fn black_lines_are_discontinuities_not_constraints() {
    let (w, h) = (120, 100);
    let mut canvas = Canvas::new(w, h);
    canvas.segment(BLACK, [10.0, 20.0], [110.0, 80.0]);
    canvas.segment(RED, [10.0, 70.0], [110.0, 30.0]);
    let img = canvas.image();
    let an = analyze(&img, &Mask::full(w, h), None, &clean()).unwrap();
    assert_eq!(an.kind, SketchKind::Colored);
    let black_dist = |c: f64, r: f64| seg_dist([c, r], [10.0, 20.0], [110.0, 80.0]);
    let red_dist = |c: f64, r: f64| seg_dist([c, r], [10.0, 70.0], [110.0, 30.0]);
    let mut flagged = 0;
    for r in 0..h {
        for c in 0..w {
            let i = r * w + c;
            let (bd, rd) = (black_dist(c as f64, r as f64), red_dist(c as f64, r as f64));
            if bd < 0.5 {
                assert!(
                    an.discontinuity[i],
                    "black centre line at [{c}, {r}] not flagged"
                );
                assert!(an.theta[i].is_nan());
                flagged += 1;
            }
            if an.discontinuity[i] {
                assert!(
                    bd < 2.0,
                    "[{c}, {r}] flagged {bd:.2} px from the black line"
                );
            }
            // Constraints only on the red stroke, never on the black one.
            if an.theta[i].is_finite() {
                assert!(
                    rd < 3.5,
                    "constraint at [{c}, {r}], {rd:.2} px from the red stroke"
                );
            }
        }
    }
    assert!(flagged > 80);
    // Along the red stroke, away from the crossing, the angle is the red one.
    let red_angle = (40.0f64).atan2(100.0); // rises to the right by 40 rows over 100 columns
    let e = errors(
        &an,
        |_, _| red_angle,
        |c, r| red_dist(c, r) < 1.0 && black_dist(c, r) > 12.0,
    );
    assert!(
        quantile(&e, 0.5) < 1.0 && quantile(&e, 0.9) < 2.0,
        "{:?}",
        &e[e.len() - 5..]
    );

    // With only black lines there is no curvature stroke at all.
    let mut only_black = Canvas::new(w, h);
    only_black.segment(BLACK, [10.0, 20.0], [110.0, 80.0]);
    let params = StrokeParams {
        sketch_kind: SketchKind::Colored,
        ..clean()
    };
    let err = analyze(&only_black.image(), &Mask::full(w, h), None, &params).unwrap_err();
    assert!(
        err.to_string().contains("no red curvature strokes"),
        "{err}"
    );
}

#[test]
fn synthetic_scene_black_lines_are_flagged() {
    let s = generate(&SceneParams::new(SceneKind::Cylinder, 160, 160)).unwrap();
    let img = rgb_image_from_bytes(160, 160, &s.sketch_rgb).unwrap();
    let an = analyze(&img, &s.mask, None, &clean()).unwrap();
    for (i, p) in s.sketch_rgb.chunks_exact(3).enumerate() {
        let black = p.iter().all(|&v| v < 60);
        if black {
            assert!(an.discontinuity[i] && an.theta[i].is_nan());
        }
        if an.discontinuity[i] {
            assert!(p.iter().all(|&v| v < 128), "pixel {i} {p:?} flagged");
        }
    }
    assert!(an.discontinuity.iter().filter(|&&d| d).count() > 300);
}

#[test]
fn gray_sketches_treat_every_stroke_as_curvature() {
    let (w, h) = (100, 100);
    let mut canvas = Canvas::new(w, h);
    canvas.segment(BLACK, [10.0, 30.0], [90.0, 30.0]);
    canvas.segment(GRAY, [10.0, 70.0], [90.0, 60.0]);
    let img = canvas.image();
    let an = analyze(&img, &Mask::full(w, h), None, &clean()).unwrap();
    assert_eq!(an.kind, SketchKind::Gray);
    assert!(an.discontinuity.iter().all(|&d| !d));
    // Both strokes carry constraints.
    let on = |row: usize| {
        (20..80)
            .filter(|&c| an.theta[row * w + c].is_finite())
            .count()
    };
    assert_eq!(on(30), 60);
    assert!(on(65) > 0);
    let e = errors(
        &an,
        |_, _| 0.0,
        |c, r| (r - 30.0).abs() < 1.0 && (20.0..80.0).contains(&c),
    );
    assert!(
        e[e.len() - 1] < 1.0,
        "black stroke, max error {}",
        e[e.len() - 1]
    );

    // Forcing the colored reading: no red ink, so no curvature strokes.
    let forced = StrokeParams {
        sketch_kind: SketchKind::Colored,
        ..clean()
    };
    assert!(analyze(&img, &Mask::full(w, h), None, &forced).is_err());
    // Forcing gray on a colored sketch: the red stroke is still ink, and so is the black.
    let mut colored = Canvas::new(w, h);
    colored.segment(RED, [10.0, 70.0], [90.0, 60.0]);
    colored.segment(BLACK, [10.0, 30.0], [90.0, 30.0]);
    let gray = StrokeParams {
        sketch_kind: SketchKind::Gray,
        ..clean()
    };
    let an = analyze(&colored.image(), &Mask::full(w, h), None, &gray).unwrap();
    assert_eq!(an.kind, SketchKind::Gray);
    assert!(an.theta[30 * w + 50].is_finite() && !an.discontinuity[30 * w + 50]);
    let auto = analyze(&colored.image(), &Mask::full(w, h), None, &clean()).unwrap();
    assert_eq!(auto.kind, SketchKind::Colored);
    assert!(auto.theta[30 * w + 50].is_nan() && auto.discontinuity[30 * w + 50]);
}

#[test]
fn a_discontinuity_image_removes_strokes_from_the_constraints() {
    let (w, h) = (100, 100);
    let mut canvas = Canvas::new(w, h);
    canvas.segment(GRAY, [10.0, 30.0], [90.0, 30.0]);
    canvas.segment(GRAY, [10.0, 70.0], [90.0, 70.0]);
    // The discontinuity layer marks the upper stroke.
    let mut disc = Canvas::new(w, h);
    disc.segment(BLACK, [10.0, 30.0], [90.0, 30.0]);
    let disc = GrayImage {
        width: w,
        height: h,
        data: disc.rgb.iter().map(|p| p[0]).collect(),
    };
    let an = analyze(&canvas.image(), &Mask::full(w, h), Some(&disc), &clean()).unwrap();
    assert!(an.discontinuity[30 * w + 50] && an.theta[30 * w + 50].is_nan());
    assert!(!an.discontinuity[70 * w + 50] && an.theta[70 * w + 50].is_finite());
    let e = errors(
        &an,
        |_, _| 0.0,
        |c, r| (r - 70.0).abs() < 1.0 && (20.0..80.0).contains(&c),
    );
    assert!(e.len() >= 60 && e[e.len() - 1] < 1.0);
}

#[test]
fn weights_are_in_unit_range_and_low_at_crossings_and_junctions() {
    let (w, h) = (120, 120);
    let mut canvas = Canvas::new(w, h);
    // A crossing at (40, 40) and a T junction at (80, 90).
    canvas.segment(GRAY, [10.0, 40.0], [70.0, 40.0]);
    canvas.segment(GRAY, [40.0, 10.0], [40.0, 70.0]);
    canvas.segment(GRAY, [50.0, 90.0], [110.0, 90.0]);
    canvas.segment(GRAY, [80.0, 90.0], [80.0, 115.0]);
    for sigma_s in [SIGMA_S_CLEAN, 13.0] {
        let params = StrokeParams::with_sigma_s(sigma_s);
        let an = analyze(&canvas.image(), &Mask::full(w, h), None, &params).unwrap();
        let mut max_w: f64 = 0.0;
        let mut min_w: f64 = 1.0;
        for i in 0..w * h {
            assert_eq!(an.theta[i].is_finite(), an.weight[i].is_finite());
            if an.weight[i].is_finite() {
                assert!((0.0..=1.0).contains(&an.weight[i]));
                assert!((0.0..PI).contains(&an.theta[i]));
                max_w = max_w.max(an.weight[i]);
                min_w = min_w.min(an.weight[i]);
            }
        }
        assert_eq!(
            an.constrained_pixels,
            an.theta.iter().filter(|t| t.is_finite()).count()
        );
        assert!(
            min_w < 0.05,
            "some pixel has the largest minor eigenvalue (weight 0)"
        );
        let wt = |c: usize, r: usize| an.weight[r * w + c];
        // Straight parts, far (> 3 sigma_s) from every junction and end where possible.
        let straight = [(25, 40), (40, 25), (95, 90)];
        let junctions = [(40, 40), (80, 90)];
        for &(jc, jr) in &junctions {
            for &(sc, sr) in &straight {
                assert!(
                    wt(jc, jr) + 0.25 < wt(sc, sr),
                    "sigma_s {sigma_s}: junction [{jc}, {jr}] weight {:.3} vs straight [{sc}, {sr}] {:.3}",
                    wt(jc, jr),
                    wt(sc, sr)
                );
            }
        }
        for &(sc, sr) in &straight {
            assert!(
                wt(sc, sr) > 0.9,
                "straight [{sc}, {sr}] weight {:.3}",
                wt(sc, sr)
            );
        }
        // The crossing is the least reliable place.
        assert!(wt(40, 40) < 0.1 && wt(40, 40) <= wt(80, 90));
    }
}

/// A 120x120 canvas with two straight gray strokes through its centre at angles `a1`, `a2`
/// (radians, y up): the canvas, stroke 1's end points and the crossing point.
fn crossing_strokes(a1: f64, a2: f64) -> (Canvas, [[f64; 2]; 2], [f64; 2]) {
    let mut canvas = Canvas::new(120, 120);
    let c0 = [60.0, 60.0];
    let ends = |a: f64| {
        let (dc, dr) = (a.cos(), -a.sin());
        (
            [c0[0] - 70.0 * dc, c0[1] - 70.0 * dr],
            [c0[0] + 70.0 * dc, c0[1] + 70.0 * dr],
        )
    };
    let ((p0, p1), (q0, q1)) = (ends(a1), ends(a2));
    canvas.segment(GRAY, p0, p1);
    canvas.segment(GRAY, q0, q1);
    (canvas, [p0, p1], c0)
}

#[test]
fn crossing_strokes_keep_their_own_directions() {
    // Two strokes crossing at 60 degrees: near the crossing each keeps its direction.
    let (a1, a2) = (10.0f64.to_radians(), 70.0f64.to_radians());
    let (canvas, [p0, p1], c0) = crossing_strokes(a1, a2);
    let an = analyze(&canvas.image(), &Mask::full(120, 120), None, &clean()).unwrap();
    // Pixels on stroke 1's centre line, 4 to 25 px from the crossing.
    let e = errors(
        &an,
        |_, _| a1,
        |c, r| {
            let d = (c - c0[0]).hypot(r - c0[1]);
            seg_dist([c, r], p0, p1) < 0.7 && (4.0..25.0).contains(&d)
        },
    );
    assert!(e.len() > 30);
    assert!(quantile(&e, 0.5) < 1.0 && quantile(&e, 0.9) < 3.0, "{e:?}");
}

/// Signed tangent error (degrees, positive toward the other stroke) at the pixels of
/// stroke 1's centre line whose distance to the crossing of the two strokes of
/// [`crossing_strokes`] lies in `ring` (px), for stroke parameters `p`.
fn crossing_bias(a1: f64, a2: f64, ring: std::ops::Range<f64>, p: &StrokeParams) -> Vec<f64> {
    let (w, h) = (120, 120);
    let (canvas, [p0, p1], c0) = crossing_strokes(a1, a2);
    let an = analyze(&canvas.image(), &Mask::full(w, h), None, p).unwrap();
    let toward = (a2 - a1).signum();
    let mut out = Vec::new();
    for r in 0..h {
        for c in 0..w {
            let (x, y) = (c as f64, r as f64);
            let t = an.theta[r * w + c];
            let d = (x - c0[0]).hypot(y - c0[1]);
            if t.is_finite() && seg_dist([x, y], p0, p1) < 0.7 && ring.contains(&d) {
                let e = (t - a1 + FRAC_PI_2).rem_euclid(PI) - FRAC_PI_2;
                out.push(e.to_degrees() * toward);
            }
        }
    }
    out
}

#[test]
fn the_orientation_mode_removes_the_pull_of_a_crossing_stroke() {
    // The dominant pass's tensor mean still takes in the corners of a crossing (diagonal
    // gradients) and leans the tangent toward the crossing stroke, which skews the cross
    // field; the mode step follows the stroke's own direction.
    let off = StrokeParams {
        orientation_kappa: 0.0,
        ..clean()
    };
    // Crossings at 45, 60 and 65 deg; the ring 4-10 px from the crossing point, outside
    // the ink the two strokes share (inside it the tangent is not defined).
    for (a1, a2) in [(0.0f64, 45.0f64), (10.0, 70.0), (100.0, 35.0)] {
        let (a1, a2) = (a1.to_radians(), a2.to_radians());
        let before = mean(&crossing_bias(a1, a2, 4.0..10.0, &off));
        let after = crossing_bias(a1, a2, 4.0..10.0, &clean());
        assert!(after.len() >= 10, "{} pixels", after.len());
        let after = mean(&after);
        assert!(
            before > 1.0 && after.abs() < 0.5 * before,
            "crossing {:.0}/{:.0} deg: bias {before:.2} deg without the mode, {after:.2} with it",
            a1.to_degrees(),
            a2.to_degrees()
        );
    }
    // A right-angle crossing has no pull either way, and the mode does not add one.
    let square = mean(&crossing_bias(0.17, 0.17 + FRAC_PI_2, 4.0..10.0, &clean()));
    assert!(
        square.abs() < 0.3,
        "right-angle crossing: bias {square:.2} deg"
    );
}

#[test]
fn analysis_is_deterministic_and_thread_count_independent() {
    let s = generate(&SceneParams::new(SceneKind::Wave, 160, 160)).unwrap();
    let img = rgb_image_from_bytes(160, 160, &s.sketch_rgb).unwrap();
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| analyze(&img, &s.mask, None, &StrokeParams::default()).unwrap())
    };
    let (a, b, c) = (run(2), run(2), run(1));
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    for other in [&b, &c] {
        assert_eq!(bits(&a.theta), bits(&other.theta));
        assert_eq!(bits(&a.weight), bits(&other.weight));
        assert_eq!(a.discontinuity, other.discontinuity);
        assert_eq!(a.constrained_pixels, other.constrained_pixels);
    }
    assert_eq!(orientation_picture(&img, &a), orientation_picture(&img, &c));
}

#[test]
fn orientation_picture_has_the_image_size_and_colors_the_analysed_pixels() {
    let (w, h) = (80, 60);
    let mut canvas = Canvas::new(w, h);
    canvas.segment(GRAY, [5.0, 30.0], [75.0, 30.0]);
    let img = canvas.image();
    let an = analyze(&img, &Mask::full(w, h), None, &clean()).unwrap();
    let pic = orientation_picture(&img, &an);
    assert_eq!(pic.len(), 3 * w * h);
    // Untouched paper stays light gray; a horizontal stroke (theta 0) is red-hued.
    let px = |c: usize, r: usize| &pic[3 * (r * w + c)..3 * (r * w + c) + 3];
    assert!(px(40, 5).iter().all(|&v| v > 200) && px(40, 5)[0] == px(40, 5)[1]);
    let p = px(41, 30);
    assert!(p[0] > 150 && p[1] < 80 && p[2] < 80, "{p:?}");
}

fn expect_err(r: bendfield::Result<StrokeAnalysis>, needles: &[&str]) {
    let msg = match r {
        Ok(_) => panic!("expected an error containing {needles:?}"),
        Err(e) => e.to_string(),
    };
    for n in needles {
        assert!(msg.contains(n), "'{msg}' lacks '{n}'");
    }
}

#[test]
fn bad_inputs_are_errors() {
    let (w, h) = (64, 48);
    let mut canvas = Canvas::new(w, h);
    canvas.segment(RED, [5.0, 20.0], [60.0, 25.0]);
    let img = canvas.image();
    let full = Mask::full(w, h);
    let p = clean();
    // Sizes.
    expect_err(
        analyze(&img, &Mask::full(32, 48), None, &p),
        &["32x48", "64x48"],
    );
    let small = GrayImage {
        width: 64,
        height: 40,
        data: vec![1.0; 64 * 40],
    };
    expect_err(
        analyze(&img, &full, Some(&small), &p),
        &["discontinuity", "64x40", "64x48"],
    );
    // Blank and black sketches.
    let white = Canvas::new(w, h).image();
    expect_err(analyze(&white, &full, None, &p), &["blank"]);
    let black = RgbImage {
        width: w,
        height: h,
        data: vec![[0.0; 3]; w * h],
    };
    expect_err(analyze(&black, &full, None, &p), &["black"]);
    // Curvature strokes only outside the mask (the mask is the lower half).
    let lower = Mask::new(w, h, (0..w * h).map(|i| i / w >= 36).collect());
    expect_err(analyze(&img, &lower, None, &p), &["outside the mask"]);
    expect_err(
        analyze(&img, &Mask::new(w, h, vec![false; w * h]), None, &p),
        &["mask"],
    );
    // Parameters.
    for bad in [f64::NAN, 0.0, -3.0, f64::INFINITY] {
        for which in 0..3 {
            let mut q = p.clone();
            let name = match which {
                0 => {
                    q.sigma_s = bad;
                    "sigma_s"
                }
                1 => {
                    q.sigma_r = bad;
                    "sigma_r"
                }
                _ => {
                    q.sigma_blur = bad;
                    "sigma_blur"
                }
            };
            expect_err(analyze(&img, &full, None, &q), &[name]);
        }
    }
    for t in [0.0, -0.5, 1.5, f64::NAN] {
        let q = StrokeParams {
            darkness_threshold: t,
            ..p.clone()
        };
        expect_err(analyze(&img, &full, None, &q), &["darkness_threshold"]);
    }
    // A buffer that does not match its declared size.
    let short = RgbImage {
        width: w,
        height: h,
        data: vec![[1.0; 3]; 10],
    };
    assert!(analyze(&short, &full, None, &p).is_err());
    assert!(rgb_image_from_bytes(4, 4, &[0u8; 47]).is_err());
}

#[test]
fn defaults_are_the_papers() {
    let p = StrokeParams::default();
    assert_eq!(
        (
            p.sigma_s,
            p.sigma_r,
            p.sigma_blur,
            p.darkness_threshold,
            p.sketch_kind
        ),
        (13.0, 2.0, 1.0, 0.8, SketchKind::Auto)
    );
}

#[test]
fn the_orientation_mode_is_on_by_default_and_checked() {
    assert_eq!(
        StrokeParams::default().orientation_kappa,
        bendfield::sketch::bilateral::MODE_KAPPA
    );
    let s = generate(&SceneParams::new(SceneKind::Wave, 64, 64)).unwrap();
    let img = rgb_image_from_bytes(64, 64, &s.sketch_rgb).unwrap();
    for k in [-1.0, f64::NAN, f64::INFINITY] {
        let p = StrokeParams {
            orientation_kappa: k,
            ..clean()
        };
        expect_err(analyze(&img, &s.mask, None, &p), &["orientation_kappa"]);
    }
}
