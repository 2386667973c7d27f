//! Greedy mixed-integer optimization of the non-orthogonal cross field (Sec. 6, Eq. 5).
//!
//! E_angle = E_smooth + w_strokes E_strokes + w_beta E_beta over alpha, beta per node and the
//! integer transition p_ij per edge. With the p_ij known, E_angle is a convex quadratic;
//! the solver fixes them greedily. It works on any model of that shape whose terms expose
//! their structure ([`crate::term::cross_field`]): the node-local quadratics for Gauss-Seidel,
//! the anchors (stroke constraints), and for E_smooth the activation cost (times the term's
//! weight) and its rebuild for given transitions.
//! 1. Forest initialization: every node takes the cross of its nearest constraint
//!    (multi-source breadth-first search) and p_ij = 0 is fixed between nodes initialized
//!    from the same constraint (Fig. 11b). This is already the minimizer over those edges.
//! 2. Greedy activation: the undetermined edge with the smallest activation cost
//!    A_ij = w_smooth min_p E_smooth^ij (two candidates, [`crate::cross::best_transition`])
//!    is fixed,
//!    and the solution is updated (Fig. 11c), with the hierarchy of Sec. 8: a local
//!    Gauss-Seidel sweep around the new edge first; a global solve of the activated system
//!    (warm-started iterative) whenever enough activations have accumulated.
//! 3. A final solve with every p_ij fixed, then a polishing pass: any edge whose p_ij is not
//!    the best for the final crosses is switched and the system re-solved (each switch lowers
//!    E_angle), so the result is a local optimum in every single p_ij.

use super::min_heap::MinHeap;
use crate::assembler::Assembler;
use crate::cross::Cross;
use crate::domain::{PixelGraph, Transition, NONE};
use crate::error::{Error, Result};
use crate::model::{Model, TermEnergy, TermId, WeightedTerm};
use crate::solvers::gauss_newton::node_unknowns;
use crate::solvers::multigrid::MultigridGeometry;
use crate::solvers::{LinearMethod, LinearSolver};
use crate::term::cross_field::{
    CrossFieldState, CrossFieldTerm, LocalQuadratic, TransitionCoupling,
};
use crate::variables::{Block, Variables};
use serde::Serialize;
use std::collections::VecDeque;
use std::time::Instant;

/// The pixel and class of every free unknown of an assembled system (arguments: the graph,
/// the model's variables and the free variables), for the nested-dissection ordering of
/// the final Cholesky solves; supplied by the caller, which knows the pixels.
pub type UnknownCoordinates<'a> =
    &'a dyn Fn(&PixelGraph, &Variables, &[u32]) -> (Vec<[f32; 2]>, Vec<u32>);

/// Settings of the greedy solver: the spec's `solver` table of the cross_field stage (the
/// weights of Eq. 5 are the model's). The `Default` impl is the only place their defaults
/// are written.
#[derive(Debug, Clone, Copy, Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GreedyParams {
    /// Node updates allowed in the local Gauss-Seidel after one activation.
    pub local_max_updates: usize,
    /// A local update smaller than this (radians) does not propagate further...
    pub local_tol: f64,
    /// ... after activations costing at least `fine_update_cost`; cheaper ones use
    /// `coarse_local_tol`.
    pub coarse_local_tol: f64,
    pub fine_update_cost: f64,
    /// A global solve of the activated system runs once the activation costs summed since
    /// the last one exceed this (the released code's rule, with budget 1)...
    pub global_cost_budget: f64,
    /// ... but never before this fraction of the undetermined edges was activated since
    /// the last one (bounds the number of global solves).
    pub global_solve_fraction: f64,
    /// Edges activated per greedy round before the local update (the paper: 1).
    pub batch: usize,
    /// Solver of the intermediate global solves.
    #[serde(skip, default = "intermediate_solve")]
    pub intermediate: LinearMethod,
    /// Solver of the final solve(s) with all transitions fixed.
    #[serde(rename = "linear", with = "crate::solvers::linear::as_word")]
    pub final_solve: LinearMethod,
    /// Maximum polishing rounds after the final solve.
    pub polish_rounds: usize,
    /// Pairs of opposite singularities closer than this (in cells) are tried for
    /// cancellation; 0 disables it.
    pub dipole_radius: usize,
    /// Coarse-to-fine (issue 12, opt-in): the greedy phase runs first on this many 2x2
    /// coarsenings of the pixel graph, coarsest first, and each finer level starts from the
    /// coarser one's transitions ([`crate::pipeline::cross_field`]); 0 solves on the pixel
    /// graph alone.
    pub coarse_levels: usize,
}

/// The intermediate global solves: Jacobi-PCG to 1e-3, as the released code does.
fn intermediate_solve() -> LinearMethod {
    LinearMethod::Pcg {
        tol: 1e-3,
        max_iters: 2000,
    }
}

