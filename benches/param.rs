//! Benchmark of the applications of Sec. 8 on a 900x773 synthetic cylinder (the size of the
//! paper's vacuum-cleaner sketch): the texture parametrization (E_param, default sparse
//! Cholesky, and AMG-PCG) from the ground-truth cross, and the height-field integration of the
//! ground-truth normals. Whole-call medians (pattern, fill, solve, fill-in of thin parts).
//!
//!     cargo bench --bench param

use bendfield::domain::PixelGraph;
use bendfield::height::{integrate_normals, HeightParams};
use bendfield::param::{parametrize, ParamParams};
use bendfield::solvers::LinearMethod;
use bendfield::synth::{generate, SceneKind, SceneParams};
use criterion::{criterion_group, criterion_main, Criterion};
use std::time::Duration;

const W: usize = 900;
const H: usize = 773;

fn bench(c: &mut Criterion) {
    faer::set_global_parallelism(faer::Par::Seq);
    let s = generate(&SceneParams::new(SceneKind::Cylinder, W, H)).expect("scene");
    let graph = PixelGraph::new(&s.mask);
    let at = |w: &[[f64; 3]]| -> Vec<[f64; 3]> {
        graph
            .pixels()
            .iter()
            .map(|&[c, r]| w[r as usize * W + c as usize])
            .collect()
    };
    let flat2 = |w: &[[f64; 3]]| -> Vec<f64> { at(w).iter().flat_map(|a| [a[0], a[1]]).collect() };
    let (u, v) = (flat2(&s.u3), flat2(&s.v3));
    let normals = at(&s.normals);
    eprintln!("param bench: {W}x{H} cylinder, {} nodes", graph.n_nodes());
    let mut g = c.benchmark_group("param");
    g.sample_size(10).measurement_time(Duration::from_secs(20));
    g.bench_function("parametrize_cholesky", |b| {
        b.iter(|| parametrize(&graph, &u, &v, &ParamParams::default()).unwrap())
    });
    let amg = ParamParams {
        linear: LinearMethod::AmgPcg {
            tol: bendfield::param::PARAM_PCG_TOL,
            max_iters: 2000,
        },
        ..Default::default()
    };
    g.bench_function("parametrize_amg_pcg", |b| {
        b.iter(|| parametrize(&graph, &u, &v, &amg).unwrap())
    });
    g.bench_function("height_amg_pcg", |b| {
        b.iter(|| integrate_normals(&graph, &normals, &HeightParams::default()).unwrap())
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
