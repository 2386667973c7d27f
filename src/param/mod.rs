//! Texture parametrization (Sec. 8, "Texture Mapping"): per-pixel coordinates (s, t) whose
//! differential maps the non-orthogonal cross to the texture axes,
//! [grad s, grad t]^T [u, v] ~ I_2 (E_param, [`crate::terms::ParamGradient`]).
//!
//! Steps:
//! 1. comb the cross field over a spanning tree ([`comb`]); the edges left with a nonzero
//!    transition are the cut;
//! 2. keep the grid triangles ([`crate::domain::triangles`]) whose two graph edges are not
//!    cut: their three crosses share one chart. A triangle across the cut gets no residual,
//!    so the two sides of a cut edge do not pull on each other: the cut is a seam where
//!    (s, t) may jump (the honest simple choice; the exact relation across a seam is the
//!    transition's rotation plus a translation, which E_param alone leaves free);
//! 3. minimize E_param over the triangles kept, one linear least-squares solve, with the
//!    first node of every connected set of kept triangles held at (0, 0) (E_param fixes
//!    (s, t) only up to a translation per such set);
//! 4. give nodes in no kept triangle (thin parts of the mask) the value their neighbour's
//!    cross predicts, walking breadth first from solved nodes.
//!
//! Lengths: a field vector of unit 3D length spans [`ParamParams::cell_px`] pixels of
//! texture per texture unit, i.e. the solver sees the cross scaled by `cell_px`. The paper
//! encodes foreshortening in the lengths of u and v; [`foreshortened_uv`] builds such
//! vectors from a lifted 3D cross.

pub mod alignment;
pub mod comb;
pub mod quads;

pub use alignment::{iso_line_alignment, AlignmentStats};
pub use comb::{comb, combed_frames, Combing};
pub use quads::{extract_quads, quad_edge_alignment, QuadMesh, QuadReport};

use crate::assembler::Assembler;
use crate::domain::{triangles, PixelGraph, PixelTriangle, NONE};
use crate::error::{Error, Result};
use crate::model::{Model, TermEnergy, TermId};
use crate::record::StageRecord;
use crate::solvers::{Amg, AmgHints, AmgParams, LinearMethod, Pcg, SparseCholesky};
use crate::sparse::Pattern;
use crate::term_kind::{ParamData, StageContext, StageModel, StageTerm};
use crate::variables::Variables;
use petgraph::unionfind::UnionFind;
use std::collections::VecDeque;
use std::path::Path;
use std::time::Instant;

/// Default texture period: pixels per texture unit along a field vector of unit length.
pub const DEFAULT_CELL_PX: f64 = 16.0;
/// Relative residual for CG when [`ParamParams::linear`] asks for it: well below what a
/// texture can show (s, t of a few hundred units, errors far below a pixel).
pub const PARAM_PCG_TOL: f64 = 1e-9;
/// A cross whose two vectors span less than this (|det [u v]|, after scaling) predicts no
/// step when filling nodes outside every triangle.
pub const MIN_FRAME_DET: f64 = 1e-9;

crate::linear_word!(param_linear, super::PARAM_PCG_TOL, 2000);

/// Settings of the parametrization: the spec's `solver` table of the param stage.
#[derive(Debug, Clone, Copy, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ParamParams {
    /// Pixels per texture unit for a field vector of unit length (see the module docs).
    pub cell_px: f64,
    #[serde(with = "param_linear")]
    pub linear: LinearMethod,
}

impl ParamParams {
    /// One line per setting, for `bendfield energies` and docs/spec_reference.md.
    pub const DOCS: &'static [(&'static str, &'static str)] = &[
        (
            "cell_px",
            "pixels of texture per texture unit for a field vector of unit 3D length",
        ),
        (
            "linear",
            "linear solver of the one matrix shared by s and t: cholesky, pcg or amg (CG to 1e-9)",
        ),
    ];
}

impl Default for ParamParams {
    /// [`DEFAULT_CELL_PX`]; sparse Cholesky. The matrix has one unknown per pixel and is
    /// shared by s and t, so one factorization serves both; on the 900x773 cylinder of
    /// `benches/param.rs` (161k nodes) that took 0.44 s against 1.4-1.5 s for AMG setup
    /// plus two CG solves (68-95 iterations at tolerances 1e-6 to 1e-9).
    fn default() -> Self {
        ParamParams {
            cell_px: DEFAULT_CELL_PX,
            linear: LinearMethod::Cholesky,
        }
    }
}

