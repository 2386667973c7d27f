//! Linear least squares: one Gauss-Newton step, exact for models whose residuals are
//! affine. The linear system is solved by sparse Cholesky or by warm-started PCG.

use super::multigrid::{Multigrid, MultigridGeometry, MultigridParams};
use super::{Amg, AmgHints, AmgParams, Pcg, PcgReport, SparseCholesky};
use crate::assembler::Assembler;
use crate::error::{Error, Result};
use crate::model::Model;
use crate::sparse::{Pattern, Structure, StructureRef, Values};
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// How to solve J^T W J dx = -J^T W r.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LinearMethod {
    /// Sparse Cholesky, symbolic factorization reused across solves on the same pattern.
    Cholesky,
    /// Jacobi-preconditioned CG from the current point.
    Pcg { tol: f64, max_iters: usize },
    /// CG preconditioned by one smoothed-aggregation AMG V-cycle ([`super::amg`]), from
    /// the current point. The hierarchy is reused while pattern and values are unchanged
    /// and rebuilt otherwise (`factor_seconds` is its setup time, 0 when reused).
    AmgPcg { tol: f64, max_iters: usize },
    /// CG preconditioned by one V-cycle of the geometric multigrid on the pixel graph's
    /// hierarchy ([`super::multigrid`]), from zero. Needs [`LinearSolver::multigrid_geometry`]
    /// (the bend2d and bend3d stages set it); the hierarchy is built once per pattern and the Galerkin
    /// operators at every new set of values (`factor_seconds`).
    Multigrid { tol: f64, max_iters: usize },
}

/// The linear solver a spec names (`linear = "cholesky" | "pcg" | "amg" | "multigrid"`,
/// the last for the bend2d and bend3d stages); the stage gives
/// the tolerance of the iterative ones.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LinearChoice {
    #[default]
    Cholesky,
    Pcg,
    Amg,
    Multigrid,
}

impl LinearMethod {
    /// The same method with relative residual tolerance `tol` (the direct one unchanged).
    pub fn with_tol(self, tol: f64) -> Self {
        match self {
            LinearMethod::Cholesky => LinearMethod::Cholesky,
            LinearMethod::Pcg { max_iters, .. } => LinearMethod::Pcg { tol, max_iters },
            LinearMethod::AmgPcg { max_iters, .. } => LinearMethod::AmgPcg { tol, max_iters },
            LinearMethod::Multigrid { max_iters, .. } => LinearMethod::Multigrid { tol, max_iters },
        }
    }

    /// The relative residual tolerance of the iterative methods (None for Cholesky).
    pub fn tol(&self) -> Option<f64> {
        match *self {
            LinearMethod::Cholesky => None,
            LinearMethod::Pcg { tol, .. }
            | LinearMethod::AmgPcg { tol, .. }
            | LinearMethod::Multigrid { tol, .. } => Some(tol),
        }
    }
}

impl LinearChoice {
    /// The words a spec may use.
    pub const WORDS: &'static [&'static str] = &["cholesky", "pcg", "amg", "multigrid"];
    /// Iterations allowed to Jacobi-PCG (weakly preconditioned) and to AMG-PCG.
    pub const PCG_MAX_ITERS: usize = 2000;
    pub const AMG_MAX_ITERS: usize = 500;
    pub const MULTIGRID_MAX_ITERS: usize = 500;

    /// The method with relative residual tolerance `tol` for the iterative solvers.
    pub fn method(self, tol: f64) -> LinearMethod {
        match self {
            LinearChoice::Cholesky => LinearMethod::Cholesky,
            LinearChoice::Pcg => LinearMethod::Pcg {
                tol,
                max_iters: Self::PCG_MAX_ITERS,
            },
            LinearChoice::Amg => LinearMethod::AmgPcg {
                tol,
                max_iters: Self::AMG_MAX_ITERS,
            },
            LinearChoice::Multigrid => LinearMethod::Multigrid {
                tol,
                max_iters: Self::MULTIGRID_MAX_ITERS,
            },
        }
    }
}

