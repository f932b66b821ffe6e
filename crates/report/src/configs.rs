//! Per-run records and their aggregation per configuration across seeds, with the rates
//! against MADDPG.

use std::cmp::Ordering;
use std::collections::BTreeMap;
use std::fmt;
use std::path::PathBuf;

use serde::Serialize;

use crate::error::ReportError;
use crate::metrics::RunMetrics;
use crate::runs::Source;
use crate::stats::{self, Estimate};
use crate::windows::RunWindows;

/// The label of the baseline every rate is computed against.
pub const BASELINE: &str = "MADDPG";

/// A configuration: runs that differ only by seed.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize)]
pub struct ConfigKey {
    /// Experiment name (`""` when the runs gave none).
    pub experiment: String,
    /// Scenario name.
    pub scenario: String,
    /// Main team size, when the runs gave one.
    pub agents: Option<i64>,
    /// Algorithm variant.
    pub label: String,
}

impl ConfigKey {
    /// The same experiment, scenario and agent count with another label.
    pub fn with_label(&self, label: &str) -> ConfigKey {
        ConfigKey {
            label: label.to_string(),
            ..self.clone()
        }
    }

    /// The (experiment, scenario, agents) group the key belongs to.
    pub fn group(&self) -> (String, String, Option<i64>) {
        (self.experiment.clone(), self.scenario.clone(), self.agents)
    }
}

impl Ord for ConfigKey {
    fn cmp(&self, other: &Self) -> Ordering {
        (&self.experiment, &self.scenario, self.agents)
            .cmp(&(&other.experiment, &other.scenario, other.agents))
            .then_with(|| compare_labels(&self.label, &other.label))
    }
}

impl PartialOrd for ConfigKey {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl fmt::Display for ConfigKey {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let exp = if self.experiment.is_empty() {
            "-"
        } else {
            &self.experiment
        };
        write!(f, "{exp} / {}", self.scenario)?;
        if let Some(k) = self.agents {
            write!(f, " / {k} agents")?;
        }
        write!(f, " / {}", self.label)
    }
}

/// What a MADDPG-family label says about the algorithm.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Variant {
    /// Number of parallel critics U (1 for MADDPG).
    pub critics: u32,
    /// Whether target policy smoothing is on.
    pub smoothing: bool,
}

/// Parses `MADDPG`, `MADDPG-<U>PC` and `MADDPG-<U>PC wo/ps`; `None` for other labels.
pub fn parse_label(label: &str) -> Option<Variant> {
    let rest = label.trim().strip_prefix("MADDPG")?;
    if rest.is_empty() {
        return Some(Variant {
            critics: 1,
            smoothing: false,
        });
    }
    let rest = rest.strip_prefix('-')?;
    let (count, tail) = rest.split_once("PC")?;
    let critics: u32 = count.parse().ok()?;
    let smoothing = match tail.trim() {
        "" => true,
        "wo/ps" => false,
        _ => return None,
    };
    Some(Variant { critics, smoothing })
}

/// Table order of labels: MADDPG, then by number of critics (without smoothing first), then
/// other labels alphabetically.
pub fn compare_labels(a: &str, b: &str) -> Ordering {
    let rank = |l: &str| parse_label(l).map(|v| (v.critics, v.smoothing));
    match (rank(a), rank(b)) {
        (Some(x), Some(y)) => x.cmp(&y).then_with(|| a.cmp(b)),
        (Some(_), None) => Ordering::Less,
        (None, Some(_)) => Ordering::Greater,
        (None, None) => a.cmp(b),
    }
}

/// One run's row of `metrics_runs.csv`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunRecord {
    /// The run's configuration.
    pub key: ConfigKey,
    /// The run's seed, when given.
    pub seed: Option<i64>,
    /// Planned episodes, when given.
    pub episodes_planned: Option<i64>,
    /// Episodes logged.
    pub episodes_done: usize,
    /// Whether all planned episodes were logged.
    pub finished: bool,
    /// The metrics; `None` when the run logged no episode.
    pub metrics: Option<RunMetrics>,
    /// The run directory.
    pub dir: PathBuf,
}

