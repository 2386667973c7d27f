//! `bendfield synth`: write a synthetic ground-truth scene.

use crate::synth::{generate, SceneKind, SceneParams};
use crate::Result;
use clap::Args;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct SynthArgs {
    /// Surface: cylinder (an open tube), wave (an extruded sine profile), arch (an
    /// extruded parabola) or skewed_cube (a cube seen obliquely: three parallelogram faces,
    /// Fig. 23).
    #[arg(long, default_value = "cylinder", value_parser = parse_kind)]
    kind: SceneKind,
    /// Image size WxH in pixels.
    #[arg(long, default_value = "400x400", value_parser = super::parse_size)]
    size: (usize, usize),
    /// View yaw in degrees: turn about the object z axis, applied first [default: 30;
    /// skewed_cube: 38].
    #[arg(long, allow_negative_numbers = true)]
    yaw: Option<f64>,
    /// View pitch in degrees: turn about the image x axis. Positive tilts the object's +y
    /// end toward the viewer, negative (the default) away; 0 shows the sheets face-on
    /// [default: -35; skewed_cube: -58].
    #[arg(long, allow_negative_numbers = true)]
    pitch: Option<f64>,
    /// View roll in degrees: turn about the viewing direction, applied last [default: 0].
    #[arg(long, allow_negative_numbers = true)]
    roll: Option<f64>,
    /// Output folder: sketch.png, mask.png, hints.json, scene.json, gt/*.npy.
    #[arg(long)]
    out: PathBuf,
    /// Replace OUT even if it exists and was not written by bendfield (an earlier bendfield
    /// result is replaced whole when the command completes, and kept when it fails).
    #[arg(long)]
    force: bool,
    /// Print the final summary as one JSON object on stdout (folder, kind, size, masked
    /// pixels, files written) instead of the line.
    #[arg(long)]
    json: bool,
}

pub fn run(a: SynthArgs) -> Result<()> {
    let mut params = SceneParams::new(a.kind, a.size.0, a.size.1);
    params.yaw_deg = a.yaw.unwrap_or(params.yaw_deg);
    params.pitch_deg = a.pitch.unwrap_or(params.pitch_deg);
    params.roll_deg = a.roll.unwrap_or(params.roll_deg);
    // Generate before creating the folder, so that a refused view writes nothing.
    let scene = generate(&params)?;
    let dir = crate::io::OutputDir::begin(&a.out, a.force)?;
    scene.write(dir.path())?;
    dir.commit()?;
    if a.json {
        super::summary::print(&serde_json::json!({
            "command": "synth",
            "out": a.out.display().to_string(),
            "kind": a.kind.to_string(),
            "image_size": [a.size.0, a.size.1],
            "masked_pixels": scene.mask.count(),
            "outputs": super::summary::files_under(&a.out),
            "warnings": Vec::<String>::new(),
        }));
        return Ok(());
    }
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
