//! Up-front memory estimates, so that a run that cannot fit is refused before it starts.

use crate::error::{Error, Result};

/// Bytes needed per masked pixel by the harmonic vector stage: variables, assembler slots
/// and gathers, the symmetric pattern and the sparse Cholesky factor (measured at about
/// 1.6 kB a pixel on 900x800; doubled for headroom).
pub const HARMONIC_BYTES_PER_PIXEL: u64 = 3_200;

/// Bytes per image pixel for decoding an input image (RGBA float while converting).
pub const DECODE_BYTES_PER_PIXEL: u64 = 32;

/// Memory available to this process: MemAvailable from /proc/meminfo where readable,
/// otherwise 8 GiB. `BENDFIELD_MAX_MEMORY` (bytes) overrides it.
pub fn available_bytes() -> u64 {
    if let Some(v) = std::env::var("BENDFIELD_MAX_MEMORY")
        .ok()
        .and_then(|s| s.parse().ok())
    {
        return v;
    }
    std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("MemAvailable:"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|kb| kb.parse::<u64>().ok())
        })
        .map(|kb| kb * 1024)
        .unwrap_or(8 << 30)
}

/// Refuses `what` when `needed` bytes exceed what is available.
pub fn check(what: &str, needed: u64) -> Result<()> {
    let avail = available_bytes();
    if needed > avail {
        return Err(Error::TooLarge(format!(
            "{what}: needs about {:.1} GiB of memory, {:.1} GiB available; refused before starting",
            needed as f64 / (1u64 << 30) as f64,
            avail as f64 / (1u64 << 30) as f64
        )));
    }
    Ok(())
}
