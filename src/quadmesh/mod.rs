//! Quad meshes from a finished run (Fig. 23): integer-grid extraction
//! ([`crate::param::extract_quads`]) from the run's own texture coordinates, or from a
//! parametrization re-solved at another spacing, or from the orthogonal counterpart of the
//! run's cross ([`orthogonal`]), with the measures of Fig. 23's comparison ([`measures`]).
//!
//! The cross is the one the run parametrized: the combed 3D cross of `field3d.npy` made
//! unit in 3D and projected ([`crate::param::foreshortened_uv`]), so a texture unit spans
//! `spacing` pixels where the surface faces the viewer and proportionally fewer where it is
//! foreshortened (texture cells of equal 3D size, the paper's convention).

pub mod measures;
pub mod orthogonal;
pub mod run_folder;

pub use measures::{
    edge_direction_error, flowline_smoothness, skew_error, AngleStats, FlowlineSmoothness,
    SkewError,
};
pub use orthogonal::{orthogonal_cross, orthogonal_field};
pub use run_folder::{graph_from_transitions, read_run, transitions_array, RunField};

use crate::domain::{triangles, PixelGraph, PixelTriangle, NONE};
use crate::error::{Error, Result};
use crate::param::quads::node_near;
use crate::param::{
    extract_quads, foreshortened_uv, parametrize, Combing, ParamParams, Parametrization, QuadMesh,
    QuadReport,
};
use crate::record::StageRecord;
use petgraph::unionfind::UnionFind;
use serde::Serialize;

/// Two spacings closer than this (pixels) are the same: the run's st.npy is used as is.
pub const SAME_SPACING_PX: f64 = 1e-9;

/// What to mesh.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QuadOptions {
    /// Target quad edge length in pixels for a unit field vector; `None`: the run's
    /// `cell_px`.
    pub spacing_px: Option<f64>,
    /// Mesh the orthogonal counterpart of the run's cross.
    pub orthogonal: bool,
}

/// Per-pixel ground truth of a synthetic scene: two image-space directions per pixel
/// ((H, W, 2) each, NaN where there are none), e.g. a scene's `gt/u.npy` and `gt/v.npy`.
#[derive(Debug, Clone)]
pub struct DirectionTruth {
    pub width: usize,
    pub height: usize,
    pub u: Vec<f32>,
    pub v: Vec<f32>,
}

impl DirectionTruth {
    /// The two directions at pixel [col, row], if there are any.
    pub fn directions_at(&self, col: usize, row: usize) -> Option<([f64; 2], [f64; 2])> {
        if col >= self.width || row >= self.height {
            return None;
        }
        let k = 2 * (row * self.width + col);
        let (u, v) = (
            [self.u[k] as f64, self.u[k + 1] as f64],
            [self.v[k] as f64, self.v[k + 1] as f64],
        );
        u.iter().chain(&v).all(|c| c.is_finite()).then_some((u, v))
    }

    /// The acute angle between the two directions at pixel [col, row], degrees.
    pub fn angle_at(&self, col: usize, row: usize) -> Option<f64> {
        let (u, v) = self.directions_at(col, row)?;
        let a = line_angle_deg(u, v);
        a.is_finite().then_some(a)
    }
}

/// The angle between two lines, degrees in [0, 90] (NaN if either vector vanishes).
pub fn line_angle_deg(a: [f64; 2], b: [f64; 2]) -> f64 {
    let c = (a[0] * b[0] + a[1] * b[1]).abs() / (a[0].hypot(a[1]) * b[0].hypot(b[1]));
    c.min(1.0).acos().to_degrees()
}

