//! The spec's `expr` term kind: residuals written in the spec as expressions over the
//! stage's variables (see [`crate::expr`] for the grammar and [`super::ExprTerm`] for the
//! names), differentiated by autodiff. Checked before computing (syntax, names, arity,
//! division by a constant zero), and at the stage's start (every residual finite at every
//! pixel, or an error naming the term and the pixel).

use super::names::Names;
use super::{ExprContext, ExprSpec, ExprTerm, FixedBlock, StencilKind, WeightScale};
use crate::error::{Error, Result};
use crate::term::Term;
use crate::term_kind::{ParamError, ParamInfo, ParamType, StageContext, TermKind, TermParams};

/// The kind, for registration.
pub const EXPR: ExprKind = ExprKind;

pub struct ExprKind;

const PARAMS: &[ParamInfo] = &[
    ParamInfo {
        name: "residuals",
        kind: ParamType::Text,
        required: true,
        doc: "the residuals, separated by ';' or new lines (grammar and names: docs/spec_reference.md)",
    },
    ParamInfo {
        name: "stencil",
        kind: ParamType::Choice(&["node", "edge"]),
        required: false,
        doc: "node (default): one element per pixel; edge: one per edge i -> j (right or up), j's values in i's chart (name_j)",
    },
    ParamInfo {
        name: "scale",
        kind: ParamType::Choice(&["none", "unit_area"]),
        required: false,
        doc: "none (default), or unit_area: the weight is divided by the pixel count, as eps_f of Eq. 4",
    },
    ParamInfo {
        name: "split",
        kind: ParamType::Bool,
        required: false,
        doc: "true (default): one element per residual, reading only its own unknowns (sparser); false: one element per stencil element",
    },
];

/// Components per node of the pipeline's variables (Sec. 5.4): the cross field's angles,
/// the 2D vectors, bend3d's (u_z, v_z), the height field's depth.
fn dim_of(variable: &str) -> usize {
    match variable {
        "alpha" | "beta" | "depth" => 1,
        _ => 2,
    }
}

/// bend3d's image-plane parts are data there, not unknowns.
fn fixed_names(stage: &str) -> &'static [(&'static str, usize)] {
    if stage == "bend3d" {
        &[("u", 2), ("v", 2)]
    } else {
        &[]
    }
}

fn text<'a>(params: &'a TermParams, key: &str, default: &'a str) -> &'a str {
    params.get(key).and_then(|v| v.as_str()).unwrap_or(default)
}

fn spec_of<'a>(name: &'a str, params: &'a TermParams) -> ExprSpec<'a> {
    ExprSpec {
        name,
        stencil: StencilKind::parse(text(params, "stencil", "node")).unwrap_or(StencilKind::Node),
        residuals: text(params, "residuals", ""),
        scale: WeightScale::parse(text(params, "scale", "none")).unwrap_or_default(),
        split: params
            .get("split")
            .and_then(|v| match v {
                crate::term_kind::Value::Bool(b) => Some(*b),
                _ => None,
            })
            .unwrap_or(true),
    }
}

fn term_of(ctx: &StageContext, params: &TermParams) -> Result<ExprTerm> {
    let spec = spec_of(ctx.name, params);
    let fixed: Vec<FixedBlock> = if ctx.stage == "bend3d" {
        vec![
            FixedBlock {
                name: "u",
                dim: 2,
                values: ctx.u,
            },
            FixedBlock {
                name: "v",
                dim: 2,
                values: ctx.v,
            },
        ]
    } else {
        Vec::new()
    };
    let ectx = ExprContext {
        graph: ctx.graph,
        blocks: ctx.blocks,
        fixed: &fixed,
        strokes: ctx.constraints,
    };
    ExprTerm::new(&spec, &ectx).map_err(|e| {
        let (l, c) = e.line_col(spec.residuals);
        Error::input(format!(
            "stage {}: term {} (residuals line {l}, character {c}): {}",
            ctx.stage, ctx.name, e.message
        ))
    })
}

impl TermKind for ExprKind {
    fn kind(&self) -> &'static str {
        "expr"
    }
    fn equation(&self) -> &'static str {
        "written in the spec"
    }
    fn doc(&self) -> &'static str {
        "residuals as expressions over the stage's variables, a neighbour's (name_j, in the pixel's chart) and the stroke data (theta, w_stroke, has_stroke); Jacobians by autodiff"
    }
    fn stages(&self) -> &'static [&'static str] {
        &["bend2d", "bend3d"]
    }
    fn variables(&self, _params: &TermParams) -> Vec<String> {
        // The names an expression may use are the stage's declared variables: an
        // undeclared one is an unknown name, caught by `check`.
        Vec::new()
    }
    fn params(&self) -> &'static [ParamInfo] {
        PARAMS
    }
    fn check(
        &self,
        stage: &str,
        params: &TermParams,
        stage_variables: &[&str],
    ) -> std::result::Result<(), ParamError> {
        let spec = spec_of("", params);
        let unknown: Vec<(&str, usize)> = stage_variables.iter().map(|v| (*v, dim_of(v))).collect();
        let names = Names::new(spec.stencil, &unknown, fixed_names(stage))
            .map_err(|m| ParamError::new(Some("residuals"), m))?;
        crate::expr::compile(spec.residuals, &names.scope).map_err(|e| ParamError {
            param: Some("residuals".into()),
            offset: Some(e.offset),
            message: e.message,
        })?;
        Ok(())
    }
    fn effective_weight(&self, weight: f64, params: &TermParams, ctx: &StageContext) -> f64 {
        match spec_of("", params).scale {
            WeightScale::None => weight,
            WeightScale::UnitArea => {
                crate::term_kind::WeightScale::UnitArea.apply(weight, ctx.graph)
            }
        }
    }
    fn build(&self, ctx: &StageContext, params: &TermParams) -> Result<Box<dyn Term>> {
        Ok(Box::new(term_of(ctx, params)?.into_term()))
    }
    fn check_start(
        &self,
        params: &TermParams,
        ctx: &StageContext,
        x: &[f64],
    ) -> std::result::Result<(), String> {
        term_of(ctx, params)
            .map_err(|e| e.to_string())?
            .check_finite(x, ctx.graph)
    }
}
