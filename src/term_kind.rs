//! Term kinds: how an energy spec's `kind = "..."` becomes a [`Term`] of a stage's model.
//!
//! A [`TermKind`] says what a term is (its equation, the stages it belongs to, the
//! variables it reads, its parameters) and builds it from a [`StageContext`]. A stage
//! builds its model from its spec's term list and nothing else: every energy of the paper
//! is such a kind, written next to its term in `src/terms/`, and a researcher's own kind
//! is registered the same way ([`crate::spec::Registry::register`]).
//! A [`ConstraintKind`] builds equality constraints c_e(x) = 0 (U . V = 0 of Eq. 4).
//!
//! This module sits below the terms and the spec loader: it knows the domain, the term
//! trait and the variables, no solver and no file.

use crate::domain::{PixelGraph, StrokeConstraint};
use crate::error::{Error, Result};
use crate::term::Term;
use crate::variables::Block;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::sync::Arc;

/// The value of a term parameter.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Value {
    Bool(bool),
    Number(f64),
    Text(String),
}

impl Value {
    pub fn as_f64(&self) -> Option<f64> {
        match self {
            Value::Number(x) => Some(*x),
            _ => None,
        }
    }
    pub fn as_str(&self) -> Option<&str> {
        match self {
            Value::Text(s) => Some(s),
            _ => None,
        }
    }
    /// As written in TOML.
    pub fn to_toml(&self) -> String {
        match self {
            Value::Bool(b) => b.to_string(),
            Value::Number(x) => format_number(*x),
            Value::Text(s) => toml_string(s),
        }
    }
}

/// `s` as a TOML basic string: quotes, backslashes and control characters escaped as TOML
/// spells them (Rust's `{:?}` writes `\u{8}`, which TOML does not read).
pub fn toml_string(s: &str) -> String {
    let mut out = String::with_capacity(s.len() + 2);
    out.push('"');
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            '\t' => out.push_str("\\t"),
            '\r' => out.push_str("\\r"),
            '\u{8}' => out.push_str("\\b"),
            '\u{c}' => out.push_str("\\f"),
            c if c.is_control() => out.push_str(&format!("\\u{:04X}", c as u32)),
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

/// A number as TOML writes it (`nan`, `inf` included).
pub fn format_number(x: f64) -> String {
    if x.is_nan() {
        "nan".into()
    } else if x.is_infinite() {
        if x > 0.0 { "inf" } else { "-inf" }.into()
    } else if x.fract() == 0.0 && x.abs() < 1e15 {
        format!("{}", x as i64)
    } else {
        format!("{x:?}")
    }
}

/// What a term parameter accepts.
#[derive(Debug, Clone, Copy)]
pub enum ParamType {
    /// A finite number >= 0.
    Number,
    /// A whole number >= 0.
    Count,
    Bool,
    /// Free text (e.g. an expression).
    Text,
    /// One of these words.
    Choice(&'static [&'static str]),
}

impl ParamType {
    /// Checks a value; the message says what was expected.
    pub fn check(&self, v: &Value) -> std::result::Result<(), String> {
        match (self, v) {
            (ParamType::Number, Value::Number(x)) if x.is_finite() && *x >= 0.0 => Ok(()),
            (ParamType::Number, _) => Err("expected a finite number >= 0".into()),
            (ParamType::Count, Value::Number(x))
                if x.is_finite() && *x >= 0.0 && x.fract() == 0.0 && *x < 1e12 =>
            {
                Ok(())
            }
            (ParamType::Count, _) => Err("expected a whole number >= 0".into()),
            (ParamType::Bool, Value::Bool(_)) => Ok(()),
            (ParamType::Bool, _) => Err("expected true or false".into()),
            (ParamType::Text, Value::Text(_)) => Ok(()),
            (ParamType::Text, _) => Err("expected a string".into()),
            (ParamType::Choice(c), Value::Text(s)) if c.contains(&s.as_str()) => Ok(()),
            (ParamType::Choice(c), _) => Err(format!("expected one of {}", quoted(c))),
        }
    }
    pub fn describe(&self) -> String {
        match self {
            ParamType::Number => "number >= 0".into(),
            ParamType::Count => "whole number >= 0".into(),
            ParamType::Bool => "true or false".into(),
            ParamType::Text => "string".into(),
            ParamType::Choice(c) => c.join(" | "),
        }
    }
}

