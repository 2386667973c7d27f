//! The registry: every term kind and constraint kind an energy spec may name.
//!
//! The crate's kinds are written next to their terms (`src/terms/*.rs`, listed by
//! [`crate::terms::builtin_kinds`]); a researcher's own kind is added with
//! [`Registry::register`] and reaches the whole command line through
//! `bendfield::cli::main_with(registry)` (see `examples/custom_term.rs`).

pub use crate::term_kind::{
    format_number, quoted, ConstraintKind, ParamError, ParamInfo, ParamType, StageConstraint,
    StageContext, StageModel, StageTerm, TermKind, TermParams, Value,
};
use std::sync::Arc;

/// The term and constraint kinds a spec may name.
#[derive(Clone)]
pub struct Registry {
    kinds: Vec<Arc<dyn TermKind>>,
    constraints: Vec<Arc<dyn ConstraintKind>>,
}

impl Registry {
    /// The crate's term and constraint kinds.
    pub fn builtin() -> Self {
        Registry {
            kinds: crate::terms::builtin_kinds(),
            constraints: crate::terms::builtin_constraints(),
        }
    }

    /// Adds a term kind (replacing one of the same name).
    pub fn register(&mut self, kind: impl TermKind + 'static) -> &mut Self {
        let kind: Arc<dyn TermKind> = Arc::new(kind);
        self.kinds.retain(|k| k.kind() != kind.kind());
        self.kinds.push(kind);
        self
    }

    /// Adds a constraint kind (replacing one of the same name).
    pub fn register_constraint(&mut self, kind: impl ConstraintKind + 'static) -> &mut Self {
        let kind: Arc<dyn ConstraintKind> = Arc::new(kind);
        self.constraints.retain(|k| k.kind() != kind.kind());
        self.constraints.push(kind);
        self
    }

    pub fn get(&self, kind: &str) -> Option<Arc<dyn TermKind>> {
        self.kinds.iter().find(|k| k.kind() == kind).cloned()
    }

    pub fn get_constraint(&self, kind: &str) -> Option<Arc<dyn ConstraintKind>> {
        self.constraints.iter().find(|k| k.kind() == kind).cloned()
    }

    pub fn kinds(&self) -> &[Arc<dyn TermKind>] {
        &self.kinds
    }

    pub fn constraints(&self) -> &[Arc<dyn ConstraintKind>] {
        &self.constraints
    }

    pub fn names(&self) -> Vec<&'static str> {
        self.kinds.iter().map(|k| k.kind()).collect()
    }

    pub fn constraint_names(&self) -> Vec<&'static str> {
        self.constraints.iter().map(|k| k.kind()).collect()
    }
}

impl Default for Registry {
    fn default() -> Self {
        Self::builtin()
    }
}
