//! The paper's published numbers, read from a TOML data file
//! (`experiments/paper_results.toml`).
//!
//! The file holds one array of tables per experiment (`[[table3]]`, `[[table4]]`, …); each entry
//! names `scenario`, `label` and optionally `agents`, and gives any of `max`, `mean`, `std`,
//! `std_all`, `increase_rate`, `reduction_rate`, `reduction_rate_all`. Rates are fractions
//! (0.12 = 12%). A value left out prints as "n/a". Labels may be written as the paper prints them:
//! [`canonical_label`] maps them onto ours.

use std::collections::BTreeMap;
use std::fs;
use std::path::Path;

use serde::Deserialize;

use crate::configs::{ConfigKey, Metric};
use crate::error::ReportError;

/// One published row: a configuration's numbers as printed in the paper.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PaperEntry {
    /// Scenario name (as in our configs, e.g. `simple_spread`).
    pub scenario: String,
    /// Main team size (Table 4).
    pub agents: Option<i64>,
    /// Algorithm variant.
    pub label: String,
    /// Max reward.
    pub max: Option<f64>,
    /// Mean reward.
    pub mean: Option<f64>,
    /// Reward STD after the start episode.
    pub std: Option<f64>,
    /// Reward STD over all episodes.
    pub std_all: Option<f64>,
    /// Increase rate of the mean, as a fraction.
    pub increase_rate: Option<f64>,
    /// Reduction rate of the STD, as a fraction.
    pub reduction_rate: Option<f64>,
    /// Reduction rate of the all-episode STD, as a fraction.
    pub reduction_rate_all: Option<f64>,
}

impl PaperEntry {
    /// The published value of one metric, if given.
    pub fn get(&self, metric: Metric) -> Option<f64> {
        match metric {
            Metric::Max => self.max,
            Metric::Mean => self.mean,
            Metric::Std => self.std,
            Metric::StdAll => self.std_all,
            Metric::IncreaseRate => self.increase_rate,
            Metric::ReductionRate => self.reduction_rate,
            Metric::ReductionRateAll => self.reduction_rate_all,
        }
    }
}

#[derive(Debug, Deserialize)]
struct PaperFile {
    source: Option<String>,
    #[serde(flatten)]
    experiments: BTreeMap<String, Vec<PaperEntry>>,
}

/// All published numbers, by experiment.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PaperResults {
    /// Where the numbers come from (the file's `source` key).
    pub source: Option<String>,
    /// Entries per experiment name.
    pub experiments: BTreeMap<String, Vec<PaperEntry>>,
}

impl PaperResults {
    /// The entry for a configuration, if the file has one; labels are compared after
    /// [`canonical_label`].
    pub fn entry(&self, key: &ConfigKey) -> Option<&PaperEntry> {
        let label = canonical_label(&key.label);
        self.experiments.get(&key.experiment)?.iter().find(|e| {
            e.scenario == key.scenario
                && canonical_label(&e.label) == label
                && e.agents == key.agents
        })
    }

    /// The published value of one metric of a configuration, if given.
    pub fn value(&self, key: &ConfigKey, metric: Metric) -> Option<f64> {
        self.entry(key)?.get(metric)
    }

    /// Whether the file gives any number at all.
    pub fn has_values(&self) -> bool {
        self.experiments.values().flatten().any(|e| {
            [
                e.max,
                e.mean,
                e.std,
                e.std_all,
                e.increase_rate,
                e.reduction_rate,
                e.reduction_rate_all,
            ]
            .iter()
            .any(Option::is_some)
        })
    }
}

/// Our spelling of a label as the paper prints it: `MADDPG-3PC (w/ps)` (with policy smoothing)
/// is our `MADDPG-3PC`, `MADDPG-3PC (wo/ps)` our `MADDPG-3PC wo/ps`; other labels are only
/// trimmed.
pub fn canonical_label(label: &str) -> String {
    let label = label.trim();
    for (suffix, ours) in [("(w/ps)", ""), ("w/ps", ""), ("(wo/ps)", " wo/ps")] {
        if let Some(stem) = label.strip_suffix(suffix) {
            return format!("{}{ours}", stem.trim_end());
        }
    }
    label.to_string()
}

/// Reads a paper-results file.
pub fn load_paper_results(path: &Path) -> Result<PaperResults, ReportError> {
    let text = fs::read_to_string(path).map_err(|e| ReportError::io(path, e))?;
    parse_paper_results(&text).map_err(|message| ReportError::Paper {
        path: path.to_path_buf(),
        message,
    })
}

