//! `summary.json`: what a finished run reached (means of its last 100 episodes, always read
//! from the whole `episodes.csv`, so a resumed run's summary equals an uninterrupted one's)
//! and where the time of the invocation that finished it went.

use std::path::Path;

use anyhow::{bail, Context};
use serde::{Deserialize, Serialize};

use crate::run::csv_log;

/// Episodes the final means cover.
pub const FINAL_WINDOW: usize = 100;

/// Where the time of a run went.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Timing {
    /// Wall-clock seconds of the invocation that finished the run (a resumed run counts only
    /// its own part).
    pub wall_s: f64,
    /// Seconds stepping and resetting the environment.
    pub env_s: f64,
    /// Seconds in the learner: acting, replay pushes and update rounds.
    pub learner_s: f64,
    /// Seconds writing the CSV, progress and checkpoints (and TensorBoard events and
    /// periodic evaluations, when on).
    pub logging_s: f64,
    /// Seconds in update rounds (part of `learner_s`).
    #[serde(default)]
    pub update_s: f64,
    /// Mean wall time of one update round in this invocation, milliseconds (0 when none ran):
    /// the figure to hold against `pcmarl bench update`.
    #[serde(default)]
    pub round_ms: f64,
    /// Median wall time of one of those rounds, milliseconds (0 when none ran).
    #[serde(default)]
    pub round_ms_median: f64,
    /// 95th percentile of the same, milliseconds: far above the median, rounds were slowed by
    /// something outside them (another process, a noisy machine).
    #[serde(default)]
    pub round_ms_p95: f64,
}

/// The `qs`-quantiles (each 0 ≤ q ≤ 1, nearest rank) of round times given in microseconds,
/// in milliseconds, from one sort; all 0 for no rounds.
pub fn round_quantiles_ms<const N: usize>(micros: &[u32], qs: [f64; N]) -> [f64; N] {
    if micros.is_empty() {
        return [0.0; N];
    }
    let mut sorted = micros.to_vec();
    sorted.sort_unstable();
    qs.map(|q| {
        let rank = (q.clamp(0.0, 1.0) * (sorted.len() - 1) as f64).round() as usize;
        f64::from(sorted[rank]) / 1e3
    })
}

/// The JSON summary written at the end of a run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Scenario.
    pub scenario: String,
    /// Flavour.
    pub flavour: String,
    /// Report label.
    pub label: String,
    /// Episodes finished.
    pub episodes: usize,
    /// Environment steps.
    pub env_steps: u64,
    /// Update rounds run (critic updates of agent 0).
    pub update_rounds: u64,
    /// Episodes trained per second by the invocation that finished the run; `null` in a summary
    /// rebuilt from the files (a kill came between the last checkpoint and the summary), whose
    /// timing is lost.
    pub episodes_per_sec: Option<f64>,
    /// Time split of that invocation (`null` where rebuilt).
    pub timing: Option<Timing>,
    /// Episodes the final means cover (the last 100, or all when fewer).
    #[serde(default)]
    pub final_window: usize,
    /// Mean all-agent summed return over the final window.
    pub final_return_all: f64,
    /// Per-agent mean return over the final window.
    pub final_return_per_agent: Vec<(String, f64)>,
    /// Per-team mean return (summed over the team's agents) over the final window.
    pub final_return_per_team: Vec<(String, f64)>,
}

/// The final-window means of an `episodes.csv`: (episodes, window, all-agent, per-agent,
/// per-team), per agent and team in the order of `agents`.
pub struct FinalMeans {
    /// Rows in the file.
    pub episodes: usize,
    /// Rows averaged.
    pub window: usize,
    /// Mean of `return_all`.
    pub all: f64,
    /// Mean of each `return_<agent>`.
    pub per_agent: Vec<(String, f64)>,
    /// Mean of each team column.
    pub per_team: Vec<(String, f64)>,
}

