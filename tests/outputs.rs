//! The files of a full run as a user opens them (issue 14): surface.obj with texture
//! coordinates and its material, normal_map.png with alpha, the run folder read back as
//! (H, W, C) arrays by `RunOutputs`.

mod common;

use bendfield::prelude::*;
use common::bin;
use common::ok;
use std::path::{Path, PathBuf};

fn tmp(name: &str) -> common::TestDir {
    common::tmp("out", name)
}

/// A full default run on the synthetic wave (120x90): the scene's folder (kept while the
/// test uses the run) and the outputs folder inside it.
fn full_run(name: &str) -> (common::TestDir, PathBuf) {
    let scene = tmp(name);
    common::synth("wave", "120x90", &scene);
    let out = scene.join("run");
    ok(bin()
        .args(["--quiet", "run", "--sketch"])
        .arg(scene.join("sketch.png"))
        .arg("--mask")
        .arg(scene.join("mask.png"))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap());
    (scene, out)
}

fn mask_of(dir: &Path) -> Vec<bool> {
    let m = image::open(dir.join("../mask.png")).unwrap().to_luma8();
    m.pixels().map(|p| p[0] > 127).collect()
}

#[test]
fn surface_obj_has_texture_coordinates_and_a_material() {
    let (_scene, out) = full_run("obj");
    let obj = std::fs::read_to_string(out.join("surface.obj")).unwrap();
    let count = |prefix: &str| obj.lines().filter(|l| l.starts_with(prefix)).count();
    let (v, vt, vn) = (count("v "), count("vt "), count("vn "));
    assert!(v > 1000, "{v} vertices");
    assert_eq!((vt, vn), (v, v), "one vt and one vn per vertex");
    assert!(obj.lines().any(|l| l == "mtllib surface.mtl"));
    assert!(obj.lines().any(|l| l == "usemtl texture"));
    for f in obj.lines().filter(|l| l.starts_with("f ")) {
        for corner in f.split_whitespace().skip(1) {
            let ids: Vec<&str> = corner.split('/').collect();
            assert_eq!(ids.len(), 3, "corner {corner}: expected v/vt/vn");
            assert!(ids[0] == ids[1] && ids[1] == ids[2]);
        }
    }
    // vt is st / 2 (the checkerboard's period): compare with st.npy at a vertex.
    let st = FieldImage::read_npy(&out.join("st.npy")).unwrap();
    let first_v: Vec<f64> = obj.lines().find(|l| l.starts_with("v ")).unwrap()[2..]
        .split(' ')
        .map(|x| x.parse().unwrap())
        .collect();
    let first_vt: Vec<f64> = obj.lines().find(|l| l.starts_with("vt ")).unwrap()[3..]
        .split(' ')
        .map(|x| x.parse().unwrap())
        .collect();
    let (col, row) = (first_v[0] as usize, st.height - 1 - first_v[1] as usize);
    let s = st.vec2(row, col).expect("st at the first vertex");
    assert!((s[0] as f64 / 2.0 - first_vt[0]).abs() < 1e-5);
    assert!((s[1] as f64 / 2.0 - first_vt[1]).abs() < 1e-5);
    let mtl = std::fs::read_to_string(out.join("surface.mtl")).unwrap();
    assert!(mtl.contains("newmtl texture") && mtl.contains("map_Kd texture_tile.png"));
    let tile = image::open(out.join("texture_tile.png")).unwrap().to_rgb8();
    assert_eq!(tile.dimensions(), (128, 128));
    // Two colours, in a 2x2 checkerboard.
    assert_ne!(tile.get_pixel(10, 10), tile.get_pixel(74, 10));
    assert_eq!(tile.get_pixel(10, 10), tile.get_pixel(74, 74));
}

