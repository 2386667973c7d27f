//! SHA-256 digests of a run's inputs, for the run record (`input_sha256` in run.json) and
//! for `bendfield replay`, which refuses inputs that changed since.

use crate::error::{Error, Result};
use sha2::{Digest, Sha256};
use std::path::Path;

/// Lower-case hex SHA-256 of some bytes.
pub fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// Lower-case hex SHA-256 of a file's content.
pub fn sha256_file(path: &Path) -> Result<String> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    Ok(sha256_hex(&bytes))
}

/// SHA-256 of the parts of a run record that `bendfield replay` reads, as canonical JSON
/// (keys sorted): `{"input_sha256", "inputs", "replay", "spec_toml"}`.
pub fn replay_digest(
    replay: &serde_json::Value,
    spec_toml: &str,
    inputs: &serde_json::Value,
    input_sha256: &serde_json::Value,
) -> String {
    let canonical = serde_json::json!({
        "input_sha256": input_sha256,
        "inputs": inputs,
        "replay": replay,
        "spec_toml": spec_toml,
    });
    sha256_hex(canonical.to_string().as_bytes())
}
