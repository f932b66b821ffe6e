//! Per-run window means: the compact data every metric, table and figure of a report is drawn
//! from, and `windows.csv`, the file that keeps them.
//!
//! A run's episode log is reduced to means over consecutive windows of `window` episodes, in two
//! sets: the windows from the first logged episode (`all`: the STD over all episodes and the
//! curves) and the windows from the first row of the "after" region (`after`: max, mean and STD;
//! see [`crate::metrics::region`]). When the after windows are the tail of the all windows (the
//! usual case: the region starts on a window boundary) they are stored once. A report built from
//! `windows.csv` is the same as one built from the run directories, byte for byte in its CSV,
//! JSON and Markdown files, provided it is built with the same window and start episode.
//!
//! The one thing the windows do not keep is the per-episode values: an indicator counts as
//! present in a figure when some window mean of it is finite and non-zero.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use crate::error::ReportError;
use crate::metrics::{self, MetricsParams, Region, RunMetrics};
use crate::runs::{is_team_column, EpisodeLog, Indicator, Run, RunConfig, Source};
use crate::stats;

/// The file name of the window means in a report directory.
pub const WINDOWS_CSV: &str = "windows.csv";

/// The mean of one window of episodes.
#[derive(Debug, Clone, PartialEq)]
pub struct Window {
    /// 0-based number of the window's first episode.
    pub first_episode: u64,
    /// 0-based number of its last episode.
    pub last_episode: u64,
    /// Episodes in the window (fewer than the window size only for a run too short for one).
    pub episodes: usize,
    /// Mean all-agent summed return.
    pub return_all: f64,
    /// Mean team returns, in the order of [`RunWindows::teams`].
    pub teams: Vec<f64>,
    /// Mean indicators, in the order of [`RunWindows::indicators`].
    pub indicators: Vec<f64>,
}

/// One run reduced to window means.
#[derive(Debug, Clone, PartialEq)]
pub struct RunWindows {
    /// The run directory (as found, or as recorded in `windows.csv`).
    pub dir: PathBuf,
    /// The configuration keys the report uses.
    pub config: RunConfig,
    /// Episodes logged.
    pub episodes_done: usize,
    /// Episodes per window.
    pub window: usize,
    /// First 0-based episode of the "after" region the `after` windows were cut for.
    pub start_episode: u64,
    /// Team-return columns (`return_good`, `return_adversary`, …) present in the log.
    pub teams: Vec<String>,
    /// Indicator columns present in the log.
    pub indicators: Vec<Indicator>,
    /// Windows from the first logged episode.
    pub all: Vec<Window>,
    /// Windows from the first row of the "after" region.
    pub after: Vec<Window>,
}

/// Windows of `len` rows from row `from`: complete windows, or one short window when there is
/// no complete one (the rule of [`metrics::window_means`]).
fn spans(from: usize, len: usize, window: usize) -> Vec<(usize, usize)> {
    let window = window.max(1);
    let n = len - from;
    if n == 0 {
        return Vec::new();
    }
    if n < window {
        return vec![(from, len)];
    }
    (0..n / window)
        .map(|i| (from + i * window, from + (i + 1) * window))
        .collect()
}

fn cut(log: &EpisodeLog, from: usize, window: usize) -> Vec<Window> {
    let mean = |v: &[f64], (a, b): (usize, usize)| stats::mean(&v[a..b]).unwrap_or(f64::NAN);
    spans(from, log.len(), window)
        .into_iter()
        .map(|span| Window {
            first_episode: log.episode[span.0],
            last_episode: log.episode[span.1 - 1],
            episodes: span.1 - span.0,
            return_all: mean(&log.return_all, span),
            teams: log.teams.iter().map(|(_, v)| mean(v, span)).collect(),
            indicators: log.indicators.iter().map(|(_, v)| mean(v, span)).collect(),
        })
        .collect()
}

