//! An energy spec as read: stages, terms, solvers, each value with the place it came from
//! (file, line and column, or the `--set` override that wrote it), so every later check
//! can say where the problem is.

use crate::error::{Error, Result};
use crate::term_kind::{format_number, toml_string, Value};
use serde::Deserialize;
use std::collections::BTreeMap;
use toml::Spanned;

/// Where a value came from: "FILE line L, column C" or "--set KEY=VALUE".
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct At(pub String);

impl At {
    /// An error located here.
    pub fn error(&self, msg: impl std::fmt::Display) -> Error {
        Error::input(format!("{}: {msg}", self.0))
    }
}

/// A value and where it came from.
#[derive(Debug, Clone, PartialEq)]
pub struct Located<T> {
    pub value: T,
    pub at: At,
}

impl<T> Located<T> {
    pub fn new(value: T, at: At) -> Self {
        Located { value, at }
    }
}

/// A term weight: a number, or "preset" (bend2d's vector_strokes only: the --preset value).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Weight {
    Number(f64),
    Preset,
}

impl Weight {
    pub fn to_toml(&self) -> String {
        match self {
            Weight::Number(x) => format_number(*x),
            Weight::Preset => "\"preset\"".into(),
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct TermSpec {
    /// Its name in energy reports and `--set` keys; its kind unless given.
    pub name: Option<Located<String>>,
    pub kind: Located<String>,
    pub weight: Located<Weight>,
    pub params: Vec<(Located<String>, Located<Value>)>,
    pub at: At,
}

impl TermSpec {
    /// The term's name: the one given, or its kind.
    pub fn name(&self) -> &str {
        self.name.as_ref().map_or(&self.kind.value, |n| &n.value)
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct SolverSpec {
    pub kind: Located<String>,
    pub settings: Vec<(Located<String>, Located<Value>)>,
    pub at: At,
}

#[derive(Debug, Clone, PartialEq)]
pub struct StageSpec {
    pub name: Located<String>,
    pub variables: Vec<Located<String>>,
    pub solver: SolverSpec,
    pub terms: Vec<TermSpec>,
    pub constraints: Vec<Located<String>>,
    pub at: At,
}

/// A whole spec.
#[derive(Debug, Clone, PartialEq)]
pub struct SpecDoc {
    /// The file name or built-in name it was read from.
    pub origin: String,
    pub name: String,
    pub description: String,
    pub strokes: Vec<(Located<String>, Located<Value>)>,
    pub stages: Vec<StageSpec>,
}

// ---- The TOML layout, read with serde (unknown keys denied). ----

type RawTable = BTreeMap<Spanned<String>, Spanned<toml::Value>>;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSpec {
    name: Option<String>,
    description: Option<String>,
    strokes: Option<RawTable>,
    stage: Vec<Spanned<RawStage>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawStage {
    name: Spanned<String>,
    variables: Vec<Spanned<String>>,
    solver: Spanned<RawTable>,
    #[serde(default)]
    term: Vec<Spanned<RawTerm>>,
    #[serde(default)]
    constraints: Vec<Spanned<String>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTerm {
    name: Option<Spanned<String>>,
    kind: Spanned<String>,
    weight: Spanned<toml::Value>,
    params: Option<RawTable>,
}

/// Line and column (from 1) of a byte offset.
pub fn line_column(text: &str, offset: usize) -> (usize, usize) {
    let mut offset = offset.min(text.len());
    while !text.is_char_boundary(offset) {
        offset -= 1;
    }
    let before = &text[..offset];
    let line = before.matches('\n').count() + 1;
    let col = before
        .rfind('\n')
        .map_or(before, |k| &before[k + 1..])
        .chars()
        .count()
        + 1;
    (line, col)
}

struct Locator<'a> {
    origin: &'a str,
    text: &'a str,
    /// Byte offset of the start of every line: each location is a binary search, not a
    /// scan from the top (a spec of 20,000 terms took 30 s to locate its values).
    line_starts: Vec<usize>,
}

impl<'a> Locator<'a> {
    fn new(origin: &'a str, text: &'a str) -> Self {
        let line_starts = std::iter::once(0)
            .chain(text.match_indices('\n').map(|(k, _)| k + 1))
            .collect();
        Locator {
            origin,
            text,
            line_starts,
        }
    }

    fn at(&self, span: std::ops::Range<usize>) -> At {
        let mut offset = span.start.min(self.text.len());
        while !self.text.is_char_boundary(offset) {
            offset -= 1;
        }
        let line = self.line_starts.partition_point(|&s| s <= offset);
        let start = self.line_starts[line - 1];
        let c = self.text[start..offset].chars().count() + 1;
        At(format!("{} line {line}, column {c}", self.origin))
    }
    fn located<T>(&self, s: Spanned<T>) -> Located<T> {
        let at = self.at(s.span());
        Located::new(s.into_inner(), at)
    }
    fn value(&self, v: Spanned<toml::Value>) -> Result<Located<Value>> {
        let at = self.at(v.span());
        let value = scalar(v.into_inner()).map_err(|m| at.error(m))?;
        Ok(Located::new(value, at))
    }
    fn table(&self, t: RawTable) -> Result<Vec<(Located<String>, Located<Value>)>> {
        t.into_iter()
            .map(|(k, v)| Ok((self.located(k), self.value(v)?)))
            .collect()
    }
}

/// A TOML value as a parameter value (numbers, strings, booleans).
pub fn scalar(v: toml::Value) -> std::result::Result<Value, String> {
    match v {
        toml::Value::Integer(i) => Ok(Value::Number(i as f64)),
        toml::Value::Float(x) => Ok(Value::Number(x)),
        toml::Value::Boolean(b) => Ok(Value::Bool(b)),
        toml::Value::String(s) => Ok(Value::Text(s)),
        other => Err(format!(
            "expected a number, a string or a boolean, found {}",
            other.type_str()
        )),
    }
}

/// A weight from a parameter value.
pub fn weight_of(v: &Value) -> std::result::Result<Weight, String> {
    match v {
        Value::Number(x) => Ok(Weight::Number(*x)),
        Value::Text(s) if s == "preset" => Ok(Weight::Preset),
        _ => Err("a weight is a number (or \"preset\" for bend2d's vector_strokes)".into()),
    }
}

impl SpecDoc {
    /// Reads a spec from TOML text; `origin` names it in messages. Syntax, types and unknown
    /// keys are checked here; [`super::validate`] checks the rest.
    pub fn parse(text: &str, origin: &str) -> Result<SpecDoc> {
        let loc = Locator::new(origin, text);
        let raw: RawSpec = toml::from_str(text).map_err(|e| {
            let at = loc.at(e.span().unwrap_or(0..0));
            let message = e.message().trim().replace('\n', " ");
            at.error(super::settings::unknown_field_message(&message).unwrap_or(message))
        })?;
        let mut stages = Vec::new();
        for s in raw.stage {
            let at = loc.at(s.span());
            let s = s.into_inner();
            let solver_at = loc.at(s.solver.span());
            let mut settings = loc.table(s.solver.into_inner())?;
            let kind_pos = settings.iter().position(|(k, _)| k.value == "kind");
            let Some(kind_pos) = kind_pos else {
                return Err(solver_at.error("the solver table needs a kind"));
            };
            let (_, kind) = settings.remove(kind_pos);
            let kind = match kind.value {
                Value::Text(t) => Located::new(t, kind.at),
                _ => return Err(kind.at.error("solver kind: expected a string")),
            };
            let mut terms = Vec::new();
            for t in s.term {
                let tat = loc.at(t.span());
                let t = t.into_inner();
                let w = loc.value(t.weight)?;
                let weight = weight_of(&w.value).map_err(|m| w.at.error(m))?;
                terms.push(TermSpec {
                    name: t.name.map(|n| loc.located(n)),
                    kind: loc.located(t.kind),
                    weight: Located::new(weight, w.at),
                    params: loc.table(t.params.unwrap_or_default())?,
                    at: tat,
                });
            }
            stages.push(StageSpec {
                name: loc.located(s.name),
                variables: s.variables.into_iter().map(|v| loc.located(v)).collect(),
                solver: SolverSpec {
                    kind,
                    settings,
                    at: solver_at,
                },
                terms,
                constraints: s.constraints.into_iter().map(|v| loc.located(v)).collect(),
                at,
            });
        }
        Ok(SpecDoc {
            origin: origin.to_string(),
            name: raw.name.unwrap_or_default(),
            description: raw.description.unwrap_or_default(),
            strokes: loc.table(raw.strokes.unwrap_or_default())?,
            stages,
        })
    }

    /// The spec as TOML (what `run.json` keeps and `replay` reads back).
    pub fn to_toml(&self) -> String {
        let mut s = String::new();
        s.push_str(&format!("name = {}\n", toml_string(&self.name)));
        s.push_str(&format!(
            "description = {}\n",
            toml_string(&self.description)
        ));
        if !self.strokes.is_empty() {
            s.push_str("\n[strokes]\n");
            for (k, v) in &self.strokes {
                s.push_str(&format!("{} = {}\n", k.value, v.value.to_toml()));
            }
        }
        for st in &self.stages {
            s.push_str(&format!(
                "\n[[stage]]\nname = {}\n",
                toml_string(&st.name.value)
            ));
            let vars: Vec<String> = st.variables.iter().map(|v| toml_string(&v.value)).collect();
            s.push_str(&format!("variables = [{}]\n", vars.join(", ")));
            if !st.constraints.is_empty() {
                let c: Vec<String> = st
                    .constraints
                    .iter()
                    .map(|v| toml_string(&v.value))
                    .collect();
                s.push_str(&format!("constraints = [{}]\n", c.join(", ")));
            }
            let mut solver = vec![format!("kind = {}", toml_string(&st.solver.kind.value))];
            for (k, v) in &st.solver.settings {
                solver.push(format!("{} = {}", k.value, v.value.to_toml()));
            }
            s.push_str(&format!("solver = {{ {} }}\n", solver.join(", ")));
            for t in &st.terms {
                s.push_str("\n[[stage.term]]\n");
                if let Some(n) = &t.name {
                    s.push_str(&format!("name = {}\n", toml_string(&n.value)));
                }
                s.push_str(&format!(
                    "kind = {}\nweight = {}\n",
                    toml_string(&t.kind.value),
                    t.weight.value.to_toml()
                ));
                if !t.params.is_empty() {
                    let p: Vec<String> = t
                        .params
                        .iter()
                        .map(|(k, v)| format!("{} = {}", k.value, v.value.to_toml()))
                        .collect();
                    s.push_str(&format!("params = {{ {} }}\n", p.join(", ")));
                }
            }
        }
        s
    }
}
