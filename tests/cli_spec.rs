//! The command line of energy specs: `run --energy`, spec `--set` keys, `energies`,
//! `replay` (same bytes; refused when an input changed), and rejections before any
//! computation with the line and column.

mod common;

use std::path::Path;
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_bendfield"))
}

fn tmp(name: &str) -> common::TestDir {
    common::TestDir::empty("clispec", name)
}

fn ok(cmd: &mut Command) -> String {
    let out = cmd.output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).to_string()
}

fn fails(cmd: &mut Command) -> String {
    let out = cmd.output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    err
}

fn scene(name: &str) -> common::TestDir {
    let d = tmp(name);
    ok(bin()
        .args(["synth", "--kind", "cylinder", "--size", "64x64", "--out"])
        .arg(&d));
    d
}

fn run(s: &Path, out: &Path, extra: &[&str]) -> Command {
    let mut c = bin();
    c.arg("run")
        .arg("--sketch")
        .arg(s.join("sketch.png"))
        .arg("--mask")
        .arg(s.join("mask.png"))
        .arg("--hints")
        .arg(s.join("hints.json"))
        .args(["--preset", "clean", "--out"])
        .arg(out)
        .args(extra);
    c
}

#[test]
fn energies_lists_specs_and_term_kinds() {
    let text = ok(bin().arg("energies"));
    for word in [
        "bendfield",
        "harmonic",
        "quadmesh",
        "cross_smooth",
        "Eq. 5",
        "bend2d",
        "Eq. 6",
        "bend3d",
        "Eq. 4",
        "z_harmonic",
        "foreshortening",
        "augmented_lagrangian",
    ] {
        assert!(text.contains(word), "{word} missing from:\n{text}");
    }
    let toml = ok(bin().args(["energies", "--show", "quadmesh"]));
    assert!(toml.contains("weight = 0.1"));
}

#[test]
fn run_records_the_spec_digests_and_replays_byte_identically() {
    let s = scene("replay");
    let (a, b) = (s.join("a"), s.join("b"));
    ok(&mut run(
        &s,
        &a,
        &[
            "--energy",
            "harmonic",
            "--set",
            "bend3d.solver.max_outer=15",
            "--set",
            "cross_field.beta.weight=1e-5",
        ],
    ));
    let record: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(a.join("run.json")).unwrap()).unwrap();
    assert_eq!(record["spec"]["name"], "harmonic");
    assert!(record["spec_toml"]
        .as_str()
        .unwrap()
        .contains("max_outer = 15"));
    for k in ["sketch", "mask", "hints", "energy"] {
        assert_eq!(record["input_sha256"][k].as_str().unwrap().len(), 64, "{k}");
    }
    assert!(record["threads"].as_u64().unwrap() >= 1);
    assert_eq!(record["crate_version"], env!("CARGO_PKG_VERSION"));
    assert!(a.join("convergence.svg").is_file());
    assert!(std::fs::read_to_string(a.join("convergence.svg"))
        .unwrap()
        .contains("<svg"));
    ok(bin()
        .arg("replay")
        .arg(a.join("run.json"))
        .arg("--out")
        .arg(&b));
    for f in ["u.npy", "v.npy", "normals.npy", "field3d.npy"] {
        assert_eq!(
            std::fs::read(a.join(f)).unwrap(),
            std::fs::read(b.join(f)).unwrap(),
            "{f}"
        );
    }
    // A changed input is refused.
    let mut hints = std::fs::read_to_string(s.join("hints.json")).unwrap();
    hints.push(' ');
    std::fs::write(s.join("hints.json"), hints).unwrap();
    let err = fails(
        bin()
            .arg("replay")
            .arg(a.join("run.json"))
            .arg("--out")
            .arg(s.join("c")),
    );
    assert!(
        err.contains("SHA-256") && err.contains("hints.json"),
        "{err}"
    );
}

#[test]
fn bad_specs_are_refused_before_computing_with_line_and_column() {
    let s = scene("bad");
    let spec = s.join("bad.toml");
    let text = include_str!("../energies/bendfield.toml").replace("weight = 4.0", "weight = nan");
    std::fs::write(&spec, text).unwrap();
    let out = s.join("o");
    let err = fails(&mut run(&s, &out, &["--energy", spec.to_str().unwrap()]));
    assert!(
        err.contains("bad.toml line ") && err.contains("column 10") && err.contains("not finite"),
        "{err}"
    );
    assert!(!out.exists() || std::fs::read_dir(&out).unwrap().next().is_none());
    let err = fails(&mut run(&s, &out, &["--set", "bend2d.bend2d.weight=-2"]));
    assert!(
        err.contains("--set bend2d.bend2d.weight=-2") && err.contains("negative"),
        "{err}"
    );
    let err = fails(&mut run(&s, &out, &["--energy", "nonexistent.toml"]));
    assert!(err.contains("nonexistent.toml"), "{err}");
}

