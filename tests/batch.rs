//! `bendfield batch` through the binary: summary rows, --jobs 2 outputs byte-identical to
//! --jobs 1, --resume re-running only unfinished drawings, and each bad input (a sketch
//! without its mask, an unreadable PNG, two drawings of one name, the output folder inside
//! the input folder, a drawing whose run fails). Scenes come from `bendfield synth`.

mod common;

use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const BIN: &str = env!("CARGO_BIN_EXE_bendfield");
/// Small scenes: the whole pipeline runs in a fraction of a second.
const SIZE: &str = "64x48";

fn temp(name: &str) -> common::TestDir {
    common::TestDir::empty("batch", name)
}

fn bendfield(args: &[&str]) -> Output {
    Command::new(BIN)
        .arg("--quiet")
        .args(args)
        .output()
        .unwrap()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// A synthetic scene of `kind` (wave, cylinder) of `size`, in `dir/scene-KIND-SIZE`.
fn scene(dir: &Path, kind: &str, size: &str) -> PathBuf {
    let out = dir.join(format!("scene-{kind}-{size}"));
    if !out.exists() {
        let o = bendfield(&["synth", "--kind", kind, "--size", size, "--out", s(&out)]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    out
}

/// Copies a scene's sketch and mask into `input` as NAME.png and NAME_mask.png.
fn add_flat(input: &Path, scene: &Path, name: &str) {
    fs::copy(scene.join("sketch.png"), input.join(format!("{name}.png"))).unwrap();
    fs::copy(
        scene.join("mask.png"),
        input.join(format!("{name}_mask.png")),
    )
    .unwrap();
}

/// An input folder of three good drawings: wave and cyl (flat) and lay (two layers).
fn good_input(dir: &Path) -> PathBuf {
    let input = dir.join("in");
    fs::create_dir_all(&input).unwrap();
    let wave = scene(dir, "wave", SIZE);
    let cyl = scene(dir, "cylinder", SIZE);
    add_flat(&input, &wave, "wave");
    add_flat(&input, &cyl, "cyl");
    let lay = input.join("lay");
    fs::create_dir_all(&lay).unwrap();
    add_flat(&lay, &wave, "l1");
    add_flat(&lay, &cyl, "l2");
    input
}

/// summary.csv as (header, rows), each a map of column to cell.
fn summary(out: &Path) -> Vec<std::collections::BTreeMap<String, String>> {
    let text = fs::read_to_string(out.join("summary.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
    lines
        .map(|l| {
            // Test rows have no quoted cells except possibly the last (error).
            let cells: Vec<&str> = l.splitn(header.len(), ',').collect();
            header
                .iter()
                .cloned()
                .zip(cells.iter().map(|c| c.trim_matches('"').to_string()))
                .collect()
        })
        .collect()
}

fn row<'a>(
    rows: &'a [std::collections::BTreeMap<String, String>],
    drawing: &str,
) -> &'a std::collections::BTreeMap<String, String> {
    rows.iter()
        .find(|r| r["drawing"] == drawing)
        .unwrap_or_else(|| panic!("no row for {drawing}: {rows:?}"))
}

/// Every file under `dir` (relative path, bytes), run.json and convergence.svg left out
/// (they hold timings and the thread count).
fn files(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in fs::read_dir(&d).unwrap().flatten() {
            let p = e.path();
            let name = e.file_name().to_string_lossy().into_owned();
            if name.starts_with('.') || name == "run.json" || name == "summary.csv" {
                continue;
            }
            if p.is_dir() {
                stack.push(p);
            } else if name != "convergence.svg" {
                out.push((
                    p.strip_prefix(dir).unwrap().to_path_buf(),
                    fs::read(&p).unwrap(),
                ));
            }
        }
    }
    out.sort();
    out
}

#[test]
fn summary_has_a_row_per_drawing_with_its_figures() {
    let dir = temp("summary");
    let input = good_input(&dir);
    let out = dir.join("out");
    let o = bendfield(&["batch", s(&input), "--out", s(&out)]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rows = summary(&out);
    let names: Vec<&str> = rows.iter().map(|r| r["drawing"].as_str()).collect();
    assert_eq!(names, ["cyl", "lay", "wave"]);
    for r in &rows {
        assert_eq!(r["status"], "ok");
        assert!(r["pixels"].parse::<u64>().unwrap() > 0);
        assert!(r["seconds"].parse::<f64>().unwrap() >= 0.0);
        for stage in ["cross_field", "bend2d", "bend3d"] {
            assert!(
                r[&format!("{stage}_seconds")].parse::<f64>().is_ok(),
                "{r:?}"
            );
        }
        assert!(r["singularities"].parse::<usize>().is_ok());
        assert!(r["warnings"].parse::<usize>().is_ok());
        assert!(out.join(&r["drawing"]).join("normals.npy").is_file());
    }
    assert!(out.join("lay/layer_2/normals.npy").is_file());
}

#[test]
fn two_jobs_give_the_same_outputs_as_one() {
    let dir = temp("jobs");
    let input = good_input(&dir);
    let (one, two) = (dir.join("one"), dir.join("two"));
    for (out, jobs) in [(&one, "1"), (&two, "2")] {
        let o = bendfield(&["batch", s(&input), "--out", s(out), "--jobs", jobs]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let (a, b) = (files(&one), files(&two));
    assert!(a.len() > 30, "{} files", a.len());
    assert_eq!(a.len(), b.len());
    for ((pa, da), (pb, db)) in a.iter().zip(&b) {
        assert_eq!(pa, pb);
        assert!(
            da == db,
            "{} differs between --jobs 1 and --jobs 2",
            pa.display()
        );
    }
    // And the same as a one-by-one `bendfield run`.
    let single = dir.join("single");
    let o = bendfield(&[
        "run",
        "--sketch",
        s(&input.join("wave.png")),
        "--mask",
        s(&input.join("wave_mask.png")),
        "--out",
        s(&single),
    ]);
    assert!(o.status.success());
    assert_eq!(files(&single), files(&two.join("wave")));
}

#[test]
fn resume_reruns_only_unfinished_drawings() {
    let dir = temp("resume");
    let input = good_input(&dir);
    let out = dir.join("out");
    let first = bendfield(&["batch", s(&input), "--out", s(&out)]);
    assert!(first.status.success());
    fs::remove_dir_all(out.join("cyl")).unwrap();
    let o = bendfield(&[
        "batch",
        s(&input),
        "--out",
        s(&out),
        "--resume",
        "--jobs",
        "2",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rows = summary(&out);
    assert_eq!(row(&rows, "cyl")["status"], "ok");
    assert_eq!(row(&rows, "wave")["status"], "skipped (resumed)");
    assert_eq!(row(&rows, "lay")["status"], "skipped (resumed)");
    // A resumed row keeps the earlier run's figures.
    assert!(row(&rows, "wave")["pixels"].parse::<u64>().unwrap() > 0);
    assert!(out.join("cyl/normals.npy").is_file());
    // A changed input or spec is not a finished run of this batch.
    add_flat(&input, &scene(&dir, "cylinder", SIZE), "wave");
    let o = bendfield(&[
        "batch",
        s(&input),
        "--out",
        s(&out),
        "--resume",
        "--set",
        "strokes.sigma_s=5",
    ]);
    assert!(o.status.success());
    let rows = summary(&out);
    assert!(rows.iter().all(|r| r["status"] == "ok"), "{rows:?}");
    let o = bendfield(&[
        "batch",
        s(&input),
        "--out",
        s(&out),
        "--resume",
        "--set",
        "strokes.sigma_s=5",
    ]);
    assert!(o.status.success());
    let rows = summary(&out);
    assert!(
        rows.iter().all(|r| r["status"] == "skipped (resumed)"),
        "{rows:?}"
    );
    // Without --resume everything runs again.
    let o = bendfield(&["batch", s(&input), "--out", s(&out)]);
    assert!(o.status.success());
    assert!(summary(&out).iter().all(|r| r["status"] == "ok"));
}

/// Runs a batch expected to fail at the end: exit code 1, one `error:` line naming the
/// failed drawings, and summary.csv written.
fn failing_batch(input: &Path, out: &Path) -> Vec<std::collections::BTreeMap<String, String>> {
    let o = bendfield(&["batch", s(input), "--out", s(out), "--jobs", "2"]);
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.starts_with("error: batch: "), "{err}");
    summary(out)
}

#[test]
fn a_sketch_without_mask_an_unreadable_png_and_a_failing_run_are_recorded() {
    let dir = temp("bad");
    let input = good_input(&dir);
    let wave = scene(&dir, "wave", SIZE);
    fs::copy(wave.join("sketch.png"), input.join("nomask.png")).unwrap();
    fs::write(input.join("broken.png"), b"not a png").unwrap();
    fs::copy(wave.join("mask.png"), input.join("broken_mask.png")).unwrap();
    // A run that fails: the mask is not the sketch's size.
    let small = scene(&dir, "wave", "40x30");
    fs::copy(wave.join("sketch.png"), input.join("mismatch.png")).unwrap();
    fs::copy(small.join("mask.png"), input.join("mismatch_mask.png")).unwrap();
    let out = dir.join("out");
    let rows = failing_batch(&input, &out);
    assert_eq!(rows.len(), 6);
    let nomask = row(&rows, "nomask");
    assert_eq!(nomask["status"], "failed");
    assert!(
        nomask["error"].contains("nomask.png: the sketch has no mask nomask_mask.png"),
        "{nomask:?}"
    );
    let broken = row(&rows, "broken");
    assert_eq!(broken["status"], "failed");
    assert!(broken["error"].contains("broken.png"), "{broken:?}");
    let mismatch = row(&rows, "mismatch");
    assert_eq!(mismatch["status"], "failed");
    assert!(
        mismatch["error"].contains("sketch is 64x48 but the mask"),
        "{mismatch:?}"
    );
    for good in ["wave", "cyl", "lay"] {
        assert_eq!(row(&rows, good)["status"], "ok");
        assert!(out.join(good).join("normals.npy").is_file());
    }
    for bad in ["nomask", "broken", "mismatch"] {
        assert!(!out.join(bad).exists());
    }
}

#[test]
fn two_drawings_of_one_name_are_refused_up_front() {
    let dir = temp("dup");
    let input = good_input(&dir);
    let clash = input.join("wave");
    fs::create_dir_all(&clash).unwrap();
    add_flat(&clash, &scene(&dir, "wave", SIZE), "l1");
    let out = dir.join("out");
    let o = bendfield(&["batch", s(&input), "--out", s(&out)]);
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("two drawings are named \"wave\""), "{err}");
    assert!(!out.exists(), "nothing ran");
}

#[test]
fn an_output_folder_inside_the_input_folder_is_refused() {
    let dir = temp("inside");
    let input = good_input(&dir);
    for out in [input.join("results"), input.clone(), input.join("a/b")] {
        let o = bendfield(&["batch", s(&input), "--out", s(&out)]);
        assert_eq!(o.status.code(), Some(1));
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(
            err.contains("the output folder is inside the input folder"),
            "{err}"
        );
    }
    assert!(!input.join("results").exists());
}

#[test]
fn bad_arguments_are_one_line_errors() {
    let dir = temp("args");
    let input = good_input(&dir);
    let out = dir.join("out");
    for (args, expected) in [
        (vec!["--jobs", "0"], "--jobs 0: expected 1 to"),
        (vec!["--set", "strokes.nope=1"], "strokes.nope"),
    ] {
        let mut all = vec!["batch", s(&input), "--out", s(&out)];
        all.extend(args);
        let o = bendfield(&all);
        assert_eq!(o.status.code(), Some(1));
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(err.contains(expected), "{err}");
    }
    let empty = dir.join("empty");
    fs::create_dir_all(&empty).unwrap();
    let o = bendfield(&["batch", s(&empty), "--out", s(&out)]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("no drawings"));
}
