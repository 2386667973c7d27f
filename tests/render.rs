//! Hatching and shading pictures: geometry of the traced strokes, masks, determinism, and
//! the brightness and colors of shading and normal maps. Inputs are generated here.

use bendfield::render::glyphs::faded_background;
use bendfield::render::hatching::{
    hatching, trace_strokes, HatchingStyle, SingularityMark, Stroke, MAX_TURN_DEG, SEED_SEPARATION,
    STEP,
};
use bendfield::render::shading::{normal_map, shading, Light};

const NAN2: [f32; 2] = [f32::NAN, f32::NAN];

fn constant_field(n: usize) -> (Vec<[f32; 2]>, Vec<[f32; 2]>) {
    (vec![[1.0, 0.0]; n], vec![[0.0, 1.0]; n])
}

fn white(n: usize) -> Vec<[f32; 3]> {
    vec![[1.0, 1.0, 1.0]; n]
}

/// A +1/4 singularity at (cx, cy) (image coordinates): alpha = atan2(y - cy, x - cx) / 4
/// with y up, u at angle alpha, v at alpha + pi/2. The atan2 branch cut (left of the centre)
/// is a permutation of the cross: u on one side is v on the other.
fn quarter_field(w: usize, h: usize, cx: f64, cy: f64) -> (Vec<[f32; 2]>, Vec<[f32; 2]>) {
    let mut u = Vec::with_capacity(w * h);
    let mut v = Vec::with_capacity(w * h);
    for r in 0..h {
        for c in 0..w {
            let a = (cy - r as f64).atan2(c as f64 - cx) / 4.0;
            let b = a + std::f64::consts::FRAC_PI_2;
            u.push([a.cos() as f32, a.sin() as f32]);
            v.push([b.cos() as f32, b.sin() as f32]);
        }
    }
    (u, v)
}

/// Circles around (cx, cy) (u tangent, v radial) inside a disc of `radius`, NaN outside.
fn circular_field(w: usize, h: usize, radius: f64) -> (Vec<[f32; 2]>, Vec<[f32; 2]>) {
    let (cx, cy) = (w as f64 / 2.0, h as f64 / 2.0);
    let mut u = Vec::with_capacity(w * h);
    let mut v = Vec::with_capacity(w * h);
    for r in 0..h {
        for c in 0..w {
            let (x, y) = (c as f64 - cx, cy - r as f64);
            let d = (x * x + y * y).sqrt();
            if d > radius || d < 1e-9 {
                u.push(NAN2);
                v.push(NAN2);
            } else {
                u.push([(-y / d) as f32, (x / d) as f32]);
                v.push([(x / d) as f32, (y / d) as f32]);
            }
        }
    }
    (u, v)
}

/// Pixels where the hatching differs from the faded background.
fn ink_pixels(out: &[u8], bg: &[u8], w: usize) -> Vec<(usize, usize)> {
    (0..out.len() / 3)
        .filter(|&i| out[3 * i..3 * i + 3] != bg[3 * i..3 * i + 3])
        .map(|i| (i % w, i / w))
        .collect()
}

fn assert_no_jumps(strokes: &[Stroke]) {
    let cos_max = MAX_TURN_DEG.to_radians().cos();
    for s in strokes {
        assert!(s.points.len() >= 2);
        let segs: Vec<[f64; 2]> = s
            .points
            .windows(2)
            .map(|p| [p[1][0] - p[0][0], p[1][1] - p[0][1]])
            .collect();
        for d in &segs {
            let len = (d[0] * d[0] + d[1] * d[1]).sqrt();
            assert!((len - STEP).abs() < 1e-6, "step of {len} px");
        }
        for d in segs.windows(2) {
            let c = (d[0][0] * d[1][0] + d[0][1] * d[1][1]) / (STEP * STEP);
            assert!(
                c >= cos_max - 1e-9,
                "a stroke turns by {} deg in one step",
                c.acos().to_degrees()
            );
        }
    }
}

