//! The task indicators after the start episode (the paper's claim of effectiveness, Figure 6):
//! per configuration the across-seed mean of each run's mean indicator over its "after" windows,
//! and the difference from MADDPG of the same scenario and agents, each with a 95% bootstrap
//! interval, and a verdict in the direction the paper claims (fewer collisions, a smaller
//! minimal distance, more occupied landmarks, more captures).

use std::collections::BTreeMap;
use std::fmt::Write as _;

use crate::claims::{format_estimate, verdict, Verdict};
use crate::configs::{interval_seed, ConfigKey, BASELINE};
use crate::metrics::MetricsParams;
use crate::runs::Indicator;
use crate::stats::{self, Estimate};
use crate::windows::RunWindows;

/// Whether the paper claims PC raises (`true`) or lowers (`false`) an indicator.
pub fn pc_raises(ind: Indicator) -> bool {
    matches!(ind, Indicator::OccupiedLandmarks | Indicator::Captures)
}

/// One configuration's mean of one indicator after the start episode.
#[derive(Debug, Clone, PartialEq)]
pub struct IndicatorRow {
    /// The configuration.
    pub key: ConfigKey,
    /// The indicator.
    pub indicator: Indicator,
    /// Across-seed mean of the runs' after-region means, with its interval.
    pub mean: Estimate,
    /// This configuration minus MADDPG, with its interval (`None` for MADDPG or without it).
    pub difference: Option<Estimate>,
    /// The verdict on the paper's direction (`None` without a difference).
    pub verdict: Option<Verdict>,
}

/// The indicator rows of every configuration, for each indicator with a finite non-zero
/// after-window mean in some run of its (experiment, scenario, agents) group.
pub fn indicator_rows(runs: &[RunWindows], resamples: usize) -> Vec<IndicatorRow> {
    let mut values: BTreeMap<(ConfigKey, Indicator), Vec<f64>> = BTreeMap::new();
    let mut runs: Vec<&RunWindows> = runs.iter().collect();
    runs.sort_by(|a, b| (a.config.seed, &a.dir).cmp(&(b.config.seed, &b.dir)));
    for r in runs {
        let key = ConfigKey {
            experiment: r.config.experiment.clone(),
            scenario: r.config.scenario.clone(),
            agents: r.config.agents,
            label: r.config.label.clone(),
        };
        for (i, &ind) in r.indicators.iter().enumerate() {
            let after: Vec<f64> = r.after.iter().map(|w| w.indicators[i]).collect();
            if let Some(m) = stats::mean(&after).filter(|m| m.is_finite()) {
                values.entry((key.clone(), ind)).or_default().push(m);
            }
        }
    }
    let present = |key: &ConfigKey, ind: Indicator| {
        values
            .iter()
            .any(|((k, i), v)| *i == ind && k.group() == key.group() && v.iter().any(|x| *x != 0.0))
    };
    values
        .iter()
        .filter(|((key, ind), _)| present(key, *ind))
        .filter_map(|((key, ind), v)| {
            let what = format!("indicator {}", ind.column());
            let mean = stats::bootstrap_mean(v, resamples, interval_seed(key, &what))?;
            let difference = if key.label == BASELINE {
                None
            } else {
                values
                    .get(&(key.with_label(BASELINE), *ind))
                    .and_then(|base| {
                        stats::bootstrap_two(
                            v,
                            base,
                            |a, b| a - b,
                            resamples,
                            interval_seed(key, &format!("{what} difference")),
                        )
                    })
            };
            let verdict = difference.map(|d| {
                let signed = if pc_raises(*ind) {
                    d
                } else {
                    Estimate {
                        value: -d.value,
                        lo: -d.hi,
                        hi: -d.lo,
                        ..d
                    }
                };
                verdict(&[signed])
            });
            Some(IndicatorRow {
                key: key.clone(),
                indicator: *ind,
                mean,
                difference,
                verdict,
            })
        })
        .collect()
}

