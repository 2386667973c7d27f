//! `bendfield quads` end to end (Fig. 23): a generated skewed cube is run through the
//! pipeline and meshed with its own non-orthogonal cross and with the orthogonal
//! counterpart; the non-orthogonal quads match the cube's true image-space skew, the
//! orthogonal ones do not. Bad inputs give one `error:` line and write nothing.

mod common;

use bendfield::cli::run_from;
use bendfield::spec::Registry;
use std::path::Path;
use std::sync::OnceLock;

fn bendfield(args: &[&str]) -> bendfield::Result<()> {
    let all = std::iter::once("bendfield").chain(args.iter().copied());
    run_from(all, &Registry::builtin())
}

fn tmp(name: &str) -> common::TestDir {
    common::TestDir::absent("quads", name)
}

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 temp path")
}

/// A 224x224 skewed cube scene and its run (clean preset, the scene's hints), built once
/// (a static is never dropped: these two folders stay in `target/tmp`).
fn fixture() -> &'static (common::TestDir, common::TestDir) {
    static F: OnceLock<(common::TestDir, common::TestDir)> = OnceLock::new();
    F.get_or_init(|| {
        let (scene, run) = (tmp("scene"), tmp("run"));
        bendfield(&[
            "--quiet",
            "synth",
            "--kind",
            "skewed_cube",
            "--size",
            "224x224",
            "--out",
            s(&scene),
        ])
        .unwrap();
        bendfield(&[
            "--quiet",
            "run",
            "--sketch",
            s(&scene.join("sketch.png")),
            "--mask",
            s(&scene.join("mask.png")),
            "--hints",
            s(&scene.join("hints.json")),
            "--preset",
            "clean",
            "--out",
            s(&run),
        ])
        .unwrap();
        (scene, run)
    })
}

fn quads_json(dir: &Path) -> serde_json::Value {
    bendfield::io::json::read_json(&dir.join("quads.json")).unwrap()
}

/// The OBJ read back: (vertices, texture coordinates, faces as (v, vt) index pairs).
fn parse_obj(path: &Path) -> (usize, usize, Vec<Vec<(usize, usize)>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let (mut v, mut vt, mut faces) = (0, 0, Vec::new());
    for line in text.lines() {
        let mut it = line.split_whitespace();
        match it.next() {
            Some("v") => {
                assert_eq!(it.clone().count(), 3, "{line}");
                assert!(
                    it.all(|x| x.parse::<f64>().is_ok_and(f64::is_finite)),
                    "{line}"
                );
                v += 1;
            }
            Some("vt") => {
                assert_eq!(it.clone().count(), 2, "{line}");
                assert!(it.all(|x| x.parse::<f64>().is_ok()), "{line}");
                vt += 1;
            }
            Some("f") => faces.push(
                it.map(|c| {
                    let (a, b) = c.split_once('/').expect("f a/a");
                    (a.parse().unwrap(), b.parse().unwrap())
                })
                .collect(),
            ),
            Some("#") | None => {}
            Some(other) => panic!("unexpected OBJ record {other}"),
        }
    }
    (v, vt, faces)
}

