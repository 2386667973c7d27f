//! `bendfield replay run.json --out DIR`: reruns a recorded `bendfield run` with the same
//! input files (refused if any SHA-256 differs from the record), the recorded resolved
//! spec (its --set overrides applied), preset and --stop-after. The record must hold every
//! field replay uses, with its type, unedited (`replay_sha256`).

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
    /// Output folder of the rerun; an existing non-empty folder is refused unless --force
    /// (a replay never overwrites a result by accident, not even an earlier bendfield one).
    #[arg(long)]
    out: PathBuf,
    /// Replace OUT even if it exists and is not empty.
    #[arg(long)]
    force: bool,
    /// Print the final summary as one JSON object on stdout instead of the line.
    #[arg(long)]
    json: bool,
}

fn bad(path: &Path, msg: impl Into<String>) -> Error {
    Error::bad_file(path, msg)
}

/// What a field of the replay section holds.
#[derive(Clone, Copy, PartialEq)]
enum FieldType {
    /// A list of paths.
    Paths,
    /// A path or null.
    OptionalPath,
    /// A word.
    Word,
    /// A word or null.
    OptionalWord,
    /// A number, null or absent (records of versions before the field).
    OptionalNumber,
}

/// Every field of the `replay` section, all required (null where unused).
const REPLAY_FIELDS: &[(&str, FieldType)] = &[
    ("sketch", FieldType::Paths),
    ("mask", FieldType::Paths),
    ("layers", FieldType::OptionalPath),
    ("discontinuities", FieldType::OptionalPath),
    ("hints", FieldType::OptionalPath),
    ("theta", FieldType::OptionalPath),
    ("texture", FieldType::OptionalPath),
    ("hatching_spacing", FieldType::OptionalNumber),
    ("preset", FieldType::Word),
    ("stop_after", FieldType::OptionalWord),
];

fn type_name(t: FieldType) -> &'static str {
    match t {
        FieldType::Paths => "a list of paths",
        FieldType::OptionalPath => "a path or null",
        FieldType::Word => "a word",
        FieldType::OptionalWord => "a word or null",
        FieldType::OptionalNumber => "a number or null",
    }
}

fn has_type(v: &Value, t: FieldType) -> bool {
    match t {
        FieldType::Paths => v.as_array().is_some_and(|a| a.iter().all(Value::is_string)),
        FieldType::OptionalPath | FieldType::OptionalWord => v.is_null() || v.is_string(),
        FieldType::Word => v.is_string(),
        FieldType::OptionalNumber => v.is_null() || v.is_number(),
    }
}

