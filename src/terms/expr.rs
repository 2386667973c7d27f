//! A term whose residuals are written as text ([`crate::expr`]) in a spec file, e.g.
//! `u_j.x - u.x; u_j.y - u.y; v_j.x - v.x; v_j.y - v.y` for E_h of Eq. 6, and
//! differentiated by forward autodiff ([`crate::term::AutoDiff`]).
//!
//! # Elements
//! - stencil `node`: one element per graph node i;
//! - stencil `edge`: one element per graph edge (i, j), j the right or upper neighbour of
//!   i ([`crate::stencil::Stencils::edges`]); i is the *center*.
//!
//! # Names
//! For every variable block of the stage (unknowns) and every fixed block (data):
//! dim 1: `alpha`; dim 2: `u.x`, `u.y`; dim 3: `.x .y .z`; higher: `.0 .1 ...`. A block
//! `z` of dim 2 (bend3d's (u_z, v_z)) also answers to `u_z` = `z.x` and `v_z` = `z.y`.
//! Stroke data of the center node: `theta` (stroke angle, 0 where none), `w_stroke`
//! (stroke weight, 0 where none), `has_stroke` (1 or 0); when a node is listed twice the
//! last constraint wins. `pi` is the constant.
//!
//! With the `edge` stencil every name has a neighbour twin with `_j` after the block
//! name (`u_j.x`, `z_j.y`, `u_z_j`, `alpha_j`, `theta_j`), and **neighbour values are
//! expressed in the center node's chart**: the edge's transition function brought from j
//! to i, T_q with q = -p_ij ([`crate::cross::transition::into_chart_of`]), exactly as the
//! built-in terms do:
//! - blocks `u` and `v` (both of dim 2, both unknowns or both fixed): the pair
//!   (u_j, v_j) becomes T_q(u_j, v_j) (q mod 4 = 1: (v, -u), 2: (-u, -v), 3: (-v, u));
//! - block `z` of dim 2: (u_z, v_z)_j is permuted the same way as a pair of scalars;
//! - block `alpha` of dim 1: alpha_j - p_ij pi/2; block `beta`: (-1)^p_ij beta_j
//!   (so `alpha - alpha_j` is the alpha residual of E_smooth, Eq. 5, up to sign);
//! - every other block (a lone `u` vector field, heights, parametrizations) and the
//!   stroke data are chart-free and read as stored.
//!
//! # Variables and weights
//! An element reads only the unknowns its residuals name, so the sparsity pattern is no
//! wider than the energy. With [`ExprSpec::split`] every residual is its own element
//! (element = stencil element * residuals + residual) reading only its own unknowns,
//! padded with repeats to the largest residual's count (zero Jacobian columns, no new
//! pattern entries). The weight scale (`none`, or `unit_area` = 1 / number of nodes as
//! the foreshortening term of Eq. 4) is *not* applied inside the residuals: whoever adds
//! the term multiplies its weight by [`ExprTerm::weight_scale`].

mod chart;
mod kind;
mod names;

pub use kind::{ExprKind, EXPR};

use crate::domain::PixelGraph;
use crate::expr::{compile, ExprError, Program};
use crate::term::{AutoDiff, Residual, Scalar};
use crate::terms::vector_strokes::StrokeConstraint;
use crate::variables::Block;
use chart::{charts, in_center_chart};
use names::{Names, Side, Source, StrokeData};

/// Which elements the term sums over.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StencilKind {
    Node,
    Edge,
}

impl StencilKind {
    /// `"node"` or `"edge"`.
    pub fn parse(word: &str) -> Option<Self> {
        match word {
            "node" => Some(StencilKind::Node),
            "edge" => Some(StencilKind::Edge),
            _ => None,
        }
    }
}

/// How the spec weight is scaled ([`ExprTerm::weight_scale`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum WeightScale {
    #[default]
    None,
    /// Divided by the number of nodes: the energy is an average per pixel.
    UnitArea,
}

