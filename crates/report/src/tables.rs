//! Tables in the paper's layout: one Markdown and one CSV file per experiment, with the
//! published numbers beside ours and the claims checked per scenario.

use std::fmt::Write as _;

use crate::claims::{format_estimate, ClaimCheck};
use crate::configs::{compare_labels, ConfigKey, ConfigMetrics, Metric, BASELINE};
use crate::metrics::MetricsParams;
use crate::paper::PaperResults;

/// Everything a table is drawn from.
#[derive(Debug, Clone, Copy)]
pub struct TableInput<'a> {
    /// All configurations (any experiment).
    pub configs: &'a [ConfigMetrics],
    /// All claim checks (any experiment).
    pub claims: &'a [ClaimCheck],
    /// The published numbers, if loaded.
    pub paper: Option<&'a PaperResults>,
    /// Window size and start episode.
    pub params: &'a MetricsParams,
    /// Bootstrap resamples behind each interval.
    pub resamples: usize,
    /// File names of the figures written beside the table (any experiment; each table links
    /// the PNGs of its own).
    pub figures: &'a [String],
}

/// The metrics (rows) a table shows, after the paper's Tables 3, 4 and 5.
pub fn table_metrics(experiment: &str) -> &'static [Metric] {
    match experiment {
        "table3" | "table4" => &[
            Metric::Max,
            Metric::Mean,
            Metric::Std,
            Metric::IncreaseRate,
            Metric::ReductionRate,
        ],
        "table5" => &[Metric::Mean, Metric::Std, Metric::StdAll],
        _ => &crate::output::CONFIG_METRICS,
    }
}

/// A file-name-safe stem for an experiment (`runs` when it has no name).
pub fn file_stem(name: &str) -> String {
    if name.is_empty() {
        return "runs".to_string();
    }
    name.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '_' || c == '-' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

fn title(experiment: &str, params: &MetricsParams) -> String {
    let start = params.start_episode;
    match experiment {
        "table3" => format!(
            "Table 3: max, mean and STD of the all-agent summed return after episode {start}, \
             MADDPG and MADDPG-UPC"
        ),
        "table4" => format!(
            "Table 4: max, mean and STD of the all-agent summed return after episode {start}, \
             by number of agents"
        ),
        "table5" => format!(
            "Table 5: mean and STD of the all-agent summed return after episode {start}, and STD \
             over all episodes, with and without target policy smoothing"
        ),
        "" => "Runs without an experiment name: all-agent summed return".to_string(),
        other => format!("Experiment {other}: all-agent summed return"),
    }
}

struct Layout<'a> {
    configs: Vec<&'a ConfigMetrics>,
    labels: Vec<String>,
    rows: Vec<(String, Option<i64>)>,
    with_agents: bool,
}

fn layout<'a>(experiment: &str, configs: &'a [ConfigMetrics]) -> Layout<'a> {
    let configs: Vec<&ConfigMetrics> = configs
        .iter()
        .filter(|c| c.key.experiment == experiment)
        .collect();
    let mut labels: Vec<String> = Vec::new();
    let mut rows: Vec<(String, Option<i64>)> = Vec::new();
    for c in &configs {
        if !labels.contains(&c.key.label) {
            labels.push(c.key.label.clone());
        }
        let row = (c.key.scenario.clone(), c.key.agents);
        if !rows.contains(&row) {
            rows.push(row);
        }
    }
    labels.sort_by(|a, b| compare_labels(a, b));
    rows.sort();
    let with_agents = experiment == "table4" || rows.iter().any(|(_, a)| a.is_some());
    Layout {
        configs,
        labels,
        rows,
        with_agents,
    }
}

impl Layout<'_> {
    fn find(&self, scenario: &str, agents: Option<i64>, label: &str) -> Option<&ConfigMetrics> {
        self.configs
            .iter()
            .copied()
            .find(|c| c.key.scenario == scenario && c.key.agents == agents && c.key.label == label)
    }
}

fn key(experiment: &str, scenario: &str, agents: Option<i64>, label: &str) -> ConfigKey {
    ConfigKey {
        experiment: experiment.to_string(),
        scenario: scenario.to_string(),
        agents,
        label: label.to_string(),
    }
}

/// Whether a published value lies inside our 95% interval (ends included).
pub fn inside(paper: f64, ours: &crate::stats::Estimate) -> bool {
    ours.lo <= paper && paper <= ours.hi
}

/// The mark of [`inside`]: ✓ inside our interval, ✗ outside.
pub fn inside_mark(paper: f64, ours: &crate::stats::Estimate) -> &'static str {
    if inside(paper, ours) {
        "✓"
    } else {
        "✗"
    }
}

