//! Checks a spec before any computation: stage names and order, variables, solvers,
//! term and constraint kinds, term names, weights (finite, >= 0), term parameters
//! (types, then each kind's own check, e.g. an expression's syntax), that every term
//! reads only variables its stage declares, and every setting by deserializing it into
//! its stage's parameter struct. Every message starts with the place (file, line,
//! column, or the `--set` that wrote the value) of the value at fault.

/// The smallest nonzero term weight: below it a term's energy is lost in the rounding of
/// the others (and subnormal weights once hung the convergence plot).
pub const MIN_WEIGHT: f64 = 1e-12;
/// The largest term weight.
pub const MAX_WEIGHT: f64 = 1e12;

use super::document::{Located, SpecDoc, Weight};
use super::registry::{quoted, ParamInfo, Registry, Value};
use super::settings::known_list;
use super::stages;
use crate::error::Result;

/// Keys of a term table beside `params`: a misspelt one inside `params` is named with
/// them, so that `params = { wieght = 1 }` is answered with "weight", not "it has none".
const TERM_KEYS: &[&str] = &["weight", "name"];

fn check_params(
    what: &str,
    at: &super::document::At,
    given: &[(Located<String>, Located<Value>)],
    known: &[ParamInfo],
) -> Result<()> {
    for (i, (k, v)) in given.iter().enumerate() {
        let Some(info) = known.iter().find(|p| p.name == k.value) else {
            return Err(k.at.error(unknown_param(what, &k.value, known)));
        };
        if given[..i].iter().any(|(k2, _)| k2.value == k.value) {
            return Err(k.at.error(format!("{what}: {:?} is given twice", k.value)));
        }
        info.kind
            .check(&v.value)
            .map_err(|m| v.at.error(format!("{what}: {}: {m}", k.value)))?;
    }
    for p in known.iter().filter(|p| p.required) {
        if !given.iter().any(|(k, _)| k.value == p.name) {
            return Err(at.error(format!(
                "{what}: the parameter {:?} is required ({})",
                p.name, p.doc
            )));
        }
    }
    Ok(())
}

/// "unknown parameter" with the nearest of the kind's parameters and the term's own keys,
/// and where a term key belongs when one was put into `params`.
fn unknown_param(what: &str, key: &str, known: &[ParamInfo]) -> String {
    let mut names: Vec<String> = known.iter().map(|p| p.name.to_string()).collect();
    names.extend(TERM_KEYS.iter().map(|k| k.to_string()));
    let mut msg = format!(
        "{what}: unknown parameter {key:?} in params ({})",
        known_list(key, &names)
    );
    let beside = TERM_KEYS
        .iter()
        .find(|t| **t == key || super::settings::nearest(key, std::iter::once(**t)).len() == 1);
    if let Some(t) = beside {
        msg.push_str(&format!(
            "; {t} is a key of the term table beside kind, not a parameter"
        ));
    }
    msg
}