#[test]
fn normal_map_is_transparent_outside_the_mask_and_the_folder_reads_back() {
    let (_scene, out) = full_run("alpha");
    let nm = image::open(out.join("normal_map.png")).unwrap();
    assert_eq!(nm.color(), image::ColorType::Rgba8);
    let nm = nm.to_rgba8();
    let run = RunOutputs::open(&out).unwrap();
    let [h, w, c] = run.u.shape();
    assert_eq!((h, w, c), (90, 120, 2));
    let normals = run.normals.as_ref().expect("normals.npy");
    let mask = mask_of(&out);
    for r in 0..h {
        for c in 0..w {
            let alpha = nm.get_pixel(c as u32, r as u32)[3];
            let defined = normals.vec3(r, c).is_some();
            assert_eq!(alpha == 255, defined, "alpha {alpha} at [{c}, {r}]");
            assert_eq!(
                defined,
                mask[r * w + c],
                "normal defined off the mask at [{c}, {r}]"
            );
            if let Some(n) = normals.vec3(r, c) {
                // (n + 1) / 2 in RGB, OpenGL convention (+y up).
                let px = nm.get_pixel(c as u32, r as u32);
                assert!((px[1] as f32 / 255.0 - (n[1] + 1.0) / 2.0).abs() < 0.01);
            }
        }
    }
    assert_eq!(run.transitions.len(), h * w * 2);
    assert!(run.st.is_some() && run.depth.is_some() && run.field3d.is_some());
    assert_eq!(run.record["outputs"].as_array().unwrap().len() > 10, true);
    // A folder without transitions.npy (an older version's) is named.
    std::fs::remove_file(out.join("transitions.npy")).unwrap();
    let e = RunOutputs::open(&out).unwrap_err().to_string();
    assert!(e.contains("transitions.npy") && e.contains("rerun"), "{e}");
}

/// Every file of a folder (relative path, '/'-separated) and its bytes.
fn folder_bytes(dir: &Path) -> std::collections::BTreeMap<String, Vec<u8>> {
    fn walk(root: &Path, dir: &Path, out: &mut std::collections::BTreeMap<String, Vec<u8>>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(root, &p, out);
            } else {
                let name = p
                    .strip_prefix(root)
                    .unwrap()
                    .to_string_lossy()
                    .replace('\\', "/");
                out.insert(name, std::fs::read(&p).unwrap());
            }
        }
    }
    let mut out = Default::default();
    walk(dir, dir, &mut out);
    out
}

/// Bit patterns, so NaN (no value) compares equal to itself.
fn bits(a: &[f32]) -> Vec<u32> {
    a.iter().map(|x| x.to_bits()).collect()
}

/// The in-memory runs keep the bytes of the files the on-disk runs write (run.json aside:
/// its timings differ), touch no disk, and return the arrays of the .npy files.
#[test]
fn in_memory_runs_keep_the_files_of_the_runs_on_disk() {
    use bendfield::pipeline::run::{self, RunInputs};
    use bendfield::pipeline::RunRecord;
    use bendfield::synth::{generate, SceneKind, SceneParams};
    let params = bendfield::spec::default_params(bendfield::pipeline::run::Preset::Clean);
    let scene = generate(&SceneParams::new(SceneKind::Wave, 72, 56)).unwrap();
    let one = RunInputs::from_scene(&scene).unwrap();
    let compare = |disk: &Path, memory: &bendfield::io::MemoryFiles| {
        let disk = folder_bytes(disk);
        assert_eq!(
            disk.keys().collect::<Vec<_>>(),
            memory.keys().collect::<Vec<_>>()
        );
        for (name, bytes) in &disk {
            if !name.ends_with("run.json") {
                assert!(&memory[name] == bytes, "{name} differs");
            }
        }
    };
    // One layer.
    let out = tmp("memory-one");
    let record = run::run(&one, &params, &out, RunRecord::new("test")).unwrap();
    run::write_convergence(&out, record).unwrap();
    let kept = run::run_in_memory(&one, &params, RunRecord::new("test")).unwrap();
    compare(&out, &kept.files);
    assert!(kept.files.contains_key("surface.obj") && kept.files.contains_key("hatching.png"));
    let normals = bendfield::io::npy::read_f32(&out.join("normals.npy")).unwrap();
    assert!(bits(kept.images.normals.as_deref().unwrap()) == bits(&normals.data));
    // Two layers: the left and the right half of the mask, overlapping.
    let half = |keep: &dyn Fn(usize) -> bool| {
        let mut layer = RunInputs::from_scene(&scene).unwrap();
        let w = layer.mask.width;
        for (p, inside) in layer.mask.inside.iter_mut().enumerate() {
            *inside &= keep(p % w);
        }
        layer
            .hints
            .retain(|h| layer.mask.get(h.pixel[0] as usize, h.pixel[1] as usize));
        layer
    };
    let layers = [half(&|c| c < 40), half(&|c| c >= 32)];
    let out = tmp("memory-layers");
    let record = run::run_layers(&layers, &params, &out, RunRecord::new("test")).unwrap();
    run::write_convergence(&out, record).unwrap();
    let kept = run::run_layers_in_memory(&layers, &params, RunRecord::new("test")).unwrap();
    compare(&out, &kept.files);
    assert_eq!(kept.layers.len(), 2);
    assert!(kept.files.contains_key("layer_2/normals.npy"));
    let u = bendfield::io::npy::read_f32(&out.join("u.npy")).unwrap();
    assert!(bits(&kept.images.u) == bits(&u.data));
}
