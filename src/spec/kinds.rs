//! The built-in term kinds: the paper's energies, which their stages build (a spec sets
//! their weights), and the generic terms built from a [`StageContext`].

use super::registry::{StageContext, TermKind, TermParams};
use crate::error::Result;
use crate::term::Term;
use std::sync::Arc;

/// A term of the paper built by its stage's own code; the spec sets its weight.
pub struct StageTerm {
    pub kind: &'static str,
    pub equation: &'static str,
    pub doc: &'static str,
    pub stage: &'static [&'static str],
    pub variables: &'static [&'static str],
}

impl TermKind for StageTerm {
    fn kind(&self) -> &'static str {
        self.kind
    }
    fn equation(&self) -> &'static str {
        self.equation
    }
    fn doc(&self) -> &'static str {
        self.doc
    }
    fn stages(&self) -> &'static [&'static str] {
        self.stage
    }
    fn variables(&self, _params: &TermParams) -> Vec<String> {
        self.variables.iter().map(|s| s.to_string()).collect()
    }
    fn build(&self, _ctx: &StageContext, _params: &TermParams) -> Option<Result<Box<dyn Term>>> {
        None
    }
}

/// The paper's energies, by stage.
pub const STAGE_TERMS: &[StageTerm] = &[
    StageTerm {
        kind: "cross_smooth",
        equation: "Eq. 5 (E_smooth)",
        doc: "harmonic smoothness of the unit cross [alpha, beta] across transitions p_ij; \
              the greedy solver divides the other weights by this one",
        stage: &["harmonic"],
        variables: &["alpha", "beta"],
    },
    StageTerm {
        kind: "angle_strokes",
        equation: "Eq. 5 (E_strokes)",
        doc: "w_i ((alpha_i + beta_i) - theta_i)^2 at stroke pixels (w_strokes)",
        stage: &["harmonic"],
        variables: &["alpha", "beta"],
    },
    StageTerm {
        kind: "beta",
        equation: "Eq. 5 (E_beta)",
        doc: "sum_i beta_i^2: favours orthogonal crosses (w_beta; quad meshing, Sec. 6)",
        stage: &["harmonic"],
        variables: &["beta"],
    },
    StageTerm {
        kind: "bend2d",
        equation: "Eq. 3 / Eq. 6 (E_bend2D)",
        doc: "|grad_u v|^2 + |grad_v u|^2: u smooth along the streamlines of v and vice versa",
        stage: &["bend2d"],
        variables: &["u", "v"],
    },
    StageTerm {
        kind: "vector_strokes",
        equation: "Eq. 6 (E_strokes)",
        doc: "w_i |u_i - (cos theta_i, sin theta_i)|^2 at stroke pixels (w_strokes; \
              weight = \"preset\" takes the --preset value)",
        stage: &["bend2d"],
        variables: &["u"],
    },
    StageTerm {
        kind: "cross_harmonic",
        equation: "Eq. 6 (eps_h E_h)",
        doc: "weak harmonic regularization |T_p(u_i, v_i) - (u_j, v_j)|^2 across transitions",
        stage: &["bend2d"],
        variables: &["u", "v"],
    },
    StageTerm {
        kind: "bend3d",
        equation: "Eq. 4 (E_bend3D)",
        doc: "(N . grad_u V)^2 + (N . grad_v U)^2 over (u_z, v_z), image-plane parts fixed",
        stage: &["bend3d"],
        variables: &["z"],
    },
    StageTerm {
        kind: "foreshortening",
        equation: "Eq. 4 (eps_f (u_z^2 + v_z^2))",
        doc: "minimal foreshortening; the weight is eps_f on the domain scaled to unit \
              area (eps_f / A per pixel, docs/bend3d.md)",
        stage: &["bend3d"],
        variables: &["z"],
    },
];

/// The stage terms as registry entries.
pub fn stage_kinds() -> Vec<Arc<dyn TermKind>> {
    STAGE_TERMS
        .iter()
        .map(|t| {
            Arc::new(StageTerm {
                kind: t.kind,
                equation: t.equation,
                doc: t.doc,
                stage: t.stage,
                variables: t.variables,
            }) as Arc<dyn TermKind>
        })
        .collect()
}

/// [`crate::terms::ZHarmonic`]: E_h on (u_z, v_z), the bend3d stage of the harmonic-only
/// comparison (Fig. 14).
pub struct ZHarmonicKind;

impl TermKind for ZHarmonicKind {
    fn kind(&self) -> &'static str {
        "z_harmonic"
    }
    fn equation(&self) -> &'static str {
        "Eq. 6 (E_h) on the unknowns of Eq. 4"
    }
    fn doc(&self) -> &'static str {
        "harmonic smoothness of (u_z, v_z) across transitions; replaces E_bend3D in \
         the harmonic-only comparison of Fig. 14"
    }
    fn stages(&self) -> &'static [&'static str] {
        &["bend3d"]
    }
    fn variables(&self, _params: &TermParams) -> Vec<String> {
        vec!["z".into()]
    }
    fn build(&self, ctx: &StageContext, _params: &TermParams) -> Option<Result<Box<dyn Term>>> {
        Some(
            ctx.block("z")
                .map(|z| Box::new(crate::terms::ZHarmonic::new(ctx.graph, z)) as Box<dyn Term>),
        )
    }
}
