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
