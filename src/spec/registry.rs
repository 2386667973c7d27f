//! The term registry: every term kind an energy spec may name, with its equation, its
//! parameters and how it is built.
//!
//! Two families:
//! - *stage terms* (the paper's energies: E_smooth, E_strokes and E_beta of Eq. 5;
//!   E_bend2D, E_strokes and E_h of Eq. 6; E_bend3D and the foreshortening term of Eq. 4)
//!   are built by their stage's own code; a spec sets their weights ([`TermKind::build`]
//!   returns `None`);
//! - *generic terms* are built from a [`StageContext`] by [`TermKind::build`] and added to
//!   the stage's model beside the stage terms. A researcher adds one in Rust by writing
//!   one file that implements [`TermKind`] (and usually [`crate::term::Residual`]) and one
//!   registration line: in [`Registry::builtin`] for the crate, or
//!   [`Registry::register`] at run time (see `examples/custom_term.rs`).

use crate::domain::PixelGraph;
use crate::error::{Error, Result};
use crate::term::Term;
use crate::terms::vector_strokes::StrokeConstraint;
use crate::variables::Block;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::sync::Arc;

/// The value of a term parameter or solver setting.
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
            Value::Text(s) => format!("{s:?}"),
        }
    }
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

/// What a parameter accepts.
#[derive(Debug, Clone, Copy)]
pub enum ParamType {
    /// A finite number >= 0.
    Number,
    /// A whole number >= 0.
    Count,
    Bool,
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
            (ParamType::Choice(c), Value::Text(s)) if c.contains(&s.as_str()) => Ok(()),
            (ParamType::Choice(c), _) => Err(format!("expected one of {}", quoted(c))),
        }
    }
    pub fn describe(&self) -> String {
        match self {
            ParamType::Number => "number >= 0".into(),
            ParamType::Count => "whole number >= 0".into(),
            ParamType::Bool => "true | false".into(),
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

/// One parameter of a term kind or setting of a solver.
#[derive(Debug, Clone, Copy)]
pub struct ParamInfo {
    pub name: &'static str,
    pub kind: ParamType,
    /// The default, as written in TOML.
    pub default: &'static str,
    pub doc: &'static str,
}

/// Parameters of one term, checked against its kind's [`ParamInfo`] list.
pub type TermParams = BTreeMap<String, Value>;

/// What a generic term may read when it is built: the stage's graph (with the harmonic
/// stage's transition functions on its edges), its variable blocks by name, the stroke
/// constraints and, in the bend3d stage, the fixed image-plane parts.
pub struct StageContext<'a> {
    pub stage: &'a str,
    pub graph: &'a PixelGraph,
    pub blocks: &'a [(&'a str, Block)],
    pub constraints: &'a [StrokeConstraint],
    /// bend3d: image-plane parts (u, v) per node as (x, y) pairs; empty elsewhere.
    pub u: &'a [f64],
    pub v: &'a [f64],
}

impl StageContext<'_> {
    /// The block named `name` (u, v in bend2d; z in bend3d).
    pub fn block(&self, name: &str) -> Result<Block> {
        self.blocks
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, b)| *b)
            .ok_or_else(|| {
                Error::input(format!(
                    "stage {} has no variable block {name:?}",
                    self.stage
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
    /// Stages it may appear in (harmonic, bend2d, bend3d).
    fn stages(&self) -> &'static [&'static str];
    /// Stage variables it reads, given its parameters.
    fn variables(&self, params: &TermParams) -> Vec<String>;
    /// Its parameters (besides `weight`).
    fn params(&self) -> &'static [ParamInfo] {
        &[]
    }
    /// Builds the term; `None` for the stage terms, which their stage builds itself.
    fn build(&self, ctx: &StageContext, params: &TermParams) -> Option<Result<Box<dyn Term>>>;
}

/// A generic term of a resolved spec, ready to be built by its stage.
#[derive(Clone)]
pub struct ExtraTerm {
    pub kind: Arc<dyn TermKind>,
    pub weight: f64,
    pub params: TermParams,
}

impl ExtraTerm {
    /// Builds the term in `ctx`.
    pub fn build(&self, ctx: &StageContext) -> Result<Box<dyn Term>> {
        self.kind.build(ctx, &self.params).unwrap_or_else(|| {
            Err(Error::input(format!(
                "term kind {} is built by its stage, not as an extra term",
                self.kind.kind()
            )))
        })
    }
}

impl std::fmt::Debug for ExtraTerm {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ExtraTerm")
            .field("kind", &self.kind.kind())
            .field("weight", &self.weight)
            .field("params", &self.params)
            .finish()
    }
}

impl Serialize for ExtraTerm {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        use serde::ser::SerializeStruct;
        let mut st = s.serialize_struct("ExtraTerm", 3)?;
        st.serialize_field("kind", self.kind.kind())?;
        st.serialize_field("weight", &self.weight)?;
        st.serialize_field("params", &self.params)?;
        st.end()
    }
}

/// Adds every extra term of a stage to its model.
pub fn add_extra_terms(
    model: &mut crate::model::Model,
    extra: &[ExtraTerm],
    ctx: &StageContext,
) -> Result<()> {
    for t in extra {
        model.add_boxed(t.weight, t.build(ctx)?);
    }
    Ok(())
}

/// The term kinds a spec may name.
#[derive(Clone)]
pub struct Registry {
    kinds: Vec<Arc<dyn TermKind>>,
}

impl Registry {
    /// The crate's term kinds. To add one: a file in `src/terms/` (or anywhere) with a
    /// type implementing [`TermKind`], and one line here.
    pub fn builtin() -> Self {
        let mut r = Registry { kinds: Vec::new() };
        for k in super::kinds::stage_kinds() {
            r.kinds.push(k);
        }
        r.register(super::kinds::ZHarmonicKind);
        r
    }

    /// Adds a term kind (replacing one of the same name).
    pub fn register(&mut self, kind: impl TermKind + 'static) {
        let kind: Arc<dyn TermKind> = Arc::new(kind);
        self.kinds.retain(|k| k.kind() != kind.kind());
        self.kinds.push(kind);
    }

    pub fn get(&self, kind: &str) -> Option<Arc<dyn TermKind>> {
        self.kinds.iter().find(|k| k.kind() == kind).cloned()
    }

    pub fn kinds(&self) -> &[Arc<dyn TermKind>] {
        &self.kinds
    }

    pub fn names(&self) -> Vec<&'static str> {
        self.kinds.iter().map(|k| k.kind()).collect()
    }
}

impl Default for Registry {
    fn default() -> Self {
        Self::builtin()
    }
}
