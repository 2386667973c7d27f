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
    pipeline_strip(out)?;
    stages_strip(out)?;
    combing_strip(out)
}

/// Panels side by side with a white gap, each `w` x `h` RGB8.
fn strip(panels: &[Vec<u8>], w: usize, h: usize) -> (usize, Vec<u8>) {
    let gap = 8;
    let total_w = panels.len() * w + (panels.len() - 1) * gap;
    let mut out = vec![255u8; total_w * h * 3];
    for (k, p) in panels.iter().enumerate() {
        for row in 0..h {
            let dst = (row * total_w + k * (w + gap)) * 3;
            out[dst..dst + 3 * w].copy_from_slice(&p[row * w * 3..(row + 1) * w * 3]);
        }
    }
    (total_w, out)
}

fn rgb8(img: &bendfield::io::png::RgbImage) -> Vec<u8> {
    img.data
        .iter()
        .flat_map(|p| p.map(bendfield::io::png::to_u8))
        .collect()
}

/// docs/images/stages.png: the pipeline stage by stage on the synthetic cylinder
/// (estimated strokes, its hints): stroke orientation (Sec. 4), the harmonic cross field
/// (Eq. 5), the 2D BendField (Eq. 6), the normals after the 3D BendField (Eq. 4), shading.
fn stages_strip(out: &Path) -> bendfield::Result<()> {
    use bendfield::pipeline::run::{run, Preset, RunInputs};
    let (w, h) = (280, 280);
    let scene = generate(&SceneParams::new(SceneKind::Cylinder, w, h))?;
    let inputs = RunInputs::from_scene(&scene)?;
    let full = std::env::temp_dir().join("bendfield-doc-stages-full");
    let eq5 = std::env::temp_dir().join("bendfield-doc-stages-eq5");
    bendfield::io::ensure_output_dir(&full)?;
    bendfield::io::ensure_output_dir(&eq5)?;
    let params = bendfield::spec::default_params(Preset::Clean);
    run(
        &inputs,
        &params,
        &full,
        bendfield::pipeline::RunRecord::new("doc_pictures"),
    )?;
    let mut only_eq5 = params.clone();
    only_eq5.bend2d = None;
    only_eq5.bend3d = None;
    only_eq5.refine3d = None;
    only_eq5.integrate = None;
    only_eq5.height = None;
    only_eq5.param = None;
    run(
        &inputs,
        &only_eq5,
        &eq5,
        bendfield::pipeline::RunRecord::new("doc_pictures"),
    )?;
    let read =
        |dir: &Path, name: &str| bendfield::io::png::read_rgb(&dir.join(name)).map(|i| rgb8(&i));
    let panels = [
        read(&full, "orientation.png")?,
        read(&eq5, "hatching.png")?,
        read(&full, "hatching.png")?,
        read(&full, "normal_map.png")?,
        read(&full, "shading.png")?,
    ];
    let (total_w, img) = strip(&panels, w, h);
    bendfield::io::png::write_rgb8(&out.join("stages.png"), total_w, h, &img)?;
    println!("wrote {}", out.join("stages.png").display());
    Ok(())
}

/// docs/images/combing.png: a non-orthogonal cross field with one +1/4 singularity whose
/// labels a solver left arbitrary (hatching coloured by label: both colours in both
/// directions), the same field combed (one colour per family within the cut patch), and
/// cuts.png (the cut from the singularity to the border).
fn combing_strip(out: &Path) -> bendfield::Result<()> {
    use bendfield::cross::{best_transition, Cross};
    use bendfield::domain::{Mask, Transition};
    use bendfield::render::hatching::{
        hatching_field, HatchingField, HatchingStyle, SingularityMark,
    };
    let side = 240;
    let c = (side as f64 - 1.0) / 2.0;
    let inside: Vec<bool> = (0..side * side)
        .map(|p| {
            let (x, y) = ((p % side) as f64 - c, (p / side) as f64 - c);
            x * x + y * y < (0.47 * side as f64).powi(2)
        })
        .collect();
    let mut graph = PixelGraph::new(&Mask::new(side, side, inside));
    // Labels from a fixed hash, as arbitrary as a solver's.
    let label = |k: usize| ((k as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15) >> 61) as i32 % 4;
    let crosses: Vec<Cross> = graph
        .pixels()
        .iter()
        .enumerate()
        .map(|(k, &[col, row])| {
            let theta = (-(row as f64 - c))
                .atan2(col as f64 - c)
                .rem_euclid(std::f64::consts::TAU);
            Cross {
                alpha: theta / 4.0,
                beta: 0.3 * (theta / 2.0).cos(),
            }
            .transported(label(k / 600))
        })
        .collect();
    for (e, &[i, j]) in graph.edges().to_vec().iter().enumerate() {
        let (p, _) = best_transition(crosses[i as usize], crosses[j as usize]);
        graph.set_transition(e as u32, Transition { p, fixed: true });
    }
    let (mut u, mut v) = (Vec::new(), Vec::new());
    for cr in &crosses {
        let [a, b] = cr.vectors();
        u.extend(a);
        v.extend(b);
    }
    let marks: Vec<SingularityMark> = bendfield::cross::singularities::find(&graph)
        .iter()
        .map(|s| SingularityMark {
            x: s.center[0],
            y: s.center[1],
            index: s.index,
        })
        .collect();
    let white = vec![[1.0f32; 3]; side * side];
    let pairs = |graph: &PixelGraph, a: &[f64]| -> Vec<[f32; 2]> {
        bendfield::field::to_image_array(graph, 2, a)
            .chunks(2)
            .map(|c| [c[0], c[1]])
            .collect()
    };
    let style = HatchingStyle {
        spacing: 12.0,
        ..HatchingStyle::default()
    };
    let raw_t = bendfield::cross::export::transitions_image(&graph);
    let (ru, rv) = (pairs(&graph, &u), pairs(&graph, &v));
    let raw = hatching_field(
        &white,
        &HatchingField {
            width: side,
            height: side,
            u: &ru,
            v: &rv,
            transitions: Some(&raw_t),
            singularities: &marks,
        },
        &style,
    );
    let combing = bendfield::param::comb::comb_in_place(&mut graph);
    bendfield::param::comb::rotate_frames::<2>(&combing.rotation, &mut u, &mut v);
    let t = bendfield::cross::export::transitions_image(&graph);
    let (cu, cv) = (pairs(&graph, &u), pairs(&graph, &v));
    let combed = hatching_field(
        &white,
        &HatchingField {
            width: side,
            height: side,
            u: &cu,
            v: &cv,
            transitions: Some(&t),
            singularities: &marks,
        },
        &style,
    );
    let cuts = bendfield::render::cuts::cuts_picture(side, side, &white, &t, &marks);
    let (total_w, img) = strip(&[raw, combed, cuts], side, side);
    bendfield::io::png::write_rgb8(&out.join("combing.png"), total_w, side, &img)?;
    println!("wrote {}", out.join("combing.png").display());
    Ok(())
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
