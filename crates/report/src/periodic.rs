//! Tables of what a run logs every few episodes beside episodes.csv: the critics' value
//! estimates against Monte-Carlo returns (`value_every`, each run's `values.csv`; how it is
//! measured: `crates/pcmarl/src/run/values.rs`) and the periodic evaluations of the
//! deterministic policies (`eval_every`, `evaluations.csv`). Per configuration and measure: each
//! run's mean over its rows — over the whole run, and from the start episode on — of the mean
//! over the agents its algorithm trains ([`crate::runs::algorithm_team`]; evaluations have one
//! row per evaluation); then the across-seed mean with a 95% bootstrap interval, and the
//! difference from MADDPG of the same scenario and agents.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use crate::claims::format_estimate;
use crate::configs::{interval_seed, ConfigKey, BASELINE};
use crate::metrics::MetricsParams;
use crate::plots::{AgentLog, DIAGNOSTICS, EVALUATIONS, VALUES};
use crate::runs;
use crate::stats::{self, Estimate};
use crate::windows::RunWindows;

/// A table of one periodic log.
pub struct LogTable {
    /// The log.
    pub log: &'static AgentLog,
    /// The table's file stem (`<stem>.md`, `<stem>.csv`).
    pub stem: &'static str,
    /// The markdown page's heading and first paragraph.
    pub title: &'static str,
    /// What its rows are, after the title.
    pub intro: &'static str,
    /// The columns of the log the table gives, with what each is.
    pub measures: &'static [(&'static str, &'static str)],
}

/// The value measurements (`values.csv`).
pub const VALUE_TABLE: LogTable = LogTable {
    log: &VALUES,
    stem: "periodic_values",
    title: "Value estimates against Monte-Carlo returns",
    intro: "Runs trained with `value_every` (values.csv): at each measurement, from fixed start \
            states, each agent's critics at the states and actions of its training policy \
            against the discounted return `G` that followed (crates/pcmarl/src/run/values.rs). \
            A positive bias is over-estimation.",
    measures: &[
        ("bias", "mean Q_mean − G"),
        ("q0_bias", "mean Q_1 − G (one critic)"),
        ("abs_error", "mean |Q_mean − G|"),
        ("error_std", "std of Q_mean − G"),
        ("disagreement", "mean std_j Q_j"),
        ("return_mean", "mean G"),
    ],
};

/// The critic ensembles' diagnostics (`rounds.csv`).
pub const DIAGNOSTICS_TABLE: LogTable = LogTable {
    log: &DIAGNOSTICS,
    stem: "periodic_diagnostics",
    title: "The critic ensembles' diagnostics",
    intro: "Runs trained with `diagnostics` (rounds.csv): each agent's values of its last update \
            round at every `diagnostics_every` episodes, over the round's minibatch \
            (docs/algorithms.md, section 9).",
    measures: &[
        ("q_mean", "mean_b Q_mean"),
        ("disagreement", "mean_b std_j Q_j"),
        ("td_abs", "mean_b |y − Q_mean|"),
        ("y_std", "std_b y"),
        ("yj_spread", "mean_b std_j y_j"),
        ("smoothing_abs", "mean |e| of the smoothing noise"),
    ],
};

/// The periodic evaluations (`evaluations.csv`).
pub const EVAL_TABLE: LogTable = LogTable {
    log: &EVALUATIONS,
    stem: "periodic_evaluations",
    title: "Returns of the periodic evaluations",
    intro: "Runs trained with `eval_every` (evaluations.csv): each row the mean over \
            `eval_episodes` episodes of the deterministic policies `softmax(logits)` on seeded \
            episodes of their own, not the training returns of episodes.csv.",
    measures: &[
        ("return_all", "all-agent return"),
        ("return_adversaries", "adversaries' return"),
        ("return_good", "good agents' return"),
    ],
};

/// One configuration's mean of one measure of a log.
#[derive(Debug, Clone, PartialEq)]
pub struct ValueRow {
    /// The configuration.
    pub key: ConfigKey,
    /// The column of values.csv.
    pub measure: &'static str,
    /// Across-seed mean of the runs' means over all their measurements.
    pub whole: Estimate,
    /// Across-seed mean of the runs' means over their measurements from the start episode.
    pub after: Option<Estimate>,
    /// `after` minus MADDPG's, with its interval (`None` for MADDPG or without it).
    pub difference: Option<Estimate>,
}

