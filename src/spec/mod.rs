//! Energy specs: the pipeline's energies as TOML files (`energies/*.toml`), read with
//! serde, checked before any computation and mapped onto [`crate::pipeline::run::RunParams`].
//!
//! A spec lists its stages (harmonic, bend2d, bend3d: the Algorithm of Sec. 5.4, a prefix
//! of it to stop early); each stage names its variables, its solver with settings and its
//! terms (kind, weight, parameters). Term kinds come from a [`Registry`]. The reference of
//! every key is `docs/spec_reference.md`; `bendfield energies` prints the same lists.

pub mod apply;
pub mod builtin;
pub mod document;
pub mod kinds;
pub mod overrides;
pub mod registry;
pub mod stages;
pub mod validate;

pub use document::SpecDoc;
pub use registry::{ExtraTerm, ParamInfo, ParamType, Registry, StageContext, TermKind, Value};

use crate::error::{Error, Result};
use crate::pipeline::run::{Preset, RunParams};
use std::path::Path;

/// Reads and checks a spec from TOML text (`origin` names it in messages).
pub fn parse(text: &str, origin: &str, registry: &Registry) -> Result<SpecDoc> {
    let doc = SpecDoc::parse(text, origin)?;
    validate::validate(&doc, registry)?;
    Ok(doc)
}

/// Reads and checks a spec file.
pub fn load_file(path: &Path, registry: &Registry) -> Result<SpecDoc> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    parse(&text, &path.display().to_string(), registry)
}

/// The built-in spec `name` (bendfield, harmonic, quadmesh).
pub fn load_builtin(name: &str, registry: &Registry) -> Result<SpecDoc> {
    let (file, text) = builtin::builtin(name).ok_or_else(|| {
        let names: Vec<&str> = builtin::BUILTIN.iter().map(|b| b.0).collect();
        Error::input(format!(
            "no built-in spec {name:?} (built-in: {})",
            names.join(", ")
        ))
    })?;
    parse(text, &format!("{file} (built-in)"), registry)
}

/// The default spec (`energies/bendfield.toml`, embedded).
pub fn default_spec() -> SpecDoc {
    load_builtin("bendfield", &Registry::builtin()).expect("the embedded default spec is valid")
}

/// Applies `--set STAGE.TERM.PARAM=VALUE` overrides and checks the result again.
pub fn with_overrides(
    mut doc: SpecDoc,
    overrides: &[String],
    registry: &Registry,
) -> Result<SpecDoc> {
    for o in overrides {
        overrides::apply(&mut doc, o)?;
    }
    validate::validate(&doc, registry)?;
    Ok(doc)
}

/// The run parameters of a checked spec.
pub fn run_params(doc: &SpecDoc, preset: Preset, registry: &Registry) -> Result<RunParams> {
    apply::run_params(doc, preset, registry)
}

/// The spec with every weight a number (the preset's for "preset"): what run.json keeps.
pub fn resolved(doc: &SpecDoc, params: &RunParams) -> SpecDoc {
    let mut doc = doc.clone();
    for st in &mut doc.stages {
        for t in &mut st.terms {
            if t.weight.value == document::Weight::Preset {
                t.weight.value = document::Weight::Number(params.bend2d.w_strokes);
            }
        }
    }
    doc
}