/// The solved parametrization.
#[derive(Debug, Clone)]
pub struct Parametrization {
    /// (s, t) per node, flat: st[2 k], st[2 k + 1].
    pub st: Vec<f64>,
    pub combing: Combing,
    /// Triangles that carry E_param residuals (all three nodes in one chart).
    pub triangles: Vec<PixelTriangle>,
    /// Triangles left out because one of their edges is cut.
    pub triangles_cut: usize,
    /// Connected sets of kept triangles (each has its own translation).
    pub charts: usize,
    /// Per node, the chart (0..charts) of the kept triangles it belongs to, [`NONE`] for
    /// nodes in none (those filled from a neighbour).
    pub chart_of_node: Vec<u32>,
    /// Nodes in no kept triangle, filled from a neighbour.
    pub filled_nodes: usize,
    pub record: StageRecord,
}

/// Image-plane vectors whose lengths carry foreshortening: the lifted 3D cross (U, V) per
/// node normalized to unit 3D length, then projected (x, y). Flat (x, y) per node.
pub fn foreshortened_uv(uu: &[[f64; 3]], vv: &[[f64; 3]]) -> (Vec<f64>, Vec<f64>) {
    let proj = |w: &[[f64; 3]]| {
        w.iter()
            .flat_map(|a| {
                let l = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
                if l.is_finite() && l > 1e-12 {
                    [a[0] / l, a[1] / l]
                } else {
                    [0.0, 0.0]
                }
            })
            .collect()
    };
    (proj(uu), proj(vv))
}

fn check_inputs(graph: &PixelGraph, u: &[f64], v: &[f64], params: &ParamParams) -> Result<()> {
    let n = graph.n_nodes();
    if u.len() != 2 * n || v.len() != 2 * n {
        return Err(Error::input(format!(
            "parametrization: u and v need 2 values per node ({} nodes), got {} and {}",
            n,
            u.len(),
            v.len()
        )));
    }
    if !(params.cell_px.is_finite() && params.cell_px > 0.0) {
        return Err(Error::input(format!(
            "parametrization: cell size {} px must be positive",
            params.cell_px
        )));
    }
    if let Some(k) = (0..n)
        .find(|&k| !(u[2 * k..2 * k + 2].iter().chain(&v[2 * k..2 * k + 2])).all(|c| c.is_finite()))
    {
        let [c, r] = graph.pixel(k as u32);
        return Err(Error::input(format!(
            "parametrization: the cross at pixel [{c}, {r}] is not finite"
        )));
    }
    Ok(())
}

/// Minimizes E_param for the 2D cross (u, v) over `graph` (flat (x, y) per node, in the
/// node's chart; the graph's transitions relate neighbouring charts). See the module docs.
pub fn parametrize(
    graph: &PixelGraph,
    u: &[f64],
    v: &[f64],
    params: &ParamParams,
) -> Result<Parametrization> {
    let terms = StageModel {
        terms: vec![StageTerm::of(crate::terms::param::KIND, 1.0)],
        constraints: Vec::new(),
    };
    parametrize_with(graph, u, v, params, &terms)
}

