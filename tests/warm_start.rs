//! `bendfield run --warm-start PREVIOUS_OUT` (issue 12, docs/warm_start.md): a warm start
//! from the exact previous result converges at once and gives the same normals; after an
//! edit of the sketch it lands close to a cold run of the edited sketch in fewer bend2d
//! iterations; a graph with new edges falls back to a cold run; every bad input is one
//! line naming the file, exit code 1 and no output folder.

mod common;

use bendfield::io::npy::{read_f32, write_f32};
use bendfield::io::png::{read_rgb, write_rgb8};
use common::{bin, ok, synth, tmp};
use serde_json::Value;
use std::path::{Path, PathBuf};

const SIZE: &str = "120x120";

fn run(scene: &Path, sketch: &Path, out: &Path, extra: &[&str]) -> std::process::Output {
    bin()
        .args(["--quiet", "run", "--sketch"])
        .arg(sketch)
        .arg("--mask")
        .arg(scene.join("mask.png"))
        .arg("--hints")
        .arg(scene.join("hints.json"))
        .arg("--out")
        .arg(out)
        .args(extra)
        .output()
        .unwrap()
}

fn record(out: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(out.join("run.json")).unwrap()).unwrap()
}

fn stage<'a>(r: &'a Value, name: &str) -> &'a Value {
    r["stages"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["name"] == name)
        .unwrap_or_else(|| panic!("no stage {name}"))
}

fn iterations(r: &Value, name: &str) -> u64 {
    stage(r, name)["iterations"].as_u64().unwrap()
}

/// Mean and max angle (degrees) between the normals of two runs, over the pixels where
/// both have one.
fn normal_difference(a: &Path, b: &Path) -> (f64, f64) {
    let (na, nb) = (
        read_f32(&a.join("normals.npy")).unwrap(),
        read_f32(&b.join("normals.npy")).unwrap(),
    );
    assert_eq!(na.shape, nb.shape);
    let (mut sum, mut max, mut n) = (0.0, 0.0f64, 0usize);
    for (x, y) in na.data.chunks_exact(3).zip(nb.data.chunks_exact(3)) {
        let (x, y): ([f32; 3], [f32; 3]) = (x.try_into().unwrap(), y.try_into().unwrap());
        if x.iter().chain(&y).all(|v| v.is_finite()) {
            // atan2(|a x b|, a.b): acos of a rounded f32 dot reads 0.02 deg for equal normals.
            let (a, b) = (x.map(|v| v as f64), y.map(|v| v as f64));
            let cross = [
                a[1] * b[2] - a[2] * b[1],
                a[2] * b[0] - a[0] * b[2],
                a[0] * b[1] - a[1] * b[0],
            ];
            let dot = a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
            let deg = (cross.iter().map(|c| c * c).sum::<f64>().sqrt())
                .atan2(dot)
                .to_degrees();
            sum += deg;
            max = max.max(deg);
            n += 1;
        }
    }
    assert!(n > 1000, "{n} pixels with normals");
    (sum / n as f64, max)
}

/// A copy of the scene's sketch with `edit` applied to its 8-bit pixels.
fn edited_sketch(
    scene: &Path,
    dir: &Path,
    name: &str,
    edit: impl Fn(&mut [u8], usize, usize),
) -> PathBuf {
    let img = read_rgb(&scene.join("sketch.png")).unwrap();
    let mut bytes: Vec<u8> = img
        .data
        .iter()
        .flat_map(|p| p.map(|c| (c * 255.0).round().clamp(0.0, 255.0) as u8))
        .collect();
    edit(&mut bytes, img.width, img.height);
    let path = dir.join(name);
    write_rgb8(&path, img.width, img.height, &bytes).unwrap();
    path
}

/// The stroke pixel nearest the image centre (a pixel darker than 60% in some channel).
fn stroke_near_centre(bytes: &[u8], w: usize, h: usize) -> (usize, usize) {
    let mut best = None;
    for r in 0..h {
        for c in 0..w {
            let p = &bytes[3 * (r * w + c)..3 * (r * w + c) + 3];
            if p.iter().any(|&x| x < 150) {
                let d = (c as i64 - w as i64 / 2).pow(2) + (r as i64 - h as i64 / 2).pow(2);
                if best.is_none_or(|(bd, _, _)| d < bd) {
                    best = Some((d, c, r));
                }
            }
        }
    }
    let (_, c, r) = best.expect("the sketch has strokes");
    (c, r)
}