fn paper_cell(
    paper: Option<&PaperResults>,
    key: &ConfigKey,
    metric: Metric,
    ours: Option<&ConfigMetrics>,
) -> String {
    if metric.is_rate() && key.label == BASELINE {
        return "—".to_string();
    }
    let Some(v) = paper.and_then(|p| p.value(key, metric)) else {
        return "n/a".to_string();
    };
    let mut cell = if metric.is_rate() {
        format!("{:+.1}%", 100.0 * v)
    } else {
        format!("{v:.2}")
    };
    if let Some(e) = ours.and_then(|c| c.get(metric)) {
        cell.push(' ');
        cell.push_str(inside_mark(v, &e));
    }
    cell
}

fn our_cell(config: Option<&ConfigMetrics>, metric: Metric) -> String {
    match config {
        None => "not run".to_string(),
        Some(c) => match c.get(metric) {
            Some(e) => format_estimate(&e, metric.is_rate()),
            None => "—".to_string(),
        },
    }
}

fn escape(text: &str) -> String {
    text.replace('|', "\\|")
}

/// The Markdown table of one experiment, with its caption, run list and claim checks.
pub fn render_markdown(experiment: &str, input: &TableInput<'_>) -> String {
    let lay = layout(experiment, input.configs);
    let p = input.params;
    let mut md = String::new();
    let _ = writeln!(md, "# {}\n", title(experiment, p));
    let _ = writeln!(
        md,
        "All numbers are over the **all-agent summed return** (the sum of every agent's episode \
         return). R_w is its mean over window w of {w} consecutive episodes. Max, mean and STD \
         are over the windows of the region: episodes >= {s} (0-based), or, for a run that never \
         reached episode {s}, its last third of episodes (see Runs). STD is the population STD \
         over windows; \"all episodes\" means over every window from episode 0. Our cells: \
         across-seed mean [95% percentile-bootstrap interval over seeds, {r} resamples, fixed \
         RNG seed]; \"(1 seed)\" marks a single-seed configuration, whose interval is a point. \
         Rates are against {BASELINE} of the same scenario and agent count: increase rate = \
         (mean_PC − mean_MADDPG) / |mean_MADDPG|, reduction rate = (std_MADDPG − std_PC) / \
         std_MADDPG, as percentages, with intervals from resampling both configurations' seeds \
         independently. Paper cells: the published value, then ✓ where it lies inside our 95% \
         interval and ✗ where it lies outside; n/a where the paper gives no value.\n",
        w = p.window,
        s = p.start_episode,
        r = input.resamples,
    );
    if !input.paper.is_some_and(PaperResults::has_values) {
        let _ = writeln!(
            md,
            "The paper's published values were not available: the paper columns read n/a until \
             they are filled in (experiments/paper_results.toml).\n"
        );
    }

    if let Some(source) = input.paper.and_then(|p| p.source.as_deref()) {
        let _ = writeln!(md, "Published values: {source}.\n");
    }
    if experiment == "table5" {
        let _ = writeln!(
            md,
            "The paper's rows \"MADDPG-3PC (w/ps)\" and \"MADDPG-3PC (wo/ps)\" are our \
             MADDPG-3PC (with target policy smoothing) and MADDPG-3PC wo/ps. The paper's Table 5 \
             prints only the two STDs: its mean cells read n/a.\n"
        );
    }
    if experiment == "table4" {
        let _ = writeln!(
            md,
            "Agents: the size of each scenario's main team (simple_spread N, simple_tag predators, \
             simple_adversary good agents), matched to the paper's printed count; the paper does \
             not say which team it counts.\n"
        );
    }

    let mut header = vec!["Scenario".to_string()];
    if lay.with_agents {
        header.push("Agents".into());
    }
    header.push("Metric (all-agent summed return)".into());
    for l in &lay.labels {
        header.push(format!("{} (ours)", escape(l)));
        header.push(format!("{} (paper)", escape(l)));
    }
    let _ = writeln!(md, "| {} |", header.join(" | "));
    let _ = writeln!(md, "|{}", "---|".repeat(header.len()));
    for (scenario, agents) in &lay.rows {
        for &metric in table_metrics(experiment) {
            let mut cells = vec![scenario.clone()];
            if lay.with_agents {
                cells.push(agents.map(|a| a.to_string()).unwrap_or_default());
            }
            cells.push(metric.title().to_string());
            for l in &lay.labels {
                let cfg = lay.find(scenario, *agents, l);
                let ours = if metric.is_rate() && l == BASELINE {
                    "—".to_string()
                } else {
                    our_cell(cfg, metric)
                };
                cells.push(ours);
                cells.push(paper_cell(
                    input.paper,
                    &key(experiment, scenario, *agents, l),
                    metric,
                    cfg,
                ));
            }
            let _ = writeln!(md, "| {} |", cells.join(" | "));
        }
    }

    let _ = writeln!(md, "\n## Runs\n");
    let _ = writeln!(
        md,
        "| Scenario | Agents | Label | Seeds | Unfinished runs | Region of max / mean / STD |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|");
    for c in &lay.configs {
        let seeds: Vec<String> = c.seeds.iter().map(i64::to_string).collect();
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} ({}) | {} | {} |",
            c.key.scenario,
            c.key.agents.map(|a| a.to_string()).unwrap_or_default(),
            escape(&c.key.label),
            c.n_seeds,
            seeds.join(", "),
            c.unfinished,
            c.region
        );
    }

    let stem = file_stem(experiment);
    let own: Vec<&String> = input
        .figures
        .iter()
        .filter(|f| f.ends_with(".png"))
        .filter(|f| {
            ["curves", "indicators", "diagnostics", "values", "eval"]
                .iter()
                .any(|k| f.starts_with(&format!("fig_{k}_{stem}_")))
                || **f == format!("fig_stats_{stem}.png")
        })
        .collect();
    if !own.is_empty() {
        let _ = writeln!(
            md,
            "\n## Figures\n\nReward curves (`fig_curves_*`, the paper's Figures 5, 7 and 8), task \
             indicators normalised to [0, 1] (`fig_indicators_*`, the paper's Figure 6), the \
             critic diagnostics of runs trained with `diagnostics` (`fig_diagnostics_*`: the \
             critics' disagreement, Q_mean, |y − Q_mean| and the spread of y from rounds.csv), the value \
             estimates of runs trained with `value_every` (`fig_values_*`: the bias of Q_mean \
             and of one critic against Monte-Carlo returns, its spread and the critics' \
             disagreement, from values.csv; both the mean over the agents the algorithm \
             trains), the returns of the periodic evaluations of runs trained with `eval_every` \
             (`fig_eval_*`, evaluations.csv) and the robust statistics of stats.md (`fig_stats_*`); each also as SVG.\n"
        );
        for f in own {
            let _ = writeln!(md, "![{f}]({f})\n");
        }
    }

    let _ = writeln!(
        md,
        "\n## The paper's claims\n\n\"supported\": every interval of the difference or rate \
         excludes 0 in the claimed direction; \"not supported\": one excludes 0 the other way; \
         \"inconclusive\": otherwise, or with one seed per configuration.\n"
    );
    let claims: Vec<&ClaimCheck> = input
        .claims
        .iter()
        .filter(|c| c.experiment == experiment)
        .collect();
    if claims.is_empty() {
        let _ = writeln!(md, "No claim can be checked with these configurations.");
    }
    for (scenario, agents) in &lay.rows {
        let lines: Vec<&&ClaimCheck> = claims
            .iter()
            .filter(|c| &c.scenario == scenario && c.agents == *agents)
            .collect();
        if lines.is_empty() {
            continue;
        }
        let heading = match agents {
            Some(a) => format!("{scenario}, {a} agents"),
            None => scenario.clone(),
        };
        let _ = writeln!(md, "### {heading}\n");
        for c in lines {
            let _ = writeln!(md, "- {}", c.line());
        }
        let _ = writeln!(md);
    }
    md
}

