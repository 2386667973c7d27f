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
    /// Size of the built-in scene, WxH (each side at least 40).
    #[arg(long, default_value = "300x300", value_parser = super::parse_size)]
    size: (usize, usize),
    /// Replace OUT even if it exists and was not written by bendfield.
    #[arg(long)]
    force: bool,
}

/// The smallest side of the demo scene: below it the cylinder's two hints can land in one
/// sign region of an estimated field too coarse to agree with them (measured: 16, 20 and
/// 32 px fail that way; 40 to 300 px run).
pub const MIN_DEMO_SIDE: usize = 40;

pub fn run(a: DemoArgs) -> Result<()> {
    if a.size.0.min(a.size.1) < MIN_DEMO_SIDE {
        return Err(crate::Error::input(format!(
            "--size {}x{}: the demo scene needs at least {MIN_DEMO_SIDE}x{MIN_DEMO_SIDE} pixels (use `bendfield synth` for smaller scenes)",
            a.size.0, a.size.1
        )));
    }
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
