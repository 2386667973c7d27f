//! Progress reports of the stages that take more than a moment, and the user's notes
//! (warnings, the layer being solved). Library code reports through here rather than
//! printing, so that the command line decides how it looks (cargo feature `cli`; without
//! it, nothing is printed):
//!
//! - **bars** (stderr is a terminal): an indicatif spinner per stage with its elapsed time
//!   and, for the iterative stages, the iteration and energy.
//! - **lines** (stderr is not a terminal: a log file, a pipe, CI): one line per event in a
//!   stable `key=value` format that `grep progress` picks out:
//!
//!   ```text
//!   progress stage=bend2d level=0 event=start seconds=0.00 label="2D BendField (Eq. 6)"
//!   progress stage=bend2d level=0 event=iter iter=12 seconds=3.41 energy=1.234567e-2
//!   progress stage=bend2d level=0 event=done seconds=3.52 summary="bend2d: 14 iterations, 3.52 s"
//!   ```
//!
//!   `iter` counts a stage's iterations on across its coarse levels (bend2d solves two
//!   coarsened levels first, so its numbers start after theirs).
//!   `level` is the layer being solved (1, 2, ... in a layered run; 0 for one drawing),
//!   `seconds` the time since the stage started. Iteration lines are throttled to about
//!   one a second unless `--verbose`, which prints every iteration with its per-term
//!   energies (`term.NAME=VALUE`).
//! - **off**: no progress; notes are still printed (`--quiet` silences those too).
//!
//! [`PROGRESS_ENV`] (`BENDFIELD_PROGRESS=lines|bars|off`) overrides the terminal test, for
//! tests and for logs of a terminal session.
//!
//! A program embedding the library (the Python binding's `progress=` callback) installs a
//! [`set_sink`]: it receives every [`Event`] (each iteration, whatever the mode, quiet or
//! not), from the thread that runs the stage.
//!
//! The running stage and the layer are per thread: the layers of one drawing solved at
//! once (`run --layers` on several cores) each report their own stages (`level=K`), and
//! their spinners share the terminal, one line each.

use std::cell::{Cell, RefCell};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicU8, Ordering};
use std::time::{Duration, Instant};

#[cfg(feature = "cli")]
use indicatif::{MultiProgress, ProgressBar, ProgressStyle};

/// The environment variable that forces the progress mode: `lines`, `bars` or `off`.
pub const PROGRESS_ENV: &str = "BENDFIELD_PROGRESS";

/// How progress is shown.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Spinners on a terminal.
    Bars,
    /// One `progress ...` line per event.
    Lines,
    /// No progress (notes still shown unless quiet).
    Off,
}

impl Mode {
    fn code(self) -> u8 {
        match self {
            Mode::Bars => 1,
            Mode::Lines => 2,
            Mode::Off => 3,
        }
    }

    /// The mode a `BENDFIELD_PROGRESS` value names, or why it names none.
    pub fn parse(word: &str) -> std::result::Result<Mode, String> {
        match word.trim() {
            "bars" => Ok(Mode::Bars),
            "lines" => Ok(Mode::Lines),
            "off" => Ok(Mode::Off),
            other => Err(format!(
                "{PROGRESS_ENV}={other:?}: expected lines, bars or off"
            )),
        }
    }
}

static QUIET: AtomicBool = AtomicBool::new(false);
static VERBOSE: AtomicBool = AtomicBool::new(false);
/// 0: not configured (library use: bars if stderr is a terminal, else lines).
static MODE: AtomicU8 = AtomicU8::new(0);
static NEXT_ID: AtomicU64 = AtomicU64::new(1);

/// The stage now running, for the iteration reports of the solvers' observers.
struct Current {
    id: u64,
    key: String,
    /// The spinner's text (bars only).
    #[cfg_attr(not(feature = "cli"), allow(dead_code))]
    label: String,
    start: Instant,
    last_line: Instant,
    #[cfg(feature = "cli")]
    bar: Option<ProgressBar>,
}

thread_local! {
    /// The layer this thread solves (layers of one drawing may run on several threads).
    static LEVEL: Cell<u32> = const { Cell::new(0) };
    /// The stage this thread runs: each thread of concurrent layers has its own.
    static CURRENT: RefCell<Option<Current>> = const { RefCell::new(None) };
}

fn level() -> u32 {
    LEVEL.with(Cell::get)
}

/// The spinners of the stages running at once (one per concurrent layer), each on its line.
#[cfg(feature = "cli")]
fn spinners() -> &'static MultiProgress {
    static MULTI: std::sync::OnceLock<MultiProgress> = std::sync::OnceLock::new();
    MULTI.get_or_init(MultiProgress::new)
}

