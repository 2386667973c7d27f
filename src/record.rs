//! The run record (`run.json`): inputs, parameters, per-stage energies and timings, version.

use crate::model::TermEnergy;
use serde::Serialize;
use std::collections::BTreeMap;

/// What one stage did.
#[derive(Debug, Clone, Default, Serialize)]
pub struct StageRecord {
    pub name: String,
    pub solver: String,
    pub unknowns: usize,
    pub energy_before: Vec<TermEnergy>,
    pub energy_after: Vec<TermEnergy>,
    pub iterations: u64,
    /// max |c| over the stage's equality constraints after it (bend3d: max |U.V|).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_constraint_violation: Option<f64>,
    /// Wall-clock seconds by phase (pattern, fill, factor, solve, total).
    pub seconds: BTreeMap<String, f64>,
    /// The coarse levels a coarse-to-fine solve went through first, coarsest first
    /// (`bend2d.solver.coarse_levels`); absent for a single-level solve.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub coarse_levels: Vec<LevelRecord>,
    /// `run --check-single-level`: the same stage solved again on the full resolution alone,
    /// from the same start, against which its coarse-to-fine result is measured.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub single_level: Option<SingleLevelCheck>,
}

/// How far above a single-level solve a coarse-to-fine solve ended (issue 12: at most
/// [`COARSE_TO_FINE_TOLERANCE`]). The outputs are the coarse-to-fine solve's.
#[derive(Debug, Clone, Default, Serialize)]
pub struct SingleLevelCheck {
    /// Total weighted energy after the coarse-to-fine solve (the stage's `energy_after`).
    pub coarse_to_fine_energy: f64,
    /// Total weighted energy after the single-level solve.
    pub single_level_energy: f64,
    /// (coarse_to_fine_energy - single_level_energy) / |single_level_energy|: negative when
    /// the coarse-to-fine solve ended lower.
    pub excess: f64,
    pub single_level_iterations: u64,
    pub single_level_seconds: f64,
}

/// Relative energy by which a coarse-to-fine solve may end above the single-level one
/// (issue 12: 0.1%); above it the run warns.
pub const COARSE_TO_FINE_TOLERANCE: f64 = 1e-3;

impl SingleLevelCheck {
    /// `coarse_to_fine` measured against `single` (the records of the same stage).
    pub fn of(coarse_to_fine: &StageRecord, single: &StageRecord) -> SingleLevelCheck {
        let total = |r: &StageRecord| crate::model::total_energy(&r.energy_after);
        let (c, s) = (total(coarse_to_fine), total(single));
        SingleLevelCheck {
            coarse_to_fine_energy: c,
            single_level_energy: s,
            excess: (c - s) / s.abs().max(f64::MIN_POSITIVE),
            single_level_iterations: single.iterations,
            single_level_seconds: single.seconds.get("total").copied().unwrap_or(0.0),
        }
    }

    /// The run's warning when the excess is above [`COARSE_TO_FINE_TOLERANCE`].
    pub fn warning(&self, stage: &str) -> Option<String> {
        (self.excess > COARSE_TO_FINE_TOLERANCE).then(|| {
            format!(
                "stage {stage}: the coarse-to-fine solve ended {:.3}% above the single-level solve (energy {:.9} against {:.9}; tolerance {}%)",
                100.0 * self.excess,
                self.coarse_to_fine_energy,
                self.single_level_energy,
                100.0 * COARSE_TO_FINE_TOLERANCE
            )
        })
    }
}

/// One coarse level of a coarse-to-fine solve (issue 12).
#[derive(Debug, Clone, Default, Serialize)]
pub struct LevelRecord {
    /// 1 is the first coarsening of the pixel graph.
    pub level: usize,
    pub nodes: usize,
    pub iterations: u64,
    /// Total weighted energy on that level before and after its solve.
    pub energy_before: f64,
    pub energy_after: f64,
    /// Strokes the restriction put on v (the stage's stroke terms, copied onto v).
    pub strokes_on_v: usize,
    /// Seconds of the solves on this level (bend3d: every coarse depth tried there, the
    /// coarser levels below excluded).
    pub seconds: f64,
}

/// Everything needed to know how an output was produced.
#[derive(Debug, Clone, Default, Serialize)]
pub struct RunRecord {
    pub crate_version: String,
    pub command: String,
    pub inputs: BTreeMap<String, String>,
    pub parameters: BTreeMap<String, serde_json::Value>,
    pub image_size: [usize; 2],
    pub masked_pixels: usize,
    pub constrained_pixels: usize,
    pub stages: Vec<StageRecord>,
    /// Energy per term per iteration of the iterative stages.
    pub convergence: BTreeMap<String, Vec<crate::solvers::IterationRecord>>,
    pub outputs: Vec<String>,
    /// Singularities of the final cross field (cells with a nonzero loop sum of p_ij).
    pub singularities: Vec<crate::cross::singularities::Singularity>,
    /// Problems that did not stop the run (e.g. patches left out for lack of constraints).
    pub warnings: Vec<String>,
    pub threads: usize,
    /// The resolved energy spec (src/spec/): every stage, term weight and solver setting.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub spec: Option<serde_json::Value>,
    /// The same spec as TOML, what `bendfield replay` reads back.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub spec_toml: Option<String>,
    /// SHA-256 (hex) of every input file, keyed like `inputs`.
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    pub input_sha256: BTreeMap<String, String>,
    /// The command-line arguments that `bendfield replay` needs to rerun the run.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub replay: Option<serde_json::Value>,
    /// SHA-256 of everything `bendfield replay` uses (`replay`, `spec_toml`, `inputs`,
    /// `input_sha256`; [`crate::pipeline::provenance::replay_digest`]): an edited record is
    /// refused.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub replay_sha256: Option<String>,
    /// `--warm-start`: the folder the run started from, the files it reused and the
    /// stages it skipped, or why it fell back to a cold start (docs/warm_start.md).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub warm_start: Option<serde_json::Value>,
    /// The records of the layers of a layered run (Sec. 8), in compositing order.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub layers: Vec<RunRecord>,
}

impl RunRecord {
    pub fn new(command: &str) -> Self {
        RunRecord {
            crate_version: env!("CARGO_PKG_VERSION").to_string(),
            command: command.to_string(),
            threads: rayon::current_num_threads(),
            ..Default::default()
        }
    }
}
