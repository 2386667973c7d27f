//! One error type for the library. Every message names the file or the stage at fault, so the
//! binary can print it on one line and exit non-zero instead of panicking.

use std::path::{Path, PathBuf};

/// Errors reported by bendfield. `Display` is a single line meant for the user.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A file could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// An input file exists but its content is unusable (corrupt PNG, wrong array shape...).
    #[error("{}: {msg}", path.display())]
    BadFile { path: PathBuf, msg: String },
    /// Inputs that are fine one by one but do not fit together, or a bad parameter.
    #[error("{0}")]
    Input(String),
    /// The run would not fit in memory; refused before any work starts.
    #[error("{0}")]
    TooLarge(String),
    /// A solver failed; names the stage and what went wrong.
    #[error("stage {stage}: {msg}")]
    Solver { stage: String, msg: String },
}

impl Error {
    pub fn io(path: impl AsRef<Path>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.as_ref().to_path_buf(),
            source,
        }
    }
    pub fn bad_file(path: impl AsRef<Path>, msg: impl Into<String>) -> Self {
        Error::BadFile {
            path: path.as_ref().to_path_buf(),
            msg: one_line(msg.into()),
        }
    }
    pub fn input(msg: impl Into<String>) -> Self {
        Error::Input(one_line(msg.into()))
    }
    pub fn solver(stage: impl Into<String>, msg: impl Into<String>) -> Self {
        Error::Solver {
            stage: stage.into(),
            msg: one_line(msg.into()),
        }
    }

    /// A solver error of a coarse-to-fine stage's level `level` of `top`: the message says
    /// which level failed ("coarse level 2 of 3: ..."); other errors pass unchanged.
    pub fn at_coarse_level(self, level: usize, top: usize) -> Self {
        match self {
            Error::Solver { stage, msg } => Error::Solver {
                stage,
                msg: format!("coarse level {level} of {top}: {msg}"),
            },
            e => e,
        }
    }

    /// A solver error raised inside stage `name` (a linear solver's, say): the message is
    /// prefixed with the inner stage ("stage bend2d: levenberg-marquardt: multigrid: ...")
    /// so the line names both the pipeline stage and the solver that failed; an error of
    /// `name` itself, and other errors, pass unchanged.
    pub fn in_stage(self, name: &str) -> Self {
        match self {
            Error::Solver { stage, msg } if stage != name => Error::Solver {
                stage: name.to_string(),
                msg: format!("{stage}: {msg}"),
            },
            e => e,
        }
    }
}

/// A message on one line: line breaks of wrapped library messages (a .npy parser's, say)
/// become single spaces.
fn one_line(msg: String) -> String {
    if !msg.contains(['\n', '\r']) {
        return msg;
    }
    msg.split(['\n', '\r'])
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect::<Vec<_>>()
        .join(" ")
}

pub type Result<T, E = Error> = std::result::Result<T, E>;