impl GreedyParams {
    /// One line per setting, for `bendfield energies` and docs/spec_reference.md.
    pub const DOCS: &'static [(&'static str, &'static str)] = &[
        (
            "local_max_updates",
            "node updates of the local Gauss-Seidel per activation",
        ),
        ("local_tol", "local Gauss-Seidel propagation tolerance, rad"),
        (
            "coarse_local_tol",
            "the tolerance after activations cheaper than fine_update_cost",
        ),
        (
            "fine_update_cost",
            "activation cost from which local_tol applies",
        ),
        (
            "global_cost_budget",
            "activation costs summed since the last global solve that trigger the next one",
        ),
        (
            "global_solve_fraction",
            "fraction of the undetermined edges activated before an intermediate global solve may run (1: none)",
        ),
        ("batch", "edges activated per greedy round (the paper: 1)"),
        (
            "linear",
            "final linear solve of Eq. 5 with every transition fixed: multigrid (the default), cholesky, pcg or amg",
        ),
        (
            "polish_rounds",
            "rounds of switching every p_ij to its best value and re-solving",
        ),
        (
            "dipole_radius",
            "singularity pairs closer than this (cells) are tried for cancellation; 0: never",
        ),
        (
            "coarse_levels",
            "coarse-to-fine: solve first on this many 2x2-coarsened levels, each finer level starting from the coarser one's transitions (0: off)",
        ),
    ];
}

impl Default for GreedyParams {
    fn default() -> Self {
        GreedyParams {
            local_max_updates: 1024,
            local_tol: 1e-4,
            coarse_local_tol: 1e-3,
            fine_update_cost: 1e-3,
            global_cost_budget: 1.0,
            global_solve_fraction: 1.0,
            batch: 1,
            intermediate: intermediate_solve(),
            final_solve: LinearMethod::Multigrid {
                tol: crate::solvers::linear::as_word::TOL,
                max_iters: crate::solvers::linear::LinearChoice::MULTIGRID_MAX_ITERS,
            },
            polish_rounds: 8,
            dipole_radius: 24,
            coarse_levels: 0,
        }
    }
}

/// What the solver did.
#[derive(Debug, Clone, Default, Serialize)]
pub struct GreedyReport {
    pub nodes: usize,
    pub edges: usize,
    pub forest_edges: usize,
    pub greedy_activations: usize,
    pub local_updates: usize,
    pub local_cap_hits: usize,
    pub global_solves: usize,
    pub polish_switches: usize,
    /// Singularity pairs tried for cancellation, and cancelled (energy lowered).
    pub dipoles_tried: usize,
    pub dipoles_cancelled: usize,
    /// Final solves by multigrid that did not converge and were redone by Cholesky.
    pub multigrid_fallbacks: usize,
    pub energy: Vec<TermEnergy>,
    pub seconds: std::collections::BTreeMap<String, f64>,
}

/// The activated subgraph and the current crosses during the greedy phase.
struct State<'a> {
    graph: &'a PixelGraph,
    alpha: Block,
    beta: Block,
    crosses: Vec<Cross>,
    active: Vec<bool>,
    p: Vec<i32>,
    /// Scratch: whether a node waits in the local update queue.
    queued: Vec<bool>,
}

/// The model's terms as the greedy phase uses them, gathered once rather than per node
/// update (valid until the model's coupling term is next rebuilt).
struct LocalTerms<'m> {
    /// Every term with its weight, in the model's order.
    terms: Vec<(&'m dyn CrossFieldTerm, f64)>,
    coupling: &'m dyn TransitionCoupling,
    coupling_weight: f64,
}

impl<'m> LocalTerms<'m> {
    /// Every term exposes the structure: [`cross_field_layout`] checked it.
    fn of(model: &'m Model, coupling: TermId) -> Self {
        let structure =
            |t: &'m WeightedTerm| t.term.cross_field().expect("checked by cross_field_layout");
        LocalTerms {
            terms: model
                .terms()
                .iter()
                .map(|t| (structure(t), t.weight))
                .collect(),
            coupling: structure(&model.terms()[coupling.0])
                .coupling()
                .expect("checked by cross_field_layout"),
            coupling_weight: model.terms()[coupling.0].weight,
        }
    }

    /// The weighted activation cost A_ij = w_smooth min_p E_smooth^ij and its p.
    fn best_transition(&self, ci: Cross, cj: Cross) -> (i32, f64) {
        let (p, cost) = self.coupling.best_transition(ci, cj);
        (p, self.coupling_weight * cost)
    }

    /// The weighted E_smooth^ij for the transition `p`.
    fn edge_energy(&self, ci: Cross, cj: Cross, p: i32) -> f64 {
        self.coupling_weight * self.coupling.edge_energy(ci, cj, p)
    }
}