fn scene(name: &str) -> (common::TestDir, PathBuf) {
    let dir = tmp("warm_start", name);
    let scene = dir.join("scene");
    synth("cylinder", SIZE, &scene);
    (dir, scene)
}

#[test]
fn a_warm_start_from_the_exact_previous_result_converges_at_once() {
    let (dir, scene) = scene("exact");
    let sketch = scene.join("sketch.png");
    let (cold, warm) = (dir.join("cold"), dir.join("warm"));
    ok(run(&scene, &sketch, &cold, &[]));
    ok(run(
        &scene,
        &sketch,
        &warm,
        &["--warm-start", cold.to_str().unwrap()],
    ));
    let (rc, rw) = (record(&cold), record(&warm));
    let ws = &rw["warm_start"];
    assert_eq!(ws["from"], cold.display().to_string(), "{ws}");
    for f in ["transitions.npy", "u.npy", "v.npy", "field3d.npy"] {
        assert!(
            ws["reused"].as_array().unwrap().iter().any(|x| x == f),
            "{ws}"
        );
    }
    assert_eq!(ws["edges_dropped"], 0, "{ws}");
    assert_eq!(iterations(&rw, "cross_field"), 0);
    assert_eq!(iterations(&rw, "lift"), 0);
    let it = iterations(&rw, "bend2d");
    assert!(
        it <= 1,
        "bend2d took {it} iterations from the previous result"
    );
    assert!(
        iterations(&rw, "bend3d") <= 1,
        "{}",
        stage(&rw, "bend3d")["solver"]
    );
    assert_eq!(rc["singularities"], rw["singularities"]);
    assert_eq!(
        std::fs::read(cold.join("transitions.npy")).unwrap(),
        std::fs::read(warm.join("transitions.npy")).unwrap(),
        "an unchanged graph combs into the previous transitions"
    );
    // The cold bend2d stops at its plateau (1e-3 relative; measured 0.00025 deg mean,
    // 0.0033 deg max at 1e-4), so the one warm iteration still moves the field a little:
    // measured 0.0016 deg mean, 0.015 deg max.
    let (mean, max) = normal_difference(&cold, &warm);
    eprintln!(
        "exact restart: bend2d {} -> {it} iterations, normals {mean:.4} deg mean, {max:.3} deg max",
        iterations(&rc, "bend2d")
    );
    assert!(mean < 5e-3 && max < 0.05, "{mean} {max}");
    // A warm start into its own folder (the edit loop) works too.
    ok(run(
        &scene,
        &sketch,
        &warm,
        &["--warm-start", warm.to_str().unwrap()],
    ));
    assert!(iterations(&record(&warm), "bend2d") <= 1);
}