/// Computes the per-run records from the runs' window means, sorted by configuration, seed and
/// directory.
pub fn run_records(runs: &[RunWindows]) -> Vec<RunRecord> {
    let mut records: Vec<RunRecord> = runs
        .iter()
        .map(|run| RunRecord {
            key: ConfigKey {
                experiment: run.config.experiment.clone(),
                scenario: run.config.scenario.clone(),
                agents: run.config.agents,
                label: run.config.label.clone(),
            },
            seed: run.config.seed,
            episodes_planned: run.config.episodes,
            episodes_done: run.episodes_done,
            finished: run.finished(),
            metrics: run.metrics(),
            dir: run.dir.clone(),
        })
        .collect();
    sort_records(&mut records);
    records
}

/// Sorts records by configuration, seed and directory (the order of `metrics_runs.csv`).
pub fn sort_records(records: &mut [RunRecord]) {
    records.sort_by(|a, b| {
        a.key
            .cmp(&b.key)
            .then(a.seed.cmp(&b.seed))
            .then_with(|| a.dir.cmp(&b.dir))
    });
}

/// Refuses records that cannot be reported as they are: a run that logged more episodes than
/// it plans (rows of another run: two writers, or a log appended to), a metric that is not a
/// finite number, two runs of one configuration with the same seed (a copied run directory, or
/// two grids sharing seeds under one directory), and seeds of one configuration with different
/// budgets (their regions and curves are not comparable).
pub(crate) fn check_records(records: &[RunRecord], source: &Source) -> Result<(), ReportError> {
    for r in records {
        let run_error = |message: String| ReportError::Run {
            dir: r.dir.clone(),
            message,
        };
        if let Some(planned) = r.episodes_planned {
            if r.episodes_done as i128 > i128::from(planned) {
                return Err(run_error(format!(
                    "{} episodes are logged but its configuration plans {planned}: the log holds \
                     rows of another run (two writers, or rows appended); {}",
                    r.episodes_done,
                    source.remedy_one()
                )));
            }
        }
        if let Some(m) = &r.metrics {
            let values = [
                ("max", m.max),
                ("mean", m.mean),
                ("std", m.std),
                ("std_all", m.std_all),
            ];
            if let Some((name, v)) = values.into_iter().find(|(_, v)| !v.is_finite()) {
                return Err(run_error(format!(
                    "its `{name}` of the window means of column `return_all` is {v}, not a \
                     finite number: the returns are too large to add up (a diverged run); {}",
                    source.remedy_one()
                )));
            }
        }
    }
    let mut first_of: BTreeMap<&ConfigKey, &RunRecord> = BTreeMap::new();
    let mut by_seed: BTreeMap<(&ConfigKey, i64), &RunRecord> = BTreeMap::new();
    for r in records {
        let pooling = |first: &RunRecord, message: String| ReportError::Pooling {
            first: first.dir.clone(),
            second: r.dir.clone(),
            message,
        };
        if let Some(seed) = r.seed {
            if let Some(other) = by_seed.insert((&r.key, seed), r) {
                return Err(pooling(
                    other,
                    format!(
                        "have the same configuration ({}) and seed {seed}: one is a copy of the \
                         other, or two grids share seeds; {}",
                        r.key,
                        source.remedy("remove one or move it")
                    ),
                ));
            }
        }
        let first = *first_of.entry(&r.key).or_insert(r);
        if first.episodes_planned != r.episodes_planned {
            let budget = |p: Option<i64>| p.map_or("no".to_string(), |p| p.to_string());
            return Err(pooling(
                first,
                format!(
                    "are seeds of one configuration ({}) with different budgets ({} and {} \
                     episodes planned): their regions and curves cannot be pooled; {}",
                    r.key,
                    budget(first.episodes_planned),
                    budget(r.episodes_planned),
                    source.remedy("report each budget on its own: move the runs of one budget")
                ),
            ));
        }
    }
    Ok(())
}

/// Refuses a configuration whose across-seed estimate of a run metric is not a finite number
/// (the runs' values are each finite but too large to add up).
pub(crate) fn check_aggregates(configs: &[ConfigMetrics]) -> Result<(), ReportError> {
    for c in configs {
        for m in [Metric::Max, Metric::Mean, Metric::Std, Metric::StdAll] {
            let Some(e) = c.get(m) else { continue };
            if let Some(v) = [e.value, e.lo, e.hi].into_iter().find(|v| !v.is_finite()) {
                return Err(ReportError::Aggregate {
                    config: c.key.to_string(),
                    message: format!(
                        "the across-seed `{}` is {v}, not a finite number: the runs' values are \
                         too large to add up (diverged runs); move them out of the directory \
                         the report reads",
                        m.name()
                    ),
                });
            }
        }
    }
    Ok(())
}