#[test]
fn cube_quads_follow_the_true_skew_and_orthogonal_ones_miss_it() {
    let (scene, run) = fixture();
    let (skewed, ortho) = (tmp("skewed"), tmp("ortho"));
    bendfield(&[
        "--quiet",
        "quads",
        s(run),
        "--out",
        s(&skewed),
        "--truth",
        s(scene),
    ])
    .unwrap();
    bendfield(&[
        "--quiet",
        "quads",
        s(run),
        "--out",
        s(&ortho),
        "--orthogonal",
        "--truth",
        s(scene),
    ])
    .unwrap();
    let (a, b) = (quads_json(&skewed), quads_json(&ortho));
    assert_eq!(a["source"], "st.npy");
    assert_eq!(b["source"], "re-solved");
    assert_eq!(
        (a["cross"].as_str(), b["cross"].as_str()),
        (Some("non-orthogonal"), Some("orthogonal"))
    );
    let count = |r: &serde_json::Value| r["quads"]["quads"].as_u64().unwrap();
    assert!(
        count(&a) > 10 && count(&b) > 10,
        "{} and {} quads",
        count(&a),
        count(&b)
    );
    let skew = |r: &serde_json::Value, k: &str| r[k]["error"]["mean_deg"].as_f64().unwrap();
    // The cube's faces are 56-68 degrees in the image: orthogonal quads miss that by 20-35.
    assert!(skew(&a, "skew_vs_truth") < 10.0, "{a}");
    assert!(skew(&b, "skew_vs_truth") > 15.0, "{b}");
    assert!(skew(&a, "skew_vs_truth") < skew(&b, "skew_vs_truth"));
    assert!(skew(&a, "skew_vs_field") < skew(&b, "skew_vs_field"));
    let edges = |r: &serde_json::Value| r["edge_vs_truth"]["mean_deg"].as_f64().unwrap();
    assert!(edges(&a) < edges(&b), "{} vs {}", edges(&a), edges(&b));
    for (dir, r) in [(&skewed, &a), (&ortho, &b)] {
        let (v, vt, faces) = parse_obj(&dir.join("quads.obj"));
        assert_eq!(v, vt);
        assert_eq!(faces.len() as u64, count(r));
        assert_eq!(r["obj_vertices"].as_u64(), Some(v as u64));
        for f in &faces {
            assert_eq!(f.len(), 4);
            assert!(f.iter().all(|&(a, b)| a == b && a >= 1 && a <= v));
        }
        assert!(dir.join("quads.png").is_file());
        // The flowlines are measured, and a flat face turns them little.
        let t = &r["flowlines"]["turning"];
        assert!(
            t["count"].as_u64().unwrap() > 0 && t["mean_deg"].as_f64().unwrap() < 10.0,
            "{t}"
        );
    }
}

#[test]
fn the_same_inputs_give_the_same_bytes_and_a_new_spacing_re_solves() {
    let (_, run) = fixture();
    let (one, two, fine) = (tmp("det1"), tmp("det2"), tmp("fine"));
    for d in [&one, &two] {
        bendfield(&["--quiet", "quads", s(run), "--out", s(d), "--orthogonal"]).unwrap();
    }
    for f in ["quads.obj", "quads.png", "quads.json"] {
        assert_eq!(
            std::fs::read(one.join(f)).unwrap(),
            std::fs::read(two.join(f)).unwrap(),
            "{f} differs between two identical runs"
        );
    }
    // A second run into the same folder replaces it (quads.json marks it as ours).
    bendfield(&["--quiet", "quads", s(run), "--out", s(&one)]).unwrap();
    bendfield(&[
        "--quiet",
        "quads",
        s(run),
        "--out",
        s(&fine),
        "--spacing",
        "8",
    ])
    .unwrap();
    let (coarse, fine) = (quads_json(&one), quads_json(&fine));
    assert_eq!(fine["source"], "re-solved");
    assert_eq!(fine["spacing_px"].as_f64(), Some(8.0));
    let n = |r: &serde_json::Value| r["quads"]["quads"].as_u64().unwrap();
    assert!(n(&fine) > 2 * n(&coarse), "{} vs {}", n(&fine), n(&coarse));
}

/// Copies a run folder, leaving out `skip`.
fn copy_run(from: &Path, to: &Path, skip: &[&str]) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap().flatten() {
        let name = e.file_name().to_string_lossy().to_string();
        if e.path().is_file() && !skip.contains(&name.as_str()) {
            std::fs::copy(e.path(), to.join(&name)).unwrap();
        }
    }
}

/// Runs `quads` and expects a one-line input error containing `want`; nothing is written.
fn refused(args: &[&str], out: &Path, want: &str) {
    let mut all = vec!["quads"];
    all.extend_from_slice(args);
    all.extend(["--out", s(out)]);
    let e = bendfield(&all).expect_err("expected a refusal").to_string();
    assert!(e.contains(want), "{want:?} not in: {e}");
    assert!(!e.contains('\n'), "more than one line: {e}");
    assert!(!out.exists(), "{} was written", out.display());
}

