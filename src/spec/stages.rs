//! The stages a spec may list, in pipeline order, with their variables and solvers
//! (the Algorithm of Sec. 5.4).

use super::registry::{ParamInfo, ParamType};

/// One solver a stage may use, with its settings.
pub struct SolverInfo {
    pub kind: &'static str,
    pub doc: &'static str,
    pub settings: &'static [ParamInfo],
}

/// One stage of the pipeline.
pub struct StageInfo {
    pub name: &'static str,
    pub doc: &'static str,
    /// Its unknowns.
    pub variables: &'static [&'static str],
    pub solvers: &'static [SolverInfo],
    /// Equality constraints it enforces (always).
    pub constraints: &'static [&'static str],
}

const GREEDY: &[ParamInfo] = &[
    ParamInfo {
        name: "linear",
        kind: ParamType::Choice(&["cholesky", "amg"]),
        default: "\"cholesky\"",
        doc: "final linear solve of Eq. 5",
    },
    ParamInfo {
        name: "local_max_updates",
        kind: ParamType::Count,
        default: "1024",
        doc: "node updates of the local Gauss-Seidel per activation",
    },
    ParamInfo {
        name: "local_tol",
        kind: ParamType::Number,
        default: "1e-4",
        doc: "local Gauss-Seidel propagation tolerance, rad",
    },
    ParamInfo {
        name: "coarse_local_tol",
        kind: ParamType::Number,
        default: "1e-3",
        doc: "the tolerance after activations cheaper than fine_update_cost",
    },
    ParamInfo {
        name: "fine_update_cost",
        kind: ParamType::Number,
        default: "1e-3",
        doc: "activation cost from which local_tol applies",
    },
    ParamInfo {
        name: "dipole_radius",
        kind: ParamType::Count,
        default: "24",
        doc: "singularity pairs closer than this (cells) are tried for cancellation",
    },
];

const BEND2D: &[ParamInfo] = &[
    ParamInfo {
        name: "iterations",
        kind: ParamType::Count,
        default: "10",
        doc: "iterations of the Eq. 6 solver (Table I)",
    },
    ParamInfo {
        name: "plateau",
        kind: ParamType::Number,
        default: "1e-4",
        doc: "stop once an iteration lowers E_vector by less than this fraction",
    },
    ParamInfo {
        name: "linear",
        kind: ParamType::Choice(&["cholesky", "pcg", "amg"]),
        default: "\"cholesky\"",
        doc: "linear solver of each step",
    },
];

const BEND3D: &[ParamInfo] = &[
    ParamInfo {
        name: "max_outer",
        kind: ParamType::Count,
        default: "20",
        doc: "outer iterations of the augmented Lagrangian",
    },
    ParamInfo {
        name: "linear",
        kind: ParamType::Choice(&["cholesky", "pcg", "amg"]),
        default: "\"cholesky\"",
        doc: "linear solver of the inner Levenberg-Marquardt steps",
    },
    ParamInfo {
        name: "unit_2d",
        kind: ParamType::Bool,
        default: "false",
        doc: "lift the unit 2D directions instead of the free-length 2D BendField",
    },
    ParamInfo {
        name: "branch_newton",
        kind: ParamType::Choice(&["off", "from_lift", "after_relaxation"]),
        default: "\"after_relaxation\"",
        doc: "when Newton along each node's branch of U.V = 0 takes over from the augmented Lagrangian: never, from the lift, or once max |U.V| <= 0.1",
    },
];

/// The stages in pipeline order.
pub const STAGES: &[StageInfo] = &[
    StageInfo {
        name: "harmonic",
        doc: "unit-length non-orthogonal harmonic cross field, greedy mixed-integer (Eq. 5, Sec. 6)",
        variables: &["alpha", "beta"],
        solvers: &[SolverInfo {
            kind: "greedy_miq",
            doc: "greedy activation of the transitions p_ij with a local Gauss-Seidel / global solve hierarchy (Sec. 6)",
            settings: GREEDY,
        }],
        constraints: &[],
    },
    StageInfo {
        name: "bend2d",
        doc: "free-length 2D BendField from the harmonic field, transitions fixed (Eq. 6)",
        variables: &["u", "v"],
        solvers: &[
            SolverInfo {
                kind: "gauss_newton",
                doc: "Levenberg-Marquardt on the bilinear residuals (default)",
                settings: BEND2D,
            },
            SolverInfo {
                kind: "frozen_directions",
                doc: "iterated quadratic approximation, direction fields frozen (Sec. 6)",
                settings: BEND2D,
            },
            SolverInfo {
                kind: "frozen_derivatives",
                doc: "iterated quadratic approximation, differentiated fields frozen",
                settings: BEND2D,
            },
            SolverInfo {
                kind: "alternating",
                doc: "exact minimization over u then v (quadratic in each)",
                settings: BEND2D,
            },
        ],
        constraints: &[],
    },
    StageInfo {
        name: "bend3d",
        doc: "local 3D lift (Sec. 5.3, Appendix) then the 3D BendField over (u_z, v_z) (Eq. 4)",
        variables: &["z"],
        solvers: &[SolverInfo {
            kind: "augmented_lagrangian",
            doc: "augmented Lagrangian on U . V = 0 with inner Levenberg-Marquardt (Sec. 8)",
            settings: BEND3D,
        }],
        constraints: &["orthogonality"],
    },
];

pub fn stage(name: &str) -> Option<(usize, &'static StageInfo)> {
    STAGES.iter().enumerate().find(|(_, s)| s.name == name)
}

pub fn stage_names() -> Vec<&'static str> {
    STAGES.iter().map(|s| s.name).collect()
}

/// Settings of the stroke analysis (Sec. 4), the `[strokes]` table.
pub const STROKES: &[ParamInfo] = &[
    ParamInfo {
        name: "sigma_s",
        kind: ParamType::Number,
        default: "(preset)",
        doc: "spatial sigma of the bilateral tensor filter, px",
    },
    ParamInfo {
        name: "sigma_r",
        kind: ParamType::Number,
        default: "(StrokeParams)",
        doc: "range sigma of the bilateral tensor filter",
    },
    ParamInfo {
        name: "sigma_blur",
        kind: ParamType::Number,
        default: "(StrokeParams)",
        doc: "pre-blur of the sketch, px (Sec. 8)",
    },
    ParamInfo {
        name: "threshold",
        kind: ParamType::Number,
        default: "(StrokeParams)",
        doc: "darkness threshold of stroke pixels, (0, 1]",
    },
];
