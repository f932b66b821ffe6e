//! The machine-readable outputs: `metrics_runs.csv` (which a report can also be rebuilt from),
//! `metrics_configs.csv`, `metrics_configs.json` and `claims.csv`.

use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::claims::ClaimCheck;
use crate::configs::{ConfigMetrics, Metric, RunRecord};
use crate::error::ReportError;
use crate::files::{read_whole_csv, write_file};
use crate::stats::Estimate;

fn csv_bytes(path: &Path, rows: Vec<Vec<String>>) -> Result<Vec<u8>, ReportError> {
    let fail = |e: csv::Error| ReportError::io(path, std::io::Error::other(e.to_string()));
    let mut w = csv::Writer::from_writer(Vec::new());
    for row in rows {
        w.write_record(&row).map_err(fail)?;
    }
    w.into_inner()
        .map_err(|e| ReportError::io(path, e.into_error()))
}

fn opt<T: ToString>(v: Option<T>) -> String {
    v.map(|x| x.to_string()).unwrap_or_default()
}

/// Writes `metrics_runs.csv`: one row per run.
pub fn write_runs_csv(path: &Path, records: &[RunRecord]) -> Result<PathBuf, ReportError> {
    let mut rows = vec![[
        "experiment",
        "scenario",
        "agents",
        "label",
        "seed",
        "episodes_planned",
        "episodes_done",
        "finished",
        "region",
        "windows",
        "max",
        "mean",
        "std",
        "std_all",
        "dir",
    ]
    .map(String::from)
    .to_vec()];
    for r in records {
        let m = r.metrics.as_ref();
        rows.push(vec![
            r.key.experiment.clone(),
            r.key.scenario.clone(),
            opt(r.key.agents),
            r.key.label.clone(),
            opt(r.seed),
            opt(r.episodes_planned),
            r.episodes_done.to_string(),
            r.finished.to_string(),
            opt(m.map(|m| m.region)),
            opt(m.map(|m| m.windows)),
            opt(m.map(|m| m.max)),
            opt(m.map(|m| m.mean)),
            opt(m.map(|m| m.std)),
            opt(m.map(|m| m.std_all)),
            r.dir.display().to_string(),
        ]);
    }
    write_file(path, &csv_bytes(path, rows)?)?;
    Ok(path.to_path_buf())
}

/// Parses a region as [`crate::metrics::Region`]'s `Display` writes it.
pub fn parse_region(text: &str) -> Option<crate::metrics::Region> {
    use crate::metrics::Region;
    if let Some(rest) = text.strip_prefix("episodes >= ") {
        return Some(Region::After {
            start: rest.parse().ok()?,
        });
    }
    let rest = text
        .strip_prefix("last third (episodes >= ")?
        .strip_suffix(')')?;
    let (start, of) = rest.split_once(" of ")?;
    Some(Region::LastThird {
        start: start.parse().ok()?,
        of: of.parse().ok()?,
    })
}

/// Reads a `metrics_runs.csv` written by [`write_runs_csv`] back into run records.
pub fn read_runs_csv(path: &Path) -> Result<Vec<RunRecord>, ReportError> {
    let text = read_whole_csv(path)?;
    parse_runs_csv(&text).map_err(|(line, message)| ReportError::Csv {
        path: path.to_path_buf(),
        line,
        message,
    })
}

fn parse_runs_csv(text: &str) -> Result<Vec<RunRecord>, (u64, String)> {
    use crate::configs::ConfigKey;
    use crate::metrics::RunMetrics;
    let mut reader = csv::Reader::from_reader(text.as_bytes());
    let headers = reader.headers().map_err(|e| (1, e.to_string()))?.clone();
    let names = [
        "experiment",
        "scenario",
        "agents",
        "label",
        "seed",
        "episodes_planned",
        "episodes_done",
        "finished",
        "region",
        "windows",
        "max",
        "mean",
        "std",
        "std_all",
        "dir",
    ];
    let cols: Vec<usize> = names
        .iter()
        .map(|n| {
            headers
                .iter()
                .position(|h| h == *n)
                .ok_or((1, format!("no `{n}` column")))
        })
        .collect::<Result<_, _>>()?;
    let mut records = Vec::new();
    for record in reader.records() {
        let record = record.map_err(|e| (e.position().map_or(0, |p| p.line()), e.to_string()))?;
        let line = record.position().map_or(0, |p| p.line());
        let field = |i: usize| record.get(cols[i]).unwrap_or("");
        let bad = |i: usize| {
            (
                line,
                format!("column `{}`: `{}` is not valid", names[i], field(i)),
            )
        };
        fn parsed<T: std::str::FromStr>(t: &str) -> Result<Option<T>, ()> {
            if t.is_empty() {
                Ok(None)
            } else {
                t.parse().map(Some).map_err(|_| ())
            }
        }
        let int = |i: usize| parsed::<i64>(field(i)).map_err(|_| bad(i));
        let num = |i: usize| {
            parsed::<f64>(field(i))
                .map_err(|_| bad(i))?
                .ok_or_else(|| bad(i))
        };
        let metrics = if field(8).is_empty() {
            None
        } else {
            Some(RunMetrics {
                region: parse_region(field(8)).ok_or_else(|| bad(8))?,
                windows: parsed::<usize>(field(9))
                    .map_err(|_| bad(9))?
                    .ok_or_else(|| bad(9))?,
                max: num(10)?,
                mean: num(11)?,
                std: num(12)?,
                std_all: num(13)?,
            })
        };
        records.push(RunRecord {
            key: ConfigKey {
                experiment: field(0).to_string(),
                scenario: field(1).to_string(),
                agents: int(2)?,
                label: field(3).to_string(),
            },
            seed: int(4)?,
            episodes_planned: int(5)?,
            episodes_done: parsed::<usize>(field(6))
                .map_err(|_| bad(6))?
                .ok_or_else(|| bad(6))?,
            finished: parsed::<bool>(field(7))
                .map_err(|_| bad(7))?
                .ok_or_else(|| bad(7))?,
            metrics,
            dir: PathBuf::from(field(14)),
        });
    }
    crate::configs::sort_records(&mut records);
    Ok(records)
}