/// `indicators.csv`: one row per configuration and indicator.
pub fn render_csv(rows: &[IndicatorRow]) -> Result<String, csv::Error> {
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record([
        "experiment",
        "scenario",
        "agents",
        "label",
        "indicator",
        "runs",
        "mean",
        "mean_lo",
        "mean_hi",
        "difference_vs_maddpg",
        "difference_lo",
        "difference_hi",
        "verdict",
    ])?;
    let opt = |v: Option<f64>| v.map(|x| x.to_string()).unwrap_or_default();
    for r in rows {
        let d = r.difference;
        w.write_record([
            r.key.experiment.clone(),
            r.key.scenario.clone(),
            r.key.agents.map(|a| a.to_string()).unwrap_or_default(),
            r.key.label.clone(),
            r.indicator.column().to_string(),
            r.mean.n.to_string(),
            r.mean.value.to_string(),
            r.mean.lo.to_string(),
            r.mean.hi.to_string(),
            opt(d.map(|e| e.value)),
            opt(d.map(|e| e.lo)),
            opt(d.map(|e| e.hi)),
            r.verdict.map(|v| v.to_string()).unwrap_or_default(),
        ])?;
    }
    let bytes = w.into_inner().map_err(|e| e.into_error())?;
    Ok(String::from_utf8_lossy(&bytes).into_owned())
}

/// `indicators.md`: the rows as a table, with how they are computed.
pub fn render_markdown(rows: &[IndicatorRow], params: &MetricsParams) -> String {
    let (window, start_episode) = (params.window, params.start_episode);
    let mut md = String::new();
    let _ = writeln!(
        md,
        "# Task indicators after episode {start_episode}\n\n\
         The paper's claim of effectiveness (its Figure 6): PC lowers the collisions and the \
         minimal distance to the target and raises the occupied landmarks and the captures. Per \
         configuration: the across-seed mean of each run's mean indicator over its {window}-episode \
         windows from episode {start_episode} (collisions and captures: per episode, summed over \
         steps; occupied landmarks and minimal distance: per step, averaged over the episode), \
         with a 95% percentile-bootstrap interval over seeds; the difference from {BASELINE} of \
         the same scenario and agents, resampling both configurations' seeds; the verdict in the \
         paper's direction (\"supported\": the interval excludes 0 that way). Indicators that \
         are zero throughout a scenario are left out.\n"
    );
    let _ = writeln!(
        md,
        "| Experiment | Scenario | Agents | Algorithm | Indicator | Mean [95%] | − {BASELINE} [95%] | Verdict |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|");
    for r in rows {
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} ({}) | {} | {} | {} |",
            r.key.experiment,
            r.key.scenario,
            r.key.agents.map(|a| a.to_string()).unwrap_or_default(),
            r.key.label.replace('|', "\\|"),
            r.indicator.column(),
            if pc_raises(r.indicator) {
                "higher is claimed"
            } else {
                "lower is claimed"
            },
            format_estimate(&r.mean, false),
            r.difference
                .map(|d| format_estimate(&d, false))
                .unwrap_or_else(|| "—".to_string()),
            r.verdict
                .map(|v| v.to_string())
                .unwrap_or_else(|| "—".to_string()),
        );
    }
    md
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::runs::{EpisodeLog, Run, RunConfig};
    use std::path::PathBuf;

    fn run(label: &str, seed: i64, collisions: f64) -> RunWindows {
        let n = 20;
        let r = Run {
            dir: PathBuf::from(format!("{label}-{seed}")),
            config: RunConfig {
                experiment: "table4".into(),
                label: label.into(),
                scenario: "simple_spread".into(),
                agents: Some(2),
                seed: Some(seed),
                episodes: None,
            },
            log: EpisodeLog {
                episode: (0..n).collect(),
                return_all: vec![0.0; n as usize],
                teams: Vec::new(),
                indicators: vec![
                    (Indicator::Collisions, vec![collisions; n as usize]),
                    (Indicator::Captures, vec![0.0; n as usize]),
                ],
            },
        };
        RunWindows::from_run(
            &r,
            &MetricsParams {
                window: 5,
                start_episode: 10,
            },
        )
    }

    #[test]
    fn fewer_collisions_support_the_claim() {
        let runs = vec![
            run("MADDPG", 1, 3.0),
            run("MADDPG", 2, 3.2),
            run("MADDPG-3PC", 1, 1.0),
            run("MADDPG-3PC", 2, 1.2),
        ];
        let rows = indicator_rows(&runs, 1000);
        // Captures are zero everywhere: left out.
        assert_eq!(rows.len(), 2);
        assert!((rows[0].mean.value - 3.1).abs() < 1e-12);
        let pc = &rows[1];
        assert!((pc.difference.unwrap().value + 2.0).abs() < 1e-12);
        assert_eq!(pc.verdict, Some(Verdict::Supported));
        let md = render_markdown(
            &rows,
            &MetricsParams {
                window: 5,
                start_episode: 10,
            },
        );
        assert!(md.contains("collisions (lower is claimed)"));
        assert!(render_csv(&rows).unwrap().contains(",supported\n"));
    }
}
