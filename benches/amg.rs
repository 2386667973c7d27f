//! Benchmark of the SA-AMG preconditioned CG on the harmonic baseline system of
//! benches/harmonic.rs: a 900x800 full mask, two decoupled 5-point Laplacians plus a
//! stroke diagonal at ~5% of the pixels (1.44M unknowns). Medians of the AMG setup, the
//! AMG-PCG solve to relative residual 1e-8 from zero, and both together; the iteration
//! counts of AMG-PCG and Jacobi-PCG are printed once.
//!
//!     cargo bench --bench amg

use bendfield::assembler::Assembler;
use bendfield::domain::{Mask, PixelGraph};
use bendfield::model::Model;
use bendfield::solvers::{Amg, AmgParams, Pcg, Preconditioner};
use bendfield::terms::{vector_strokes::StrokeConstraint, Harmonic, VectorStrokes};
use bendfield::variables::Variables;
use criterion::{criterion_group, criterion_main, Criterion};
use std::time::{Duration, Instant};

const W: usize = 900;
const H: usize = 800;
const STROKE_SPACING: u32 = 40;
const TOL: f64 = 1e-8;
const MAX_ITERS: usize = 10_000;

/// The model of benches/harmonic.rs.
fn model() -> Model {
    let graph = PixelGraph::new(&Mask::full(W, H));
    let constraints: Vec<StrokeConstraint> = (0..graph.n_nodes() as u32)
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
    let mut vars = Variables::new(graph.n_nodes());
    let u = vars.add_block("u", 2);
    let mut m = Model::new(vars);
    m.add_term(1.0, Harmonic::new(&graph, u));
    m.add_term(1.0, VectorStrokes::new(u, &constraints));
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

fn bench(c: &mut Criterion) {
    faer::set_global_parallelism(faer::Par::Seq);
    let m = model();
    let mut asm = Assembler::new(&m);
    let x0 = m.vars.values.clone();
    asm.assemble(&m, &x0);
    let (pattern, values) = (asm.pattern(), asm.matrix());
    let rhs: Vec<f64> = asm.gradient().iter().map(|v| -v).collect();
    let max_iters = std::env::var("AMG_MAX_ITERS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(MAX_ITERS);
    let pcg = Pcg {
        tol: TOL,
        max_iters,
    };
    let mut params = AmgParams::default();
    if let Some(k) = std::env::var("AMG_POWER_ITERS")
        .ok()
        .and_then(|v| v.parse().ok())
    {
        params.power_iterations = k;
    }
    if let Some(k) = std::env::var("AMG_SMOOTHER_DAMPING")
        .ok()
        .and_then(|v| v.parse().ok())
    {
        params.smoother_damping = k;
    }
    if let Some(k) = std::env::var("AMG_P_DAMPING")
        .ok()
        .and_then(|v| v.parse().ok())
    {
        params.prolongator_damping = k;
    }

    // One reported run: hierarchy, iterations, and the Jacobi-PCG baseline.
    let t = Instant::now();
    let mut amg = Amg::new(pattern, values, &params).unwrap();
    let setup_s = t.elapsed().as_secs_f64();
    let mut x = vec![0.0; rhs.len()];
    let t = Instant::now();
    let report = amg.solve(&pcg, pattern, values, &rhs, &mut x);
    let solve_s = t.elapsed().as_secs_f64();
    eprintln!(
        "amg bench: {} unknowns, {} nonzeros; hierarchy {:?}",
        pattern.n,
        pattern.nnz(),
        amg.stats()
    );
    eprintln!("amg-pcg: setup {setup_s:.3} s, solve {solve_s:.3} s, {report:?}");
    if std::env::var_os("AMG_BENCH_SKIP_JACOBI").is_none() {
        let mut xj = vec![0.0; rhs.len()];
        let t = Instant::now();
        let jr = pcg.solve(pattern, values, &rhs, &mut xj);
        eprintln!("jacobi-pcg: {:.3} s, {jr:?}", t.elapsed().as_secs_f64());
    }

    if let Some(reps) = std::env::var("AMG_BENCH_QUICK")
        .ok()
        .and_then(|v| v.parse::<usize>().ok())
    {
        // Development aid: minimum over `reps` runs of setup and solve, no criterion.
        let (mut best_setup, mut best_solve, mut cpu_setup, mut cpu_solve) =
            (f64::INFINITY, f64::INFINITY, 0.0, 0.0);
        let mut phases: Vec<(String, f64)> = Vec::new();
        for _ in 0..reps {
            let (t, c) = (Instant::now(), cpu_seconds());
            amg = Amg::new(pattern, values, &params).unwrap();
            best_setup = best_setup.min(t.elapsed().as_secs_f64());
            cpu_setup += cpu_seconds() - c;
            for (k, (name, t)) in amg.stats().phase_seconds.iter().enumerate() {
                if phases.len() <= k {
                    phases.push((name.clone(), f64::INFINITY));
                }
                phases[k].1 = phases[k].1.min(*t);
            }
            if std::env::var_os("AMG_BENCH_SETUP_ONLY").is_some() {
                continue;
            }
            let mut x = vec![0.0; rhs.len()];
            let (t, c) = (Instant::now(), cpu_seconds());
            amg.solve(&pcg, pattern, values, &rhs, &mut x);
            best_solve = best_solve.min(t.elapsed().as_secs_f64());
            cpu_solve += cpu_seconds() - c;
        }
        let r = reps as f64;
        eprintln!(
            "quick ({reps} runs): setup min {best_setup:.3} s wall, {:.3} s cpu; solve min {best_solve:.3} s wall, {:.3} s cpu",
            cpu_setup / r,
            cpu_solve / r
        );
        if std::env::var_os("AMG_PROFILE").is_some() {
            let n = rhs.len();
            let (mut z, mut y) = (vec![0.0; n], vec![0.0; n]);
            let t = Instant::now();
            for _ in 0..10 {
                amg.apply(&rhs, &mut z);
            }
            let vcycle = t.elapsed().as_secs_f64() * 100.0;
            let t = Instant::now();
            for _ in 0..10 {
                pattern.spmv(values, &z, &mut y);
            }
            let spmv = t.elapsed().as_secs_f64() * 100.0;
            let t = Instant::now();
            for _ in 0..10 {
                std::hint::black_box(bendfield::reduce::dot(&z, &y));
            }
            let dot = t.elapsed().as_secs_f64() * 100.0;
            eprintln!("per call (ms): v-cycle {vcycle:.2}, pattern spmv {spmv:.2}, dot {dot:.2}");
            amg.debug_profile();
        }
        let phases: Vec<String> = phases
            .iter()
            .map(|(n, t)| format!("{n} {:.1}", t * 1e3))
            .collect();
        eprintln!("setup phases (min ms): {}", phases.join(", "));
        return;
    }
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
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
