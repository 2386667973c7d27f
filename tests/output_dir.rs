//! Output folders replaced whole (issue 16): a failed or interrupted run leaves OUT as it
//! was, a completed one replaces it entirely, a second concurrent run is refused, stale
//! staging folders are cleaned, foreign folders and inputs inside OUT are refused.

mod common;

use bendfield::cli::run_from;
use bendfield::io::OutputDir;
use bendfield::spec::Registry;
use std::fs;
use std::path::Path;

fn scratch(name: &str) -> common::TestDir {
    common::TestDir::empty("outdir", name)
}

fn cli(args: &[&str]) -> bendfield::Result<()> {
    let mut all = vec!["bendfield"];
    all.extend_from_slice(args);
    run_from(all, &Registry::builtin())
}

fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

fn s(p: &Path) -> String {
    p.display().to_string()
}

#[test]
fn a_dropped_output_dir_leaves_the_target_as_it_was() {
    let root = scratch("drop");
    let out = root.join("out");
    fs::create_dir(&out).unwrap();
    fs::write(
        out.join("run.json"),
        r#"{"crate_version": "x", "command": "run"}"#,
    )
    .unwrap();
    fs::write(out.join("u.npy"), b"old").unwrap();
    {
        let dir = OutputDir::begin(&out, false).unwrap();
        assert!(dir.replaces());
        fs::write(dir.path().join("u.npy"), b"new").unwrap();
        // dropped: the run failed
    }
    assert_eq!(fs::read(out.join("u.npy")).unwrap(), b"old");
    assert_eq!(names(&root), [".out.bendfield-lock", "out"]);
    let dir = OutputDir::begin(&out, false).unwrap();
    fs::write(dir.path().join("v.npy"), b"new").unwrap();
    dir.commit().unwrap();
    // Replaced whole: the old files are gone, nothing else is left beside it.
    assert_eq!(names(&out), ["v.npy"]);
    assert_eq!(names(&root), [".out.bendfield-lock", "out"]);
}

#[test]
fn a_second_writer_is_refused_while_the_first_holds_the_folder() {
    let root = scratch("lock");
    let out = root.join("out");
    let first = OutputDir::begin(&out, false).unwrap();
    let err = OutputDir::begin(&out, false).unwrap_err().to_string();
    assert!(err.contains("another bendfield run is writing"), "{err}");
    assert!(!err.contains('\n'));
    drop(first);
    OutputDir::begin(&out, false).unwrap();
}

#[test]
fn leftovers_of_dead_runs_are_cleaned_and_a_moved_aside_result_restored() {
    let root = scratch("stale");
    let out = root.join("out");
    // A run killed while writing (pid 4000000 cannot be alive: above Linux's pid_max).
    fs::create_dir(root.join(".out.bendfield-staging-4000000")).unwrap();
    fs::write(root.join(".out.bendfield-staging-4000000/u.npy"), b"half").unwrap();
    // A run killed between moving OUT aside and renaming its staging folder in.
    fs::create_dir(root.join(".out.bendfield-old-4000001")).unwrap();
    fs::write(
        root.join(".out.bendfield-old-4000001/run.json"),
        r#"{"crate_version": "x", "command": "run"}"#,
    )
    .unwrap();
    let dir = OutputDir::begin(&out, false).unwrap();
    assert!(
        out.join("run.json").is_file(),
        "the previous result is back"
    );
    assert!(!root.join(".out.bendfield-staging-4000000").exists());
    assert!(!root.join(".out.bendfield-old-4000001").exists());
    drop(dir);
    // Names that only look alike are not touched.
    fs::create_dir(root.join(".out.bendfield-staging-notapid")).unwrap();
    drop(OutputDir::begin(&out, false).unwrap());
    assert!(root.join(".out.bendfield-staging-notapid").exists());
}

#[test]
fn foreign_folders_are_refused_unless_forced() {
    let root = scratch("foreign");
    let out = root.join("photos");
    fs::create_dir(&out).unwrap();
    fs::write(out.join("holiday.jpg"), b"jpeg").unwrap();
    let err = OutputDir::begin(&out, false).unwrap_err().to_string();
    assert!(
        err.contains("not written by bendfield") && err.contains("--force"),
        "{err}"
    );
    assert!(out.join("holiday.jpg").is_file());
    // An empty folder, or a file where the folder should be.
    let empty = root.join("empty");
    fs::create_dir(&empty).unwrap();
    OutputDir::begin(&empty, false).unwrap().commit().unwrap();
    let file = root.join("file");
    fs::write(&file, b"x").unwrap();
    let err = OutputDir::begin(&file, true).unwrap_err().to_string();
    assert!(err.contains("not a folder"), "{err}");
    OutputDir::begin(&out, true).unwrap().commit().unwrap();
    assert!(names(&out).is_empty());
}

#[test]
fn runs_replace_their_output_whole_and_refuse_inputs_inside_it() {
    let root = scratch("cli");
    let scene = root.join("scene");
    cli(&[
        "synth",
        "--kind",
        "cylinder",
        "--size",
        "48x48",
        "--out",
        &s(&scene),
    ])
    .unwrap();
    let out = root.join("out");
    let (sketch, mask) = (s(&scene.join("sketch.png")), s(&scene.join("mask.png")));
    cli(&[
        "run",
        "--sketch",
        &sketch,
        "--mask",
        &mask,
        "--out",
        &s(&out),
    ])
    .unwrap();
    assert!(out.join("depth.npy").is_file() && out.join("st.npy").is_file());
    // A shorter run into the same folder: no file of the longer one is left beside it.
    cli(&[
        "run",
        "--sketch",
        &sketch,
        "--mask",
        &mask,
        "--stop-after",
        "bend2d",
        "--out",
        &s(&out),
    ])
    .unwrap();
    assert!(!out.join("depth.npy").exists() && !out.join("st.npy").exists());
    assert!(out.join("run.json").is_file());
    // A run that fails after it started writing leaves the previous result as it was.
    let before = fs::read(out.join("run.json")).unwrap();
    let bad_spec = root.join("bad.toml");
    let text = include_str!("../energies/bendfield.toml").replace(
        "kind = \"cross_harmonic\"    # eps_h E_h\nweight = 0.1",
        "name = \"e_h\"\nkind = \"expr\"\nweight = 0.1\nparams = { stencil = \"edge\", residuals = \"1 / (u.x - u.x)\" }",
    );
    fs::write(&bad_spec, text).unwrap();
    let err = cli(&[
        "run",
        "--sketch",
        &sketch,
        "--mask",
        &mask,
        "--energy",
        &s(&bad_spec),
        "--out",
        &s(&out),
    ]);
    assert!(err.is_err());
    assert_eq!(fs::read(out.join("run.json")).unwrap(), before);
    assert_eq!(
        names(&root),
        [
            ".out.bendfield-lock",
            ".scene.bendfield-lock",
            "bad.toml",
            "out",
            "scene"
        ]
    );
    // An input inside the output folder would be deleted by the replacement.
    fs::copy(scene.join("sketch.png"), out.join("sketch.png")).unwrap();
    let err = cli(&[
        "run",
        "--sketch",
        &s(&out.join("sketch.png")),
        "--mask",
        &mask,
        "--out",
        &s(&out),
    ])
    .unwrap_err()
    .to_string();
    assert!(err.contains("inside the output folder"), "{err}");
}