/// A per-run metric, or a rate derived from one.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Metric {
    /// Max over windows in the region.
    Max,
    /// Mean over windows in the region.
    Mean,
    /// Population STD over windows in the region.
    Std,
    /// Population STD over all windows.
    StdAll,
    /// Increase rate of the mean vs MADDPG.
    IncreaseRate,
    /// Reduction rate of the region STD vs MADDPG.
    ReductionRate,
    /// Reduction rate of the all-window STD vs MADDPG.
    ReductionRateAll,
}

impl Metric {
    /// Machine name, used as CSV column stem.
    pub fn name(self) -> &'static str {
        match self {
            Metric::Max => "max",
            Metric::Mean => "mean",
            Metric::Std => "std",
            Metric::StdAll => "std_all",
            Metric::IncreaseRate => "increase_rate",
            Metric::ReductionRate => "reduction_rate",
            Metric::ReductionRateAll => "reduction_rate_all",
        }
    }

    /// Human title for table rows.
    pub fn title(self) -> &'static str {
        match self {
            Metric::Max => "max reward",
            Metric::Mean => "mean reward",
            Metric::Std => "reward STD",
            Metric::StdAll => "reward STD, all episodes",
            Metric::IncreaseRate => "increase rate of the mean",
            Metric::ReductionRate => "reduction rate of the STD",
            Metric::ReductionRateAll => "reduction rate of the STD, all episodes",
        }
    }

    /// Whether the metric is a rate (a fraction, shown as a percentage).
    pub fn is_rate(self) -> bool {
        matches!(
            self,
            Metric::IncreaseRate | Metric::ReductionRate | Metric::ReductionRateAll
        )
    }

    fn of(self, m: &RunMetrics) -> Option<f64> {
        match self {
            Metric::Max => Some(m.max),
            Metric::Mean => Some(m.mean),
            Metric::Std => Some(m.std),
            Metric::StdAll => Some(m.std_all),
            _ => None,
        }
    }
}

/// The per-seed values of the run metrics of one configuration, in seed order.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct SeedValues {
    /// Per-seed max.
    pub max: Vec<f64>,
    /// Per-seed mean.
    pub mean: Vec<f64>,
    /// Per-seed region STD.
    pub std: Vec<f64>,
    /// Per-seed all-window STD.
    pub std_all: Vec<f64>,
}

impl SeedValues {
    /// The values of one run metric (empty for a rate).
    pub fn of(&self, metric: Metric) -> &[f64] {
        match metric {
            Metric::Max => &self.max,
            Metric::Mean => &self.mean,
            Metric::Std => &self.std,
            Metric::StdAll => &self.std_all,
            _ => &[],
        }
    }
}

/// One configuration's across-seed means with 95% bootstrap intervals.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ConfigMetrics {
    /// The configuration.
    pub key: ConfigKey,
    /// Number of runs (seeds) with at least one logged episode.
    pub n_seeds: usize,
    /// Their seeds, where given.
    pub seeds: Vec<i64>,
    /// How many of them are unfinished.
    pub unfinished: usize,
    /// The regions the runs' metrics cover (distinct values, joined by "; ").
    pub region: String,
    /// Across-seed mean of each run's max.
    pub max: Estimate,
    /// Across-seed mean of each run's mean.
    pub mean: Estimate,
    /// Across-seed mean of each run's region STD.
    pub std: Estimate,
    /// Across-seed mean of each run's all-window STD.
    pub std_all: Estimate,
    /// `(mean_PC − mean_MADDPG) / |mean_MADDPG|`; `None` for MADDPG itself or without a baseline.
    pub increase_rate: Option<Estimate>,
    /// `(std_MADDPG − std_PC) / std_MADDPG` of the region STD.
    pub reduction_rate: Option<Estimate>,
    /// `(std_MADDPG − std_PC) / std_MADDPG` of the all-window STD.
    pub reduction_rate_all: Option<Estimate>,
    /// The per-seed values the estimates rest on.
    pub values: SeedValues,
}

impl ConfigMetrics {
    /// The estimate of one metric, if available.
    pub fn get(&self, metric: Metric) -> Option<Estimate> {
        match metric {
            Metric::Max => Some(self.max),
            Metric::Mean => Some(self.mean),
            Metric::Std => Some(self.std),
            Metric::StdAll => Some(self.std_all),
            Metric::IncreaseRate => self.increase_rate,
            Metric::ReductionRate => self.reduction_rate,
            Metric::ReductionRateAll => self.reduction_rate_all,
        }
    }
}