impl State<'_> {
    /// The weighted activation cost of edge `e` and its best transition.
    fn cost(&self, terms: &LocalTerms, e: u32) -> (i32, f64) {
        let [i, j] = self.graph.edges()[e as usize];
        terms.best_transition(self.crosses[i as usize], self.crosses[j as usize])
    }

    /// The minimizer of the model's energy over (alpha_k, beta_k) with every other node
    /// fixed: the terms' local quadratics summed in term order.
    fn local_optimum(&self, terms: &LocalTerms, k: usize) -> Option<Cross> {
        let state = CrossFieldState {
            graph: self.graph,
            alpha: self.alpha,
            beta: self.beta,
            crosses: &self.crosses,
            p: &self.p,
            active: &self.active,
        };
        let mut local = LocalQuadratic::default();
        for &(term, weight) in &terms.terms {
            term.add_local(k as u32, &state, weight, &mut local);
        }
        // A node no term reaches yet (no active edge, no stroke) has a singular system.
        local.minimizer()
    }

    /// Gauss-Seidel from `seeds` outward along activated edges while updates exceed `tol`.
    /// Returns (updates done, whether the cap was hit, nodes changed).
    fn local_update(
        &mut self,
        terms: &LocalTerms,
        seeds: &[u32],
        cap: usize,
        tol: f64,
        changed: &mut Vec<u32>,
    ) -> (usize, bool) {
        let mut queue: VecDeque<u32> = VecDeque::new();
        for &s in seeds {
            if !self.queued[s as usize] {
                self.queued[s as usize] = true;
                queue.push_back(s);
            }
        }
        let mut updates = 0;
        while let Some(k) = queue.pop_front() {
            self.queued[k as usize] = false;
            if updates >= cap {
                for &rest in &queue {
                    self.queued[rest as usize] = false;
                }
                return (updates, true);
            }
            updates += 1;
            let Some(new) = self.local_optimum(terms, k as usize) else {
                continue;
            };
            let old = self.crosses[k as usize];
            let delta = (new.alpha - old.alpha)
                .abs()
                .max((new.beta - old.beta).abs());
            self.crosses[k as usize] = new;
            if delta <= tol {
                continue;
            }
            changed.push(k);
            for d in 0..4 {
                let e = self.graph.node_edges()[k as usize][d];
                let m = self.graph.neighbours()[k as usize][d];
                if e != NONE && self.active[e as usize] && !self.queued[m as usize] {
                    self.queued[m as usize] = true;
                    queue.push_back(m);
                }
            }
        }
        (updates, false)
    }
}

/// Where a model keeps the cross field: its alpha and beta blocks and the term that couples
/// nodes through transitions.
#[derive(Debug, Clone, Copy)]
struct Layout {
    alpha: Block,
    beta: Block,
    coupling: TermId,
}

/// The model's [`Layout`]; refuses a model the greedy solver cannot work on.
fn cross_field_layout(model: &Model, n_nodes: usize) -> Result<Layout> {
    const WHAT: &str = "greedy_miq (Eq. 5)";
    let block = |name: &str| {
        model
            .vars
            .block(name)
            .filter(|b| b.dim == 1)
            .ok_or_else(|| {
                Error::input(format!("{WHAT}: the model needs a block {name:?} of dim 1"))
            })
    };
    let (alpha, beta) = (block("alpha")?, block("beta")?);
    if let Some((name, _)) = model
        .vars
        .blocks()
        .find(|(n, _)| !["alpha", "beta"].contains(n))
    {
        return Err(Error::input(format!(
            "{WHAT}: block {name:?} is not a cross angle (only alpha and beta are solved for)"
        )));
    }
    if model.vars.n_nodes() != n_nodes {
        return Err(Error::input(format!(
            "{WHAT}: the model has {} nodes, the graph {n_nodes}",
            model.vars.n_nodes()
        )));
    }
    if !model.constraints().is_empty() {
        return Err(Error::input(format!(
            "{WHAT}: equality constraints are not supported"
        )));
    }
    let mut coupling = None;
    for (k, t) in model.terms().iter().enumerate() {
        let Some(term) = t.term.cross_field() else {
            return Err(Error::input(format!(
                "{WHAT}: term {:?} does not expose the cross-field structure (Term::cross_field) the greedy solver needs",
                t.term.name()
            )));
        };
        if term.coupling().is_some() {
            if coupling.is_some() {
                return Err(Error::input(format!(
                    "{WHAT}: term {:?} is a second term coupling nodes through transitions; one is supported",
                    t.term.name()
                )));
            }
            coupling = Some(TermId(k));
        }
    }
    let coupling = coupling.ok_or_else(|| {
        Error::input(format!(
            "{WHAT}: no term couples nodes through transitions (such as E_smooth)"
        ))
    })?;
    Ok(Layout {
        alpha,
        beta,
        coupling,
    })
}

/// The quadratic system of the model on a fixed pattern (every edge, inactive ones with
/// a_ij = 0), kept across the global solves so its sparsity pattern and symbolic
/// factorization are built once.
struct AngleSystem {
    model: Model,
    assembler: Assembler,
    solver: LinearSolver,
    /// The term coupling nodes through p_ij (E_smooth), rebuilt for each activation state.
    smooth: TermId,
    alpha: Block,
    beta: Block,
    /// Multigrid solves that did not converge and were redone by Cholesky.
    multigrid_fallbacks: usize,
}

