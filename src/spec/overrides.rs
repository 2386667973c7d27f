//! `--set KEY=VALUE` overrides of a spec, one syntax: the key is a path into the spec.
//!
//! - `strokes.KEY` — the `[strokes]` table (`strokes.sigma_s=3`);
//! - `STAGE.solver.KEY` — a stage's solver settings, `STAGE.solver.kind` its solver
//!   (`bend3d.solver.max_outer=30`, `bend2d.solver.kind=alternating`);
//! - `STAGE.TERM.weight`, `STAGE.TERM.PARAM` — a term by its name
//!   (`bend2d.cross_harmonic.weight=0.05`); a registered kind the stage lacks is added
//!   (`bend3d.z_harmonic.weight=1`).
//!
//! The result is checked again like a file, each value located at its `--set`.

use super::document::{scalar, weight_of, At, Located, SpecDoc, TermSpec, Weight};
use super::registry::{Registry, Value};
use super::settings::nearest;
use super::stages;
use crate::error::{Error, Result};

/// A `--set` value as TOML reads it; a bare word is a string.
fn parse_value(text: &str) -> std::result::Result<Value, String> {
    match toml::from_str::<toml::Table>(&format!("v = {text}")) {
        Ok(mut t) => scalar(t.remove("v").unwrap_or(toml::Value::String(text.into()))),
        Err(_) => Ok(Value::Text(text.to_string())),
    }
}

/// Every key `--set` accepts on `spec`: what the spec holds and its defaults.
pub fn keys(spec: &SpecDoc, registry: &Registry) -> Vec<String> {
    let mut keys: Vec<String> = (stages::STROKES.defaults)()
        .keys()
        .map(|k| format!("strokes.{k}"))
        .collect();
    for st in &spec.stages {
        let name = &st.name.value;
        let Some((_, info)) = stages::stage(name) else {
            continue;
        };
        keys.push(format!("{name}.solver.kind"));
        keys.extend(
            (info.settings.defaults)()
                .keys()
                .map(|k| format!("{name}.solver.{k}")),
        );
        for t in &st.terms {
            keys.push(format!("{name}.{}.weight", t.name()));
            if let Some(kind) = registry.get(&t.kind.value) {
                keys.extend(
                    kind.params()
                        .iter()
                        .map(|p| format!("{name}.{}.{}", t.name(), p.name)),
                );
            }
        }
    }
    keys
}

/// Keys of earlier versions (before the spec held every weight), with the key that sets
/// the same value now.
const RENAMED: &[(&str, &str)] = &[
    ("harmonic.w_strokes", "cross_field.angle_strokes.weight"),
    ("harmonic.w_beta", "cross_field.beta.weight"),
    ("harmonic.solver", "cross_field.solver.linear"),
    ("bend2d.w_strokes", "bend2d.vector_strokes.weight"),
    ("bend2d.eps_h", "bend2d.cross_harmonic.weight"),
    ("bend2d.solver", "bend2d.solver.kind"),
    ("bend3d.eps_f", "bend3d.foreshortening.weight"),
];

/// The message for a key that is not in [`keys`].
fn unknown(at: &At, key: &str, spec: &SpecDoc, registry: &Registry) -> Error {
    let all = keys(spec, registry);
    let mut near = nearest(key, all.iter().map(String::as_str));
    // An old key, or a key of another stage name: compare without the stage.
    if let Some((_, new)) = RENAMED.iter().find(|(old, _)| *old == key) {
        near.insert(0, new);
    } else if let Some((old_stage, rest)) = key.split_once('.') {
        let rest_near = nearest(
            rest,
            all.iter().filter_map(|k| k.split_once('.').map(|(_, r)| r)),
        );
        for r in rest_near {
            if let Some(full) = all
                .iter()
                .find(|k| k.ends_with(&format!(".{r}")) && !k.starts_with(old_stage))
            {
                if !near.contains(&full.as_str()) {
                    near.push(full);
                }
            }
        }
        // Same stage, any of its keys with a close last part.
        let last = key.rsplit('.').next().unwrap_or(key);
        for k in all
            .iter()
            .filter(|k| k.starts_with(&format!("{old_stage}.")))
        {
            let kl = k.rsplit('.').next().unwrap_or(k);
            if super::settings::edit_distance(last, kl) <= 1 && !near.contains(&k.as_str()) {
                near.push(k);
            }
        }
    }
    near.truncate(4);
    let hint = if near.is_empty() {
        "keys are strokes.KEY, STAGE.solver.KEY or STAGE.TERM.PARAM; `bendfield energies --show NAME` lists a spec's terms".to_string()
    } else {
        format!("nearest existing keys: {}", near.join(", "))
    };
    at.error(format!("unknown key {key:?} ({hint})"))
}

