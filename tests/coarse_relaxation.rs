//! bend3d's coarse relaxation (issue 12, `bend3d.solver.coarse_levels`): the branches of
//! U.V = 0 chosen on coarsened levels and prolongated give branch Newton at full
//! resolution a start from which it ends at (or below) the energy of the full-resolution
//! relaxation, with normals no worse than a tenth of a degree. (Measured when written, 160 px:
//! the cylinder ends at the same energy and normals; the wave at a lower energy, 5.62
//! against 6.08, with normals 0.4 deg better: the coarse levels chose better branches.)

mod common;
use common::bin;

/// Runs `--preset clean` with the scene's hints and `bend3d.solver.coarse_levels=levels`;
/// returns the bend3d stage of run.json and the normals' mean error against the scene's
/// exact normals.
fn run(scene: &std::path::Path, levels: u32) -> (serde_json::Value, f64) {
    run_with(scene, levels, 1)
}

/// [`run`] with `bend3d.solver.coarse_starts=starts`.
fn run_with(scene: &std::path::Path, levels: u32, starts: u32) -> (serde_json::Value, f64) {
    let out = common::tmp(
        "coarse-relaxation",
        &format!(
            "{}-{levels}-{starts}",
            scene.file_name().unwrap().to_string_lossy()
        ),
    );
    let starts = format!("bend3d.solver.coarse_starts={starts}");
    let hints = scene.join("hints.json");
    let set = format!("bend3d.solver.coarse_levels={levels}");
    common::run_scene(
        scene,
        &out,
        &[
            "--preset",
            "clean",
            "--hints",
            hints.to_str().unwrap(),
            "--stop-after",
            "bend3d",
            "--set",
            &set,
            "--set",
            &starts,
        ],
    );
    let stage = common::run_stage(&out, "bend3d");
    let score = bin()
        .args(["score", "--json"])
        .arg(scene)
        .arg(&out)
        .output()
        .unwrap();
    assert!(score.status.success());
    let score: serde_json::Value = serde_json::from_slice(&score.stdout).unwrap();
    (stage, score["normals"]["mean_deg"].as_f64().unwrap())
}

#[test]
fn coarse_relaxation_ends_at_the_full_resolution_result() {
    for kind in ["cylinder", "wave"] {
        let scene = common::tmp("coarse-relaxation", kind);
        common::synth(kind, "160x160", &scene);
        let (single, single_error) = run(&scene, 0);
        let (coarse, coarse_error) = run(&scene, 3);
        let (e_single, e_coarse) = (
            common::total_energy(&single["energy_after"]),
            common::total_energy(&coarse["energy_after"]),
        );
        eprintln!(
            "{kind}: single level E {e_single:.6} normals {single_error:.3}; coarse E {e_coarse:.6} normals {coarse_error:.3}; levels {}",
            coarse["coarse_levels"]
        );
        // The bound: at most 0.1% above the single-level energy.
        assert!(
            e_coarse <= e_single * 1.001,
            "{kind}: Eq. 4 energy {e_coarse} after the coarse relaxation, {e_single} without"
        );
        assert!(
            coarse_error <= single_error + 0.1,
            "{kind}: normals {coarse_error} deg with the coarse relaxation, {single_error} without"
        );
        assert!(coarse["max_constraint_violation"].as_f64().unwrap() <= 1e-6);
        // Three coarse levels, each a quarter or so of the one above, and no relaxation at
        // full resolution.
        let levels = coarse["coarse_levels"].as_array().unwrap();
        assert_eq!(levels.len(), 3, "{}", coarse["coarse_levels"]);
        let nodes: Vec<u64> = levels
            .iter()
            .map(|l| l["nodes"].as_u64().unwrap())
            .collect();
        assert!(
            nodes[0] < 160 * 160 / 3 && nodes[1] < nodes[0] / 3 && nodes[2] < nodes[1] / 3,
            "{nodes:?}"
        );
        assert!(coarse["seconds"].get("relaxation").is_none(), "{coarse}");
        assert!(single.get("coarse_levels").is_none(), "{single}");
    }
}

/// The coarse levels replace the relaxation of `after_relaxation`; the other modes do not
/// relax, so they ignore them.
#[test]
fn modes_without_relaxation_ignore_the_coarse_levels() {
    let scene = common::tmp("coarse-relaxation", "modes");
    common::synth("cylinder", "48x48", &scene);
    for mode in ["off", "from_lift"] {
        let out = common::tmp("coarse-relaxation", &format!("modes-{mode}"));
        let mode = format!("bend3d.solver.branch_newton={mode}");
        common::run_scene(
            &scene,
            &out,
            &[
                "--stop-after",
                "bend3d",
                "--set",
                "bend3d.solver.coarse_levels=2",
                "--set",
                &mode,
            ],
        );
        let stage = common::run_stage(&out, "bend3d");
        // run.json leaves the list out when no level ran.
        assert!(stage.get("coarse_levels").is_none(), "{mode}: {stage}");
    }
}

/// `coarse_starts = 3` tries the depths K, K - 1 and K - 2 and goes on from the one whose
/// second coarse level ends lowest: its result is that depth's own run, and its level-2
/// energy is the lowest of the three.
#[test]
fn several_coarse_starts_keep_the_depth_with_the_lowest_level_two_energy() {
    let scene = common::tmp("coarse-relaxation", "starts");
    common::synth("wave", "160x160", &scene);
    let level2 = |stage: &serde_json::Value| {
        let levels = stage["coarse_levels"].as_array().unwrap();
        assert_eq!(levels[1]["level"], 2);
        levels[1]["energy_after"].as_f64().unwrap()
    };
    let singles: Vec<(serde_json::Value, f64)> =
        [4, 3, 2].iter().map(|&k| run(&scene, k)).collect();
    let (tried, tried_error) = run_with(&scene, 4, 3);
    let best = singles
        .iter()
        .min_by(|a, b| level2(&a.0).total_cmp(&level2(&b.0)))
        .unwrap();
    eprintln!(
        "level-2 energies {:?}; chosen {} levels",
        singles.iter().map(|s| level2(&s.0)).collect::<Vec<_>>(),
        tried["coarse_levels"].as_array().unwrap().len()
    );
    assert_eq!(tried["energy_after"], best.0["energy_after"]);
    assert_eq!(
        tried["coarse_levels"].as_array().unwrap().len(),
        best.0["coarse_levels"].as_array().unwrap().len()
    );
    assert_eq!(tried_error, best.1);
}
