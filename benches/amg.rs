//! Benchmark of SA-AMG preconditioned CG on the harmonic baseline system of
//! benches/harmonic.rs: a 900x800 full mask, two decoupled 5-point Laplacians plus a stroke
//! diagonal at ~5% of the pixels (1.44M unknowns). Medians of the AMG setup, the AMG-PCG
//! solve to relative residual 1e-8 from zero, both together, and the whole harmonic stage
//! with `LinearMethod::AmgPcg`. One reported run first prints the hierarchy, the setup
//! phases and the iteration counts of AMG-PCG and Jacobi-PCG.
//!
//!     cargo bench --bench amg
//!
//! `AMG_BENCH_QUICK=N` skips criterion and prints the minimum over N runs of setup and
//! solve (wall and CPU seconds) with the setup phases: a quick check while tuning.

use bendfield::assembler::Assembler;
use bendfield::domain::{Mask, PixelGraph};
use bendfield::model::Model;
use bendfield::pipeline::{harmonic_vector_field, HarmonicParams};
use bendfield::solvers::{Amg, AmgParams, LinearMethod, Pcg};
use bendfield::terms::{vector_strokes::StrokeConstraint, Harmonic, VectorStrokes};
use bendfield::variables::Variables;
use criterion::{criterion_group, criterion_main, Criterion};
use std::time::{Duration, Instant};

const W: usize = 900;
const H: usize = 800;
const STROKE_SPACING: u32 = 40;
const TOL: f64 = 1e-8;
const MAX_ITERS: usize = 10_000;

/// The scene of benches/harmonic.rs.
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

/// User + system CPU time of this process (Linux /proc; 0 elsewhere).
fn cpu_seconds() -> f64 {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let fields: Vec<&str> = stat
        .rsplit(')')
        .next()
        .unwrap_or("")
        .split_whitespace()
        .collect();
    let ticks = |k: usize| {
        fields
            .get(k)
            .and_then(|v| v.parse::<f64>().ok())
            .unwrap_or(0.0)
    };
    (ticks(11) + ticks(12)) / 100.0
}

/// Minimum wall time and mean CPU time over `reps` runs of setup and of solve, plus the
/// minimum of every setup phase.
fn quick(
    reps: usize,
    pattern: &bendfield::sparse::Pattern,
    values: &[f64],
    rhs: &[f64],
    pcg: &Pcg,
) {
    let params = AmgParams::default();
    let (mut setup, mut solve, mut cpu_setup, mut cpu_solve) =
        (f64::INFINITY, f64::INFINITY, 0.0, 0.0);
    let mut phases: Vec<(String, f64)> = Vec::new();
    for _ in 0..reps {
        let (t, c) = (Instant::now(), cpu_seconds());
        let mut amg = Amg::new(pattern, values, &params).unwrap();
        setup = setup.min(t.elapsed().as_secs_f64());
        cpu_setup += cpu_seconds() - c;
        for (k, (name, s)) in amg.stats().phase_seconds.iter().enumerate() {
            if phases.len() <= k {
                phases.push((name.clone(), f64::INFINITY));
            }
            phases[k].1 = phases[k].1.min(*s);
        }
        let mut x = vec![0.0; rhs.len()];
        let (t, c) = (Instant::now(), cpu_seconds());
        amg.solve(pcg, pattern, values, rhs, &mut x);
        solve = solve.min(t.elapsed().as_secs_f64());
        cpu_solve += cpu_seconds() - c;
    }
    let r = reps as f64;
    eprintln!(
        "quick ({reps} runs): setup {setup:.3} s wall, {:.3} s cpu; solve {solve:.3} s wall, {:.3} s cpu",
        cpu_setup / r,
        cpu_solve / r
    );
    let phases: Vec<String> = phases
        .iter()
        .map(|(n, t)| format!("{n} {:.1}", t * 1e3))
        .collect();
    eprintln!("setup phases (min ms): {}", phases.join(", "));
}

fn bench(c: &mut Criterion) {
    faer::set_global_parallelism(faer::Par::Seq);
    let (graph, constraints) = scene();
    let m = model(&graph, &constraints);
    let mut asm = Assembler::new(&m);
    asm.assemble(&m, &m.vars.values.clone());
    let (pattern, values) = (asm.pattern(), asm.matrix());
    let rhs: Vec<f64> = asm.gradient().iter().map(|v| -v).collect();
    let pcg = Pcg {
        tol: TOL,
        max_iters: MAX_ITERS,
    };
    let params = AmgParams::default();
    if let Some(reps) = std::env::var("AMG_BENCH_QUICK")
        .ok()
        .and_then(|v| v.parse().ok())
    {
        return quick(reps, pattern, values, &rhs, &pcg);
    }

    // One reported run: the hierarchy, iterations, and the Jacobi-PCG baseline.
    let mut amg = Amg::new(pattern, values, &params).unwrap();
    let mut x = vec![0.0; rhs.len()];
    let t = Instant::now();
    let report = amg.solve(&pcg, pattern, values, &rhs, &mut x);
    let solve_s = t.elapsed().as_secs_f64();
    eprintln!(
        "amg bench: {} unknowns, {} nonzeros; {:?}",
        pattern.n,
        pattern.nnz(),
        amg.stats()
    );
    eprintln!(
        "amg-pcg: setup {:.3} s, solve {solve_s:.3} s, {report:?}",
        amg.stats().setup_seconds
    );
    let mut xj = vec![0.0; rhs.len()];
    let t = Instant::now();
    let jacobi = pcg.solve(pattern, values, &rhs, &mut xj);
    eprintln!("jacobi-pcg: {:.3} s, {jacobi:?}", t.elapsed().as_secs_f64());

    let mut g = c.benchmark_group("amg_900x800");
    g.sample_size(10)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(10));
    g.bench_function("setup", |b| {
        b.iter(|| Amg::new(pattern, values, &params).unwrap())
    });
    g.bench_function("pcg_solve", |b| {
        b.iter(|| {
            let mut x = vec![0.0; rhs.len()];
            amg.solve(&pcg, pattern, values, &rhs, &mut x)
        })
    });
    g.bench_function("setup_and_solve", |b| {
        b.iter(|| {
            let mut amg = Amg::new(pattern, values, &params).unwrap();
            let mut x = vec![0.0; rhs.len()];
            amg.solve(&pcg, pattern, values, &rhs, &mut x)
        })
    });
    let stage = HarmonicParams {
        linear: LinearMethod::AmgPcg {
            tol: TOL,
            max_iters: MAX_ITERS,
        },
        ..Default::default()
    };
    g.bench_function("harmonic_stage_total", |b| {
        b.iter(|| harmonic_vector_field(&graph, &constraints, &stage).unwrap())
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