#[test]
fn constant_field_gives_axis_aligned_lines_only() {
    let (w, h) = (64, 48);
    let (u, v) = constant_field(w * h);
    let style = HatchingStyle::default();
    let strokes = trace_strokes(w, h, &u, &v, &style);
    assert!(strokes.iter().any(|s| s.family == 0) && strokes.iter().any(|s| s.family == 1));
    for s in &strokes {
        let axis = if s.family == 0 { 1 } else { 0 }; // u horizontal: rows constant
        let first = s.points[0][axis];
        assert!(
            s.points.iter().all(|p| (p[axis] - first).abs() < 1e-9),
            "family {} bends",
            s.family
        );
    }
    // Long lines (Jobard-Lefer): on a constant field every line spans the image, border to
    // border, less the steps lost at the ends.
    for s in &strokes {
        let len = (s.points.len() - 1) as f64 * STEP;
        let span = if s.family == 0 { w } else { h } as f64;
        assert!(len > span - 3.0, "a line of {len} px on a {span} px span");
    }
    // Evenly spaced: neighbouring parallel lines one spacing apart (within the jitter).
    for family in 0..2 {
        let axis = if family == 0 { 1 } else { 0 };
        let mut at: Vec<f64> = strokes
            .iter()
            .filter(|s| s.family == family)
            .map(|s| s.points[0][axis])
            .collect();
        at.sort_by(f64::total_cmp);
        for gap in at.windows(2).map(|p| p[1] - p[0]) {
            assert!(
                gap > SEED_SEPARATION * style.spacing - 1e-9 && gap < 1.6 * style.spacing,
                "family {family}: lines {gap:.2} px apart at spacing {}",
                style.spacing
            );
        }
    }
    // A length limit still holds when asked for.
    let short = HatchingStyle {
        length: 20.0,
        ..style.clone()
    };
    for s in trace_strokes(w, h, &u, &v, &short) {
        assert!((s.points.len() - 1) as f64 * STEP <= 20.0 + 1e-9);
    }

    let sketch = white(w * h);
    let out = hatching(w, h, &sketch, &u, &v, &[], &style);
    assert_eq!(out.len(), 3 * w * h);
    let bg = faded_background(&sketch);
    let ink = ink_pixels(&out, &bg, w);
    assert!(ink.len() > w * h / 10, "too little ink: {}", ink.len());
    // Every inked pixel lies within ~1 px of a horizontal or vertical stroke.
    for &(c, r) in &ink {
        let (x, y) = (c as f64, r as f64);
        let near = strokes.iter().any(|s| {
            let (a, b) = (s.points[0], s.points[s.points.len() - 1]);
            let (lo_x, hi_x) = (a[0].min(b[0]) - 1.1, a[0].max(b[0]) + 1.1);
            let (lo_y, hi_y) = (a[1].min(b[1]) - 1.1, a[1].max(b[1]) + 1.1);
            x >= lo_x && x <= hi_x && y >= lo_y && y <= hi_y
        });
        assert!(near, "ink at ({c}, {r}) far from every stroke");
    }
    // Dark pixels (well covered) sit within one pixel of a stroke's row or column.
    for &(c, r) in &ink {
        let p = 3 * (r * w + c);
        if out[p..p + 3].iter().map(|&b| b as u32).sum::<u32>() > 3 * 120 {
            continue;
        }
        let on_line = strokes.iter().any(|s| {
            let axis = if s.family == 0 { 1 } else { 0 };
            let q = if axis == 1 { r as f64 } else { c as f64 };
            (s.points[0][axis] - q).abs() <= 1.0
        });
        assert!(on_line, "dark pixel ({c}, {r}) off the traced rows/cols");
    }
}

#[test]
fn lines_stop_at_the_mask_border_and_skip_nan() {
    let (w, h) = (80, 60);
    let (mut u, mut v) = constant_field(w * h);
    // Mask: the left 50 columns, minus a 6x6 hole of NaN in the middle.
    let inside = |c: usize, r: usize| c < 50 && !((20..26).contains(&c) && (27..33).contains(&r));
    for r in 0..h {
        for c in 0..w {
            if !inside(c, r) {
                u[r * w + c] = NAN2;
                v[r * w + c] = NAN2;
            }
        }
    }
    let style = HatchingStyle::default();
    let strokes = trace_strokes(w, h, &u, &v, &style);
    assert!(!strokes.is_empty());
    for s in &strokes {
        for p in &s.points {
            let (c, r) = (p[0].round() as usize, p[1].round() as usize);
            assert!(
                inside(c, r),
                "stroke point ({}, {}) outside the mask",
                p[0],
                p[1]
            );
        }
    }
    // Some horizontal strokes run up to the right border of the mask.
    assert!(strokes
        .iter()
        .any(|s| s.family == 0 && s.points.iter().any(|p| p[0] > 48.5)));

    let mut sketch = white(w * h);
    sketch[5] = [0.0, 0.0, 0.0];
    let out = hatching(w, h, &sketch, &u, &v, &[], &style);
    let bg = faded_background(&sketch);
    let ink = ink_pixels(&out, &bg, w);
    assert!(!ink.is_empty());
    for &(c, r) in &ink {
        assert!(inside(c, r), "ink outside the mask at ({c}, {r})");
    }
}

