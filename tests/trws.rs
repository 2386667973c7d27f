//! TRW-S binary labeling (src/solvers/trws.rs) against exhaustive search.

use bendfield::solvers::trws::{brute_force, trws, BinaryMrf, Pairwise, TrwsParams, TrwsReport};
use std::time::{Duration, Instant};

/// Relative tolerance when comparing energies computed in different orders.
const ENERGY_EPS: f64 = 1e-9;
/// Random instances per (graph, cost) family.
const INSTANCES: u64 = 40;
/// Nodes in the random small graphs (brute force stays instant).
const SMALL_N: usize = 12;

/// Deterministic splitmix64 generator.
struct Rng(u64);

impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n as u64) as usize
    }
    fn coin(&mut self, p: f64) -> bool {
        self.unit() < p
    }
}

// ----- graphs -----------------------------------------------------------------------------

type Edges = Vec<(usize, usize)>;

/// A random permutation, so that node order does not follow the graph's structure.
fn permutation(rng: &mut Rng, n: usize) -> Vec<usize> {
    let mut p: Vec<usize> = (0..n).collect();
    for i in (1..n).rev() {
        p.swap(i, rng.below(i + 1));
    }
    p
}

fn relabel(edges: Edges, p: &[usize]) -> Edges {
    edges.into_iter().map(|(i, j)| (p[i], p[j])).collect()
}

/// Random tree (random parent among earlier nodes), nodes shuffled.
fn tree(rng: &mut Rng, n: usize) -> Edges {
    let edges = (1..n).map(|i| (rng.below(i), i)).collect();
    let p = permutation(rng, n);
    relabel(edges, &p)
}

/// Path through the nodes in index order.
fn chain(n: usize) -> Edges {
    (1..n).map(|i| (i - 1, i)).collect()
}

/// Cycle, nodes shuffled.
fn cycle(rng: &mut Rng, n: usize) -> Edges {
    let edges = (0..n).map(|i| (i, (i + 1) % n)).collect();
    let p = permutation(rng, n);
    relabel(edges, &p)
}

/// 4-connected w x h grid, row-major.
fn grid(w: usize, h: usize) -> Edges {
    let mut edges = Vec::new();
    for y in 0..h {
        for x in 0..w {
            let s = y * w + x;
            if x + 1 < w {
                edges.push((s, s + 1));
            }
            if y + 1 < h {
                edges.push((s, s + w));
            }
        }
    }
    edges
}

/// Erdos-Renyi graph with edge probability p.
fn random_graph(rng: &mut Rng, n: usize, p: f64) -> Edges {
    let mut edges = Vec::new();
    for i in 0..n {
        for j in i + 1..n {
            if rng.coin(p) {
                edges.push(if rng.coin(0.5) { (i, j) } else { (j, i) });
            }
        }
    }
    edges
}

// ----- costs ------------------------------------------------------------------------------

#[derive(Clone, Copy, Debug, PartialEq)]
enum Costs {
    /// Random tables with c00 + c11 <= c01 + c10.
    Submodular,
    /// The paper's |a - b| between candidates +-u_i, u_i >= 0 (submodular).
    Paper,
    /// The paper's costs with transition flips s_i s_j from a random gauge s: no frustrated
    /// cycle, so submodular after relabeling the nodes with s_i = -1.
    PaperGauge,
    /// The paper's costs with random transition flips (frustrated cycles possible).
    PaperFlips,
    /// Arbitrary random tables.
    Arbitrary,
}

/// c00 = a, c11 = b, c01 = d, c10 = a + b - d + c with c >= 0, so c00 + c11 <= c01 + c10.
fn submodular_table(rng: &mut Rng) -> Pairwise {
    let (a, b, c, d) = (rng.unit(), rng.unit(), rng.unit(), rng.unit());
    [[a, d], [a + b - d + c, b]]
}

