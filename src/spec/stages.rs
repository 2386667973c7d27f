//! The stages a spec may list, in pipeline order, with their variables, solvers and the
//! parameter structs their settings deserialize into (the Algorithm of Sec. 5.4).

use super::settings::table_of;
use crate::height::HeightParams;
use crate::param::ParamParams;
use crate::pipeline::bend2d::{Bend2dParams, Bend2dSolver};
use crate::pipeline::bend3d::Bend3dParams;
use crate::pipeline::refine3d::Refine3dParams;
use crate::sketch::StrokeParams;
use crate::solvers::greedy_miq::GreedyParams;

/// One solver a stage may use.
pub struct SolverInfo {
    pub kind: &'static str,
    pub doc: &'static str,
}

/// The settings of a table: one line of doc per key, and the defaults (from the parameter
/// struct's `Default` impl: the only place a default is written).
pub struct SettingsInfo {
    pub docs: &'static [(&'static str, &'static str)],
    pub defaults: fn() -> toml::Table,
}

/// One stage of the pipeline.
pub struct StageInfo {
    pub name: &'static str,
    pub doc: &'static str,
    /// Its unknowns.
    pub variables: &'static [&'static str],
    pub solvers: &'static [SolverInfo],
    pub settings: SettingsInfo,
    /// Whether a spec may leave it out and still list the stages after it.
    pub optional: bool,
}

/// The stages in pipeline order.
pub const STAGES: &[StageInfo] = &[
    StageInfo {
        name: "cross_field",
        doc: "unit-length non-orthogonal harmonic cross field with its transitions p_ij, greedy mixed-integer (Eq. 5, Sec. 6)",
        variables: &["alpha", "beta"],
        solvers: &[SolverInfo {
            kind: "greedy_miq",
            doc: "greedy activation of the transitions p_ij with a local Gauss-Seidel / global solve hierarchy (Sec. 6)",
        }],
        settings: SettingsInfo {
            docs: GreedyParams::DOCS,
            defaults: || table_of(&GreedyParams::default()),
        },
        optional: false,
    },
    StageInfo {
        name: "bend2d",
        doc: "free-length 2D BendField from the cross field, transitions fixed (Eq. 6)",
        variables: &["u", "v"],
        solvers: &[
            SolverInfo {
                kind: "gauss_newton",
                doc: "Levenberg-Marquardt on the bilinear residuals (default)",
            },
            SolverInfo {
                kind: "frozen_directions",
                doc: "iterated quadratic approximation, direction fields frozen (Sec. 6)",
            },
            SolverInfo {
                kind: "frozen_derivatives",
                doc: "iterated quadratic approximation, differentiated fields frozen",
            },
            SolverInfo {
                kind: "alternating",
                doc: "exact minimization over u then v (quadratic in each)",
            },
        ],
        settings: SettingsInfo {
            docs: Bend2dParams::DOCS,
            defaults: || table_of(&Bend2dParams::default()),
        },
        optional: false,
    },
    StageInfo {
        name: "bend3d",
        doc: "local 3D lift (Sec. 5.3, Appendix) then the 3D BendField over (u_z, v_z) (Eq. 4)",
        variables: &["z"],
        solvers: &[SolverInfo {
            kind: "augmented_lagrangian",
            doc: "augmented Lagrangian on the stage's constraints with inner Levenberg-Marquardt, then Newton on the branches of U.V = 0 (Sec. 8)",
        }],
        settings: SettingsInfo {
            docs: Bend3dParams::DOCS,
            defaults: || table_of(&Bend3dParams::default()),
        },
        optional: false,
    },
    StageInfo {
        name: "refine3d",
        doc: "optional: the full 3D cross (all six components of U, V) refined by the 3D bend energy s.t. |U| = |V| = 1, U . V = 0 and the strokes' alignment with the projections (Sec. 5.2, issue 13); its normals replace bend3d's",
        variables: &["U", "V"],
        solvers: &[SolverInfo {
            kind: "augmented_lagrangian",
            doc: "augmented Lagrangian on the unit-length and orthogonality constraints with inner Levenberg-Marquardt",
        }, SolverInfo {
            kind: "rotations",
            doc: "Levenberg-Marquardt over one rotation vector per pixel, U = Exp(omega) U0, V = Exp(omega) V0: the frame stays orthonormal exactly (the constraints are checked at the end)",
        }],
        settings: SettingsInfo {
            docs: Refine3dParams::DOCS,
            defaults: || table_of(&Refine3dParams::default()),
        },
        optional: true,
    },
    StageInfo {
        name: "integrate",
        doc: "optional: the frame turned by the smallest rotation onto the normals of the height field fitted to its normals (weighted least squares, one patch at a time), so the normals belong to one surface (issue 13); u.npy, v.npy keep the 2D field",
        variables: &["depth"],
        solvers: &[SolverInfo {
            kind: "linear",
            doc: "one linear least-squares solve (the terms must be affine), the first node of each patch fixed",
        }],
        settings: SettingsInfo {
            docs: HeightParams::DOCS,
            defaults: || table_of(&HeightParams::default()),
        },
        optional: true,
    },
    StageInfo {
        name: "height",
        doc: "the height field integrated from the final normals, one patch at a time (Fig. 22): depth.npy, surface.obj",
        variables: &["depth"],
        solvers: &[SolverInfo {
            kind: "linear",
            doc: "one linear least-squares solve (the terms must be affine), the first node of each patch fixed",
        }],
        settings: SettingsInfo {
            docs: HeightParams::DOCS,
            defaults: || table_of(&HeightParams::default()),
        },
        optional: false,
    },
    StageInfo {
        name: "param",
        doc: "the texture parametrization (s, t) of the foreshortened cross, combed and cut at its singularities (Sec. 8, Fig. 21): st.npy, texture.png",
        variables: &["st"],
        solvers: &[SolverInfo {
            kind: "linear",
            doc: "one linear least-squares solve per coordinate on one shared matrix (the terms must be affine and give s and t the same matrix), the first node of each chart fixed",
        }],
        settings: SettingsInfo {
            docs: ParamParams::DOCS,
            defaults: || table_of(&ParamParams::default()),
        },
        optional: false,
    },
];

/// The `[strokes]` table (Sec. 4): [`StrokeParams`] on top of the preset's.
pub const STROKES: SettingsInfo = SettingsInfo {
    docs: StrokeParams::DOCS,
    defaults: || table_of(&StrokeParams::default()),
};

pub fn stage(name: &str) -> Option<(usize, &'static StageInfo)> {
    STAGES.iter().enumerate().find(|(_, s)| s.name == name)
}

pub fn stage_names() -> Vec<&'static str> {
    STAGES.iter().map(|s| s.name).collect()
}

/// The bend2d solver of a spec's solver kind (checked by the validation).
pub fn bend2d_solver(kind: &str) -> Option<Bend2dSolver> {
    Bend2dSolver::WORDS
        .iter()
        .position(|w| *w == kind)
        .map(|k| {
            [
                Bend2dSolver::FrozenDirections,
                Bend2dSolver::FrozenDerivatives,
                Bend2dSolver::GaussNewton,
                Bend2dSolver::Alternating,
            ][k]
        })
}