impl AngleSystem {
    fn new(
        graph: &PixelGraph,
        mut model: Model,
        layout: Layout,
        ordering: Option<UnknownCoordinates>,
        params: &GreedyParams,
        p: &[i32],
        active: &[bool],
    ) -> Self {
        let Layout {
            alpha,
            beta,
            coupling: smooth,
        } = layout;
        // Over every edge from the start, however the caller built it: the pattern is fixed.
        let activated = Self::coupling_of(&model, smooth).activated(graph, p, active);
        model.replace_boxed(smooth, activated);
        let assembler = Assembler::new(&model);
        let mut solver = LinearSolver::new(params.final_solve);
        if let Some(ordering) = ordering {
            let (coords, class) = ordering(graph, &model.vars, assembler.free_vars());
            solver.cholesky.set_coordinates(coords, class);
        }
        AngleSystem {
            model,
            assembler,
            solver,
            smooth,
            alpha,
            beta,
            multigrid_fallbacks: 0,
        }
    }

    /// Puts back a state this system held before (a rejected trial's): the coupling of
    /// `p` and the unknowns' values, so the reported energies are the kept state's without
    /// solving it again (a factorization of the whole angle system).
    fn restore(&mut self, graph: &PixelGraph, p: &[i32], active: &[bool], values: Vec<f64>) {
        let activated = Self::coupling_of(&self.model, self.smooth).activated(graph, p, active);
        self.model.replace_boxed(self.smooth, activated);
        self.model.vars.values = values;
    }

    fn coupling_of(model: &Model, smooth: TermId) -> &dyn TransitionCoupling {
        model.terms()[smooth.0]
            .term
            .cross_field()
            .and_then(CrossFieldTerm::coupling)
            .expect("checked by cross_field_layout")
    }

    fn local_terms(&self) -> LocalTerms<'_> {
        LocalTerms::of(&self.model, self.smooth)
    }

    /// The multigrid's hierarchy for `linear = "multigrid"`, built once, on the first such
    /// solve (the final one, every p_ij known), with the transitions `p`: later solves
    /// (polishing, dipole trials) change p on a few edges, where the transfers then carry
    /// a stale sign of beta; the cycle stays a symmetric positive definite preconditioner
    /// and CG still converges to the system's own solution. `false` (nothing attached)
    /// when some node's alpha or beta is not a free unknown: the cycle needs both.
    fn attach_multigrid(&mut self, graph: &PixelGraph, p: &[i32]) -> bool {
        let (alpha, beta) = (self.alpha, self.beta);
        let Ok(node_unknowns) = node_unknowns::<2>(
            &self.assembler,
            graph.n_nodes(),
            |k| [alpha.index(k, 0), beta.index(k, 0)],
            "",
        ) else {
            return false;
        };
        let mut with_p = graph.clone();
        for (e, &pe) in p.iter().enumerate() {
            with_p.set_transition(e as u32, Transition { p: pe, fixed: true });
        }
        self.solver.multigrid_geometry = Some(MultigridGeometry::for_angles(
            &with_p,
            node_unknowns,
            &self.solver.multigrid_params,
        ));
        true
    }

    /// Minimizes the energy for the given activation state, starting from `crosses`.
    fn solve(
        &mut self,
        graph: &PixelGraph,
        p: &[i32],
        active: &[bool],
        method: LinearMethod,
        crosses: &mut [Cross],
    ) -> Result<()> {
        let activated = Self::coupling_of(&self.model, self.smooth).activated(graph, p, active);
        self.model.replace_boxed(self.smooth, activated);
        for (k, c) in crosses.iter().enumerate() {
            self.model.vars.values[self.alpha.index(k as u32, 0) as usize] = c.alpha;
            self.model.vars.values[self.beta.index(k as u32, 0) as usize] = c.beta;
        }
        let wants_multigrid = matches!(method, LinearMethod::Multigrid { .. });
        let multigrid = wants_multigrid
            && (self.solver.multigrid_geometry.is_some() || self.attach_multigrid(graph, p));
        // Without the cycle's unknowns, the direct solve.
        self.solver.method = if wants_multigrid && !multigrid {
            LinearMethod::Cholesky
        } else {
            method
        };
        // The start, for a direct re-solve should the cycle fail.
        let start = multigrid.then(|| self.model.vars.values.clone());
        let outcome = self
            .solver
            .minimize_linear(&mut self.model, &mut self.assembler);
        let converged = match &outcome {
            Ok(report) => report.pcg.is_none_or(|r| r.converged),
            Err(_) => false,
        };
        if let (Some(start), false) = (start, converged) {
            // A system the cycle cannot precondition (a patch that no term determines, whose
            // coarsest level is singular) or did not solve in time: the direct solve
            // either solves it or names the undetermined pixel.
            self.multigrid_fallbacks += 1;
            self.model.vars.values = start;
            self.solver.method = LinearMethod::Cholesky;
            self.solver
                .minimize_linear(&mut self.model, &mut self.assembler)?;
        } else {
            outcome?;
        }
        let (av, bv) = (
            self.model.vars.block_values(self.alpha),
            self.model.vars.block_values(self.beta),
        );
        for (c, (&alpha, &beta)) in crosses.iter_mut().zip(av.iter().zip(bv)) {
            *c = Cross { alpha, beta };
        }
        Ok(())
    }
}