fn paper_table(u_i: f64, u_j: f64, flip: bool) -> Pairwise {
    let value = |u: f64, l: usize| if l == 0 { u } else { -u };
    let sign = if flip { -1.0 } else { 1.0 };
    let mut t = [[0.0; 2]; 2];
    for (a, row) in t.iter_mut().enumerate() {
        for (b, c) in row.iter_mut().enumerate() {
            *c = (value(u_i, a) - sign * value(u_j, b)).abs();
        }
    }
    t
}

fn is_submodular(t: &Pairwise) -> bool {
    t[0][0] + t[1][1] <= t[0][1] + t[1][0] + 1e-12
}

/// A field on `edges` with costs of `kind`; random unaries with probability `p_unary`.
fn build(rng: &mut Rng, n: usize, edges: &Edges, kind: Costs, p_unary: f64) -> BinaryMrf {
    let mut mrf = BinaryMrf::new(n);
    let u: Vec<f64> = (0..n).map(|_| rng.unit()).collect();
    let gauge: Vec<bool> = (0..n).map(|_| rng.coin(0.5)).collect();
    for s in 0..n {
        if rng.coin(p_unary) {
            mrf.set_unary(s, [rng.unit(), rng.unit()]);
        }
    }
    for &(i, j) in edges {
        let t = match kind {
            Costs::Submodular => submodular_table(rng),
            Costs::Paper => paper_table(u[i], u[j], false),
            Costs::PaperGauge => paper_table(u[i], u[j], gauge[i] != gauge[j]),
            Costs::PaperFlips => paper_table(u[i], u[j], rng.coin(0.3)),
            Costs::Arbitrary => [[rng.unit(), rng.unit()], [rng.unit(), rng.unit()]],
        };
        mrf.add_edge(i, j, t);
    }
    mrf
}

fn solve(mrf: &BinaryMrf) -> (Vec<u8>, TrwsReport) {
    trws(mrf, &TrwsParams::default()).expect("valid field")
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= ENERGY_EPS * a.abs().max(b.abs()).max(1.0)
}

/// Checks the documented guarantees that hold for every instance (bound <= optimum <=
/// energy, single-flip local optimality); returns the relative excess
/// (energy - optimum) / max(|optimum|, 1).
fn check_instance(mrf: &BinaryMrf, what: &str) -> f64 {
    let (labels, report) = solve(mrf);
    let optimum = mrf.energy(&brute_force(mrf));
    let scale = optimum.abs().max(1.0);
    let eps = ENERGY_EPS * scale;
    assert!(
        close(mrf.energy(&labels), report.energy),
        "{what}: reported energy"
    );
    assert!(
        report.lower_bound <= optimum + eps,
        "{what}: bound {} > optimum {optimum}",
        report.lower_bound
    );
    assert!(
        report.energy >= optimum - eps,
        "{what}: energy below the optimum"
    );
    assert_single_flip_optimal(mrf, &labels, what);
    (report.energy - optimum).max(0.0) / scale
}

fn assert_single_flip_optimal(mrf: &BinaryMrf, labels: &[u8], what: &str) {
    let energy = mrf.energy(labels);
    let mut flipped = labels.to_vec();
    for s in 0..labels.len() {
        flipped[s] ^= 1;
        let e = mrf.energy(&flipped);
        assert!(
            e >= energy - ENERGY_EPS * energy.abs().max(1.0),
            "{what}: flipping node {s} lowers {energy} to {e}"
        );
        flipped[s] ^= 1;
    }
}

fn is_optimal(excess: f64) -> bool {
    excess <= ENERGY_EPS
}

// ----- tests ------------------------------------------------------------------------------

#[test]
fn trees_are_exact_for_any_costs() {
    let mut rng = Rng(1);
    for kind in [
        Costs::Submodular,
        Costs::Paper,
        Costs::PaperGauge,
        Costs::PaperFlips,
        Costs::Arbitrary,
    ] {
        for k in 0..INSTANCES {
            let n = 2 + (k as usize % (SMALL_N - 1));
            let edges = if k % 4 == 0 {
                chain(n)
            } else {
                tree(&mut rng, n)
            };
            let mrf = build(&mut rng, n, &edges, kind, 0.7);
            assert!(
                is_optimal(check_instance(&mrf, &format!("tree {kind:?} #{k}"))),
                "tree {kind:?} #{k} not optimal"
            );
        }
    }
}

