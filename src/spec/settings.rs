//! Typed settings: a spec's `[strokes]` table and each stage's `solver` table deserialize
//! (serde) straight into the parameter struct of their stage, on top of its defaults
//! (its `Default` impl, or the preset's stroke parameters), with unknown keys refused.
//!
//! Each key is applied in turn and the struct deserialized again, so a bad value is
//! blamed on the key (and the file position or `--set`) that brought it.

use super::document::Located;
use crate::error::Result;
use crate::term_kind::{quoted, Value};
use serde::de::DeserializeOwned;
use serde::Serialize;

/// The settings of `base` as a TOML table (what the docs list as defaults).
pub fn table_of<T: Serialize>(base: &T) -> toml::Table {
    match toml::Value::try_from(base) {
        Ok(toml::Value::Table(t)) => t,
        _ => toml::Table::new(),
    }
}

/// `base` with the `given` settings applied; `what` names the table in messages
/// ("stage bend2d solver", "[strokes]").
pub fn overlay<T: Serialize + DeserializeOwned>(
    base: &T,
    given: &[(Located<String>, Located<Value>)],
    what: &str,
) -> Result<T> {
    let mut table = table_of(base);
    let known: Vec<String> = table.keys().cloned().collect();
    let mut seen: Vec<&str> = Vec::new();
    for (k, v) in given {
        if seen.contains(&k.value.as_str()) {
            return Err(k.at.error(format!("{what}: {:?} is given twice", k.value)));
        }
        seen.push(&k.value);
        let Some(old) = table.get(&k.value) else {
            return Err(k.at.error(format!(
                "{what}: unknown key {:?} ({})",
                k.value,
                known_list(&k.value, &known)
            )));
        };
        let value = typed_like(old, &v.value)
            .map_err(|m| v.at.error(format!("{what}: {}: {m}", k.value)))?;
        table.insert(k.value.clone(), value);
        if let Err(e) = T::deserialize(toml::Value::Table(table.clone())) {
            return Err(v.at.error(format!(
                "{what}: {}: {}",
                k.value,
                serde_message(&e.to_string())
            )));
        }
    }
    T::deserialize(toml::Value::Table(table)).map_err(|e| {
        crate::error::Error::input(format!("{what}: {}", serde_message(&e.to_string())))
    })
}

/// The smallest nonzero value of a number setting (tolerances, sizes): subnormal values
/// make iterative loops and plots misbehave.
pub const MIN_SETTING: f64 = 1e-100;
/// The largest value of a number setting.
pub const MAX_SETTING: f64 = 1e100;
/// The largest whole-number setting (iteration counts and the like): more would not end
/// in any useful time.
pub const MAX_COUNT: u64 = 1_000_000;

/// A spec value as the TOML type of the setting it replaces: whole numbers for counts,
/// and every number finite and >= 0 (all settings are sizes, tolerances or counts).
fn typed_like(old: &toml::Value, v: &Value) -> std::result::Result<toml::Value, String> {
    Ok(match (old, v) {
        (toml::Value::Integer(_), Value::Number(x)) => {
            if !(x.is_finite() && *x >= 0.0 && x.fract() == 0.0 && *x < 9e15) {
                return Err(format!(
                    "expected a whole number >= 0, found {}",
                    v.to_toml()
                ));
            }
            if *x > MAX_COUNT as f64 {
                return Err(format!(
                    "{x:.3e} is over {MAX_COUNT} (counts of iterations, sweeps or passes)"
                ));
            }
            toml::Value::Integer(*x as i64)
        }
        (toml::Value::Float(_), Value::Number(x)) => {
            if !(x.is_finite() && *x >= 0.0) {
                return Err(format!(
                    "expected a finite number >= 0, found {}",
                    v.to_toml()
                ));
            }
            if *x != 0.0 && !(MIN_SETTING..=MAX_SETTING).contains(x) {
                return Err(format!(
                    "{x:.3e} is outside [{MIN_SETTING:e}, {MAX_SETTING:e}] (or 0)"
                ));
            }
            toml::Value::Float(*x)
        }
        (toml::Value::Boolean(_), Value::Bool(b)) => toml::Value::Boolean(*b),
        (toml::Value::String(_), Value::Text(s)) => toml::Value::String(s.clone()),
        (old, v) => return Err(format!("expected {}, found {}", describe(old), v.to_toml())),
    })
}