/// Switches every p_ij that is not the best for the current crosses and re-solves, until
/// none changes (each switch lowers E_angle). Returns the number of switches.
fn polish(
    graph: &PixelGraph,
    system: &mut AngleSystem,
    p: &mut [i32],
    all: &[bool],
    params: &GreedyParams,
    crosses: &mut [Cross],
) -> Result<usize> {
    let mut total = 0;
    for _ in 0..params.polish_rounds {
        let mut switched = 0;
        let terms = system.local_terms();
        for (e, &[i, j]) in graph.edges().iter().enumerate() {
            let (ci, cj) = (crosses[i as usize], crosses[j as usize]);
            let (best, cost) = terms.best_transition(ci, cj);
            if best != p[e] && cost < terms.edge_energy(ci, cj, p[e]) - 1e-12 {
                p[e] = best;
                switched += 1;
            }
        }
        if switched == 0 {
            break;
        }
        total += switched;
        system.solve(graph, p, all, params.final_solve, crosses)?;
    }
    Ok(total)
}

/// Loop sum of the transitions around the cell whose lower-left node is `i`
/// (see [`crate::cross::singularities`]), or `None` for an incomplete cell.
fn cell_sum(graph: &PixelGraph, p: &[i32], i: u32) -> Option<i32> {
    let [b, rs, t, l] = cell_edges(graph, i)?;
    Some(p[b as usize] + p[rs as usize] - p[t as usize] - p[l as usize])
}

/// Edges [bottom, right, top, left] of the cell whose lower-left node is `i`.
fn cell_edges(graph: &PixelGraph, i: u32) -> Option<[u32; 4]> {
    let (nb, ne) = (graph.neighbours(), graph.node_edges());
    let (r, u) = (nb[i as usize][0], nb[i as usize][1]);
    if r == NONE || u == NONE {
        return None;
    }
    let (b, l) = (ne[i as usize][0], ne[i as usize][1]);
    let (rs, t) = (ne[r as usize][1], ne[u as usize][0]);
    (rs != NONE && t != NONE).then_some([b, rs, t, l])
}

/// Tries to cancel pairs of opposite singularities: the transitions are changed along the
/// shortest path of cells between the two (which moves one unit of loop sum from one
/// cell to the other, removing both), the crosses re-solved, and the change kept only when
/// E_angle decreases. Spurious dipoles are left by the greedy order near strongly
/// foreshortened stroke crossings; a genuine singularity pair costs less than its removal
/// and stays.
fn cancel_dipoles(
    graph: &PixelGraph,
    system: &mut AngleSystem,
    p: &mut Vec<i32>,
    all: &[bool],
    params: &GreedyParams,
    crosses: &mut Vec<Cross>,
    report: &mut GreedyReport,
) -> Result<()> {
    const MAX_TRIES: usize = 32;
    let mut energy = system.model.energy_at(&system.model.vars.values.clone());
    let mut rejected: Vec<(u32, u32)> = Vec::new();
    for _ in 0..MAX_TRIES {
        let cells: Vec<(u32, i32)> = (0..graph.n_nodes() as u32)
            .filter_map(|i| cell_sum(graph, p, i).filter(|&s| s != 0).map(|s| (i, s)))
            .collect();
        // The closest opposite pair not yet rejected.
        let mut best: Option<(usize, u32, u32)> = None;
        for (a, &(ia, sa)) in cells.iter().enumerate() {
            for &(ib, sb) in &cells[a + 1..] {
                if sa != -sb || rejected.contains(&(ia, ib)) {
                    continue;
                }
                let (pa, pb) = (graph.pixel(ia), graph.pixel(ib));
                let d = pa[0].abs_diff(pb[0]) as usize + pa[1].abs_diff(pb[1]) as usize;
                if d <= params.dipole_radius && best.is_none_or(|b| d < b.0) {
                    best = Some((d, ia, ib));
                }
            }
        }
        // Otherwise the singularity closest to the mask border, pushed out through it.
        let (from, flips) = match best {
            Some((_, from, to)) => {
                let s = cell_sum(graph, p, from).unwrap_or(0).signum();
                let Some(path) = cell_path(graph, from, to, params.dipole_radius * 4) else {
                    rejected.push((from, to));
                    continue;
                };
                (from, path_flips(graph, &path, s))
            }
            None => {
                let lone = cells
                    .iter()
                    .filter(|(i, _)| !rejected.contains(&(*i, NONE)))
                    .filter_map(|&(i, s)| {
                        path_to_border(graph, i, params.dipole_radius).map(|f| (f, i, s))
                    })
                    .min_by_key(|(f, i, _)| (f.0.len(), *i));
                let Some(((path, edge, last_delta), i, s)) = lone else {
                    break;
                };
                let mut flips = path_flips(graph, &path, s.signum());
                flips.push((edge, last_delta * s.signum()));
                (i, flips)
            }
        };
        let to = if best.is_some() {
            best.map(|b| b.2).unwrap_or(NONE)
        } else {
            NONE
        };
        report.dipoles_tried += 1;
        let saved_p = p.clone();
        let saved_x = crosses.clone();
        let saved_values = system.model.vars.values.clone();
        for (edge, delta) in flips {
            p[edge as usize] += delta;
        }
        system.solve(graph, p, all, params.final_solve, crosses)?;
        polish(graph, system, p, all, params, crosses)?;
        let e_new = system.model.energy_at(&system.model.vars.values.clone());
        if e_new < energy - 1e-9 {
            energy = e_new;
            report.dipoles_cancelled += 1;
        } else {
            *p = saved_p;
            *crosses = saved_x;
            system.restore(graph, p, all, saved_values);
            rejected.push((from, to));
        }
    }
    Ok(())
}