/// One progress event, as a [`set_sink`] receives it.
#[derive(Debug, Clone, PartialEq)]
pub struct Event {
    /// The run record's stage name (`bend2d`).
    pub stage: String,
    /// The layer (0 for a single drawing).
    pub level: u32,
    /// `"start"`, `"iter"` or `"done"`.
    pub event: &'static str,
    /// The solver's iteration (`iter` events).
    pub iteration: Option<u64>,
    /// Seconds since the stage started.
    pub seconds: f64,
    /// The total energy (`iter` events).
    pub energy: Option<f64>,
}

/// A receiver of every progress event.
pub type Sink = Box<dyn Fn(&Event) + Send + Sync>;

static SINK: std::sync::RwLock<Option<Sink>> = std::sync::RwLock::new(None);

/// Installs (or, with `None`, removes) the receiver of every progress event.
pub fn set_sink(sink: Option<Sink>) {
    if let Ok(mut s) = SINK.write() {
        *s = sink;
    }
}

fn emit(event: Event) {
    if let Ok(s) = SINK.read() {
        if let Some(f) = s.as_ref() {
            f(&event);
        }
    }
}

/// Silences progress and notes (`--quiet`); errors are the caller's to print.
pub fn set_quiet(quiet: bool) {
    QUIET.store(quiet, Ordering::Relaxed);
}

/// Every solver iteration reported, with its per-term energies (`--verbose`).
pub fn set_verbose(verbose: bool) {
    VERBOSE.store(verbose, Ordering::Relaxed);
}

/// Forces the progress mode (otherwise: [`PROGRESS_ENV`], then the terminal test).
pub fn set_mode(mode: Mode) {
    MODE.store(mode.code(), Ordering::Relaxed);
}

/// The mode from [`PROGRESS_ENV`] if set, else bars on a terminal and lines elsewhere.
pub fn detect_mode() -> std::result::Result<Mode, String> {
    match std::env::var(PROGRESS_ENV) {
        Ok(word) if !word.trim().is_empty() => Mode::parse(&word),
        _ => {
            use std::io::IsTerminal;
            Ok(if std::io::stderr().is_terminal() {
                Mode::Bars
            } else {
                Mode::Lines
            })
        }
    }
}

/// The layer now being solved (1, 2, ...; 0 for a single drawing), the `level` of the lines.
pub fn set_level(level: u32) {
    LEVEL.with(|l| l.set(level));
}

fn quiet() -> bool {
    QUIET.load(Ordering::Relaxed)
}

fn verbose() -> bool {
    VERBOSE.load(Ordering::Relaxed)
}

/// Whether every solver iteration is reported: to a receiver ([`set_sink`], e.g. the Python
/// package's progress callback) or as lines (`--verbose`, progress on). A stage's progress
/// belongs to the thread that runs it, so work that must report its iterations stays on
/// that thread rather than on the pool's.
pub fn every_iteration_shown() -> bool {
    let sink = SINK.read().map(|s| s.is_some()).unwrap_or(false);
    sink || (verbose() && mode() != Mode::Off)
}

/// The mode in force, `Off` when quiet.
pub fn mode() -> Mode {
    if quiet() {
        return Mode::Off;
    }
    match MODE.load(Ordering::Relaxed) {
        1 => Mode::Bars,
        2 => Mode::Lines,
        3 => Mode::Off,
        _ => detect_mode().unwrap_or(Mode::Lines),
    }
}

/// A stage key from a label (stages that have a run-record name pass it to
/// [`StageProgress::stage`] instead): its words before any parenthesis, lowercase, joined
/// by `_`.
fn key_of(label: &str) -> String {
    let head = label.split('(').next().unwrap_or(label);
    let words: Vec<String> = head
        .split(|c: char| !c.is_ascii_alphanumeric())
        .filter(|w| !w.is_empty())
        .map(str::to_ascii_lowercase)
        .collect();
    if words.is_empty() {
        "stage".into()
    } else {
        words.join("_")
    }
}

/// `"text"` with quotes and backslashes escaped and line breaks as spaces: one line.
fn quoted(text: &str) -> String {
    let one_line = text.replace(['\n', '\r'], " ");
    format!(
        "\"{}\"",
        one_line.replace('\\', "\\\\").replace('"', "\\\"")
    )
}

fn line(text: &str) {
    #[cfg(feature = "cli")]
    eprintln!("{text}");
    #[cfg(not(feature = "cli"))]
    let _ = text;
}

/// A running stage; finish it with [`StageProgress::done`]. Dropped without it (the stage
/// failed), it clears its spinner and prints no `done` line.
pub struct StageProgress {
    id: u64,
}