impl WeightScale {
    /// `"none"` or `"unit_area"`.
    pub fn parse(word: &str) -> Option<Self> {
        match word {
            "none" => Some(WeightScale::None),
            "unit_area" => Some(WeightScale::UnitArea),
            _ => None,
        }
    }
}

/// Per-node data that is constant for the stage, named like a block (bend3d's fixed
/// image-plane parts `u`, `v`: `dim` 2, values as (x, y) pairs per node).
#[derive(Debug, Clone, Copy)]
pub struct FixedBlock<'a> {
    pub name: &'a str,
    pub dim: usize,
    pub values: &'a [f64],
}

/// What an expression term is built over: the stage's graph, unknown blocks, fixed data
/// and stroke constraints.
#[derive(Debug, Clone, Copy)]
pub struct ExprContext<'a> {
    pub graph: &'a PixelGraph,
    pub blocks: &'a [(&'a str, Block)],
    pub fixed: &'a [FixedBlock<'a>],
    pub strokes: &'a [StrokeConstraint],
}

/// The term's definition as a spec gives it.
#[derive(Debug, Clone, Copy)]
pub struct ExprSpec<'a> {
    pub name: &'a str,
    pub stencil: StencilKind,
    /// The residuals, separated by `;` or new lines.
    pub residuals: &'a str,
    pub scale: WeightScale,
    /// One element per (stencil element, residual), each reading only the unknowns of its
    /// residual: the sparsity of the built-in terms (CrossHarmonic splits E_h the same
    /// way), so prefer it. Off: one element per stencil element holding all residuals,
    /// which couples every unknown any residual reads.
    pub split: bool,
}

/// Local arity limit: far above any stencil of the stage blocks (8 for u, v on an edge).
const MAX_LOCAL: usize = 32;

/// A residual term compiled from text.
#[derive(Debug, Clone)]
pub struct ExprTerm {
    name: String,
    /// One program per part: per residual when split, else one with all residuals.
    parts: Vec<Program>,
    arity: usize,
    n_data: usize,
    /// Residuals written in the source.
    n_written: usize,
    /// Element e is part e % parts of stencil element e / parts.
    n_elements: usize,
    /// Global unknown of each local variable, element-major; a part reading fewer than
    /// `arity` unknowns is padded with repeats (their Jacobian columns are zero).
    vars: Vec<u32>,
    /// (sign, offset) applied to each local variable (neighbours into the center's chart),
    /// element-major; empty when all are the identity.
    affine_maps: Vec<[f64; 2]>,
    /// Per stencil element data, `n_data` each.
    data: Vec<f64>,
    /// [center, neighbour] nodes of each stencil element (neighbour = center for nodes).
    nodes: Vec<[u32; 2]>,
    weight_scale: f64,
}

