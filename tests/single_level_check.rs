//! `run --check-single-level` (issue 12): every coarse-to-fine stage is solved again on the
//! full resolution alone and its record says how far above that its energy ended.

mod common;

use bendfield::model::TermEnergy;
use bendfield::record::{SingleLevelCheck, StageRecord, COARSE_TO_FINE_TOLERANCE};

fn run(scene: &std::path::Path, out: &std::path::Path, extra: &[&str]) -> serde_json::Value {
    let mut cmd = common::bin();
    cmd.args(["--quiet", "--threads", "2", "run", "--preset", "clean"])
        .arg("--sketch")
        .arg(scene.join("sketch.png"))
        .arg("--mask")
        .arg(scene.join("mask.png"))
        .arg("--hints")
        .arg(scene.join("hints.json"))
        .args(["--stop-after", "bend3d"])
        .args(extra)
        .arg("--out")
        .arg(out);
    common::ok(cmd.output().unwrap());
    serde_json::from_str(&std::fs::read_to_string(out.join("run.json")).unwrap()).unwrap()
}

fn stage<'a>(record: &'a serde_json::Value, name: &str) -> &'a serde_json::Value {
    record["stages"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["name"] == name)
        .unwrap()
}

#[test]
fn the_default_coarse_to_fine_stages_end_within_a_tenth_of_a_percent_of_the_single_level_solve() {
    let root = common::tmp("single_level", "cylinder");
    let scene = root.join("scene");
    common::synth("cylinder", "96x96", &scene);
    let plain = run(&scene, &root.join("plain"), &[]);
    let checked = run(&scene, &root.join("checked"), &["--check-single-level"]);
    for name in ["bend2d", "bend3d"] {
        assert!(stage(&plain, name).get("single_level").is_none(), "{name}");
        let check = &stage(&checked, name)["single_level"];
        let excess = check["excess"].as_f64().unwrap();
        let single = check["single_level_energy"].as_f64().unwrap();
        println!("{name}: excess {excess:e}, single-level energy {single}");
        assert!(single.is_finite() && single > 0.0, "{name}: {check}");
        assert!(excess <= COARSE_TO_FINE_TOLERANCE, "{name}: {check}");
        assert!(
            check["single_level_iterations"].as_u64().is_some(),
            "{name}"
        );
    }
    // The greedy cross field runs on one level by default: nothing to check.
    assert!(stage(&checked, "cross_field").get("single_level").is_none());
    assert!(checked["warnings"].as_array().unwrap().is_empty());
    // The check changes the record, not the result.
    for file in [
        "u.npy",
        "v.npy",
        "transitions.npy",
        "normals.npy",
        "field3d.npy",
    ] {
        let read = |dir: &str| std::fs::read(root.join(dir).join(file)).unwrap();
        assert!(read("plain") == read("checked"), "{file}");
    }
}

/// The greedy's coarse start (opt-in) may end in another local minimum of Eq. 5 over the
/// integers, above or below the single level's (docs/discretization.md): the check
/// measures it and warns when it is above by more than the tolerance.
#[test]
fn the_opt_in_greedy_coarse_start_is_checked_and_warned_about() {
    let root = common::tmp("single_level", "greedy");
    let scene = root.join("scene");
    common::synth("cylinder", "96x96", &scene);
    let checked = run(
        &scene,
        &root.join("checked"),
        &[
            "--check-single-level",
            "--set",
            "cross_field.solver.coarse_levels=2",
        ],
    );
    let check = &stage(&checked, "cross_field")["single_level"];
    let excess = check["excess"].as_f64().unwrap();
    println!("cross_field: {check}");
    assert!(check["single_level_energy"].as_f64().unwrap() > 0.0);
    let warned = checked["warnings"].as_array().unwrap().iter().any(|w| {
        w.as_str()
            .unwrap()
            .starts_with("stage cross_field: the coarse-to-fine solve ended")
    });
    assert_eq!(warned, excess > COARSE_TO_FINE_TOLERANCE, "{check}");
}

#[test]
fn a_single_level_stage_has_nothing_to_check() {
    let root = common::tmp("single_level", "off");
    let scene = root.join("scene");
    common::synth("wave", "64x64", &scene);
    let record = run(
        &scene,
        &root.join("run"),
        &[
            "--check-single-level",
            "--set",
            "bend2d.solver.coarse_levels=0",
        ],
    );
    assert!(stage(&record, "cross_field").get("single_level").is_none());
    assert!(stage(&record, "bend2d").get("single_level").is_none());
    assert!(stage(&record, "bend3d").get("single_level").is_some());
}

fn record_with_energy(name: &str, energy: f64) -> StageRecord {
    StageRecord {
        name: name.into(),
        energy_after: vec![
            TermEnergy {
                name: "a".into(),
                weight: 1.0,
                energy: 0.25 * energy,
            },
            TermEnergy {
                name: "b".into(),
                weight: 0.1,
                energy: 0.75 * energy,
            },
        ],
        iterations: 4,
        ..Default::default()
    }
}

#[test]
fn an_excess_above_the_tolerance_is_a_warning_naming_the_stage() {
    let single = record_with_energy("bend2d", 10.0);
    let close = SingleLevelCheck::of(&record_with_energy("bend2d", 10.005), &single);
    assert!((close.excess - 5e-4).abs() < 1e-12, "{}", close.excess);
    assert_eq!(close.single_level_iterations, 4);
    assert!(close.warning("bend2d").is_none());
    let lower = SingleLevelCheck::of(&record_with_energy("bend2d", 9.9), &single);
    assert!(lower.excess < 0.0 && lower.warning("bend2d").is_none());
    let far = SingleLevelCheck::of(&record_with_energy("bend2d", 10.02), &single);
    let warning = far.warning("bend2d").expect("0.2% is above 0.1%");
    assert!(
        warning.starts_with("stage bend2d: the coarse-to-fine solve ended 0.200% above"),
        "{warning}"
    );
}

/// A warm start (docs/warm_start.md) runs bend2d on one level and bend3d from the previous
/// cross, without coarse levels: nothing to check.
#[test]
fn a_warm_start_has_nothing_to_check() {
    let root = common::tmp("single_level", "warm");
    let scene = root.join("scene");
    common::synth("cylinder", "64x64", &scene);
    run(&scene, &root.join("cold"), &[]);
    let warm = root.join("cold").display().to_string();
    let record = run(
        &scene,
        &root.join("warm"),
        &["--check-single-level", "--warm-start", &warm],
    );
    assert!(record.get("warm_start").is_some());
    for name in ["cross_field", "bend2d", "bend3d"] {
        assert!(stage(&record, name).get("single_level").is_none(), "{name}");
    }
}
