//! Bounded reads of input files (issue 16): only regular files are read (not folders,
//! devices such as /dev/zero, or pipes), and a file larger than a limit derived from the
//! memory guard is refused with its size before a byte of it is read.

use crate::error::{Error, Result};
use std::io::Read;
use std::path::Path;

/// The largest input file read: a quarter of the memory available to the run
/// ([`crate::memory::available_bytes`]), so that reading never starves the computation.
pub fn max_input_bytes() -> Result<u64> {
    Ok(crate::memory::available_bytes()? / 4)
}

/// The bytes of the regular file `path`, refused when it is not one or is too large.
pub fn read_input(path: &Path) -> Result<Vec<u8>> {
    let meta = std::fs::metadata(path).map_err(|e| Error::io(path, e))?;
    if !meta.is_file() {
        return Err(Error::input(format!(
            "{}: not a regular file (a folder, device or pipe); inputs are read from files",
            path.display()
        )));
    }
    let limit = max_input_bytes()?;
    if meta.len() > limit {
        return Err(Error::TooLarge(format!(
            "{}: {} is over the input limit of {} (a quarter of the memory available); refused before reading",
            path.display(),
            crate::memory::human_bytes(meta.len()),
            crate::memory::human_bytes(limit)
        )));
    }
    let mut bytes = Vec::with_capacity(meta.len() as usize);
    std::fs::File::open(path)
        .and_then(|f| f.take(limit + 1).read_to_end(&mut bytes))
        .map_err(|e| Error::io(path, e))?;
    if bytes.len() as u64 > limit {
        return Err(Error::TooLarge(format!(
            "{}: grew past the input limit of {} while being read",
            path.display(),
            crate::memory::human_bytes(limit)
        )));
    }
    Ok(bytes)
}

/// [`read_input`] as UTF-8 text.
pub fn read_input_text(path: &Path) -> Result<String> {
    String::from_utf8(read_input(path)?).map_err(|_| Error::bad_file(path, "not UTF-8 text"))
}
