//! The `expr` term kind from a spec: E_h and the foreshortening term of Eq. 4 rewritten as
//! expressions give the built-in kinds' energies and outputs; an expression that divides
//! by zero at a pixel is refused naming the term and the pixel, with no output written;
//! malformed expressions are refused before computing, located.

mod common;

use bendfield::pipeline::run::{self, Preset, RunInputs};
use bendfield::pipeline::RunRecord;
use bendfield::spec::{self, Registry};
use bendfield::synth::{generate, SceneKind, SceneParams};

const DEFAULT: &str = include_str!("../energies/bendfield.toml");

const E_H: &str = "[[stage.term]]\nkind = \"cross_harmonic\"    # eps_h E_h\nweight = 0.1";
const FORESHORTENING: &str = "[[stage.term]]\nkind = \"foreshortening\"    # eps_f (u_z^2 + v_z^2), eps_f on the unit-area domain (docs/bend3d.md)\nweight = 4.0";

/// The default spec with E_h and the foreshortening term written as `expr` terms.
fn as_expressions() -> String {
    assert!(DEFAULT.contains(E_H) && DEFAULT.contains(FORESHORTENING));
    DEFAULT
        .replace(
            E_H,
            "[[stage.term]]\nname = \"e_h\"\nkind = \"expr\"\nweight = 0.1\nparams = { stencil = \"edge\", residuals = \"u_j.x - u.x; u_j.y - u.y; v_j.x - v.x; v_j.y - v.y\" }",
        )
        .replace(
            FORESHORTENING,
            "[[stage.term]]\nname = \"tilt\"\nkind = \"expr\"\nweight = 4.0\nparams = { residuals = \"u_z; v_z\", scale = \"unit_area\" }",
        )
}

fn inputs(size: usize) -> RunInputs {
    RunInputs::from_scene(&generate(&SceneParams::new(SceneKind::Cylinder, size, size)).unwrap())
        .unwrap()
}

fn tmp(name: &str) -> common::TestDir {
    common::TestDir::empty("expr", name)
}

fn run_spec(text: &str, out: &std::path::Path) -> bendfield::Result<RunRecord> {
    let r = Registry::builtin();
    let doc = spec::parse(text, "t.toml", &r)?;
    let params = spec::run_params(&doc, Preset::Clean, &r)?;
    run::run(&inputs(64), &params, out, RunRecord::new("test"))
}

fn energies(record: &RunRecord, stage: &str) -> Vec<f64> {
    record
        .stages
        .iter()
        .find(|s| s.name == stage)
        .unwrap()
        .energy_after
        .iter()
        .map(|e| e.energy)
        .collect()
}

#[test]
fn e_h_and_foreshortening_as_expressions_match_the_built_in_kinds() {
    let d = tmp("equal");
    let (a, b) = (d.join("builtin"), d.join("expr"));
    std::fs::create_dir_all(&a).unwrap();
    std::fs::create_dir_all(&b).unwrap();
    let ra = run_spec(DEFAULT, &a).unwrap();
    let rb = run_spec(&as_expressions(), &b).unwrap();
    for stage in ["bend2d", "bend3d"] {
        let (ea, eb) = (energies(&ra, stage), energies(&rb, stage));
        assert_eq!(ea.len(), eb.len());
        for (x, y) in ea.iter().zip(&eb) {
            assert!(
                (x - y).abs() <= 1e-12 * x.abs().max(1e-300),
                "{stage}: {ea:?} vs {eb:?}"
            );
        }
    }
    for f in ["u.npy", "v.npy", "normals.npy", "field3d.npy", "depth.npy"] {
        let (x, y) = (
            bendfield::io::npy::read_f32(&a.join(f)).unwrap(),
            bendfield::io::npy::read_f32(&b.join(f)).unwrap(),
        );
        let worst = x
            .data
            .iter()
            .zip(&y.data)
            .filter(|(p, q)| p.is_finite() || q.is_finite())
            .map(|(p, q)| (*p as f64 - *q as f64).abs())
            .fold(0.0, f64::max);
        assert!(worst <= 1e-9, "{f}: outputs differ by {worst}");
    }
}

#[test]
fn an_expression_dividing_by_zero_at_a_pixel_is_refused_naming_it() {
    let text = DEFAULT.replace(
        E_H,
        "[[stage.term]]\nname = \"bad\"\nkind = \"expr\"\nweight = 0.1\nparams = { residuals = \"u.x / (has_stroke - 1)\" }",
    );
    let d = tmp("zero");
    let m = run_spec(&text, &d).unwrap_err().to_string();
    assert!(
        m.contains("stage bend2d")
            && m.contains("term bad")
            && m.contains("at pixel [")
            && m.contains("division by zero"),
        "{m}"
    );
    assert!(
        std::fs::read_dir(&d).unwrap().next().is_none(),
        "no output written"
    );
}

#[test]
fn malformed_expressions_are_refused_before_computing_with_the_place() {
    let r = Registry::builtin();
    for (residuals, what) in [
        ("u.x - ", "expected"),
        ("u.w - 1", "unknown name"),
        ("sin(u.x, u.y)", "takes 1 argument"),
        ("u.x / 0", "division by zero"),
        ("z.x", "unknown name"),
    ] {
        let text = DEFAULT.replace(
            E_H,
            &format!("[[stage.term]]\nname = \"e\"\nkind = \"expr\"\nweight = 1.0\nparams = {{ residuals = \"{residuals}\" }}"),
        );
        let m = spec::parse(&text, "t.toml", &r).unwrap_err().to_string();
        assert!(
            m.contains("t.toml line ") && m.contains("term e (at character") && m.contains(what),
            "{residuals}: {m}"
        );
    }
    // A required parameter left out.
    let text = DEFAULT.replace(E_H, "[[stage.term]]\nkind = \"expr\"\nweight = 1.0");
    let m = spec::parse(&text, "t.toml", &r).unwrap_err().to_string();
    assert!(m.contains("\"residuals\" is required"), "{m}");
}
