//! The command-line conventions of issue 14, each through the built binary: -q/-v,
//! progress lines off a terminal, --json summaries, exit codes (0 ok, 1 bad input or failed
//! stage, 2 usage), unknown keys named with the nearest known ones, replay's refusal of a
//! non-empty folder.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_bendfield"));
    // Lines unless a test asks otherwise: the tests' stderr is a pipe anyway.
    c.env("BENDFIELD_PROGRESS", "lines");
    c
}

fn tmp(name: &str) -> common::TestDir {
    common::TestDir::empty("conv", name)
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).to_string()
}

fn ok(out: &Output) {
    assert!(out.status.success(), "{}", text(&out.stderr));
}

/// Expects exit `code` with exactly one `error:` line and no panic; returns that line.
fn fails_with(out: &Output, code: i32) -> String {
    let err = text(&out.stderr);
    assert_eq!(out.status.code(), Some(code), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    let lines: Vec<&str> = err.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "one line expected: {err}");
    assert!(lines[0].starts_with("error: "), "{err}");
    lines[0].to_string()
}

/// A small wave scene: (sketch, mask).
fn scene(dir: &Path) -> (PathBuf, PathBuf) {
    let out = bin()
        .args(["synth", "--kind", "wave", "--size", "64x48", "--out"])
        .arg(dir)
        .output()
        .unwrap();
    ok(&out);
    (dir.join("sketch.png"), dir.join("mask.png"))
}

fn run(global: &[&str], s: &(PathBuf, PathBuf), out: &Path, extra: &[&str]) -> Output {
    bin()
        .args(global)
        .arg("run")
        .arg("--sketch")
        .arg(&s.0)
        .arg("--mask")
        .arg(&s.1)
        .arg("--out")
        .arg(out)
        .args(extra)
        .output()
        .unwrap()
}

/// `key=value` fields of a progress line.
fn fields(line: &str) -> Vec<(String, String)> {
    line.split_whitespace()
        .skip(1)
        .filter_map(|w| w.split_once('='))
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect()
}

#[test]
fn quiet_and_verbose_exclude_each_other_and_quiet_is_silent() {
    let d = tmp("qv");
    let s = scene(&d.join("scene"));
    let both = run(&["-q", "-v"], &s, &d.join("o"), &[]);
    let line = fails_with(&both, 2);
    assert!(
        line.contains("--quiet") && line.contains("--verbose"),
        "{line}"
    );
    assert!(!d.join("o").exists());
    let quiet = run(&["-q"], &s, &d.join("q"), &[]);
    ok(&quiet);
    assert!(quiet.stderr.is_empty(), "{}", text(&quiet.stderr));
}

#[test]
fn progress_lines_off_a_terminal() {
    let d = tmp("lines");
    let s = scene(&d.join("scene"));
    let plain = run(&[], &s, &d.join("a"), &[]);
    ok(&plain);
    let err = text(&plain.stderr);
    let progress: Vec<&str> = err.lines().filter(|l| l.starts_with("progress ")).collect();
    for stage in [
        "strokes",
        "cross_field",
        "bend2d",
        "lift",
        "bend3d",
        "height",
        "param",
    ] {
        for event in ["start", "done"] {
            let needle = format!("progress stage={stage} level=0 event={event} ");
            assert!(err.contains(&needle), "no {needle:?} in {err}");
        }
    }
    for l in &progress {
        let f = fields(l);
        let keys: Vec<&str> = f.iter().map(|(k, _)| k.as_str()).take(4).collect();
        assert_eq!(keys[..3], ["stage", "level", "event"], "{l}");
        let seconds = f.iter().find(|(k, _)| k == "seconds").expect(l);
        assert!(seconds.1.parse::<f64>().unwrap() >= 0.0, "{l}");
    }
    // --verbose: every solver iteration with its energy and per-term energies.
    let verbose = run(&["-v"], &s, &d.join("b"), &[]);
    ok(&verbose);
    let err = text(&verbose.stderr);
    let iters: Vec<&str> = err
        .lines()
        .filter(|l| l.starts_with("progress stage=bend2d") && l.contains("event=iter"))
        .collect();
    assert!(iters.len() >= 2, "{err}");
    for l in &iters {
        let f = fields(l);
        assert!(
            f.iter()
                .any(|(k, v)| k == "iter" && v.parse::<u64>().is_ok()),
            "{l}"
        );
        assert!(
            f.iter()
                .any(|(k, v)| k == "energy" && v.parse::<f64>().is_ok()),
            "{l}"
        );
        assert!(f.iter().any(|(k, _)| k.starts_with("term.")), "{l}");
    }
    // The stage counts on across its coarse levels: the numbers never go back.
    let numbers: Vec<u64> = iters
        .iter()
        .map(|l| {
            let f = fields(l);
            f.iter()
                .find(|(k, _)| k == "iter")
                .unwrap()
                .1
                .parse()
                .unwrap()
        })
        .collect();
    assert!(numbers.windows(2).all(|w| w[0] <= w[1]), "{numbers:?}");
    assert!(
        err.contains("progress stage=bend3d level=0 event=iter"),
        "{err}"
    );
    // Forced off: no progress at all; a wrong mode is a one-line input error.
    let off = bin()
        .env("BENDFIELD_PROGRESS", "off")
        .args(["synth", "--kind", "wave", "--size", "32x32", "--out"])
        .arg(d.join("c"))
        .output()
        .unwrap();
    ok(&off);
    assert!(!text(&off.stderr).contains("progress "));
    let bad = bin()
        .env("BENDFIELD_PROGRESS", "loud")
        .args(["synth", "--kind", "wave", "--size", "32x32", "--out"])
        .arg(d.join("e"))
        .output()
        .unwrap();
    assert!(fails_with(&bad, 1).contains("BENDFIELD_PROGRESS"));
    assert!(!d.join("e").exists());
}

