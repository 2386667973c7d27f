//! Up-front memory estimates, so that a run that cannot fit is refused before it starts.

use crate::error::{Error, Result};

/// Bytes needed per masked pixel by the harmonic vector stage: variables, the assembler's
/// pattern and values and the sparse Cholesky factor (measured at about 1.6 kB a pixel on
/// 900x800 when the assembler still kept per-element slots; doubled for headroom).
pub const HARMONIC_BYTES_PER_PIXEL: u64 = 3_200;

/// Bytes per image pixel for decoding an input image (RGBA float while converting).
pub const DECODE_BYTES_PER_PIXEL: u64 = 32;

/// Memory available to this process: MemAvailable from /proc/meminfo where readable,
/// otherwise 8 GiB. `BENDFIELD_MAX_MEMORY` (bytes, a positive whole number) overrides it;
/// any other value of it is an error.
pub fn available_bytes() -> Result<u64> {
    if let Ok(s) = std::env::var("BENDFIELD_MAX_MEMORY") {
        return match s.trim().parse::<u64>() {
            Ok(v) if v > 0 => Ok(v),
            _ => Err(Error::input(format!(
                "BENDFIELD_MAX_MEMORY={s:?}: expected a positive whole number of bytes"
            ))),
        };
    }
    Ok(std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("MemAvailable:"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|kb| kb.parse::<u64>().ok())
        })
        .map(|kb| kb * 1024)
        .unwrap_or(8 << 30))
}

/// The peak resident memory of this process so far (VmHWM of /proc/self/status), where
/// the system reports it.
pub fn peak_resident_bytes() -> Option<u64> {
    std::fs::read_to_string("/proc/self/status")
        .ok()?
        .lines()
        .find(|l| l.starts_with("VmHWM:"))?
        .split_whitespace()
        .nth(1)?
        .parse::<u64>()
        .ok()
        .map(|kb| kb * 1024)
}

/// Bytes in short form, two significant digits, in the largest unit that keeps at least
/// 0.1 of it: 25 B, 0.19 MiB, 2.4 MiB, 0.88 GiB, 4.2 GiB.
pub fn human_bytes(b: u64) -> String {
    let units = [("GiB", 1u64 << 30), ("MiB", 1 << 20), ("kiB", 1 << 10)];
    for (name, size) in units {
        let x = b as f64 / size as f64;
        if x >= 0.1 {
            return if x >= 10.0 {
                format!("{x:.0} {name}")
            } else if x >= 1.0 {
                format!("{x:.1} {name}")
            } else {
                format!("{x:.2} {name}")
            };
        }
    }
    format!("{b} B")
}

/// Refuses `what` when `needed` bytes exceed what is available.
pub fn check(what: &str, needed: u64) -> Result<()> {
    let avail = available_bytes()?;
    if needed > avail {
        return Err(Error::TooLarge(format!(
            "{what}: needs about {} of memory, {} available; refused before starting",
            human_bytes(needed),
            human_bytes(avail)
        )));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::human_bytes;

    #[test]
    fn sizes_print_with_two_significant_digits() {
        assert_eq!(human_bytes(25), "25 B");
        assert_eq!(human_bytes(200_000), "0.19 MiB");
        assert_eq!(human_bytes(2_500_000), "2.4 MiB");
        assert_eq!(human_bytes(950_000_000), "0.88 GiB");
        assert_eq!(human_bytes(24 << 30), "24 GiB");
    }
}