fn stage_energies(record: &serde_json::Value, stage: &str) -> Vec<(String, f64)> {
    record["stages"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["name"] == stage)
        .unwrap_or_else(|| panic!("no stage {stage}"))["energy_after"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| {
            (
                e["name"].as_str().unwrap().to_string(),
                e["energy"].as_f64().unwrap(),
            )
        })
        .collect()
}

fn record_of(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("run.json")).unwrap()).unwrap()
}

#[test]
fn a_commented_out_term_changes_the_stage_energy() {
    // energies/bendfield.toml with E_h (cross_harmonic) of bend2d commented out: the term
    // is gone from the stage's model, and the stage ends at another energy.
    let s = scene("commented");
    let spec = s.join("no_eh.toml");
    let full = include_str!("../energies/bendfield.toml");
    let text = full.replace(
        "[[stage.term]]\nkind = \"cross_harmonic\"    # eps_h E_h\nweight = 0.1",
        "# [[stage.term]]\n# kind = \"cross_harmonic\"    # eps_h E_h\n# weight = 0.1",
    );
    assert_ne!(text, full, "the line to comment out is in the spec");
    std::fs::write(&spec, text).unwrap();
    let (a, b) = (s.join("full"), s.join("no_eh"));
    let stop = ["--stop-after", "bend2d"];
    ok(&mut run(&s, &a, &stop));
    ok(&mut run(
        &s,
        &b,
        &[&stop[..], &["--energy", spec.to_str().unwrap()]].concat(),
    ));
    let (ea, eb) = (
        stage_energies(&record_of(&a), "bend2d"),
        stage_energies(&record_of(&b), "bend2d"),
    );
    let names = |e: &[(String, f64)]| e.iter().map(|t| t.0.clone()).collect::<Vec<_>>();
    assert_eq!(names(&ea), ["bend2d", "vector_strokes", "cross_harmonic"]);
    assert_eq!(names(&eb), ["bend2d", "vector_strokes"]);
    let total = |e: &[(String, f64)]| e.iter().map(|t| t.1).sum::<f64>();
    let bend = |e: &[(String, f64)]| e[0].1;
    assert!(
        (bend(&ea) - bend(&eb)).abs() > 1e-9 * bend(&ea).abs() && total(&ea) != total(&eb),
        "{ea:?} vs {eb:?}"
    );
    // The cross field before it is the same: only bend2d changed.
    assert_eq!(
        stage_energies(&record_of(&a), "cross_field"),
        stage_energies(&record_of(&b), "cross_field")
    );
}

#[test]
fn set_keys_that_do_not_exist_are_refused_with_the_nearest_keys() {
    let s = scene("nearest");
    let out = s.join("o");
    for (key, near) in [
        (
            "bend2d.cross_harmonic.wieght=0.1",
            "bend2d.cross_harmonic.weight",
        ),
        ("bend2d.eps_h=0.1", "bend2d.cross_harmonic.weight"),
        ("harmonic.w_beta=1e-5", "cross_field.beta.weight"),
    ] {
        let err = fails(&mut run(&s, &out, &["--set", key]));
        assert!(
            err.contains("unknown key") && err.contains(near),
            "{key}: {err}"
        );
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(!out.exists() || std::fs::read_dir(&out).unwrap().next().is_none());
    }
}

#[test]
fn an_expr_term_runs_end_to_end_from_the_plain_binary() {
    let s = scene("expr");
    let spec = s.join("expr.toml");
    let text = include_str!("../energies/bendfield.toml").replace(
        "[[stage.term]]\nkind = \"cross_harmonic\"    # eps_h E_h\nweight = 0.1",
        "[[stage.term]]\nname = \"my_h\"\nkind = \"expr\"\nweight = 0.1\nparams = { stencil = \"edge\", residuals = \"u_j.x - u.x; u_j.y - u.y; v_j.x - v.x; v_j.y - v.y\" }",
    );
    std::fs::write(&spec, text).unwrap();
    let out = s.join("o");
    ok(&mut run(&s, &out, &["--energy", spec.to_str().unwrap()]));
    let e = stage_energies(&record_of(&out), "bend2d");
    assert_eq!(e[2].0, "my_h");
    assert!(e[2].1 > 0.0 && e[2].1.is_finite());
    assert!(out.join("normals.npy").is_file());
}
