//! Benchmark of the applications (issue 6) on a real layer: parametrization (E_param) and
//! quad extraction, medians of repeated runs.
//!
//! `cargo run --release --example bench_applications -- MASK.png FIELD3D.npy [REPEAT]`
//! where FIELD3D.npy is the `field3d.npy` of a `bendfield run` on that layer (any last stage
//! from bend2d on). The edges' transition functions are recovered as the quarter turn that
//! best matches neighbouring crosses, as the cross-field stage would have set them.

use bendfield::cross::transition::{into_chart_of, permute};
use bendfield::domain::{PixelGraph, Transition};
use bendfield::param::{extract_quads, foreshortened_uv, parametrize};
use std::path::Path;
use std::time::Instant;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() -> bendfield::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    if args.len() < 3 {
        eprintln!("usage: bench_applications MASK.png FIELD3D.npy [REPEAT]");
        std::process::exit(2);
    }
    let mask = bendfield::pipeline::inputs::load_mask(Path::new(&args[1]))?;
    let field = bendfield::io::npy::read_f32(Path::new(&args[2]))?;
    let repeat: usize = args.get(3).and_then(|r| r.parse().ok()).unwrap_or(5);
    let w = mask.width;
    let finite = |p: usize| field.data[6 * p..6 * p + 6].iter().all(|x| x.is_finite());
    let keep: Vec<bool> = (0..w * mask.height).map(|p| !finite(p)).collect();
    let mut graph = PixelGraph::build(&mask, Some(&keep), Default::default());
    let n = graph.n_nodes();
    let cross = |k: u32| {
        let [c, r] = graph.pixel(k);
        let p = 6 * (r as usize * w + c as usize);
        let f = |i: usize| field.data[p + i] as f64;
        ([f(0), f(1), f(2)], [f(3), f(4), f(5)])
    };
    let (mut uu, mut vv) = (Vec::with_capacity(n), Vec::with_capacity(n));
    for k in 0..n as u32 {
        let (a, b) = cross(k);
        uu.push(a);
        vv.push(b);
    }
    let mut transitions = Vec::with_capacity(graph.n_edges());
    for &[i, j] in graph.edges() {
        let (ui, vi) = (uu[i as usize], vv[i as usize]);
        let (uj, vj) = (uu[j as usize], vv[j as usize]);
        let p = (0..4)
            .min_by(|&a, &b| {
                let err = |p: i32| {
                    let (x, y) = permute(into_chart_of(true, p), uj, vj);
                    (0..3)
                        .map(|c| (x[c] - ui[c]).powi(2) + (y[c] - vi[c]).powi(2))
                        .sum::<f64>()
                };
                err(a).total_cmp(&err(b))
            })
            .unwrap_or(0);
        transitions.push(p);
    }
    for (e, p) in transitions.into_iter().enumerate() {
        graph.set_transition(e as u32, Transition { p, fixed: true });
    }
    let (u, v) = foreshortened_uv(&uu, &vv);
    let (mut t_param, mut t_quads) = (Vec::new(), Vec::new());
    let mut quads = 0;
    for _ in 0..repeat.max(1) {
        let t = Instant::now();
        let param = parametrize(&graph, &u, &v, &Default::default())?;
        t_param.push(t.elapsed().as_secs_f64());
        let t = Instant::now();
        let mesh = extract_quads(&graph, &param, &u, &v)?;
        t_quads.push(t.elapsed().as_secs_f64());
        quads = mesh.report.quads;
    }
    println!(
        "{n} nodes, {quads} quads; medians of {}: parametrize {:.3} s, extract_quads {:.3} s",
        t_param.len(),
        median(t_param),
        median(t_quads)
    );
    Ok(())
}
