//! `bendfield replay run.json --out DIR`: reruns a recorded `bendfield run` with the same
//! input files (refused if any SHA-256 differs from the record), the recorded resolved
//! spec (its --set overrides applied), preset and --stop-after.

use super::run::{PresetArg, RunArgs, StageArg};
use crate::pipeline::provenance::sha256_file;
use crate::{Error, Result};
use clap::{Args, ValueEnum};
use serde_json::Value;
use std::path::{Path, PathBuf};

#[derive(Args, Debug)]
pub struct ReplayArgs {
    /// The run record of the run to repeat.
    record: PathBuf,
    /// Output folder of the rerun.
    #[arg(long)]
    out: PathBuf,
}

fn bad(path: &Path, msg: impl Into<String>) -> Error {
    Error::bad_file(path, msg)
}

/// The replay arguments of a run record.
pub fn args_of(path: &Path, record: &Value, out: PathBuf) -> Result<RunArgs> {
    let replay = record.get("replay").ok_or_else(|| {
        bad(
            path,
            "no \"replay\" section: the record was not written by `bendfield run`",
        )
    })?;
    let text = |key: &str| -> Option<String> { replay.get(key)?.as_str().map(str::to_string) };
    let list = |key: &str| -> Vec<PathBuf> {
        replay
            .get(key)
            .and_then(Value::as_array)
            .map(|a| {
                a.iter()
                    .filter_map(|v| v.as_str().map(PathBuf::from))
                    .collect()
            })
            .unwrap_or_default()
    };
    let spec_toml = record
        .get("spec_toml")
        .and_then(Value::as_str)
        .ok_or_else(|| bad(path, "no \"spec_toml\": the record holds no resolved spec"))?;
    let preset = PresetArg::from_str(&text("preset").unwrap_or("default".into()), true)
        .map_err(|e| bad(path, format!("replay.preset: {e}")))?;
    let stop_after = text("stop_after")
        .map(|s| StageArg::from_str(&s, true))
        .transpose()
        .map_err(|e| bad(path, format!("replay.stop_after: {e}")))?;
    Ok(RunArgs {
        sketch: list("sketch"),
        mask: list("mask"),
        layers: text("layers").map(PathBuf::from),
        discontinuities: text("discontinuities").map(PathBuf::from),
        hints: text("hints").map(PathBuf::from),
        theta: text("theta").map(PathBuf::from),
        texture: text("texture").map(PathBuf::from),
        preset,
        energy: None,
        energy_text: Some((
            format!("{} (spec_toml)", path.display()),
            spec_toml.to_string(),
        )),
        set: Vec::new(),
        stop_after,
        out,
        force: false,
    })
}

/// Refuses inputs whose content changed since the record was written.
pub fn check_digests(path: &Path, record: &Value) -> Result<()> {
    let inputs = record.get("inputs").and_then(Value::as_object);
    let digests = record.get("input_sha256").and_then(Value::as_object);
    let (Some(inputs), Some(digests)) = (inputs, digests) else {
        return Err(bad(
            path,
            "no \"inputs\" / \"input_sha256\" to check the inputs against",
        ));
    };
    for (key, digest) in digests {
        if key == "energy" {
            continue;
        }
        let Some(file) = inputs.get(key).and_then(Value::as_str) else {
            return Err(bad(
                path,
                format!("input_sha256.{key} has no path in \"inputs\""),
            ));
        };
        let now = sha256_file(Path::new(file))?;
        if Some(now.as_str()) != digest.as_str() {
            return Err(Error::input(format!(
                "{file}: its SHA-256 is {now}, the record {} says {}: the input changed since the run",
                path.display(),
                digest.as_str().unwrap_or("?")
            )));
        }
    }
    Ok(())
}

pub fn run(a: ReplayArgs, registry: &crate::spec::Registry) -> Result<()> {
    let text = std::fs::read_to_string(&a.record).map_err(|e| Error::io(&a.record, e))?;
    let record: Value = serde_json::from_str(&text).map_err(|e| {
        bad(
            &a.record,
            format!("line {}, column {}: {e}", e.line(), e.column()),
        )
    })?;
    check_digests(&a.record, &record)?;
    let args = args_of(&a.record, &record, a.out)?;
    super::run::run(args, registry)
}
