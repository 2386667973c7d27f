//! `bendfield score`: the ground truth scores 0, its mirror scores 0 only under
//! --flip-check, NaN costs the documented penalty, and bad folders are one-line errors.

mod common;

use common::bin;

fn tmp(name: &str) -> common::TestDir {
    common::tmp("score", name)
}

fn json(args: &[&std::ffi::OsStr]) -> serde_json::Value {
    let out = bin()
        .arg("score")
        .args(args)
        .arg("--json")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn ground_truth_scores_zero_and_its_mirror_only_under_flip_check() {
    let scene = tmp("scene");
    common::synth("wave", "80x60", &scene);
    let gt = scene.join("gt");
    let s = json(&[scene.as_os_str(), gt.as_os_str()]);
    assert!(s["normals"]["mean_deg"].as_f64().unwrap() < 1e-3, "{s}");
    assert!(s["directions"]["mean_deg"].as_f64().unwrap() < 1e-3, "{s}");
    assert!(s["interior_pixels"].as_u64().unwrap() < s["pixels"].as_u64().unwrap());
    assert!(s.get("flipped_normals").is_none());

    // The mirror (n_x, n_y negated) and one NaN pixel.
    let mirror = tmp("mirror");
    for f in ["u.npy", "v.npy"] {
        std::fs::copy(gt.join(f), mirror.join(f)).unwrap();
    }
    let mut n = bendfield::io::npy::read_f32(&gt.join("normals.npy")).unwrap();
    for c in n.data.chunks_mut(3) {
        c[0] = -c[0];
        c[1] = -c[1];
    }
    let mask = bendfield::io::png::read_mask(&scene.join("mask.png")).unwrap();
    let first = mask.inside.iter().position(|&m| m).unwrap();
    n.data[3 * first] = f32::NAN;
    bendfield::io::npy::write_f32(&mirror.join("normals.npy"), &n.shape, &n.data).unwrap();
    let s = json(&[
        scene.as_os_str(),
        mirror.as_os_str(),
        "--flip-check".as_ref(),
    ]);
    assert_eq!(s["failed_normals"], 1);
    let pixels = s["pixels"].as_f64().unwrap();
    let flipped = s["flipped_normals"]["mean_deg"].as_f64().unwrap();
    assert!((flipped - 90.0 / pixels).abs() < 1e-3, "{s}");
    assert!(s["normals"]["mean_deg"].as_f64().unwrap() > 10.0, "{s}");

    // Missing files and wrong shapes: one line naming the file, exit 1.
    std::fs::remove_file(mirror.join("u.npy")).unwrap();
    let out = bin()
        .arg("score")
        .arg(&scene)
        .arg(&mirror)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1));
    assert!(err.contains("u.npy") && err.lines().count() == 1, "{err}");
    bendfield::io::npy::write_f32(&mirror.join("u.npy"), &[2, 2, 2], &[0.0; 8]).unwrap();
    let out = bin()
        .arg("score")
        .arg(&scene)
        .arg(&mirror)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("u.npy") && err.contains("shape"), "{err}");
}
