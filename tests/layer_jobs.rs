//! Layers of one drawing solved at once (issue 12, `run --layers ... --layer-jobs N`): the
//! output folder is the same, byte for byte, whether the layers run one after another or
//! side by side, and a failing layer is reported as it is when they run in turn.

mod common;

use std::path::{Path, PathBuf};

/// Three layers of one 96x96 drawing: a cylinder, a wave and the cylinder again (so two
/// layers are busy at once and a third waits for a free worker).
fn layers(name: &str) -> common::TestDir {
    let dir = common::tmp("layer_jobs", &format!("{name}_layers"));
    std::fs::create_dir_all(&dir).unwrap();
    for (k, kind) in [(1, "cylinder"), (2, "wave"), (3, "cylinder")] {
        let scene = common::tmp("layer_jobs", &format!("{name}_scene_{k}"));
        common::synth(kind, "96x96", &scene);
        std::fs::copy(scene.join("sketch.png"), dir.join(format!("l{k}.png"))).unwrap();
        std::fs::copy(scene.join("mask.png"), dir.join(format!("l{k}_mask.png"))).unwrap();
    }
    dir
}

fn run(layers: &Path, jobs: &str, out: &Path) -> std::process::Output {
    common::bin()
        .args(["--threads", "2", "run", "--layers"])
        .arg(layers)
        .args(["--stop-after", "bend3d", "--layer-jobs", jobs, "--out"])
        .arg(out)
        .output()
        .unwrap()
}

/// Every file under `dir` but the run records (which hold timings), relative paths sorted.
fn files(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else if p.file_name().unwrap() != "run.json" {
                let bytes = std::fs::read(&p).unwrap();
                out.push((p.strip_prefix(dir).unwrap().to_path_buf(), bytes));
            }
        }
    }
    out.sort();
    out
}

#[test]
fn layers_side_by_side_write_the_same_bytes_as_layers_in_turn() {
    let layers = layers("same");
    let (one, three) = (
        common::tmp("layer_jobs", "one"),
        common::tmp("layer_jobs", "three"),
    );
    common::ok(run(&layers, "1", &one));
    common::ok(run(&layers, "3", &three));
    let (a, b) = (files(&one), files(&three));
    assert!(
        a.iter().any(|(p, _)| p.starts_with("layer_3")),
        "{:?}",
        a.iter().map(|(p, _)| p).collect::<Vec<_>>()
    );
    assert_eq!(
        a.iter().map(|(p, _)| p).collect::<Vec<_>>(),
        b.iter().map(|(p, _)| p).collect::<Vec<_>>()
    );
    for ((p, x), (_, y)) in a.iter().zip(&b) {
        assert!(
            x == y,
            "{} differs between --layer-jobs 1 and 3",
            p.display()
        );
    }
    // The composite record lists the layers in order, whatever order they finished in.
    let record: serde_json::Value =
        serde_json::from_slice(&std::fs::read(three.join("run.json")).unwrap()).unwrap();
    let pixels: Vec<u64> = record["layers"]
        .as_array()
        .unwrap()
        .iter()
        .map(|l| l["masked_pixels"].as_u64().unwrap())
        .collect();
    assert_eq!(pixels.len(), 3);
    assert_eq!(pixels[0], pixels[2]);
    assert_ne!(pixels[0], pixels[1]);
}

#[test]
fn a_failing_layer_fails_the_run_as_it_does_in_turn() {
    let layers = layers("fail");
    // Layer 2's mask only covers a white corner of its sketch: no stroke constrains it, which
    // only the layer's own solve finds out (on a worker thread when layers run at once).
    let mut corner = vec![0u8; 96 * 96];
    for r in 0..8 {
        for c in 0..8 {
            corner[r * 96 + c] = 255;
        }
    }
    image::save_buffer(
        layers.join("l2_mask.png"),
        &corner,
        96,
        96,
        image::ExtendedColorType::L8,
    )
    .unwrap();
    let mut errors = Vec::new();
    for jobs in ["1", "2"] {
        let root = common::tmp("layer_jobs", &format!("fail_{jobs}"));
        let out = root.join("out");
        let r = run(&layers, jobs, &out);
        assert!(!r.status.success());
        assert!(!out.exists(), "no output folder after a failed run");
        let stderr = String::from_utf8_lossy(&r.stderr).to_string();
        errors.push(stderr.trim().lines().last().unwrap_or("").to_string());
    }
    assert!(errors[0].starts_with("error: "), "{}", errors[0]);
    assert!(errors[0].contains("outside the mask"), "{}", errors[0]);
    assert_eq!(errors[0], errors[1], "the same error line");
}

#[test]
fn layer_jobs_out_of_range_is_a_usage_error() {
    let out = common::tmp("layer_jobs", "usage");
    for bad in ["0", "-1", "many"] {
        let r = common::bin()
            .args([
                "run",
                "--layers",
                "nowhere",
                &format!("--layer-jobs={bad}"),
                "--out",
            ])
            .arg(&out)
            .output()
            .unwrap();
        assert_eq!(r.status.code(), Some(2), "--layer-jobs {bad}");
        let err = String::from_utf8_lossy(&r.stderr);
        assert!(err.contains("--layer-jobs"), "{err}");
    }
}

/// Side by side, the layers' memory needs add up: where the two largest would not fit the
/// memory the guard sees (BENDFIELD_MAX_MEMORY here), the layers are solved in turn, with a
/// note, and the outputs are those of `--layer-jobs 1`.
#[test]
fn layers_that_would_not_fit_side_by_side_run_in_turn() {
    let layers = layers("memory");
    let (turn, capped) = (
        common::tmp("layer_jobs", "memory_turn"),
        common::tmp("layer_jobs", "memory_capped"),
    );
    common::ok(run(&layers, "1", &turn));
    let record: serde_json::Value =
        serde_json::from_slice(&std::fs::read(turn.join("run.json")).unwrap()).unwrap();
    let largest = record["layers"]
        .as_array()
        .unwrap()
        .iter()
        .map(|l| l["masked_pixels"].as_u64().unwrap())
        .max()
        .unwrap();
    // Room for the largest layer and a half: one layer at a time fits, two do not.
    let limit = largest * bendfield::pipeline::run::RUN_BYTES_PER_PIXEL * 3 / 2;
    let r = common::bin()
        .env("BENDFIELD_MAX_MEMORY", limit.to_string())
        .args(["--threads", "2", "run", "--layers"])
        .arg(&layers)
        .args(["--stop-after", "bend3d", "--layer-jobs", "3", "--out"])
        .arg(&capped)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&r.stderr);
    assert!(r.status.success(), "{stderr}");
    assert!(
        stderr.contains("layers solved 1 at a time, not 3"),
        "{stderr}"
    );
    let (a, b) = (files(&turn), files(&capped));
    assert_eq!(a.len(), b.len());
    for ((p, x), (_, y)) in a.iter().zip(&b) {
        assert!(x == y, "{} differs", p.display());
    }
}