/// Applies one override to `spec`.
pub fn apply(spec: &mut SpecDoc, assignment: &str, registry: &Registry) -> Result<()> {
    let at = At(format!("--set {assignment}"));
    let (key, value) = assignment
        .split_once('=')
        .ok_or_else(|| Error::input(format!("--set {assignment:?}: expected KEY=VALUE")))?;
    let key = key.trim();
    let value = parse_value(value.trim()).map_err(|m| at.error(m))?;
    let located = |v: Value| Located::new(v, at.clone());
    let parts: Vec<&str> = key.split('.').collect();
    match parts[..] {
        ["strokes", field] => {
            if !(stages::STROKES.defaults)().contains_key(field) {
                return Err(unknown(&at, key, spec, registry));
            }
            set_in(&mut spec.strokes, field, located(value), &at);
            Ok(())
        }
        [stage, "solver", field] => {
            let Some(st) = spec.stages.iter_mut().find(|s| s.name.value == stage) else {
                return Err(unknown(&at, key, spec, registry));
            };
            if field == "kind" {
                let Value::Text(kind) = value else {
                    return Err(at.error("solver kind: expected a word"));
                };
                st.solver.kind = Located::new(kind, at.clone());
                return Ok(());
            }
            let known = stages::stage(stage)
                .is_some_and(|(_, info)| (info.settings.defaults)().contains_key(field));
            if !known {
                return Err(unknown(&at, key, spec, registry));
            }
            set_in(&mut st.solver.settings, field, located(value), &at);
            Ok(())
        }
        [stage, term, field] => {
            let Some(k) = spec.stages.iter().position(|s| s.name.value == stage) else {
                return Err(unknown(&at, key, spec, registry));
            };
            let position = spec.stages[k].terms.iter().position(|t| t.name() == term);
            let kind = match position {
                Some(p) => registry.get(&spec.stages[k].terms[p].kind.value),
                None => registry
                    .get(term)
                    .filter(|kind| kind.stages().contains(&stage)),
            };
            let Some(kind) = kind else {
                return Err(unknown(&at, key, spec, registry));
            };
            if field != "weight" && !kind.params().iter().any(|p| p.name == field) {
                // The term is known: name its own keys, nearest first.
                let mut names = vec![format!("{stage}.{term}.weight")];
                names.extend(
                    kind.params()
                        .iter()
                        .map(|p| format!("{stage}.{term}.{}", p.name)),
                );
                return Err(at.error(format!(
                    "unknown key {key:?}: the term {term:?} of stage {stage} has no key {field:?} ({})",
                    super::settings::known_list(key, &names)
                )));
            }
            let st = &mut spec.stages[k];
            let t = match position {
                Some(p) => &mut st.terms[p],
                None => {
                    st.terms.push(TermSpec {
                        name: None,
                        kind: Located::new(term.to_string(), at.clone()),
                        weight: Located::new(Weight::Number(0.0), at.clone()),
                        params: Vec::new(),
                        at: at.clone(),
                    });
                    st.terms.last_mut().expect("just pushed")
                }
            };
            if field == "weight" {
                t.weight = Located::new(weight_of(&value).map_err(|m| at.error(m))?, at.clone());
            } else {
                set_in(&mut t.params, field, located(value), &at);
            }
            Ok(())
        }
        _ => Err(unknown(&at, key, spec, registry)),
    }
}

fn set_in(
    table: &mut Vec<(Located<String>, Located<Value>)>,
    field: &str,
    value: Located<Value>,
    at: &At,
) {
    match table.iter_mut().find(|(k, _)| k.value == field) {
        Some(slot) => slot.1 = value,
        None => table.push((Located::new(field.to_string(), at.clone()), value)),
    }
}