/// The CSV table of one experiment: a row per scenario (and agents) and metric; per label the
/// mean, interval ends, number of seeds, published value and whether it lies inside our interval
/// (`inside` / `outside`, empty without both). Rates are fractions.
pub fn render_csv(experiment: &str, input: &TableInput<'_>) -> Result<String, csv::Error> {
    let lay = layout(experiment, input.configs);
    let mut w = csv::Writer::from_writer(Vec::new());
    let mut header = vec![
        "scenario".to_string(),
        "agents".to_string(),
        "metric (all-agent summed return)".to_string(),
    ];
    for l in &lay.labels {
        for part in ["mean", "lo", "hi", "seeds", "paper", "paper_inside"] {
            header.push(format!("{l} {part}"));
        }
    }
    w.write_record(&header)?;
    let num = |v: Option<f64>| v.map(|x| x.to_string()).unwrap_or_default();
    for (scenario, agents) in &lay.rows {
        for &metric in table_metrics(experiment) {
            let mut row = vec![
                scenario.clone(),
                agents.map(|a| a.to_string()).unwrap_or_default(),
                metric.name().to_string(),
            ];
            for l in &lay.labels {
                let cfg = lay.find(scenario, *agents, l);
                let est = cfg.and_then(|c| c.get(metric));
                row.push(num(est.map(|e| e.value)));
                row.push(num(est.map(|e| e.lo)));
                row.push(num(est.map(|e| e.hi)));
                row.push(est.map(|e| e.n.to_string()).unwrap_or_default());
                let k = key(experiment, scenario, *agents, l);
                let published = input.paper.and_then(|p| p.value(&k, metric));
                row.push(num(published));
                row.push(match (published, est) {
                    (Some(v), Some(e)) if inside(v, &e) => "inside".to_string(),
                    (Some(_), Some(_)) => "outside".to_string(),
                    _ => String::new(),
                });
            }
            w.write_record(&row)?;
        }
    }
    let bytes = w.into_inner().map_err(|e| e.into_error())?;
    Ok(String::from_utf8_lossy(&bytes).into_owned())
}

