//! `--resume`: a drawing whose output folder already holds a finished run of the same
//! inputs and the same spec is not run again. A run's folder appears only when the run
//! completed (it is swapped in whole, [`crate::io::OutputDir`]), so a `run.json` there is a
//! finished run; it matches when its `input_sha256` (every sketch and mask, and the spec
//! text) and its resolved spec, preset and last stage are this batch's.

use crate::pipeline::provenance::{sha256_file, sha256_hex};
use crate::Result;
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// What a finished run of a drawing must have recorded to count as done.
pub struct Expected {
    /// `input_sha256` of run.json: `sketch`/`mask` (one layer) or `sketch[K]`/`mask[K]`
    /// (layers), and `energy`.
    pub digests: BTreeMap<String, String>,
    /// The resolved spec as TOML (`spec_toml`).
    pub spec_toml: String,
    /// `replay.preset` and `replay.stop_after`.
    pub preset: Value,
    pub stop_after: Value,
}

/// The digests a run of these (sketch, mask) pairs records, with the spec text `energy`.
pub fn digests(pairs: &[(PathBuf, PathBuf)], energy: &str) -> Result<BTreeMap<String, String>> {
    let mut d = BTreeMap::new();
    let layered = pairs.len() > 1;
    for (k, (sketch, mask)) in pairs.iter().enumerate() {
        let key = |what: &str| {
            if layered {
                format!("{what}[{}]", k + 1)
            } else {
                what.to_string()
            }
        };
        d.insert(key("sketch"), sha256_file(sketch)?);
        d.insert(key("mask"), sha256_file(mask)?);
    }
    d.insert("energy".into(), sha256_hex(energy.as_bytes()));
    Ok(d)
}

/// The record of a finished run in `dir` that matches `expected`, if there is one.
pub fn finished(dir: &Path, expected: &Expected) -> Option<Value> {
    let bytes = std::fs::read(dir.join("run.json")).ok()?;
    let record: Value = serde_json::from_slice(&bytes).ok()?;
    let digests: BTreeMap<String, String> =
        serde_json::from_value(record.get("input_sha256")?.clone()).ok()?;
    let replay = record.get("replay")?;
    let same = digests == expected.digests
        && record.get("spec_toml")?.as_str()? == expected.spec_toml
        && replay.get("preset")? == &expected.preset
        && replay.get("stop_after")? == &expected.stop_after;
    same.then_some(record)
}
