//! `--set STAGE.TERM.PARAM=VALUE` overrides of a spec: `bend2d.vector_strokes.weight=0.1`,
//! `bend3d.solver.max_outer=30`, `harmonic.solver.kind=greedy_miq`,
//! `bend3d.z_harmonic.weight=1` (adds the term if the stage lacks it). The result is
//! checked again like a file, each value located at its `--set`.

use super::document::{scalar, weight_of, At, Located, SpecDoc, TermSpec};
use super::registry::Value;
use crate::error::{Error, Result};

/// True for keys with three dot-separated parts (the spec's); two-part keys
/// (`strokes.sigma_s`, `harmonic.w_beta`, ...) are [`crate::pipeline::run::RunParams::set`]'s.
pub fn is_spec_key(assignment: &str) -> bool {
    let key = assignment.split_once('=').map_or(assignment, |(k, _)| k);
    key.trim().split('.').count() == 3
}

/// A `--set` value as TOML reads it; a bare word is a string.
fn parse_value(text: &str) -> std::result::Result<Value, String> {
    match toml::from_str::<toml::Table>(&format!("v = {text}")) {
        Ok(mut t) => scalar(t.remove("v").unwrap_or(toml::Value::String(text.into()))),
        Err(_) => Ok(Value::Text(text.to_string())),
    }
}

/// Applies one override to `spec`.
pub fn apply(spec: &mut SpecDoc, assignment: &str) -> Result<()> {
    let at = At(format!("--set {assignment}"));
    let (key, value) = assignment
        .split_once('=')
        .ok_or_else(|| Error::input(format!("--set {assignment:?}: expected KEY=VALUE")))?;
    let parts: Vec<&str> = key.trim().split('.').collect();
    let [stage, item, field] = parts[..] else {
        return Err(at.error("expected STAGE.TERM.PARAM=VALUE"));
    };
    let value = parse_value(value.trim()).map_err(|m| at.error(m))?;
    let names: Vec<String> = spec.stages.iter().map(|s| s.name.value.clone()).collect();
    let Some(st) = spec.stages.iter_mut().find(|s| s.name.value == stage) else {
        return Err(at.error(format!(
            "the spec has no stage {stage:?} (its stages: {})",
            names.join(", ")
        )));
    };
    let located = |v: Value| Located::new(v, at.clone());
    let key = Located::new(field.to_string(), at.clone());
    if item == "solver" {
        if field == "kind" {
            let Value::Text(kind) = value else {
                return Err(at.error("solver kind: expected a word"));
            };
            st.solver.kind = Located::new(kind, at.clone());
        } else if let Some(slot) = st
            .solver
            .settings
            .iter_mut()
            .find(|(k, _)| k.value == field)
        {
            slot.1 = located(value);
        } else {
            st.solver.settings.push((key, located(value)));
        }
        return Ok(());
    }
    let term = match st.terms.iter().position(|t| t.kind.value == item) {
        Some(k) => &mut st.terms[k],
        None => {
            st.terms.push(TermSpec {
                kind: Located::new(item.to_string(), at.clone()),
                weight: Located::new(super::document::Weight::Number(0.0), at.clone()),
                params: Vec::new(),
                at: at.clone(),
            });
            st.terms.last_mut().expect("just pushed")
        }
    };
    if field == "weight" {
        term.weight = Located::new(weight_of(&value).map_err(|m| at.error(m))?, at.clone());
    } else if let Some(slot) = term.params.iter_mut().find(|(k, _)| k.value == field) {
        slot.1 = located(value);
    } else {
        term.params.push((key, located(value)));
    }
    Ok(())
}
