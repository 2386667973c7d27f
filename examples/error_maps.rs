//! Normal-error maps on the Rust synthetic scenes: for each energy spec named on the
//! command line (default: the built-in `bendfield`), the pipeline runs on the cylinder and
//! the wave (clean preset, the scenes' own hints), and `docs/images/error_SCENE_SPEC.png`
//! shows the angle between the estimated and the exact normal per pixel (white 0 deg, red
//! 10 deg and more, gray outside the mask) over the faded sketch. Prints mean, median and
//! interior (>= 10 px from the mask border) errors.
//!
//!     cargo run --release --example error_maps [-- SPEC... [--size N]]

use bendfield::pipeline::run::{self, Preset, RunInputs};
use bendfield::pipeline::RunRecord;
use bendfield::spec::{self, Registry};
use bendfield::synth::{generate, SceneKind, SceneParams, SyntheticScene};
use std::path::Path;

/// Error at which the map saturates, degrees.
const SATURATION_DEG: f64 = 10.0;
/// Interior: pixels at least this far (4-neighbour steps) from the mask border.
const INTERIOR_PX: usize = 10;

fn main() -> bendfield::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let size = args
        .iter()
        .position(|a| a == "--size")
        .and_then(|k| args.get(k + 1)?.parse().ok())
        .unwrap_or(200usize);
    let mut specs: Vec<&str> = args
        .iter()
        .take_while(|a| *a != "--size")
        .map(String::as_str)
        .collect();
    if specs.is_empty() {
        specs.push("bendfield");
    }
    let registry = Registry::builtin();
    let root = std::env::temp_dir().join("bendfield-error-maps");
    let images = Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/images");
    println!("| scene | spec | normals mean | median | interior mean |");
    println!("|---|---|---|---|---|");
    for kind in [SceneKind::Cylinder, SceneKind::Wave] {
        let scene = generate(&SceneParams::new(kind, size, size))?;
        for name in &specs {
            let doc = match spec::builtin::builtin(name) {
                Some(_) => spec::load_builtin(name, &registry)?,
                None => spec::load_file(Path::new(name), &registry)?,
            };
            let params = spec::run_params(&doc, Preset::Clean, &registry)?;
            let out = root.join(format!("{}_{}", kind.name(), doc.name));
            bendfield::io::ensure_output_dir(&out)?;
            run::run(
                &RunInputs::from_scene(&scene)?,
                &params,
                &out,
                RunRecord::new("error_maps"),
            )?;
            let normals = bendfield::io::npy::read_f32(&out.join("normals.npy"))?.data;
            let errors = normal_errors(&scene, &normals);
            let (mean, median, interior) = statistics(&scene, &errors);
            println!(
                "| {} {size} px | {} | {mean:.2} | {median:.2} | {interior:.2} |",
                kind.name(),
                doc.name
            );
            let file = images.join(format!("error_{}_{}.png", kind.name(), doc.name));
            bendfield::io::png::write_rgb8(
                &file,
                scene.width,
                scene.height,
                &picture(&scene, &errors),
            )?;
        }
    }
    Ok(())
}

/// Degrees between the estimated and the exact normal; NaN outside the mask.
fn normal_errors(scene: &SyntheticScene, normals: &[f32]) -> Vec<f64> {
    (0..scene.width * scene.height)
        .map(|p| {
            let truth = scene.normals[p];
            if !scene.mask.inside[p] || !truth.iter().all(|c| c.is_finite()) {
                return f64::NAN;
            }
            let m = [normals[3 * p], normals[3 * p + 1], normals[3 * p + 2]].map(f64::from);
            let len = (m[0] * m[0] + m[1] * m[1] + m[2] * m[2]).sqrt();
            if !(len > 0.0) {
                return 90.0; // no normal: counted as the scorer counts failures
            }
            let cos = (m[0] * truth[0] + m[1] * truth[1] + m[2] * truth[2]) / len;
            cos.clamp(-1.0, 1.0).acos().to_degrees()
        })
        .collect()
}

/// Mean, median and interior mean of the finite errors.
fn statistics(scene: &SyntheticScene, errors: &[f64]) -> (f64, f64, f64) {
    let (w, h) = (scene.width, scene.height);
    // Distance to the border by breadth-first search from the outside pixels.
    let mut dist = vec![usize::MAX; w * h];
    let mut queue = std::collections::VecDeque::new();
    for p in 0..w * h {
        if !errors[p].is_finite() {
            dist[p] = 0;
            queue.push_back(p);
        }
    }
    while let Some(p) = queue.pop_front() {
        for q in bendfield::domain::grid_neighbours(p, w, h) {
            if dist[q] == usize::MAX {
                dist[q] = dist[p] + 1;
                queue.push_back(q);
            }
        }
    }
    let mut all: Vec<f64> = errors.iter().copied().filter(|e| e.is_finite()).collect();
    let inner: Vec<f64> = (0..w * h)
        .filter(|&p| errors[p].is_finite() && dist[p] >= INTERIOR_PX && dist[p] != usize::MAX)
        .map(|p| errors[p])
        .collect();
    all.sort_by(f64::total_cmp);
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    (
        mean(&all),
        all.get(all.len() / 2).copied().unwrap_or(f64::NAN),
        mean(&inner),
    )
}

/// White (0 deg) to red (SATURATION_DEG and more) over the faded sketch; gray outside.
fn picture(scene: &SyntheticScene, errors: &[f64]) -> Vec<u8> {
    let mut rgb = Vec::with_capacity(3 * errors.len());
    for (p, e) in errors.iter().enumerate() {
        let paper = &scene.sketch_rgb[3 * p..3 * p + 3];
        if !e.is_finite() {
            rgb.extend(paper.iter().map(|&c| (0.5 * c as f64 + 64.0) as u8));
            continue;
        }
        let t = (e / SATURATION_DEG).clamp(0.0, 1.0);
        let ink = paper.iter().map(|&c| c as f64 / 255.0).fold(1.0, f64::min);
        let shade = 0.75 + 0.25 * ink; // strokes show as slightly darker
        let color = [255.0, 255.0 * (1.0 - t), 255.0 * (1.0 - t)];
        rgb.extend(color.map(|c| (c * shade) as u8));
    }
    rgb
}
