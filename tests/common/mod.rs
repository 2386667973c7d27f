//! Helpers shared by the integration tests.

/// A deterministic pseudo-random sequence (tests need no RNG crate).
#[allow(dead_code)]
pub struct Lcg(pub u64);

#[allow(dead_code)]
impl Lcg {
    pub fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((self.0 >> 11) as f64) / ((1u64 << 53) as f64)
    }
    pub fn range(&mut self, a: f64, b: f64) -> f64 {
        a + (b - a) * self.next()
    }
}

/// xorshift64*: the seeded generator of the fuzz tests (deterministic, no dependency).
#[allow(dead_code)]
pub struct Xorshift(pub u64);

#[allow(dead_code)]
impl Xorshift {
    pub fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }
    /// Uniform in 0..n (0 when n is 0).
    pub fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
    pub fn pick<'a, T>(&mut self, items: &'a [T]) -> &'a T {
        &items[self.below(items.len())]
    }
}

/// The `bendfield` binary of this build.
#[allow(dead_code)]
pub fn bin() -> std::process::Command {
    std::process::Command::new(env!("CARGO_BIN_EXE_bendfield"))
}

/// A fresh, empty temporary folder for one test (`prefix` names the test file).
#[allow(dead_code)]
pub fn tmp(prefix: &str, name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("bendfield-{prefix}-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Asserts that a command succeeded, showing its stderr otherwise.
#[allow(dead_code)]
pub fn ok(out: std::process::Output) {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// `bendfield synth --kind KIND --size SIZE --out DIR`, which must succeed.
#[allow(dead_code)]
pub fn synth(kind: &str, size: &str, dir: &std::path::Path) {
    ok(bin()
        .args(["synth", "--kind", kind, "--size", size, "--out"])
        .arg(dir)
        .output()
        .unwrap());
}