impl LinearMethod {
    /// Short name for reports: "cholesky", "pcg", "amg_pcg" or "multigrid_pcg".
    pub fn name(&self) -> &'static str {
        match self {
            LinearMethod::Cholesky => "cholesky",
            LinearMethod::Pcg { .. } => "pcg",
            LinearMethod::AmgPcg { .. } => "amg_pcg",
            LinearMethod::Multigrid { .. } => "multigrid_pcg",
        }
    }
}

impl Default for LinearMethod {
    fn default() -> Self {
        LinearMethod::Cholesky
    }
}

/// Timings and outcome of one linear solve.
#[derive(Debug, Clone, Default, Serialize)]
pub struct LinearSolveReport {
    pub unknowns: usize,
    pub nonzeros: usize,
    pub factor_seconds: f64,
    pub solve_seconds: f64,
    pub pcg: Option<PcgReport>,
}

/// A linear solver that keeps what can be reused between solves (the symbolic
/// factorization, the previous step for warm starts).
#[derive(Default)]
pub struct LinearSolver {
    pub method: LinearMethod,
    pub cholesky: SparseCholesky,
    /// The AMG hierarchy of the last [`LinearMethod::AmgPcg`] solve.
    pub amg: Option<Amg>,
    /// Number of AMG hierarchies built (one per new pattern or new values).
    pub amg_setups: usize,
    /// Unknown kinds for the AMG setup, one per unknown (see [`super::AmgHints::labels`]):
    /// e.g. the component of each vector-field unknown, so that aggregates never mix
    /// components. Changing them does not by itself rebuild a cached hierarchy.
    pub amg_labels: Option<Vec<u32>>,
    /// The pixel-graph hierarchy and unknown numbering [`LinearMethod::Multigrid`] needs.
    pub multigrid_geometry: Option<MultigridGeometry>,
    pub multigrid_params: MultigridParams,
    /// The multigrid of the last [`LinearMethod::Multigrid`] solve (its pattern's).
    pub multigrid: Option<Multigrid>,
    last_step: Vec<f64>,
}

impl LinearSolver {
    pub fn new(method: LinearMethod) -> Self {
        LinearSolver {
            method,
            ..Default::default()
        }
    }

    /// Solves A dx = rhs. PCG and AMG-PCG start from the previous step when sizes match.
    pub fn solve(
        &mut self,
        pattern: &Pattern,
        values: &[f64],
        rhs: &[f64],
    ) -> Result<(Vec<f64>, LinearSolveReport)> {
        self.solve_with_coarse(pattern, values, rhs, None)
    }

    /// [`Self::solve`]; with `coarse`, the multigrid takes those coarse-level operators
    /// ([`Multigrid::refresh_with`]) instead of Galerkin products (other methods ignore it).
    pub fn solve_with_coarse(
        &mut self,
        pattern: &Pattern,
        values: &[f64],
        rhs: &[f64],
        coarse: Option<&[(&Pattern, &[f64])]>,
    ) -> Result<(Vec<f64>, LinearSolveReport)> {
        let mut report = LinearSolveReport {
            unknowns: pattern.n,
            nonzeros: pattern.nnz(),
            ..Default::default()
        };
        let dx = match self.method {
            LinearMethod::Cholesky => {
                let t = Instant::now();
                self.cholesky.factorize(pattern, values)?;
                report.factor_seconds = t.elapsed().as_secs_f64();
                let t = Instant::now();
                let mut x = rhs.to_vec();
                self.cholesky.solve_in_place(&mut x)?;
                report.solve_seconds = t.elapsed().as_secs_f64();
                x
            }
            LinearMethod::Pcg { tol, max_iters } => {
                let t = Instant::now();
                let mut x = self.warm_start(rhs.len());
                let r = Pcg { tol, max_iters }.solve(pattern, values, rhs, &mut x);
                report.solve_seconds = t.elapsed().as_secs_f64();
                report.pcg = Some(r);
                if !r.relative_residual.is_finite() {
                    return Err(Error::solver("pcg", "residual is not finite"));
                }
                x
            }
            LinearMethod::AmgPcg { tol, max_iters } => {
                let t = Instant::now();
                if !self
                    .amg
                    .as_ref()
                    .is_some_and(|a| a.is_built_for(pattern, values))
                {
                    self.amg = None; // free the old hierarchy before building the new one
                    let hints = AmgHints {
                        labels: self.amg_labels.as_deref(),
                        candidate: None,
                    };
                    self.amg = Some(Amg::with_hints(
                        pattern,
                        values,
                        &AmgParams::default(),
                        hints,
                    )?);
                    self.amg_setups += 1;
                    report.factor_seconds = t.elapsed().as_secs_f64();
                }
                let t = Instant::now();
                let mut x = self.warm_start(rhs.len());
                let amg = self.amg.as_mut().expect("built above");
                let r = amg.solve(&Pcg { tol, max_iters }, pattern, values, rhs, &mut x);
                report.solve_seconds = t.elapsed().as_secs_f64();
                report.pcg = Some(r);
                if !r.relative_residual.is_finite() {
                    return Err(Error::solver("amg_pcg", "residual is not finite"));
                }
                x
            }
            LinearMethod::Multigrid { tol, max_iters } => self.solve_multigrid(
                StructureRef::Scalar(pattern),
                Values::F64(values),
                rhs,
                coarse,
                Pcg { tol, max_iters },
                &mut report,
            )?,
        };
        self.last_step.clone_from(&dx);
        Ok((dx, report))
    }