/// Per run of `runs` with a values.csv: per measure, the mean over all measurements and over
/// those from `start_episode` on.
type PerRun = BTreeMap<(ConfigKey, &'static str), (Vec<f64>, Vec<f64>)>;

/// The rows of `table` for every configuration whose runs have its log (empty when none has).
pub fn rows(
    table: &LogTable,
    runs: &[RunWindows],
    params: &MetricsParams,
    resamples: usize,
) -> Vec<ValueRow> {
    let columns: Vec<&str> = table.measures.iter().map(|m| m.0).collect();
    let mut per_run: PerRun = BTreeMap::new();
    let mut runs: Vec<&RunWindows> = runs.iter().collect();
    runs.sort_by(|a, b| (a.config.seed, &a.dir).cmp(&(b.config.seed, &b.dir)));
    for r in runs {
        let team = runs::algorithm_team(&r.dir);
        let Some(curves) = runs::agent_means(&r.dir, table.log.file, &columns, team) else {
            continue;
        };
        let key = ConfigKey {
            experiment: r.config.experiment.clone(),
            scenario: r.config.scenario.clone(),
            agents: r.config.agents,
            label: r.config.label.clone(),
        };
        for (&(measure, _), curve) in table.measures.iter().zip(&curves) {
            let ys = |from: f64| -> Vec<f64> {
                curve
                    .iter()
                    .filter(|(x, _)| *x >= from)
                    .map(|p| p.1)
                    .collect()
            };
            if curve.is_empty() {
                continue;
            }
            let entry = per_run.entry((key.clone(), measure)).or_default();
            if let Some(m) = stats::mean(&ys(f64::NEG_INFINITY)) {
                entry.0.push(m);
            }
            if let Some(m) = stats::mean(&ys(params.start_episode as f64)) {
                entry.1.push(m);
            }
        }
    }
    let order = |m: &str| table.measures.iter().position(|x| x.0 == m);
    let mut cells: Vec<_> = per_run.iter().collect();
    cells.sort_by_key(|((key, measure), _)| (key.clone(), order(measure)));
    cells
        .into_iter()
        .filter_map(|((key, measure), (whole, after))| {
            let what = format!("{} {measure}", table.stem);
            let whole_est = stats::bootstrap_mean(whole, resamples, interval_seed(key, &what))?;
            let after_what = format!("{what} after");
            let after_est =
                stats::bootstrap_mean(after, resamples, interval_seed(key, &after_what));
            let difference = match key.label == BASELINE {
                true => None,
                false => {
                    per_run
                        .get(&(key.with_label(BASELINE), *measure))
                        .and_then(|(_, base)| {
                            stats::bootstrap_two(
                                after,
                                base,
                                |a, b| a - b,
                                resamples,
                                interval_seed(key, &format!("{what} difference")),
                            )
                        })
                }
            };
            Some(ValueRow {
                key: key.clone(),
                measure,
                whole: whole_est,
                after: after_est,
                difference,
            })
        })
        .collect()
}

/// The table's CSV: one row per configuration and measure.
pub fn render_csv(rows: &[ValueRow]) -> Result<String, csv::Error> {
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record([
        "experiment",
        "scenario",
        "agents",
        "label",
        "measure",
        "runs",
        "whole_run",
        "whole_run_lo",
        "whole_run_hi",
        "after_start",
        "after_start_lo",
        "after_start_hi",
        "difference_vs_maddpg",
        "difference_lo",
        "difference_hi",
    ])?;
    let opt = |v: Option<f64>| v.map(|x| x.to_string()).unwrap_or_default();
    for r in rows {
        let (a, d) = (r.after, r.difference);
        w.write_record([
            r.key.experiment.clone(),
            r.key.scenario.clone(),
            r.key.agents.map(|a| a.to_string()).unwrap_or_default(),
            r.key.label.clone(),
            r.measure.to_string(),
            r.whole.n.to_string(),
            r.whole.value.to_string(),
            r.whole.lo.to_string(),
            r.whole.hi.to_string(),
            opt(a.map(|e| e.value)),
            opt(a.map(|e| e.lo)),
            opt(a.map(|e| e.hi)),
            opt(d.map(|e| e.value)),
            opt(d.map(|e| e.lo)),
            opt(d.map(|e| e.hi)),
        ])?;
    }
    let bytes = w.into_inner().map_err(|e| e.into_error())?;
    Ok(String::from_utf8_lossy(&bytes).into_owned())
}

/// The table's markdown: the rows, with how they are computed.
pub fn render_markdown(table: &LogTable, rows: &[ValueRow], params: &MetricsParams) -> String {
    let start = params.start_episode;
    let mut md = String::new();
    let _ = writeln!(
        md,
        "# {}\n\n{} Per configuration: each run's mean over its rows (the whole run, and from \
         episode {start} on) of the mean over the agents its algorithm trains, then the \
         across-seed mean with a 95% percentile-bootstrap interval over seeds; the difference \
         from {BASELINE} of the same scenario and agents (from episode {start}), resampling both \
         configurations' seeds.\n",
        table.title, table.intro
    );
    let _ = writeln!(
        md,
        "| Experiment | Scenario | Agents | Algorithm | Measure | Whole run [95%] | From episode {start} [95%] | − {BASELINE} [95%] |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|");
    let what = |m: &str| table.measures.iter().find(|x| x.0 == m).map_or("", |x| x.1);
    let dash = || "—".to_string();
    for r in rows {
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | `{}` ({}) | {} | {} | {} |",
            r.key.experiment,
            r.key.scenario,
            r.key.agents.map(|a| a.to_string()).unwrap_or_default(),
            r.key.label.replace('|', "\\|"),
            r.measure,
            what(r.measure).replace('|', "\\|"),
            format_estimate(&r.whole, false),
            r.after
                .map(|e| format_estimate(&e, false))
                .unwrap_or_else(dash),
            r.difference
                .map(|e| format_estimate(&e, false))
                .unwrap_or_else(dash),
        );
    }
    md
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::runs::{EpisodeLog, Run, RunConfig};

    const PARAMS: MetricsParams = MetricsParams {
        window: 5,
        start_episode: 10,
    };

    /// A physical-deception run whose good agent `agent_1` has bias `early` before episode 10
    /// and `late` from it; the DDPG adversary's rows (bias 100) are not the algorithm's.
    fn run(root: &std::path::Path, label: &str, seed: i64, early: f64, late: f64) -> RunWindows {
        let dir = root.join(format!("{label}-{seed}"));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("config.toml"), "adversaries = \"ddpg\"\n").unwrap();
        let mut csv = String::from("episode,agent,team,samples,bias,q0_bias\n");
        for (ep, b) in [(4, early), (9, early), (14, late), (19, late)] {
            csv.push_str(&format!("{ep},agent_0,adversaries,50,100,100\n"));
            csv.push_str(&format!("{ep},agent_1,good,50,{b},{}\n", 2.0 * b));
        }
        std::fs::write(dir.join(VALUES.file), csv).unwrap();
        let r = Run {
            dir,
            config: RunConfig {
                experiment: "value_estimates".into(),
                label: label.into(),
                scenario: "simple_adversary".into(),
                agents: None,
                seed: Some(seed),
                episodes: None,
            },
            log: EpisodeLog {
                episode: (0..20).collect(),
                return_all: vec![0.0; 20],
                teams: Vec::new(),
                indicators: Vec::new(),
            },
        };
        RunWindows::from_run(&r, &PARAMS)
    }

    #[test]
    fn rows_average_the_algorithms_agents_over_measurements_then_seeds() {
        let root = std::env::temp_dir().join(format!("report-values-{}", std::process::id()));
        let runs = vec![
            run(&root, "MADDPG", 1, 4.0, 2.0),
            run(&root, "MADDPG", 2, 4.0, 4.0),
            run(&root, "MADDPG-3PC", 1, 1.0, 1.0),
            run(&root, "MADDPG-3PC", 2, 1.0, 0.0),
        ];
        let rows = rows(&VALUE_TABLE, &runs, &PARAMS, 1000);
        let get = |label: &str, measure: &str| {
            rows.iter()
                .find(|r| r.key.label == label && r.measure == measure)
                .unwrap()
                .clone()
        };
        let base = get("MADDPG", "bias");
        assert_eq!(base.whole.value, 3.5); // (3 + 4) / 2
        assert_eq!(base.after.unwrap().value, 3.0); // (2 + 4) / 2
        assert_eq!(base.difference, None);
        let pc = get("MADDPG-3PC", "bias");
        assert_eq!(pc.after.unwrap().value, 0.5);
        assert_eq!(pc.difference.unwrap().value, -2.5);
        assert_eq!(get("MADDPG-3PC", "q0_bias").whole.value, 1.5);
        assert!(
            rows.iter().all(|r| r.measure != "disagreement"),
            "a measure no run logs has no row"
        );
        let md = render_markdown(&VALUE_TABLE, &rows, &PARAMS);
        assert!(md.contains("| `bias` (mean Q_mean − G) | 3.50 ["), "{md}");
        assert_eq!(rows[0].measure, "bias", "in the table's order");
        assert!(render_csv(&rows).unwrap().contains(",bias,2,3.5,"));
        std::fs::remove_dir_all(&root).unwrap();
    }
}
