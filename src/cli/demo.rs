//! `bendfield demo`: the main job on a built-in input. Generates a synthetic cylinder scene
//! (so no file is needed), runs the pipeline on its sketch and mask exactly as `run` would,
//! and prints where everything went.

use crate::pipeline::run::{self, Preset, RunInputs};
use crate::pipeline::RunRecord;
use crate::synth::{generate, SceneKind, SceneParams};
use crate::Result;
use clap::Args;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct DemoArgs {
    /// Output folder.
    #[arg(long, default_value = "bendfield-demo")]
    out: PathBuf,
    /// Size of the built-in scene, WxH (each side 16 to 8192).
    #[arg(long, default_value = "300x300", value_parser = super::parse_size)]
    size: (usize, usize),
    /// Replace OUT even if it exists and was not written by bendfield.
    #[arg(long)]
    force: bool,
    /// Print the final summary as one JSON object on stdout instead of the listing.
    #[arg(long)]
    json: bool,
}

pub fn run(a: DemoArgs) -> Result<()> {
    let scene = generate(&SceneParams::new(SceneKind::Cylinder, a.size.0, a.size.1))?;
    let dir = crate::io::OutputDir::begin(&a.out, a.force)?;
    scene.write(&dir.path().join("scene"))?;
    let scene_dir = a.out.join("scene");
    // The scene's own convex / concave hints, as a user would click them.
    let inputs = RunInputs::from_scene(&scene)?;
    let mut record = RunRecord::new("demo");
    record.inputs.insert(
        "scene".into(),
        "built-in synthetic cylinder (bendfield synth)".into(),
    );
    // The ground-truth scenes' clean preset (Sec. 9: sigma_s = 3, w_strokes = 0.1).
    let record = run::run(
        &inputs,
        &crate::spec::default_params(Preset::Clean),
        dir.path(),
        record,
    )?;
    dir.commit()?;
    if a.json {
        let mut summary = super::summary::of_record(&a.out, &record);
        summary["scene"] = scene_dir.display().to_string().into();
        super::summary::print(&summary);
        return Ok(());
    }
    println!(
        "bendfield demo: synthetic cylinder {}x{}, {} masked pixels, {} singularities",
        a.size.0,
        a.size.1,
        record.masked_pixels,
        record.singularities.len()
    );
    println!(
        "  scene (sketch, mask, exact ground truth): {}",
        scene_dir.display()
    );
    for o in &record.outputs {
        println!("  {}", a.out.join(o).display());
    }
    Ok(())
}