impl RunWindows {
    /// Reduces a run to its window means.
    pub fn from_run(run: &Run, params: &MetricsParams) -> RunWindows {
        let log = &run.log;
        let after = match metrics::region(log, params.start_episode) {
            Some((first, _)) => cut(log, first, params.window),
            None => Vec::new(),
        };
        RunWindows {
            dir: run.dir.clone(),
            config: run.config.clone(),
            episodes_done: log.len(),
            window: params.window.max(1),
            start_episode: params.start_episode,
            // A run without episodes records no columns (windows.csv has no row to show them).
            teams: if log.is_empty() {
                Vec::new()
            } else {
                log.teams.iter().map(|(n, _)| n.clone()).collect()
            },
            indicators: if log.is_empty() {
                Vec::new()
            } else {
                log.indicators.iter().map(|(i, _)| *i).collect()
            },
            all: cut(log, 0, params.window),
            after,
        }
    }

    /// Whether the run logged all its planned episodes (true when the plan is unknown).
    pub fn finished(&self) -> bool {
        self.config
            .episodes
            .is_none_or(|planned| self.episodes_done as i64 >= planned)
    }

    /// The region the `after` windows cover; `None` for a run without episodes.
    pub fn region(&self) -> Option<Region> {
        let first = self.after.first()?.first_episode;
        Some(if first >= self.start_episode {
            Region::After {
                start: self.start_episode,
            }
        } else {
            Region::LastThird {
                start: first,
                of: self.episodes_done,
            }
        })
    }

    /// The run's metrics (the same numbers as [`metrics::run_metrics`] on its log).
    pub fn metrics(&self) -> Option<RunMetrics> {
        let after: Vec<f64> = self.after.iter().map(|w| w.return_all).collect();
        let all: Vec<f64> = self.all.iter().map(|w| w.return_all).collect();
        Some(RunMetrics {
            region: self.region()?,
            windows: after.len(),
            max: stats::max(&after)?,
            mean: stats::mean(&after)?,
            std: stats::population_std(&after)?,
            std_all: stats::population_std(&all)?,
        })
    }

    /// Points `(episodes done at the window's end, value)` of the complete `all` windows
    /// (the curves of [`metrics::window_curve`]).
    pub fn curve(&self, value: impl Fn(&Window) -> Option<f64>) -> Vec<(f64, f64)> {
        self.all
            .iter()
            .filter(|w| w.episodes == self.window)
            .filter_map(|w| Some((w.last_episode as f64 + 1.0, value(w)?)))
            .collect()
    }

    /// The position of an indicator in [`Window::indicators`], if the log had it.
    pub fn indicator_index(&self, which: Indicator) -> Option<usize> {
        self.indicators.iter().position(|&i| i == which)
    }

    /// Refuses a run with a window mean that is not a finite number: every logged value is
    /// finite, but values near ±1.8e308 overflow when a window adds them up.
    pub(crate) fn check_finite(&self, source: &Source) -> Result<(), ReportError> {
        for w in self.all.iter().chain(&self.after) {
            let columns = std::iter::once(("return_all", w.return_all))
                .chain(
                    self.teams
                        .iter()
                        .map(String::as_str)
                        .zip(w.teams.iter().copied()),
                )
                .chain(
                    self.indicators
                        .iter()
                        .map(|i| i.column())
                        .zip(w.indicators.iter().copied()),
                );
            for (column, value) in columns {
                if !value.is_finite() {
                    return Err(ReportError::Run {
                        dir: self.dir.clone(),
                        message: format!(
                            "the mean of column `{column}` over episodes {}..={} is {value}, not \
                             a finite number: its values are too large to add up (a diverged \
                             run); {}",
                            w.first_episode,
                            w.last_episode,
                            source.remedy_one()
                        ),
                    });
                }
            }
        }
        Ok(())
    }

