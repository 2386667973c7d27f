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

/// The mask turned by 90 degrees counter-clockwise: pixel (c, r) goes to (r, W-1-c) (and
/// vectors (x, y) to (-y, x)).
#[allow(dead_code)]
pub fn turned_a_quarter(mask: &bendfield::domain::Mask) -> bendfield::domain::Mask {
    let (w, h) = (mask.width, mask.height);
    bendfield::domain::Mask::new(
        h,
        w,
        (0..w * h)
            .map(|p| {
                let (c2, r2) = (p % h, p / h);
                mask.get(w - 1 - r2, c2)
            })
            .collect(),
    )
}

/// A field of bend3d's kind ((u, v) image-plane parts and (u_z, v_z), two values per node)
/// on `graph` carried to `turned`, the graph of [`turned_a_quarter`] of its mask of width
/// `width`: node (c, r) goes to (r, W-1-c), image-plane vectors (x, y) to (-y, x), z stays.
#[allow(dead_code)]
pub fn turned_z_field(
    graph: &bendfield::domain::PixelGraph,
    turned: &bendfield::domain::PixelGraph,
    width: usize,
    (u, v, z): (&[f64], &[f64], &[f64]),
) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let (mut u2, mut v2, mut z2) = (vec![0.0; u.len()], vec![0.0; v.len()], vec![0.0; z.len()]);
    for k in 0..graph.n_nodes() {
        let [c, r] = graph.pixel(k as u32);
        let k2 = turned.node_at(r as usize, width - 1 - c as usize).unwrap() as usize;
        u2[2 * k2] = -u[2 * k + 1];
        u2[2 * k2 + 1] = u[2 * k];
        v2[2 * k2] = -v[2 * k + 1];
        v2[2 * k2 + 1] = v[2 * k];
        z2[2 * k2] = z[2 * k];
        z2[2 * k2 + 1] = z[2 * k + 1];
    }
    (u2, v2, z2)
}

/// The `bendfield` binary of this build.
#[allow(dead_code)]
pub fn bin() -> std::process::Command {
    std::process::Command::new(env!("CARGO_BIN_EXE_bendfield"))
}

/// A test's scratch folder under Cargo's scratch space for integration tests
/// (`CARGO_TARGET_TMPDIR`, inside `target/`), named by the test file (`prefix`), the
/// process and the test. It is removed when the test ends, so repeated runs of the suite
/// leave nothing behind; a test that fails (panics) keeps it, to look at.
#[allow(dead_code)]
pub struct TestDir(std::path::PathBuf);