    /// [`Self::solve_with_coarse`] for a system on any [`Structure`]. A block system is
    /// solved as it is by the multigrid; the other methods solve its scalar copy.
    pub fn solve_system(
        &mut self,
        structure: &Structure,
        values: &[f64],
        rhs: &[f64],
        coarse: Option<&[(&Pattern, &[f64])]>,
    ) -> Result<(Vec<f64>, LinearSolveReport)> {
        self.solve_values(structure, Values::F64(values), rhs, coarse)
    }

    /// [`Self::solve_system`] with the values stored as f64 or f32 (an assembler's
    /// [`Assembler::values`]). The multigrid reads f32 block values as they are; the other
    /// methods solve their f64 copy.
    pub fn solve_values(
        &mut self,
        structure: &Structure,
        values: Values<'_>,
        rhs: &[f64],
        coarse: Option<&[(&Pattern, &[f64])]>,
    ) -> Result<(Vec<f64>, LinearSolveReport)> {
        let blocks = match structure {
            Structure::Scalar(pattern) => {
                return self.solve_with_coarse(pattern, &values.to_f64(), rhs, coarse)
            }
            Structure::Blocks(blocks) => blocks,
        };
        let LinearMethod::Multigrid { tol, max_iters } = self.method else {
            let (pattern, scalar) = blocks.to_scalar(&values.to_f64());
            return self.solve_with_coarse(&pattern, &scalar, rhs, coarse);
        };
        let mut report = LinearSolveReport {
            unknowns: blocks.n(),
            nonzeros: blocks.nnz(),
            ..Default::default()
        };
        let x = self.solve_multigrid(
            structure.as_ref(),
            values,
            rhs,
            coarse,
            Pcg { tol, max_iters },
            &mut report,
        )?;
        self.last_step.clone_from(&x);
        Ok((x, report))
    }