#[test]
fn nan_everywhere_gives_the_faded_sketch() {
    let (w, h) = (20, 10);
    let u = vec![NAN2; w * h];
    let sketch: Vec<[f32; 3]> = (0..w * h)
        .map(|i| [(i % 7) as f32 / 7.0, 0.5, 1.0])
        .collect();
    let out = hatching(w, h, &sketch, &u, &u, &[], &HatchingStyle::default());
    assert_eq!(out, faded_background(&sketch));
}

#[test]
fn quarter_singularity_renders_without_jumps() {
    let (w, h) = (128, 128);
    let (cx, cy) = (63.3, 64.6);
    let (u, v) = quarter_field(w, h, cx, cy);
    let style = HatchingStyle::default();
    let strokes = trace_strokes(w, h, &u, &v, &style);
    // Long lines covering the picture: two families of lines one spacing apart make
    // about 2 w h / spacing pixels of line in all.
    let total: f64 = strokes
        .iter()
        .map(|s| (s.points.len() - 1) as f64 * STEP)
        .sum();
    let full = 2.0 * (w * h) as f64 / style.spacing;
    assert!(
        total > 0.6 * full,
        "{total:.0} px of lines, {full:.0} expected"
    );
    assert_no_jumps(&strokes);
    // Lines cross the permutation (the branch cut left of the centre) smoothly.
    let crossing = strokes.iter().any(|s| {
        s.points
            .windows(2)
            .any(|p| p[0][0] < cx - 5.0 && (p[0][1] - cy) * (p[1][1] - cy) < 0.0)
    });
    assert!(
        crossing,
        "no stroke crosses the branch cut of the singularity"
    );
    let marks = [SingularityMark {
        x: cx,
        y: cy,
        index: 0.25,
    }];
    let out = hatching(w, h, &white(w * h), &u, &v, &marks, &style);
    assert_eq!(out.len(), 3 * w * h);
    // The disc's centre is red, its outline white.
    let at = |c: usize, r: usize| {
        let p = 3 * (r * w + c);
        [out[p], out[p + 1], out[p + 2]]
    };
    let centre = at(cx.round() as usize, cy.round() as usize);
    assert!(
        centre[0] > 180 && centre[1] < 80 && centre[2] < 80,
        "{centre:?}"
    );
    let rim = at((cx + 5.0).round() as usize, cy.round() as usize);
    assert!(rim.iter().all(|&b| b > 200), "{rim:?}");
}

#[test]
fn negative_singularity_is_blue() {
    let (w, h) = (32, 32);
    let (u, v) = constant_field(w * h);
    let marks = [SingularityMark {
        x: 10.0,
        y: 20.0,
        index: -0.25,
    }];
    let out = hatching(
        w,
        h,
        &white(w * h),
        &u,
        &v,
        &marks,
        &HatchingStyle::default(),
    );
    let p = 3 * (20 * w + 10);
    assert!(out[p + 2] > 180 && out[p] < 80, "{:?}", &out[p..p + 3]);
}

#[test]
fn hatching_is_deterministic() {
    let (w, h) = (96, 80);
    let (u, v) = quarter_field(w, h, 40.0, 30.0);
    let sketch: Vec<[f32; 3]> = (0..w * h)
        .map(|i| {
            if i % 13 == 0 {
                [0.2, 0.2, 0.2]
            } else {
                [1.0, 1.0, 1.0]
            }
        })
        .collect();
    let marks = [SingularityMark {
        x: 40.0,
        y: 30.0,
        index: 0.25,
    }];
    let style = HatchingStyle::default();
    let a = hatching(w, h, &sketch, &u, &v, &marks, &style);
    let b = hatching(w, h, &sketch, &u, &v, &marks, &style);
    assert_eq!(a, b);
    assert_eq!(
        trace_strokes(w, h, &u, &v, &style),
        trace_strokes(w, h, &u, &v, &style)
    );
}

#[test]
fn free_length_vectors_are_normalized() {
    let (w, h) = (40, 40);
    let u = vec![[3.0, 0.0]; w * h];
    let v = vec![[0.0, 0.2]; w * h];
    let (u1, v1) = constant_field(w * h);
    let style = HatchingStyle::default();
    assert_eq!(
        trace_strokes(w, h, &u, &v, &style),
        trace_strokes(w, h, &u1, &v1, &style)
    );
}