#[allow(dead_code)]
impl TestDir {
    /// The path, not yet created (for commands that must create their folder themselves).
    pub fn absent(prefix: &str, name: &str) -> TestDir {
        let d = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"))
            .join(format!("bendfield-{prefix}-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        TestDir(d)
    }

    /// A fresh, empty folder.
    pub fn empty(prefix: &str, name: &str) -> TestDir {
        let d = TestDir::absent(prefix, name);
        std::fs::create_dir_all(&d.0).unwrap();
        d
    }
}

impl std::ops::Deref for TestDir {
    type Target = std::path::Path;
    fn deref(&self) -> &std::path::Path {
        &self.0
    }
}

impl AsRef<std::path::Path> for TestDir {
    fn as_ref(&self) -> &std::path::Path {
        &self.0
    }
}

impl AsRef<std::ffi::OsStr> for TestDir {
    fn as_ref(&self) -> &std::ffi::OsStr {
        self.0.as_os_str()
    }
}

impl Drop for TestDir {
    fn drop(&mut self) {
        if !std::thread::panicking() {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

/// A fresh, empty scratch folder for one test (`prefix` names the test file), removed when
/// the test passes ([`TestDir`]).
#[allow(dead_code)]
pub fn tmp(prefix: &str, name: &str) -> TestDir {
    TestDir::empty(prefix, name)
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

/// The crosses of a +1/4 singularity at (x0, y0) (image coordinates, rows down) on the
/// nodes of `mask`: alpha = theta / 4 with a skew, each stored under a random label from
/// `seed` (so most edges carry p != 0); the graph's transitions are the best matchings
/// (exact integers). Shared by the combing, hierarchy and multigrid tests.
#[allow(dead_code)]
pub fn quarter_singularity(
    mask: &bendfield::domain::Mask,
    x0: f64,
    y0: f64,
    seed: u64,
) -> (bendfield::domain::PixelGraph, Vec<bendfield::cross::Cross>) {
    use bendfield::cross::{best_transition, Cross};
    let mut graph = bendfield::domain::PixelGraph::new(mask);
    let mut rng = Lcg(seed);
    let crosses: Vec<Cross> = graph
        .pixels()
        .iter()
        .map(|&[col, row]| {
            let theta = (-(row as f64 - y0))
                .atan2(col as f64 - x0)
                .rem_euclid(std::f64::consts::TAU);
            let cross = Cross {
                alpha: theta / 4.0,
                beta: 0.3 * (theta / 2.0).cos(),
            };
            cross.transported((rng.next() * 4.0) as i32)
        })
        .collect();
    for (e, &[i, j]) in graph.edges().to_vec().iter().enumerate() {
        let (p, _) = best_transition(crosses[i as usize], crosses[j as usize]);
        graph.set_transition(e as u32, bendfield::domain::Transition { p, fixed: true });
    }
    (graph, crosses)
}

/// A disc of diameter ~0.9 `side` in a `side` x `side` image.
#[allow(dead_code)]
pub fn disc(side: usize) -> bendfield::domain::Mask {
    let c = (side as f64 - 1.0) / 2.0;
    let r = 0.45 * side as f64;
    let inside = (0..side * side)
        .map(|p| {
            let (x, y) = ((p % side) as f64 - c, (p / side) as f64 - c);
            x * x + y * y < r * r
        })
        .collect();
    bendfield::domain::Mask::new(side, side, inside)
}

/// `bendfield --quiet run EXTRA... --sketch SCENE/sketch.png --mask SCENE/mask.png --out
/// OUT`, which must succeed.
#[allow(dead_code)]
pub fn run_scene(scene: &std::path::Path, out: &std::path::Path, extra: &[&str]) {
    ok(bin()
        .args(["--quiet", "run"])
        .args(extra)
        .arg("--sketch")
        .arg(scene.join("sketch.png"))
        .arg("--mask")
        .arg(scene.join("mask.png"))
        .arg("--out")
        .arg(out)
        .output()
        .unwrap());
}

/// The stage `name` of OUT/run.json.
#[allow(dead_code)]
pub fn run_stage(out: &std::path::Path, name: &str) -> serde_json::Value {
    let run: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("run.json")).unwrap()).unwrap();
    run["stages"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["name"] == name)
        .unwrap_or_else(|| panic!("no stage {name} in {}", out.display()))
        .clone()
}

/// The sum of a run.json energy list (`energy_before` or `energy_after`).
#[allow(dead_code)]
pub fn total_energy(energies: &serde_json::Value) -> f64 {
    energies
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["energy"].as_f64().unwrap())
        .sum()
}

/// One saturating residual tanh(x_0 - root) on variable 0: far from the root,
/// Gauss-Newton's step is many times too long (at x_0 - root = 2 the step is
/// -sinh(2) cosh(2) = -13.6 and lands where tanh^2 is ~1).
#[allow(dead_code)]
pub struct Saturating(pub f64);

impl bendfield::term::Term for Saturating {
    fn name(&self) -> &str {
        "saturating"
    }
    fn n_elements(&self) -> usize {
        1
    }
    fn arity(&self) -> usize {
        1
    }
    fn n_residuals(&self) -> usize {
        1
    }
    fn variables(&self, _e: usize, out: &mut [u32]) {
        out[0] = 0;
    }
    fn residuals(&self, _e: usize, x: &[f64], r: &mut [f64]) {
        r[0] = (x[0] - self.0).tanh();
    }
    fn jacobian(&self, _e: usize, x: &[f64], r: &mut [f64], jac: &mut [f64]) {
        let t = (x[0] - self.0).tanh();
        r[0] = t;
        jac[0] = 1.0 - t * t;
    }
}
