//! Regenerates the pictures in docs/ and the README from the crate's own synthetic scenes
//! (no third-party image is stored in the repository).
//! Run: `cargo run --release --example doc_pictures` (writes into docs/images/).

use bendfield::domain::PixelGraph;
use bendfield::pipeline::{harmonic_vector_field, inputs, HarmonicParams};
use bendfield::render::glyphs;
use bendfield::synth::{generate, SceneKind, SceneParams};
use std::path::Path;

fn main() -> bendfield::Result<()> {
    let out = Path::new("docs/images");
    bendfield::io::ensure_output_dir(out)?;
    let (w, h) = (320, 320);
    let scene = generate(&SceneParams::new(SceneKind::Cylinder, w, h))?;
    let sketch: Vec<[f32; 3]> = scene
        .sketch_rgb
        .chunks(3)
        .map(|p| [p[0], p[1], p[2]].map(|v| v as f32 / 255.0))
        .collect();
    // Panel 2: the ground-truth normal map, rgb = (n + 1) / 2, white outside.
    let normals: Vec<u8> = scene
        .normals
        .iter()
        .flat_map(|n| {
            if n[0].is_nan() {
                [255; 3]
            } else {
                n.map(|c| ((c + 1.0) * 127.5).round() as u8)
            }
        })
        .collect();
    // Panel 3: the harmonic vector baseline from the ground-truth stroke angles.
    let graph = PixelGraph::new(&scene.mask);
    let constraints = inputs::constraints_from_theta(&graph, &scene.theta);
    let keep = inputs::pixels_of_unconstrained(
        &graph,
        &constraints.iter().map(|c| c.node).collect::<Vec<_>>(),
    );
    let graph = PixelGraph::build(&scene.mask, Some(&keep), graph.lattice);
    let constraints = inputs::constraints_from_theta(&graph, &scene.theta);
    let field = harmonic_vector_field(&graph, &constraints, &HarmonicParams::default())?;
    let u = bendfield::field::to_image_array(&graph, 2, &field.u);
    let mut panel3 = glyphs::faded_background(&sketch);
    let f: Vec<[f32; 2]> = u.chunks(2).map(|c| [c[0], c[1]]).collect();
    glyphs::draw_segments(&mut panel3, w, h, &f, 10, 4.0, [190, 20, 20]);
    let panels = [scene.sketch_rgb.clone(), normals, panel3];
    let gap = 8;
    let total_w = 3 * w + 2 * gap;
    let mut strip = vec![255u8; total_w * h * 3];
    for (k, p) in panels.iter().enumerate() {
        for row in 0..h {
            let dst = (row * total_w + k * (w + gap)) * 3;
            strip[dst..dst + 3 * w].copy_from_slice(&p[row * w * 3..(row + 1) * w * 3]);
        }
    }
    bendfield::io::png::write_rgb8(&out.join("overview.png"), total_w, h, &strip)?;
    println!("wrote {}", out.join("overview.png").display());
    pipeline_strip(out)
}

/// docs/images/pipeline.png: the whole pipeline on the synthetic wave (estimated strokes,
/// the scene's hints): hatching, normal map, shading, texture.
fn pipeline_strip(out: &Path) -> bendfield::Result<()> {
    use bendfield::pipeline::run::{run, Preset, RunInputs};
    let (w, h) = (320, 320);
    let scene = generate(&SceneParams::new(SceneKind::Wave, w, h))?;
    let inputs = RunInputs::from_scene(&scene)?;
    let dir = std::env::temp_dir().join("bendfield-doc-pictures");
    bendfield::io::ensure_output_dir(&dir)?;
    run(
        &inputs,
        &bendfield::spec::default_params(Preset::Clean),
        &dir,
        bendfield::pipeline::RunRecord::new("doc_pictures"),
    )?;
    let names = [
        "hatching.png",
        "normal_map.png",
        "shading.png",
        "texture.png",
    ];
    let gap = 8;
    let total_w = names.len() * w + (names.len() - 1) * gap;
    let mut strip = vec![255u8; total_w * h * 3];
    for (k, name) in names.iter().enumerate() {
        let img = bendfield::io::png::read_rgb(&dir.join(name))?;
        for row in 0..h {
            for col in 0..w {
                let dst = (row * total_w + k * (w + gap) + col) * 3;
                let px = img.data[row * w + col];
                for c in 0..3 {
                    strip[dst + c] = bendfield::io::png::to_u8(px[c]);
                }
            }
        }
    }
    bendfield::io::png::write_rgb8(&out.join("pipeline.png"), total_w, h, &strip)?;
    println!("wrote {}", out.join("pipeline.png").display());
    Ok(())
}
