//! `bendfield synth`: write a synthetic ground-truth scene.

use crate::synth::{generate, SceneKind, SceneParams};
use crate::Result;
use clap::Args;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct SynthArgs {
    /// Surface: cylinder (an open tube) or wave (an extruded sine profile).
    #[arg(long, default_value = "cylinder", value_parser = parse_kind)]
    kind: SceneKind,
    /// Image size WxH in pixels.
    #[arg(long, default_value = "400x400", value_parser = super::parse_size)]
    size: (usize, usize),
    /// Output folder: sketch.png, mask.png, hints.json, scene.json, gt/*.npy.
    #[arg(long)]
    out: PathBuf,
}

pub fn run(a: SynthArgs) -> Result<()> {
    crate::io::ensure_output_dir(&a.out)?;
    let scene = generate(&SceneParams::new(a.kind, a.size.0, a.size.1))?;
    scene.write(&a.out)?;
    println!(
        "wrote {} scene ({}x{}, {} masked pixels) to {}",
        a.kind,
        a.size.0,
        a.size.1,
        scene.mask.count(),
        a.out.display()
    );
    Ok(())
}

fn parse_kind(s: &str) -> std::result::Result<SceneKind, String> {
    s.parse::<SceneKind>().map_err(|e| e.to_string())
}