    /// Whether the windows are exactly those its `episodes_done` episodes (numbered from 0),
    /// `window` and `start_episode` give; else what differs.
    fn check_windows(&self) -> Result<(), String> {
        let n = self.episodes_done;
        let after_from = if n == 0 {
            0
        } else if self.start_episode < n as u64 {
            self.start_episode as usize
        } else {
            metrics::last_third_start(n)
        };
        for (set, windows, from) in [("all", &self.all, 0), ("after", &self.after, after_from)] {
            let want: Vec<(u64, u64, usize)> = spans(from, n, self.window)
                .into_iter()
                .map(|(a, b)| (a as u64, b as u64 - 1, b - a))
                .collect();
            let have: Vec<(u64, u64, usize)> = windows
                .iter()
                .map(|w| (w.first_episode, w.last_episode, w.episodes))
                .collect();
            if want != have {
                let last = |v: &[(u64, u64, usize)]| {
                    v.last().map_or("none".to_string(), |w| {
                        format!("the last ending at episode {}", w.1)
                    })
                };
                return Err(format!(
                    "run {} has {} `{set}` windows ({}), but its {n} episodes in windows of {} \
                     make {} ({})",
                    self.dir.display(),
                    have.len(),
                    last(&have),
                    self.window,
                    want.len(),
                    last(&want),
                ));
            }
        }
        Ok(())
    }

    /// The offset of `after` in `all` when `after` is its tail.
    fn after_offset(&self) -> Option<usize> {
        let k = self.all.len().checked_sub(self.after.len())?;
        (self.all[k..] == self.after[..]).then_some(k)
    }
}

fn opt<T: ToString>(v: Option<T>) -> String {
    v.map(|x| x.to_string()).unwrap_or_default()
}

/// Writes `windows.csv`: one row per window of each run (`set` = `all`, `after` or `both`),
/// and a row with `set` = `none` for a run without episodes.
pub fn write_windows_csv(path: &Path, runs: &[RunWindows]) -> Result<PathBuf, ReportError> {
    let teams: BTreeSet<&str> = runs
        .iter()
        .flat_map(|r| r.teams.iter().map(String::as_str))
        .collect();
    let mut header: Vec<String> = [
        "experiment",
        "scenario",
        "agents",
        "label",
        "seed",
        "episodes_planned",
        "episodes_done",
        "dir",
        "window",
        "start_episode",
        "set",
        "index",
        "first_episode",
        "last_episode",
        "episodes",
        "return_all",
    ]
    .map(String::from)
    .to_vec();
    header.extend(teams.iter().map(|t| t.to_string()));
    header.extend(Indicator::ALL.iter().map(|i| i.column().to_string()));
    let fail = |e: csv::Error| ReportError::io(path, std::io::Error::other(e.to_string()));
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(&header).map_err(fail)?;
    for run in runs {
        let c = &run.config;
        let head = || {
            vec![
                c.experiment.clone(),
                c.scenario.clone(),
                opt(c.agents),
                c.label.clone(),
                opt(c.seed),
                opt(c.episodes),
                run.episodes_done.to_string(),
                run.dir.display().to_string(),
                run.window.to_string(),
                run.start_episode.to_string(),
            ]
        };
        let row = |set: &str, index: usize, win: &Window| {
            let mut row = head();
            row.extend([
                set.to_string(),
                index.to_string(),
                win.first_episode.to_string(),
                win.last_episode.to_string(),
                win.episodes.to_string(),
                win.return_all.to_string(),
            ]);
            for t in &teams {
                let i = run.teams.iter().position(|n| n == t);
                row.push(opt(i.map(|i| win.teams[i])));
            }
            for &ind in &Indicator::ALL {
                row.push(opt(run.indicator_index(ind).map(|i| win.indicators[i])));
            }
            row
        };
        if run.all.is_empty() && run.after.is_empty() {
            let mut r = head();
            r.push("none".to_string());
            r.resize(header.len(), String::new());
            w.write_record(&r).map_err(fail)?;
            continue;
        }
        let offset = run.after_offset();
        for (i, win) in run.all.iter().enumerate() {
            let set = if offset.is_some_and(|k| i >= k) {
                "both"
            } else {
                "all"
            };
            w.write_record(row(set, i, win)).map_err(fail)?;
        }
        if offset.is_none() {
            for (i, win) in run.after.iter().enumerate() {
                w.write_record(row("after", i, win)).map_err(fail)?;
            }
        }
    }
    let bytes = w
        .into_inner()
        .map_err(|e| ReportError::io(path, e.into_error()))?;
    crate::files::write_file(path, &bytes)?;
    Ok(path.to_path_buf())
}