/// [`parametrize`] with the terms of a spec's param stage over the block `st`: each term
/// is built once per texture coordinate (its kind reads [`ParamData::coordinate`]); the
/// terms must give s and t the same normal matrix, which is factored once.
pub fn parametrize_with(
    graph: &PixelGraph,
    u: &[f64],
    v: &[f64],
    params: &ParamParams,
    terms: &StageModel,
) -> Result<Parametrization> {
    let t0 = Instant::now();
    check_inputs(graph, u, v, params)?;
    let n = graph.n_nodes();
    let combing = comb(graph);
    let frames: Vec<([f64; 2], [f64; 2])> = combed_frames(&combing, u, v)
        .into_iter()
        .map(|(a, b)| (a.map(|c| c * params.cell_px), b.map(|c| c * params.cell_px)))
        .collect();
    let all = triangles(graph);
    let total = all.len();
    let kept: Vec<PixelTriangle> = all
        .into_iter()
        .filter(|t| t.edges.iter().all(|&e| !combing.cut[e as usize]))
        .collect();
    // Charts: connected sets of kept triangles.
    let mut uf = UnionFind::<u32>::new(n);
    let mut in_triangle = vec![false; n];
    for t in &kept {
        uf.union(t.nodes[0], t.nodes[1]);
        uf.union(t.nodes[0], t.nodes[2]);
        t.nodes.iter().for_each(|&k| in_triangle[k as usize] = true);
    }
    // One texture coordinate per unknown: E_param's two terms (s and t) have the same
    // normal matrix, so it is assembled and factored once and solved for two right-hand
    // sides.
    let mut vars = Variables::new(n);
    let f = vars.add_block("st", 1);
    let mut chart_of_root = vec![NONE; n];
    let mut chart_of_node = vec![NONE; n];
    let mut charts = 0;
    for k in 0..n {
        let fix = if in_triangle[k] {
            let root = uf.find(k as u32) as usize;
            let first = chart_of_root[root] == NONE;
            if first {
                chart_of_root[root] = charts as u32;
                charts += 1;
            }
            chart_of_node[k] = chart_of_root[root];
            first
        } else {
            true // outside every triangle: no residual reads it; filled below
        };
        if fix {
            vars.set_fixed(f.index(k as u32, 0), true);
        }
    }
    let mut model = Model::new(vars);
    let blocks = [("st", f)];
    let ctx = |coordinate: usize| StageContext {
        stage: "param",
        name: "",
        graph,
        blocks: &blocks,
        constraints: &[],
        u: &[],
        v: &[],
        normals: &[],
        param: Some(ParamData {
            triangles: &kept,
            frames: &frames,
            coordinate,
        }),
    };
    let ids: Vec<TermId> = terms
        .build_into(&mut model, &ctx(0))?
        .iter()
        .map(|b| b.id)
        .collect();
    let mut seconds = std::collections::BTreeMap::new();
    let mut lap = |name: &str, t: &mut Instant| {
        seconds.insert(name.to_string(), t.elapsed().as_secs_f64());
        *t = Instant::now();
    };
    let mut clock = Instant::now();
    let mut assembler = Assembler::new(&model);
    lap("pattern", &mut clock);
    // The terms for coordinate c (their data, not their pattern, depends on c).
    let rebuild = |model: &mut Model, c: usize| -> Result<()> {
        for (t, &id) in terms.terms.iter().zip(&ids) {
            let ctx = StageContext {
                name: &t.name,
                ..ctx(c)
            };
            model.replace_boxed(id, t.kind.build(&ctx, &t.params)?);
        }
        Ok(())
    };
    let zero = model.vars.values.clone();
    let mut rhs = [Vec::new(), Vec::new()];
    for c in 0..2 {
        if c == 1 {
            rebuild(&mut model, 1)?;
        }
        assembler.assemble(&model, &zero);
        rhs[c] = assembler.gradient().iter().map(|g| -g).collect();
    }
    lap("fill", &mut clock);
    let (coords, class) =
        crate::variables::unknown_pixels(graph, &model.vars, assembler.free_vars());
    let (steps, iterations) = solve_two(
        params.linear,
        assembler.pattern(),
        assembler.matrix(),
        &rhs,
        (coords, class),
    )?;
    lap("solve", &mut clock);
    let mut values = vec![0.0; 2 * n];
    let (mut energy_before, mut energy_after) = (Vec::new(), Vec::new());
    for c in 0..2 {
        let mut x = zero.clone();
        assembler.add_step(&mut x, &steps[c]);
        rebuild(&mut model, c)?;
        let named = |e: TermEnergy| TermEnergy {
            name: format!("{}_{}", e.name, ["s", "t"][c]),
            ..e
        };
        energy_before.extend(model.energies_at(&zero).into_iter().map(named));
        energy_after.extend(model.energies_at(&x).into_iter().map(named));
        for k in 0..n {
            values[2 * k + c] = x[k];
        }
    }
    lap("energies", &mut clock);
    let filled_nodes = fill_outside_triangles(graph, &frames, &in_triangle, &mut values);
    lap("fill_thin_parts", &mut clock);
    seconds.insert("total".into(), t0.elapsed().as_secs_f64());
    let record = StageRecord {
        name: "param".into(),
        solver: params.linear.name().into(),
        unknowns: assembler.n_free(),
        energy_before,
        energy_after,
        iterations,
        seconds,
        ..Default::default()
    };
    Ok(Parametrization {
        st: values,
        combing,
        triangles_cut: total - kept.len(),
        triangles: kept,
        charts,
        chart_of_node,
        filled_nodes,
        record,
    })
}