impl StageProgress {
    /// A stage known by its label; its key is the label's leading words.
    pub fn start(label: &str) -> Self {
        Self::stage(&key_of(label), label)
    }

    /// A stage with a key of the run record's stage names (`bend2d`) and a label for people.
    pub fn stage(key: &str, label: &str) -> Self {
        let id = NEXT_ID.fetch_add(1, Ordering::Relaxed);
        let mode = mode();
        let level = level();
        emit(Event {
            stage: key.to_string(),
            level,
            event: "start",
            iteration: None,
            seconds: 0.0,
            energy: None,
        });
        if mode == Mode::Lines {
            line(&format!(
                "progress stage={key} level={level} event=start seconds=0.00 label={}",
                quoted(label)
            ));
        }
        #[cfg(feature = "cli")]
        let bar = (mode == Mode::Bars).then(|| {
            let bar = spinners().add(ProgressBar::new_spinner());
            bar.set_style(
                ProgressStyle::with_template("{spinner} {msg} [{elapsed_precise}]")
                    .unwrap_or_else(|_| ProgressStyle::default_spinner()),
            );
            bar.set_message(label.to_string());
            bar.enable_steady_tick(Duration::from_millis(120));
            bar
        });
        let now = Instant::now();
        CURRENT.with_borrow_mut(|current| {
            *current = Some(Current {
                id,
                key: key.to_string(),
                label: label.to_string(),
                start: now,
                last_line: now,
                #[cfg(feature = "cli")]
                bar,
            })
        });
        StageProgress { id }
    }

    /// Ends the stage with a one-line summary (the spinner's last message, or the `done`
    /// line's `summary`).
    pub fn done(self, summary: &str) {
        CURRENT.with_borrow_mut(|current| self.finish(current, summary));
    }

    fn finish(&self, current: &mut Option<Current>, summary: &str) {
        let Some(c) = current.as_mut().filter(|c| c.id == self.id) else {
            return;
        };
        emit(Event {
            stage: c.key.clone(),
            level: level(),
            event: "done",
            iteration: None,
            seconds: c.start.elapsed().as_secs_f64(),
            energy: None,
        });
        if mode() == Mode::Lines {
            line(&format!(
                "progress stage={} level={} event=done seconds={:.2} summary={}",
                c.key,
                level(),
                c.start.elapsed().as_secs_f64(),
                quoted(summary)
            ));
        }
        #[cfg(feature = "cli")]
        if let Some(bar) = c.bar.take() {
            bar.finish_with_message(summary.to_string());
        }
        *current = None;
    }
}

impl Drop for StageProgress {
    fn drop(&mut self) {
        // try_with: a stage dropped while its thread ends finds no stage to clear.
        let _ = CURRENT.try_with(|current| {
            let mut current = current.borrow_mut();
            if current.as_ref().is_some_and(|c| c.id == self.id) {
                #[cfg(feature = "cli")]
                if let Some(bar) = current.as_mut().and_then(|c| c.bar.take()) {
                    bar.finish_and_clear();
                }
                *current = None;
            }
        });
    }
}

/// How often a `progress ... event=iter` line is printed without `--verbose`.
const ITERATION_LINE_EVERY: Duration = Duration::from_secs(1);

/// One iteration of the running stage's solver (from [`crate::solvers::EnergyLog`]): its
/// total energy and the energy of each term.
pub fn iteration(iter: u64, energy: f64, terms: &[(String, f64)]) {
    CURRENT.with_borrow_mut(|current| report_iteration(current, iter, energy, terms));
}

fn report_iteration(
    current: &mut Option<Current>,
    iter: u64,
    energy: f64,
    terms: &[(String, f64)],
) {
    let mode = mode();
    let Some(c) = current.as_mut() else {
        return;
    };
    let now = Instant::now();
    let seconds = (now - c.start).as_secs_f64();
    emit(Event {
        stage: c.key.clone(),
        level: level(),
        event: "iter",
        iteration: Some(iter),
        seconds,
        energy: Some(energy),
    });
    if mode == Mode::Off {
        return;
    }
    let record = || {
        let mut text = format!(
            "progress stage={} level={} event=iter iter={iter} seconds={seconds:.2} energy={energy:.6e}",
            c.key,
            level()
        );
        if verbose() {
            for (name, e) in terms {
                text.push_str(&format!(" term.{name}={e:.6e}"));
            }
        }
        text
    };
    match mode {
        Mode::Lines => {
            if verbose() || now - c.last_line >= ITERATION_LINE_EVERY {
                line(&record());
                c.last_line = now;
            }
        }
        Mode::Bars =>
        {
            #[cfg(feature = "cli")]
            if let Some(bar) = &c.bar {
                if verbose() {
                    bar.println(record());
                }
                bar.set_message(format!("{}: iteration {iter}, E = {energy:.4e}", c.label));
            }
        }
        Mode::Off => {}
    }
}

