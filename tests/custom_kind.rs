//! A term kind written in Rust outside the crate reaches the whole command line through
//! `cli::run_from` / `main_with` (what examples/custom_term.rs does): the spec names it,
//! the bend2d stage builds it, run.json reports its energy.

mod common;

use bendfield::prelude::*;
use bendfield::term::ClosureTerm;

const UNIT_LENGTH: SimpleKind = SimpleKind {
    kind: "unit_v",
    equation: "test",
    doc: "(|v_i|^2 - 1)^2 per node",
    stages: &["bend2d"],
    variables: &["v"],
    weight: WeightScale::PerPixel,
    build: |ctx| {
        let v = ctx.block("v")?;
        Ok(Box::new(ClosureTerm::new(
            "unit_v",
            Stencils::nodes(ctx.graph),
            &[v],
            |x, _| [x[0] * x[0] + x[1] * x[1] - 1.0],
        )))
    },
};

fn tmp(name: &str) -> common::TestDir {
    common::TestDir::empty("kind", name)
}

#[test]
fn a_registered_rust_kind_runs_from_a_spec_through_the_command_line() {
    let mut registry = Registry::builtin();
    registry.register(UNIT_LENGTH);
    let d = tmp("unit");
    let scene = d.join("scene");
    let run = |args: &[&str]| {
        bendfield::cli::run_from(
            ["bendfield"].iter().chain(args).map(|s| s.to_string()),
            &registry,
        )
    };
    run(&[
        "synth",
        "--kind",
        "cylinder",
        "--size",
        "64x64",
        "--out",
        scene.to_str().unwrap(),
    ])
    .unwrap();
    let spec = concat!(env!("CARGO_MANIFEST_DIR"), "/examples/unit_v.toml");
    let out = d.join("out");
    let s = |f: &str| scene.join(f).to_str().unwrap().to_string();
    run(&[
        "run",
        "--preset",
        "clean",
        "--sketch",
        &s("sketch.png"),
        "--mask",
        &s("mask.png"),
        "--energy",
        spec,
        "--stop-after",
        "bend2d",
        "--out",
        out.to_str().unwrap(),
    ])
    .unwrap();
    let record: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("run.json")).unwrap()).unwrap();
    let bend2d = record["stages"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["name"] == "bend2d")
        .unwrap();
    let unit = bend2d["energy_after"]
        .as_array()
        .unwrap()
        .iter()
        .find(|e| e["name"] == "unit_v")
        .expect("the Rust kind is in the stage's model");
    assert_eq!(unit["weight"], 0.5);
    assert!(unit["energy"].as_f64().unwrap().is_finite());
    // The plain registry does not know the kind: the same spec is refused, located.
    let err = bendfield::cli::run_from(
        [
            "bendfield",
            "run",
            "--sketch",
            &s("sketch.png"),
            "--mask",
            &s("mask.png"),
            "--energy",
            spec,
            "--out",
            d.join("o2").to_str().unwrap(),
        ],
        &Registry::builtin(),
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("unit_v.toml line") && err.contains("unknown term kind \"unit_v\""),
        "{err}"
    );
    assert!(!d.join("o2").exists());
}
