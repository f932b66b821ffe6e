//! Robust across-seed statistics after Agarwal et al., "Deep Reinforcement Learning at the Edge
//! of the Statistical Precipice" (NeurIPS 2021, the `rliable` methodology): the interquartile
//! mean (IQM) of the runs' scores and the probability of improvement P(X > Y), each with a
//! stratified percentile-bootstrap 95% interval.
//!
//! A run's score is its mean return over the "after" region (the `mean` of `metrics_runs.csv`:
//! the mean of its 100-episode window means after episode 40,000). Every estimate here is for one
//! configuration (IQM) or one pair of configurations of the same scenario and agent count
//! (P(improvement)), so each stratum is one task and the stratified bootstrap resamples the runs
//! of each configuration with replacement, independently.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use serde::Serialize;

use crate::claims::format_estimate;
use crate::configs::{interval_seed, ConfigKey, RunRecord, BASELINE};
use crate::metrics::MetricsParams;
use crate::stats::{self, Estimate, SplitMix64};

/// Interquartile mean: the mean of the values left after cutting `floor(n / 4)` from each end of
/// the sorted values (SciPy's `trim_mean(x, 0.25)`, which `rliable` uses); `None` when empty.
pub fn iqm(values: &[f64]) -> Option<f64> {
    let mut sorted = values.to_vec();
    sorted.sort_by(f64::total_cmp);
    let cut = sorted.len() / 4;
    stats::mean(&sorted[cut..sorted.len() - cut])
}

/// `P(X > Y)`: the mean over all pairs `(x, y)` of `[x > y] + 0.5 [x = y]`; `None` when either
/// set is empty.
pub fn probability_of_improvement(x: &[f64], y: &[f64]) -> Option<f64> {
    if x.is_empty() || y.is_empty() {
        return None;
    }
    let wins: f64 = x
        .iter()
        .flat_map(|a| y.iter().map(move |b| (a, b)))
        .map(|(a, b)| {
            if a > b {
                1.0
            } else if a == b {
                0.5
            } else {
                0.0
            }
        })
        .sum();
    Some(wins / (x.len() * y.len()) as f64)
}

fn resample(values: &[f64], rng: &mut SplitMix64) -> Vec<f64> {
    let n = values.len();
    (0..n).map(|_| values[rng.index(n)]).collect()
}

fn percentile_interval(value: f64, mut stats: Vec<f64>, n: usize) -> Option<Estimate> {
    stats.sort_by(f64::total_cmp);
    let tail = (1.0 - stats::CONFIDENCE) / 2.0;
    Some(Estimate {
        value,
        lo: stats::quantile_sorted(&stats, tail)?,
        hi: stats::quantile_sorted(&stats, 1.0 - tail)?,
        n,
        degenerate: false,
    })
}

/// IQM of `values` with a percentile-bootstrap 95% interval (`resamples` resamples of the runs,
/// RNG seeded with `seed`); one value gives the degenerate interval `[v, v]`.
pub fn bootstrap_iqm(values: &[f64], resamples: usize, seed: u64) -> Option<Estimate> {
    let value = iqm(values)?;
    let n = values.len();
    if n == 1 || resamples == 0 {
        return Some(Estimate {
            value,
            lo: value,
            hi: value,
            n,
            degenerate: n == 1,
        });
    }
    let mut rng = SplitMix64::new(seed);
    let stats: Vec<f64> = (0..resamples)
        .filter_map(|_| iqm(&resample(values, &mut rng)))
        .collect();
    percentile_interval(value, stats, n)
}

/// `P(X > Y)` with a percentile-bootstrap 95% interval from resampling the runs of X and of Y
/// independently; one run each gives the degenerate interval.
pub fn bootstrap_improvement(
    x: &[f64],
    y: &[f64],
    resamples: usize,
    seed: u64,
) -> Option<Estimate> {
    let value = probability_of_improvement(x, y)?;
    let n = x.len().min(y.len());
    let degenerate = x.len() == 1 && y.len() == 1;
    if degenerate || resamples == 0 {
        return Some(Estimate {
            value,
            lo: value,
            hi: value,
            n,
            degenerate,
        });
    }
    let mut rng = SplitMix64::new(seed);
    let stats: Vec<f64> = (0..resamples)
        .filter_map(|_| {
            let a = resample(x, &mut rng);
            let b = resample(y, &mut rng);
            probability_of_improvement(&a, &b)
        })
        .collect();
    percentile_interval(value, stats, n)
}