/// `"a", "b" or "c"`.
pub fn quoted(words: &[&str]) -> String {
    let q: Vec<String> = words.iter().map(|w| format!("{w:?}")).collect();
    match q.len() {
        0 => String::new(),
        1 => q[0].clone(),
        n => format!("{} or {}", q[..n - 1].join(", "), q[n - 1]),
    }
}

/// One parameter of a term kind.
#[derive(Debug, Clone, Copy)]
pub struct ParamInfo {
    pub name: &'static str,
    pub kind: ParamType,
    /// Whether a spec must give it.
    pub required: bool,
    pub doc: &'static str,
}

/// Parameters of one term, checked against its kind's [`ParamInfo`] list.
pub type TermParams = BTreeMap<String, Value>;

/// A problem with one parameter found before computing: the parameter, a byte offset
/// inside its (text) value where that makes sense, and the message.
#[derive(Debug, Clone, PartialEq)]
pub struct ParamError {
    pub param: Option<String>,
    pub offset: Option<usize>,
    pub message: String,
}

impl ParamError {
    pub fn new(param: Option<&str>, message: impl Into<String>) -> Self {
        ParamError {
            param: param.map(str::to_string),
            offset: None,
            message: message.into(),
        }
    }
}

/// What a term reads when it is built: the stage's graph (with the cross-field stage's
/// transition functions on its edges), its variable blocks by name, the stroke
/// constraints and, in the bend3d stage, the fixed image-plane parts of the cross.
pub struct StageContext<'a> {
    pub stage: &'a str,
    /// The term's name in the spec (its kind unless the spec names it).
    pub name: &'a str,
    pub graph: &'a PixelGraph,
    pub blocks: &'a [(&'a str, Block)],
    pub constraints: &'a [StrokeConstraint],
    /// bend3d: image-plane parts (u, v) per node as (x, y) pairs; empty elsewhere.
    pub u: &'a [f64],
    pub v: &'a [f64],
    /// height: the unit normal per node; empty elsewhere.
    pub normals: &'a [[f64; 3]],
    /// param: the triangles and combed frames of E_param, and the coordinate (0: s,
    /// 1: t) the stage solves for; `None` elsewhere.
    pub param: Option<ParamData<'a>>,
}

/// What the param stage prepares for E_param (Sec. 8): the triangles of the pixel grid
/// that no cut crosses, the combed cross per node in texture units, and the coordinate.
#[derive(Clone, Copy)]
pub struct ParamData<'a> {
    pub triangles: &'a [crate::domain::PixelTriangle],
    pub frames: &'a [([f64; 2], [f64; 2])],
    pub coordinate: usize,
}

impl StageContext<'_> {
    /// The block named `name` (alpha, beta in cross_field; u, v in bend2d; z in bend3d).
    pub fn block(&self, name: &str) -> Result<Block> {
        self.blocks
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, b)| *b)
            .ok_or_else(|| {
                Error::input(format!(
                    "stage {}: term {} needs the variable block {name:?}, which the stage does not declare",
                    self.stage, self.name
                ))
            })
    }
}

/// A term kind: the unit a spec names with `kind = "..."`.
pub trait TermKind: Send + Sync {
    /// The name used in specs.
    fn kind(&self) -> &'static str;
    /// Where it comes from, e.g. "Eq. 6 (E_h)".
    fn equation(&self) -> &'static str;
    /// One line: what it measures.
    fn doc(&self) -> &'static str;
    /// Stages it may appear in.
    fn stages(&self) -> &'static [&'static str];
    /// Stage variables it reads, given its parameters.
    fn variables(&self, params: &TermParams) -> Vec<String>;
    /// Its parameters (besides `weight` and `name`).
    fn params(&self) -> &'static [ParamInfo] {
        &[]
    }
    /// Checks parameter values beyond their types, before anything is computed (an
    /// expression is parsed here). `stage_variables` are the variables its stage declares.
    fn check(
        &self,
        _stage: &str,
        _params: &TermParams,
        _stage_variables: &[&str],
    ) -> std::result::Result<(), ParamError> {
        Ok(())
    }
    /// The model weight of a spec weight: the spec weight itself, except for terms whose
    /// weight is defined on the domain scaled to unit area (the foreshortening of Eq. 4).
    fn effective_weight(&self, weight: f64, _params: &TermParams, _ctx: &StageContext) -> f64 {
        weight
    }
    /// Builds the term.
    fn build(&self, ctx: &StageContext, params: &TermParams) -> Result<Box<dyn Term>>;
    /// Checks the term's residuals at the stage's starting point `x` before the stage
    /// computes (e.g. that an expression does not divide by zero at some pixel); the
    /// message names the term and the pixel.
    fn check_start(
        &self,
        _params: &TermParams,
        _ctx: &StageContext,
        _x: &[f64],
    ) -> std::result::Result<(), String> {
        Ok(())
    }
}