/// A line for the user (a warning, the layer being solved): on stderr with the `cli`
/// feature unless quiet, nowhere without it (warnings are also kept in the run record).
pub fn note(_line: &str) {
    #[cfg(feature = "cli")]
    if !quiet() {
        eprintln!("{_line}");
    }
}

/// Progress over a known number of items (`bendfield batch`: the drawings of a folder):
/// a bar on a terminal, one `progress stage=KEY level=0 event=iter iter=K total=N` line per
/// finished item otherwise (and start/done lines), nothing when quiet or off. The mode is
/// read when it starts, so silencing the stages meanwhile keeps it. Safe to advance from
/// several threads.
pub struct CountProgress {
    key: String,
    total: u64,
    finished: std::sync::atomic::AtomicU64,
    start: Instant,
    lines: bool,
    #[cfg(feature = "cli")]
    bar: ProgressBar,
}

impl CountProgress {
    pub fn start(key: &str, total: u64) -> Self {
        let mode = if quiet() { Mode::Off } else { mode() };
        let lines = mode == Mode::Lines;
        if lines {
            line(&format!(
                "progress stage={key} level=0 event=start seconds=0.00 total={total}"
            ));
        }
        #[cfg(feature = "cli")]
        let bar = if mode == Mode::Bars {
            let bar = ProgressBar::new(total);
            bar.set_style(
                ProgressStyle::with_template(
                    "{prefix} [{bar:30}] {pos}/{len} [{elapsed_precise}] {msg}",
                )
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> "),
            );
            bar.set_prefix(key.to_string());
            bar.enable_steady_tick(Duration::from_millis(250));
            bar
        } else {
            ProgressBar::hidden()
        };
        CountProgress {
            key: key.to_string(),
            total,
            finished: std::sync::atomic::AtomicU64::new(0),
            start: Instant::now(),
            lines,
            #[cfg(feature = "cli")]
            bar,
        }
    }

    /// One more item finished; `last` says which (beside the bar, or in the line).
    pub fn inc(&self, last: &str) {
        let k = self.finished.fetch_add(1, Ordering::Relaxed) + 1;
        if self.lines {
            line(&format!(
                "progress stage={} level=0 event=iter iter={k} total={} seconds={:.2} item={}",
                self.key,
                self.total,
                self.start.elapsed().as_secs_f64(),
                quoted(last)
            ));
        }
        #[cfg(feature = "cli")]
        {
            self.bar.set_message(last.to_string());
            self.bar.inc(1);
        }
    }

    pub fn done(self, summary: &str) {
        if self.lines {
            line(&format!(
                "progress stage={} level=0 event=done seconds={:.2} summary={}",
                self.key,
                self.start.elapsed().as_secs_f64(),
                quoted(summary)
            ));
        }
        #[cfg(feature = "cli")]
        self.bar.finish_with_message(summary.to_string());
    }
}

/// Whether progress and notes are silenced (`--quiet`), so a caller that silences them for
/// a while can restore the setting.
pub fn is_quiet() -> bool {
    quiet()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sink_receives_every_event_of_a_stage() {
        let seen = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
        let store = seen.clone();
        set_sink(Some(Box::new(move |e: &Event| {
            if e.stage == "sink_test_stage" {
                store.lock().unwrap().push((e.event, e.iteration));
            }
        })));
        let stage = StageProgress::stage("sink_test_stage", "a stage of the test");
        iteration(1, 2.0, &[]);
        iteration(2, 1.0, &[]);
        stage.done("ok");
        set_sink(None);
        let seen = seen.lock().unwrap().clone();
        assert_eq!(
            seen,
            vec![
                ("start", None),
                ("iter", Some(1)),
                ("iter", Some(2)),
                ("done", None)
            ]
        );
    }

    #[test]
    fn keys_and_quoting() {
        assert_eq!(key_of("height field (Fig. 22)"), "height_field");
        assert_eq!(key_of("some new stage (Eq. 9)"), "some_new_stage");
        assert_eq!(quoted("a \"b\"\nc"), "\"a \\\"b\\\" c\"");
        assert_eq!(Mode::parse("lines"), Ok(Mode::Lines));
        assert!(Mode::parse("loud")
            .unwrap_err()
            .contains("lines, bars or off"));
    }
}
