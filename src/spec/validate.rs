//! Checks a spec before any computation: stage names and order, variables, solvers and
//! their settings, term kinds, weights (finite, >= 0), parameters, and that every term
//! reads only variables its stage declares. Every message starts with the place
//! (file, line, column) of the value at fault.

use super::document::{Located, SpecDoc, Weight};
use super::registry::{quoted, ParamInfo, Registry, Value};
use super::stages::{self, STROKES};
use crate::error::Result;

fn check_settings(
    what: &str,
    given: &[(Located<String>, Located<Value>)],
    known: &[ParamInfo],
) -> Result<()> {
    for (i, (k, v)) in given.iter().enumerate() {
        let Some(info) = known.iter().find(|p| p.name == k.value) else {
            let names: Vec<&str> = known.iter().map(|p| p.name).collect();
            return Err(k.at.error(format!(
                "{what}: unknown key {:?} (known: {})",
                k.value,
                if names.is_empty() {
                    "none".to_string()
                } else {
                    quoted(&names)
                }
            )));
        };
        if given[..i].iter().any(|(k2, _)| k2.value == k.value) {
            return Err(k.at.error(format!("{what}: {:?} is given twice", k.value)));
        }
        info.kind
            .check(&v.value)
            .map_err(|m| v.at.error(format!("{what}: {}: {m}", k.value)))?;
    }
    Ok(())
}

/// Checks everything that can be checked without the inputs.
pub fn validate(spec: &SpecDoc, registry: &Registry) -> Result<()> {
    let file = super::document::At(format!("{} line 1, column 1", spec.origin));
    check_settings("[strokes]", &spec.strokes, STROKES)?;
    if spec.stages.is_empty() {
        return Err(file.error(format!(
            "the spec lists no [[stage]]; stages run in the order {}",
            quoted(&stages::stage_names())
        )));
    }
    for (k, st) in spec.stages.iter().enumerate() {
        let name = &st.name;
        let Some((index, info)) = stages::stage(&name.value) else {
            return Err(name.at.error(format!(
                "unknown stage {:?} (known: {})",
                name.value,
                quoted(&stages::stage_names())
            )));
        };
        if index != k {
            return Err(name.at.error(format!(
                "stage {:?} is stage {} of the pipeline but listed as stage {}: stages run in the order {} and each needs the one before it",
                name.value,
                index + 1,
                k + 1,
                quoted(&stages::stage_names())
            )));
        }
        // Variables.
        if st.variables.is_empty() {
            return Err(st.at.error(format!(
                "stage {}: variables is empty (its variables: {})",
                info.name,
                quoted(info.variables)
            )));
        }
        for (i, v) in st.variables.iter().enumerate() {
            if !info.variables.contains(&v.value.as_str()) {
                return Err(v.at.error(format!(
                    "stage {} has no variable {:?} (its variables: {})",
                    info.name,
                    v.value,
                    quoted(info.variables)
                )));
            }
            if st.variables[..i].iter().any(|w| w.value == v.value) {
                return Err(v
                    .at
                    .error(format!("variable {:?} is listed twice", v.value)));
            }
        }
        // Constraints.
        for c in &st.constraints {
            if !info.constraints.contains(&c.value.as_str()) {
                return Err(c.at.error(format!(
                    "stage {} has no constraint {:?} ({})",
                    info.name,
                    c.value,
                    if info.constraints.is_empty() {
                        "it has none".to_string()
                    } else {
                        format!("it always enforces {}", quoted(info.constraints))
                    }
                )));
            }
        }
        // Solver.
        let kind = &st.solver.kind;
        let Some(solver) = info.solvers.iter().find(|s| s.kind == kind.value) else {
            let names: Vec<&str> = info.solvers.iter().map(|s| s.kind).collect();
            return Err(kind.at.error(format!(
                "stage {}: unknown solver {:?} (known: {})",
                info.name,
                kind.value,
                quoted(&names)
            )));
        };
        check_settings(
            &format!("stage {} solver {}", info.name, solver.kind),
            &st.solver.settings,
            solver.settings,
        )?;
        // Terms.
        for (i, t) in st.terms.iter().enumerate() {
            let Some(tk) = registry.get(&t.kind.value) else {
                return Err(t.kind.at.error(format!(
                    "unknown term kind {:?} (known: {})",
                    t.kind.value,
                    quoted(&registry.names())
                )));
            };
            if !tk.stages().contains(&info.name) {
                return Err(t.kind.at.error(format!(
                    "term kind {:?} belongs to stage {}, not {}",
                    t.kind.value,
                    quoted(tk.stages()),
                    info.name
                )));
            }
            if st.terms[..i].iter().any(|u| u.kind.value == t.kind.value) {
                return Err(t.kind.at.error(format!(
                    "stage {}: term kind {:?} is listed twice",
                    info.name, t.kind.value
                )));
            }
            match t.weight.value {
                Weight::Number(w) if !w.is_finite() => {
                    return Err(t
                        .weight
                        .at
                        .error(format!("term {}: weight {w} is not finite", t.kind.value)))
                }
                Weight::Number(w) if w < 0.0 => {
                    return Err(t.weight.at.error(format!(
                        "term {}: weight {w} is negative (weights are >= 0)",
                        t.kind.value
                    )))
                }
                Weight::Preset if !(info.name == "bend2d" && t.kind.value == "vector_strokes") => {
                    return Err(t.weight.at.error(format!(
                        "term {}: weight \"preset\" is only for bend2d's vector_strokes",
                        t.kind.value
                    )))
                }
                _ => {}
            }
            check_settings(&format!("term {}", t.kind.value), &t.params, tk.params())?;
            let params = t
                .params
                .iter()
                .map(|(k, v)| (k.value.clone(), v.value.clone()))
                .collect();
            for var in tk.variables(&params) {
                if !st.variables.iter().any(|v| v.value == var) {
                    return Err(t.kind.at.error(format!(
                        "term {} reads variable {var:?}, which stage {} does not declare (variables = [{}])",
                        t.kind.value,
                        info.name,
                        st.variables
                            .iter()
                            .map(|v| format!("{:?}", v.value))
                            .collect::<Vec<_>>()
                            .join(", ")
                    )));
                }
            }
        }
        if info.name == "harmonic" {
            let smooth = st.terms.iter().find(|t| t.kind.value == "cross_smooth");
            match smooth.map(|t| t.weight.value) {
                Some(Weight::Number(w)) if w > 0.0 => {}
                Some(_) => {
                    return Err(smooth.expect("found").weight.at.error(
                        "term cross_smooth: the harmonic stage needs a positive E_smooth weight (the greedy solver divides the others by it)",
                    ))
                }
                None => {
                    return Err(st.at.error(
                        "stage harmonic: a term of kind \"cross_smooth\" (E_smooth, Eq. 5) is required",
                    ))
                }
            }
            let strokes = st.terms.iter().find(|t| t.kind.value == "angle_strokes");
            match strokes.map(|t| t.weight.value) {
                Some(Weight::Number(w)) if w > 0.0 => {}
                Some(_) => {
                    return Err(strokes.expect("found").weight.at.error(
                        "term angle_strokes: the harmonic stage needs a positive E_strokes weight",
                    ))
                }
                None => {
                    return Err(st.at.error(
                        "stage harmonic: a term of kind \"angle_strokes\" (E_strokes, Eq. 5) is required",
                    ))
                }
            }
        }
    }
    Ok(())
}