/// A constraint kind: equality constraints c_e(x_e) = 0 a spec lists with
/// `constraints = ["..."]` (U . V = 0 of Eq. 4).
pub trait ConstraintKind: Send + Sync {
    fn kind(&self) -> &'static str;
    fn equation(&self) -> &'static str;
    fn doc(&self) -> &'static str;
    fn stages(&self) -> &'static [&'static str];
    fn variables(&self) -> Vec<String>;
    /// The constraints as a term whose residuals must vanish.
    fn build(&self, ctx: &StageContext) -> Result<Box<dyn Term>>;
}

/// A term of a resolved spec: what a stage adds to its model.
#[derive(Clone)]
pub struct StageTerm {
    pub name: String,
    pub kind: Arc<dyn TermKind>,
    /// The spec weight (presets resolved).
    pub weight: f64,
    pub params: TermParams,
}

impl StageTerm {
    /// A term of `kind` with no parameters, named after its kind.
    pub fn of(kind: impl TermKind + 'static, weight: f64) -> Self {
        StageTerm {
            name: kind.kind().to_string(),
            kind: Arc::new(kind),
            weight,
            params: TermParams::new(),
        }
    }
}

impl std::fmt::Debug for StageTerm {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("StageTerm")
            .field("name", &self.name)
            .field("kind", &self.kind.kind())
            .field("weight", &self.weight)
            .field("params", &self.params)
            .finish()
    }
}

impl Serialize for StageTerm {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        use serde::ser::SerializeStruct;
        let mut st = s.serialize_struct("StageTerm", 4)?;
        st.serialize_field("name", &self.name)?;
        st.serialize_field("kind", self.kind.kind())?;
        st.serialize_field("weight", &self.weight)?;
        st.serialize_field("params", &self.params)?;
        st.end()
    }
}

/// A constraint of a resolved spec.
#[derive(Clone)]
pub struct StageConstraint {
    pub kind: Arc<dyn ConstraintKind>,
}

impl std::fmt::Debug for StageConstraint {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.kind.kind())
    }
}

impl Serialize for StageConstraint {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        s.serialize_str(self.kind.kind())
    }
}

/// The terms and constraints of one stage's model, as its spec lists them.
#[derive(Debug, Clone, Default, Serialize)]
pub struct StageModel {
    pub terms: Vec<StageTerm>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub constraints: Vec<StageConstraint>,
}

/// Where a built term sits in its model: its spec entry and its id.
pub struct BuiltTerm<'a> {
    pub spec: &'a StageTerm,
    pub id: crate::model::TermId,
}

impl StageModel {
    /// Builds every term into `model` in the spec's order, each under its spec name, and
    /// checks each one at the model's current values. Returns where each went.
    pub fn build_into<'a>(
        &'a self,
        model: &mut crate::model::Model,
        ctx: &StageContext,
    ) -> Result<Vec<BuiltTerm<'a>>> {
        let mut built = Vec::with_capacity(self.terms.len());
        for t in &self.terms {
            let ctx = StageContext {
                name: &t.name,
                ..*ctx
            };
            let term = t.kind.build(&ctx, &t.params)?;
            t.kind
                .check_start(&t.params, &ctx, &model.vars.values)
                .map_err(|m| Error::input(format!("stage {}: {m}", ctx.stage)))?;
            let weight = t.kind.effective_weight(t.weight, &t.params, &ctx);
            let id = model.add_named(&t.name, weight, term);
            built.push(BuiltTerm { spec: t, id });
        }
        for c in &self.constraints {
            model.add_boxed_constraint(c.kind.build(ctx)?);
        }
        Ok(built)
    }

    /// Sets the weight of the term named `name`.
    pub fn set_weight(&mut self, name: &str, weight: f64) -> Result<()> {
        let names: Vec<&str> = self.terms.iter().map(|t| t.name.as_str()).collect();
        let msg = format!("no term named {name:?} (terms: {})", names.join(", "));
        let t = self
            .terms
            .iter_mut()
            .find(|t| t.name == name)
            .ok_or_else(|| Error::input(msg))?;
        t.weight = weight;
        Ok(())
    }

    /// The first term of kind `kind`.
    pub fn find(&self, kind: &str) -> Option<&StageTerm> {
        self.terms.iter().find(|t| t.kind.kind() == kind)
    }

    /// Whether the stage lists the constraint kind `kind`.
    pub fn has_constraint(&self, kind: &str) -> bool {
        self.constraints.iter().any(|c| c.kind.kind() == kind)
    }
}