fn describe(v: &toml::Value) -> &'static str {
    match v {
        toml::Value::Integer(_) => "a whole number",
        toml::Value::Float(_) => "a number",
        toml::Value::Boolean(_) => "true or false",
        toml::Value::String(_) => "a word",
        _ => "a value",
    }
}

/// serde's message in user words: variant lists are kept, backticks become quotes.
fn serde_message(m: &str) -> String {
    let m = m.lines().next().unwrap_or(m).trim();
    let m = m.replace('`', "\"");
    match m.strip_prefix("unknown variant ") {
        Some(rest) => format!("unknown value {rest}"),
        None => m,
    }
}

/// serde's "unknown field `X`, expected one of `a`, `b`" (or "expected `a` or `b`", or
/// "there are no fields") as `unknown key "X" (did you mean ...? known: ...)`, the
/// nearest known names first; None for any other message.
pub fn unknown_field_message(message: &str) -> Option<String> {
    let rest = message.trim().strip_prefix("unknown field `")?;
    let (key, expected) = rest.split_once('`')?;
    let known: Vec<String> = expected
        .split('`')
        .skip(1)
        .step_by(2)
        .map(str::to_string)
        .collect();
    let mut msg = format!("unknown key {key:?} ({})", known_list(key, &known));
    if known.iter().any(|k| k == "params")
        && nearest(key, known.iter().map(String::as_str)).is_empty()
    {
        msg.push_str("; a term kind's parameters go in its params = { ... } table");
    }
    Some(msg)
}

/// "did you mean ...; known: ..." for an unknown name.
pub fn known_list(name: &str, known: &[String]) -> String {
    let near = nearest(name, known.iter().map(String::as_str));
    let all: Vec<&str> = known.iter().map(String::as_str).collect();
    let all = if all.is_empty() {
        "it has none".to_string()
    } else {
        format!("known: {}", quoted(&all))
    };
    match near.as_slice() {
        [] => all,
        near => format!("did you mean {}? {all}", quoted(near)),
    }
}

/// The names closest to `name` by edit distance (at most a third of its length, at
/// least 2), best first, at most 3.
pub fn nearest<'a>(name: &str, candidates: impl Iterator<Item = &'a str>) -> Vec<&'a str> {
    let limit = (name.chars().count() / 3).max(2);
    let mut scored: Vec<(usize, &str)> = candidates
        .map(|c| (edit_distance(name, c), c))
        .filter(|(d, _)| *d <= limit)
        .collect();
    scored.sort();
    scored.dedup();
    scored.into_iter().take(3).map(|(_, c)| c).collect()
}

/// Levenshtein distance over chars.
pub fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut prev = row[0];
        row[0] = i + 1;
        for (j, &cb) in b.iter().enumerate() {
            let cur = row[j + 1];
            row[j + 1] = if ca == cb {
                prev
            } else {
                1 + prev.min(row[j]).min(row[j + 1])
            };
            prev = cur;
        }
    }
    row[b.len()]
}

/// A TOML value as the spec's scalar [`Value`] (settings tables hold scalars only).
pub fn scalar_of(v: &toml::Value) -> Option<Value> {
    match v {
        toml::Value::Integer(i) => Some(Value::Number(*i as f64)),
        toml::Value::Float(x) => Some(Value::Number(*x)),
        toml::Value::Boolean(b) => Some(Value::Bool(*b)),
        toml::Value::String(s) => Some(Value::Text(s.clone())),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn edit_distance_counts_single_edits() {
        assert_eq!(edit_distance("weight", "wieght"), 2);
        assert_eq!(edit_distance("eps_h", "eps_f"), 1);
        assert_eq!(edit_distance("", "abc"), 3);
    }

    #[test]
    fn nearest_names_come_first() {
        let known = ["weight", "iterations", "plateau"];
        assert_eq!(nearest("wieght", known.into_iter()), vec!["weight"]);
        assert!(nearest("zzzzzzzz", known.into_iter()).is_empty());
    }
}