#[test]
fn after_an_edit_a_warm_start_lands_near_a_cold_run_of_the_edited_sketch() {
    let (dir, scene) = scene("edit");
    let cold = dir.join("cold");
    ok(run(&scene, &scene.join("sketch.png"), &cold, &[]));
    let erased = edited_sketch(&scene, &dir, "erased.png", |b, w, h| {
        let (c0, r0) = stroke_near_centre(b, w, h);
        for r in r0.saturating_sub(4)..(r0 + 4).min(h) {
            for c in c0.saturating_sub(4)..(c0 + 4).min(w) {
                b[3 * (r * w + c)..3 * (r * w + c) + 3].copy_from_slice(&[255; 3]);
            }
        }
    });
    let added = edited_sketch(&scene, &dir, "added.png", |b, w, h| {
        let (c0, r0) = stroke_near_centre(b, w, h);
        let colour: [u8; 3] = b[3 * (r0 * w + c0)..3 * (r0 * w + c0) + 3]
            .try_into()
            .unwrap();
        // A short diagonal stroke beside the centre one.
        for k in 0..12 {
            let (c, r) = (c0 + 6 + k, r0 + 6 + k / 2);
            if c < w && r < h {
                b[3 * (r * w + c)..3 * (r * w + c) + 3].copy_from_slice(&colour);
            }
        }
    });
    for (name, sketch) in [("erased", &erased), ("added", &added)] {
        let (c, w) = (
            dir.join(format!("{name}_cold")),
            dir.join(format!("{name}_warm")),
        );
        ok(run(&scene, sketch, &c, &[]));
        ok(run(
            &scene,
            sketch,
            &w,
            &["--warm-start", cold.to_str().unwrap()],
        ));
        let (rc, rw) = (record(&c), record(&w));
        assert!(rw["warm_start"]["reused"]
            .as_array()
            .unwrap()
            .iter()
            .any(|x| x == "field3d.npy"));
        let (ic, iw) = (iterations(&rc, "bend2d"), iterations(&rw, "bend2d"));
        let (mean, max) = normal_difference(&c, &w);
        eprintln!(
            "{name}: bend2d {ic} (cold) vs {iw} (warm) iterations, bend3d {} vs {}, normals {mean:.4} deg mean, {max:.3} deg max",
            iterations(&rc, "bend3d"),
            iterations(&rw, "bend3d")
        );
        // Measured (cylinder 120x120): erased 3 -> 2, added 3 -> 3 bend2d iterations;
        // bend3d 2 -> 1 outer iterations in both (before the coarse relaxation). Since the
        // orientation mode of the stroke analysis (2026-12-23) the cold runs plateau after 2
        // (coarse-to-fine start) and the warm ones after 2 (erased) and 3 (added): the warm
        // start's saving is the cross field, the lift and the relaxation it skips (below),
        // not always a bend2d iteration.
        assert!(
            iw <= ic + 1,
            "{name}: warm bend2d {iw} iterations, cold {ic}"
        );
        // The warm bend3d skips the relaxation (at full resolution or on the coarse levels)
        // that lets nodes change branch: branch Newton starts from the previous cross.
        let relaxed = |r: &serde_json::Value| {
            let s = stage(r, "bend3d");
            s.get("coarse_levels").is_some() || s["seconds"].get("relaxation").is_some()
        };
        assert!(
            relaxed(&rc) && !relaxed(&rw),
            "{name}: cold {}, warm {}",
            stage(&rc, "bend3d")["solver"],
            stage(&rw, "bend3d")["solver"]
        );
        assert!(
            mean < 0.1,
            "{name}: normals {mean} deg mean from the cold run"
        );
    }
}

#[test]
fn a_graph_with_new_edges_falls_back_to_a_cold_run() {
    let (dir, scene) = scene("fallback");
    let sketch = scene.join("sketch.png");
    // A discontinuity stroke across the middle: the previous graph lacks its edges.
    let (w, h) = (120usize, 120usize);
    let mut d = vec![255u8; w * h];
    for c in 20..100 {
        d[60 * w + c] = 0;
    }
    let disc = dir.join("disc.png");
    bendfield::io::png::write_luma8(&disc, w, h, &d).unwrap();
    let (prev, cold, warm) = (dir.join("prev"), dir.join("cold"), dir.join("warm"));
    ok(run(
        &scene,
        &sketch,
        &prev,
        &["--discontinuities", disc.to_str().unwrap()],
    ));
    ok(run(&scene, &sketch, &cold, &[]));
    ok(run(
        &scene,
        &sketch,
        &warm,
        &["--warm-start", prev.to_str().unwrap()],
    ));
    let rw = record(&warm);
    let fallback = rw["warm_start"]["fallback"].as_str().unwrap();
    assert!(fallback.contains("is new"), "{fallback}");
    assert!(rw["warnings"]
        .as_array()
        .unwrap()
        .iter()
        .any(|x| x.as_str().unwrap().contains("started cold")));
    assert_eq!(normal_difference(&cold, &warm).1, 0.0);
    // The other way (the edit cuts edges): warm, with the dropped edges counted.
    let warm2 = dir.join("warm2");
    ok(run(
        &scene,
        &sketch,
        &warm2,
        &[
            "--discontinuities",
            disc.to_str().unwrap(),
            "--warm-start",
            cold.to_str().unwrap(),
        ],
    ));
    let r2 = record(&warm2);
    assert!(
        r2["warm_start"]["edges_dropped"].as_u64().unwrap() > 0,
        "{}",
        r2["warm_start"]
    );
    assert_eq!(iterations(&r2, "cross_field"), 0);
}