/// RNG seed of one interval: fixed, and distinct per configuration and quantity.
pub(crate) fn interval_seed(key: &ConfigKey, what: &str) -> u64 {
    stats::stable_hash(&format!("{key}|{what}"))
}

/// Aggregates run records per configuration (runs without episodes are left out) and computes
/// the rates against the MADDPG configuration of the same experiment, scenario and agents.
pub fn aggregate(records: &[RunRecord], resamples: usize) -> Vec<ConfigMetrics> {
    let mut groups: BTreeMap<ConfigKey, Vec<&RunRecord>> = BTreeMap::new();
    for r in records.iter().filter(|r| r.metrics.is_some()) {
        groups.entry(r.key.clone()).or_default().push(r);
    }
    let mut configs: Vec<ConfigMetrics> = groups
        .into_iter()
        .filter_map(|(key, runs)| summarise(key, &runs, resamples))
        .collect();
    let index: BTreeMap<ConfigKey, usize> = configs
        .iter()
        .enumerate()
        .map(|(i, c)| (c.key.clone(), i))
        .collect();
    for i in 0..configs.len() {
        if configs[i].key.label == BASELINE {
            continue;
        }
        let Some(&b) = index.get(&configs[i].key.with_label(BASELINE)) else {
            continue;
        };
        let (pc, base) = (&configs[i], &configs[b]);
        let increase = rate(pc, base, Metric::Mean, increase_rate, resamples);
        let reduction = rate(pc, base, Metric::Std, reduction_rate, resamples);
        let reduction_all = rate(pc, base, Metric::StdAll, reduction_rate, resamples);
        let c = &mut configs[i];
        c.increase_rate = increase;
        c.reduction_rate = reduction;
        c.reduction_rate_all = reduction_all;
    }
    configs
}

/// `(pc − base) / |base|`.
pub fn increase_rate(pc: f64, base: f64) -> f64 {
    (pc - base) / base.abs()
}

/// `(base − pc) / base`.
pub fn reduction_rate(pc: f64, base: f64) -> f64 {
    (base - pc) / base
}

fn rate(
    pc: &ConfigMetrics,
    base: &ConfigMetrics,
    metric: Metric,
    f: fn(f64, f64) -> f64,
    resamples: usize,
) -> Option<Estimate> {
    stats::bootstrap_two(
        pc.values.of(metric),
        base.values.of(metric),
        f,
        resamples,
        interval_seed(&pc.key, &format!("rate {}", metric.name())),
    )
}

