//! Turns MADDPG-PC training-run directories into the paper's metrics, tables and figures.
//!
//! A run directory holds `config.toml` (keys `experiment`, `label`, `scenario`, `agents`,
//! `seed`, `episodes`) and `episodes.csv` (`episode`, `return_all`, per-agent and team returns,
//! task indicators). [`build`] finds every run under a directory, computes per-run metrics over
//! 100-episode windows of the all-agent summed return (docs/metrics.md), aggregates them per
//! configuration across seeds with percentile-bootstrap 95% intervals, and writes CSV, JSON,
//! Markdown tables and PNG/SVG figures.
//!
//! All STDs are population STDs. With the paper's numbers:
//!
//! ```no_run
//! use std::path::Path;
//! let options = report::Options {
//!     paper: Some(report::load_paper_results(Path::new("experiments/paper_results.toml"))?),
//!     ..report::Options::default()
//! };
//! let summary = report::build_with(Path::new("runs"), Path::new("report"), &options)?;
//! println!("{summary}");
//! # Ok::<(), report::ReportError>(())
//! ```

#![warn(missing_docs)]

pub mod claims;
pub mod configs;
mod error;
pub mod metrics;
mod output;
pub mod paper;
pub mod plots;
pub mod runs;
pub mod stats;
pub mod tables;

use std::fmt;
use std::fs;
use std::path::{Path, PathBuf};

pub use claims::{ClaimCheck, ClaimKind, Verdict};
pub use configs::{ConfigKey, ConfigMetrics, Metric, RunRecord};
pub use error::ReportError;
pub use metrics::{MetricsParams, Region, RunMetrics};
pub use paper::{load_paper_results, PaperResults};
pub use runs::{load_runs, Run};
pub use stats::Estimate;

/// How a report is computed.
#[derive(Debug, Clone, PartialEq)]
pub struct Options {
    /// Window size and start of the "after" region (defaults 100 and 40 000).
    pub params: MetricsParams,
    /// Bootstrap resamples per interval (default 10 000).
    pub resamples: usize,
    /// The paper's published numbers; `None` prints "n/a" in the paper columns.
    pub paper: Option<PaperResults>,
}

impl Default for Options {
    fn default() -> Self {
        Self {
            params: MetricsParams::default(),
            resamples: stats::DEFAULT_RESAMPLES,
            paper: None,
        }
    }
}

/// What [`build`] did.
#[derive(Debug, Clone, PartialEq)]
pub struct Summary {
    /// Runs read.
    pub runs: usize,
    /// Runs with fewer episodes than planned.
    pub unfinished_runs: usize,
    /// Configurations (experiment, scenario, agents, label) with at least one logged episode.
    pub configurations: usize,
    /// Every file written, in order.
    pub files: Vec<PathBuf>,
    /// Claim checks per verdict: supported, not supported, inconclusive.
    pub verdicts: [usize; 3],
}

impl fmt::Display for Summary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "{} runs ({} unfinished), {} configurations, {} files written",
            self.runs,
            self.unfinished_runs,
            self.configurations,
            self.files.len()
        )?;
        write!(
            f,
            "claims: {} supported, {} not supported, {} inconclusive",
            self.verdicts[0], self.verdicts[1], self.verdicts[2]
        )
    }
}

/// Builds the report of every run under `runs_dir` into `out_dir` with default [`Options`]
/// (no published numbers: the paper columns read "n/a").
pub fn build(runs_dir: &Path, out_dir: &Path) -> Result<Summary, ReportError> {
    build_with(runs_dir, out_dir, &Options::default())
}

/// Builds the report of every run under `runs_dir` into `out_dir` (created if missing).
pub fn build_with(
    runs_dir: &Path,
    out_dir: &Path,
    options: &Options,
) -> Result<Summary, ReportError> {
    let runs = runs::load_runs(runs_dir)?;
    fs::create_dir_all(out_dir).map_err(|e| ReportError::io(out_dir, e))?;
    let records = configs::run_records(&runs, &options.params);
    let configs = configs::aggregate(&records, options.resamples);
    let claims = claims::check_claims(&configs, options.resamples);

    let mut files = vec![
        output::write_runs_csv(&out_dir.join("metrics_runs.csv"), &records)?,
        output::write_configs_csv(&out_dir.join("metrics_configs.csv"), &configs)?,
        output::write_configs_json(
            &out_dir.join("metrics_configs.json"),
            &configs,
            &claims,
            &options.params,
            options.resamples,
        )?,
        output::write_claims_csv(&out_dir.join("claims.csv"), &claims)?,
    ];

    let input = tables::TableInput {
        configs: &configs,
        claims: &claims,
        paper: options.paper.as_ref(),
        params: &options.params,
        resamples: options.resamples,
    };
    for experiment in tables::experiments(&configs) {
        let stem = tables::file_stem(&experiment);
        let md = out_dir.join(format!("{stem}.md"));
        output::write_file(&md, tables::render_markdown(&experiment, &input).as_bytes())?;
        let csv_path = out_dir.join(format!("{stem}.csv"));
        let csv = tables::render_csv(&experiment, &input)
            .map_err(|e| ReportError::io(&csv_path, std::io::Error::other(e.to_string())))?;
        output::write_file(&csv_path, csv.as_bytes())?;
        files.extend([md, csv_path]);
    }
    files.extend(plots::write_figures(&runs, options.params.window, out_dir)?);

    let count = |v: Verdict| claims.iter().filter(|c| c.verdict == v).count();
    Ok(Summary {
        runs: runs.len(),
        unfinished_runs: runs.iter().filter(|r| !r.finished()).count(),
        configurations: configs.len(),
        files,
        verdicts: [
            count(Verdict::Supported),
            count(Verdict::NotSupported),
            count(Verdict::Inconclusive),
        ],
    })
}