#[cfg(not(debug_assertions))]
#[test]
fn mismatched_sizes_give_a_blank_picture_in_release() {
    let (u, v) = constant_field(10);
    let out = hatching(8, 8, &white(64), &u, &v, &[], &HatchingStyle::default());
    assert_eq!(out, vec![255; 3 * 64]);
    assert!(trace_strokes(8, 8, &u, &v, &HatchingStyle::default()).is_empty());
    assert_eq!(
        shading(8, 8, &[[0.0, 0.0, 1.0]; 3], &white(64), &Light::default()),
        vec![255; 192]
    );
    assert_eq!(normal_map(8, 8, &[[0.0, 0.0, 1.0]; 3]), vec![255; 192]);
}

#[cfg(debug_assertions)]
#[test]
#[should_panic]
fn mismatched_sizes_trip_a_debug_assert() {
    let (u, v) = constant_field(10);
    hatching(8, 8, &white(64), &u, &v, &[], &HatchingStyle::default());
}

#[test]
fn shading_is_brighter_facing_the_light() {
    let light = Light::default();
    let l = light.direction;
    let len = (l[0] * l[0] + l[1] * l[1] + l[2] * l[2]).sqrt();
    let toward = [
        (l[0] / len) as f32,
        (l[1] / len) as f32,
        (l[2] / len) as f32,
    ];
    let away = [0.7, -0.7, 0.1]; // lower right, facing away from the upper left light
    let normals = [toward, [0.0, 0.0, 1.0], away, [f32::NAN; 3]];
    let sketch = [
        [1.0, 1.0, 1.0],
        [1.0, 1.0, 1.0],
        [1.0, 1.0, 1.0],
        [0.3, 0.6, 0.9],
    ];
    let out = shading(4, 1, &normals, &sketch, &light);
    let lum = |i: usize| out[3 * i..3 * i + 3].iter().map(|&b| b as u32).sum::<u32>();
    assert!(lum(0) > lum(1) && lum(1) > lum(2), "{out:?}");
    // Facing away: the ambient term only.
    let amb = (255.0 * light.ambient * light.albedo[0]).round() as i32;
    assert!((out[6] as i32 - amb).abs() <= 1, "{} vs {amb}", out[6]);
    // NaN: the sketch.
    assert_eq!(&out[9..12], &[77, 153, 230]);
    // The sketch multiplies the shading: a black stroke stays black.
    let out = shading(1, 1, &[toward], &[[0.0, 0.0, 0.0]], &light);
    assert_eq!(out, vec![0, 0, 0]);
}

#[test]
fn normal_map_colors() {
    let normals = [
        [0.0, 0.0, 1.0],
        [1.0, 0.0, 0.0],
        [0.0, -2.0, 0.0],
        [f32::NAN; 3],
        [0.0; 3],
    ];
    let out = normal_map(5, 1, &normals);
    assert_eq!(&out[0..3], &[128, 128, 255]);
    assert_eq!(&out[3..6], &[255, 128, 128]);
    assert_eq!(&out[6..9], &[128, 0, 128]);
    assert_eq!(&out[9..15], &[255; 6]);
}

/// A sketch for the pictures: white paper with a dark outline circle and a few red strokes.
fn demo_sketch(w: usize, h: usize, radius: f64) -> Vec<[f32; 3]> {
    let (cx, cy) = (w as f64 / 2.0, h as f64 / 2.0);
    (0..w * h)
        .map(|i| {
            let (x, y) = ((i % w) as f64 - cx, (i / w) as f64 - cy);
            let d = (x * x + y * y).sqrt();
            if (d - radius).abs() < 1.2 {
                [0.05, 0.05, 0.05]
            } else if ((d - 0.6 * radius).abs() < 0.9) && x > 0.0 {
                [0.85, 0.1, 0.1]
            } else {
                [1.0, 1.0, 1.0]
            }
        })
        .collect()
}