/// Solves A x_c = rhs_c for both coordinates from zero with one factorization (Cholesky)
/// or one hierarchy (AMG-PCG). Returns the steps and the iterations (summed over both).
fn solve_two(
    method: LinearMethod,
    pattern: &Pattern,
    values: &[f64],
    rhs: &[Vec<f64>; 2],
    (coords, class): (Vec<[f32; 2]>, Vec<u32>),
) -> Result<([Vec<f64>; 2], u64)> {
    let fail = |e: Error| Error::solver("param", e.to_string());
    let mut x = [vec![0.0; pattern.n], vec![0.0; pattern.n]];
    if pattern.n == 0 {
        return Ok((x, 0));
    }
    let mut iterations = 0;
    let mut check = |r: crate::solvers::PcgReport| {
        iterations += r.iterations as u64;
        if r.relative_residual.is_finite() {
            Ok(())
        } else {
            Err(Error::solver("param", "the CG residual is not finite"))
        }
    };
    match method {
        LinearMethod::Cholesky => {
            let mut chol = SparseCholesky::new();
            chol.set_coordinates(coords, class);
            chol.factorize(pattern, values).map_err(fail)?;
            for (xc, b) in x.iter_mut().zip(rhs) {
                xc.clone_from(b);
                chol.solve_in_place(xc).map_err(fail)?;
            }
            iterations = 1;
        }
        LinearMethod::Pcg { tol, max_iters } => {
            for (xc, b) in x.iter_mut().zip(rhs) {
                check(Pcg { tol, max_iters }.solve(pattern, values, b, xc))?;
            }
        }
        LinearMethod::Multigrid { .. } => {
            return Err(Error::solver(
                "param",
                "linear = \"multigrid\" is only for the bend2d stage",
            ));
        }
        LinearMethod::AmgPcg { tol, max_iters } => {
            let mut amg =
                Amg::with_hints(pattern, values, &AmgParams::default(), AmgHints::default())
                    .map_err(fail)?;
            for (xc, b) in x.iter_mut().zip(rhs) {
                check(amg.solve(&Pcg { tol, max_iters }, pattern, values, b, xc))?;
            }
        }
    }
    Ok((x, iterations))
}

/// The texture differential D = [u v]^{-1} of a (scaled, combed) cross, or `None` when the
/// cross is degenerate.
fn differential(f: ([f64; 2], [f64; 2])) -> Option<[[f64; 2]; 2]> {
    let ([a, c], [b, d]) = f; // [u v] = [[a, b], [c, d]]
    let det = a * d - b * c;
    (det.abs() > MIN_FRAME_DET).then(|| [[d / det, -b / det], [-c / det, a / det]])
}

/// Breadth-first from the nodes that have a solved value: a node outside every kept
/// triangle gets (s, t) of its neighbour plus D d, D its neighbour's differential and d
/// the lattice step between them. Returns how many nodes were filled.
fn fill_outside_triangles(
    graph: &PixelGraph,
    frames: &[([f64; 2], [f64; 2])],
    solved: &[bool],
    st: &mut [f64],
) -> usize {
    let (offsets, nbrs, _) = graph.csr();
    let mut known = solved.to_vec();
    // Seeds: solved nodes next to an unsolved one (most nodes have none).
    let mut queue: VecDeque<u32> = (0..graph.n_nodes() as u32)
        .filter(|&k| {
            let range = offsets[k as usize] as usize..offsets[k as usize + 1] as usize;
            known[k as usize] && nbrs[range].iter().any(|&b| !known[b as usize])
        })
        .collect();
    let mut filled = 0;
    let pos = |k: u32| {
        let [c, r] = graph.pixel(k);
        graph.lattice.position(c as usize, r as usize, graph.height)
    };
    while let Some(a) = queue.pop_front() {
        for k in offsets[a as usize] as usize..offsets[a as usize + 1] as usize {
            let b = nbrs[k];
            if b == NONE || known[b as usize] {
                continue;
            }
            let (pa, pb) = (pos(a), pos(b));
            let d = [pb[0] - pa[0], pb[1] - pa[1]];
            let step = differential(frames[a as usize]).map_or([0.0; 2], |m| {
                [
                    m[0][0] * d[0] + m[0][1] * d[1],
                    m[1][0] * d[0] + m[1][1] * d[1],
                ]
            });
            for c in 0..2 {
                st[2 * b as usize + c] = st[2 * a as usize + c] + step[c];
            }
            known[b as usize] = true;
            filled += 1;
            queue.push_back(b);
        }
    }
    filled
}

/// (s, t) as an (H, W, 2) float32 image array, NaN outside the graph (`st.npy`'s layout).
pub fn st_image(graph: &PixelGraph, st: &[f64]) -> Vec<f32> {
    crate::field::to_image_array(graph, 2, st)
}

/// Writes `st.npy` (H, W, 2), float32, NaN outside the graph, atomically.
pub fn write_st_npy(path: &Path, graph: &PixelGraph, st: &[f64]) -> Result<()> {
    if st.len() != 2 * graph.n_nodes() {
        return Err(Error::input(format!(
            "{}: {} values for {} nodes",
            path.display(),
            st.len(),
            graph.n_nodes()
        )));
    }
    crate::io::npy::write_f32(path, &[graph.height, graph.width, 2], &st_image(graph, st))
}