/// Checks that the record holds every field replay uses, with the right types, and that
/// they are what the run wrote (`replay_sha256`); names the first field at fault.
pub fn verify(path: &Path, record: &Value) -> Result<()> {
    let Some(top) = record.as_object() else {
        return Err(bad(path, "not a run record (expected a JSON object)"));
    };
    let replay = top.get("replay").ok_or_else(|| {
        bad(
            path,
            "no \"replay\" field: the record was not written by `bendfield run`",
        )
    })?;
    let Some(fields) = replay.as_object() else {
        return Err(bad(path, "\"replay\" must be an object"));
    };
    for (name, t) in REPLAY_FIELDS {
        match fields.get(*name) {
            None if *t == FieldType::OptionalNumber => {}
            None => {
                return Err(bad(path, format!("replay.{name} is missing")));
            }
            Some(v) if !has_type(v, *t) => {
                return Err(bad(
                    path,
                    format!("replay.{name} must be {}, found {v}", type_name(*t)),
                ));
            }
            Some(_) => {}
        }
    }
    if let Some(k) = fields
        .keys()
        .find(|k| !REPLAY_FIELDS.iter().any(|(n, _)| n == k))
    {
        let known: Vec<&str> = REPLAY_FIELDS.iter().map(|(n, _)| *n).collect();
        return Err(bad(
            path,
            format!(
                "replay.{k} is not a field of the record (known: {})",
                known.join(", ")
            ),
        ));
    }
    let string_map = |name: &str| -> Result<&Value> {
        let v = top
            .get(name)
            .ok_or_else(|| bad(path, format!("\"{name}\" is missing")))?;
        if !v
            .as_object()
            .is_some_and(|m| m.values().all(Value::is_string))
        {
            return Err(bad(path, format!("\"{name}\" must map names to strings")));
        }
        Ok(v)
    };
    let inputs = string_map("inputs")?;
    let digests = string_map("input_sha256")?;
    let spec_toml = top
        .get("spec_toml")
        .ok_or_else(|| {
            bad(
                path,
                "\"spec_toml\" is missing: the record holds no resolved spec",
            )
        })?
        .as_str()
        .ok_or_else(|| bad(path, "\"spec_toml\" must be a string"))?;
    let recorded = top
        .get("replay_sha256")
        .ok_or_else(|| {
            bad(
                path,
                "\"replay_sha256\" is missing: the record is from an older bendfield or was edited; rerun with `bendfield run`",
            )
        })?
        .as_str()
        .ok_or_else(|| bad(path, "\"replay_sha256\" must be a string"))?;
    let now = crate::pipeline::provenance::replay_digest(replay, spec_toml, inputs, digests);
    if now != recorded {
        return Err(bad(
            path,
            "the record was edited since the run (replay_sha256 does not match replay, spec_toml, inputs and input_sha256); rerun with `bendfield run`",
        ));
    }
    Ok(())
}

/// The replay arguments of a run record checked by [`verify`].
pub fn args_of(path: &Path, record: &Value, out: PathBuf) -> Result<RunArgs> {
    verify(path, record)?;
    let replay = &record["replay"];
    let text = |key: &str| -> Option<String> { replay.get(key)?.as_str().map(str::to_string) };
    let list = |key: &str| -> Vec<PathBuf> {
        replay[key]
            .as_array()
            .map(|a| {
                a.iter()
                    .filter_map(|v| v.as_str().map(PathBuf::from))
                    .collect()
            })
            .unwrap_or_default()
    };
    let spec_toml = record["spec_toml"].as_str().unwrap_or_default();
    let preset = PresetArg::from_str(&text("preset").unwrap_or_default(), true)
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
        hatching_spacing: replay
            .get("hatching_spacing")
            .and_then(Value::as_f64)
            .unwrap_or(crate::render::hatching::SPACING),
        preset,
        energy: None,
        energy_text: Some((
            format!("{} (spec_toml)", path.display()),
            spec_toml.to_string(),
        )),
        set: Vec::new(),
        stop_after,
        warm_start: None,
        out,
        force: false,
        json: false,
        layer_jobs: None,
        check_single_level: false,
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

/// Refuses an existing non-empty `out` unless `force`.
fn refuse_non_empty(out: &Path, force: bool) -> Result<()> {
    let non_empty = std::fs::read_dir(out).is_ok_and(|mut d| d.next().is_some());
    if non_empty && !force {
        return Err(Error::input(format!(
            "{}: the output folder exists and is not empty; replay writes into a new or empty folder (--force replaces it)",
            out.display()
        )));
    }
    Ok(())
}

pub fn run(a: ReplayArgs, registry: &crate::spec::Registry) -> Result<()> {
    refuse_non_empty(&a.out, a.force)?;
    let text = crate::io::input::read_input_text(&a.record)?;
    let record: Value = serde_json::from_str(&text).map_err(|e| {
        bad(
            &a.record,
            format!("line {}, column {}: {e}", e.line(), e.column()),
        )
    })?;
    verify(&a.record, &record)?;
    check_digests(&a.record, &record)?;
    let mut args = args_of(&a.record, &record, a.out)?;
    (args.force, args.json) = (a.force, a.json);
    super::run::run(args, registry)
}
