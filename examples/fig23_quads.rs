//! Fig. 23's comparison, measured (docs/quads.md): the skewed cube of `bendfield synth
//! --kind skewed_cube` is run through the pipeline and meshed twice with `bendfield quads`,
//! with the run's own (non-orthogonal) cross and with its orthogonal counterpart. Writes
//! docs/images/fig23_quads.png (orthogonal left, non-orthogonal right, 2x) and prints the
//! figures as a Markdown table; each further argument is a run folder measured the same
//! way (its rows are added to the table).
//!
//! Run: `cargo run --release --example fig23_quads -- [RUN_DIR ...]`.

use bendfield::cli::run_from;
use bendfield::io::png::{read_rgb, to_u8, write_rgb8};
use bendfield::spec::Registry;
use std::path::{Path, PathBuf};

/// Image size of the cube scene, pixels.
const CUBE_SIZE: &str = "240x240";
/// Zoom of the picture pair.
const ZOOM: usize = 2;
/// White gap between the two panels, pixels (before the zoom).
const GAP: usize = 8;

fn bendfield(args: &[&str]) -> bendfield::Result<()> {
    let all = std::iter::once("bendfield").chain(args.iter().copied());
    run_from(all, &Registry::builtin())
}

fn s(p: &Path) -> String {
    p.display().to_string()
}

/// One table row from a quads.json.
fn row(name: &str, dir: &Path) -> bendfield::Result<String> {
    let r: serde_json::Value = bendfield::io::json::read_json(&dir.join("quads.json"))?;
    let f = |p: &str| r.pointer(p).and_then(|v| v.as_f64());
    let pair = |p: &str| match (f(&format!("{p}/mean_deg")), f(&format!("{p}/p90_deg"))) {
        (Some(m), Some(q)) => format!("{m:.2} / {q:.2}"),
        _ => "-".into(),
    };
    Ok(format!(
        "| {name} | {} | {} | {:.1} | {} | {} | {} | {} |",
        r["cross"].as_str().unwrap_or("?"),
        r["quads"]["quads"],
        f("/skew_vs_field/corner_acute_mean_deg").unwrap_or(f64::NAN),
        pair("/flowlines/turning"),
        pair("/skew_vs_field/error"),
        pair("/skew_vs_truth/error"),
        pair("/edge_vs_truth"),
    ))
}

/// Meshes `run` both ways into `work`; returns the two output folders (orthogonal first).
fn mesh_both(run: &Path, work: &Path, truth: Option<&Path>) -> bendfield::Result<[PathBuf; 2]> {
    let name = run
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_default();
    let dirs = [
        work.join(format!("{name}-orthogonal")),
        work.join(format!("{name}-nonorthogonal")),
    ];
    for (k, d) in dirs.iter().enumerate() {
        let (run_s, d_s) = (s(run), s(d));
        let mut args = vec!["--quiet", "quads", &run_s, "--out", &d_s, "--force"];
        if k == 0 {
            args.push("--orthogonal");
        }
        let t = truth.map(s);
        if let Some(t) = &t {
            args.extend(["--truth", t]);
        }
        bendfield(&args)?;
    }
    Ok(dirs)
}

fn main() -> bendfield::Result<()> {
    let work = std::env::temp_dir().join(format!("bendfield-fig23-{}", std::process::id()));
    let (scene, run) = (work.join("cube-scene"), work.join("cube-run"));
    bendfield(&[
        "--quiet",
        "synth",
        "--kind",
        "skewed_cube",
        "--size",
        CUBE_SIZE,
        "--out",
        &s(&scene),
    ])?;
    bendfield(&[
        "--quiet",
        "run",
        "--sketch",
        &s(&scene.join("sketch.png")),
        "--mask",
        &s(&scene.join("mask.png")),
        "--hints",
        &s(&scene.join("hints.json")),
        "--preset",
        "clean",
        "--out",
        &s(&run),
    ])?;
    let cube = mesh_both(&run, &work, Some(&scene))?;
    // The picture pair, zoomed.
    let panels = [
        read_rgb(&cube[0].join("quads.png"))?,
        read_rgb(&cube[1].join("quads.png"))?,
    ];
    let (w, h) = (panels[0].width, panels[0].height);
    let (pw, ph) = ((2 * w + GAP) * ZOOM, h * ZOOM);
    let mut rgb = vec![255u8; 3 * pw * ph];
    for (k, p) in panels.iter().enumerate() {
        for y in 0..ph {
            for x in 0..w * ZOOM {
                let c = p.data[(y / ZOOM) * w + x / ZOOM];
                let q = 3 * (y * pw + k * (w + GAP) * ZOOM + x);
                for i in 0..3 {
                    rgb[q + i] = to_u8(c[i]);
                }
            }
        }
    }
    let images = Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/images");
    bendfield::io::ensure_output_dir(&images)?;
    write_rgb8(&images.join("fig23_quads.png"), pw, ph, &rgb)?;
    println!("| input | cross | quads | mean acute corner (deg) | flowline turning mean / p90 (deg) | skew vs field mean / p90 | skew vs truth mean / p90 | edge vs truth mean / p90 |");
    println!("|---|---|---|---|---|---|---|---|");
    for d in &cube {
        println!("{}", row("skewed cube 240x240", d)?);
    }
    for extra in std::env::args().skip(1) {
        let extra = PathBuf::from(extra);
        for d in mesh_both(&extra, &work, None)? {
            println!("{}", row(&s(&extra), &d)?);
        }
    }
    let _ = std::fs::remove_dir_all(&work);
    eprintln!("wrote {}", images.join("fig23_quads.png").display());
    Ok(())
}
