//! Progress display for stages that take more than a moment: an indicatif spinner on
//! stderr with the stage name and elapsed time. Hidden when stderr is not a terminal (CI,
//! pipes), so logs stay clean.

use indicatif::{ProgressBar, ProgressStyle};
use std::time::Duration;

/// A running stage; finish it with [`StageProgress::done`].
pub struct StageProgress {
    bar: ProgressBar,
}

impl StageProgress {
    pub fn start(name: &str) -> Self {
        let bar = ProgressBar::new_spinner();
        bar.set_style(
            ProgressStyle::with_template("{spinner} {msg} [{elapsed_precise}]")
                .unwrap_or_else(|_| ProgressStyle::default_spinner()),
        );
        bar.set_message(name.to_string());
        bar.enable_steady_tick(Duration::from_millis(120));
        StageProgress { bar }
    }

    pub fn done(self, summary: &str) {
        self.bar.finish_with_message(summary.to_string());
    }
}