/// Writes /tmp/bendfield_hatching_circles.png, /tmp/bendfield_hatching_quarter.png,
/// /tmp/bendfield_hatching_pair_gray.png,
/// /tmp/bendfield_shading_sphere.png and /tmp/bendfield_normals_sphere.png, to look at.
#[test]
#[ignore]
fn write_pictures() {
    use bendfield::io::png::write_rgb8;
    use std::path::Path;
    let (w, h) = (256, 256);
    let style = HatchingStyle::default();
    let radius = 120.0;
    let sketch = demo_sketch(w, h, radius);
    let (u, v) = circular_field(w, h, radius);
    let out = hatching(w, h, &sketch, &u, &v, &[], &style);
    write_rgb8(Path::new("/tmp/bendfield_hatching_circles.png"), w, h, &out).unwrap();

    let (cx, cy) = (128.0, 128.0);
    let (u, v) = quarter_field(w, h, cx, cy);
    let marks = [SingularityMark {
        x: cx,
        y: cy,
        index: 0.25,
    }];
    let out = hatching(w, h, &white(w * h), &u, &v, &marks, &style);
    write_rgb8(Path::new("/tmp/bendfield_hatching_quarter.png"), w, h, &out).unwrap();

    // The paper's look: one dark gray for both families, a +1/4 and a -1/4 singularity,
    // and a non-orthogonal cross (v at 70 degrees from u).
    let (p1, p2) = ((90.0, 128.0), (170.0, 128.0));
    let mut u = Vec::with_capacity(w * h);
    let mut v = Vec::with_capacity(w * h);
    for r in 0..h {
        for c in 0..w {
            let t1 = (p1.1 - r as f64).atan2(c as f64 - p1.0);
            let t2 = (p2.1 - r as f64).atan2(c as f64 - p2.0);
            let a = (t1 - t2) / 4.0;
            let b = a + 70f64.to_radians();
            u.push([a.cos() as f32, a.sin() as f32]);
            v.push([b.cos() as f32, b.sin() as f32]);
        }
    }
    let marks = [
        SingularityMark {
            x: p1.0,
            y: p1.1,
            index: 0.25,
        },
        SingularityMark {
            x: p2.0,
            y: p2.1,
            index: -0.25,
        },
    ];
    let gray = HatchingStyle {
        colors: [[60, 60, 60]; 2],
        ..HatchingStyle::default()
    };
    let out = hatching(w, h, &white(w * h), &u, &v, &marks, &gray);
    write_rgb8(
        Path::new("/tmp/bendfield_hatching_pair_gray.png"),
        w,
        h,
        &out,
    )
    .unwrap();

    // A hemisphere of normals inside the disc.
    let normals: Vec<[f32; 3]> = (0..w * h)
        .map(|i| {
            let (x, y) = (
                ((i % w) as f64 - cx) / radius,
                (cy - (i / w) as f64) / radius,
            );
            let z2 = 1.0 - x * x - y * y;
            if z2 < 0.0 {
                [f32::NAN; 3]
            } else {
                [x as f32, y as f32, z2.sqrt() as f32]
            }
        })
        .collect();
    let out = shading(w, h, &normals, &sketch, &Light::default());
    write_rgb8(Path::new("/tmp/bendfield_shading_sphere.png"), w, h, &out).unwrap();
    let out = normal_map(w, h, &normals);
    write_rgb8(Path::new("/tmp/bendfield_normals_sphere.png"), w, h, &out).unwrap();
}

/// Transitions of a full `w` x `h` grid, every edge present (p' = 0) except those crossing
/// the column boundary between `wall` and `wall + 1`.
fn transitions_with_wall(w: usize, h: usize, wall: usize) -> Vec<i8> {
    let mut t = vec![0i8; w * h * 2];
    for r in 0..h {
        t[2 * (r * w + w - 1)] = -1; // no right neighbour
        t[2 * (r * w + wall)] = -1;
    }
    for c in 0..w {
        t[2 * c + 1] = -1; // row 0 has no upper neighbour
    }
    t
}

#[test]
fn lines_stop_at_discontinuities_and_singularities() {
    use bendfield::render::hatching::{trace_field, HatchingField, SINGULARITY_STOP};
    let (w, h) = (80, 60);
    let (u, v) = constant_field(w * h);
    let style = HatchingStyle::default();
    let t = transitions_with_wall(w, h, 40);
    let marks = [SingularityMark {
        x: 20.0,
        y: 30.0,
        index: 0.25,
    }];
    let field = HatchingField {
        width: w,
        height: h,
        u: &u,
        v: &v,
        transitions: Some(&t),
        singularities: &marks,
    };
    let strokes = trace_field(&field, &style);
    assert!(strokes.iter().any(|s| s.family == 0));
    for s in &strokes {
        let xs: Vec<f64> = s.points.iter().map(|p| p[0].round()).collect();
        let crosses = xs.iter().any(|&x| x <= 40.0) && xs.iter().any(|&x| x >= 41.0);
        assert!(
            !crosses,
            "a line crosses the discontinuity between columns 40 and 41"
        );
        for p in &s.points {
            let d = ((p[0] - 20.0).powi(2) + (p[1] - 30.0).powi(2)).sqrt();
            assert!(
                d >= SINGULARITY_STOP * style.spacing - 1e-9,
                "a line passes {d:.2} px from the singularity"
            );
        }
    }
    // Without transitions the same lines run through the wall.
    let free = trace_strokes(w, h, &u, &v, &style);
    assert!(free
        .iter()
        .any(|s| { s.points.iter().any(|p| p[0] < 39.0) && s.points.iter().any(|p| p[0] > 42.0) }));
}
