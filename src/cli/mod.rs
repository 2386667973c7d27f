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
pub mod quads;
pub mod replay;
pub mod run;
pub mod score;
pub mod summary;
pub mod synth;

use crate::spec::Registry;
use crate::Result;
use clap::{Parser, Subcommand};

/// What `bendfield --help` says after the options: the exit codes and the progress
/// conventions (tests/cli_conventions.rs checks the codes).
pub const AFTER_HELP: &str = "\
Exit codes: 0 success; 1 bad input or a failed stage (one `error:` line on stderr naming the
file and the problem, no partial output); 2 usage (an unknown option, a missing or malformed
argument, --quiet with --verbose, --threads outside 1 to 1024).

Progress goes to stderr: spinners on a terminal, else one line per event
(`progress stage=bend2d level=0 event=iter iter=12 seconds=3.41 energy=...`, plus
event=start and event=done lines per stage; iteration lines about once a second, every
iteration with --verbose). BENDFIELD_PROGRESS=lines|bars|off forces the mode. With --json,
stdout holds only the final summary as one JSON object.";

/// Regularized curvature fields from rough concept sketches (BendFields, TOG 2015).
///
/// From a bitmap sketch and an object mask, bendfield estimates a dense cross field that
/// extrapolates the drawn curvature strokes. Outputs are NumPy .npy float32 arrays (x right,
/// y up, NaN outside the mask), PNG pictures and a JSON run record.
#[derive(Parser, Debug)]
#[command(name = "bendfield", version, about, long_about, after_help = AFTER_HELP)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
    /// Print nothing but errors and the final summary: no progress and no notes or
    /// warnings on stderr (warnings stay in run.json).
    #[arg(short, long, global = true, conflicts_with = "verbose")]
    pub quiet: bool,
    /// Report every solver iteration with its energy per term (stderr), not only the
    /// stages and an iteration line a second.
    #[arg(short, long, global = true)]
    pub verbose: bool,
    /// Threads of the parallel kernels (assembly, PCG), 1 to 1024; default:
    /// RAYON_NUM_THREADS, else every core. The outputs are the same for any count.
    #[arg(long, global = true, value_name = "N", value_parser = parse_threads)]
    pub threads: Option<usize>,
}

/// Most threads `--threads` accepts: more would only be a typo.
pub const MAX_THREADS: usize = 1024;

/// Parses `--threads`: 1 to [`MAX_THREADS`].
fn parse_threads(s: &str) -> std::result::Result<usize, String> {
    match s.trim().parse::<u64>() {
        Ok(n) if (1..=MAX_THREADS as u64).contains(&n) => Ok(n as usize),
        _ => Err(format!("expected 1 to {MAX_THREADS} threads")),
    }
}

/// A clap error as one line: its message and usage without the blank lines and the
/// "For more information" tail (the caller prints it after `error: `).
pub fn one_line(e: &clap::Error) -> String {
    let text = e.to_string();
    let parts: Vec<&str> = text
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with("For more information"))
        .collect();
    let joined = parts.join(" ");
    let joined = joined
        .strip_prefix("error: ")
        .unwrap_or(&joined)
        .to_string();
    format!("{joined} (see bendfield --help)")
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
    /// Quad mesh from a run's parametrization (Fig. 23): integer iso-lines of st.npy (or
    /// E_param re-solved at --spacing), non-orthogonal, or --orthogonal for the comparison;
    /// quads.obj, quads.png and quads.json (corner angles, flowline smoothness, skewness).
    Quads(quads::QuadsArgs),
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
/// input or failed stage, 2 usage: [`AFTER_HELP`]).
pub fn main_with(registry: Registry) -> ! {
    use clap::Parser;
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) if e.use_stderr() => {
            // A usage error: one line, exit code 2.
            eprintln!("error: {}", one_line(&e));
            std::process::exit(2)
        }
        // --help and --version, on stdout.
        Err(e) => e.exit(),
    };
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
    let cli = Cli::try_parse_from(args).map_err(|e| crate::Error::input(one_line(&e)))?;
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
    crate::progress::set_verbose(cli.verbose);
    crate::progress::set_level(0);
    crate::progress::set_mode(crate::progress::detect_mode().map_err(crate::Error::input)?);
    if let Some(n) = cli.threads {
        if n == 0 || n > MAX_THREADS {
            return Err(crate::Error::input(format!(
                "--threads {n}: expected 1 to {MAX_THREADS} threads"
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
        Command::Quads(a) => quads::run(a),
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
