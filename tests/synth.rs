//! Synthetic ground-truth scenes: exactness of the ground truth, consistency of the stroke
//! angles, determinism, parameter checks and the written files.

mod common;

use bendfield::io::npy::read_f32;
use bendfield::synth::{generate, SceneKind, SceneParams, SyntheticScene};
use std::path::PathBuf;

const KINDS: [SceneKind; 4] = SceneKind::ALL;

fn scene(kind: SceneKind, w: usize, h: usize) -> SyntheticScene {
    generate(&SceneParams::new(kind, w, h)).expect("scene generates")
}

fn finite3(v: &[f64; 3]) -> bool {
    v.iter().all(|x| x.is_finite())
}

/// Angle in degrees between the undirected image lines at angles `a` and `b` (radians).
fn line_angle_deg(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(std::f64::consts::PI);
    d.min(std::f64::consts::PI - d).to_degrees()
}

fn temp_dir(name: &str) -> common::TestDir {
    common::TestDir::absent("synth", name)
}

#[test]
fn normals_are_normalized_u_cross_v_and_u_is_orthogonal_to_v() {
    for kind in KINDS {
        let s = scene(kind, 96, 96);
        let mut checked = 0;
        for i in 0..s.width * s.height {
            let (n, u, v) = (s.normals[i], s.u3[i], s.v3[i]);
            if !s.mask.inside[i] {
                assert!(n.iter().chain(&u).chain(&v).all(|x| x.is_nan()) && s.depth[i].is_nan());
                continue;
            }
            assert!(finite3(&n) && finite3(&u) && finite3(&v) && s.depth[i].is_finite());
            let c = [
                u[1] * v[2] - u[2] * v[1],
                u[2] * v[0] - u[0] * v[2],
                u[0] * v[1] - u[1] * v[0],
            ];
            let len = (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt();
            let sign = if c[2] < 0.0 { -1.0 } else { 1.0 };
            for k in 0..3 {
                assert!(
                    (n[k] - sign * c[k] / len).abs() < 1e-12,
                    "{kind} pixel {i}: N != U x V"
                );
            }
            let dot = u[0] * v[0] + u[1] * v[1] + u[2] * v[2];
            assert!(dot.abs() < 1e-12, "{kind} pixel {i}: U.V = {dot}");
            for a in [u, v, n] {
                assert!(((a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt() - 1.0).abs() < 1e-12);
            }
            assert!(n[2] > 0.0, "{kind}: normal faces away from the viewer");
            checked += 1;
        }
        assert!(checked > 1000, "{kind}: only {checked} pixels inside");
    }
}

#[test]
fn normals_agree_with_the_depth_map() {
    // Independent check of the ray caster: finite differences of the depth give the normal
    // (-dz/dx, -dz/dy, 1) up to scale, with x, y in object units.
    for kind in KINDS {
        let s = scene(kind, 128, 96);
        let (w, h) = (s.width, s.height);
        let step = 1.0 / s.view.scale; // one pixel in view units
        let mut dev = Vec::new();
        for r in 1..h - 1 {
            for c in 1..w - 1 {
                let i = r * w + c;
                let nb = [i - 1, i + 1, i - w, i + w];
                if !s.mask.inside[i] || nb.iter().any(|&j| !s.mask.inside[j]) {
                    continue;
                }
                let dzdx = (s.depth[i + 1] - s.depth[i - 1]) / (2.0 * step);
                let dzdy = (s.depth[i - w] - s.depth[i + w]) / (2.0 * step); // y is up
                let g = [-dzdx, -dzdy, 1.0];
                let gl = (g[0] * g[0] + g[1] * g[1] + 1.0).sqrt();
                let n = s.normals[i];
                let cos = (n[0] * g[0] + n[1] * g[1] + n[2] * g[2]) / gl;
                dev.push(cos.clamp(-1.0, 1.0).acos().to_degrees());
            }
        }
        dev.sort_by(f64::total_cmp);
        let median = dev[dev.len() / 2];
        assert!(dev.len() > 1000, "{kind}");
        assert!(median < 0.2, "{kind}: median deviation {median} deg");
    }
}

#[test]
fn mask_is_nonempty_and_theta_follows_the_true_lines() {
    for kind in KINDS {
        let s = scene(kind, 128, 96);
        let inside = s.mask.count();
        assert!(inside > 2000, "{kind}: {inside} pixels inside");
        assert_eq!(
            s.info.stroke_pixels,
            s.theta.iter().filter(|t| !t.is_nan()).count()
        );
        let mut errs = Vec::new();
        for i in 0..s.width * s.height {
            let t = s.theta[i];
            if t.is_nan() {
                continue;
            }
            assert!(s.mask.inside[i], "{kind}: theta outside the mask");
            assert!(
                (0.0..std::f64::consts::PI).contains(&t),
                "{kind}: theta {t} out of [0, pi)"
            );
            let (u, v) = (s.u3[i], s.v3[i]);
            let e = line_angle_deg(t, u[1].atan2(u[0])).min(line_angle_deg(t, v[1].atan2(v[0])));
            errs.push(e);
        }
        assert!(
            errs.len() > 300,
            "{kind}: only {} stroke pixels",
            errs.len()
        );
        errs.sort_by(f64::total_cmp);
        let within = errs.iter().filter(|&&e| e < 2.0).count() as f64 / errs.len() as f64;
        let median = errs[errs.len() / 2];
        assert!(
            within > 0.9,
            "{kind}: only {:.1}% within 2 deg",
            100.0 * within
        );
        assert!(median < 0.5, "{kind}: median {median} deg");
        // Both families are drawn and visible.
        assert!(
            s.info.visible_lines[0] > 0 && s.info.visible_lines[1] > 0,
            "{kind}"
        );
        // The sketch has red strokes (pure red somewhere) and black outline.
        let px: Vec<&[u8]> = s.sketch_rgb.chunks(3).collect();
        assert!(px.iter().any(|p| p == &[255, 0, 0]), "{kind}: no red");
        assert!(px.iter().any(|p| p == &[0, 0, 0]), "{kind}: no black");
        // Hints sit inside the mask with unit lean along the true normal's image part.
        assert!(!s.hints.is_empty(), "{kind}: no hints");
        for hint in &s.hints {
            let i = hint.pixel[1] as usize * s.width + hint.pixel[0] as usize;
            assert!(s.mask.inside[i]);
            let n = s.normals[i];
            let l = n[0].hypot(n[1]);
            assert!(
                (hint.lean[0] - n[0] / l).abs() < 1e-12 && (hint.lean[1] - n[1] / l).abs() < 1e-12
            );
        }
    }
}

#[test]
fn tube_inside_is_excluded_and_wave_has_no_back_faces() {
    let c = scene(SceneKind::Cylinder, 96, 96);
    assert!(
        c.info.back_facing_pixels > 100,
        "the default view looks into the tube"
    );
    let w = scene(SceneKind::Wave, 96, 96);
    assert_eq!(w.info.back_facing_pixels, 0);
}

#[test]
fn other_views_keep_the_invariants() {
    let mut generated = 0;
    for kind in KINDS {
        for (yaw, pitch, roll) in [
            (0.0, -80.0, 0.0),
            (75.0, 20.0, 45.0),
            (160.0, 60.0, -30.0),
            (-40.0, -10.0, 90.0),
            (10.0, 89.0, 0.0),
        ] {
            let mut p = SceneParams::new(kind, 64, 48);
            (p.yaw_deg, p.pitch_deg, p.roll_deg) = (yaw, pitch, roll);
            let Ok(s) = generate(&p) else { continue };
            generated += 1;
            for i in 0..s.width * s.height {
                if !s.mask.inside[i] {
                    assert!(s.theta[i].is_nan());
                    continue;
                }
                let (n, u, v) = (s.normals[i], s.u3[i], s.v3[i]);
                assert!(n[2] >= 0.0 && (u[0] * v[0] + u[1] * v[1] + u[2] * v[2]).abs() < 1e-12);
            }
            assert!(!s.hints.is_empty(), "{kind} at {yaw}, {pitch}, {roll}");
        }
    }
    assert!(generated >= 8, "only {generated} views generated");
}

#[test]
fn arch_hits_lie_on_the_parabola_and_both_sides_are_drawn() {
    // Independent of the caster's algebra: back-project every pixel's depth to the object
    // frame and check it lies on z = h (1 - (x / a)^2) within the patch.
    use bendfield::synth::surface::{ARCH_HALF_WIDTH, ARCH_HEIGHT, ARCH_T_RANGE};
    let s = scene(SceneKind::Arch, 128, 96);
    assert_eq!(s.info.back_facing_pixels, 0, "the arch is two-sided");
    let rt = s.view.rotation.transpose();
    let mut checked = 0;
    for i in 0..s.width * s.height {
        if !s.mask.inside[i] {
            continue;
        }
        let [x, y] = s
            .view
            .from_pixel((i % s.width) as f64, (i / s.width) as f64);
        let p = rt * nalgebra::Vector3::new(x, y, s.depth[i]);
        let on_parabola = ARCH_HEIGHT * (1.0 - (p.x / ARCH_HALF_WIDTH).powi(2));
        assert!((p.z - on_parabola).abs() < 1e-9, "pixel {i}: {p:?}");
        assert!(p.x.abs() <= ARCH_HALF_WIDTH + 1e-12);
        assert!(p.y >= ARCH_T_RANGE[0] - 1e-12 && p.y <= ARCH_T_RANGE[1] + 1e-12);
        checked += 1;
    }
    assert!(checked > 2000, "{checked}");
    let meta = s.description();
    assert_eq!(meta["surface"]["kind"], "arch");
    assert_eq!(meta["surface"]["h"].as_f64().unwrap(), ARCH_HEIGHT);
}

#[test]
fn cylinder_and_arch_pitched_toward_the_viewer_are_valid_scenes() {
    // Positive pitch tilts the object's +y end toward the viewer (see SceneParams::yaw_deg);
    // 60 deg leaves the rulings strongly foreshortened.
    for kind in [SceneKind::Cylinder, SceneKind::Arch] {
        for pitch in [30.0, 45.0, 60.0] {
            let mut p = SceneParams::new(kind, 120, 120);
            p.pitch_deg = pitch;
            let s = generate(&p).unwrap_or_else(|e| panic!("{kind} at pitch {pitch}: {e}"));
            let inside = s.mask.count();
            assert!(inside > 1000, "{kind} at pitch {pitch}: {inside} pixels");
            for i in 0..s.width * s.height {
                if !s.mask.inside[i] {
                    assert!(s.theta[i].is_nan() && s.normals[i][2].is_nan());
                    continue;
                }
                let (n, u, v) = (s.normals[i], s.u3[i], s.v3[i]);
                assert!(n[2] > 0.0, "{kind} at pitch {pitch}: normal faces away");
                assert!((u[0] * v[0] + u[1] * v[1] + u[2] * v[2]).abs() < 1e-12);
            }
            assert!(!s.hints.is_empty(), "{kind} at pitch {pitch}: no hints");
            for hint in &s.hints {
                let i = hint.pixel[1] as usize * s.width + hint.pixel[0] as usize;
                assert!(
                    s.mask.inside[i],
                    "{kind} at pitch {pitch}: hint off the mask"
                );
            }
            assert!(
                s.info.visible_lines[0] > 0 && s.info.visible_lines[1] > 0,
                "{kind} at pitch {pitch}"
            );
            assert!(s.info.stroke_pixels > 100, "{kind} at pitch {pitch}");
        }
    }
}

#[test]
fn a_view_with_too_few_visible_pixels_is_refused() {
    let mut p = SceneParams::new(SceneKind::Cylinder, 64, 64);
    (p.yaw_deg, p.pitch_deg) = (0.0, 90.0);
    let err = generate(&p).unwrap_err().to_string();
    assert!(
        err.contains("front-facing pixels") && !err.contains('\n'),
        "{err}"
    );
}

#[test]
fn generation_is_deterministic() {
    for kind in KINDS {
        let p = SceneParams::new(kind, 128, 96);
        let (a, b) = (generate(&p).unwrap(), generate(&p).unwrap());
        assert_eq!(a.sketch_rgb, b.sketch_rgb);
        assert_eq!(a.mask, b.mask);
        assert_eq!(a.hints, b.hints);
        let bits3 = |v: &[[f64; 3]]| v.iter().flatten().map(|x| x.to_bits()).collect::<Vec<_>>();
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits3(&a.normals), bits3(&b.normals));
        assert_eq!(bits3(&a.u3), bits3(&b.u3));
        assert_eq!(bits3(&a.v3), bits3(&b.v3));
        assert_eq!(bits(&a.depth), bits(&b.depth));
        assert_eq!(bits(&a.theta), bits(&b.theta));
        // The written files too.
        let (da, db) = (
            temp_dir(&format!("det-a-{kind}")),
            temp_dir(&format!("det-b-{kind}")),
        );
        a.write(&da).unwrap();
        b.write(&db).unwrap();
        for f in [
            "sketch.png",
            "mask.png",
            "hints.json",
            "scene.json",
            "gt/normals.npy",
            "gt/theta.npy",
        ] {
            assert_eq!(
                std::fs::read(da.join(f)).unwrap(),
                std::fs::read(db.join(f)).unwrap(),
                "{f}"
            );
        }
        let _ = std::fs::remove_dir_all(&da);
        let _ = std::fs::remove_dir_all(&db);
    }
}

#[test]
fn bad_parameters_are_errors_not_panics() {
    for (w, h) in [(15, 100), (100, 15), (0, 0), (8193, 64), (64, 100_000)] {
        let err = generate(&SceneParams::new(SceneKind::Wave, w, h)).unwrap_err();
        assert!(err.to_string().contains("out of range"), "{w}x{h}: {err}");
    }
    let mut p = SceneParams::new(SceneKind::Cylinder, 64, 64);
    p.red_width_px = f64::NAN;
    assert!(generate(&p).is_err());
    let mut p = SceneParams::new(SceneKind::Cylinder, 64, 64);
    p.yaw_deg = f64::INFINITY;
    assert!(generate(&p).is_err());
    // Looking straight down the tube's axis shows no front-facing outside.
    let mut p = SceneParams::new(SceneKind::Cylinder, 64, 64);
    p.yaw_deg = 0.0;
    p.pitch_deg = 90.0;
    assert!(generate(&p).is_err());
    // The smallest and a non-square size work.
    assert!(generate(&SceneParams::new(SceneKind::Cylinder, 16, 16)).is_ok());
    assert!(generate(&SceneParams::new(SceneKind::Wave, 40, 17)).is_ok());
}

#[test]
fn scene_kind_parses_and_displays() {
    for kind in KINDS {
        assert_eq!(kind.to_string().parse::<SceneKind>().unwrap(), kind);
    }
    assert_eq!("Wave".parse::<SceneKind>().unwrap(), SceneKind::Wave);
    let err = "sphere".parse::<SceneKind>().unwrap_err().to_string();
    assert!(
        err.contains("cylinder") && err.contains("wave") && err.contains("arch"),
        "{err}"
    );
    assert_eq!("arch".parse::<SceneKind>().unwrap(), SceneKind::Arch);
}

#[test]
fn write_produces_every_file_with_the_right_shapes() {
    let s = scene(SceneKind::Cylinder, 128, 96);
    let dir = temp_dir("write");
    s.write(&dir).unwrap();
    let (w, h) = (128, 96);
    for (f, shape) in [
        ("gt/normals.npy", vec![h, w, 3]),
        ("gt/u.npy", vec![h, w, 2]),
        ("gt/v.npy", vec![h, w, 2]),
        ("gt/theta.npy", vec![h, w]),
        ("gt/depth.npy", vec![h, w]),
    ] {
        let a = read_f32(&dir.join(f)).unwrap();
        assert_eq!(a.shape, shape, "{f}");
        let k: usize = shape[2..].iter().product();
        for i in 0..w * h {
            let vals = &a.data[i * k..(i + 1) * k];
            if s.mask.inside[i] {
                if f != "gt/theta.npy" {
                    assert!(vals.iter().all(|x| x.is_finite()), "{f}");
                }
            } else {
                assert!(vals.iter().all(|x| x.is_nan()), "{f} outside the mask");
            }
        }
    }
    let n = read_f32(&dir.join("gt/normals.npy")).unwrap();
    let i = s.mask.inside.iter().position(|&b| b).unwrap();
    assert_eq!(n.data[3 * i + 2], s.normals[i][2] as f32);
    let u = read_f32(&dir.join("gt/u.npy")).unwrap();
    assert_eq!(u.data[2 * i], s.u3[i][0] as f32);

    let sketch = bendfield::io::png::read_rgb(&dir.join("sketch.png")).unwrap();
    assert_eq!((sketch.width, sketch.height), (w, h));
    let mask = bendfield::io::png::read_mask(&dir.join("mask.png")).unwrap();
    assert_eq!(mask, s.mask);
    let hints: serde_json::Value = bendfield::io::json::read_json(&dir.join("hints.json")).unwrap();
    assert_eq!(hints["hints"].as_array().unwrap().len(), s.hints.len());
    assert_eq!(
        hints["hints"][0]["pixel"][0].as_u64().unwrap(),
        s.hints[0].pixel[0] as u64
    );
    let meta: serde_json::Value = bendfield::io::json::read_json(&dir.join("scene.json")).unwrap();
    assert_eq!(meta["name"], "cylinder");
    assert_eq!(meta["image_size"], serde_json::json!([w, h]));
    assert_eq!(meta["pixels"].as_u64().unwrap() as usize, s.mask.count());
    assert_eq!(meta["suggested_params"]["w_strokes"].as_f64().unwrap(), 0.1);
    assert_eq!(meta["view"]["R"].as_array().unwrap().len(), 3);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Writes the 400 x 400 scenes for a manual check against the reference scenes:
/// `cargo test --release --test synth -- --ignored`, output in $SYNTH_CHECK_DIR (default
/// /tmp/synth_check).
#[test]
#[ignore]
fn write_reference_size_scenes() {
    let root = PathBuf::from(std::env::var("SYNTH_CHECK_DIR").unwrap_or("/tmp/synth_check".into()));
    for kind in KINDS {
        let t = std::time::Instant::now();
        let s = scene(kind, 400, 400);
        let took = t.elapsed();
        s.write(&root.join(kind.name())).unwrap();
        println!(
            "{kind}: {} px inside, {} stroke px, visible lines {:?}, hints {:?}, generated in {:?}",
            s.mask.count(),
            s.info.stroke_pixels,
            s.info.visible_lines,
            s.hints,
            took
        );
    }
}
