//! `bendfield demo`: the main job on a built-in input. Generates a synthetic cylinder scene
//! (so no file is needed), runs the pipeline on it and prints where everything went.

use bendfield::pipeline::{harmonic_baseline, HarmonicParams, RunRecord};
use bendfield::synth::{generate, SceneKind, SceneParams};
use bendfield::Result;
use clap::Args;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct DemoArgs {
    /// Output folder.
    #[arg(long, default_value = "bendfield-demo")]
    out: PathBuf,
    /// Size of the built-in scene, WxH.
    #[arg(long, default_value = "400x400", value_parser = super::parse_size)]
    size: (usize, usize),
}

pub fn run(a: DemoArgs) -> Result<()> {
    bendfield::io::ensure_output_dir(&a.out)?;
    let scene = generate(&SceneParams::new(SceneKind::Cylinder, a.size.0, a.size.1))?;
    let scene_dir = a.out.join("scene");
    bendfield::io::ensure_output_dir(&scene_dir)?;
    scene.write(&scene_dir)?;
    let sketch: Vec<[f32; 3]> = scene
        .sketch_rgb
        .chunks(3)
        .map(|p| [p[0], p[1], p[2]].map(|v| v as f32 / 255.0))
        .collect();
    let mut record = RunRecord::new("demo");
    record
        .inputs
        .insert("scene".into(), "built-in synthetic cylinder".into());
    let record = harmonic_baseline::run_to_folder(
        &scene.mask,
        &scene.theta,
        &sketch,
        &HarmonicParams::default(),
        &a.out,
        record,
    )?;
    println!(
        "bendfield demo: synthetic cylinder {}x{}, {} masked pixels",
        a.size.0, a.size.1, record.masked_pixels
    );
    println!(
        "  scene (sketch, mask, ground truth): {}",
        scene_dir.display()
    );
    for o in &record.outputs {
        println!("  {}", a.out.join(o).display());
    }
    Ok(())
}
