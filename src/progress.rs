//! Progress display for stages that take more than a moment: with the `cli` feature an
//! indicatif spinner on stderr with the stage name and elapsed time (hidden when stderr
//! is not a terminal, so logs stay clean); without it, nothing. Library code reports
//! through here rather than printing.

#[cfg(feature = "cli")]
use indicatif::{ProgressBar, ProgressStyle};
#[cfg(feature = "cli")]
use std::time::Duration;

static QUIET: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Silences progress and notes (`--quiet`); errors are the caller's to print.
pub fn set_quiet(quiet: bool) {
    QUIET.store(quiet, std::sync::atomic::Ordering::Relaxed);
}

fn quiet() -> bool {
    QUIET.load(std::sync::atomic::Ordering::Relaxed)
}

/// A running stage; finish it with [`StageProgress::done`].
pub struct StageProgress {
    #[cfg(feature = "cli")]
    bar: ProgressBar,
}

impl StageProgress {
    pub fn start(_name: &str) -> Self {
        #[cfg(feature = "cli")]
        {
            if quiet() {
                return StageProgress {
                    bar: ProgressBar::hidden(),
                };
            }
            let bar = ProgressBar::new_spinner();
            bar.set_style(
                ProgressStyle::with_template("{spinner} {msg} [{elapsed_precise}]")
                    .unwrap_or_else(|_| ProgressStyle::default_spinner()),
            );
            bar.set_message(_name.to_string());
            bar.enable_steady_tick(Duration::from_millis(120));
            StageProgress { bar }
        }
        #[cfg(not(feature = "cli"))]
        StageProgress {}
    }

    pub fn done(self, _summary: &str) {
        #[cfg(feature = "cli")]
        self.bar.finish_with_message(_summary.to_string());
    }
}

/// A line for the user (a warning, the layer being solved): on stderr with the `cli`
/// feature, nowhere without it (warnings are also kept in the run record).
pub fn note(_line: &str) {
    #[cfg(feature = "cli")]
    if !quiet() {
        eprintln!("{_line}");
    }
}

/// A bar over a known number of items (`bendfield batch`: the drawings of a folder), shown
/// like the stage spinners (stderr, hidden when quiet or not a terminal). Safe to advance
/// from several threads.
pub struct CountProgress {
    #[cfg(feature = "cli")]
    bar: ProgressBar,
}

impl CountProgress {
    pub fn start(_name: &str, _total: u64) -> Self {
        #[cfg(feature = "cli")]
        {
            if quiet() {
                return CountProgress {
                    bar: ProgressBar::hidden(),
                };
            }
            let bar = ProgressBar::new(_total);
            bar.set_style(
                ProgressStyle::with_template(
                    "{prefix} [{bar:30}] {pos}/{len} [{elapsed_precise}] {msg}",
                )
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> "),
            );
            bar.set_prefix(_name.to_string());
            bar.enable_steady_tick(Duration::from_millis(250));
            CountProgress { bar }
        }
        #[cfg(not(feature = "cli"))]
        CountProgress {}
    }

    /// One more item finished; `_last` says which (shown beside the bar).
    pub fn inc(&self, _last: &str) {
        #[cfg(feature = "cli")]
        {
            self.bar.set_message(_last.to_string());
            self.bar.inc(1);
        }
    }

    pub fn done(self, _summary: &str) {
        #[cfg(feature = "cli")]
        self.bar.finish_with_message(_summary.to_string());
    }
}

/// Whether progress and notes are silenced (`--quiet`), so a caller that silences them for
/// a while can restore the setting.
pub fn is_quiet() -> bool {
    quiet()
}
