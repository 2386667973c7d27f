//! Non-orthogonal quad meshing on a skewed face (the paper's Fig. 23): a parallelogram
//! domain (a full pixel mask on a skewed lattice, a1 = (1, 0), a2 at 60 degrees) with
//! boundary-aligned constraints (the border rows along a1, the border columns along a2).
//! The cross field is solved by the greedy mixed-integer stage (Eq. 5) with the harmonic
//! parameters of two built-in specs: `energies/bendfield.toml` (w_beta = 1e-6, the
//! non-orthogonal default) and `energies/quadmesh.toml` (w_beta favouring orthogonal crosses
//! away from the constraints, Sec. 6). Each field is parametrized (E_param, Sec. 8) and quads
//! are extracted from the integer iso-lines; the reports give quad count, corner angles and
//! the angle between quad edges and the field / the parallelogram's sides.
//!
//! Run: `cargo run --release --example skewed_quads -- OUTDIR`. Writes
//! quads_orthogonal.obj, quads_nonorthogonal.obj, their reports (.json) and quads.png
//! (orthogonal left, non-orthogonal right).

use bendfield::domain::{Lattice, Mask, PixelGraph};
use bendfield::io::{ensure_output_dir, json::write_json, obj::write_obj, png::write_rgb8};
use bendfield::param::{extract_quads, parametrize, ParamParams, QuadMesh};
use serde::Serialize;
use std::path::PathBuf;

/// Angle between the parallelogram's sides, degrees.
const SKEW_DEG: f64 = 60.0;
/// Lattice cells along a1 and a2.
const WIDTH: usize = 160;
const HEIGHT: usize = 120;
/// Quad size: pixels per texture unit.
const CELL_PX: f64 = 12.0;
/// Picture pixels per lattice unit.
const ZOOM: f64 = 2.0;

#[derive(Serialize)]
struct Report<'a> {
    cross: &'a str,
    /// The built-in spec whose harmonic-stage parameters solved the field.
    spec: &'a str,
    w_beta: f64,
    cell_px: f64,
    quads: &'a bendfield::param::QuadReport,
    /// Angle between quad edges and the parallelogram's sides (a1 for edges of constant t,
    /// a2 for edges of constant s), degrees.
    edge_side_angle_mean_deg: f64,
    edge_side_angle_max_deg: f64,
    param_seconds: f64,
}

fn draw_line(rgb: &mut [u8], w: usize, h: usize, a: [f64; 2], b: [f64; 2], color: [u8; 3]) {
    let steps = (2.0 * ((b[0] - a[0]).hypot(b[1] - a[1]))).ceil().max(1.0) as usize;
    for k in 0..=steps {
        let t = k as f64 / steps as f64;
        let (x, y) = (a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]));
        let (xi, yi) = (x.round() as i64, y.round() as i64);
        if xi >= 0 && yi >= 0 && (xi as usize) < w && (yi as usize) < h {
            let p = 3 * (yi as usize * w + xi as usize);
            rgb[p..p + 3].copy_from_slice(&color);
        }
    }
}

/// The cross field of the parallelogram from boundary-aligned constraints, solved by the
/// greedy harmonic stage (Eq. 5) with the harmonic parameters of built-in spec `spec_name`.
/// Returns the graph (with the solved transitions), u, v and the spec's w_beta.
fn solved_field(
    lattice: Lattice,
    a2: [f64; 2],
    spec_name: &str,
) -> bendfield::Result<(PixelGraph, Vec<f64>, Vec<f64>, f64)> {
    let registry = bendfield::spec::registry::Registry::builtin();
    let doc = bendfield::spec::load_builtin(spec_name, &registry)?;
    let params =
        bendfield::spec::run_params(&doc, bendfield::pipeline::run::Preset::Default, &registry)?;
    let mut graph = PixelGraph::build(&Mask::full(WIDTH, HEIGHT), None, lattice);
    let constraints = bendfield::param::quads::boundary_aligned_constraints(&graph, [1.0, 0.0], a2);
    let field = bendfield::pipeline::cross_field::cross_field(
        &mut graph,
        &constraints,
        &params.cross_field.settings,
        &params.cross_field.model,
    )?;
    let w_beta = params
        .cross_field
        .model
        .find("beta")
        .map_or(0.0, |t| t.weight);
    Ok((graph, field.u, field.v, w_beta))
}