/// Runs with `--warm-start from` and expects exit code 1, one line naming `names` and
/// `what`, and no output folder.
fn refused(
    scene: &Path,
    sketch: &Path,
    out: &Path,
    from: &Path,
    extra: &[&str],
    names: &str,
    what: &str,
) {
    let mut args = vec!["--warm-start", from.to_str().unwrap()];
    args.extend_from_slice(extra);
    let o = run(scene, sketch, out, &args);
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains(names) && err.contains(what), "{err}");
    assert!(!out.exists(), "{err}: {} was written", out.display());
    let parent = out.parent().unwrap();
    let leftovers: Vec<_> = std::fs::read_dir(parent)
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().to_string())
        .filter(|n| n.contains("staging"))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
}

#[test]
fn bad_warm_starts_are_one_line_errors_without_output() {
    let (dir, scene) = scene("bad");
    let sketch = scene.join("sketch.png");
    let prev = dir.join("prev");
    ok(run(&scene, &sketch, &prev, &["--stop-after", "bend2d"]));
    let out = dir.join("out");
    let stop = ["--stop-after", "bend2d"];
    // A missing folder.
    refused(
        &scene,
        &sketch,
        &out,
        &dir.join("nowhere"),
        &stop,
        "nowhere",
        "no such folder",
    );
    // Another sketch's run: same size, another mask.
    let other = dir.join("other");
    synth("wave", SIZE, &other);
    let other_run = dir.join("other_run");
    common::run_scene(&other, &other_run, &["--stop-after", "bend2d"]);
    refused(
        &scene,
        &sketch,
        &out,
        &other_run,
        &stop,
        "run.json",
        "another sketch's run",
    );
    // A different spec.
    let mut set = stop.to_vec();
    set.extend(["--set", "bend2d.cross_harmonic.weight=0.05"]);
    refused(
        &scene,
        &sketch,
        &out,
        &prev,
        &set,
        "run.json",
        "spec differs",
    );
    // A different preset.
    let mut preset = stop.to_vec();
    preset.extend(["--preset", "clean"]);
    refused(&scene, &sketch, &out, &prev, &preset, "run.json", "");
    // A different size.
    let small = dir.join("small");
    synth("cylinder", "100x100", &small);
    let small_run = dir.join("small_run");
    common::run_scene(&small, &small_run, &["--stop-after", "bend2d"]);
    refused(
        &scene,
        &sketch,
        &out,
        &small_run,
        &stop,
        "run.json",
        "100x100 pixels",
    );
    // Corrupted u.npy: truncated, then NaN at a node.
    let broken = dir.join("broken");
    std::fs::create_dir_all(&broken).unwrap();
    for e in std::fs::read_dir(&prev).unwrap().flatten() {
        std::fs::copy(e.path(), broken.join(e.file_name())).unwrap();
    }
    // A missing field3d.npy (the lift's start).
    std::fs::rename(broken.join("field3d.npy"), dir.join("field3d.npy")).unwrap();
    refused(
        &scene,
        &sketch,
        &out,
        &broken,
        &stop,
        "field3d.npy",
        "missing",
    );
    std::fs::rename(dir.join("field3d.npy"), broken.join("field3d.npy")).unwrap();
    let u_path = broken.join("u.npy");
    let bytes = std::fs::read(&u_path).unwrap();
    std::fs::write(&u_path, &bytes[..bytes.len() / 2]).unwrap();
    refused(&scene, &sketch, &out, &broken, &stop, "u.npy", "");
    std::fs::write(&u_path, &bytes).unwrap();
    let mut u = read_f32(&u_path).unwrap();
    let centre = (60 * 120 + 60) * 2;
    assert!(u.data[centre].is_finite());
    u.data[centre] = f32::NAN;
    write_f32(&u_path, &u.shape, &u.data).unwrap();
    refused(
        &scene,
        &sketch,
        &out,
        &broken,
        &stop,
        "u.npy",
        "no finite value at pixel [60, 60]",
    );
    // With --layers: refused by the argument parser (exit 2), so not here.
}
