//! Building the levels: A_0 = A, A_{l+1} = P_l^T A_l P_l until a level is small enough,
//! coarsening stalls, or the level budget is spent.
//!
//! The strength threshold halves from one level to the next (eps_{l+1} = eps_l *
//! [`STRENGTH_DECAY`]): Galerkin operators get denser and their off-diagonal entries
//! relatively smaller. A level whose aggregates would keep more than
//! [`MAX_COARSENING_RATIO`] of the rows stalls and becomes the coarsest level.

use super::aggregation::{aggregate, strength};
use super::csr::{Csr, Op, Value, NONE};
use super::galerkin::{galerkin, symmetrize};
use super::prolongation::{restriction, smoothed_prolongator, tentative};
use super::smoother::{checked_diagonal, jacobi_weights, spectral_radius};
use super::{AmgHints, AmgParams, AmgStats, MAX_COARSENING_RATIO, STRENGTH_DECAY};
use crate::error::{Error, Result};
use std::borrow::Cow;
use std::time::Instant;

/// One level of the hierarchy: its operator, smoother and transfer operators.
pub(super) struct Level {
    pub(super) a: Op,
    /// Damped-Jacobi weight w / a_ii, per row.
    pub(super) smoother: Vec<f64>,
    pub(super) p: Op,
    pub(super) r: Op,
}

/// Per-unknown data carried from level to level: the candidate and the labels.
pub(super) struct Carried<'a> {
    pub(super) candidate: Cow<'a, [f64]>,
    pub(super) labels: Cow<'a, [u32]>,
}

/// What [`build_level`] gives back.
enum Coarsened {
    /// The level, the coarse operator and what the coarse unknowns carry.
    Built(Box<Level>, Csr<'static>, Carried<'static>),
    /// Coarsening stalled: the operator, to be solved as the coarsest level.
    Stalled(Csr<'static>),
}

/// The operator of the level being coarsened: the caller's f64 matrix (level 0) or one
/// the setup built.
pub(super) enum LevelMatrix<'a> {
    Fine(Csr<'a, f64>),
    Built(Csr<'static>),
}

impl LevelMatrix<'_> {
    pub(super) fn shape(&self) -> (usize, usize) {
        match self {
            LevelMatrix::Fine(m) => (m.n_rows(), m.nnz()),
            LevelMatrix::Built(m) => (m.n_rows(), m.nnz()),
        }
    }
}

/// Builds level `l` from its operator and what its unknowns carry.
fn build_level<T: Value>(
    a: Csr<'_, T>,
    carried: &Carried,
    eps: f64,
    params: &AmgParams,
    stats: &mut AmgStats,
) -> Result<Coarsened> {
    let l = stats.rows.len() - 1;
    let mut clock = Instant::now();
    let v = a.view();
    let diag = checked_diagonal(v, l)?;
    stats.lap("diagonal", &mut clock);
    let strong = strength(v, &diag.sqrt, eps, &carried.labels);
    let (agg, n_agg) = aggregate(v, &strong, &diag.sqrt);
    drop(strong);
    stats.lap("aggregation", &mut clock);
    if n_agg == 0 || n_agg as f64 > MAX_COARSENING_RATIO * a.n_rows() as f64 {
        return Ok(Coarsened::Stalled(v.to_f32()));
    }
    let rho = spectral_radius(v, &diag, params.power_iterations);
    stats.lap("spectral_radius", &mut clock);
    let (t, coarse_candidate) = tentative(&agg, n_agg, &carried.candidate);
    let mut coarse_labels = vec![0u32; n_agg];
    for (&g, &label) in agg
        .iter()
        .zip(carried.labels.iter())
        .filter(|(&g, _)| g != NONE)
    {
        coarse_labels[g as usize] = label; // aggregates are label-pure (see `strength`)
    }
    let coarse_carried = Carried {
        candidate: Cow::Owned(coarse_candidate),
        labels: Cow::Owned(coarse_labels),
    };
    let p = smoothed_prolongator(
        v,
        &diag.inv,
        &agg,
        &t,
        n_agg,
        params.prolongator_damping / rho,
    );
    stats.lap("prolongator", &mut clock);
    let r = restriction(p.view(), v, &agg);
    stats.lap("restriction", &mut clock);
    let coarse = galerkin(r.view(), v, p.view());
    stats.lap("galerkin", &mut clock);
    let coarse = symmetrize(coarse);
    stats.lap("symmetrize", &mut clock);
    let smoother = jacobi_weights(&diag, params.smoother_damping, rho);
    let level = Level {
        a: Op::new(a),
        smoother,
        p: Op::new(p),
        r: Op::new(r),
    };
    stats.lap("cycle_operators", &mut clock);
    Ok(Coarsened::Built(Box::new(level), coarse, coarse_carried))
}

impl Carried<'_> {
    /// Level 0: the hints, or the constant candidate and a single kind.
    pub(super) fn from_hints(hints: AmgHints<'_>, n: usize) -> Result<Carried<'_>> {
        if hints.candidate.is_some_and(|c| c.len() != n)
            || hints.labels.is_some_and(|l| l.len() != n)
        {
            return Err(Error::solver(
                "amg",
                "candidate or labels length differs from the matrix size",
            ));
        }
        Ok(Carried {
            candidate: hints
                .candidate
                .map_or_else(|| Cow::Owned(vec![1.0; n]), Cow::Borrowed),
            labels: hints
                .labels
                .map_or_else(|| Cow::Owned(vec![0; n]), Cow::Borrowed),
        })
    }
}

/// Builds levels until the operator is small enough (or coarsening stalls, or the level
/// budget is spent); returns them with the coarsest operator. Records rows and nonzeros
/// of every level, the coarsest included.
pub(super) fn coarsen<'a>(
    mut a: LevelMatrix<'a>,
    mut carried: Carried<'_>,
    params: &AmgParams,
    stats: &mut AmgStats,
) -> Result<(Vec<Level>, LevelMatrix<'a>)> {
    let mut levels = Vec::new();
    let mut eps = params.strength_threshold;
    while a.shape().0 > params.coarse_size && levels.len() + 1 < params.max_levels {
        let (rows, nnz) = a.shape();
        stats.rows.push(rows);
        stats.nonzeros.push(nnz);
        let built = match a {
            LevelMatrix::Fine(m) => build_level(m, &carried, eps, params, stats)?,
            LevelMatrix::Built(m) => build_level(m, &carried, eps, params, stats)?,
        };
        match built {
            Coarsened::Built(level, coarse, coarse_carried) => {
                levels.push(*level);
                (a, carried) = (LevelMatrix::Built(coarse), coarse_carried);
                eps *= STRENGTH_DECAY;
            }
            Coarsened::Stalled(same) => {
                stats.rows.pop();
                stats.nonzeros.pop();
                a = LevelMatrix::Built(same);
                break;
            }
        }
    }
    let (rows, nnz) = a.shape();
    stats.rows.push(rows);
    stats.nonzeros.push(nnz);
    Ok((levels, a))
}
