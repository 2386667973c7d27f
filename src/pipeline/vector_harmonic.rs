//! The harmonic vector-field baseline: min_u E_h(u) + w E_strokes(u) in vector form, with
//! no transition functions (Sec. 5.1, the energy the paper improves on). A linear
//! least-squares problem, solved in one step.

use crate::assembler::Assembler;
use crate::domain::PixelGraph;
use crate::error::Result;
use crate::model::Model;
use crate::record::StageRecord;
use crate::solvers::{LinearMethod, LinearSolver};
use crate::terms::vector_strokes::StrokeConstraint;
use crate::terms::{Harmonic, VectorStrokes};
use crate::variables::Variables;
use std::time::Instant;

/// Weight of the stroke term relative to E_h (Eq. 5 balances them equally: 1).
pub const W_STROKES_HARMONIC: f64 = 1.0;

/// Parameters of the baseline.
#[derive(Debug, Clone, Copy)]
pub struct HarmonicParams {
    pub w_strokes: f64,
    pub linear: LinearMethod,
}

/// Relative residual at which the default AMG-preconditioned CG stops.
pub const HARMONIC_PCG_TOL: f64 = 1e-8;

impl Default for HarmonicParams {
    /// AMG-preconditioned CG: the E_h + E_strokes system is the SPD Laplacian-like matrix
    /// smoothed aggregation is made for, and on the 900x800 benchmark its setup + solve
    /// beats ordering + factorizing (see the note in benches/harmonic.rs).
    fn default() -> Self {
        HarmonicParams {
            w_strokes: W_STROKES_HARMONIC,
            linear: LinearMethod::AmgPcg {
                tol: HARMONIC_PCG_TOL,
                max_iters: 1000,
            },
        }
    }
}

/// The solved field (one 2-vector per node) and what the stage did.
pub struct HarmonicBaseline {
    pub u: Vec<f64>,
    pub record: StageRecord,
}

/// Builds the model E_h + w E_strokes over `graph` and solves it.
pub fn harmonic_vector_field(
    graph: &PixelGraph,
    constraints: &[StrokeConstraint],
    params: &HarmonicParams,
) -> Result<HarmonicBaseline> {
    let t0 = Instant::now();
    let mut vars = Variables::new(graph.n_nodes());
    let u = vars.add_block("u", 2);
    let mut model = Model::new(vars);
    model.add_term(1.0, Harmonic::new(graph, u));
    model.add_term(params.w_strokes, VectorStrokes::new(u, constraints));
    let energy_before = model.energies();
    let t = Instant::now();
    let mut assembler = Assembler::new(&model);
    let pattern_s = t.elapsed().as_secs_f64();
    let mut solver = LinearSolver::new(params.linear);
    let (coords, class) =
        crate::variables::unknown_pixels(graph, &model.vars, assembler.free_vars());
    solver.cholesky.set_coordinates(coords, class);
    let t = Instant::now();
    let x = model.vars.values.clone();
    assembler.assemble(&model, &x);
    let fill_s = t.elapsed().as_secs_f64();
    let rhs: Vec<f64> = assembler.gradient().iter().map(|g| -g).collect();
    let (dx, report) = solver
        .solve(assembler.pattern(), assembler.matrix(), &rhs)
        .map_err(|e| crate::Error::solver("vector_harmonic", e.to_string()))?;
    assembler.add_step(&mut model.vars.values, &dx);
    let mut record = StageRecord {
        name: "vector_harmonic".into(),
        solver: params.linear.name().into(),
        unknowns: assembler.n_free(),
        energy_before,
        energy_after: model.energies(),
        iterations: report.pcg.map_or(1, |p| p.iterations as u64),
        seconds: Default::default(),
        ..Default::default()
    };
    for (k, v) in [
        ("pattern", pattern_s),
        ("fill", fill_s),
        ("factor", report.factor_seconds),
        ("solve", report.solve_seconds),
        ("total", t0.elapsed().as_secs_f64()),
    ] {
        record.seconds.insert(k.into(), v);
    }
    Ok(HarmonicBaseline {
        u: model.vars.block_values(u).to_vec(),
        record,
    })
}

/// Runs the baseline from loaded inputs and writes `u.npy`, `field.png` and `run.json`
/// into `out` (which must exist and be writable). `background` is the RGB picture drawn
/// under the field glyphs (the sketch, or the mask).
pub fn run_to_folder(
    mask: &crate::domain::Mask,
    theta: &[f64],
    background: &[[f32; 3]],
    params: &HarmonicParams,
    out: &std::path::Path,
    mut record: crate::pipeline::RunRecord,
) -> Result<crate::pipeline::RunRecord> {
    use crate::{io, memory, pipeline::inputs, progress::StageProgress, render::glyphs};
    memory::check(
        &format!("harmonic stage on {} masked pixels", mask.count()),
        mask.count() as u64 * memory::HARMONIC_BYTES_PER_PIXEL,
    )?;
    let full = PixelGraph::new(mask);
    let nodes: Vec<u32> = inputs::constraints_from_theta(&full, theta)
        .iter()
        .map(|c| c.node)
        .collect();
    let dropped = inputs::unconstrained_patches(&full, &nodes)?;
    for p in &dropped {
        crate::progress::note(&format!("warning: {p}"));
        record.warnings.push(p.to_string());
    }
    let graph = if dropped.is_empty() {
        full
    } else {
        let excluded = inputs::pixels_of_unconstrained(&full, &nodes);
        PixelGraph::build(mask, Some(&excluded), full.lattice)
    };
    let constraints = inputs::constraints_from_theta(&graph, theta);
    let progress = StageProgress::stage("vector_harmonic", "harmonic vector field");
    let result = harmonic_vector_field(&graph, &constraints, params)?;
    progress.done(&format!(
        "harmonic: {:.2} s",
        result.record.seconds.get("total").copied().unwrap_or(0.0)
    ));
    let u_img = crate::field::to_image_array(&graph, 2, &result.u);
    io::npy::write_f32(&out.join("u.npy"), &[graph.height, graph.width, 2], &u_img)?;
    let mut rgb = glyphs::faded_background(background);
    let field: Vec<[f32; 2]> = u_img.chunks(2).map(|c| [c[0], c[1]]).collect();
    glyphs::draw_segments(
        &mut rgb,
        graph.width,
        graph.height,
        &field,
        8,
        3.5,
        [200, 30, 30],
    );
    io::png::write_rgb8(&out.join("field.png"), graph.width, graph.height, &rgb)?;
    record.image_size = [graph.width, graph.height];
    record.masked_pixels = graph.n_nodes();
    record.constrained_pixels = constraints.len();
    record
        .parameters
        .insert("w_strokes".into(), params.w_strokes.into());
    record.parameters.insert(
        "linear_solver".into(),
        serde_json::to_value(params.linear).unwrap_or(serde_json::Value::Null),
    );
    record.stages.push(result.record);
    record.outputs = vec!["u.npy".into(), "field.png".into(), "run.json".into()];
    io::json::write_json(&out.join("run.json"), &record)?;
    Ok(record)
}