/// The experiments present in the configurations, in order.
pub fn experiments(configs: &[ConfigMetrics]) -> Vec<String> {
    let mut names: Vec<String> = Vec::new();
    for c in configs {
        if !names.contains(&c.key.experiment) {
            names.push(c.key.experiment.clone());
        }
    }
    names.sort();
    names
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::configs::SeedValues;
    use crate::stats::Estimate;

    fn est(v: f64) -> Estimate {
        Estimate {
            value: v,
            lo: v - 1.0,
            hi: v + 1.0,
            n: 2,
            degenerate: false,
        }
    }

    fn config(label: &str, mean: f64) -> ConfigMetrics {
        ConfigMetrics {
            key: key("table5", "simple_tag", None, label),
            n_seeds: 2,
            seeds: vec![0, 1],
            unfinished: 0,
            region: "episodes >= 40000".into(),
            max: est(mean + 5.0),
            mean: est(mean),
            std: est(3.0),
            std_all: est(4.0),
            increase_rate: (label != BASELINE).then(|| est(0.1)),
            reduction_rate: None,
            reduction_rate_all: None,
            values: SeedValues::default(),
        }
    }

    #[test]
    fn paper_values_are_marked_inside_or_outside() {
        let configs = vec![config("MADDPG", 10.0), config("MADDPG-3PC", 20.0)];
        let paper = crate::paper::parse_paper_results(
            "[[table5]]\nscenario = \"simple_tag\"\nlabel = \"MADDPG\"\nmean = 10.5\n\
             [[table5]]\nscenario = \"simple_tag\"\nlabel = \"MADDPG-3PC (w/ps)\"\nmean = 25\n",
        )
        .unwrap();
        let params = MetricsParams::default();
        let input = TableInput {
            configs: &configs,
            claims: &[],
            paper: Some(&paper),
            params: &params,
            resamples: 100,
            figures: &[],
        };
        let md = render_markdown("table5", &input);
        assert!(md.contains(
            "| simple_tag | mean reward | 10.00 [9.00, 11.00] | 10.50 ✓ | 20.00 [19.00, 21.00] | \
             25.00 ✗ |"
        ));
        let csv = render_csv("table5", &input).unwrap();
        let first = csv.lines().nth(1).unwrap();
        assert_eq!(
            first,
            "simple_tag,,mean,10,9,11,2,10.5,inside,20,19,21,2,25,outside"
        );
    }

    #[test]
    fn stems_and_metrics() {
        assert_eq!(file_stem("table3"), "table3");
        assert_eq!(file_stem("my exp/1"), "my_exp_1");
        assert_eq!(file_stem(""), "runs");
        assert_eq!(table_metrics("table5").len(), 3);
    }

    #[test]
    fn markdown_layout() {
        let configs = vec![config("MADDPG-3PC", 20.0), config("MADDPG", 10.0)];
        let params = MetricsParams::default();
        let input = TableInput {
            configs: &configs,
            claims: &[],
            paper: None,
            params: &params,
            resamples: 100,
            figures: &[],
        };
        let md = render_markdown("table5", &input);
        assert!(md.starts_with("# Table 5"));
        assert!(md.contains("all-agent summed return"));
        let header = md.lines().find(|l| l.starts_with("| Scenario")).unwrap();
        assert_eq!(
            header,
            "| Scenario | Metric (all-agent summed return) | MADDPG (ours) | MADDPG (paper) | \
             MADDPG-3PC (ours) | MADDPG-3PC (paper) |"
        );
        assert!(md.contains(
            "| simple_tag | mean reward | 10.00 [9.00, 11.00] | n/a | 20.00 [19.00, 21.00] | n/a |"
        ));
        assert!(md.contains("were not available"));
        let csv = render_csv("table5", &input).unwrap();
        let first = csv.lines().nth(1).unwrap();
        assert_eq!(first, "simple_tag,,mean,10,9,11,2,,,20,19,21,2,,");
    }
}
