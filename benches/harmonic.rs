//! Benchmark of the harmonic vector baseline (foundation issue): a 900x800 full mask with
//! about 5% constrained pixels (every 40th row and column, a circular target field).
//! Medians of pattern build, numeric fill, AMG setup + PCG solve (the default), the sparse
//! Cholesky alternative (numeric refactorization + solve with the symbolic part reused),
//! and the whole stage.
//!
//!     cargo bench --bench harmonic

use bendfield::assembler::Assembler;
use bendfield::domain::{Mask, PixelGraph};
use bendfield::model::Model;
use bendfield::pipeline::{harmonic_vector_field, HarmonicParams};
use bendfield::solvers::{LinearMethod, LinearSolver};
use bendfield::terms::{vector_strokes::StrokeConstraint, Harmonic, VectorStrokes};
use bendfield::variables::Variables;
use criterion::{criterion_group, criterion_main, Criterion};
use std::time::Duration;

const W: usize = 900;
const H: usize = 800;
const STROKE_SPACING: u32 = 40;

fn scene() -> (PixelGraph, Vec<StrokeConstraint>) {
    let graph = PixelGraph::new(&Mask::full(W, H));
    let constraints = (0..graph.n_nodes() as u32)
        .filter_map(|n| {
            let [c, r] = graph.pixel(n);
            (c % STROKE_SPACING == 0 || r % STROKE_SPACING == 0).then(|| {
                let (x, y) = (c as f64 - W as f64 / 2.0, H as f64 / 2.0 - r as f64);
                StrokeConstraint {
                    node: n,
                    theta: y.atan2(x) + std::f64::consts::FRAC_PI_2,
                    weight: 1.0,
                }
            })
        })
        .collect();
    (graph, constraints)
}

fn model(graph: &PixelGraph, constraints: &[StrokeConstraint]) -> Model {
    let mut vars = Variables::new(graph.n_nodes());
    let u = vars.add_block("u", 2);
    let mut m = Model::new(vars);
    m.add_term(1.0, Harmonic::new(graph, u));
    m.add_term(1.0, VectorStrokes::new(u, constraints));
    m
}

fn bench(c: &mut Criterion) {
    faer::set_global_parallelism(faer::Par::Seq);
    let (graph, constraints) = scene();
    eprintln!(
        "harmonic bench: {}x{}, {} nodes, {} constrained ({:.1}%)",
        W,
        H,
        graph.n_nodes(),
        constraints.len(),
        100.0 * constraints.len() as f64 / graph.n_nodes() as f64
    );
    let mut g = c.benchmark_group("harmonic_900x800");
    g.sample_size(10)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(20));
    // The whole stage first, while nothing else holds memory.
    g.bench_function("total", |b| {
        b.iter(|| harmonic_vector_field(&graph, &constraints, &HarmonicParams::default()).unwrap())
    });
    let m = model(&graph, &constraints);
    g.bench_function("pattern_build", |b| b.iter(|| Assembler::new(&m)));
    let mut asm = Assembler::new(&m);
    let x = m.vars.values.clone();
    g.bench_function("numeric_fill", |b| {
        b.iter_batched(
            || Assembler::new(&m),
            |mut a| a.assemble(&m, &x),
            criterion::BatchSize::LargeInput,
        )
    });
    asm.assemble(&m, &x);
    let rhs: Vec<f64> = asm.gradient().iter().map(|v| -v).collect();
    // Setup (AMG hierarchy) + solve: a fresh solver each time, as a run does.
    g.bench_function("setup_solve", |b| {
        b.iter(|| {
            LinearSolver::new(HarmonicParams::default().linear)
                .solve(asm.pattern(), asm.matrix(), &rhs)
                .unwrap()
        })
    });
    let mut solver_chol = LinearSolver::new(LinearMethod::Cholesky);
    let (coords, class) = bendfield::pipeline::unknown_pixels(&graph, &m.vars, asm.free_vars());
    solver_chol.cholesky.set_coordinates(coords, class); // nested dissection, as in a run
    solver_chol
        .solve(asm.pattern(), asm.matrix(), &rhs)
        .unwrap(); // symbolic once
    g.bench_function("cholesky_refactor_solve", |b| {
        b.iter(|| {
            solver_chol
                .solve(asm.pattern(), asm.matrix(), &rhs)
                .unwrap()
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
