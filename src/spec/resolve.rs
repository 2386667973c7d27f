//! A checked spec resolved into the run's parameters: each stage's solver table
//! deserialized into its parameter struct ([`super::settings::overlay`]), each term and
//! constraint looked up in the registry. The stages then build their models from these
//! lists and nothing else.

use super::document::{SpecDoc, StageSpec, Weight};
use super::registry::{Registry, StageConstraint, StageModel, StageTerm};
use super::settings::overlay;
use super::stages;
use crate::error::Result;
use crate::height::HeightParams;
use crate::param::ParamParams;
use crate::pipeline::bend2d::Bend2dParams;
use crate::pipeline::bend3d::Bend3dParams;
use crate::pipeline::refine3d::{Refine3dParams, Refine3dSolver};
use crate::pipeline::run::{Preset, RunParams, StagePlan};
use crate::sketch::StrokeParams;
use crate::solvers::greedy_miq::GreedyParams;

/// The terms and constraints of one stage, `preset` resolving `weight = "preset"`.
fn stage_model(st: &StageSpec, preset: Preset, registry: &Registry) -> Result<StageModel> {
    let mut model = StageModel::default();
    for t in &st.terms {
        let kind = registry.get(&t.kind.value).ok_or_else(|| {
            t.kind
                .at
                .error(format!("unknown term kind {:?}", t.kind.value))
        })?;
        model.terms.push(StageTerm {
            name: t.name().to_string(),
            kind,
            weight: match t.weight.value {
                Weight::Number(w) => w,
                Weight::Preset => preset.w_strokes_bend2d(),
            },
            params: t
                .params
                .iter()
                .map(|(k, v)| (k.value.clone(), v.value.clone()))
                .collect(),
        });
    }
    for c in &st.constraints {
        let kind = registry
            .get_constraint(&c.value)
            .ok_or_else(|| c.at.error(format!("unknown constraint kind {:?}", c.value)))?;
        model.constraints.push(StageConstraint { kind });
    }
    Ok(model)
}

/// The run parameters of a spec checked by [`super::validate::validate`], for `preset`.
pub fn run_params(spec: &SpecDoc, preset: Preset, registry: &Registry) -> Result<RunParams> {
    let strokes = overlay(
        &StrokeParams::with_sigma_s(preset.sigma_s()),
        &spec.strokes,
        "[strokes]",
    )?;
    let mut cross_field = None;
    let mut bend2d = None;
    let mut bend3d = None;
    let mut refine3d = None;
    let mut integrate = None;
    let mut height = None;
    let mut param = None;
    for st in &spec.stages {
        let model = stage_model(st, preset, registry)?;
        let what = format!("stage {} solver {}", st.name.value, st.solver.kind.value);
        let given = &st.solver.settings;
        match st.name.value.as_str() {
            "cross_field" => {
                let settings = overlay(&GreedyParams::default(), given, &what)?;
                cross_field = Some(StagePlan { settings, model });
            }
            "bend2d" => {
                let mut settings = overlay(&Bend2dParams::default(), given, &what)?;
                settings.solver =
                    stages::bend2d_solver(&st.solver.kind.value).ok_or_else(|| {
                        st.solver
                            .kind
                            .at
                            .error(format!("unknown bend2d solver {:?}", st.solver.kind.value))
                    })?;
                bend2d = Some(StagePlan { settings, model });
            }
            "bend3d" => {
                let settings = overlay(&Bend3dParams::default(), given, &what)?;
                bend3d = Some(StagePlan { settings, model });
            }
            "refine3d" => {
                let mut settings = overlay(&Refine3dParams::default(), given, &what)?;
                settings.solver =
                    Refine3dSolver::from_word(&st.solver.kind.value).ok_or_else(|| {
                        st.solver.kind.at.error(format!(
                            "unknown refine3d solver {:?}",
                            st.solver.kind.value
                        ))
                    })?;
                refine3d = Some(StagePlan { settings, model });
            }
            "integrate" => {
                let settings = overlay(&HeightParams::default(), given, &what)?;
                integrate = Some(StagePlan { settings, model });
            }
            "height" => {
                let settings = overlay(&HeightParams::default(), given, &what)?;
                height = Some(StagePlan { settings, model });
            }
            "param" => {
                let settings = overlay(&ParamParams::default(), given, &what)?;
                param = Some(StagePlan { settings, model });
            }
            other => return Err(st.name.at.error(format!("unknown stage {other:?}"))),
        }
    }
    let cross_field = cross_field.ok_or_else(|| {
        crate::error::Error::input(format!(
            "{}: the spec lists no cross_field stage",
            spec.origin
        ))
    })?;
    Ok(RunParams {
        preset,
        strokes,
        cross_field,
        bend2d,
        bend3d,
        refine3d,
        integrate,
        height,
        param,
        texture: None,
        hatching_spacing: crate::render::hatching::SPACING,
        layer_jobs: 0,
        check_single_level: false,
    })
}