#[test]
fn submodular_loopy_graphs_are_exact() {
    let mut rng = Rng(2);
    for kind in [Costs::Submodular, Costs::Paper, Costs::PaperGauge] {
        for k in 0..INSTANCES {
            for (name, edges) in loopy_graphs(&mut rng) {
                let mrf = build(&mut rng, SMALL_N, &edges, kind, 0.5);
                let what = format!("{name} {kind:?} #{k}");
                assert!(
                    is_optimal(check_instance(&mrf, &what)),
                    "{what} not optimal"
                );
            }
        }
    }
}

fn loopy_graphs(rng: &mut Rng) -> Vec<(&'static str, Edges)> {
    vec![
        ("cycle", cycle(rng, SMALL_N)),
        ("grid 3x4", grid(3, 4)),
        ("sparse random", random_graph(rng, SMALL_N, 0.25)),
        ("dense random", random_graph(rng, SMALL_N, 0.6)),
    ]
}

/// Empirical quality floor on non-submodular loopy fields (regression checks, not
/// guarantees): share of instances solved to optimality and the worst and mean relative
/// excess energy. The random-flip family is a dense spin glass, much more frustrated than a
/// cross field, whose transitions are frustrated only around singularities.
const MIN_OPTIMAL_SHARE: f64 = 0.7;
const MAX_EXCESS: f64 = 0.15;
const MAX_MEAN_EXCESS: f64 = 0.02;

/// Non-submodular loopy fields: no a priori guarantee, so every instance must satisfy the
/// documented invariants (see `check_instance`) and the family the quality floor.
#[test]
fn non_submodular_loopy_graphs() {
    let mut rng = Rng(3);
    for kind in [Costs::PaperFlips, Costs::Arbitrary] {
        let mut excess = Vec::new();
        for k in 0..INSTANCES {
            for (name, edges) in loopy_graphs(&mut rng) {
                let mrf = build(&mut rng, SMALL_N, &edges, kind, 0.5);
                excess.push(check_instance(&mrf, &format!("{name} {kind:?} #{k}")));
            }
        }
        let total = excess.len() as f64;
        let optimal = excess.iter().filter(|&&x| is_optimal(x)).count() as f64 / total;
        let worst = excess.iter().cloned().fold(0.0, f64::max);
        let mean = excess.iter().sum::<f64>() / total;
        println!("{kind:?}: optimal {optimal:.3}, worst excess {worst:.4}, mean excess {mean:.5}");
        assert!(
            optimal >= MIN_OPTIMAL_SHARE,
            "{kind:?}: optimal share {optimal}"
        );
        assert!(worst <= MAX_EXCESS, "{kind:?}: worst excess {worst}");
        assert!(mean <= MAX_MEAN_EXCESS, "{kind:?}: mean excess {mean}");
    }
}

#[test]
fn cost_generators_are_what_they_claim() {
    let mut rng = Rng(4);
    for _ in 0..1000 {
        assert!(is_submodular(&submodular_table(&mut rng)));
        assert!(is_submodular(&paper_table(rng.unit(), rng.unit(), false)));
    }
}

#[test]
fn strong_unary_hint_propagates_along_a_chain() {
    const N: usize = 15;
    const HINT_NODE: usize = 9;
    const HINT: f64 = 100.0;
    let agree: Pairwise = [[0.0, 1.0], [1.0, 0.0]];
    for wanted in [0u8, 1] {
        let mut mrf = BinaryMrf::new(N);
        for (i, j) in chain(N) {
            mrf.add_edge(i, j, agree);
        }
        // The paper's hint: 0 for the favoured label, a penalty for the other.
        let mut hint = [HINT; 2];
        hint[wanted as usize] = 0.0;
        mrf.set_unary(HINT_NODE, hint);
        // A weak contrary preference elsewhere must be overruled by the chain.
        let mut weak = [0.0; 2];
        weak[wanted as usize] = 0.1;
        mrf.set_unary(0, weak);
        let (labels, report) = solve(&mrf);
        assert_eq!(labels, vec![wanted; N]);
        assert!(close(report.energy, 0.1));
        assert!(close(report.lower_bound, 0.1));
    }
}

