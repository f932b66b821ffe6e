//! `episodes.csv`: one row per episode — the all-agent return, each agent's and each team's
//! return, and the task indicators — appended as the run goes and cut back to the last
//! checkpoint when it resumes.

use std::fs::{File, OpenOptions};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use anyhow::bail;

use crate::run::files;
use crate::tracked_env::EpisodeIndicators;

/// Column names of episodes.csv for these agents, with the particle environments' task
/// indicators.
pub fn header(agents: &[String], adversary: &[bool]) -> String {
    header_with(agents, adversary, &INDICATORS.map(String::from))
}

/// Column names of episodes.csv for these agents, with these columns after the returns.
pub fn header_with(agents: &[String], adversary: &[bool], indicators: &[String]) -> String {
    let mut cols = vec!["episode".to_string(), "return_all".to_string()];
    for a in agents {
        cols.push(format!("return_{}", column_safe(a)));
    }
    if adversary.iter().any(|&a| a) {
        cols.push("return_adversaries".into());
    }
    if adversary.iter().any(|&a| !a) {
        cols.push("return_good".into());
    }
    cols.extend(indicators.iter().cloned());
    cols.join(",")
}

/// The task indicators' columns, the last of a row.
pub const INDICATORS: [&str; 4] = ["collisions", "occupied_landmarks", "captures", "min_dist"];

/// An agent name as a column suffix (`agent 0` → `agent_0`).
pub fn column_safe(name: &str) -> String {
    name.chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .collect()
}

/// The name of an agent's team, as the team columns have it (`return_adversaries`,
/// `return_good`).
pub fn team_name(adversary: bool) -> &'static str {
    if adversary {
        "adversaries"
    } else {
        "good"
    }
}

/// Each team's return (summed over its agents), adversaries first.
pub fn team_returns(returns: &[f64], adversary: &[bool]) -> Vec<(String, f64)> {
    let mut teams = Vec::new();
    for want in [true, false] {
        let name = team_name(want);
        if adversary.contains(&want) {
            let s: f64 = returns
                .iter()
                .zip(adversary)
                .filter(|(_, &a)| a == want)
                .map(|(r, _)| r)
                .sum();
            teams.push((name.to_string(), s));
        }
    }
    teams
}

/// What a row says after its episode number: one episode's returns and task indicators
/// (episodes.csv), or their means over several (evaluations.csv).
#[derive(Clone, Debug, PartialEq)]
pub struct RowValues {
    /// The all-agent summed return.
    pub total: f64,
    /// Each agent's return.
    pub agents: Vec<f64>,
    /// The task indicators, in the order of the header ([`INDICATORS`] for the particle
    /// environments).
    pub indicators: Vec<f64>,
}

impl RowValues {
    /// One training episode's values.
    pub fn of_episode(total: f64, agent_returns: &[f64], ind: &EpisodeIndicators) -> RowValues {
        RowValues {
            total,
            agents: agent_returns.to_vec(),
            indicators: ind.values(),
        }
    }

    /// The means of several rows' values (the team returns of a row of means are the sums of
    /// its agents' means).
    pub fn mean(rows: &[RowValues]) -> RowValues {
        let n = rows.len().max(1) as f64;
        let mean = |f: &dyn Fn(&RowValues) -> f64| rows.iter().map(f).sum::<f64>() / n;
        let agents = rows.first().map_or(0, |r| r.agents.len());
        RowValues {
            total: mean(&|r| r.total),
            agents: (0..agents).map(|i| mean(&|r| r.agents[i])).collect(),
            indicators: (0..rows.first().map_or(0, |r| r.indicators.len()))
                .map(|k| mean(&|r| r.indicators[k]))
                .collect(),
        }
    }
}

/// One row (with its newline).
pub fn row(episode: usize, values: &RowValues, adversary: &[bool]) -> String {
    let mut row = format!("{episode},{}", values.total);
    for r in &values.agents {
        row.push_str(&format!(",{r}"));
    }
    for (_, r) in team_returns(&values.agents, adversary) {
        row.push_str(&format!(",{r}"));
    }
    for x in &values.indicators {
        row.push_str(&format!(",{x}"));
    }
    row.push('\n');
    row
}

/// A row of a per-agent log (rounds.csv, values.csv): `leading` (the cells before the values,
/// joined by commas), then each value (an empty cell for `None`), ended by a newline. Each value
/// present is also pushed onto `scalars` as the TensorBoard tag `<tag_prefix>/<column>`.
pub fn agent_row(
    leading: &str,
    values: impl Iterator<Item = (String, Option<f64>)>,
    tag_prefix: &str,
    scalars: &mut Vec<(String, f32)>,
) -> String {
    let mut row = leading.to_string();
    for (column, v) in values {
        row.push(',');
        if let Some(v) = v {
            row.push_str(&v.to_string());
            scalars.push((format!("{tag_prefix}/{column}"), v as f32));
        }
    }
    row.push('\n');
    row
}

/// The number of complete rows below the header, or `None` where the file does not exist.
pub fn complete_rows(path: &Path) -> anyhow::Result<Option<usize>> {
    match std::fs::read_to_string(path) {
        Ok(text) => Ok(Some(
            text.split_inclusive('\n')
                .skip(1)
                .filter(|l| l.ends_with('\n'))
                .count(),
        )),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => bail!("cannot read {}: {e}", path.display()),
    }
}