/// Reads a `windows.csv` written by [`write_windows_csv`]; runs in file order.
pub fn read_windows_csv(path: &Path) -> Result<Vec<RunWindows>, ReportError> {
    let text = crate::files::read_whole_csv(path)?;
    parse_windows(&text).map_err(|(line, message)| ReportError::Csv {
        path: path.to_path_buf(),
        line,
        message,
    })
}

fn parse_windows(text: &str) -> Result<Vec<RunWindows>, (u64, String)> {
    let mut reader = csv::Reader::from_reader(text.as_bytes());
    let headers = reader.headers().map_err(|e| (1, e.to_string()))?.clone();
    let col = |name: &str| {
        headers
            .iter()
            .position(|h| h == name)
            .ok_or((1, format!("no `{name}` column")))
    };
    let fixed = [
        "experiment",
        "scenario",
        "agents",
        "label",
        "seed",
        "episodes_planned",
        "episodes_done",
        "dir",
        "window",
        "start_episode",
        "set",
        "index",
        "first_episode",
        "last_episode",
        "episodes",
        "return_all",
    ];
    let cols: Vec<usize> = fixed.iter().map(|n| col(n)).collect::<Result<_, _>>()?;
    let team_cols: Vec<(String, usize)> = headers
        .iter()
        .enumerate()
        .filter(|(_, h)| is_team_column(h))
        .map(|(i, h)| (h.to_string(), i))
        .collect();
    let indicator_cols: Vec<(Indicator, usize)> = Indicator::ALL
        .iter()
        .filter_map(|&i| headers.iter().position(|h| h == i.column()).map(|c| (i, c)))
        .collect();

    let mut runs: Vec<RunWindows> = Vec::new();
    // The line of each run's first row.
    let mut first_lines: Vec<u64> = Vec::new();
    for record in reader.records() {
        let record = record.map_err(|e| (e.position().map_or(0, |p| p.line()), e.to_string()))?;
        let line = record.position().map_or(0, |p| p.line());
        let field = |i: usize| record.get(cols[i]).unwrap_or("");
        let bad =
            |name: &str, text: &str| (line, format!("column `{name}`: `{text}` is not valid"));
        let int = |i: usize| -> Result<Option<i64>, (u64, String)> {
            let t = field(i);
            if t.is_empty() {
                Ok(None)
            } else {
                t.parse().map(Some).map_err(|_| bad(fixed[i], t))
            }
        };
        let uint = |i: usize| -> Result<u64, (u64, String)> {
            field(i).parse().map_err(|_| bad(fixed[i], field(i)))
        };
        let number = |name: &str, t: &str| -> Result<Option<f64>, (u64, String)> {
            if t.is_empty() {
                Ok(None)
            } else {
                t.parse().map(Some).map_err(|_| bad(name, t))
            }
        };
        let dir = PathBuf::from(field(7));
        let new_run = runs.last().is_none_or(|r| r.dir != dir);
        if new_run {
            if let Some(i) = runs.iter().position(|r| r.dir == dir) {
                return Err((
                    line,
                    format!(
                        "run {} appears again (its rows began at line {}): a report writes each \
                         run's rows together, so the file was edited or joined from two; \
                         rebuild the report from the run directories",
                        dir.display(),
                        first_lines[i]
                    ),
                ));
            }
            first_lines.push(line);
            let config = RunConfig {
                experiment: field(0).to_string(),
                scenario: field(1).to_string(),
                agents: int(2)?,
                label: field(3).to_string(),
                seed: int(4)?,
                episodes: int(5)?,
            };
            let present = |c: usize| record.get(c).is_some_and(|t| !t.is_empty());
            runs.push(RunWindows {
                dir: dir.clone(),
                config,
                episodes_done: uint(6)? as usize,
                window: uint(8)? as usize,
                start_episode: uint(9)?,
                teams: team_cols
                    .iter()
                    .filter(|(_, c)| present(*c))
                    .map(|(n, _)| n.clone())
                    .collect(),
                indicators: indicator_cols
                    .iter()
                    .filter(|(_, c)| present(*c))
                    .map(|(i, _)| *i)
                    .collect(),
                all: Vec::new(),
                after: Vec::new(),
            });
        }
        let run = runs.last_mut().expect("a run was pushed");
        let set = field(10);
        if set == "none" {
            continue;
        }
        let mut teams = Vec::new();
        for name in &run.teams {
            let (_, c) = team_cols.iter().find(|(n, _)| n == name).expect("known");
            let t = record.get(*c).unwrap_or("");
            teams.push(number(name, t)?.ok_or_else(|| bad(name, t))?);
        }
        let mut indicators = Vec::new();
        for ind in &run.indicators {
            let (_, c) = indicator_cols
                .iter()
                .find(|(i, _)| i == ind)
                .expect("known");
            let t = record.get(*c).unwrap_or("");
            indicators.push(number(ind.column(), t)?.ok_or_else(|| bad(ind.column(), t))?);
        }
        let win = Window {
            first_episode: uint(12)?,
            last_episode: uint(13)?,
            episodes: uint(14)? as usize,
            return_all: number("return_all", field(15))?.ok_or_else(|| bad("return_all", ""))?,
            teams,
            indicators,
        };
        match set {
            "all" => run.all.push(win),
            "after" => run.after.push(win),
            "both" => {
                run.all.push(win.clone());
                run.after.push(win);
            }
            other => return Err(bad("set", other)),
        }
    }
    for (run, line) in runs.iter().zip(first_lines) {
        run.check_windows().map_err(|m| {
            (
                line,
                format!(
                    "{m}: the file is cut or was edited; rebuild the report from the run \
                     directories"
                ),
            )
        })?;
    }
    Ok(runs)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::fs;

    fn run(n: usize) -> Run {
        run_of(n, 1, 10)
    }

    /// A run of `n` episodes of `planned`, with seed `seed` in `runs/x<seed>`.
    fn run_of(n: usize, seed: i64, planned: i64) -> Run {
        Run {
            dir: PathBuf::from(format!("runs/x{seed}")),
            config: RunConfig {
                experiment: "table3".into(),
                label: "MADDPG".into(),
                scenario: "simple_tag".into(),
                agents: None,
                seed: Some(seed),
                episodes: Some(planned),
            },
            log: EpisodeLog {
                episode: (0..n as u64).collect(),
                return_all: (0..n).map(|e| e as f64 * 1.5).collect(),
                teams: vec![("return_good".into(), (0..n).map(|e| e as f64).collect())],
                indicators: vec![(Indicator::Captures, vec![0.0; n])],
            },
        }
    }

    #[test]
    fn windows_give_the_metrics_of_the_log() {
        for (n, start) in [(10, 4), (10, 5), (9, 100), (1, 100), (3, 0)] {
            let r = run(n);
            let params = MetricsParams {
                window: 2,
                start_episode: start,
            };
            let w = RunWindows::from_run(&r, &params);
            assert_eq!(
                w.metrics(),
                metrics::run_metrics(&r.log, &params),
                "{n} {start}"
            );
            assert_eq!(
                w.curve(|w| Some(w.return_all)),
                metrics::window_curve(&r.log.episode, &r.log.return_all, 2)
            );
            let path = std::env::temp_dir().join(format!("windows-test-{n}-{start}.csv"));
            write_windows_csv(&path, std::slice::from_ref(&w)).unwrap();
            let back = read_windows_csv(&path).unwrap();
            assert_eq!(back, vec![w], "{n} {start}");
            let _ = fs::remove_file(path);
        }
    }

    #[test]
    fn aligned_after_windows_are_stored_once() {
        let w = RunWindows::from_run(
            &run(10),
            &MetricsParams {
                window: 2,
                start_episode: 4,
            },
        );
        assert_eq!(w.after_offset(), Some(2));
        let unaligned = RunWindows::from_run(
            &run(10),
            &MetricsParams {
                window: 2,
                start_episode: 5,
            },
        );
        assert_eq!(unaligned.after_offset(), None);
        assert_eq!(unaligned.after[0].first_episode, 5);
    }

    #[test]
    fn a_run_without_episodes_survives_the_file() {
        let w = RunWindows::from_run(&run(0), &MetricsParams::default());
        assert!(w.metrics().is_none());
        let path = std::env::temp_dir().join("windows-test-empty.csv");
        write_windows_csv(&path, std::slice::from_ref(&w)).unwrap();
        assert_eq!(read_windows_csv(&path).unwrap(), vec![w]);
        let _ = fs::remove_file(path);
    }

    #[test]
    fn windows_that_do_not_match_the_episodes_are_refused() {
        let params = MetricsParams {
            window: 2,
            start_episode: 4,
        };
        let w = RunWindows::from_run(&run(10), &params);
        assert_eq!(w.check_windows(), Ok(()));
        let mut fewer = w.clone();
        fewer.episodes_done = 8;
        let e = fewer.check_windows().unwrap_err();
        assert!(
            e.contains(
                "has 5 `all` windows (the last ending at episode 9), but its 8 episodes in \
                 windows of 2 make 4 (the last ending at episode 7)"
            ),
            "{e}"
        );
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(128))]

        /// Any prefix of a report's windows.csv is refused, or is the whole file. Without the
        /// report's metrics_runs.csv beside it, a cut right after a run's last row leaves whole
        /// runs and is read as those runs (nothing in the file says more were there).
        #[test]
        fn a_cut_windows_csv_is_refused_unless_whole(
            lengths in proptest::collection::vec(0usize..40, 1..5),
            cut in proptest::prelude::any::<proptest::sample::Index>(),
            at_line_end in proptest::prelude::any::<bool>(),
            with_runs_csv in proptest::prelude::any::<bool>(),
        ) {
            let params = MetricsParams { window: 4, start_episode: 20 };
            let full: Vec<RunWindows> = lengths
                .iter()
                .enumerate()
                .map(|(seed, &n)| RunWindows::from_run(&run_of(n, seed as i64, 40), &params))
                .collect();
            let dir = std::env::temp_dir().join(format!("windows-cut-{}", std::process::id()));
            fs::create_dir_all(&dir).unwrap();
            let (windows_csv, runs_csv) = (dir.join(WINDOWS_CSV), dir.join("metrics_runs.csv"));
            write_windows_csv(&windows_csv, &full).unwrap();
            let _ = fs::remove_file(&runs_csv);
            if with_runs_csv {
                let records = crate::configs::run_records(&full);
                crate::output::write_runs_csv(&runs_csv, &records).unwrap();
            }
            let text = fs::read(&windows_csv).unwrap();
            // Half the cuts right after a newline: whole rows, the hard case.
            let line_ends: Vec<usize> =
                (1..=text.len()).filter(|&i| text[i - 1] == b'\n').collect();
            let at = if at_line_end {
                *cut.get(&line_ends)
            } else {
                cut.index(text.len() + 1)
            };
            fs::write(&windows_csv, &text[..at]).unwrap();
            let read = crate::load_input(&dir, &params).map(|(_, windows, _)| windows.unwrap());
            if at == text.len() {
                proptest::prop_assert_eq!(read.unwrap(), full);
            } else if with_runs_csv {
                proptest::prop_assert!(read.is_err(), "a cut at {} of {}", at, text.len());
            } else if let Ok(runs) = read {
                proptest::prop_assert!(runs.len() < full.len());
                proptest::prop_assert_eq!(&runs[..], &full[..runs.len()]);
            }
            fs::remove_dir_all(&dir).unwrap();
        }
    }
}
