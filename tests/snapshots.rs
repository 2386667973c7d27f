//! The snapshot suite: every built-in spec on small generated scenes (cylinder and wave,
//! 64x64 and 96x96, exact stroke angles, clean preset, the scenes' hints). Each snapshot
//! holds the run record's figures rounded to 6 significant digits, the singularity list,
//! the ground-truth error statistics (4 significant digits) and a coarse digest of the
//! normals (4x4 block means, 3 decimals). Review changes with `cargo insta review`, or
//! accept them with `INSTA_UPDATE=always cargo test --release --test snapshots`
//! (README, "Snapshots"). Also: byte-identical .npy outputs with 1 and 2 threads.

mod common;

use bendfield::pipeline::gt_error::gt_errors;
use bendfield::pipeline::run::{self, Preset, RunInputs};
use bendfield::pipeline::RunRecord;
use bendfield::spec::{self, Registry};
use bendfield::synth::{generate, SceneKind, SceneParams, SyntheticScene};
use serde::Serialize;
use std::path::Path;

fn sig(x: f64, digits: usize) -> f64 {
    if !x.is_finite() || x == 0.0 {
        return x;
    }
    format!("{x:.*e}", digits - 1).parse().unwrap_or(x)
}

#[derive(Serialize)]
struct TermFigure {
    name: String,
    weight: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    before: Option<f64>,
    after: f64,
}

#[derive(Serialize)]
struct StageFigure {
    name: String,
    solver: String,
    unknowns: usize,
    iterations: u64,
    terms: Vec<TermFigure>,
    #[serde(skip_serializing_if = "Option::is_none")]
    constraint_violation_below_1e_6: Option<bool>,
}

#[derive(Serialize)]
struct Snapshot {
    scene: String,
    spec: String,
    masked_pixels: usize,
    constrained_pixels: usize,
    stages: Vec<StageFigure>,
    singularities: Vec<(u32, u32, f64)>,
    gt: [(String, f64); 4],
    /// 4x4 block means of the normals (x, y, z), row by row from the top.
    normals_digest: Vec<[f64; 3]>,
}

fn inputs(scene: &SyntheticScene) -> RunInputs {
    RunInputs {
        theta: Some(scene.theta.clone()),
        ..RunInputs::from_scene(scene).unwrap()
    }
}

fn out_dir(name: &str) -> common::TestDir {
    common::TestDir::empty("snapshots", name)
}

fn run_spec(scene: &SyntheticScene, spec_name: &str, out: &Path) -> RunRecord {
    let registry = Registry::builtin();
    let doc = spec::load_builtin(spec_name, &registry).unwrap();
    let params = spec::run_params(&doc, Preset::Clean, &registry).unwrap();
    run::run(&inputs(scene), &params, out, RunRecord::new("snapshot")).unwrap()
}

fn digest(scene: &SyntheticScene, out: &Path) -> Vec<[f64; 3]> {
    let n = bendfield::io::npy::read_f32(&out.join("normals.npy"))
        .unwrap()
        .data;
    let (w, h) = (scene.width, scene.height);
    let mut cells = vec![([0.0f64; 3], 0usize); 16];
    for r in 0..h {
        for c in 0..w {
            let p = r * w + c;
            let m = [n[3 * p], n[3 * p + 1], n[3 * p + 2]].map(f64::from);
            if m.iter().all(|x| x.is_finite()) {
                let cell = &mut cells[(r * 4 / h) * 4 + c * 4 / w];
                (0..3).for_each(|k| cell.0[k] += m[k]);
                cell.1 += 1;
            }
        }
    }
    cells
        .into_iter()
        .map(|(s, k)| {
            s.map(|x| {
                if k == 0 {
                    0.0
                } else {
                    (x / k as f64 * 1000.0).round() / 1000.0
                }
            })
        })
        .collect()
}

