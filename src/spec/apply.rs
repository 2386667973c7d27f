//! A checked spec mapped onto the pipeline's parameters ([`RunParams`]): stage terms set
//! the weights their stage uses, generic terms become [`ExtraTerm`]s the stage builds,
//! solver settings set the solver's parameters. A stage term a spec leaves out gets
//! weight 0.

use super::document::{SpecDoc, StageSpec, Weight};
use super::registry::{ExtraTerm, Registry, Value};
use crate::error::Result;
use crate::pipeline::run::{Preset, RunParams, Stage};
use crate::solvers::LinearMethod;

fn weight(st: &StageSpec, kind: &str) -> Option<Weight> {
    st.terms
        .iter()
        .find(|t| t.kind.value == kind)
        .map(|t| t.weight.value)
}

fn number(st: &StageSpec, kind: &str) -> f64 {
    match weight(st, kind) {
        Some(Weight::Number(w)) => w,
        _ => 0.0,
    }
}

fn linear(name: &str, tol: f64, max_iters: usize) -> LinearMethod {
    match name {
        "pcg" => LinearMethod::Pcg {
            tol,
            max_iters: 2000.max(max_iters),
        },
        "amg" => LinearMethod::AmgPcg { tol, max_iters },
        _ => LinearMethod::Cholesky,
    }
}

fn extras(st: &StageSpec, registry: &Registry) -> Vec<ExtraTerm> {
    st.terms
        .iter()
        .filter_map(|t| {
            let kind = registry.get(&t.kind.value)?;
            if super::kinds::STAGE_TERMS
                .iter()
                .any(|s| s.kind == kind.kind())
            {
                return None;
            }
            Some(ExtraTerm {
                kind,
                weight: match t.weight.value {
                    Weight::Number(w) => w,
                    Weight::Preset => 0.0,
                },
                params: t
                    .params
                    .iter()
                    .map(|(k, v)| (k.value.clone(), v.value.clone()))
                    .collect(),
            })
        })
        .collect()
}

/// The run parameters of a spec checked by [`super::validate::validate`], for `preset`.
pub fn run_params(spec: &SpecDoc, preset: Preset, registry: &Registry) -> Result<RunParams> {
    let mut p = RunParams::from_preset(preset);
    for (k, v) in &spec.strokes {
        p.set(&format!("strokes.{}={}", k.value, v.value.to_toml()))
            .map_err(|e| v.at.error(e))?;
    }
    let mut last = Stage::Harmonic;
    for st in &spec.stages {
        let settings = |set: &mut RunParams, prefix: &str| -> Result<()> {
            for (k, v) in &st.solver.settings {
                if k.value == "linear" || k.value == "unit_2d" {
                    continue;
                }
                // Choices go over as the bare word (`branch_newton = "off"` -> `...=off`).
                let value = match &v.value {
                    Value::Text(t) => t.clone(),
                    other => other.to_toml(),
                };
                set.set(&format!("{prefix}.{}={value}", k.value))
                    .map_err(|e| v.at.error(e))?;
            }
            Ok(())
        };
        let linear_choice = st
            .solver
            .settings
            .iter()
            .find(|(k, _)| k.value == "linear")
            .and_then(|(_, v)| v.value.as_str().map(str::to_string));
        match st.name.value.as_str() {
            "harmonic" => {
                let smooth = number(st, "cross_smooth");
                if !(smooth > 0.0) {
                    return Err(st.at.error("stage harmonic needs cross_smooth > 0"));
                }
                p.harmonic.w_strokes = number(st, "angle_strokes") / smooth;
                p.harmonic.w_beta = number(st, "beta") / smooth;
                if !(p.harmonic.w_strokes > 0.0) {
                    return Err(st.at.error("stage harmonic needs angle_strokes > 0"));
                }
                settings(&mut p, "harmonic")?;
                if let Some(l) = linear_choice {
                    p.set(&format!("harmonic.solver={l}"))
                        .map_err(|e| st.solver.at.error(e))?;
                }
                last = Stage::Harmonic;
            }
            "bend2d" => {
                p.bend2d.w_bend = number(st, "bend2d");
                match weight(st, "vector_strokes") {
                    Some(Weight::Preset) => {}
                    Some(Weight::Number(w)) => p.bend2d.w_strokes = w,
                    None => p.bend2d.w_strokes = 0.0,
                }
                p.bend2d.eps_h = number(st, "cross_harmonic");
                p.set(&format!("bend2d.solver={}", st.solver.kind.value))
                    .map_err(|e| st.solver.kind.at.error(e))?;
                settings(&mut p, "bend2d")?;
                if let Some(l) = linear_choice {
                    p.bend2d.linear = linear(&l, 1e-4, 500);
                }
                p.bend2d.extra = extras(st, registry);
                last = Stage::Bend2d;
            }
            "bend3d" => {
                p.bend3d.w_bend = number(st, "bend3d");
                p.bend3d.eps_f = number(st, "foreshortening");
                settings(&mut p, "bend3d")?;
                if let Some(l) = linear_choice {
                    p.bend3d.linear = linear(&l, 1e-8, 500);
                }
                if let Some((_, v)) = st
                    .solver
                    .settings
                    .iter()
                    .find(|(k, _)| k.value == "unit_2d")
                {
                    p.bend3d.unit_2d = v.value == Value::Bool(true);
                }
                p.bend3d.extra = extras(st, registry);
                last = Stage::Bend3d;
            }
            other => return Err(st.name.at.error(format!("unknown stage {other:?}"))),
        }
    }
    p.stop_after = last;
    Ok(p)
}