/// Shortest path of complete cells from `from` to a cell with an edge on the mask border
/// (an edge whose cell on the other side is incomplete), within `radius` cells. Returns
/// the path, that border edge, and the change of its p (per unit of the loop sum's sign)
/// that removes the loop sum from the last cell.
fn path_to_border(graph: &PixelGraph, from: u32, radius: usize) -> Option<(Vec<u32>, u32, i32)> {
    let nb = graph.neighbours();
    let mut prev = std::collections::HashMap::new();
    let mut queue = VecDeque::from([(from, 0usize)]);
    prev.insert(from, from);
    while let Some((c, depth)) = queue.pop_front() {
        // The cell's sides: [bottom, right, top, left] and the lower-left node of the cell
        // beyond each: below, right, above, left.
        let edges = cell_edges(graph, c)?;
        let beyond = [
            nb[c as usize][3],
            nb[c as usize][0],
            nb[c as usize][1],
            nb[c as usize][2],
        ];
        // Loop-sum signs of the sides: + bottom, + right, - top, - left.
        let delta = [-1, -1, 1, 1];
        for k in 0..4 {
            let open = beyond[k] == NONE || cell_edges(graph, beyond[k]).is_none();
            if open {
                let mut path = vec![c];
                let mut x = c;
                while x != from {
                    x = prev[&x];
                    path.push(x);
                }
                path.reverse();
                return Some((path, edges[k], delta[k]));
            }
        }
        if depth >= radius {
            continue;
        }
        for &m in &nb[c as usize] {
            if m != NONE && !prev.contains_key(&m) && cell_edges(graph, m).is_some() {
                prev.insert(m, c);
                queue.push_back((m, depth + 1));
            }
        }
    }
    None
}

/// Shortest path of complete cells (by lower-left node) from `from` to `to`, breadth
/// first over the four neighbouring cells, at most `limit` cells long.
fn cell_path(graph: &PixelGraph, from: u32, to: u32, limit: usize) -> Option<Vec<u32>> {
    let complete = |i: u32| cell_edges(graph, i).is_some();
    let nb = graph.neighbours();
    let mut prev = std::collections::HashMap::new();
    let mut queue = VecDeque::from([(from, 0usize)]);
    prev.insert(from, from);
    while let Some((c, depth)) = queue.pop_front() {
        if c == to {
            let mut path = vec![to];
            let mut k = to;
            while k != from {
                k = prev[&k];
                path.push(k);
            }
            path.reverse();
            return Some(path);
        }
        if depth >= limit {
            continue;
        }
        for &m in &nb[c as usize] {
            if m != NONE && !prev.contains_key(&m) && complete(m) {
                prev.insert(m, c);
                queue.push_back((m, depth + 1));
            }
        }
    }
    None
}

/// The transition changes that move a loop sum of sign `s` along `path` (cells by their
/// lower-left node): crossing into the right cell changes the shared vertical edge by -s,
/// into the left cell by +s, into the upper cell the shared horizontal edge by +s, into
/// the lower cell by -s (derived from the loop orientation of [`cell_sum`]).
fn path_flips(graph: &PixelGraph, path: &[u32], s: i32) -> Vec<(u32, i32)> {
    let (nb, ne) = (graph.neighbours(), graph.node_edges());
    path.windows(2)
        .map(|w| {
            let (x, y) = (w[0] as usize, w[1]);
            if nb[x][0] == y {
                (ne[y as usize][1], -s) // Y right of X: Y's left side, the up edge of Y's node
            } else if nb[x][2] == y {
                (ne[x][1], s) // Y left of X: X's left side
            } else if nb[x][1] == y {
                (ne[y as usize][0], s) // Y above X: X's top, the right edge of Y's node
            } else {
                (ne[x][0], -s) // Y below X: X's bottom
            }
        })
        .collect()
}