/// The quads.json record.
#[derive(Debug, Clone, Serialize)]
pub struct QuadsRecord {
    pub crate_version: &'static str,
    pub command: &'static str,
    /// "non-orthogonal" (the run's cross) or "orthogonal" (its closest orthogonal cross).
    pub cross: &'static str,
    /// "st.npy" (the run's own parametrization) or "re-solved" (E_param at `spacing_px`).
    pub source: &'static str,
    pub spacing_px: f64,
    pub run_cell_px: f64,
    pub nodes: usize,
    pub charts: usize,
    pub cut_edges: usize,
    pub singularities: usize,
    /// Counts and corner angles ([`QuadReport`]); `edge_field_angle_*` compares the edges
    /// with the cross that was parametrized (for `orthogonal`, the orthogonal one).
    pub quads: QuadReport,
    pub flowlines: FlowlineSmoothness,
    /// Against the run's own (non-orthogonal) field: alpha = angle between u and v at the
    /// node nearest the quad centre.
    pub skew_vs_field: SkewError,
    /// Against a scene's true image-space directions (`--truth`), when given.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub skew_vs_truth: Option<SkewError>,
    /// Angle between each quad edge and the nearer true direction at its midpoint
    /// (`--truth`): whether the flowlines follow the shape.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub edge_vs_truth: Option<AngleStats>,
}

/// A meshed run: the quads, the parametrization they come from and their record.
#[derive(Debug, Clone)]
pub struct MeshedRun {
    pub quads: QuadMesh,
    pub param: Parametrization,
    pub record: QuadsRecord,
}

/// The run's own parametrization rebuilt from `st` (flat per node): the graph's transitions
/// are combed, so the cut is where p' != 0, and the charts are the connected sets of
/// triangles off the cut, as [`crate::param::parametrize_with`] makes them.
pub fn parametrization_from_st(graph: &PixelGraph, st: &[f64]) -> Parametrization {
    let n = graph.n_nodes();
    let cut: Vec<bool> = (0..graph.n_edges() as u32)
        .map(|e| graph.transition(e).p.rem_euclid(4) != 0)
        .collect();
    let all = triangles(graph);
    let total = all.len();
    let kept: Vec<PixelTriangle> = all
        .into_iter()
        .filter(|t| t.edges.iter().all(|&e| !cut[e as usize]))
        .collect();
    let mut uf = UnionFind::<u32>::new(n);
    let mut in_triangle = vec![false; n];
    for t in &kept {
        uf.union(t.nodes[0], t.nodes[1]);
        uf.union(t.nodes[0], t.nodes[2]);
        t.nodes.iter().for_each(|&k| in_triangle[k as usize] = true);
    }
    let (mut chart_of_root, mut chart_of_node, mut charts) = (vec![NONE; n], vec![NONE; n], 0);
    for k in 0..n {
        if in_triangle[k] {
            let root = uf.find(k as u32) as usize;
            if chart_of_root[root] == NONE {
                chart_of_root[root] = charts;
                charts += 1;
            }
            chart_of_node[k] = chart_of_root[root];
        }
    }
    Parametrization {
        st: st.to_vec(),
        combing: Combing {
            rotation: vec![0; n],
            cut,
        },
        triangles_cut: total - kept.len(),
        triangles: kept,
        charts: charts as usize,
        chart_of_node,
        filled_nodes: 0,
        record: StageRecord {
            name: "param (st.npy)".into(),
            ..Default::default()
        },
    }
}

/// Extent (largest side, pixels) of the nodes' bounding box in the field's frame.
fn node_extent(graph: &PixelGraph) -> f64 {
    let mut b = [[f64::INFINITY, f64::NEG_INFINITY]; 2];
    for k in 0..graph.n_nodes() as u32 {
        let [c, r] = graph.pixel(k);
        let p = graph.lattice.position(c as usize, r as usize, graph.height);
        for d in 0..2 {
            b[d] = [b[d][0].min(p[d]), b[d][1].max(p[d])];
        }
    }
    (b[0][1] - b[0][0]).max(b[1][1] - b[1][0])
}