/// stdout is one JSON object: the summary with the record's fields.
fn json_of(out: &Output) -> serde_json::Value {
    ok(out);
    let stdout = text(&out.stdout);
    assert_eq!(stdout.lines().count(), 1, "one line on stdout: {stdout}");
    let v: serde_json::Value = serde_json::from_str(&stdout).expect(&stdout);
    assert!(v.is_object());
    v
}

#[test]
fn json_summaries_on_stdout() {
    let d = tmp("json");
    let synth = bin()
        .args([
            "synth", "--kind", "wave", "--size", "64x48", "--json", "--out",
        ])
        .arg(d.join("scene"))
        .output()
        .unwrap();
    let v = json_of(&synth);
    assert_eq!(v["command"], "synth");
    assert!(
        v["outputs"]
            .as_array()
            .unwrap()
            .iter()
            .any(|o| o == "mask.png"),
        "{v}"
    );
    let s = (d.join("scene/sketch.png"), d.join("scene/mask.png"));
    let out = d.join("run");
    let v = json_of(&run(&[], &s, &out, &["--json"]));
    assert_eq!(v["out"], out.display().to_string());
    assert!(
        v["outputs"]
            .as_array()
            .unwrap()
            .iter()
            .any(|o| o == "run.json"),
        "{v}"
    );
    assert!(
        v["warnings"].is_array() && v["singularities"].is_u64(),
        "{v}"
    );
    let stages = v["stages"].as_array().unwrap();
    let names: Vec<&str> = stages.iter().map(|s| s["name"].as_str().unwrap()).collect();
    assert_eq!(names[..2], ["cross_field", "bend2d"], "{v}");
    for st in stages {
        assert!(st["seconds"].as_f64().is_some(), "{st}");
        assert!(st["energy_after"].is_array(), "{st}");
    }
    let replay = bin()
        .args(["replay", "--json", "--out"])
        .arg(d.join("again"))
        .arg(out.join("run.json"))
        .output()
        .unwrap();
    assert_eq!(json_of(&replay)["command"], "run");
    let demo = bin()
        .args(["demo", "--size", "64x64", "--json", "--out"])
        .arg(d.join("demo"))
        .output()
        .unwrap();
    let v = json_of(&demo);
    assert_eq!(v["command"], "demo");
    assert!(v["scene"].as_str().unwrap().ends_with("scene"));
}

#[test]
fn exit_codes() {
    let d = tmp("codes");
    let help = bin().arg("--help").output().unwrap();
    ok(&help);
    let h = text(&help.stdout);
    assert!(
        h.contains("Exit codes: 0 success; 1 bad input or a failed stage"),
        "{h}"
    );
    assert!(h.contains("2 usage"), "{h}");
    // Usage errors: 2, one line, nothing written.
    for args in [
        vec!["--threads", "0"],
        vec!["--threads", "99999999999999999999999"],
        vec!["--threads", "100000"],
        vec!["--no-such-flag"],
    ] {
        let out = bin()
            .args(&args)
            .args(["synth", "--kind", "wave", "--size", "32x32", "--out"])
            .arg(d.join("x"))
            .output()
            .unwrap();
        let line = fails_with(&out, 2);
        if args[0] == "--threads" {
            assert!(line.contains("1 to 1024"), "{line}");
        }
        assert!(!d.join("x").exists(), "{args:?} wrote output");
    }
    let missing = bin()
        .args(["run", "--out"])
        .arg(d.join("y"))
        .output()
        .unwrap();
    fails_with(&missing, 2);
    // Bad input: 1.
    let out = bin()
        .args([
            "run",
            "--sketch",
            "/nonexistent/s.png",
            "--mask",
            "/nonexistent/m.png",
            "--out",
        ])
        .arg(d.join("z"))
        .output()
        .unwrap();
    fails_with(&out, 1);
    assert!(!d.join("z").exists());
}

