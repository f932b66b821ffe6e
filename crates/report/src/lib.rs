//! Turns MADDPG-PC training-run directories into the paper's metrics, tables and figures.
//!
//! A run directory holds `config.toml` (keys `experiment`, `label`, `scenario`, `agents`,
//! `seed`, `episodes`) and `episodes.csv` (`episode`, `return_all`, per-agent and team returns,
//! task indicators). [`build`] finds every run under a directory, reduces each to 100-episode
//! window means (kept in `windows.csv`), computes per-run metrics over the windows of the
//! all-agent summed return (docs/metrics.md), aggregates them per configuration across seeds
//! with percentile-bootstrap 95% intervals, adds the robust statistics of [`robust`] (IQM and
//! probability of improvement), and writes CSV, JSON, Markdown tables and PNG/SVG figures.
//!
//! The input may also be a previous report directory: with its `windows.csv` the report is
//! rebuilt in full (the same CSV, JSON and Markdown files, byte for byte, and the same figures);
//! with only its `metrics_runs.csv`, everything but the window file, the indicator table
//! ([`indicators`]) and the curve and indicator figures. Run directories beside a kept
//! `windows.csv` are joined to its runs (new seeds added to a committed report without its run
//! directories; a run in both is taken from its directory).
//!
//! Every output is written through [`durable`] (a temporary file, an fsync and a rename): a full
//! disk or a kill leaves the old file or the new one, never part of one. Input that cannot be
//! reported honestly is refused before anything is written, with a message naming the runs and
//! what to do: a run with more episodes than it plans, a gap in its episode numbers, window means
//! or metrics that overflow, two runs of one configuration with the same seed (a copied
//! directory) or with different budgets, and a `windows.csv` that is cut, does not hold the
//! windows its runs' episodes give, or disagrees with the `metrics_runs.csv` beside it.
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
mod files;
pub mod indicators;
pub mod metrics;
mod output;
pub mod paper;
pub mod periodic;
pub mod plots;
pub mod robust;
pub mod runs;
pub mod stats;
pub mod tables;
pub mod windows;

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
pub use windows::RunWindows;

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

/// What a report was built from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Input {
    /// Run directories (`config.toml` + `episodes.csv`).
    RunDirs,
    /// A previous report's `windows.csv`.
    Windows,
    /// A previous report's `metrics_runs.csv` (no curves, no indicator figures).
    RunMetrics,
    /// Run directories beside a previous report's `windows.csv`: new seeds added to kept ones.
    RunDirsAndWindows,
}

impl fmt::Display for Input {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Input::RunDirs => "run directories",
            Input::Windows => "windows.csv",
            Input::RunMetrics => "metrics_runs.csv (no curve or indicator figures)",
            Input::RunDirsAndWindows => "run directories and a kept windows.csv",
        })
    }
}