#[test]
fn hint_on_paper_costs_picks_the_interpretation() {
    // Paper |a - b| costs on a grid, no other unary: the two global flips tie, the hint
    // selects one of them.
    let (w, h) = (7, 6);
    let mut rng = Rng(5);
    let u: Vec<f64> = (0..w * h).map(|_| 0.5 + rng.unit()).collect();
    for wanted in [0u8, 1] {
        let mut mrf = BinaryMrf::new(w * h);
        for (i, j) in grid(w, h) {
            mrf.add_edge(i, j, paper_table(u[i], u[j], false));
        }
        let mut hint = [1.0; 2];
        hint[wanted as usize] = 0.0;
        mrf.set_unary(w * h / 2, hint);
        let (labels, _) = solve(&mrf);
        assert_eq!(labels, vec![wanted; w * h]);
    }
}

#[test]
fn lower_bound_never_exceeds_energy_on_larger_fields() {
    let mut rng = Rng(6);
    for kind in [
        Costs::Submodular,
        Costs::Paper,
        Costs::PaperGauge,
        Costs::PaperFlips,
        Costs::Arbitrary,
    ] {
        for (w, h) in [(20, 20), (31, 17)] {
            let edges = grid(w, h);
            let mrf = build(&mut rng, w * h, &edges, kind, 0.5);
            let (labels, report) = solve(&mrf);
            assert!(close(mrf.energy(&labels), report.energy));
            let eps = ENERGY_EPS * report.energy.abs().max(1.0);
            assert!(
                report.lower_bound <= report.energy + eps,
                "{kind:?} {w}x{h}: {report:?}"
            );
            if kind != Costs::PaperFlips && kind != Costs::Arbitrary {
                assert!(
                    report.energy - report.lower_bound <= 1e-6 * report.energy.abs().max(1.0),
                    "{kind:?} {w}x{h}: {report:?}"
                );
            }
        }
        let edges = random_graph(&mut rng, 200, 0.02);
        let mrf = build(&mut rng, 200, &edges, kind, 0.5);
        let (_, report) = solve(&mrf);
        assert!(
            report.lower_bound <= report.energy + ENERGY_EPS * report.energy.abs().max(1.0),
            "{kind:?} random: {report:?}"
        );
    }
}

#[test]
fn lower_bound_is_monotone_in_iterations() {
    let mut rng = Rng(7);
    let edges = grid(15, 15);
    let mrf = build(&mut rng, 225, &edges, Costs::Arbitrary, 0.5);
    let mut prev = f64::NEG_INFINITY;
    for max_iters in 1..12 {
        let (_, report) = trws(
            &mrf,
            &TrwsParams {
                max_iters,
                tol: 0.0,
            },
        )
        .unwrap();
        assert!(
            report.lower_bound >= prev - 1e-9 * prev.abs().max(1.0),
            "iters {max_iters}: {report:?}"
        );
        prev = report.lower_bound;
    }
}

#[test]
fn deterministic() {
    let mut rng = Rng(8);
    let edges = grid(40, 30);
    let mrf = build(&mut rng, 1200, &edges, Costs::PaperFlips, 0.3);
    let first = solve(&mrf);
    for _ in 0..3 {
        let again = solve(&mrf);
        assert_eq!(first.0, again.0);
        assert_eq!(first.1.energy.to_bits(), again.1.energy.to_bits());
        assert_eq!(first.1.lower_bound.to_bits(), again.1.lower_bound.to_bits());
        assert_eq!(first.1.iterations, again.1.iterations);
    }
}