#[test]
fn unknown_keys_are_answered_with_the_nearest_known_ones() {
    let d = tmp("keys");
    let s = scene(&d.join("scene"));
    let out = run(
        &[],
        &s,
        &d.join("o"),
        &["--set", "bend2d.cross_harmonic.wieght=1"],
    );
    let line = fails_with(&out, 1);
    assert!(
        line.contains("did you mean \"bend2d.cross_harmonic.weight\"?"),
        "{line}"
    );
    let out = run(
        &[],
        &s,
        &d.join("o"),
        &["--set", "bend3d.z_harmonic.wieght=1"],
    );
    assert!(fails_with(&out, 1).contains("did you mean \"bend3d.z_harmonic.weight\"?"));
    let spec = include_str!("../energies/bendfield.toml");
    let term = "kind = \"bend2d\"            # E_bend2D\nweight = 1.0";
    assert!(spec.contains(term));
    for (name, replacement) in [
        ("misspelt.toml", "kind = \"bend2d\"\nwieght = 1.0"),
        (
            "in_params.toml",
            "kind = \"bend2d\"\nweight = 1.0\nparams = { wieght = 1 }",
        ),
    ] {
        let path = d.join(name);
        std::fs::write(&path, spec.replace(term, replacement)).unwrap();
        let out = run(&[], &s, &d.join("o"), &["--energy", path.to_str().unwrap()]);
        let line = fails_with(&out, 1);
        assert!(line.contains("did you mean \"weight\"?"), "{name}: {line}");
        assert!(
            !line.contains("it has none") && !line.contains("known: none"),
            "{line}"
        );
    }
    assert!(!d.join("o").exists());
}

#[test]
fn replay_refuses_a_non_empty_folder_unless_forced() {
    let d = tmp("replay");
    let s = scene(&d.join("scene"));
    let first = d.join("first");
    ok(&run(&["-q"], &s, &first, &["--stop-after", "cross_field"]));
    let record = first.join("run.json");
    let target = d.join("target");
    std::fs::create_dir_all(&target).unwrap();
    std::fs::write(target.join("keep.txt"), "mine").unwrap();
    let refused = bin()
        .args(["-q", "replay", "--out"])
        .arg(&target)
        .arg(&record)
        .output()
        .unwrap();
    let line = fails_with(&refused, 1);
    assert!(
        line.contains(&target.display().to_string()) && line.contains("--force"),
        "{line}"
    );
    assert_eq!(
        std::fs::read_to_string(target.join("keep.txt")).unwrap(),
        "mine"
    );
    // An earlier bendfield result is refused too: replay never replaces by accident.
    let again = bin()
        .args(["-q", "replay", "--out"])
        .arg(&first)
        .arg(&record)
        .output()
        .unwrap();
    assert!(fails_with(&again, 1).contains("--force"));
    // New or empty folders are fine; --force replaces.
    let empty = d.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    ok(&bin()
        .args(["-q", "replay", "--out"])
        .arg(&empty)
        .arg(&record)
        .output()
        .unwrap());
    ok(&bin()
        .args(["-q", "replay", "--force", "--out"])
        .arg(&target)
        .arg(&record)
        .output()
        .unwrap());
    assert!(target.join("run.json").is_file() && !target.join("keep.txt").exists());
}

/// The demo warns about nothing (issue 14): the scene generator drops the one-pixel
/// specks the outline used to cut off at the cylinder's silhouette tips (src/synth/specks.rs).
#[test]
fn the_demo_runs_without_a_warning() {
    let d = tmp("demo");
    let out = bin()
        .args(["demo", "--out"])
        .arg(d.join("demo"))
        .output()
        .unwrap();
    ok(&out);
    assert!(
        !text(&out.stderr).contains("warning"),
        "{}",
        text(&out.stderr)
    );
    let record: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("demo/run.json")).unwrap()).unwrap();
    assert_eq!(
        record["warnings"].as_array().unwrap().len(),
        0,
        "{}",
        record["warnings"]
    );
}