/// Parses the text of a paper-results file.
pub fn parse_paper_results(text: &str) -> Result<PaperResults, String> {
    let file: PaperFile = toml::from_str(text).map_err(|e| e.to_string())?;
    Ok(PaperResults {
        source: file.source,
        experiments: file.experiments,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parse_and_look_up() {
        let text = r#"
source = "test"
[[table4]]
scenario = "simple_spread"
agents = 4
label = "MADDPG"
mean = -1.5
[[table4]]
scenario = "simple_spread"
agents = 5
label = "MADDPG"
"#;
        let p = parse_paper_results(text).unwrap();
        assert!(p.has_values());
        let key = ConfigKey {
            experiment: "table4".into(),
            scenario: "simple_spread".into(),
            agents: Some(4),
            label: "MADDPG".into(),
        };
        assert_eq!(p.value(&key, Metric::Mean), Some(-1.5));
        assert_eq!(p.value(&key, Metric::Std), None);
        let five = ConfigKey {
            agents: Some(5),
            ..key.clone()
        };
        assert!(p.entry(&five).is_some());
        assert_eq!(p.value(&five, Metric::Mean), None);
        assert_eq!(p.value(&key.with_label("MADDPG-3PC"), Metric::Mean), None);
    }

    #[test]
    fn unknown_keys_are_errors() {
        let e = parse_paper_results("[[table3]]\nscenario = \"s\"\nlabel = \"l\"\nmaen = 1.0\n")
            .unwrap_err();
        assert!(e.contains("maen"), "{e}");
    }

    #[test]
    fn the_shipped_file_parses() {
        let path =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../../experiments/paper_results.toml");
        let p = load_paper_results(&path).unwrap();
        assert!(p.source.as_deref().unwrap().contains("IEEE Access 8"));
        assert_eq!(p.experiments["table3"].len(), 12);
        assert_eq!(p.experiments["table4"].len(), 18);
        assert_eq!(p.experiments["table5"].len(), 9);
        let key = |experiment: &str, scenario: &str, agents: Option<i64>, label: &str| ConfigKey {
            experiment: experiment.into(),
            scenario: scenario.into(),
            agents,
            label: label.into(),
        };
        // Values from the paper's printed tables (PAPER.md), looked up with our labels.
        let checks = [
            (
                key("table3", "simple_spread", None, "MADDPG"),
                Metric::Mean,
                -431.13,
            ),
            (
                key("table3", "simple_spread", None, "MADDPG-2PC"),
                Metric::ReductionRate,
                0.1771,
            ),
            (
                key("table3", "simple_tag", None, "MADDPG-4PC"),
                Metric::IncreaseRate,
                0.3831,
            ),
            (
                key("table3", "simple_adversary", None, "MADDPG-3PC"),
                Metric::Max,
                4.28,
            ),
            (
                key("table4", "simple_spread", Some(2), "MADDPG-3PC"),
                Metric::Mean,
                -417.80,
            ),
            (
                key("table4", "simple_tag", Some(4), "MADDPG"),
                Metric::Std,
                4.49,
            ),
            (
                key("table4", "simple_adversary", Some(5), "MADDPG-3PC"),
                Metric::IncreaseRate,
                0.3942,
            ),
            (
                key("table5", "simple_spread", None, "MADDPG"),
                Metric::StdAll,
                81.75,
            ),
            (
                key("table5", "simple_tag", None, "MADDPG-3PC wo/ps"),
                Metric::Std,
                4.61,
            ),
            (
                key("table5", "simple_adversary", None, "MADDPG-3PC"),
                Metric::StdAll,
                4.70,
            ),
        ];
        for (k, metric, expected) in checks {
            assert_eq!(p.value(&k, metric), Some(expected), "{k} {}", metric.name());
        }
        // Table 5 prints no means; the baseline has no rates.
        assert_eq!(
            p.value(&key("table5", "simple_tag", None, "MADDPG"), Metric::Mean),
            None
        );
        let base = key("table3", "simple_tag", None, "MADDPG");
        assert_eq!(p.value(&base, Metric::IncreaseRate), None);
    }

    #[test]
    fn paper_labels_map_onto_ours() {
        assert_eq!(canonical_label("MADDPG-3PC (w/ps)"), "MADDPG-3PC");
        assert_eq!(canonical_label("MADDPG-3PC (wo/ps)"), "MADDPG-3PC wo/ps");
        assert_eq!(canonical_label("MADDPG-3PC wo/ps"), "MADDPG-3PC wo/ps");
        assert_eq!(canonical_label(" MADDPG "), "MADDPG");
    }
}