#[test]
fn isolated_nodes_and_empty_graph() {
    let (labels, report) = solve(&BinaryMrf::new(0));
    assert!(labels.is_empty());
    assert_eq!(report.energy, 0.0);

    let mut mrf = BinaryMrf::new(3);
    mrf.set_unary(0, [2.0, 1.0]);
    mrf.set_unary(2, [-1.0, 3.0]);
    let (labels, report) = solve(&mrf);
    assert_eq!(labels, vec![1, 0, 0]);
    assert!(close(report.energy, 0.0));
    assert!(close(report.lower_bound, 0.0));
    assert_eq!(report.iterations, 1);
}

#[test]
fn edge_direction_does_not_matter() {
    let mut rng = Rng(9);
    for _ in 0..20 {
        let edges = random_graph(&mut rng, 8, 0.5);
        let tables: Vec<Pairwise> = edges
            .iter()
            .map(|_| [[rng.unit(), rng.unit()], [rng.unit(), rng.unit()]])
            .collect();
        let mut a = BinaryMrf::new(8);
        let mut b = BinaryMrf::new(8);
        for (&(i, j), t) in edges.iter().zip(&tables) {
            a.add_edge(i, j, *t);
            b.add_edge(j, i, [[t[0][0], t[1][0]], [t[0][1], t[1][1]]]);
        }
        let labels = brute_force(&a);
        assert!(close(a.energy(&labels), b.energy(&labels)));
        assert_eq!(solve(&a).0, solve(&b).0);
    }
}

#[test]
fn parallel_edges_add_up() {
    let mut rng = Rng(11);
    for _ in 0..20 {
        let edges = random_graph(&mut rng, 9, 0.4);
        let mut doubled = BinaryMrf::new(9);
        let mut summed = BinaryMrf::new(9);
        for &(i, j) in &edges {
            let a: Pairwise = [[rng.unit(), rng.unit()], [rng.unit(), rng.unit()]];
            let b: Pairwise = [[rng.unit(), rng.unit()], [rng.unit(), rng.unit()]];
            doubled.add_edge(i, j, a);
            doubled.add_edge(j, i, [[b[0][0], b[1][0]], [b[0][1], b[1][1]]]);
            summed.add_edge(
                i,
                j,
                [
                    [a[0][0] + b[0][0], a[0][1] + b[0][1]],
                    [a[1][0] + b[1][0], a[1][1] + b[1][1]],
                ],
            );
        }
        let labels = brute_force(&summed);
        assert!(close(doubled.energy(&labels), summed.energy(&labels)));
        check_instance(&doubled, "parallel edges");
    }
}

#[test]
#[should_panic(expected = "brute_force")]
fn brute_force_refuses_large_fields() {
    brute_force(&BinaryMrf::new(21));
}

#[test]
fn bad_inputs_are_errors() {
    let params = TrwsParams::default();
    let err = |mrf: &BinaryMrf| {
        trws(mrf, &params)
            .expect_err("should be rejected")
            .to_string()
    };

    let mut mrf = BinaryMrf::new(3);
    mrf.set_unary(1, [f64::NAN, 0.0]);
    assert!(err(&mrf).contains("non-finite"));

    let mut mrf = BinaryMrf::new(3);
    mrf.add_edge(0, 1, [[0.0, f64::INFINITY], [0.0, 0.0]]);
    assert!(err(&mrf).contains("non-finite"));

    let mut mrf = BinaryMrf::new(3);
    mrf.add_edge(0, 3, [[0.0; 2]; 2]);
    assert!(err(&mrf).contains("out of range"));

    let mut mrf = BinaryMrf::new(3);
    mrf.add_edge(2, 2, [[0.0; 2]; 2]);
    assert!(err(&mrf).contains("self-loop"));

    let mut mrf = BinaryMrf::new(3);
    mrf.set_unary(5, [0.0, 1.0]);
    assert!(err(&mrf).contains("node 5"));
    assert!(mrf.validate().is_err());

    let mut mrf = BinaryMrf::new(3);
    mrf.add_edge(0, 1, [[f64::MAX, 0.0], [0.0, f64::MAX]]);
    assert!(err(&mrf).contains("too large"));

    let mrf = BinaryMrf::new(3);
    assert!(trws(
        &mrf,
        &TrwsParams {
            max_iters: 0,
            tol: 1e-9
        }
    )
    .is_err());
    assert!(trws(
        &mrf,
        &TrwsParams {
            max_iters: 5,
            tol: f64::NAN
        }
    )
    .is_err());
    assert!(trws(
        &mrf,
        &TrwsParams {
            max_iters: 5,
            tol: -1.0
        }
    )
    .is_err());

    // Energy of a labeling that does not fit is NaN, not a panic.
    assert!(mrf.energy(&[0, 1]).is_nan());
    assert!(mrf.energy(&[0, 1, 2]).is_nan());
    assert_eq!(mrf.energy(&[0, 1, 0]), 0.0);
}