/// Checks everything that can be checked without the inputs.
pub fn validate(spec: &SpecDoc, registry: &Registry) -> Result<()> {
    let file = super::document::At(format!("{} line 1, column 1", spec.origin));
    if spec.stages.is_empty() {
        return Err(file.error(format!(
            "the spec lists no [[stage]]; stages run in the order {}",
            quoted(&stages::stage_names())
        )));
    }
    for (k, st) in spec.stages.iter().enumerate() {
        let name = &st.name;
        let Some((index, info)) = stages::stage(&name.value) else {
            let known: Vec<String> = stages::stage_names()
                .iter()
                .map(|s| s.to_string())
                .collect();
            return Err(name.at.error(format!(
                "unknown stage {:?} ({})",
                name.value,
                known_list(&name.value, &known)
            )));
        };
        // Optional stages (refine3d) count only where the spec lists them.
        let order: Vec<&str> = stages::STAGES
            .iter()
            .filter(|s| !s.optional || spec.stages.iter().any(|t| t.name.value == s.name))
            .map(|s| s.name)
            .collect();
        let position = order.iter().position(|s| *s == info.name).unwrap_or(index);
        if position != k {
            return Err(name.at.error(format!(
                "stage {:?} is stage {} of the pipeline but listed as stage {}: stages run in the order {} and each needs the one before it",
                name.value,
                position + 1,
                k + 1,
                quoted(&order)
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
        let declared: Vec<&str> = st.variables.iter().map(|v| v.value.as_str()).collect();
        let reads = |vars: Vec<String>, what: &str, at: &super::document::At| -> Result<()> {
            for var in vars {
                if !declared.contains(&var.as_str()) {
                    return Err(at.error(format!(
                        "{what} reads variable {var:?}, which stage {} does not declare (variables = [{}])",
                        info.name,
                        declared.iter().map(|v| format!("{v:?}")).collect::<Vec<_>>().join(", ")
                    )));
                }
            }
            Ok(())
        };
        // Constraints.
        for (i, c) in st.constraints.iter().enumerate() {
            let Some(ck) = registry.get_constraint(&c.value) else {
                let hint = if registry.get(&c.value).is_some() {
                    format!("{:?} is a term kind: list it as a [[stage.term]]", c.value)
                } else {
                    let known: Vec<String> = registry
                        .constraint_names()
                        .iter()
                        .map(|s| s.to_string())
                        .collect();
                    format!(
                        "unknown constraint kind {:?} ({})",
                        c.value,
                        known_list(&c.value, &known)
                    )
                };
                return Err(c.at.error(hint));
            };
            if !ck.stages().contains(&info.name) {
                return Err(c.at.error(format!(
                    "constraint {:?} belongs to stage {}, not {}",
                    c.value,
                    quoted(ck.stages()),
                    info.name
                )));
            }
            if st.constraints[..i].iter().any(|d| d.value == c.value) {
                return Err(c
                    .at
                    .error(format!("constraint {:?} is listed twice", c.value)));
            }
            reads(ck.variables(), &format!("constraint {}", c.value), &c.at)?;
        }
        // Solver.
        let kind = &st.solver.kind;
        if !info.solvers.iter().any(|s| s.kind == kind.value) {
            let names: Vec<String> = info.solvers.iter().map(|s| s.kind.to_string()).collect();
            return Err(kind.at.error(format!(
                "stage {}: unknown solver {:?} ({})",
                info.name,
                kind.value,
                known_list(&kind.value, &names)
            )));
        }
        // Terms.
        for (i, t) in st.terms.iter().enumerate() {
            let Some(tk) = registry.get(&t.kind.value) else {
                let msg = if registry.get_constraint(&t.kind.value).is_some() {
                    format!(
                        "{:?} is a constraint kind, not a term: list it in the stage's constraints = [{:?}]",
                        t.kind.value, t.kind.value
                    )
                } else {
                    let known: Vec<String> =
                        registry.names().iter().map(|s| s.to_string()).collect();
                    format!(
                        "unknown term kind {:?} ({})",
                        t.kind.value,
                        known_list(&t.kind.value, &known)
                    )
                };
                return Err(t.kind.at.error(msg));
            };
            if !tk.stages().contains(&info.name) {
                return Err(t.kind.at.error(format!(
                    "term kind {:?} belongs to stage {}, not {}",
                    t.kind.value,
                    quoted(tk.stages()),
                    info.name
                )));
            }
            let at_name = t.name.as_ref().map_or(&t.kind.at, |n| &n.at);
            if t.name().is_empty() || t.name().contains(['.', '=', ' ']) {
                return Err(at_name.error(format!(
                    "term name {:?}: a name is a non-empty word without dots, spaces or '='",
                    t.name()
                )));
            }
            if st.terms[..i].iter().any(|u| u.name() == t.name()) {
                return Err(at_name.error(format!(
                    "stage {}: two terms are named {:?}; give one of them another name = \"...\"",
                    info.name,
                    t.name()
                )));
            }
            match t.weight.value {
                Weight::Number(w) if !w.is_finite() => {
                    return Err(t
                        .weight
                        .at
                        .error(format!("term {}: weight {w} is not finite", t.name())))
                }
                Weight::Number(w) if w < 0.0 => {
                    return Err(t.weight.at.error(format!(
                        "term {}: weight {w} is negative (weights are >= 0)",
                        t.name()
                    )))
                }
                Weight::Number(w) if w != 0.0 && !(MIN_WEIGHT..=MAX_WEIGHT).contains(&w) => {
                    return Err(t.weight.at.error(format!(
                        "term {}: weight {w:.3e} is outside [{MIN_WEIGHT:e}, {MAX_WEIGHT:e}] (or 0 to switch the term off): energies that far apart are below the solvers' rounding",
                        t.name()
                    )))
                }
                Weight::Preset if !(info.name == "bend2d" && t.kind.value == "vector_strokes") => {
                    return Err(t.weight.at.error(format!(
                        "term {}: weight \"preset\" is only for bend2d's vector_strokes",
                        t.name()
                    )))
                }
                _ => {}
            }
            check_params(
                &format!("term {}", t.name()),
                &t.kind.at,
                &t.params,
                tk.params(),
            )?;
            let params = t
                .params
                .iter()
                .map(|(k, v)| (k.value.clone(), v.value.clone()))
                .collect();
            if let Err(e) = tk.check(info.name, &params, &declared) {
                let at = e
                    .param
                    .as_ref()
                    .and_then(|p| t.params.iter().find(|(k, _)| &k.value == p))
                    .map_or(&t.kind.at, |(_, v)| &v.at);
                let place = match e.offset {
                    Some(o) => format!(
                        " (at character {} of {})",
                        o + 1,
                        e.param.as_deref().unwrap_or("it")
                    ),
                    None => String::new(),
                };
                return Err(at.error(format!("term {}{place}: {}", t.name(), e.message)));
            }
            reads(
                tk.variables(&params),
                &format!("term {}", t.name()),
                &t.kind.at,
            )?;
        }
        if info.name == "cross_field" {
            check_cross_field(st)?;
        }
    }
    if spec.stages[0].name.value != "cross_field" {
        return Err(file.error("the first stage must be cross_field"));
    }
    // Settings: deserialized into the stages' parameter structs, as the run will.
    super::resolve::run_params(spec, crate::pipeline::run::Preset::Default, registry).map(|_| ())
}

/// The greedy solver of Eq. 5 needs the smoothness term that carries the transitions and
/// a stroke term to anchor the field.
fn check_cross_field(st: &super::document::StageSpec) -> Result<()> {
    let smooth = st.terms.iter().find(|t| t.kind.value == "cross_smooth");
    match smooth.map(|t| t.weight.value) {
        Some(Weight::Number(w)) if w > 0.0 => {}
        Some(_) => {
            return Err(smooth.expect("found").weight.at.error(
                "term cross_smooth: the cross_field stage needs a positive E_smooth weight",
            ))
        }
        None => {
            return Err(st.at.error(
                "stage cross_field: a term of kind \"cross_smooth\" (E_smooth, Eq. 5) is required: it carries the transitions p_ij the greedy solver chooses",
            ))
        }
    }
    let strokes = st.terms.iter().find(|t| t.kind.value == "angle_strokes");
    match strokes.map(|t| t.weight.value) {
        Some(Weight::Number(w)) if w > 0.0 => Ok(()),
        Some(_) => {
            Err(strokes.expect("found").weight.at.error(
                "term angle_strokes: the cross_field stage needs a positive E_strokes weight",
            ))
        }
        None => Err(st.at.error(
            "stage cross_field: a term of kind \"angle_strokes\" (E_strokes, Eq. 5) is required",
        )),
    }
}
