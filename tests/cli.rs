//! The command line on bad input: one-line error naming the file and the problem, non-zero
//! exit, no panic, no partial output. And the happy paths of `synth`, `harmonic`, `demo`.

mod common;

use std::path::Path;
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_bendfield"))
}

fn tmp(name: &str) -> common::TestDir {
    common::TestDir::empty("cli", name)
}

/// Runs and expects failure: returns stderr, checks one line, no panic, exit code 1.
fn fails(args: &[&str]) -> String {
    let out = bin().args(args).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(!out.status.success(), "expected failure: {args:?}");
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(!err.contains("panicked"), "panic: {err}");
    let lines: Vec<&str> = err.lines().filter(|l| l.starts_with("error:")).collect();
    assert_eq!(lines.len(), 1, "one error line expected: {err}");
    err
}

fn no_outputs(dir: &Path) {
    for f in [
        "u.npy",
        "v.npy",
        "normals.npy",
        "field.png",
        "hatching.png",
        "orientation.png",
        "run.json",
    ] {
        assert!(
            !dir.join(f).exists(),
            "partial output {f} left in {}",
            dir.display()
        );
    }
    if let Ok(rd) = std::fs::read_dir(dir) {
        for e in rd.flatten() {
            assert!(
                !e.file_name().to_string_lossy().contains(".tmp-"),
                "temporary file left behind"
            );
        }
    }
}

/// A small scene written by `synth`: (dir with mask.png, sketch.png, gt/theta.npy).
fn scene(name: &str) -> common::TestDir {
    let d = tmp(name);
    let out = bin()
        .args(["synth", "--kind", "wave", "--size", "64x48", "--out"])
        .arg(&d)
        .output()
        .unwrap();
    assert_ok(&out);
    d
}

/// Asserts that a command succeeded, showing its stderr otherwise.
fn assert_ok(out: &std::process::Output) {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// `bendfield synth --kind KIND --size SIZE --out DIR`, which must succeed.
fn synth_into(dir: &Path, kind: &str, size: &str) {
    let out = bin()
        .args(["synth", "--kind", kind, "--size", size, "--out"])
        .arg(dir)
        .output()
        .unwrap();
    assert_ok(&out);
}

fn write_npy_f32(path: &Path, shape: &[usize], data: &[f32]) {
    bendfield::io::npy::write_f32(path, shape, data).unwrap();
}

#[test]
fn harmonic_runs_on_a_synthetic_scene() {
    let s = scene("ok");
    let out = s.join("out");
    let o = bin()
        .args(["harmonic", "--mask"])
        .arg(s.join("mask.png"))
        .arg("--theta")
        .arg(s.join("gt/theta.npy"))
        .arg("--sketch")
        .arg(s.join("sketch.png"))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert_ok(&o);
    let u = bendfield::io::npy::read_f32(&out.join("u.npy")).unwrap();
    assert_eq!(u.shape, vec![48, 64, 2]);
    let mask = bendfield::io::png::read_mask(&s.join("mask.png")).unwrap();
    for (k, &m) in mask.inside.iter().enumerate() {
        assert_eq!(u.data[2 * k].is_nan(), !m, "NaN exactly outside the mask");
    }
    let record: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("run.json")).unwrap()).unwrap();
    assert_eq!(record["crate_version"], env!("CARGO_PKG_VERSION"));
    assert_eq!(record["stages"][0]["name"], "vector_harmonic");
    assert!(record["stages"][0]["seconds"]["total"].as_f64().unwrap() > 0.0);
}