fn main() -> bendfield::Result<()> {
    let out = PathBuf::from(
        std::env::args()
            .nth(1)
            .unwrap_or_else(|| "skewed-quads".into()),
    );
    ensure_output_dir(&out)?;
    let skew = SKEW_DEG.to_radians();
    let (a1, a2) = ([1.0, 0.0], [skew.cos(), skew.sin()]);
    let lattice =
        Lattice::skewed(a1, a2).ok_or_else(|| bendfield::Error::input("degenerate lattice"))?;
    let crosses = [("orthogonal", "quadmesh"), ("nonorthogonal", "bendfield")];
    // Picture: both panels side by side, y up.
    let (max_x, max_y) = (
        (WIDTH - 1) as f64 + (HEIGHT - 1) as f64 * a2[0],
        (HEIGHT - 1) as f64 * a2[1],
    );
    let margin = 8.0;
    let panel_w = (max_x * ZOOM + 2.0 * margin).ceil() as usize;
    let pic_h = (max_y * ZOOM + 2.0 * margin).ceil() as usize;
    let pic_w = 2 * panel_w;
    let mut rgb = vec![255u8; 3 * pic_w * pic_h];
    let to_pic = |panel: usize, p: [f64; 2]| {
        [
            panel as f64 * panel_w as f64 + margin + p[0] * ZOOM,
            pic_h as f64 - margin - p[1] * ZOOM,
        ]
    };
    for (panel, &(name, spec_name)) in crosses.iter().enumerate() {
        let (graph, u, v, w_beta) = solved_field(lattice, a2, spec_name)?;
        let graph = &graph;
        let params = ParamParams {
            cell_px: CELL_PX,
            ..Default::default()
        };
        let p = parametrize(graph, &u, &v, &params)?;
        let QuadMesh {
            mesh,
            vertex_st: _,
            report,
        } = extract_quads(graph, &p, &u, &v)?;
        let (side_mean, side_max) =
            bendfield::param::quads::edge_alignment_to_directions(&mesh, &[a1, a2]);
        let obj = out.join(format!("quads_{name}.obj"));
        write_obj(
            &obj,
            &mesh,
            &[format!(
                "bendfield quads ({name} cross) on a {SKEW_DEG} degree parallelogram, x right, y up, pixels"
            )],
        )?;
        let r = Report {
            cross: name,
            spec: spec_name,
            w_beta,
            cell_px: CELL_PX,
            quads: &report,
            edge_side_angle_mean_deg: side_mean,
            edge_side_angle_max_deg: side_max,
            param_seconds: p.record.seconds.get("total").copied().unwrap_or(0.0),
        };
        write_json(&out.join(format!("quads_{name}.json")), &r)?;
        println!(
            "{name:>13}: {} quads, corner angles {:.1} +- {:.1} deg, edges vs field {:.2} deg, vs sides {:.2} deg",
            report.quads,
            report.corner_angle_mean_deg,
            report.corner_angle_std_deg,
            report.edge_field_angle_mean_deg,
            side_mean
        );
        // The domain in light gray, then the quad edges.
        let corners = [
            [0.0, 0.0],
            [(WIDTH - 1) as f64, 0.0],
            [max_x, max_y],
            [(HEIGHT - 1) as f64 * a2[0], max_y],
        ];
        for k in 0..4 {
            let (a, b) = (
                to_pic(panel, corners[k]),
                to_pic(panel, corners[(k + 1) % 4]),
            );
            draw_line(&mut rgb, pic_w, pic_h, a, b, [150, 150, 150]);
        }
        let color = if panel == 0 {
            [200, 40, 40]
        } else {
            [30, 60, 170]
        };
        for f in &mesh.faces {
            for k in 0..f.len() {
                let (a, b) = (
                    mesh.vertices[f[k] as usize],
                    mesh.vertices[f[(k + 1) % f.len()] as usize],
                );
                let (pa, pb) = (to_pic(panel, [a[0], a[1]]), to_pic(panel, [b[0], b[1]]));
                draw_line(&mut rgb, pic_w, pic_h, pa, pb, color);
            }
        }
    }
    write_rgb8(&out.join("quads.png"), pic_w, pic_h, &rgb)?;
    println!("wrote {}", out.display());
    Ok(())
}
