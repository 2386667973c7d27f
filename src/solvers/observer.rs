//! Observers for the argmin loops: they record, the loops compute.

use argmin::core::observers::Observe;
use argmin::core::{Error as ArgminError, State, KV};
use serde::Serialize;
use std::sync::{Arc, Mutex};

/// Energy of every term at one iteration of a nonlinear solver.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct IterationRecord {
    pub iter: u64,
    pub total: f64,
    /// (term name, energy) in model order.
    pub terms: Vec<(String, f64)>,
    /// Levenberg-Marquardt damping (0 for Gauss-Newton).
    pub lambda: f64,
}

/// Collects one [`IterationRecord`] per iteration from the key-value pairs the solvers
/// emit (`energy`, `lambda`, and `term.NAME` for each term, in `term_order`).
#[derive(Clone, Default)]
pub struct EnergyLog {
    pub records: Arc<Mutex<Vec<IterationRecord>>>,
    pub term_order: Vec<String>,
    /// Added to the iteration numbers reported to the stage's progress (not to the
    /// records): a stage that solves coarse levels first counts on across them.
    pub progress_offset: u64,
}

impl EnergyLog {
    pub fn new(term_order: Vec<String>) -> Self {
        EnergyLog {
            records: Arc::default(),
            term_order,
            progress_offset: 0,
        }
    }

    /// The same log, reporting iteration k to the progress as `offset + k`.
    pub fn with_progress_offset(self, offset: u64) -> Self {
        EnergyLog {
            progress_offset: offset,
            ..self
        }
    }

    /// A copy of what was recorded so far.
    pub fn snapshot(&self) -> Vec<IterationRecord> {
        self.records.lock().map(|r| r.clone()).unwrap_or_default()
    }

    fn record<I: State>(&self, state: &I, kv: &KV) {
        let get = |k: &str| kv.get(k).and_then(|v| v.get_float()).unwrap_or(f64::NAN);
        let rec = IterationRecord {
            iter: state.get_iter(),
            total: get("energy"),
            terms: self
                .term_order
                .iter()
                .map(|n| (n.clone(), get(&format!("term.{n}"))))
                .collect(),
            lambda: get("lambda"),
        };
        // The running stage's progress report (`--verbose` prints every iteration).
        crate::progress::iteration(rec.iter + self.progress_offset, rec.total, &rec.terms);
        if let Ok(mut r) = self.records.lock() {
            r.push(rec);
        }
    }
}

impl<I: State> Observe<I> for EnergyLog {
    fn observe_init(&mut self, _name: &str, state: &I, kv: &KV) -> Result<(), ArgminError> {
        self.record(state, kv);
        Ok(())
    }
    fn observe_iter(&mut self, state: &I, kv: &KV) -> Result<(), ArgminError> {
        self.record(state, kv);
        Ok(())
    }
}