/// Solves an Eq.-5-like `model` on `graph` (blocks "alpha" and "beta" of dim 1, every
/// term exposing [`crate::term::Term::cross_field`], exactly one of them coupling nodes
/// through transitions), writing the fixed transitions onto the graph's edges. Every
/// connected component must hold at least one anchor (stroke constraint). `ordering` gives
/// the final Cholesky solves their nested-dissection coordinates.
pub fn solve(
    graph: &mut PixelGraph,
    model: Model,
    params: &GreedyParams,
    ordering: Option<UnknownCoordinates>,
) -> Result<(Vec<Cross>, GreedyReport)> {
    solve_from(graph, model, params, ordering, None)
}

/// A start for the greedy phase in place of the forest (step 1): a cross per node and the
/// edges whose transitions are already decided (a coarse level's solution prolongated,
/// [`crate::pipeline::cross_field`]). The other edges are activated greedily as usual.
#[derive(Debug, Clone)]
pub struct GreedyStart {
    pub crosses: Vec<Cross>,
    /// Per edge: `Some(p)` fixes the edge's transition to p from the start.
    pub fixed: Vec<Option<i32>>,
}

/// [`solve`] from `start` instead of the forest initialization (`None`: the forest).
pub fn solve_from(
    graph: &mut PixelGraph,
    model: Model,
    params: &GreedyParams,
    ordering: Option<UnknownCoordinates>,
    start: Option<GreedyStart>,
) -> Result<(Vec<Cross>, GreedyReport)> {
    let t0 = Instant::now();
    let n = graph.n_nodes();
    let mut report = GreedyReport {
        nodes: n,
        edges: graph.n_edges(),
        ..Default::default()
    };
    let layout = cross_field_layout(&model, n)?;
    let anchors: Vec<(u32, f64)> = model
        .terms()
        .iter()
        .filter_map(|t| t.term.cross_field())
        .flat_map(|t| t.anchors())
        .collect();
    if anchors.is_empty() {
        return Err(Error::solver("cross_field", "no stroke constraint"));
    }
    let graph_ro: &PixelGraph = graph;
    let mut state = match start {
        Some(start) => started_state(graph_ro, layout, start, &mut report)?,
        None => forest_state(graph_ro, layout, &anchors, &mut report)?,
    };
    report
        .seconds
        .insert("forest".into(), t0.elapsed().as_secs_f64());
    // 2. Greedy activation.
    let t = Instant::now();
    let mut system = AngleSystem::new(
        graph_ro,
        model,
        layout,
        ordering,
        params,
        &state.p,
        &state.active,
    );
    // The model's terms for the local updates and activation costs.
    let mut terms = system.local_terms();
    let mut heap: MinHeap<(u64, u32)> = MinHeap::new();
    for e in 0..graph_ro.n_edges() as u32 {
        if !state.active[e as usize] {
            heap.push((state.cost(&terms, e).1.to_bits(), e));
        }
    }
    let undetermined = heap.len();
    let step = ((undetermined as f64 * params.global_solve_fraction).ceil() as usize).max(1);
    let mut next_global = step;
    let mut cost_since_global = 0.0;
    let mut cost_of_batch = 0.0;
    let mut changed = Vec::new();
    let mut batch: Vec<u32> = Vec::with_capacity(params.batch.max(1));
    while let Some((bits, e)) = heap.pop() {
        if state.active[e as usize] {
            continue;
        }
        let (p, cost) = state.cost(&terms, e);
        // Lazy re-evaluation: the cost may have grown since it was queued.
        if cost > f64::from_bits(bits) + 1e-12 {
            if let Some((top, _)) = heap.peek() {
                if cost > f64::from_bits(*top) {
                    heap.push((cost.to_bits(), e));
                    continue;
                }
            }
        }
        state.active[e as usize] = true;
        state.p[e as usize] = p;
        report.greedy_activations += 1;
        cost_since_global += cost;
        cost_of_batch += cost;
        batch.push(e);
        if batch.len() < params.batch.max(1) && !heap.is_empty() {
            continue;
        }
        let seeds: Vec<u32> = batch
            .iter()
            .flat_map(|&b| graph_ro.edges()[b as usize])
            .collect();
        batch.clear();
        changed.clear();
        // Cheap activations barely move the solution: propagate them coarsely.
        let tol = if cost_of_batch >= params.fine_update_cost {
            params.local_tol
        } else {
            params.coarse_local_tol
        };
        cost_of_batch = 0.0;
        let (updates, capped) =
            state.local_update(&terms, &seeds, params.local_max_updates, tol, &mut changed);
        report.local_updates += updates;
        report.local_cap_hits += capped as usize;
        if report.greedy_activations >= next_global
            && cost_since_global > params.global_cost_budget
            && report.greedy_activations < undetermined
        {
            next_global = report.greedy_activations + step;
            cost_since_global = 0.0;
            system.solve(
                graph_ro,
                &state.p,
                &state.active,
                params.intermediate,
                &mut state.crosses,
            )?;
            // The solve rebuilt the coupling term.
            terms = system.local_terms();
            report.global_solves += 1;
            changed.clear();
            changed.extend(0..n as u32);
        }
        // Costs of undetermined edges next to moved nodes changed: queue fresh entries.
        for &k in &changed {
            for &e2 in &graph_ro.node_edges()[k as usize] {
                if e2 != NONE && !state.active[e2 as usize] {
                    heap.push((state.cost(&terms, e2).1.to_bits(), e2));
                }
            }
        }
    }
    report
        .seconds
        .insert("greedy".into(), t.elapsed().as_secs_f64());
    let mut crosses = std::mem::take(&mut state.crosses);
    let p = std::mem::take(&mut state.p);
    drop(state);
    // 3. Final solve with every transition fixed, then polishing.
    let t = Instant::now();
    let all = vec![true; graph.n_edges()];
    let mut p = p;
    system.solve(graph, &p, &all, params.final_solve, &mut crosses)?;
    report.polish_switches += polish(graph, &mut system, &mut p, &all, params, &mut crosses)?;
    if params.dipole_radius > 0 {
        cancel_dipoles(
            graph,
            &mut system,
            &mut p,
            &all,
            params,
            &mut crosses,
            &mut report,
        )?;
    }
    for (e, &pe) in p.iter().enumerate() {
        graph.set_transition(e as u32, Transition { p: pe, fixed: true });
    }
    report
        .seconds
        .insert("final".into(), t.elapsed().as_secs_f64());
    report.energy = system.model.energies();
    report.multigrid_fallbacks = system.multigrid_fallbacks;
    report
        .seconds
        .insert("total".into(), t0.elapsed().as_secs_f64());
    Ok((crosses, report))
}