#[test]
fn corrupt_png_is_named() {
    let d = tmp("corrupt");
    std::fs::write(d.join("mask.png"), b"\x89PNG\r\n\x1a\nthis is not a png").unwrap();
    write_npy_f32(&d.join("theta.npy"), &[2, 2], &[0.0; 4]);
    let out = d.join("out");
    let err = fails(&[
        "harmonic",
        "--mask",
        d.join("mask.png").to_str().unwrap(),
        "--theta",
        d.join("theta.npy").to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(err.contains("mask.png") && err.contains("PNG"), "{err}");
    no_outputs(&out);
}

#[test]
fn missing_file_is_named() {
    let d = tmp("missing");
    let err = fails(&[
        "harmonic",
        "--mask",
        d.join("nope.png").to_str().unwrap(),
        "--theta",
        "x.npy",
        "--out",
        d.join("o").to_str().unwrap(),
    ]);
    assert!(err.contains("nope.png"), "{err}");
}

#[test]
fn empty_mask_is_refused() {
    let d = tmp("empty");
    bendfield::io::png::write_luma8(&d.join("mask.png"), 8, 8, &[0; 64]).unwrap();
    write_npy_f32(&d.join("theta.npy"), &[8, 8], &[0.0; 64]);
    let err = fails(&[
        "harmonic",
        "--mask",
        d.join("mask.png").to_str().unwrap(),
        "--theta",
        d.join("theta.npy").to_str().unwrap(),
        "--out",
        d.join("o").to_str().unwrap(),
    ]);
    assert!(err.contains("mask.png") && err.contains("empty"), "{err}");
    no_outputs(&d.join("o"));
}

#[test]
fn theta_of_wrong_shape_dtype_or_with_infinities_is_refused() {
    let s = scene("theta");
    let mask = s.join("mask.png");
    let run = |theta: &Path| {
        fails(&[
            "harmonic",
            "--mask",
            mask.to_str().unwrap(),
            "--theta",
            theta.to_str().unwrap(),
            "--out",
            s.join("o").to_str().unwrap(),
        ])
    };
    write_npy_f32(&s.join("shape.npy"), &[48, 63], &vec![0.0; 48 * 63]);
    let e = run(&s.join("shape.npy"));
    assert!(e.contains("shape.npy") && e.contains("shape"), "{e}");
    let mut inf = vec![f32::NAN; 48 * 64];
    inf[100] = f32::INFINITY;
    inf[200] = 0.5;
    write_npy_f32(&s.join("inf.npy"), &[48, 64], &inf);
    let e = run(&s.join("inf.npy"));
    assert!(e.contains("inf.npy") && e.contains("infinite"), "{e}");
    // An integer array.
    let path = s.join("int.npy");
    let mut bytes = Vec::new();
    {
        use npyz::WriterBuilder;
        let mut w = npyz::WriteOptions::<i32>::new()
            .default_dtype()
            .shape(&[48, 64])
            .writer(&mut bytes)
            .begin_nd()
            .unwrap();
        w.extend(std::iter::repeat(1).take(48 * 64)).unwrap();
        w.finish().unwrap();
    }
    std::fs::write(&path, bytes).unwrap();
    let e = run(&path);
    assert!(e.contains("int.npy") && e.contains("dtype"), "{e}");
    std::fs::write(s.join("garbage.npy"), b"not numpy").unwrap();
    let e = run(&s.join("garbage.npy"));
    assert!(e.contains("garbage.npy"), "{e}");
    no_outputs(&s.join("o"));
}

#[test]
fn sketch_and_mask_of_different_sizes_are_refused() {
    let s = scene("sizes");
    bendfield::io::png::write_rgb8(&s.join("small.png"), 10, 10, &[255; 300]).unwrap();
    let err = fails(&[
        "harmonic",
        "--mask",
        s.join("mask.png").to_str().unwrap(),
        "--theta",
        s.join("gt/theta.npy").to_str().unwrap(),
        "--sketch",
        s.join("small.png").to_str().unwrap(),
        "--out",
        s.join("o").to_str().unwrap(),
    ]);
    assert!(
        err.contains("small.png") && err.contains("10x10") && err.contains("64x48"),
        "{err}"
    );
    no_outputs(&s.join("o"));
}

#[test]
fn unwritable_output_folder_is_refused_before_computing() {
    let s = scene("unwritable");
    std::fs::write(s.join("a_file"), b"x").unwrap();
    let out = s.join("a_file").join("sub");
    let err = fails(&[
        "harmonic",
        "--mask",
        s.join("mask.png").to_str().unwrap(),
        "--theta",
        s.join("gt/theta.npy").to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(err.contains("a_file"), "{err}");
}

/// CRC-32 (IEEE) for hand-made PNG chunks.
fn crc32(data: &[u8]) -> u32 {
    let mut c = 0xffff_ffffu32;
    for &b in data {
        c ^= b as u32;
        for _ in 0..8 {
            c = if c & 1 != 0 {
                0xedb8_8320 ^ (c >> 1)
            } else {
                c >> 1
            };
        }
    }
    !c
}

fn chunk(kind: &[u8], data: &[u8]) -> Vec<u8> {
    let mut v = (data.len() as u32).to_be_bytes().to_vec();
    let mut body = kind.to_vec();
    body.extend_from_slice(data);
    v.extend_from_slice(&body);
    v.extend_from_slice(&crc32(&body).to_be_bytes());
    v
}

#[test]
fn huge_image_is_refused_up_front_with_an_estimate() {
    let d = tmp("huge");
    // A PNG header announcing 200000 x 200000 pixels: refused from the header alone.
    let mut png = b"\x89PNG\r\n\x1a\n".to_vec();
    let mut ihdr = 200_000u32.to_be_bytes().to_vec();
    ihdr.extend_from_slice(&200_000u32.to_be_bytes());
    ihdr.extend_from_slice(&[8, 0, 0, 0, 0]);
    png.extend(chunk(b"IHDR", &ihdr));
    png.extend(chunk(
        b"IDAT",
        &[0x78, 0x9c, 0x03, 0x00, 0x00, 0x00, 0x00, 0x01],
    ));
    png.extend(chunk(b"IEND", &[]));
    std::fs::write(d.join("mask.png"), &png).unwrap();
    write_npy_f32(&d.join("theta.npy"), &[2, 2], &[0.0; 4]);
    let err = fails(&[
        "harmonic",
        "--mask",
        d.join("mask.png").to_str().unwrap(),
        "--theta",
        d.join("theta.npy").to_str().unwrap(),
        "--out",
        d.join("o").to_str().unwrap(),
    ]);
    assert!(
        err.contains("mask.png") && err.contains("GiB") && err.contains("200000x200000"),
        "{err}"
    );
    no_outputs(&d.join("o"));
}

#[test]
fn run_too_large_for_memory_is_refused_with_the_estimate() {
    let s = scene("memory");
    let out = bin()
        .env("BENDFIELD_MAX_MEMORY", "2000000")
        .args([
            "harmonic",
            "--mask",
            s.join("mask.png").to_str().unwrap(),
            "--theta",
            s.join("gt/theta.npy").to_str().unwrap(),
            "--out",
            s.join("o").to_str().unwrap(),
        ])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1));
    assert!(
        err.contains("harmonic stage") && err.contains("MiB of memory, 1.9 MiB available"),
        "{err}"
    );
    no_outputs(&s.join("o"));
}

#[test]
fn theta_without_constraints_in_the_mask_is_refused() {
    let s = scene("noconstraint");
    write_npy_f32(&s.join("nan.npy"), &[48, 64], &vec![f32::NAN; 48 * 64]);
    let err = fails(&[
        "harmonic",
        "--mask",
        s.join("mask.png").to_str().unwrap(),
        "--theta",
        s.join("nan.npy").to_str().unwrap(),
        "--out",
        s.join("o").to_str().unwrap(),
    ]);
    assert!(
        err.contains("nan.npy") && err.contains("no finite angle"),
        "{err}"
    );
}

#[test]
fn unconstrained_patch_is_reported_with_size_and_location() {
    let d = tmp("patch");
    // Two patches: a 6x6 square with constraints, a 3x2 island without.
    let (w, h) = (12, 8);
    let mut mask = vec![0u8; w * h];
    let mut theta = vec![f32::NAN; w * h];
    for r in 1..7 {
        for c in 1..7 {
            mask[r * w + c] = 255;
            if r == 3 {
                theta[r * w + c] = 0.2;
            }
        }
    }
    for r in 2..4 {
        for c in 8..11 {
            mask[r * w + c] = 255;
        }
    }
    bendfield::io::png::write_luma8(&d.join("mask.png"), w, h, &mask).unwrap();
    write_npy_f32(&d.join("theta.npy"), &[h, w], &theta);
    let out = bin()
        .args([
            "harmonic",
            "--mask",
            d.join("mask.png").to_str().unwrap(),
            "--theta",
            d.join("theta.npy").to_str().unwrap(),
            "--out",
            d.join("o").to_str().unwrap(),
        ])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(
        err.contains("patch of 6 pixels starting at pixel [8, 2]"),
        "{err}"
    );
    let u = bendfield::io::npy::read_f32(&d.join("o/u.npy")).unwrap();
    assert!(u.data[2 * (2 * w + 8)].is_nan() && u.data[2 * (3 * w + 3)].is_finite());
}

#[test]
fn bad_arguments_get_usage_errors_not_panics() {
    for args in [
        vec!["synth", "--kind", "torus", "--out", "/tmp/x"],
        vec!["synth", "--size", "12", "--out", "/tmp/x"],
        vec!["harmonic"],
    ] {
        let out = bin().args(&args).output().unwrap();
        assert!(!out.status.success());
        assert!(!String::from_utf8_lossy(&out.stderr).contains("panicked"));
    }
    let d = tmp("small");
    let err = fails(&["synth", "--size", "8x8", "--out", d.to_str().unwrap()]);
    assert!(err.contains("8"), "{err}");
}

#[test]
fn demo_writes_its_outputs_and_says_where() {
    let d = tmp("demo");
    let out = bin()
        .current_dir(&d)
        .args(["demo", "--size", "96x96"])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert_ok(&out);
    for f in [
        "u.npy",
        "v.npy",
        "hatching.png",
        "run.json",
        "scene/sketch.png",
        "scene/gt/normals.npy",
    ] {
        assert!(d.join("bendfield-demo").join(f).exists(), "{f}");
    }
    assert!(text.contains("bendfield-demo"), "{text}");
}

fn run_args<'a>(s: &'a Path, out: &'a Path, extra: &[&'a str]) -> Vec<String> {
    let mut v: Vec<String> = vec![
        "run".into(),
        "--sketch".into(),
        s.join("sketch.png").display().to_string(),
        "--mask".into(),
        s.join("mask.png").display().to_string(),
        "--preset".into(),
        "clean".into(),
        "--out".into(),
        out.display().to_string(),
    ];
    v.extend(extra.iter().map(|e| e.to_string()));
    v
}