/// A term kind without parameters, described by constants: what most of the paper's
/// energies need. A term file declares one next to its term:
///
/// ```ignore
/// pub const KIND: SimpleKind = SimpleKind {
///     kind: "cross_harmonic",
///     equation: "Eq. 6 (eps_h E_h)",
///     doc: "weak harmonic regularization across transitions",
///     stages: &["bend2d"],
///     variables: &["u", "v"],
///     weight: WeightScale::PerPixel,
///     build: |ctx| Ok(Box::new(CrossHarmonic::new(ctx.graph, ctx.block("u")?, ctx.block("v")?))),
/// };
/// ```
#[derive(Clone, Copy)]
pub struct SimpleKind {
    pub kind: &'static str,
    pub equation: &'static str,
    pub doc: &'static str,
    pub stages: &'static [&'static str],
    pub variables: &'static [&'static str],
    pub weight: WeightScale,
    pub build: fn(&StageContext) -> Result<Box<dyn Term>>,
}

/// How a spec weight becomes the model weight.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WeightScale {
    /// The spec weight as is.
    PerPixel,
    /// The spec weight on the domain scaled to unit area: divided by the node count, so
    /// the balance with scale-invariant terms does not depend on the resolution.
    UnitArea,
    /// The spec weight times the area of one triangle of the pixel grid (half a lattice
    /// cell): the dA of an integral over triangles.
    TriangleArea,
}

impl WeightScale {
    pub fn apply(self, weight: f64, graph: &PixelGraph) -> f64 {
        match self {
            WeightScale::PerPixel => weight,
            WeightScale::UnitArea => weight / graph.n_nodes().max(1) as f64,
            WeightScale::TriangleArea => weight * (0.5 * graph.lattice.cell_area()),
        }
    }
}

impl TermKind for SimpleKind {
    fn kind(&self) -> &'static str {
        self.kind
    }
    fn equation(&self) -> &'static str {
        self.equation
    }
    fn doc(&self) -> &'static str {
        self.doc
    }
    fn stages(&self) -> &'static [&'static str] {
        self.stages
    }
    fn variables(&self, _params: &TermParams) -> Vec<String> {
        self.variables.iter().map(|s| s.to_string()).collect()
    }
    fn effective_weight(&self, weight: f64, _params: &TermParams, ctx: &StageContext) -> f64 {
        self.weight.apply(weight, ctx.graph)
    }
    fn build(&self, ctx: &StageContext, _params: &TermParams) -> Result<Box<dyn Term>> {
        (self.build)(ctx)
    }
}

/// A constraint kind described by constants (see [`SimpleKind`]).
#[derive(Clone, Copy)]
pub struct SimpleConstraint {
    pub kind: &'static str,
    pub equation: &'static str,
    pub doc: &'static str,
    pub stages: &'static [&'static str],
    pub variables: &'static [&'static str],
    pub build: fn(&StageContext) -> Result<Box<dyn Term>>,
}

impl ConstraintKind for SimpleConstraint {
    fn kind(&self) -> &'static str {
        self.kind
    }
    fn equation(&self) -> &'static str {
        self.equation
    }
    fn doc(&self) -> &'static str {
        self.doc
    }
    fn stages(&self) -> &'static [&'static str] {
        self.stages
    }
    fn variables(&self) -> Vec<String> {
        self.variables.iter().map(|s| s.to_string()).collect()
    }
    fn build(&self, ctx: &StageContext) -> Result<Box<dyn Term>> {
        (self.build)(ctx)
    }
}

#[cfg(test)]
mod tests {
    use super::toml_string;

    #[test]
    fn toml_strings_read_back_as_written() {
        for s in [
            "plain",
            "quote \" and backslash \\",
            "tab\tnewline\nreturn\r",
            "backspace \u{8} form feed \u{c} nul \u{0} escape \u{1b} delete \u{7f} next line \u{85}",
            "unicode: é, 中, 🙂",
        ] {
            let text = format!("x = {}", toml_string(s));
            let back: toml::Table = toml::from_str(&text).unwrap_or_else(|e| panic!("{text}: {e}"));
            assert_eq!(back["x"].as_str(), Some(s), "{text}");
        }
    }
}