/// What [`build`] did.
#[derive(Debug, Clone, PartialEq)]
pub struct Summary {
    /// What the report was built from.
    pub input: Input,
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
            "{} runs ({} unfinished) from {}, {} configurations, {} files written",
            self.runs,
            self.unfinished_runs,
            self.input,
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
///
/// Without run directories under it, `runs_dir` may be a previous report directory: one holding
/// `windows.csv` (written with the same window and start episode), else one holding
/// `metrics_runs.csv`.
pub fn build_with(
    runs_dir: &Path,
    out_dir: &Path,
    options: &Options,
) -> Result<Summary, ReportError> {
    let (input, windows, records) = load_input(runs_dir, &options.params)?;
    let configs = configs::aggregate(&records, options.resamples);
    configs::check_aggregates(&configs)?;
    fs::create_dir_all(out_dir).map_err(|e| ReportError::io(out_dir, e))?;
    let claims = claims::check_claims(&configs, options.resamples);
    let robust = robust::robust_stats(&records, options.resamples);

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
    if let Some(windows) = &windows {
        files.push(windows::write_windows_csv(
            &out_dir.join(windows::WINDOWS_CSV),
            windows,
        )?);
    }

    let stats_md = out_dir.join("stats.md");
    files::write_file(
        &stats_md,
        robust::render_markdown(&robust, options.resamples, &options.params).as_bytes(),
    )?;
    let stats_csv = out_dir.join("stats.csv");
    let csv = robust::render_csv(&robust)
        .map_err(|e| ReportError::io(&stats_csv, std::io::Error::other(e.to_string())))?;
    files::write_file(&stats_csv, csv.as_bytes())?;
    files.extend([stats_md, stats_csv]);
    if let Some(windows) = &windows {
        let rows = indicators::indicator_rows(windows, options.resamples);
        let md = out_dir.join("indicators.md");
        files::write_file(
            &md,
            indicators::render_markdown(&rows, &options.params).as_bytes(),
        )?;
        let csv_path = out_dir.join("indicators.csv");
        let csv = indicators::render_csv(&rows)
            .map_err(|e| ReportError::io(&csv_path, std::io::Error::other(e.to_string())))?;
        files::write_file(&csv_path, csv.as_bytes())?;
        files.extend([md, csv_path]);
    }
    if let Some(windows) = &windows {
        for table in [
            &periodic::VALUE_TABLE,
            &periodic::DIAGNOSTICS_TABLE,
            &periodic::EVAL_TABLE,
        ] {
            let rows = periodic::rows(table, windows, &options.params, options.resamples);
            if rows.is_empty() {
                continue;
            }
            let md = out_dir.join(format!("{}.md", table.stem));
            files::write_file(
                &md,
                periodic::render_markdown(table, &rows, &options.params).as_bytes(),
            )?;
            let csv_path = out_dir.join(format!("{}.csv", table.stem));
            let csv = periodic::render_csv(&rows)
                .map_err(|e| ReportError::io(&csv_path, std::io::Error::other(e.to_string())))?;
            files::write_file(&csv_path, csv.as_bytes())?;
            files.extend([md, csv_path]);
        }
    }
    if let Some(windows) = &windows {
        files.extend(plots::write_figures(
            windows,
            options.params.window,
            out_dir,
        )?);
    }
    files.extend(plots::write_robust_figures(&robust, out_dir)?);

    let figures: Vec<String> = files
        .iter()
        .filter_map(|f| Some(f.file_name()?.to_string_lossy().into_owned()))
        .filter(|f| f.starts_with("fig_"))
        .collect();
    let input_tables = tables::TableInput {
        configs: &configs,
        claims: &claims,
        paper: options.paper.as_ref(),
        params: &options.params,
        resamples: options.resamples,
        figures: &figures,
    };
    for experiment in tables::experiments(&configs) {
        let stem = tables::file_stem(&experiment);
        let md = out_dir.join(format!("{stem}.md"));
        files::write_file(
            &md,
            tables::render_markdown(&experiment, &input_tables).as_bytes(),
        )?;
        let csv_path = out_dir.join(format!("{stem}.csv"));
        let csv = tables::render_csv(&experiment, &input_tables)
            .map_err(|e| ReportError::io(&csv_path, std::io::Error::other(e.to_string())))?;
        files::write_file(&csv_path, csv.as_bytes())?;
        files.extend([md, csv_path]);
    }
    let count = |v: Verdict| claims.iter().filter(|c| c.verdict == v).count();
    Ok(Summary {
        input,
        runs: records.len(),
        unfinished_runs: records.iter().filter(|r| !r.finished).count(),
        configurations: configs.len(),
        files,
        verdicts: [
            count(Verdict::Supported),
            count(Verdict::NotSupported),
            count(Verdict::Inconclusive),
        ],
    })
}

type Loaded = (Input, Option<Vec<RunWindows>>, Vec<RunRecord>);

/// Reads the input of a report: the run directories under `dir` (with the runs of a
/// `windows.csv` at its top, when there is one), else a previous report's `windows.csv` in
/// `dir`, else its `metrics_runs.csv`; and refuses runs that cannot be reported as they are
/// ([`configs::check_records`]).
fn load_input(dir: &Path, params: &MetricsParams) -> Result<Loaded, ReportError> {
    let dirs = runs::find_run_dirs(dir)?;
    let windows_csv = dir.join(windows::WINDOWS_CSV);
    let runs_csv = dir.join("metrics_runs.csv");
    let kept = if windows_csv.is_file() {
        Some(read_kept_windows(&windows_csv, &runs_csv, params)?)
    } else {
        None
    };
    let (input, windows, records, source) = if !dirs.is_empty() {
        let source = runs::Source::Dirs(dir);
        // One run's full log at a time: only its windows are kept.
        let mut windows: Vec<RunWindows> = Vec::with_capacity(dirs.len());
        for d in &dirs {
            let run = RunWindows::from_run(&runs::load_run(d)?, params);
            run.check_finite(&source)?;
            windows.push(run);
        }
        let mut input = Input::RunDirs;
        if let Some(kept) = kept {
            // A kept windows.csv beside run directories: its runs join them (new seeds added
            // to a committed report); a run in both is taken from its directory.
            input = Input::RunDirsAndWindows;
            let key = |w: &RunWindows| {
                let c = &w.config;
                (
                    c.experiment.clone(),
                    c.scenario.clone(),
                    c.agents,
                    c.label.clone(),
                    c.seed,
                )
            };
            let fresh: std::collections::BTreeSet<_> = windows.iter().map(key).collect();
            windows.extend(kept.into_iter().filter(|w| !fresh.contains(&key(w))));
            windows.sort_by(|a, b| key(a).cmp(&key(b)).then_with(|| a.dir.cmp(&b.dir)));
        }
        let records = configs::run_records(&windows);
        (input, Some(windows), records, source)
    } else if let Some(windows) = kept {
        let records = configs::run_records(&windows);
        let source = runs::Source::Report(&windows_csv);
        (Input::Windows, Some(windows), records, source)
    } else if runs_csv.is_file() {
        let records = output::read_runs_csv(&runs_csv)?;
        if let Some(r) = records.iter().find(|r| {
            matches!(r.metrics.map(|m| m.region), Some(Region::After { start }) if start != params.start_episode)
        }) {
            return Err(ReportError::Input {
                path: runs_csv,
                message: format!(
                    "run {} has metrics from another start episode than {}",
                    r.dir.display(),
                    params.start_episode
                ),
            });
        }
        let source = runs::Source::Report(&runs_csv);
        (Input::RunMetrics, None, records, source)
    } else {
        return Err(ReportError::NoRuns {
            dir: dir.to_path_buf(),
        });
    };
    if records.is_empty() {
        return Err(ReportError::NoRuns {
            dir: dir.to_path_buf(),
        });
    }
    configs::check_records(&records, &source)?;
    Ok((input, windows, records))
}

/// Reads a previous report's `windows.csv` (checked whole by [`windows::read_windows_csv`]),
/// refuses one cut for other parameters than `params`, and, when the report's
/// `metrics_runs.csv` is beside it, one that does not give the same runs: a report writes both
/// files, so a disagreement means one of them was cut or comes from another report (a
/// `windows.csv` cut after a run's last row is whole in itself).
fn read_kept_windows(
    windows_csv: &Path,
    runs_csv: &Path,
    params: &MetricsParams,
) -> Result<Vec<RunWindows>, ReportError> {
    let windows = windows::read_windows_csv(windows_csv)?;
    let refuse = |message: String| ReportError::Input {
        path: windows_csv.to_path_buf(),
        message,
    };
    if let Some(w) = windows
        .iter()
        .find(|w| w.window != params.window.max(1) || w.start_episode != params.start_episode)
    {
        return Err(refuse(format!(
            "run {} was cut into windows of {} episodes from episode {}; this report asks for \
             windows of {} from episode {}",
            w.dir.display(),
            w.window,
            w.start_episode,
            params.window,
            params.start_episode
        )));
    }
    let source = runs::Source::Report(windows_csv);
    for w in &windows {
        w.check_finite(&source)?;
    }
    if runs_csv.is_file() {
        let listed = output::read_runs_csv(runs_csv)?;
        if let Some(difference) = disagreement(&configs::run_records(&windows), &listed) {
            return Err(refuse(format!(
                "{difference}: the two files of one report disagree, so windows.csv is cut or \
                 one of them comes from another report; rebuild the report from the run \
                 directories"
            )));
        }
    }
    Ok(windows)
}

/// The first run on which the records derived from a `windows.csv` and those listed in the
/// `metrics_runs.csv` beside it disagree; `None` when they are the same.
fn disagreement(derived: &[RunRecord], listed: &[RunRecord]) -> Option<String> {
    let find = |list: &[RunRecord], dir: &Path| list.iter().find(|r| r.dir == dir).cloned();
    if let Some(r) = listed.iter().find(|r| find(derived, &r.dir).is_none()) {
        return Some(format!(
            "run {} of metrics_runs.csv is not in it",
            r.dir.display()
        ));
    }
    if let Some(r) = derived.iter().find(|r| find(listed, &r.dir).is_none()) {
        return Some(format!(
            "its run {} is not in metrics_runs.csv",
            r.dir.display()
        ));
    }
    let r = derived
        .iter()
        .find(|r| find(listed, &r.dir).as_ref() != Some(*r))?;
    Some(format!(
        "its run {} differs from that run's row in metrics_runs.csv",
        r.dir.display()
    ))
}