/// The robust statistics of one configuration.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RobustRow {
    /// The configuration.
    pub key: ConfigKey,
    /// The runs' scores (mean return after the start episode), in seed order.
    pub scores: Vec<f64>,
    /// IQM of the scores with its 95% interval.
    pub iqm: Estimate,
    /// P(this configuration > MADDPG of the same scenario and agents), with its 95% interval;
    /// `None` for MADDPG itself or without a MADDPG configuration.
    pub improvement: Option<Estimate>,
}

/// The robust statistics of every configuration with at least one run with episodes, in
/// configuration order.
pub fn robust_stats(records: &[RunRecord], resamples: usize) -> Vec<RobustRow> {
    let mut scores: BTreeMap<ConfigKey, Vec<f64>> = BTreeMap::new();
    for r in records {
        if let Some(m) = &r.metrics {
            scores.entry(r.key.clone()).or_default().push(m.mean);
        }
    }
    scores
        .iter()
        .filter_map(|(key, values)| {
            let iqm = bootstrap_iqm(values, resamples, interval_seed(key, "iqm"))?;
            let improvement = if key.label == BASELINE {
                None
            } else {
                scores.get(&key.with_label(BASELINE)).and_then(|base| {
                    bootstrap_improvement(
                        values,
                        base,
                        resamples,
                        interval_seed(key, "p_improvement"),
                    )
                })
            };
            Some(RobustRow {
                key: key.clone(),
                scores: values.clone(),
                iqm,
                improvement,
            })
        })
        .collect()
}

/// `stats.csv`: per configuration the runs, IQM with interval, and P(improvement over MADDPG)
/// with interval (a probability in [0, 1]).
pub fn render_csv(rows: &[RobustRow]) -> Result<String, csv::Error> {
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record([
        "experiment",
        "scenario",
        "agents",
        "label",
        "runs",
        "iqm",
        "iqm_lo",
        "iqm_hi",
        "p_improvement_over_maddpg",
        "p_improvement_lo",
        "p_improvement_hi",
    ])?;
    let opt = |v: Option<f64>| v.map(|x| x.to_string()).unwrap_or_default();
    for r in rows {
        let p = r.improvement;
        w.write_record([
            r.key.experiment.clone(),
            r.key.scenario.clone(),
            r.key.agents.map(|a| a.to_string()).unwrap_or_default(),
            r.key.label.clone(),
            r.scores.len().to_string(),
            r.iqm.value.to_string(),
            r.iqm.lo.to_string(),
            r.iqm.hi.to_string(),
            opt(p.map(|e| e.value)),
            opt(p.map(|e| e.lo)),
            opt(p.map(|e| e.hi)),
        ])?;
    }
    let bytes = w.into_inner().map_err(|e| e.into_error())?;
    Ok(String::from_utf8_lossy(&bytes).into_owned())
}