impl ExprTerm {
    /// Compiles the residuals and lays out the elements. Errors point into
    /// `spec.residuals`; problems of the context (a name defined twice, too many
    /// unknowns) span the whole source.
    pub fn new(spec: &ExprSpec, ctx: &ExprContext) -> Result<Self, ExprError> {
        let whole = |msg: String| ExprError::new(0, spec.residuals.len(), msg);
        let graph = ctx.graph;
        let unknown: Vec<(&str, usize)> = ctx.blocks.iter().map(|(n, b)| (*n, b.dim)).collect();
        let fixed: Vec<(&str, usize)> = ctx.fixed.iter().map(|f| (f.name, f.dim)).collect();
        for f in ctx.fixed {
            if f.values.len() != f.dim * graph.n_nodes() {
                return Err(whole(format!(
                    "fixed data `{}` has {} values, expected {} per node",
                    f.name,
                    f.values.len(),
                    f.dim
                )));
            }
        }
        let pair_member = |list: &[(&str, usize)], name: &str| list.contains(&(name, 2));
        if (pair_member(&unknown, "u") && pair_member(&fixed, "v"))
            || (pair_member(&fixed, "u") && pair_member(&unknown, "v"))
        {
            // The transition mixes u and v, so half of the pair cannot be data.
            return Err(whole(
                "blocks u and v must both be unknowns or both be fixed".to_string(),
            ));
        }
        let (unknown_charts, fixed_charts) = (charts(&unknown), charts(&fixed));

        let names = Names::new(spec.stencil, &unknown, &fixed).map_err(whole)?;
        let mut program = compile(spec.residuals, &names.scope)?;
        let n_written = program.n_residuals();
        let used_data: Vec<(Side, Source)> = program
            .compact_data()
            .iter()
            .map(|&k| names.data(k))
            .collect();
        let mut parts = if spec.split {
            program.split()
        } else {
            vec![program]
        };
        let part_vars: Vec<Vec<(Side, Source)>> = parts
            .iter_mut()
            .map(|p| p.compact_vars().iter().map(|&k| names.var(k)).collect())
            .collect();
        let arity = part_vars.iter().map(Vec::len).max().unwrap_or(0);
        if arity > MAX_LOCAL || parts[0].n_residuals() > MAX_LOCAL {
            return Err(whole(format!(
                "term {} reads {arity} unknowns in one element and has {} residuals there; \
                 at most {MAX_LOCAL} each",
                spec.name,
                parts[0].n_residuals()
            )));
        }

        let nodes: Vec<[u32; 2]> = match spec.stencil {
            StencilKind::Node => (0..graph.n_nodes() as u32).map(|i| [i, i]).collect(),
            StencilKind::Edge => graph.edges().to_vec(),
        };
        let p: Vec<i32> = match spec.stencil {
            StencilKind::Node => vec![0; nodes.len()],
            StencilKind::Edge => graph.transitions(),
        };
        let strokes = StrokeData::new(graph.n_nodes(), ctx.strokes);

        let n_local = nodes.len() * parts.len() * arity;
        let mut vars = Vec::with_capacity(n_local);
        let mut affine_maps = Vec::with_capacity(n_local);
        let mut data = Vec::with_capacity(nodes.len() * used_data.len());
        for (e, &[i, j]) in nodes.iter().enumerate() {
            // Global unknown and chart map of a name at this element.
            let unknown_at = |side: Side, src: Source| {
                let Source::Unknown { block, comp } = src else {
                    unreachable!("unknown slots hold unknowns")
                };
                let (node, (b, c, sign, offset)) = match side {
                    Side::Center => (i, (block, comp, 1.0, 0.0)),
                    Side::Neighbour => {
                        (j, in_center_chart(unknown_charts[block], block, comp, p[e]))
                    }
                };
                (ctx.blocks[b].1.index(node, c), [sign, offset])
            };
            let pad = part_vars
                .iter()
                .find_map(|l| l.first())
                .map(|&(side, src)| unknown_at(side, src));
            for list in &part_vars {
                for &(side, src) in list {
                    let (v, map) = unknown_at(side, src);
                    vars.push(v);
                    affine_maps.push(map);
                }
                // Repeat the part's own first unknown: no pairs the residual lacks.
                let own = list.first().map(|&(side, src)| unknown_at(side, src));
                for _ in list.len()..arity {
                    let (v, map) = own.or(pad).expect("a part reads an unknown when arity > 0");
                    vars.push(v);
                    affine_maps.push(map);
                }
            }
            for &(side, src) in &used_data {
                let node = if side == Side::Center { i } else { j };
                data.push(match src {
                    Source::Fixed { block, comp } => {
                        let (b, c, sign, offset) = match side {
                            Side::Center => (block, comp, 1.0, 0.0),
                            Side::Neighbour => {
                                in_center_chart(fixed_charts[block], block, comp, p[e])
                            }
                        };
                        let f = &ctx.fixed[b];
                        sign * f.values[node as usize * f.dim + c] + offset
                    }
                    Source::Stroke(s) => strokes.get(node, s),
                    Source::Unknown { .. } => unreachable!("data slots hold data"),
                });
            }
        }
        if affine_maps.iter().all(|m| *m == [1.0, 0.0]) {
            affine_maps.clear();
        }
        let weight_scale = match spec.scale {
            WeightScale::None => 1.0,
            WeightScale::UnitArea => 1.0 / graph.n_nodes().max(1) as f64,
        };
        Ok(ExprTerm {
            name: spec.name.to_string(),
            arity,
            n_data: used_data.len(),
            n_written,
            n_elements: nodes.len() * parts.len(),
            parts,
            vars,
            affine_maps,
            data,
            nodes,
            weight_scale,
        })
    }