fn summarise(key: ConfigKey, runs: &[&RunRecord], resamples: usize) -> Option<ConfigMetrics> {
    let all: Vec<&RunMetrics> = runs.iter().filter_map(|r| r.metrics.as_ref()).collect();
    let column = |m: Metric| -> Vec<f64> { all.iter().filter_map(|r| m.of(r)).collect() };
    let values = SeedValues {
        max: column(Metric::Max),
        mean: column(Metric::Mean),
        std: column(Metric::Std),
        std_all: column(Metric::StdAll),
    };
    let estimate =
        |m: Metric| stats::bootstrap_mean(values.of(m), resamples, interval_seed(&key, m.name()));
    let mut regions: Vec<String> = Vec::new();
    for r in &all {
        let text = r.region.to_string();
        if !regions.contains(&text) {
            regions.push(text);
        }
    }
    Some(ConfigMetrics {
        n_seeds: all.len(),
        seeds: runs.iter().filter_map(|r| r.seed).collect(),
        unfinished: runs.iter().filter(|r| !r.finished).count(),
        region: regions.join("; "),
        max: estimate(Metric::Max)?,
        mean: estimate(Metric::Mean)?,
        std: estimate(Metric::Std)?,
        std_all: estimate(Metric::StdAll)?,
        increase_rate: None,
        reduction_rate: None,
        reduction_rate_all: None,
        values,
        key,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::metrics::Region;

    fn record(label: &str, seed: i64, mean: f64, std: f64) -> RunRecord {
        RunRecord {
            key: ConfigKey {
                experiment: "table3".into(),
                scenario: "simple_spread".into(),
                agents: None,
                label: label.into(),
            },
            seed: Some(seed),
            episodes_planned: Some(600),
            episodes_done: 600,
            finished: true,
            metrics: Some(RunMetrics {
                region: Region::After { start: 400 },
                windows: 2,
                max: mean + 1.0,
                mean,
                std,
                std_all: 2.0 * std,
            }),
            dir: PathBuf::from(format!("{label}-{seed}")),
        }
    }

    #[test]
    fn labels_parse_and_sort() {
        assert_eq!(
            parse_label("MADDPG"),
            Some(Variant {
                critics: 1,
                smoothing: false
            })
        );
        assert_eq!(
            parse_label("MADDPG-3PC wo/ps"),
            Some(Variant {
                critics: 3,
                smoothing: false
            })
        );
        assert_eq!(parse_label("MADDPG-4PC").map(|v| v.critics), Some(4));
        assert_eq!(parse_label("MATD3"), None);
        assert_eq!(parse_label("MADDPG-xPC"), None);
        let mut labels = vec![
            "MATD3",
            "MADDPG-3PC",
            "MADDPG-4PC",
            "MADDPG-3PC wo/ps",
            "MADDPG",
            "MADDPG-2PC",
        ];
        labels.sort_by(|a, b| compare_labels(a, b));
        assert_eq!(
            labels,
            vec![
                "MADDPG",
                "MADDPG-2PC",
                "MADDPG-3PC wo/ps",
                "MADDPG-3PC",
                "MADDPG-4PC",
                "MATD3"
            ]
        );
    }

    #[test]
    fn rates_by_hand() {
        assert!((increase_rate(-90.0, -100.0) - 0.1).abs() < 1e-12);
        assert!((increase_rate(110.0, 100.0) - 0.1).abs() < 1e-12);
        assert!((reduction_rate(8.0, 10.0) - 0.2).abs() < 1e-12);
    }

    #[test]
    fn aggregate_means_and_rates() {
        let records = vec![
            record("MADDPG", 0, -100.0, 10.0),
            record("MADDPG", 1, -110.0, 12.0),
            record("MADDPG-3PC", 0, -90.0, 6.0),
            record("MADDPG-3PC", 1, -94.0, 8.0),
        ];
        let configs = aggregate(&records, 2000);
        assert_eq!(configs.len(), 2);
        let (base, pc) = (&configs[0], &configs[1]);
        assert_eq!(base.key.label, "MADDPG");
        assert_eq!(base.n_seeds, 2);
        assert_eq!(base.seeds, vec![0, 1]);
        assert_eq!(base.mean.value, -105.0);
        assert_eq!(base.max.value, -104.0);
        assert_eq!(base.std.value, 11.0);
        assert_eq!(base.std_all.value, 22.0);
        assert!(base.increase_rate.is_none());
        assert_eq!(pc.mean.value, -92.0);
        let inc = pc.increase_rate.unwrap();
        assert!((inc.value - 13.0 / 105.0).abs() < 1e-12);
        assert!(inc.lo <= inc.value && inc.value <= inc.hi);
        // Bootstrap extremes: best PC (−90) vs worst MADDPG (−110), and the reverse.
        assert!(inc.hi <= 20.0 / 110.0 + 1e-12 && inc.lo >= 6.0 / 100.0 - 1e-12);
        let red = pc.reduction_rate.unwrap();
        assert!((red.value - 4.0 / 11.0).abs() < 1e-12);
        let red_all = pc.reduction_rate_all.unwrap();
        assert!((red_all.value - 4.0 / 11.0).abs() < 1e-12);
        assert_eq!(pc.region, "episodes >= 400");
        assert_eq!(aggregate(&records, 2000), configs);
    }

    #[test]
    fn one_seed_rates_are_degenerate() {
        let records = vec![
            record("MADDPG", 0, -100.0, 10.0),
            record("MADDPG-2PC", 0, -80.0, 5.0),
        ];
        let configs = aggregate(&records, 1000);
        let inc = configs[1].increase_rate.unwrap();
        assert!(inc.degenerate);
        assert_eq!((inc.lo, inc.hi), (0.2, 0.2));
        assert!(configs[0].mean.degenerate);
    }

    #[test]
    fn runs_without_episodes_are_left_out() {
        let mut empty = record("MADDPG", 2, 0.0, 0.0);
        empty.metrics = None;
        let configs = aggregate(&[record("MADDPG", 0, -1.0, 1.0), empty], 100);
        assert_eq!(configs[0].n_seeds, 1);
    }
}