/// Every per-configuration metric, in the order of the outputs.
pub(crate) const CONFIG_METRICS: [Metric; 7] = [
    Metric::Max,
    Metric::Mean,
    Metric::Std,
    Metric::StdAll,
    Metric::IncreaseRate,
    Metric::ReductionRate,
    Metric::ReductionRateAll,
];

/// Writes `metrics_configs.csv`: per configuration, each metric's mean and 95% interval.
pub fn write_configs_csv(path: &Path, configs: &[ConfigMetrics]) -> Result<PathBuf, ReportError> {
    let mut header: Vec<String> = [
        "experiment",
        "scenario",
        "agents",
        "label",
        "n_seeds",
        "seeds",
        "unfinished",
        "region",
    ]
    .map(String::from)
    .to_vec();
    for m in CONFIG_METRICS {
        for suffix in ["", "_lo", "_hi"] {
            header.push(format!("{}{suffix}", m.name()));
        }
    }
    let mut rows = vec![header];
    for c in configs {
        let seeds: Vec<String> = c.seeds.iter().map(i64::to_string).collect();
        let mut row = vec![
            c.key.experiment.clone(),
            c.key.scenario.clone(),
            opt(c.key.agents),
            c.key.label.clone(),
            c.n_seeds.to_string(),
            seeds.join(" "),
            c.unfinished.to_string(),
            c.region.clone(),
        ];
        for m in CONFIG_METRICS {
            let e = c.get(m);
            row.push(opt(e.map(|e| e.value)));
            row.push(opt(e.map(|e| e.lo)));
            row.push(opt(e.map(|e| e.hi)));
        }
        rows.push(row);
    }
    write_file(path, &csv_bytes(path, rows)?)?;
    Ok(path.to_path_buf())
}

#[derive(Serialize)]
struct ConfigsJson<'a> {
    quantity: &'static str,
    window: usize,
    start_episode: u64,
    confidence: f64,
    bootstrap_resamples: usize,
    std: &'static str,
    configurations: &'a [ConfigMetrics],
    claims: &'a [ClaimCheck],
}

/// Writes `metrics_configs.json`: the configurations, their per-seed values and the claims.
pub fn write_configs_json(
    path: &Path,
    configs: &[ConfigMetrics],
    claims: &[ClaimCheck],
    params: &crate::metrics::MetricsParams,
    resamples: usize,
) -> Result<PathBuf, ReportError> {
    let doc = ConfigsJson {
        quantity: "all-agent summed return",
        window: params.window,
        start_episode: params.start_episode,
        confidence: crate::stats::CONFIDENCE,
        bootstrap_resamples: resamples,
        std: "population",
        configurations: configs,
        claims,
    };
    let text = serde_json::to_string_pretty(&doc)
        .map_err(|e| ReportError::io(path, std::io::Error::other(e)))?;
    write_file(path, text.as_bytes())?;
    Ok(path.to_path_buf())
}

/// Writes `claims.csv`: one row per claim and group, with each piece of evidence.
pub fn write_claims_csv(path: &Path, claims: &[ClaimCheck]) -> Result<PathBuf, ReportError> {
    let mut rows = vec![[
        "experiment",
        "scenario",
        "agents",
        "claim",
        "statement",
        "verdict",
        "evidence",
        "value",
        "lo",
        "hi",
    ]
    .map(String::from)
    .to_vec()];
    for c in claims {
        for (what, e) in &c.evidence {
            let Estimate { value, lo, hi, .. } = *e;
            rows.push(vec![
                c.experiment.clone(),
                c.scenario.clone(),
                opt(c.agents),
                c.claim.letter().to_string(),
                c.statement.clone(),
                c.verdict.to_string(),
                what.clone(),
                value.to_string(),
                lo.to_string(),
                hi.to_string(),
            ]);
        }
    }
    write_file(path, &csv_bytes(path, rows)?)?;
    Ok(path.to_path_buf())
}