    /// Multigrid-preconditioned CG from zero (the multigrid built once per structure,
    /// refreshed for these values), timed into `report`.
    fn solve_multigrid(
        &mut self,
        structure: StructureRef<'_>,
        values: Values<'_>,
        rhs: &[f64],
        coarse: Option<&[(&Pattern, &[f64])]>,
        pcg: Pcg,
        report: &mut LinearSolveReport,
    ) -> Result<Vec<f64>> {
        let t = Instant::now();
        let (n, id) = match structure {
            StructureRef::Scalar(p) => (p.n, p.id),
            StructureRef::Blocks(p) => (p.n(), p.id),
        };
        if !self.multigrid.as_ref().is_some_and(|m| m.is_for_id(id)) {
            self.multigrid = None;
            let geometry = self.multigrid_geometry.as_ref().ok_or_else(|| {
                Error::solver(
                    "multigrid",
                    "this system has no pixel-graph hierarchy (linear = \"multigrid\" is for the Levenberg-Marquardt steps of the bend2d and bend3d stages)",
                )
            })?;
            self.multigrid = Some(Multigrid::for_structure(
                n,
                id,
                geometry,
                &self.multigrid_params,
            )?);
        }
        let mg = self.multigrid.as_mut().expect("built above");
        mg.refresh_values(structure, values, coarse)?;
        report.factor_seconds = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let mut x = vec![0.0; rhs.len()];
        let r = mg.solve_values(&pcg, structure, values, rhs, &mut x);
        report.solve_seconds = t.elapsed().as_secs_f64();
        report.pcg = Some(r);
        if !r.relative_residual.is_finite() {
            return Err(Error::solver("multigrid", "residual is not finite"));
        }
        Ok(x)
    }

    /// The previous step when its size matches (warm start), else zero.
    fn warm_start(&self, n: usize) -> Vec<f64> {
        if self.last_step.len() == n {
            self.last_step.clone()
        } else {
            vec![0.0; n]
        }
    }

    /// Minimizes a model with affine residuals in one step from its current values:
    /// assemble at x, solve J^T W J dx = -J^T W r, x += dx.
    pub fn minimize_linear(
        &mut self,
        model: &mut Model,
        assembler: &mut Assembler,
    ) -> Result<LinearSolveReport> {
        let x = model.vars.values.clone();
        assembler.assemble(model, &x);
        let rhs: Vec<f64> = assembler.gradient().iter().map(|g| -g).collect();
        // The current point is the warm start: iterative solvers begin from dx = 0.
        self.last_step.clear();
        let (dx, report) =
            self.solve_values(assembler.structure(), assembler.values(), &rhs, None)?;
        assembler.add_step(&mut model.vars.values, &dx);
        Ok(report)
    }
}

/// Serde of a [`LinearMethod`] as its spec word ([`LinearChoice`]), for a setting whose
/// iterative tolerance and iteration cap are fixed by its stage:
/// `linear_word!(name, tol, max_iters)` makes a module for `#[serde(with = "...")]`.
#[macro_export]
macro_rules! linear_word {
    ($name:ident, $tol:expr, $max_iters:expr) => {
        pub mod $name {
            use serde::{Deserialize, Deserializer, Serialize, Serializer};
            use $crate::solvers::linear::{LinearChoice, LinearMethod};

            pub fn serialize<S: Serializer>(m: &LinearMethod, s: S) -> Result<S::Ok, S::Error> {
                match m {
                    LinearMethod::Cholesky => LinearChoice::Cholesky,
                    LinearMethod::Pcg { .. } => LinearChoice::Pcg,
                    LinearMethod::AmgPcg { .. } => LinearChoice::Amg,
                    LinearMethod::Multigrid { .. } => LinearChoice::Multigrid,
                }
                .serialize(s)
            }

            pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<LinearMethod, D::Error> {
                Ok(match LinearChoice::deserialize(d)? {
                    LinearChoice::Cholesky => LinearMethod::Cholesky,
                    LinearChoice::Pcg => LinearMethod::Pcg {
                        tol: $tol,
                        max_iters: $max_iters,
                    },
                    LinearChoice::Amg => LinearMethod::AmgPcg {
                        tol: $tol,
                        max_iters: $max_iters,
                    },
                    LinearChoice::Multigrid => LinearMethod::Multigrid {
                        tol: $tol,
                        max_iters: $max_iters,
                    },
                })
            }
        }
    };
}

/// A final solve's method word: relative residual 1e-8 for the iterative solvers
/// (the cross_field stage's final solve of Eq. 5).
pub mod as_word {
    pub const TOL: f64 = 1e-8;
    crate::linear_word!(
        inner,
        super::TOL,
        crate::solvers::linear::LinearChoice::AMG_MAX_ITERS
    );
    pub use inner::{deserialize, serialize};
}
