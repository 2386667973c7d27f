//! Quad meshes drawn over the faded sketch (Fig. 23): edges of constant t (flowlines along
//! u) in blue, edges of constant s (along v) in red, singularities as black dots.

use crate::domain::PixelGraph;
use crate::io::obj::ObjMesh;

/// How much of the sketch's darkness is kept under the quads (0: none, 1: all).
pub const SKETCH_FADE: f32 = 0.3;
/// Colour of edges of constant t (along u) and of constant s (along v).
pub const CONSTANT_T_RGB: [u8; 3] = [30, 70, 190];
pub const CONSTANT_S_RGB: [u8; 3] = [200, 40, 40];
/// Radius of a singularity mark, pixels.
pub const SINGULARITY_RADIUS_PX: f64 = 2.5;

/// The picture, RGB8 rows from the top. `background` is the sketch (RGB in [0, 1], `None`
/// for white), `vertex_st` gives each vertex's (chart, s, t), `singularities` are pixel
/// positions [col, row].
pub fn quads_picture(
    graph: &PixelGraph,
    background: Option<&[[f32; 3]]>,
    mesh: &ObjMesh,
    vertex_st: &[(u32, i64, i64)],
    singularities: &[[f64; 2]],
) -> Vec<u8> {
    let (w, h) = (graph.width, graph.height);
    let mut rgb = vec![255u8; 3 * w * h];
    if let Some(bg) = background.filter(|b| b.len() == w * h) {
        for (k, c) in bg.iter().enumerate() {
            for i in 0..3 {
                let v = 1.0 - SKETCH_FADE * (1.0 - c[i].clamp(0.0, 1.0));
                rgb[3 * k + i] = crate::io::png::to_u8(v);
            }
        }
    }
    // Field frame (x right, y up) to pixel [col, row]: invert the lattice.
    let [a, c] = graph.lattice.a1;
    let [b, d] = graph.lattice.a2;
    let det = a * d - b * c;
    let to_px = |p: [f64; 3]| {
        let i = (d * p[0] - b * p[1]) / det;
        let j = (-c * p[0] + a * p[1]) / det;
        [i, (h - 1) as f64 - j]
    };
    let put = |x: f64, y: f64, color: [u8; 3], rgb: &mut Vec<u8>| {
        let (xi, yi) = (x.round(), y.round());
        if xi >= 0.0 && yi >= 0.0 && (xi as usize) < w && (yi as usize) < h {
            let p = 3 * (yi as usize * w + xi as usize);
            rgb[p..p + 3].copy_from_slice(&color);
        }
    };
    for f in &mesh.faces {
        for k in 0..f.len() {
            let (i, j) = (f[k] as usize, f[(k + 1) % f.len()] as usize);
            let color = if vertex_st[i].2 == vertex_st[j].2 {
                CONSTANT_T_RGB
            } else {
                CONSTANT_S_RGB
            };
            let (p, q) = (to_px(mesh.vertices[i]), to_px(mesh.vertices[j]));
            let steps = (2.0 * (q[0] - p[0]).hypot(q[1] - p[1])).ceil().max(1.0) as usize;
            for s in 0..=steps {
                let t = s as f64 / steps as f64;
                put(
                    p[0] + t * (q[0] - p[0]),
                    p[1] + t * (q[1] - p[1]),
                    color,
                    &mut rgb,
                );
            }
        }
    }
    let r = SINGULARITY_RADIUS_PX;
    for s in singularities {
        let n = r.ceil() as i64;
        for dy in -n..=n {
            for dx in -n..=n {
                if ((dx * dx + dy * dy) as f64) <= r * r {
                    put(s[0] + dx as f64, s[1] + dy as f64, [0, 0, 0], &mut rgb);
                }
            }
        }
    }
    rgb
}