fn snapshot(kind: SceneKind, size: usize, spec_name: &str) -> Snapshot {
    let scene = generate(&SceneParams::new(kind, size, size)).unwrap();
    let name = format!("{}_{size}_{spec_name}", kind.name());
    let out = out_dir(&name);
    let record = run_spec(&scene, spec_name, &out);
    let e = gt_errors(&scene, &out).unwrap();
    let stages = record
        .stages
        .iter()
        .map(|s| StageFigure {
            name: s.name.clone(),
            solver: s.solver.clone(),
            unknowns: s.unknowns,
            iterations: s.iterations,
            terms: s
                .energy_after
                .iter()
                .enumerate()
                .map(|(k, a)| TermFigure {
                    name: a.name.clone(),
                    weight: sig(a.weight, 6),
                    before: s.energy_before.get(k).map(|b| sig(b.energy, 6)),
                    after: sig(a.energy, 6),
                })
                .collect(),
            constraint_violation_below_1e_6: s.max_constraint_violation.map(|v| v <= 1e-6),
        })
        .collect();
    Snapshot {
        scene: format!("{} {size}x{size}", kind.name()),
        spec: spec_name.into(),
        masked_pixels: record.masked_pixels,
        constrained_pixels: record.constrained_pixels,
        stages,
        singularities: record
            .singularities
            .iter()
            .map(|s| (s.col, s.row, s.index))
            .collect(),
        gt: [
            ("normal_mean_deg".into(), sig(e.normal_mean_deg, 4)),
            ("normal_median_deg".into(), sig(e.normal_median_deg, 4)),
            ("direction_mean_deg".into(), sig(e.direction_mean_deg, 4)),
            (
                "direction_median_deg".into(),
                sig(e.direction_median_deg, 4),
            ),
        ],
        normals_digest: digest(&scene, &out),
    }
}

fn suite(spec_name: &str) {
    for kind in [SceneKind::Cylinder, SceneKind::Wave] {
        for size in [64, 96] {
            let s = snapshot(kind, size, spec_name);
            insta::assert_yaml_snapshot!(format!("{}_{size}_{spec_name}", kind.name()), s);
        }
    }
}

#[test]
fn snapshots_bendfield() {
    suite("bendfield");
}

#[test]
fn snapshots_harmonic() {
    suite("harmonic");
}

#[test]
fn snapshots_quadmesh() {
    suite("quadmesh");
}

#[test]
fn outputs_are_byte_identical_across_runs_and_thread_counts() {
    let scene = generate(&SceneParams::new(SceneKind::Wave, 64, 64)).unwrap();
    let mut files: Vec<Vec<Vec<u8>>> = Vec::new();
    for (k, threads) in [1usize, 2, 2].into_iter().enumerate() {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let out = out_dir(&format!("threads_{k}_{threads}"));
        pool.install(|| run_spec(&scene, "bendfield", &out));
        files.push(
            ["u.npy", "v.npy", "normals.npy", "field3d.npy"]
                .iter()
                .map(|f| std::fs::read(out.join(f)).unwrap())
                .collect(),
        );
    }
    assert!(files[1] == files[2], "two runs with 2 threads differ");
    assert!(files[0] == files[1], "1 thread and 2 threads differ");
}

#[test]
fn harmonic_spec_is_worse_than_bendfield_on_both_gt_scenes() {
    // Fig. 14: harmonic smoothness throughout flattens the shape away from the strokes.
    for kind in [SceneKind::Cylinder, SceneKind::Wave] {
        let scene = generate(&SceneParams::new(kind, 96, 96)).unwrap();
        let errors: Vec<_> = ["bendfield", "harmonic"]
            .iter()
            .map(|name| {
                let out = out_dir(&format!("fig14_{}_{name}", kind.name()));
                run_spec(&scene, name, &out);
                gt_errors(&scene, &out).unwrap()
            })
            .collect();
        let (bend, harm) = (errors[0], errors[1]);
        assert!(
            harm.normal_mean_deg > 2.0 * bend.normal_mean_deg
                && harm.direction_mean_deg > bend.direction_mean_deg,
            "{kind:?}: bendfield {bend:?}, harmonic {harm:?}"
        );
    }
}
