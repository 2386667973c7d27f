//! `bendfield score SCENE RUN`: a run's normals and directions against a ground-truth scene
//! folder (`bendfield synth` writes them), the figures the docs quote.

use crate::Result;
use clap::Args;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct ScoreArgs {
    /// Ground-truth scene folder: mask.png and gt/normals.npy, gt/u.npy, gt/v.npy (what
    /// `bendfield synth` writes).
    pub scene: PathBuf,
    /// Output folder of `bendfield run` (normals.npy, u.npy, v.npy).
    pub run: PathBuf,
    /// Also score the mirrored normals (n_x, n_y negated): tells a concave reading of a
    /// convex shape from a poor one.
    #[arg(long)]
    pub flip_check: bool,
    /// Print the scores as one JSON object instead of the table.
    #[arg(long)]
    pub json: bool,
}

pub fn run(a: ScoreArgs) -> Result<()> {
    let s = crate::score::score(&a.scene, &a.run, a.flip_check)?;
    if a.json {
        println!("{}", serde_json::to_string(&s).unwrap_or_default());
        return Ok(());
    }
    let f = |x: &crate::score::Stat| format!("mean {:7.3}  std {:7.3}", x.mean_deg, x.std_deg);
    println!(
        "pixels scored: {} (interior, >= {} px from the mask border: {})",
        s.pixels,
        crate::score::INTERIOR_PX,
        s.interior_pixels
    );
    println!(
        "failed outputs inside the mask: normals {} (scored {} deg), directions {} (scored {} deg)",
        s.failed_normals,
        crate::score::FAILED_NORMAL_DEG,
        s.failed_directions,
        crate::score::FAILED_DIRECTION_DEG
    );
    println!(
        "all pixels       normal error {}   direction error {}   (deg)",
        f(&s.normals),
        f(&s.directions)
    );
    println!(
        "interior pixels  normal error {}   direction error {}   (deg)",
        f(&s.interior_normals),
        f(&s.interior_directions)
    );
    if let Some(m) = &s.flipped_normals {
        println!("mirrored normals normal error {}   (diagnostic)", f(m));
    }
    Ok(())
}
