//! Fig. 14 on the ground-truth scenes: `energies/harmonic.toml` (harmonic smoothness
//! throughout) against the default `energies/bendfield.toml`, on the synthetic cylinder
//! and wave, with the exact stroke angles (`--theta`) and with estimated ones, clean
//! preset, the scenes' own hints. Prints mean / median normal and direction errors (deg).
//!
//!     cargo run --release --example fig14_harmonic [-- SIZE]   (default 200)

use bendfield::pipeline::gt_error::gt_errors;
use bendfield::pipeline::run::{self, Preset, RunInputs};
use bendfield::pipeline::RunRecord;
use bendfield::spec::{self, Registry};
use bendfield::synth::{generate, SceneKind, SceneParams};

fn main() -> bendfield::Result<()> {
    let size: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(200);
    let registry = Registry::builtin();
    let root = std::env::temp_dir().join("bendfield-fig14");
    println!("| scene | constraints | spec | normals mean / median (deg) | directions mean / median (deg) | seconds |");
    println!("|---|---|---|---|---|---|");
    for kind in [SceneKind::Cylinder, SceneKind::Wave] {
        let scene = generate(&SceneParams::new(kind, size, size))?;
        for given in [true, false] {
            for name in ["bendfield", "harmonic"] {
                let doc = spec::load_builtin(name, &registry)?;
                let params = spec::run_params(&doc, Preset::Clean, &registry)?;
                let inputs = RunInputs {
                    sketch: bendfield::sketch::rgb_image_from_bytes(
                        scene.width,
                        scene.height,
                        &scene.sketch_rgb,
                    )?,
                    mask: scene.mask.clone(),
                    discontinuities: None,
                    theta: given.then(|| scene.theta.clone()),
                    hints: scene
                        .hints
                        .iter()
                        .map(|h| bendfield::pipeline::inputs::Hint {
                            pixel: [h.pixel[0] as i64, h.pixel[1] as i64],
                            lean: h.lean,
                        })
                        .collect(),
                };
                let out = root.join(format!("{}_{size}_{given}_{name}", kind.name()));
                bendfield::io::ensure_output_dir(&out)?;
                let t = std::time::Instant::now();
                run::run(&inputs, &params, &out, RunRecord::new("fig14"))?;
                let e = gt_errors(&scene, &out)?;
                println!(
                    "| {} {size} px | {} | {name} | {:.2} / {:.2} | {:.2} / {:.2} | {:.1} |",
                    kind.name(),
                    if given { "exact theta" } else { "estimated" },
                    e.normal_mean_deg,
                    e.normal_median_deg,
                    e.direction_mean_deg,
                    e.direction_median_deg,
                    t.elapsed().as_secs_f64()
                );
            }
        }
    }
    Ok(())
}