/// The number of complete rows at the start of the log at `path` whose episode (the first
/// column) is below `episodes`: the rows of a log written every few episodes (evaluations.csv)
/// that a checkpoint at `episodes` covers. 0 where the file does not exist.
pub fn rows_before(path: &Path, episodes: usize) -> anyhow::Result<usize> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(0),
        Err(e) => bail!("cannot read {}: {e}", path.display()),
    };
    Ok(text
        .split_inclusive('\n')
        .skip(1)
        .take_while(|l| {
            let episode = l.split(',').next().and_then(|e| e.parse::<usize>().ok());
            l.ends_with('\n') && episode.is_some_and(|e| e < episodes)
        })
        .count())
}

/// The log of a run, open for appending.
pub struct CsvLog {
    path: PathBuf,
    writer: BufWriter<File>,
}

impl CsvLog {
    /// Opens `path` keeping the header and the first `rows` rows (a killed run may have
    /// logged episodes after its last checkpoint, or half a line); creates it if needed.
    pub fn open(path: &Path, header: &str, rows: usize) -> anyhow::Result<CsvLog> {
        let text = match std::fs::read_to_string(path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => String::new(),
            Err(e) => bail!("cannot read {}: {e}", path.display()),
        };
        let mut lines = text.split_inclusive('\n');
        let mut kept = String::new();
        match lines.next() {
            Some(h) if h.trim_end() == header => kept.push_str(h),
            Some(_) if rows > 0 => bail!(
                "{} has an unexpected header; it does not belong to this run",
                path.display()
            ),
            _ => {
                kept.push_str(header);
                kept.push('\n');
            }
        }
        let mut n = 0;
        for l in lines.take(rows) {
            if !l.ends_with('\n') {
                break;
            }
            kept.push_str(l);
            n += 1;
        }
        if n < rows {
            bail!(
                "{} has {n} complete rows but the checkpoint has {rows} episodes",
                path.display()
            );
        }
        if kept != text {
            files::write_atomic(path, kept.as_bytes())?;
        }
        let file = OpenOptions::new()
            .append(true)
            .open(path)
            .map_err(|e| anyhow::anyhow!("cannot open {}: {e}", path.display()))?;
        Ok(CsvLog {
            path: path.to_path_buf(),
            writer: BufWriter::new(file),
        })
    }

    /// Appends one row.
    pub fn append(&mut self, row: &str) -> anyhow::Result<()> {
        self.writer
            .write_all(row.as_bytes())
            .map_err(|e| anyhow::anyhow!("cannot write {}: {e}", self.path.display()))
    }

    /// Flushes and syncs what was appended (before a checkpoint that counts those rows).
    pub fn sync(&mut self) -> anyhow::Result<()> {
        self.writer
            .flush()
            .and_then(|_| self.writer.get_ref().sync_data())
            .map_err(|e| anyhow::anyhow!("cannot write {}: {e}", self.path.display()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_and_rows_agree() {
        let agents = ["adversary_0".to_string(), "agent 0".to_string()];
        let h = header(&agents, &[true, false]);
        assert_eq!(h, "episode,return_all,return_adversary_0,return_agent_0,return_adversaries,return_good,collisions,occupied_landmarks,captures,min_dist");
        let ind = EpisodeIndicators {
            collisions: 3,
            captures: 1,
            occupied_sum: 5,
            min_dist_sum: 2.5,
            steps: 5,
        };
        let values = RowValues::of_episode(0.5, &[-1.0, 1.5], &ind);
        let r = row(7, &values, &[true, false]);
        assert_eq!(r, "7,0.5,-1,1.5,-1,1.5,3,1,1,0.5\n");
        let mean = RowValues::mean(&[
            values.clone(),
            RowValues::of_episode(1.5, &[0.0, 1.5], &ind),
        ]);
        assert_eq!(
            row(8, &mean, &[true, false]),
            "8,1,-0.5,1.5,-0.5,1.5,3,1,1,0.5\n"
        );
        assert_eq!(h.split(',').count(), r.trim_end().split(',').count());
    }

    #[test]
    fn open_keeps_complete_rows_and_refuses_too_few() {
        let dir = std::env::temp_dir().join(format!("pcmarl-csv-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("episodes.csv");
        std::fs::write(&p, "h\n0,1\n1,2\n2,3").unwrap();
        assert_eq!(complete_rows(&p).unwrap(), Some(2));
        assert_eq!(
            [0, 1, 2, 3].map(|e| rows_before(&p, e).unwrap()),
            [0, 1, 2, 2]
        );
        let mut log = CsvLog::open(&p, "h", 1).unwrap();
        log.append("1,5\n").unwrap();
        log.sync().unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "h\n0,1\n1,5\n");
        assert!(CsvLog::open(&p, "h", 3).is_err());
        assert!(CsvLog::open(&p, "other", 1).is_err());
        std::fs::remove_dir_all(&dir).unwrap();
        assert_eq!(complete_rows(&p).unwrap(), None);
    }
}
