//! The parameters of a run: the presets of Sec. 9, the stages, and what an energy spec
//! resolves to (each stage's solver settings and the terms of its model).

use crate::height::HeightParams;
use crate::param::ParamParams;
use crate::pipeline::bend2d::Bend2dParams;
use crate::pipeline::bend3d::Bend3dParams;
use crate::pipeline::refine3d::Refine3dParams;
use crate::sketch::StrokeParams;
use crate::solvers::greedy_miq::GreedyParams;
use crate::term_kind::StageModel;
use serde::Serialize;

/// The presets of Sec. 9: sigma_s of the bilateral filter and w_strokes of the 2D
/// BendField stage (Eq. 6); Eq. 5 keeps w_strokes = 1.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Preset {
    /// Clean curves (CrossShade comparison, ground-truth scenes): 3 / 0.1.
    Clean,
    /// Most sketches: 13 / 0.25.
    Default,
    /// Very sketchy drawings (Figs. 3, 17): 23 / 0.25.
    Sketchy,
}

impl Preset {
    pub fn sigma_s(self) -> f64 {
        match self {
            Preset::Clean => 3.0,
            Preset::Default => 13.0,
            Preset::Sketchy => 23.0,
        }
    }
    pub fn w_strokes_bend2d(self) -> f64 {
        match self {
            Preset::Clean => 0.1,
            Preset::Default | Preset::Sketchy => 0.25,
        }
    }
}

/// The last stage to run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Stage {
    /// Stroke constraints and the harmonic cross field of Eq. 5.
    CrossField,
    /// The free-length 2D BendField of Eq. 6, then the local 3D lift (Sec. 5.3).
    Bend2d,
    /// The 3D BendField of Eq. 4 and the normals: the whole Algorithm.
    Bend3d,
    /// The full 3D refinement of the cross after Eq. 4 (optional, issue 13).
    Refine3d,
    /// The frame turned onto the normals of the nearest integrable surface (optional).
    Integrate,
    /// The height field integrated from the normals (Fig. 22).
    Height,
    /// The texture parametrization (Sec. 8, Fig. 21).
    Param,
}

/// One stage of a run: the settings of its solver and the terms (and constraints) of its
/// model, as the energy spec lists them.
#[derive(Debug, Clone, Serialize)]
pub struct StagePlan<S> {
    pub settings: S,
    pub model: StageModel,
}

/// Everything a run needs besides its inputs: what an energy spec resolves to
/// ([`crate::spec::run_params`]).
#[derive(Debug, Clone, Serialize)]
pub struct RunParams {
    pub preset: Preset,
    pub strokes: StrokeParams,
    /// Eq. 5.
    pub cross_field: StagePlan<GreedyParams>,
    /// Eq. 6; absent when the run stops after the cross field.
    pub bend2d: Option<StagePlan<Bend2dParams>>,
    /// Eq. 4; absent when the run stops after the 2D stages and the lift.
    pub bend3d: Option<StagePlan<Bend3dParams>>,
    /// The full 3D refinement after Eq. 4 (all six components of U, V); absent unless the
    /// spec lists it. Its normals replace bend3d's.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub refine3d: Option<StagePlan<Refine3dParams>>,
    /// The frame turned onto the normals of the weighted least-squares height field of the
    /// normals (`crate::integrate`); absent unless the spec lists it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub integrate: Option<StagePlan<crate::integrate::IntegrateParams>>,
    /// Fig. 22; absent when the spec or --stop-after ends earlier.
    pub height: Option<StagePlan<HeightParams>>,
    /// Sec. 8 E_param; absent when the spec or --stop-after ends earlier.
    pub param: Option<StagePlan<ParamParams>>,
    /// Image mapped onto the (s, t) parametrization in `texture.png` (a checkerboard when
    /// absent).
    pub texture: Option<std::path::PathBuf>,
    /// Distance between the streamlines of hatching.png, pixels.
    pub hatching_spacing: f64,
    /// Layers of one drawing solved at once (0: one per thread of the pool, at most one
    /// per layer). Not a parameter of the result: every count gives the same bytes.
    #[serde(skip)]
    pub layer_jobs: usize,
    /// `run --check-single-level`: every stage that ran through coarse levels is solved a
    /// second time on the full resolution alone, and its record says how far above that its
    /// energy ended ([`crate::record::SingleLevelCheck`]).
    /// Not a parameter of the result: the outputs are the coarse-to-fine solves'.
    #[serde(skip)]
    pub check_single_level: bool,
}

impl RunParams {
    /// The last stage that runs.
    pub fn last_stage(&self) -> Stage {
        if self.param.is_some() {
            Stage::Param
        } else if self.height.is_some() {
            Stage::Height
        } else if self.integrate.is_some() {
            Stage::Integrate
        } else if self.refine3d.is_some() {
            Stage::Refine3d
        } else if self.bend3d.is_some() {
            Stage::Bend3d
        } else if self.bend2d.is_some() {
            Stage::Bend2d
        } else {
            Stage::CrossField
        }
    }

    /// Drops the stages after `stage`.
    pub fn stop_after(&mut self, stage: Stage) {
        if stage < Stage::Param {
            self.param = None;
        }
        if stage < Stage::Height {
            self.height = None;
        }
        if stage < Stage::Integrate {
            self.integrate = None;
        }
        if stage < Stage::Refine3d {
            self.refine3d = None;
        }
        if stage < Stage::Bend3d {
            self.bend3d = None;
        }
        if stage < Stage::Bend2d {
            self.bend2d = None;
        }
    }
}
