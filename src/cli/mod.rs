//! The `bendfield` command line (cargo feature `cli`, on by default). Each subcommand
//! parses its arguments, validates every input before computing, and writes outputs
//! atomically.
//!
//! [`main_with`] is the whole command line with a registry of the caller's: a binary
//! that adds its own term kinds in Rust keeps `run`, `replay`, `energies` and `bench`,
//! and its specs may name the added kinds (`examples/custom_term.rs`).

pub mod batch;
pub mod bench;
pub mod demo;
pub mod energies;
pub mod harmonic;
pub mod replay;
pub mod run;
pub mod score;
pub mod synth;

use crate::spec::Registry;
use crate::Result;
use clap::{Parser, Subcommand};

/// Regularized curvature fields from rough concept sketches (BendFields, TOG 2015).
///
/// From a bitmap sketch and an object mask, bendfield estimates a dense cross field that
/// extrapolates the drawn curvature strokes. Outputs are NumPy .npy float32 arrays (x right,
/// y up, NaN outside the mask), PNG pictures and a JSON run record.
#[derive(Parser, Debug)]
#[command(name = "bendfield", version, about, long_about)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
    /// Print nothing but errors and the final summary line: no progress and no notes or
    /// warnings on stderr (warnings stay in run.json).
    #[arg(long, global = true)]
    pub quiet: bool,
    /// Threads of the parallel kernels (assembly, PCG); default: RAYON_NUM_THREADS, else
    /// every core. The outputs are the same for any count.
    #[arg(long, global = true, value_name = "N")]
    pub threads: Option<usize>,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Every drawing of a folder (NAME.png + NAME_mask.png, or a folder of layers) run as
    /// `run` runs it, into OUT/NAME/, several at once, with a summary.csv.
    Batch(batch::BatchArgs),
    /// Medians of the pipeline's stage timings over repeated runs on one input.
    Bench(bench::BenchArgs),
    /// Run the pipeline on a built-in synthetic scene and print where the outputs are.
    Demo(demo::DemoArgs),
    /// Write a synthetic ground-truth scene (sketch, mask, hints, exact normals and directions).
    Synth(synth::SynthArgs),
    /// Sketch + mask (or layers) to a 3D cross field and normals: the paper's Algorithm
    /// (strokes Sec. 4, harmonic cross field Eq. 5, 2D BendField Eq. 6, lift Sec. 5.3, 3D
    /// BendField Eq. 4), then height field and texture parametrization.
    Run(run::RunArgs),
    /// List the built-in energy specs, the stages and every term kind with its parameters
    /// and equation.
    Energies(energies::EnergiesArgs),
    /// Rerun a recorded run (run.json) with the same inputs (checked by SHA-256), spec and
    /// parameters into a new folder.
    Replay(replay::ReplayArgs),
    /// Harmonic vector-field baseline: minimize E_h + w E_strokes from given stroke angles.
    Harmonic(harmonic::HarmonicArgs),
    /// Errors of a run's normals and directions against a ground-truth scene (from `synth`):
    /// mean and std over the mask and its interior, degrees.
    Score(score::ScoreArgs),
}

/// The `bendfield` binary: the command line with the crate's term kinds.
pub fn main() -> ! {
    main_with(Registry::builtin())
}

/// The whole command line with `registry`'s term kinds: parses the process arguments,
/// runs the subcommand, prints a failure as one `error:` line and exits (0 ok, 1 bad
/// input or failed stage, 2 usage).
pub fn main_with(registry: Registry) -> ! {
    use clap::Parser;
    let cli = Cli::parse();
    let code = match run_with(cli, &registry) {
        Ok(()) => 0,
        Err(e) => {
            eprintln!("error: {e}");
            1
        }
    };
    std::process::exit(code)
}

/// Parses `args` (the program name first, as in `std::env::args`) and runs them with
/// `registry`'s term kinds: the command line in-process, for tests and embedding.
pub fn run_from<I, T>(args: I, registry: &Registry) -> Result<()>
where
    I: IntoIterator<Item = T>,
    T: Into<std::ffi::OsString> + Clone,
{
    use clap::Parser;
    let cli = Cli::try_parse_from(args)
        .map_err(|e| crate::Error::input(e.to_string().trim().replace('\n', " ")))?;
    run_with(cli, registry)
}

/// Runs parsed arguments with the crate's term kinds.
pub fn run(cli: Cli) -> Result<()> {
    run_with(cli, &Registry::builtin())
}

/// Runs parsed arguments with `registry`'s term kinds.
pub fn run_with(cli: Cli, registry: &Registry) -> Result<()> {
    // faer's sparse Cholesky is no faster with two threads on this class of machine
    // (STACK.md); factor sequentially and keep rayon's pool for assembly and PCG.
    faer::set_global_parallelism(faer::Par::Seq);
    crate::progress::set_quiet(cli.quiet);
    if let Some(n) = cli.threads {
        if n == 0 || n > 1024 {
            return Err(crate::Error::input(format!(
                "--threads {n}: expected 1 to 1024 threads"
            )));
        }
        // Fails only when the pool already exists (a second command in one process, as in
        // the tests): the first count stays.
        let _ = rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build_global();
    }
    match cli.command {
        Command::Batch(a) => batch::run(a, registry),
        Command::Demo(a) => demo::run(a),
        Command::Bench(a) => bench::run(a, registry),
        Command::Synth(a) => synth::run(a),
        Command::Harmonic(a) => harmonic::run(a),
        Command::Run(a) => run::run(a, registry),
        Command::Energies(a) => energies::run(a, registry),
        Command::Replay(a) => replay::run(a, registry),
        Command::Score(a) => score::run(a),
    }
}

/// Parses "WxH".
pub fn parse_size(s: &str) -> std::result::Result<(usize, usize), String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("size {s:?}: expected WxH, e.g. 400x400"))?;
    let parse = |v: &str| {
        v.trim()
            .parse::<usize>()
            .map_err(|_| format!("size {s:?}: {v:?} is not a number"))
    };
    Ok((parse(w)?, parse(h)?))
}