#[test]
fn run_writes_the_cross_field_and_its_pictures() {
    let s = scene("run");
    let out = s.join("o");
    let o = bin()
        .args(run_args(&s, &out, &["--stop-after", "cross_field"]))
        .output()
        .unwrap();
    assert_ok(&o);
    for f in [
        "u.npy",
        "v.npy",
        "normals.npy",
        "hatching.png",
        "orientation.png",
        "run.json",
    ] {
        assert!(out.join(f).exists(), "{f}");
    }
    let u = bendfield::io::npy::read_f32(&out.join("u.npy")).unwrap();
    let v = bendfield::io::npy::read_f32(&out.join("v.npy")).unwrap();
    assert_eq!(
        (u.shape.clone(), v.shape.clone()),
        (vec![48, 64, 2], vec![48, 64, 2])
    );
    let record: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("run.json")).unwrap()).unwrap();
    assert!(record["singularities"].is_array());
    assert_eq!(record["stages"][0]["name"], "cross_field");
    // With given angles too.
    let o = bin()
        .args(run_args(
            &s,
            &s.join("o2"),
            &["--theta", s.join("gt/theta.npy").to_str().unwrap()],
        ))
        .output()
        .unwrap();
    assert_ok(&o);
}

#[test]
fn run_refuses_blank_sketches_and_strokes_outside_the_mask() {
    let s = scene("blank");
    let (w, h) = (64, 48);
    for (name, value) in [("white.png", 255u8), ("black.png", 0u8)] {
        bendfield::io::png::write_rgb8(&s.join(name), w, h, &vec![value; w * h * 3]).unwrap();
        let mut args = run_args(&s, &s.join("o"), &[]);
        args[2] = s.join(name).display().to_string();
        let err = fails(&args.iter().map(String::as_str).collect::<Vec<_>>());
        assert!(
            err.contains("white") || err.contains("black") || err.contains("ink"),
            "{name}: {err}"
        );
        no_outputs(&s.join("o"));
    }
    // Strokes only outside the mask: a mask covering a stroke-free corner.
    let mut mask = vec![0u8; w * h];
    for r in 0..4 {
        for c in 0..4 {
            mask[r * w + c] = 255;
        }
    }
    bendfield::io::png::write_luma8(&s.join("corner.png"), w, h, &mask).unwrap();
    let mut args = run_args(&s, &s.join("o"), &[]);
    args[4] = s.join("corner.png").display().to_string();
    let err = fails(&args.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(
        err.contains("outside the mask") || err.contains("no stroke"),
        "{err}"
    );
    no_outputs(&s.join("o"));
}

#[test]
fn run_leaves_out_strokeless_patches_and_single_pixel_islands_with_a_warning() {
    let s = scene("islands");
    let mask = bendfield::io::png::read_mask(&s.join("mask.png")).unwrap();
    let (w, h) = (mask.width, mask.height);
    let mut bytes: Vec<u8> = mask
        .inside
        .iter()
        .map(|&m| if m { 255 } else { 0 })
        .collect();
    // Two single-pixel islands in the (white) top-left corner, away from any stroke.
    bytes[w + 1] = 255;
    bytes[3 * w + 3] = 255;
    bendfield::io::png::write_luma8(&s.join("islands.png"), w, h, &bytes).unwrap();
    let mut args = run_args(&s, &s.join("o"), &[]);
    args[4] = s.join("islands.png").display().to_string();
    let o = bin().args(&args).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains("patch of 1 pixels starting at pixel [1, 1]"),
        "{err}"
    );
    assert!(
        err.contains("patch of 1 pixels starting at pixel [3, 3]"),
        "{err}"
    );
    let u = bendfield::io::npy::read_f32(&s.join("o/u.npy")).unwrap();
    assert!(u.data[2 * (w + 1)].is_nan());
}