/// `stats.md`: one table per experiment, with how the numbers are computed.
pub fn render_markdown(rows: &[RobustRow], resamples: usize, params: &MetricsParams) -> String {
    let (window, start_episode) = (params.window, params.start_episode);
    let mut md = String::new();
    let _ = writeln!(
        md,
        "# Robust statistics: IQM and probability of improvement\n\n\
         After Agarwal et al., \"Deep Reinforcement Learning at the Edge of the Statistical \
         Precipice\" (NeurIPS 2021). A run's score is its mean all-agent summed return over the \
         {window}-episode windows from episode {start_episode} (the `mean` of metrics_runs.csv). IQM: \
         the mean of the scores left after cutting a quarter of the runs (rounded down) from each \
         end (with fewer than 4 runs it is the plain mean). P(X > {BASELINE}): the fraction of \
         run pairs (x, y) with x > y, ties counting one half; above 0.5 favours X. Intervals: \
         95% stratified percentile bootstrap, {resamples} resamples with a fixed RNG seed, \
         resampling each configuration's runs independently; \"(1 seed)\" marks a point \
         interval.\n"
    );
    let mut experiments: Vec<&str> = Vec::new();
    for r in rows {
        if !experiments.contains(&r.key.experiment.as_str()) {
            experiments.push(&r.key.experiment);
        }
    }
    for exp in experiments {
        let name = if exp.is_empty() { "runs" } else { exp };
        let _ = writeln!(md, "## {name}\n");
        let _ = writeln!(
            md,
            "| Scenario | Agents | Algorithm | Runs | IQM [95%] | P(algorithm > {BASELINE}) [95%] |"
        );
        let _ = writeln!(md, "|---|---|---|---|---|---|");
        for r in rows.iter().filter(|r| r.key.experiment == exp) {
            let p = match &r.improvement {
                Some(e) => {
                    let mut s = format!("{:.2} [{:.2}, {:.2}]", e.value, e.lo, e.hi);
                    if e.degenerate {
                        s.push_str(" (1 seed)");
                    }
                    s
                }
                None => "—".to_string(),
            };
            let _ = writeln!(
                md,
                "| {} | {} | {} | {} | {} | {} |",
                r.key.scenario,
                r.key.agents.map(|a| a.to_string()).unwrap_or_default(),
                r.key.label.replace('|', "\\|"),
                r.scores.len(),
                format_estimate(&r.iqm, false),
                p
            );
        }
        let _ = writeln!(md);
    }
    md
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn iqm_by_hand() {
        // Eight values: cut two from each end, mean of 3, 4, 5, 6.
        assert_eq!(iqm(&[8.0, 1.0, 7.0, 2.0, 6.0, 3.0, 5.0, 4.0]), Some(4.5));
        // Five values: cut one from each end: mean of 2, 3, 10.
        assert_eq!(iqm(&[100.0, 1.0, 2.0, 3.0, 10.0]), Some(5.0));
        // Fewer than four: the plain mean.
        assert_eq!(iqm(&[1.0, 2.0, 6.0]), Some(3.0));
        assert_eq!(iqm(&[]), None);
    }

    #[test]
    fn probability_of_improvement_by_hand() {
        assert_eq!(probability_of_improvement(&[2.0], &[1.0]), Some(1.0));
        assert_eq!(probability_of_improvement(&[1.0], &[2.0]), Some(0.0));
        assert_eq!(probability_of_improvement(&[1.0], &[1.0]), Some(0.5));
        // Pairs: (1,0) win, (1,1) tie, (1,2) loss, (3,·) three wins: (1 + 0.5 + 3) / 6.
        assert_eq!(
            probability_of_improvement(&[1.0, 3.0], &[0.0, 1.0, 2.0]),
            Some(0.75)
        );
        assert_eq!(probability_of_improvement(&[], &[1.0]), None);
    }

    #[test]
    fn bootstraps_are_deterministic_and_bracket() {
        let x = [1.0, 2.0, 3.0, 4.0, 10.0];
        let y = [0.5, 1.5, 2.5, 3.0, 3.5];
        let a = bootstrap_iqm(&x, 2000, 11).unwrap();
        assert_eq!(a, bootstrap_iqm(&x, 2000, 11).unwrap());
        assert_eq!(a.value, 3.0);
        assert!(a.lo <= a.value && a.value <= a.hi && a.lo >= 1.0 && a.hi <= 10.0);
        let p = bootstrap_improvement(&x, &y, 2000, 12).unwrap();
        assert_eq!(p, bootstrap_improvement(&x, &y, 2000, 12).unwrap());
        assert_eq!(p.value, probability_of_improvement(&x, &y).unwrap());
        assert!(0.0 <= p.lo && p.lo <= p.value && p.value <= p.hi && p.hi <= 1.0);
        assert_ne!(p, bootstrap_improvement(&x, &y, 2000, 13).unwrap());
        let one = bootstrap_improvement(&[1.0], &[0.0], 100, 1).unwrap();
        assert!(one.degenerate && (one.lo, one.hi) == (1.0, 1.0));
    }

    #[test]
    fn rows_per_configuration() {
        use crate::metrics::{Region, RunMetrics};
        let record = |label: &str, seed: i64, mean: f64| RunRecord {
            key: ConfigKey {
                experiment: "table3".into(),
                scenario: "simple_tag".into(),
                agents: None,
                label: label.into(),
            },
            seed: Some(seed),
            episodes_planned: None,
            episodes_done: 1,
            finished: true,
            metrics: Some(RunMetrics {
                region: Region::After { start: 0 },
                windows: 1,
                max: mean,
                mean,
                std: 0.0,
                std_all: 0.0,
            }),
            dir: Default::default(),
        };
        let records = vec![
            record("MADDPG", 1, 1.0),
            record("MADDPG", 2, 2.0),
            record("MADDPG-2PC", 1, 3.0),
            record("MADDPG-2PC", 2, 1.5),
        ];
        let rows = robust_stats(&records, 500);
        assert_eq!(rows.len(), 2);
        assert!(rows[0].improvement.is_none());
        assert_eq!(rows[1].improvement.unwrap().value, 0.75);
        assert_eq!(rows[1].iqm.value, 2.25);
        let md = render_markdown(&rows, 500, &MetricsParams::default());
        assert!(
            md.contains("| simple_tag |  | MADDPG-2PC | 2 | 2.25 ["),
            "{md}"
        );
        let csv = render_csv(&rows).unwrap();
        assert!(csv
            .lines()
            .nth(2)
            .unwrap()
            .starts_with("table3,simple_tag,,MADDPG-2PC,2,2.25,"));
    }
}