#[test]
fn bad_inputs_give_one_line_and_write_nothing() {
    let (scene, run) = fixture();
    let out = tmp("bad-out");
    for missing in ["st.npy", "transitions.npy", "field3d.npy"] {
        let old = tmp(&format!("old-{missing}"));
        copy_run(run, &old, &[missing]);
        refused(&[s(&old)], &out, &format!("{missing} is missing"));
        refused(&[s(&old)], &out, "rerun");
    }
    refused(&[s(scene)], &out, "run.json is missing");
    for bad in ["0", "-3", "NaN", "inf", "1e-6", "1.5"] {
        refused(&[s(run), "--spacing", bad], &out, "--spacing");
    }
    refused(&[s(run), "--spacing", "5000"], &out, "no quad fits");
    // Shapes that disagree with transitions.npy.
    let t = bendfield::io::npy::read_i8(&run.join("transitions.npy")).unwrap();
    let (h, w) = (t.shape[0], t.shape[1]);
    let narrow = tmp("narrow");
    copy_run(run, &narrow, &[]);
    bendfield::io::npy::write_f32(
        &narrow.join("st.npy"),
        &[h, w - 1, 2],
        &vec![0.0; h * (w - 1) * 2],
    )
    .unwrap();
    refused(&[s(&narrow)], &out, "does not match");
    let flat = tmp("flat-transitions");
    copy_run(run, &flat, &[]);
    bendfield::io::npy::write_i8(&flat.join("transitions.npy"), &[h * w * 2], &t.data).unwrap();
    refused(&[s(&flat)], &out, "expected (H, W, 2)");
    // The truth must be a scene of the same size.
    let small = tmp("small-scene");
    bendfield(&[
        "--quiet",
        "synth",
        "--kind",
        "skewed_cube",
        "--size",
        "64x64",
        "--out",
        s(&small),
    ])
    .unwrap();
    refused(&[s(run), "--truth", s(&small)], &out, "--truth");
    refused(&[s(run), "--truth", s(run)], &out, "gt");
    // The output folder may not hold the run.
    let e = bendfield(&["quads", s(run), "--out", s(run)])
        .unwrap_err()
        .to_string();
    assert!(e.contains("inside the output folder"), "{e}");
    assert!(run.join("st.npy").is_file());
}

/// A cut ending on the mask's border (a singularity there, or a seam that leaves the
/// patch): the transitions of the first row of nodes of each face are set to a quarter turn.
/// The mesher must not panic: quads stop at the seam.
#[test]
fn a_cut_on_the_mask_border_does_not_panic() {
    let (_, run) = fixture();
    let cut = tmp("border-cut");
    copy_run(run, &cut, &[]);
    let mut t = bendfield::io::npy::read_i8(&run.join("transitions.npy")).unwrap();
    let w = t.shape[1];
    // In every column, the right edge of the topmost node that has one: edges along the
    // mask's upper border, given a quarter turn.
    let mut changed = 0;
    for c in 0..w {
        let r = (1..t.shape[0]).find(|&r| t.data[(r * w + c) * 2] >= 0);
        if let Some(r) = r {
            t.data[(r * w + c) * 2] = 1;
            changed += 1;
        }
    }
    assert!(changed > 10);
    bendfield::io::npy::write_i8(&cut.join("transitions.npy"), &t.shape, &t.data).unwrap();
    let out = tmp("border-cut-out");
    for extra in [&[][..], &["--orthogonal"][..], &["--spacing", "6"][..]] {
        let mut args = vec!["--quiet", "quads", s(&cut), "--out", s(&out), "--force"];
        args.extend_from_slice(extra);
        if let Err(e) = bendfield(&args) {
            assert!(!e.to_string().contains('\n'), "{e}");
        }
    }
}