#[test]
fn run_refuses_bad_settings_and_hints() {
    let s = scene("settings");
    let o = s.join("o");
    let e = fails(
        &run_args(&s, &o, &["--set", "cross_field.beta.weight=abc"])
            .iter()
            .map(String::as_str)
            .collect::<Vec<_>>(),
    );
    assert!(e.contains("a weight is a number"), "{e}");
    let e = fails(
        &run_args(&s, &o, &["--set", "nonsense.key=1"])
            .iter()
            .map(String::as_str)
            .collect::<Vec<_>>(),
    );
    assert!(
        e.contains("unknown key") && e.contains("strokes.KEY"),
        "{e}"
    );
    let e = fails(
        &run_args(&s, &o, &["--set", "strokes.sigma_s=-3"])
            .iter()
            .map(String::as_str)
            .collect::<Vec<_>>(),
    );
    assert!(e.contains("sigma_s") || e.contains("non-negative"), "{e}");
    std::fs::write(s.join("bad.json"), "{\"hints\": [ {\"pixel\": [1, 2], }").unwrap();
    let e = fails(
        &run_args(&s, &o, &["--hints", s.join("bad.json").to_str().unwrap()])
            .iter()
            .map(String::as_str)
            .collect::<Vec<_>>(),
    );
    assert!(e.contains("bad.json") && e.contains("JSON"), "{e}");
    std::fs::write(
        s.join("out.json"),
        "{\"hints\": [ {\"pixel\": [0, 0], \"lean\": [1, 0]} ]}",
    )
    .unwrap();
    let e = fails(
        &run_args(&s, &o, &["--hints", s.join("out.json").to_str().unwrap()])
            .iter()
            .map(String::as_str)
            .collect::<Vec<_>>(),
    );
    assert!(
        e.contains("out.json") && e.contains("outside the mask"),
        "{e}"
    );
    no_outputs(&o);
}