/// Pixel [col, row] of a point of the field's frame (nearest lattice point), if in the image.
pub fn pixel_of(graph: &PixelGraph, p: [f64; 2]) -> Option<(usize, usize)> {
    let [a, c] = graph.lattice.a1;
    let [b, d] = graph.lattice.a2;
    let det = a * d - b * c;
    let i = ((d * p[0] - b * p[1]) / det).round();
    let j = ((-c * p[0] + a * p[1]) / det).round();
    (i >= 0.0 && j >= 0.0 && (i as usize) < graph.width && (j as usize) < graph.height)
        .then(|| (i as usize, graph.height - 1 - j as usize))
}

/// Meshes `run` as `options` ask (module docs); `truth` adds the skewness against a scene's
/// true directions. Errors (one line) on a spacing that is not a positive number or that no
/// quad fits.
pub fn mesh_run(
    run: &RunField,
    options: &QuadOptions,
    truth: Option<&DirectionTruth>,
) -> Result<MeshedRun> {
    let graph = &run.graph;
    let spacing = options.spacing_px.unwrap_or(run.cell_px);
    if !(spacing.is_finite() && spacing > 0.0) {
        return Err(Error::input(format!(
            "--spacing {spacing}: expected a positive number of pixels"
        )));
    }
    let extent = node_extent(graph);
    if spacing > extent {
        return Err(Error::input(format!(
            "--spacing {spacing} px is larger than the mask ({extent} px across): no quad fits; choose a smaller spacing"
        )));
    }
    if let Some(t) = truth {
        if (t.width, t.height) != (graph.width, graph.height) {
            return Err(Error::input(format!(
                "--truth: the scene is {}x{} but the run {}x{}",
                t.width, t.height, graph.width, graph.height
            )));
        }
    }
    let (fu, fv) = foreshortened_uv(&run.uu, &run.vv);
    let (mu, mv) = if options.orthogonal {
        orthogonal_field(&fu, &fv)
    } else {
        (fu.clone(), fv.clone())
    };
    let use_st = !options.orthogonal && (spacing - run.cell_px).abs() <= SAME_SPACING_PX;
    let param = if use_st {
        parametrization_from_st(graph, &run.st)
    } else {
        let params = ParamParams {
            cell_px: spacing,
            ..Default::default()
        };
        parametrize(graph, &mu, &mv, &params)?
    };
    let quads = extract_quads(graph, &param, &mu, &mv)?;
    if quads.mesh.faces.is_empty() {
        return Err(Error::input(format!(
            "no quad of --spacing {spacing} px fits in the mask's charts ({} charts, {} nodes): choose a smaller spacing",
            param.charts,
            graph.n_nodes()
        )));
    }
    let flowlines = flowline_smoothness(&quads.mesh, &quads.vertex_st);
    let skew_vs_field = skew_error(&quads.mesh, |centre| {
        let k = node_near(graph, centre)? as usize;
        let a = line_angle_deg([fu[2 * k], fu[2 * k + 1]], [fv[2 * k], fv[2 * k + 1]]);
        a.is_finite().then_some(a)
    });
    let skew_vs_truth = truth.map(|t| {
        skew_error(&quads.mesh, |centre| {
            let (c, r) = pixel_of(graph, centre)?;
            t.angle_at(c, r)
        })
    });
    let edge_vs_truth = truth.map(|t| {
        edge_direction_error(&quads.mesh, |mid| {
            let (c, r) = pixel_of(graph, mid)?;
            t.directions_at(c, r)
        })
    });
    let record = QuadsRecord {
        crate_version: env!("CARGO_PKG_VERSION"),
        command: "quads",
        cross: if options.orthogonal {
            "orthogonal"
        } else {
            "non-orthogonal"
        },
        source: if use_st { "st.npy" } else { "re-solved" },
        spacing_px: spacing,
        run_cell_px: run.cell_px,
        nodes: graph.n_nodes(),
        charts: param.charts,
        cut_edges: param.combing.n_cut(),
        singularities: run.singularities.len(),
        quads: quads.report.clone(),
        flowlines,
        skew_vs_field,
        skew_vs_truth,
        edge_vs_truth,
    };
    Ok(MeshedRun {
        quads,
        param,
        record,
    })
}
