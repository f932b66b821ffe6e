//! The error type of the crate: every message says what is wrong and where.

use std::path::PathBuf;

/// Everything that can stop a report from being built.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// No directory under the runs directory holds both `config.toml` and `episodes.csv`, and it
    /// holds no previous report's `windows.csv` or `metrics_runs.csv` with a run.
    #[error(
        "no runs found under {dir}: no directory holds both config.toml and episodes.csv, and \
         there is no windows.csv or metrics_runs.csv of a previous report"
    )]
    NoRuns {
        /// The directory that was searched.
        dir: PathBuf,
    },
    /// A file or directory could not be read or written.
    #[error("{path}: {cause}")]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The underlying error (shown in the message, so not chained a second time).
        cause: std::io::Error,
    },
    /// A `config.toml` that does not parse or lacks a required key.
    #[error("{path}: {message}")]
    Config {
        /// The configuration file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A malformed `episodes.csv`.
    #[error("{path}, line {line}: {message}")]
    Csv {
        /// The CSV file.
        path: PathBuf,
        /// 1-based line number (1 is the header).
        line: u64,
        /// What is wrong.
        message: String,
    },
    /// A paper-results file that does not parse.
    #[error("{path}: {message}")]
    Paper {
        /// The paper-results file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A previous report's data that cannot give the report asked for.
    #[error("{path}: {message}")]
    Input {
        /// The data file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A figure that could not be drawn.
    #[error("{path}: could not draw the figure: {message}")]
    Plot {
        /// The figure file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// An output file that could not be written (its old contents, if any, are kept).
    #[error(transparent)]
    Write(#[from] durable::Error),
    /// One run whose data cannot be reported as it is.
    #[error("run {dir}: {message}")]
    Run {
        /// The run directory (as found, or as recorded in a previous report).
        dir: PathBuf,
        /// What is wrong, and what to do about it.
        message: String,
    },
    /// Two runs that cannot be pooled as seeds of one configuration.
    #[error("runs {first} and {second} {message}")]
    Pooling {
        /// The first run directory.
        first: PathBuf,
        /// The second run directory.
        second: PathBuf,
        /// What is wrong, and what to do about it.
        message: String,
    },
    /// A configuration whose across-seed statistics are not finite numbers.
    #[error("configuration {config}: {message}")]
    Aggregate {
        /// The configuration (experiment / scenario / agents / label).
        config: String,
        /// What is wrong, and what to do about it.
        message: String,
    },
}

impl ReportError {
    pub(crate) fn io(path: impl Into<PathBuf>, cause: std::io::Error) -> Self {
        Self::Io {
            path: path.into(),
            cause,
        }
    }
}