#[test]
fn layers_folder_with_a_missing_mask_is_refused_before_computing() {
    let s = scene("layers-missing");
    let layers = s.join("layers");
    std::fs::create_dir_all(&layers).unwrap();
    std::fs::copy(s.join("sketch.png"), layers.join("l1.png")).unwrap();
    std::fs::copy(s.join("mask.png"), layers.join("l1_mask.png")).unwrap();
    std::fs::copy(s.join("sketch.png"), layers.join("l2.png")).unwrap();
    let out = s.join("out");
    let err = fails(&[
        "run",
        "--layers",
        layers.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(err.contains("l2.png has no mask l2_mask.png"), "{err}");
    no_outputs(&out);
}

#[test]
fn a_layer_whose_mask_does_not_match_its_sketch_is_refused() {
    let s = scene("layers-size");
    let small = tmp("layers-size-small");
    let o = bin()
        .args(["synth", "--kind", "cylinder", "--size", "40x40", "--out"])
        .arg(&small)
        .output()
        .unwrap();
    assert!(o.status.success());
    let out = s.join("out");
    let err = fails(&[
        "run",
        "--sketch",
        s.join("sketch.png").to_str().unwrap(),
        "--mask",
        s.join("mask.png").to_str().unwrap(),
        "--sketch",
        s.join("sketch.png").to_str().unwrap(),
        "--mask",
        small.join("mask.png").to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(err.contains("sketch is 64x48 but the mask"), "{err}");
    no_outputs(&out);
    let err = fails(&[
        "run",
        "--sketch",
        s.join("sketch.png").to_str().unwrap(),
        "--mask",
        s.join("mask.png").to_str().unwrap(),
        "--sketch",
        s.join("sketch.png").to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(err.contains("give them in pairs"), "{err}");
}

#[test]
fn contradictory_hints_in_one_patch_are_reported() {
    let s = scene("hints-contradict");
    // Two hints next to each other (one patch, one sign region) asking for opposite leans.
    let mask = bendfield::pipeline::inputs::load_mask(&s.join("mask.png")).unwrap();
    let sketch = bendfield::io::png::read_rgb(&s.join("sketch.png")).unwrap();
    let blank = |c: usize, r: usize| {
        (r.saturating_sub(3)..r + 4).all(|rr| {
            (c.saturating_sub(3)..c + 5).all(|cc| {
                mask.get(cc, rr) && sketch.data[rr * mask.width + cc].iter().all(|&x| x > 0.95)
            })
        })
    };
    let (mut c, mut r) = (0usize, 0usize);
    'find: for rr in 10..mask.height - 10 {
        for cc in 10..mask.width - 10 {
            if blank(cc, rr) {
                (c, r) = (cc, rr);
                break 'find;
            }
        }
    }
    let hints = s.join("bad_hints.json");
    std::fs::write(
        &hints,
        format!(
            r#"{{"hints": [{{"pixel": [{c}, {r}], "lean": [1.0, 0.0]}}, {{"pixel": [{}, {r}], "lean": [-1.0, 0.0]}}]}}"#,
            c + 1
        ),
    )
    .unwrap();
    let out = s.join("out");
    let err = fails(&[
        "run",
        "--sketch",
        s.join("sketch.png").to_str().unwrap(),
        "--mask",
        s.join("mask.png").to_str().unwrap(),
        "--theta",
        s.join("gt/theta.npy").to_str().unwrap(),
        "--hints",
        hints.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(err.contains("contradict"), "{err}");
    assert!(!out.join("normals.npy").exists());
}

/// A spec whose terms leave unknowns free (bend2d without its smoothness terms) fails in
/// bend2d's multigrid with one line naming the pipeline stage, the solver chain down to the
/// coarsest level's factorization, a pixel of the undetermined coarse node and its patch,
/// instead of a bare unknown index; nothing is written.
#[test]
fn an_undetermined_coarse_level_names_the_stage_and_a_pixel_and_writes_nothing() {
    let s = tmp("undetermined-coarse");
    synth_into(&s, "cylinder", "96x96");
    let out = s.join("out");
    let err = fails(&[
        "run",
        "--sketch",
        s.join("sketch.png").to_str().unwrap(),
        "--mask",
        s.join("mask.png").to_str().unwrap(),
        "--set",
        "bend2d.bend2d.weight=0",
        "--set",
        "bend2d.cross_harmonic.weight=0",
        "--out",
        out.to_str().unwrap(),
    ]);
    for word in [
        "stage bend2d: levenberg-marquardt: multigrid: coarsest level",
        "not determined by any term",
        "at pixel [",
        "of 1 patches",
    ] {
        assert!(err.contains(word), "{word:?} missing from {err}");
    }
    no_outputs(&out);
}

/// A 3D stage stopped before its constraint tolerance (one outer iteration of the augmented
/// Lagrangian) fails the run with one line naming the stage, the iteration, the residual and
/// the worst pixel, and leaves no output (issue 13, "Bad input"; bend3d likewise).
#[test]
fn a_3d_stage_short_of_its_constraint_tolerance_names_it_and_writes_nothing() {
    let s = tmp("constraint-tolerance");
    synth_into(&s, "cylinder", "96x96");
    let input = |f: &str| s.join(f).to_str().unwrap().to_string();
    let (sketch, mask, hints) = (input("sketch.png"), input("mask.png"), input("hints.json"));
    let common = [
        "run", "--preset", "clean", "--sketch", &sketch, "--mask", &mask, "--hints", &hints,
    ];
    for (stage, settings) in [
        (
            "refine3d",
            &[
                "--energy",
                "refine3d",
                "--set",
                "refine3d.solver.kind=augmented_lagrangian",
                "--set",
                "refine3d.solver.max_outer=1",
            ][..],
        ),
        (
            "bend3d",
            &[
                "--set",
                "bend3d.solver.max_outer=1",
                "--set",
                "bend3d.solver.branch_newton=off",
                "--set",
                "bend3d.solver.coarse_levels=0",
            ][..],
        ),
    ] {
        let out = s.join(format!("out_{stage}"));
        let mut args: Vec<&str> = common.to_vec();
        args.extend_from_slice(settings);
        args.extend_from_slice(&["--out", out.to_str().unwrap()]);
        let err = fails(&args);
        for word in [
            format!("stage {stage}:"),
            "outer iteration 1".to_string(),
            "above the tolerance 1e-6".to_string(),
            "at pixel [".to_string(),
            "no normals were written".to_string(),
        ] {
            assert!(err.contains(&word), "{stage}: {word:?} missing from {err}");
        }
        no_outputs(&out);
    }
}

#[test]
fn texture_image_is_mapped_and_a_bad_one_is_refused_up_front() {
    let s = scene("texture");
    let out = s.join("out");
    let bad = fails(&[
        "run",
        "--sketch",
        s.join("sketch.png").to_str().unwrap(),
        "--mask",
        s.join("mask.png").to_str().unwrap(),
        "--texture",
        s.join("missing.png").to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(bad.contains("missing.png"), "{bad}");
    no_outputs(&out);
    let ok = bin()
        .args(["run", "--preset", "clean", "--sketch"])
        .arg(s.join("sketch.png"))
        .arg("--mask")
        .arg(s.join("mask.png"))
        .arg("--theta")
        .arg(s.join("gt/theta.npy"))
        .arg("--texture")
        .arg(s.join("sketch.png"))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert_ok(&ok);
    for f in ["texture.png", "st.npy", "depth.npy", "surface.obj"] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
}

#[test]
fn a_hint_on_a_discontinuity_stroke_is_refused() {
    let s = scene("hint-on-stroke");
    let o = s.join("o");
    let mask = image::open(s.join("mask.png")).unwrap().to_luma8();
    let (w, h) = mask.dimensions();
    // A discontinuity stroke: a dark column through the mask's widest row's middle.
    let row = (0..h)
        .max_by_key(|&r| (0..w).filter(|&c| mask.get_pixel(c, r)[0] > 127).count())
        .unwrap();
    let inside: Vec<u32> = (0..w)
        .filter(|&c| mask.get_pixel(c, row)[0] > 127)
        .collect();
    let col = inside[inside.len() / 2];
    let mut stroke = image::GrayImage::from_pixel(w, h, image::Luma([255]));
    for r in 0..h {
        for c in col.saturating_sub(1)..=(col + 1).min(w - 1) {
            stroke.put_pixel(c, r, image::Luma([0]));
        }
    }
    stroke.save(s.join("disc.png")).unwrap();
    std::fs::write(
        s.join("on_stroke.json"),
        format!("{{\"hints\": [ {{\"pixel\": [{col}, {row}], \"lean\": [1, 0]}} ]}}"),
    )
    .unwrap();
    let e = fails(
        &run_args(
            &s,
            &o,
            &[
                "--discontinuities",
                s.join("disc.png").to_str().unwrap(),
                "--hints",
                s.join("on_stroke.json").to_str().unwrap(),
            ],
        )
        .iter()
        .map(String::as_str)
        .collect::<Vec<_>>(),
    );
    assert!(e.contains("discontinuity"), "{e}");
    no_outputs(&o);
}

#[test]
fn synth_takes_view_angles_and_refuses_empty_views_in_one_line() {
    let d = tmp("synth-view");
    let o = bin()
        .args([
            "synth", "--kind", "arch", "--size", "48x48", "--pitch", "45",
        ])
        .args(["--yaw", "-20", "--roll", "10", "--out"])
        .arg(&d)
        .output()
        .unwrap();
    assert_ok(&o);
    let meta: serde_json::Value = bendfield::io::json::read_json(&d.join("scene.json")).unwrap();
    assert_eq!(meta["view"]["pitch_deg"].as_f64().unwrap(), 45.0);
    assert_eq!(meta["view"]["yaw_deg"].as_f64().unwrap(), -20.0);
    assert_eq!(meta["surface"]["kind"], "arch");
    // Straight down the tube's axis: nothing front-facing, refused before writing.
    let bad = tmp("synth-view-bad");
    let err = fails(&[
        "synth",
        "--yaw",
        "0",
        "--pitch",
        "90",
        "--size",
        "48x48",
        "--out",
        bad.to_str().unwrap(),
    ]);
    assert!(
        err.contains("front-facing pixels") && err.trim().lines().count() == 1,
        "{err}"
    );
    assert!(!bad.join("scene.json").exists());
    let err = fails(&["synth", "--pitch", "inf", "--out", bad.to_str().unwrap()]);
    assert!(err.contains("not finite"), "{err}");
}

/// Bounded inputs (issue 16): devices, folders and pipes are refused before reading, a file
/// over the memory-derived limit is refused with its size, and BENDFIELD_MAX_MEMORY must be
/// a positive number of bytes.
#[test]
fn inputs_are_bounded_before_reading() {
    let d = tmp("bounded");
    let scene = d.join("scene");
    synth_into(&scene, "cylinder", "48x48");
    let (sketch, mask) = (scene.join("sketch.png"), scene.join("mask.png"));
    let out = d.join("out");
    let s = |p: &Path| p.display().to_string();
    if Path::new("/dev/zero").exists() {
        let err = fails(&[
            "run",
            "--sketch",
            "/dev/zero",
            "--mask",
            &s(&mask),
            "--out",
            &s(&out),
        ]);
        assert!(err.contains("/dev/zero: not a regular file"), "{err}");
    }
    let err = fails(&[
        "run",
        "--sketch",
        &s(&scene),
        "--mask",
        &s(&mask),
        "--out",
        &s(&out),
    ]);
    assert!(err.contains("not a regular file"), "{err}");
    let run_with_memory = |value: &str| {
        let r = bin()
            .env("BENDFIELD_MAX_MEMORY", value)
            .args([
                "run",
                "--sketch",
                &s(&sketch),
                "--mask",
                &s(&mask),
                "--out",
                &s(&out),
            ])
            .output()
            .unwrap();
        assert_eq!(r.status.code(), Some(1));
        String::from_utf8_lossy(&r.stderr).to_string()
    };
    let err = run_with_memory("100");
    assert!(err.contains("is over the input limit of 25 B"), "{err}");
    for bad in ["abc", "0", "-5", "1.5"] {
        let err = run_with_memory(bad);
        assert!(err.contains("BENDFIELD_MAX_MEMORY"), "{bad}: {err}");
    }
    assert!(!out.exists());
}

/// Small drawings (issue 16): the synthetic scenes place their hints off the black strokes
/// (one hint below 40 px), so a run on a small scene with its own hints is not refused; the
/// demo runs from 16x16 and refuses smaller sizes with the minimum.
#[test]
fn small_scenes_keep_their_hints_valid_and_the_demo_names_its_minimum() {
    let d = tmp("small");
    let s = |p: &Path| p.display().to_string();
    for (kind, size) in [
        ("cylinder", "16x16"),
        ("cylinder", "32x32"),
        ("arch", "16x16"),
        ("wave", "24x24"),
    ] {
        let scene = d.join(format!("{kind}-{size}"));
        synth_into(&scene, kind, size);
        let run = bin()
            .args(["run", "--sketch", &s(&scene.join("sketch.png")), "--mask"])
            .arg(scene.join("mask.png"))
            .arg("--hints")
            .arg(scene.join("hints.json"))
            .arg("--out")
            .arg(d.join(format!("out-{kind}-{size}")))
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&run.stderr);
        assert!(run.status.success(), "{kind} {size}: {err}");
        assert!(!err.contains("discontinuity"), "{err}");
    }
    // The demo from its smallest size up; below it a clear minimum, nothing written.
    for size in ["16x16", "20x20", "32x32"] {
        let demo = bin()
            .args([
                "demo",
                "--size",
                size,
                "--out",
                &s(&d.join(format!("demo{size}"))),
            ])
            .output()
            .unwrap();
        assert!(
            demo.status.success(),
            "{size}: {}",
            String::from_utf8_lossy(&demo.stderr)
        );
    }
    let err = fails(&["demo", "--size", "12x12", "--out", &s(&d.join("demo"))]);
    assert!(err.contains("out of range (16 to 8192 pixels)"), "{err}");
    assert!(!d.join("demo").exists());
}

/// Replay verifies its record (issue 16): an edited value, a missing field, a field of the
/// wrong type or an unknown field is refused naming it; the untouched record replays.
#[test]
fn replay_refuses_edited_or_malformed_records() {
    let d = tmp("replay-verify");
    let s = |p: &Path| p.display().to_string();
    let scene = d.join("scene");
    synth_into(&scene, "cylinder", "48x48");
    let first = d.join("first");
    assert!(bin()
        .args(["run", "--sketch", &s(&scene.join("sketch.png")), "--mask"])
        .arg(scene.join("mask.png"))
        .arg("--out")
        .arg(&first)
        .output()
        .unwrap()
        .status
        .success());
    let record: serde_json::Value =
        serde_json::from_slice(&std::fs::read(first.join("run.json")).unwrap()).unwrap();
    let replay_with = |edit: &dyn Fn(&mut serde_json::Value)| -> String {
        let mut r = record.clone();
        edit(&mut r);
        let path = d.join("edited.json");
        std::fs::write(&path, serde_json::to_vec(&r).unwrap()).unwrap();
        fails(&["replay", &s(&path), "--out", &s(&d.join("again"))])
    };
    let err = replay_with(&|r| r["replay"]["preset"] = "clean".into());
    assert!(err.contains("the record was edited"), "{err}");
    let err = replay_with(&|r| {
        r["spec_toml"] = r["spec_toml"]
            .as_str()
            .unwrap()
            .replace("weight = 0.1", "weight = 0.2")
            .into()
    });
    assert!(err.contains("the record was edited"), "{err}");
    let err = replay_with(&|r| {
        r["replay"].as_object_mut().unwrap().remove("hints");
    });
    assert!(err.contains("replay.hints is missing"), "{err}");
    let err = replay_with(&|r| r["replay"]["sketch"] = "x.png".into());
    assert!(
        err.contains("replay.sketch must be a list of paths"),
        "{err}"
    );
    let err = replay_with(&|r| r["replay"]["set"] = "a=b".into());
    assert!(err.contains("replay.set is not a field"), "{err}");
    let err = replay_with(&|r| {
        r.as_object_mut().unwrap().remove("replay_sha256");
    });
    assert!(err.contains("replay_sha256"), "{err}");
    let again = bin()
        .arg("replay")
        .arg(first.join("run.json"))
        .arg("--out")
        .arg(d.join("again"))
        .output()
        .unwrap();
    assert_ok(&again);
    for f in ["normals.npy", "u.npy", "v.npy"] {
        assert_eq!(
            std::fs::read(first.join(f)).unwrap(),
            std::fs::read(d.join("again").join(f)).unwrap(),
            "{f}"
        );
    }
}

/// Messages (issue 16): a malformed hints file names the hint and the field, a blank sketch
/// names its file, and a layered run's composite run.json carries its layers' warnings.
#[test]
fn messages_name_the_file_and_the_field() {
    let d = tmp("messages");
    let s = |p: &Path| p.display().to_string();
    let scene = d.join("scene");
    synth_into(&scene, "wave", "32x32");
    let (sketch, mask) = (s(&scene.join("sketch.png")), s(&scene.join("mask.png")));
    let out = s(&d.join("out"));
    let hints = d.join("hints.json");
    for (text, want) in [
        (
            r#"{"hints":[{"pixel":[10,10],"lean":[1,0,0]}]}"#,
            "hint 0: lean must be two numbers [dx, dy], found [1,0,0]",
        ),
        (
            r#"{"hints":[{"pixel":[10.5,10],"lean":[1,0]}]}"#,
            "hint 0: pixel must be whole numbers",
        ),
        (r#"{"hint":[]}"#, "unknown field \"hint\""),
        (r#"{"hints":[{"pixel":[10,10]}]}"#, "hint 0: no lean"),
    ] {
        std::fs::write(&hints, text).unwrap();
        let err = fails(&[
            "run",
            "--sketch",
            &sketch,
            "--mask",
            &mask,
            "--hints",
            &s(&hints),
            "--out",
            &out,
        ]);
        assert!(
            err.contains("hints.json: ") && err.contains(want),
            "{text}: {err}"
        );
    }
    // A white sketch of the right size.
    let blank = d.join("blank.png");
    let white = vec![255u8; 32 * 32 * 3];
    image::save_buffer(&blank, &white, 32, 32, image::ExtendedColorType::Rgb8).unwrap();
    let err = fails(&[
        "run",
        "--sketch",
        &s(&blank),
        "--mask",
        &mask,
        "--out",
        &out,
    ]);
    assert!(err.contains("blank.png: the sketch is blank"), "{err}");
    // Two layers whose masks have an isolated pixel in a corner (a patch without strokes,
    // left out with a warning): each layer warns, and so does the composite.
    let layers = d.join("layers");
    std::fs::create_dir_all(&layers).unwrap();
    let mut m = image::open(scene.join("mask.png")).unwrap().to_luma8();
    assert_eq!(m.get_pixel(0, 0).0[0], 0);
    m.put_pixel(0, 0, image::Luma([255]));
    for k in 1..=2 {
        std::fs::copy(scene.join("sketch.png"), layers.join(format!("l{k}.png"))).unwrap();
        m.save(layers.join(format!("l{k}_mask.png"))).unwrap();
    }
    let run = bin()
        .args(["run", "--layers", &s(&layers), "--out", &out])
        .output()
        .unwrap();
    assert!(run.status.success());
    let record: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.join("out/run.json")).unwrap()).unwrap();
    let layer_warnings: usize = record["layers"]
        .as_array()
        .unwrap()
        .iter()
        .map(|l| l["warnings"].as_array().unwrap().len())
        .sum();
    let top = record["warnings"].as_array().unwrap();
    assert!(layer_warnings >= 2, "{record}");
    assert_eq!(top.len(), layer_warnings);
    assert!(top
        .iter()
        .all(|w| w.as_str().unwrap().starts_with("layer ")));
}

/// Unknowns no term determines (issue 16): the error names the pixel, not a pivot index.
#[test]
fn undetermined_unknowns_are_named_by_pixel() {
    let d = tmp("undetermined");
    let s = |p: &Path| p.display().to_string();
    let (w, h) = (32u32, 32u32);
    let mut sketch = vec![255u8; (w * h * 3) as usize];
    // A red stroke down column 10 and black rows elsewhere: the one mask pixel is a
    // stroke pixel, a patch of its own whose cross the strokes alone do not determine.
    for y in 0..h {
        let i = ((y * w + 10) * 3) as usize;
        sketch[i..i + 3].copy_from_slice(&[255, 0, 0]);
    }
    for x in 0..w {
        let i = ((4 * w + x) * 3) as usize;
        sketch[i..i + 3].copy_from_slice(&[0, 0, 0]);
    }
    let mut mask = vec![0u8; (w * h) as usize];
    mask[(10 * w + 10) as usize] = 255;
    let (sp, mp) = (d.join("sketch.png"), d.join("mask.png"));
    image::save_buffer(&sp, &sketch, w, h, image::ExtendedColorType::Rgb8).unwrap();
    image::save_buffer(&mp, &mask, w, h, image::ExtendedColorType::L8).unwrap();
    let err = fails(&[
        "run",
        "--sketch",
        &s(&sp),
        "--mask",
        &s(&mp),
        "--out",
        &s(&d.join("o")),
    ]);
    assert!(
        err.contains("the unknown at pixel [10, 10]") && err.contains("in patch 0"),
        "{err}"
    );
    assert!(!err.contains("NonPositivePivot"), "{err}");
}

/// The row names of a `bench --json` report, in order.
fn bench_rows(report: &serde_json::Value) -> Vec<&str> {
    report["rows"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["row"].as_str().unwrap())
        .collect()
}

/// `bench --json ARGS` on a 40 px synthetic cylinder, its report.
fn bench_json_on_a_cylinder(name: &str, args: &[&str]) -> serde_json::Value {
    let d = tmp(name);
    let scene = d.join("scene");
    synth_into(&scene, "cylinder", "40x40");
    let out = bin()
        .arg("bench")
        .args(args)
        .arg("--json")
        .arg("--sketch")
        .arg(scene.join("sketch.png"))
        .arg("--mask")
        .arg(scene.join("mask.png"))
        .arg("--out")
        .arg(d.join("scratch"))
        .output()
        .unwrap();
    assert_ok(&out);
    serde_json::from_slice(&out.stdout).unwrap()
}

/// `bench --json`: one JSON object with the rows in stage order, the peak memory and the
/// memory guard's estimate (issue 12).
#[test]
fn bench_json_reports_rows_in_stage_order_and_memory() {
    let v = bench_json_on_a_cylinder("bench-json", &["--repeat", "2", "--stop-after", "param"]);
    assert_eq!(v["runs"], 2);
    let rows = bench_rows(&v);
    let pos = |prefix: &str| rows.iter().position(|r| r.starts_with(prefix)).unwrap();
    assert!(pos("cross_field.") < pos("bend2d.") && pos("bend2d.") < pos("bend3d."));
    assert_eq!(*rows.last().unwrap(), "wall_total");
    assert!(v["memory_estimate_bytes"].as_u64().unwrap() > 0);
    if cfg!(target_os = "linux") {
        assert!(v["peak_resident_bytes"].as_u64().unwrap() > 0);
    }
}

/// `bench` without --stop-after times the whole pipeline, as `run` runs it: the 3D stage,
/// the height field and the parametrization have rows.
#[test]
fn bench_times_the_whole_pipeline_by_default() {
    let v = bench_json_on_a_cylinder("bench-default", &["--repeat", "1"]);
    let rows = bench_rows(&v);
    for row in ["bend3d.total", "height.total", "param.total"] {
        assert!(rows.contains(&row), "{row} not in {rows:?}");
    }
}

/// `bench --layers`: the whole drawing timed, one row per layer and stage.
#[test]
fn bench_layers_reports_rows_per_layer() {
    let d = tmp("bench-layers");
    let scene = d.join("scene");
    synth_into(&scene, "cylinder", "40x40");
    let layers = d.join("layers");
    std::fs::create_dir_all(&layers).unwrap();
    for k in 1..=2 {
        std::fs::copy(scene.join("sketch.png"), layers.join(format!("l{k}.png"))).unwrap();
        std::fs::copy(
            scene.join("mask.png"),
            layers.join(format!("l{k}_mask.png")),
        )
        .unwrap();
    }
    let out = bin()
        .args([
            "bench",
            "--repeat",
            "1",
            "--stop-after",
            "bend2d",
            "--json",
            "--layers",
        ])
        .arg(&layers)
        .arg("--out")
        .arg(d.join("scratch"))
        .output()
        .unwrap();
    assert_ok(&out);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["layers"], 2);
    let rows = bench_rows(&v);
    for row in [
        "l1.bend2d.total",
        "l2.bend2d.total",
        "l2.cross_field.total",
        "wall_total",
    ] {
        assert!(rows.contains(&row), "{row} not in {rows:?}");
    }
    // --layers with --sketch is refused by the parser.
    let out = bin()
        .args(["bench", "--layers"])
        .arg(&layers)
        .arg("--sketch")
        .arg(scene.join("sketch.png"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
}

/// `--quiet` leaves stderr empty on a run that would warn; `--threads` takes 1 to 1024 and
/// gives the same outputs (issue 14).
#[test]
fn quiet_and_threads() {
    let d = tmp("quiet");
    let scene = d.join("scene");
    synth_into(&scene, "wave", "32x32");
    // A mask with an isolated corner pixel: the run warns about the left-out patch.
    let mut m = image::open(scene.join("mask.png")).unwrap().to_luma8();
    m.put_pixel(0, 0, image::Luma([255]));
    m.save(scene.join("mask.png")).unwrap();
    let run = |extra: &[&str], out: &str| {
        bin()
            .args(extra)
            .arg("run")
            .arg("--sketch")
            .arg(scene.join("sketch.png"))
            .arg("--mask")
            .arg(scene.join("mask.png"))
            .arg("--out")
            .arg(d.join(out))
            .output()
            .unwrap()
    };
    let loud = run(&[], "loud");
    assert!(String::from_utf8_lossy(&loud.stderr).contains("warning"));
    let quiet = run(&["--quiet", "--threads", "1"], "quiet");
    assert!(quiet.status.success());
    assert!(
        quiet.stderr.is_empty(),
        "{}",
        String::from_utf8_lossy(&quiet.stderr)
    );
    for f in ["u.npy", "normals.npy"] {
        assert_eq!(
            std::fs::read(d.join("loud").join(f)).unwrap(),
            std::fs::read(d.join("quiet").join(f)).unwrap()
        );
    }
    // A usage error (exit 2, one line): tests/cli_conventions.rs.
    let out = bin()
        .args(["--threads", "0", "demo", "--out"])
        .arg(d.join("x"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("'--threads <N>'"));
}