/// Runs of each timed solve; the fastest is reported (the test machine is shared).
const TIMING_RUNS: usize = 5;

/// CPU time of this thread (Linux), less sensitive than wall time to a loaded machine.
fn thread_cpu_time() -> Option<Duration> {
    let stat = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    let ns: u64 = stat.split_whitespace().next()?.parse().ok()?;
    Some(Duration::from_nanos(ns))
}

/// Fastest wall time and fastest thread CPU time over `runs` calls, and the last output.
fn best_time<T>(runs: usize, mut f: impl FnMut() -> T) -> (String, T) {
    let (mut wall, mut cpu) = (Duration::MAX, Duration::MAX);
    let mut out = None;
    for _ in 0..runs {
        let (start, start_cpu) = (Instant::now(), thread_cpu_time());
        out = Some(f());
        wall = wall.min(start.elapsed());
        if let (Some(a), Some(b)) = (start_cpu, thread_cpu_time()) {
            cpu = cpu.min(b - a);
        }
    }
    (
        format!("wall {wall:?}, cpu {cpu:?} (best of {runs})"),
        out.expect("runs >= 1"),
    )
}

/// A 900 x 800 grid with random unaries and |a - b| costs; `--ignored --nocapture` prints
/// the time of one solve.
#[test]
#[ignore]
fn timing_900x800_grid() {
    let (w, h) = (900, 800);
    let mut rng = Rng(10);
    let u: Vec<f64> = (0..w * h).map(|_| rng.unit()).collect();
    let mut mrf = BinaryMrf::new(w * h);
    for s in 0..w * h {
        mrf.set_unary(s, [rng.unit() * 0.1, rng.unit() * 0.1]);
    }
    for (i, j) in grid(w, h) {
        mrf.add_edge(i, j, paper_table(u[i], u[j], false));
    }
    for max_iters in [1, 10, 100] {
        let runs = if max_iters == 100 { 1 } else { TIMING_RUNS };
        let (elapsed, (labels, report)) = best_time(runs, || {
            trws(
                &mrf,
                &TrwsParams {
                    max_iters,
                    tol: 0.0,
                },
            )
            .unwrap()
        });
        println!("900x800, {max_iters} iterations: {elapsed}, {report:?}");
        assert_eq!(labels.len(), w * h);
    }
    let (elapsed, (_, report)) = best_time(1, || solve(&mrf));
    println!("900x800, default params: {elapsed}, {report:?}");

    // Closer to the lift: a smooth |u_z| field, one hint, no other unary.
    let smooth = |s: usize| {
        let (x, y) = ((s % w) as f64 / w as f64, (s / w) as f64 / h as f64);
        0.2 + (3.0 * x).sin().abs() * (2.0 * y).cos().abs() + 0.01 * rng.unit()
    };
    let u: Vec<f64> = (0..w * h).map(smooth).collect();
    let mut mrf = BinaryMrf::new(w * h);
    mrf.set_unary(w * h / 2, [0.0, 1.0]);
    for (i, j) in grid(w, h) {
        mrf.add_edge(i, j, paper_table(u[i], u[j], false));
    }
    let (elapsed, (labels, report)) = best_time(TIMING_RUNS, || solve(&mrf));
    println!("900x800 smooth + hint, default params: {elapsed}, {report:?}");
    assert!(labels.iter().all(|&l| l == 0));
}