/// Step 1, the forest initialization (module docs): every node takes the cross of its
/// nearest anchor, edges between nodes of the same tree are fixed at p = 0.
fn forest_state<'a>(
    graph: &'a PixelGraph,
    layout: Layout,
    anchors: &[(u32, f64)],
    report: &mut GreedyReport,
) -> Result<State<'a>> {
    let n = graph.n_nodes();
    // 1. Forest: multi-source BFS from the anchors in their order.
    let mut root = vec![NONE; n];
    let mut queue = VecDeque::new();
    for (k, &(node, _)) in anchors.iter().enumerate() {
        if root[node as usize] == NONE {
            root[node as usize] = k as u32;
            queue.push_back(node);
        }
    }
    while let Some(i) = queue.pop_front() {
        for &m in &graph.neighbours()[i as usize] {
            if m != NONE && root[m as usize] == NONE {
                root[m as usize] = root[i as usize];
                queue.push_back(m);
            }
        }
    }
    if let Some(orphan) = root.iter().position(|&r| r == NONE) {
        let [col, row] = graph.pixel(orphan as u32);
        return Err(Error::solver(
            "cross_field",
            format!("pixel [{col}, {row}] is in a patch without any stroke constraint"),
        ));
    }
    let crosses: Vec<Cross> = root
        .iter()
        .map(|&r| Cross {
            alpha: anchors[r as usize].1,
            beta: 0.0,
        })
        .collect();
    let mut state = State {
        graph: graph,
        alpha: layout.alpha,
        beta: layout.beta,
        crosses,
        active: vec![false; graph.n_edges()],
        p: vec![0; graph.n_edges()],
        queued: vec![false; n],
    };
    for (e, &[i, j]) in graph.edges().iter().enumerate() {
        if root[i as usize] == root[j as usize] {
            state.active[e] = true;
            report.forest_edges += 1;
        }
    }
    Ok(state)
}

/// The greedy phase's state from a given start: its crosses, and its fixed edges active.
fn started_state<'a>(
    graph: &'a PixelGraph,
    layout: Layout,
    start: GreedyStart,
    report: &mut GreedyReport,
) -> Result<State<'a>> {
    let n = graph.n_nodes();
    if start.crosses.len() != n || start.fixed.len() != graph.n_edges() {
        return Err(Error::solver(
            "cross_field",
            format!(
                "the start has {} crosses and {} edges, the graph {n} nodes and {} edges",
                start.crosses.len(),
                start.fixed.len(),
                graph.n_edges()
            ),
        ));
    }
    let mut state = State {
        graph: graph,
        alpha: layout.alpha,
        beta: layout.beta,
        crosses: start.crosses,
        active: vec![false; graph.n_edges()],
        p: vec![0; graph.n_edges()],
        queued: vec![false; n],
    };
    for (e, fixed) in start.fixed.iter().enumerate() {
        if let Some(p) = *fixed {
            state.active[e] = true;
            state.p[e] = p;
            report.forest_edges += 1;
        }
    }
    Ok(state)
}