    /// Factor the spec weight is multiplied by: 1, or 1 / number of nodes for
    /// `unit_area`.
    pub fn weight_scale(&self) -> f64 {
        self.weight_scale
    }

    /// The compiled residuals: one program per residual when split, else one.
    pub fn programs(&self) -> &[Program] {
        &self.parts
    }

    /// As a [`crate::term::Term`] with autodiff Jacobians.
    pub fn into_term(self) -> AutoDiff<ExprTerm> {
        AutoDiff(self)
    }

    /// Checks that every residual is finite at `x` (a full variable vector); the error
    /// names the term, the residual (1 = first) and the pixel [col, row] of the element's
    /// center node.
    pub fn check_finite(&self, x: &[f64], graph: &PixelGraph) -> Result<(), String> {
        let m = Residual::n_residuals(self);
        let mut xl = [0.0; MAX_LOCAL];
        let mut r = [0.0; MAX_LOCAL];
        for e in 0..self.n_elements {
            for (l, &v) in xl.iter_mut().zip(self.element_vars(e)) {
                *l = x[v as usize];
            }
            self.eval(e, &xl[..self.arity], &mut r[..m]);
            if let Some(k) = r[..m].iter().position(|v| !v.is_finite()) {
                let (s, part) = (e / self.parts.len(), e % self.parts.len());
                let written = if self.parts.len() > 1 { part } else { k };
                let [i, j] = self.nodes[s];
                let [c, row] = graph.pixel(i);
                let edge = if i != j {
                    let [cj, rj] = graph.pixel(j);
                    format!(" (edge to [{cj}, {rj}])")
                } else {
                    String::new()
                };
                let hint = if r[k].is_nan() {
                    "0/0, or sqrt / ln of a negative number?"
                } else {
                    "division by zero?"
                };
                return Err(format!(
                    "term {}: residual {} of {} is {} at pixel [{c}, {row}]{edge} ({hint})",
                    self.name,
                    written + 1,
                    self.n_written,
                    r[k]
                ));
            }
        }
        Ok(())
    }

    fn element_vars(&self, e: usize) -> &[u32] {
        &self.vars[e * self.arity..(e + 1) * self.arity]
    }
}

impl Residual for ExprTerm {
    fn name(&self) -> &str {
        &self.name
    }
    fn n_elements(&self) -> usize {
        self.n_elements
    }
    fn arity(&self) -> usize {
        self.arity
    }
    fn n_residuals(&self) -> usize {
        self.parts[0].n_residuals()
    }
    fn variables(&self, e: usize, out: &mut [u32]) {
        out.copy_from_slice(self.element_vars(e));
    }
    fn eval<D: Scalar>(&self, e: usize, x: &[D], r: &mut [D]) {
        let (s, part) = (e / self.parts.len(), e % self.parts.len());
        let program = &self.parts[part];
        let data = &self.data[s * self.n_data..(s + 1) * self.n_data];
        if self.affine_maps.is_empty() {
            return program.eval(x, data, r);
        }
        let maps = &self.affine_maps[e * self.arity..(e + 1) * self.arity];
        program.eval_with(
            |k| {
                let [sign, offset] = maps[k];
                x[k] * sign + offset
            },
            data,
            r,
        )
    }
    fn is_linear(&self) -> bool {
        self.parts.iter().all(Program::is_affine)
    }
}
