//! Non-orthogonal quad meshing on a skewed face (the paper's Fig. 23): a parallelogram
//! domain (a full pixel mask on a skewed lattice, a1 = (1, 0), a2 at 60 degrees) is
//! parametrized (E_param, Sec. 8) twice, once with the non-orthogonal cross along the
//! parallelogram's sides and once with its closest orthogonal cross (beta = 0, the same
//! alpha), and quads are extracted from the integer iso-lines of each. The non-orthogonal
//! quads follow the sides (corner angles 60/120 degrees, edges parallel to the outline);
//! the orthogonal ones are squares that cut across them at 15 degrees.
//!
//! Run: `cargo run --release --example skewed_quads -- OUTDIR`. Writes
//! quads_orthogonal.obj, quads_nonorthogonal.obj, their reports (.json) and quads.png
//! (orthogonal left, non-orthogonal right).

use bendfield::cross::Cross;
use bendfield::domain::{Lattice, Mask, PixelGraph};
use bendfield::io::{ensure_output_dir, json::write_json, obj::write_obj, png::write_rgb8};
use bendfield::param::{extract_quads, parametrize, quad_edge_alignment, ParamParams, QuadMesh};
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
    u: [f64; 2],
    v: [f64; 2],
    cell_px: f64,
    quads: &'a bendfield::param::QuadReport,
    /// Angle between quad edges and the parallelogram's sides (a1 for edges of constant t,
    /// a2 for edges of constant s), degrees.
    edge_side_angle_mean_deg: f64,
    edge_side_angle_max_deg: f64,
    param_seconds: f64,
}

fn constant(n: usize, w: [f64; 2]) -> Vec<f64> {
    (0..n).flat_map(|_| w).collect()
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
    let graph = PixelGraph::build(&Mask::full(WIDTH, HEIGHT), None, lattice);
    let n = graph.n_nodes();
    // The cross along the sides, phi0 = 0 and phi1 = SKEW: alpha + beta = phi0 and
    // alpha - beta + pi/2 = phi1 (Sec. 6); its orthogonal neighbour has beta = 0.
    let alpha = 0.5 * (skew - std::f64::consts::FRAC_PI_2);
    let orthogonal = Cross { alpha, beta: 0.0 }.vectors();
    let crosses = [
        ("orthogonal", orthogonal[0], orthogonal[1]),
        ("nonorthogonal", a1, a2),
    ];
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
    let (side_u, side_v) = (constant(n, a1), constant(n, a2));
    for (panel, &(name, u0, v0)) in crosses.iter().enumerate() {
        let (u, v) = (constant(n, u0), constant(n, v0));
        let params = ParamParams {
            cell_px: CELL_PX,
            ..Default::default()
        };
        let p = parametrize(&graph, &u, &v, &params)?;
        let QuadMesh {
            mesh,
            vertex_st,
            report,
        } = extract_quads(&graph, &p, &u, &v)?;
        let (side_mean, side_max) =
            quad_edge_alignment(&graph, &mesh, &vertex_st, &p, &side_u, &side_v);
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
            u: u0,
            v: v0,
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