/// Reads the final-window means from `path` for these agents.
pub fn final_means(
    path: &Path,
    agents: &[String],
    adversary: &[bool],
) -> anyhow::Result<FinalMeans> {
    final_means_with(path, &csv_log::header(agents, adversary), agents, adversary)
}

/// [`final_means`] of a log with this header.
pub fn final_means_with(
    path: &Path,
    expected_header: &str,
    agents: &[String],
    adversary: &[bool],
) -> anyhow::Result<FinalMeans> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let mut lines = text.lines();
    let header = lines.next().unwrap_or_default();
    if header != expected_header {
        bail!(
            "{} has an unexpected header; it does not belong to this run",
            path.display()
        );
    }
    let rows: Vec<&str> = lines.filter(|l| !l.is_empty()).collect();
    let window = rows.len().min(FINAL_WINDOW);
    let n = agents.len();
    let teams = csv_log::team_returns(&vec![0.0; n], adversary).len();
    let mut sums = vec![0.0f64; 1 + n + teams];
    for (k, line) in rows[rows.len() - window..].iter().enumerate() {
        let fields: Vec<&str> = line.split(',').collect();
        for (j, s) in sums.iter_mut().enumerate() {
            let v: f64 = fields
                .get(1 + j)
                .and_then(|f| f.parse().ok())
                .with_context(|| {
                    format!(
                        "{} line {}: unreadable return",
                        path.display(),
                        rows.len() - window + k + 2
                    )
                })?;
            *s += v;
        }
    }
    let mean = |s: f64| s / window.max(1) as f64;
    let team_names: Vec<String> = csv_log::team_returns(&vec![0.0; n], adversary)
        .into_iter()
        .map(|(t, _)| t)
        .collect();
    Ok(FinalMeans {
        episodes: rows.len(),
        window,
        all: mean(sums[0]),
        per_agent: agents
            .iter()
            .cloned()
            .zip(sums[1..=n].iter().map(|&s| mean(s)))
            .collect(),
        per_team: team_names
            .into_iter()
            .zip(sums[1 + n..].iter().map(|&s| mean(s)))
            .collect(),
    })
}

/// Reads a summary written earlier.
pub fn read(path: &Path) -> anyhow::Result<Summary> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    serde_json::from_str(&text)
        .with_context(|| format!("{} is not a pcmarl summary", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn final_means_cover_the_last_hundred_rows_of_the_whole_file() {
        let dir = std::env::temp_dir().join(format!("pcmarl-summary-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("episodes.csv");
        let agents = ["a".to_string(), "b".to_string()];
        let adv = [true, false];
        let mut text = csv_log::header(&agents, &adv) + "\n";
        for ep in 0..150 {
            let (a, b) = (ep as f64, 2.0 * ep as f64);
            text.push_str(&format!("{ep},{},{a},{b},{a},{b},0,0,0,0\n", a + b));
        }
        std::fs::write(&p, text).unwrap();
        let m = final_means(&p, &agents, &adv).unwrap();
        assert_eq!((m.episodes, m.window), (150, 100));
        // Episodes 50..150: mean of a is 99.5.
        assert_eq!(m.per_agent[0].1, 99.5);
        assert_eq!(m.per_agent[1].1, 199.0);
        assert_eq!(m.all, 298.5);
        assert_eq!(
            m.per_team,
            vec![("adversaries".into(), 99.5), ("good".into(), 199.0)]
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn round_quantiles_take_the_nearest_rank_of_the_sorted_times() {
        assert_eq!(round_quantiles_ms(&[], [0.5]), [0.0]);
        let micros = [5000, 1000, 3000, 2000, 4000];
        assert_eq!(
            round_quantiles_ms(&micros, [0.5, 0.0, 1.0]),
            [3.0, 1.0, 5.0]
        );
        let many: Vec<u32> = (1..=100).rev().collect();
        assert_eq!(round_quantiles_ms(&many, [0.95]), [0.095]);
    }
}
