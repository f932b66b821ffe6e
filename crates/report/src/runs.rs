//! Finding and reading training-run directories (`config.toml` + `episodes.csv`).

use std::fmt;
use std::fs;
use std::path::{Path, PathBuf};

use crate::error::ReportError;

/// The keys of a run's `config.toml` that the report uses.
#[derive(Debug, Clone, PartialEq)]
pub struct RunConfig {
    /// Experiment name (e.g. `table3`); `""` when absent.
    pub experiment: String,
    /// Algorithm variant (e.g. `MADDPG`, `MADDPG-3PC`, `MADDPG-3PC wo/ps`).
    pub label: String,
    /// Scenario name (e.g. `simple_spread`).
    pub scenario: String,
    /// Main team size (Table 4), when given.
    pub agents: Option<i64>,
    /// Random seed, when given.
    pub seed: Option<i64>,
    /// Planned number of episodes, when given.
    pub episodes: Option<i64>,
}

/// A per-episode task indicator column of `episodes.csv`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Indicator {
    /// Collisions, summed over the episode's steps.
    Collisions,
    /// Occupied landmarks, mean over steps.
    OccupiedLandmarks,
    /// Captures, summed over the episode's steps.
    Captures,
    /// Minimal distance, mean over steps.
    MinDist,
}

impl Indicator {
    /// All indicators, in column order.
    pub const ALL: [Indicator; 4] = [
        Indicator::Collisions,
        Indicator::OccupiedLandmarks,
        Indicator::Captures,
        Indicator::MinDist,
    ];

    /// The CSV column name.
    pub fn column(self) -> &'static str {
        match self {
            Indicator::Collisions => "collisions",
            Indicator::OccupiedLandmarks => "occupied_landmarks",
            Indicator::Captures => "captures",
            Indicator::MinDist => "min_dist",
        }
    }
}

impl fmt::Display for Indicator {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.column())
    }
}

/// The columns of `episodes.csv` that the report uses, one entry per finished episode.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct EpisodeLog {
    /// 0-based episode numbers: 0, 1, 2, … (checked when read).
    pub episode: Vec<u64>,
    /// All-agent summed return of each episode.
    pub return_all: Vec<f64>,
    /// The team-return columns present in the file (`return_good`, `return_adversary`, …).
    pub teams: Vec<(String, Vec<f64>)>,
    /// The indicator columns present in the file.
    pub indicators: Vec<(Indicator, Vec<f64>)>,
}

impl EpisodeLog {
    /// Number of episodes logged.
    pub fn len(&self) -> usize {
        self.episode.len()
    }

    /// Whether no episode is logged.
    pub fn is_empty(&self) -> bool {
        self.episode.is_empty()
    }

    /// The values of one indicator, if its column is present.
    pub fn indicator(&self, which: Indicator) -> Option<&[f64]> {
        self.indicators
            .iter()
            .find(|(i, _)| *i == which)
            .map(|(_, v)| v.as_slice())
    }
}

/// One training run: its directory, configuration and episode log.
#[derive(Debug, Clone, PartialEq)]
pub struct Run {
    /// The run directory.
    pub dir: PathBuf,
    /// The configuration keys the report uses.
    pub config: RunConfig,
    /// The episode log.
    pub log: EpisodeLog,
}

impl Run {
    /// Whether the run logged all its planned episodes (true when the plan is unknown).
    pub fn finished(&self) -> bool {
        self.config
            .episodes
            .is_none_or(|planned| self.log.len() as i64 >= planned)
    }
}

/// Every directory under `root` (itself included, at any depth) holding both `config.toml` and
/// `episodes.csv`, sorted by path. Symbolic links are not followed.
pub fn find_run_dirs(root: &Path) -> Result<Vec<PathBuf>, ReportError> {
    let meta = fs::metadata(root).map_err(|e| ReportError::io(root, e))?;
    if !meta.is_dir() {
        return Err(ReportError::io(
            root,
            std::io::Error::new(std::io::ErrorKind::NotADirectory, "not a directory"),
        ));
    }
    let mut found = Vec::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(dir) = stack.pop() {
        if dir.join("config.toml").is_file() && dir.join("episodes.csv").is_file() {
            found.push(dir.clone());
        }
        let entries = fs::read_dir(&dir).map_err(|e| ReportError::io(&dir, e))?;
        for entry in entries {
            let entry = entry.map_err(|e| ReportError::io(&dir, e))?;
            let kind = entry
                .file_type()
                .map_err(|e| ReportError::io(entry.path(), e))?;
            if kind.is_dir() {
                stack.push(entry.path());
            }
        }
    }
    found.sort();
    Ok(found)
}

/// Reads every run under `root`; an error if there is none.
pub fn load_runs(root: &Path) -> Result<Vec<Run>, ReportError> {
    let dirs = find_run_dirs(root)?;
    if dirs.is_empty() {
        return Err(ReportError::NoRuns {
            dir: root.to_path_buf(),
        });
    }
    dirs.iter().map(|d| load_run(d)).collect()
}

/// Reads one run directory.
pub fn load_run(dir: &Path) -> Result<Run, ReportError> {
    let config = read_config(&dir.join("config.toml"))?;
    let log = read_episodes(&dir.join("episodes.csv"))?;
    Ok(Run {
        dir: dir.to_path_buf(),
        config,
        log,
    })
}

/// Reads the keys the report uses from a run's `config.toml`; other keys are ignored.
///
/// An empty `label` is resolved as the trainer does: from `summary.json` beside the config if
/// it names one, else from `algorithm` (`maddpg-pc` with `critics` and `smoothing`,
/// `maddpg-3pc`, `maddpg-3pc-wo-ps`, or any other name upper-cased).
pub fn read_config(path: &Path) -> Result<RunConfig, ReportError> {
    let text = fs::read_to_string(path).map_err(|e| ReportError::io(path, e))?;
    let summary_label = path
        .parent()
        .and_then(|dir| fs::read_to_string(dir.join("summary.json")).ok())
        .and_then(|s| serde_json::from_str::<serde_json::Value>(&s).ok())
        .and_then(|v| v.get("label")?.as_str().map(str::to_string))
        .filter(|l| !l.is_empty());
    parse_config(&text, summary_label).map_err(|message| ReportError::Config {
        path: path.to_path_buf(),
        message,
    })
}

/// The label the trainer derives from `algorithm`, `critics` and `smoothing`.
fn derived_label(table: &toml::Table) -> Option<String> {
    let algorithm = table.get("algorithm")?.as_str()?.to_ascii_lowercase();
    let pc = |critics: i64, smoothing: bool| {
        format!(
            "MADDPG-{critics}PC{}",
            if smoothing { "" } else { " wo/ps" }
        )
    };
    if algorithm == "maddpg-pc" {
        let critics = table.get("critics")?.as_integer()?;
        let smoothing = table.get("smoothing")?.as_bool()?;
        return Some(pc(critics, smoothing));
    }
    if let Some(rest) = algorithm.strip_prefix("maddpg-") {
        let (count, tail) = rest.split_once("pc").unwrap_or(("", ""));
        if let Ok(critics) = count.parse::<i64>() {
            match tail {
                "" => return Some(pc(critics, true)),
                "-wo-ps" => return Some(pc(critics, false)),
                _ => {}
            }
        }
    }
    Some(algorithm.to_uppercase())
}

fn parse_config(text: &str, summary_label: Option<String>) -> Result<RunConfig, String> {
    let table: toml::Table = text
        .parse()
        .map_err(|e: toml::de::Error| format!("not valid TOML: {}", e.message()))?;
    let string = |key: &str| -> Result<Option<String>, String> {
        match table.get(key) {
            None => Ok(None),
            Some(toml::Value::String(s)) => Ok(Some(s.clone())),
            Some(other) => Err(format!(
                "key `{key}` must be a string, found {}",
                other.type_str()
            )),
        }
    };
    let integer = |key: &str| -> Result<Option<i64>, String> {
        match table.get(key) {
            None => Ok(None),
            Some(toml::Value::Integer(i)) => Ok(Some(*i)),
            Some(other) => Err(format!(
                "key `{key}` must be an integer, found {}",
                other.type_str()
            )),
        }
    };
    let required = |key: &str| -> Result<String, String> {
        string(key)?.ok_or_else(|| format!("missing required key `{key}`"))
    };
    let mut label = required("label")?;
    if label.is_empty() {
        label = summary_label
            .or_else(|| derived_label(&table))
            .ok_or("key `label` is empty and no label can be derived (no summary.json label, no `algorithm`)")?;
    }
    Ok(RunConfig {
        experiment: string("experiment")?.unwrap_or_default(),
        label,
        scenario: required("scenario")?,
        agents: integer("agents")?,
        seed: integer("seed")?,
        episodes: integer("episodes")?,
    })
}

/// Reads `episode`, `return_all` and the indicator columns of an `episodes.csv`.
pub fn read_episodes(path: &Path) -> Result<EpisodeLog, ReportError> {
    let file = fs::File::open(path).map_err(|e| ReportError::io(path, e))?;
    parse_episodes(file).map_err(|(line, message)| ReportError::Csv {
        path: path.to_path_buf(),
        line,
        message,
    })
}

fn csv_line(e: &csv::Error) -> u64 {
    e.position().map_or(0, |p| p.line())
}

/// Parses a log; a malformed final line without a newline (a row still being written) is
/// dropped.
fn parse_episodes(mut input: impl std::io::Read) -> Result<EpisodeLog, (u64, String)> {
    let mut text = String::new();
    input
        .read_to_string(&mut text)
        .map_err(|e| (0, format!("cannot read: {e}")))?;
    match parse_complete(text.as_bytes()) {
        Err((line, _))
            if !text.ends_with('\n') && line as usize == text.lines().count() && line > 1 =>
        {
            let cut = text.rfind('\n').map_or(0, |i| i + 1);
            parse_complete(&text.as_bytes()[..cut])
        }
        other => other,
    }
}

fn parse_complete(input: &[u8]) -> Result<EpisodeLog, (u64, String)> {
    let mut reader = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .from_reader(input);
    let headers = reader
        .headers()
        .map_err(|e| (csv_line(&e).max(1), e.to_string()))?
        .clone();
    if headers.is_empty() || headers.iter().all(str::is_empty) {
        return Err((1, "empty file: no header line".to_string()));
    }
    let column = |name: &str| headers.iter().position(|h| h == name);
    let episode_col = column("episode").ok_or((1, "no `episode` column".to_string()))?;
    let return_col = column("return_all").ok_or((1, "no `return_all` column".to_string()))?;
    let indicator_cols: Vec<(Indicator, usize)> = Indicator::ALL
        .iter()
        .filter_map(|&i| column(i.column()).map(|c| (i, c)))
        .collect();

    let team_cols: Vec<(String, usize)> = headers
        .iter()
        .enumerate()
        .filter(|(_, h)| is_team_column(h))
        .map(|(i, h)| (h.to_string(), i))
        .collect();
    let mut log = EpisodeLog {
        teams: team_cols
            .iter()
            .map(|(n, _)| (n.clone(), Vec::new()))
            .collect(),
        indicators: indicator_cols
            .iter()
            .map(|&(i, _)| (i, Vec::new()))
            .collect(),
        ..EpisodeLog::default()
    };
    for record in reader.records() {
        let record = record.map_err(|e| (csv_line(&e), e.to_string()))?;
        let line = record.position().map_or(0, |p| p.line());
        let field = |col: usize| record.get(col).unwrap_or("");
        let episode = parse_episode(field(episode_col)).map_err(|m| (line, m))?;
        check_follows(log.episode.last().copied(), episode).map_err(|m| (line, m))?;
        log.episode.push(episode);
        log.return_all
            .push(parse_number("return_all", field(return_col)).map_err(|m| (line, m))?);
        for ((name, col), (_, values)) in team_cols.iter().zip(log.teams.iter_mut()) {
            values.push(parse_number(name, field(*col)).map_err(|m| (line, m))?);
        }
        for ((ind, col), (_, values)) in indicator_cols.iter().zip(log.indicators.iter_mut()) {
            values.push(parse_number(ind.column(), field(*col)).map_err(|m| (line, m))?);
        }
    }
    Ok(log)
}

/// Episode numbers start at 0 and go up by one: a log with a row lost, repeated or moved is
/// refused, not reported as a shorter run.
fn check_follows(last: Option<u64>, episode: u64) -> Result<(), String> {
    let fix = "a row was lost, repeated or moved; restore the file from a copy or retrain the run";
    match last {
        None if episode != 0 => Err(format!("the first episode is {episode}, not 0: {fix}")),
        Some(last) if last.checked_add(1) != Some(episode) => Err(format!(
            "episode {episode} does not follow episode {last} (each row's episode is the \
             previous one plus 1): {fix}"
        )),
        _ => Ok(()),
    }
}

fn parse_episode(text: &str) -> Result<u64, String> {
    text.parse::<u64>()
        .map_err(|_| format!("column `episode`: `{text}` is not a non-negative integer"))
}

fn parse_number(column: &str, text: &str) -> Result<f64, String> {
    let v = text
        .parse::<f64>()
        .map_err(|_| format!("column `{column}`: `{text}` is not a number"))?;
    if !v.is_finite() {
        return Err(format!(
            "column `{column}`: `{text}` is not a finite number; a diverged run cannot be reported (retrain it, or move it out of the directory)"
        ));
    }
    Ok(v)
}

/// The team a run's algorithm trains, from its `config.toml`: `Some(true)` the adversaries
/// (the good agents are given another algorithm by `good`, as in predator–prey), `Some(false)`
/// the good agents (`adversaries` set, as in physical deception), `None` every agent (neither
/// or both set, or no readable config).
pub fn algorithm_team(dir: &Path) -> Option<bool> {
    let table: toml::Table = fs::read_to_string(dir.join("config.toml"))
        .ok()?
        .parse()
        .ok()?;
    let set = |key: &str| {
        table
            .get(key)
            .and_then(|v| v.as_str())
            .is_some_and(|s| !s.is_empty())
    };
    match (set("adversaries"), set("good")) {
        (false, true) => Some(true),
        (true, false) => Some(false),
        _ => None,
    }
}

/// One `(episode, value)` curve per asked column of a per-agent log.
pub type AgentCurves = Vec<Vec<(f64, f64)>>;

/// A run's per-agent log `file` (`rounds.csv`, `values.csv`: a row per logged episode and
/// agent, with `episode` and `team` columns) as one curve per name in `columns`: at each logged
/// episode, the mean over the agents of `team` (`Some(true)`: the adversaries; `None`: every
/// agent) with a finite value there. `None` where the file does not exist or has no `episode`
/// column; a log without a `team` column counts every agent.
pub fn agent_means(
    dir: &Path,
    file: &str,
    columns: &[&str],
    team: Option<bool>,
) -> Option<AgentCurves> {
    let text = fs::read_to_string(dir.join(file)).ok()?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next()?.split(',').collect();
    let at = |name: &str| header.iter().position(|c| *c == name);
    let episode = at("episode")?;
    let team_column = at("team");
    let columns: Vec<Option<usize>> = columns.iter().map(|c| at(c)).collect();
    let mut sums: Vec<std::collections::BTreeMap<u64, (f64, f64, usize)>> =
        vec![Default::default(); columns.len()];
    for line in lines {
        let fields: Vec<&str> = line.split(',').collect();
        let Some(ep) = fields.get(episode).and_then(|e| e.parse::<f64>().ok()) else {
            continue;
        };
        let of_team = match (team, team_column.and_then(|c| fields.get(c))) {
            (Some(adversaries), Some(name)) => (*name == "adversaries") == adversaries,
            _ => true,
        };
        if !of_team {
            continue;
        }
        for (k, col) in columns.iter().enumerate() {
            let v = col
                .and_then(|c| fields.get(c))
                .and_then(|f| f.parse::<f64>().ok())
                .filter(|v| v.is_finite());
            if let Some(v) = v {
                let e = sums[k].entry(ep.to_bits()).or_insert((ep, 0.0, 0));
                e.1 += v;
                e.2 += 1;
            }
        }
    }
    Some(
        sums.into_iter()
            .map(|m| m.into_values().map(|(x, s, n)| (x, s / n as f64)).collect())
            .collect(),
    )
}

/// Whether a column of `episodes.csv` is a team return (not the all-agent sum, not one agent's).
pub fn is_team_column(name: &str) -> bool {
    name.starts_with("return_") && name != "return_all" && !name.starts_with("return_agent_")
}

/// Where the runs of a report come from: what the advice of an error about them says.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Source<'a> {
    /// Run directories under this directory (with a kept `windows.csv`, maybe).
    Dirs(&'a Path),
    /// This file of a previous report.
    Report(&'a Path),
}

impl Source<'_> {
    /// What to do: for run directories, `fix` (a phrase ending in "move it" or the like)
    /// followed by "out of DIR"; for a previous report, rebuild it from its run directories.
    pub(crate) fn remedy(&self, fix: &str) -> String {
        match self {
            Source::Dirs(root) => format!("{fix} out of {}", root.display()),
            Source::Report(file) => format!(
                "{} holds the data as it was reported; fix the run directories and rebuild the \
                 report from them",
                file.display()
            ),
        }
    }

    /// What to do about one run that cannot be reported.
    pub(crate) fn remedy_one(&self) -> String {
        self.remedy("restore the run from a copy, retrain it, or move it")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn non_finite_values_are_refused_with_the_column() {
        for bad in ["NaN", "inf", "-inf"] {
            let e = parse_number("return_all", bad).unwrap_err();
            assert!(
                e.contains("return_all") && e.contains("not a finite number"),
                "{e}"
            );
        }
        assert_eq!(parse_number("x", "-1.5").unwrap(), -1.5);
    }

    #[test]
    fn config_keys_and_defaults() {
        let c = parse_config(
            "label = \"MADDPG-3PC\"\nscenario = \"simple_tag\"\nseed = 3\nlr = 0.01\n",
            None,
        )
        .unwrap();
        assert_eq!(c.experiment, "");
        assert_eq!(c.label, "MADDPG-3PC");
        assert_eq!(c.scenario, "simple_tag");
        assert_eq!((c.agents, c.seed, c.episodes), (None, Some(3), None));
    }

    #[test]
    fn config_errors_name_the_key() {
        let e = parse_config("scenario = \"simple_tag\"", None).unwrap_err();
        assert!(e.contains("`label`"), "{e}");
        let e = parse_config("label = \"MADDPG\"", None).unwrap_err();
        assert!(e.contains("`scenario`"), "{e}");
        let e =
            parse_config("label = \"MADDPG\"\nscenario = \"s\"\nseed = \"x\"", None).unwrap_err();
        assert!(e.contains("`seed`") && e.contains("integer"), "{e}");
        let e = parse_config("label = ", None).unwrap_err();
        assert!(e.contains("TOML"), "{e}");
    }

    #[test]
    fn empty_label_is_resolved_like_the_trainer() {
        let base = "label = \"\"\nscenario = \"simple_spread\"\n";
        let label = |extra: &str, summary: Option<&str>| {
            parse_config(&format!("{base}{extra}"), summary.map(String::from)).map(|c| c.label)
        };
        assert_eq!(label("", Some("MADDPG-2PC")).unwrap(), "MADDPG-2PC");
        assert_eq!(
            label(
                "algorithm = \"maddpg-pc\"\ncritics = 3\nsmoothing = false\n",
                None
            )
            .unwrap(),
            "MADDPG-3PC wo/ps"
        );
        assert_eq!(
            label("algorithm = \"maddpg-4pc\"\n", None).unwrap(),
            "MADDPG-4PC"
        );
        assert_eq!(
            label("algorithm = \"maddpg-3pc-wo-ps\"\n", None).unwrap(),
            "MADDPG-3PC wo/ps"
        );
        assert_eq!(label("algorithm = \"maddpg\"\n", None).unwrap(), "MADDPG");
        assert_eq!(label("algorithm = \"matd3\"\n", None).unwrap(), "MATD3");
        assert!(label("", None).unwrap_err().contains("`label`"));
    }

    #[test]
    fn an_unterminated_last_line_of_a_running_run_is_dropped() {
        let log = parse_episodes("episode,return_all\n0,1\n1,2\n2,".as_bytes()).unwrap();
        assert_eq!(log.episode, vec![0, 1]);
        let log = parse_episodes("episode,return_all\n0,1\n1,2".as_bytes()).unwrap();
        assert_eq!(log.episode, vec![0, 1]);
        assert_eq!(
            parse_episodes("episode,return_all\n0,1\n1,x\n".as_bytes())
                .unwrap_err()
                .0,
            3
        );
    }

    #[test]
    fn episodes_parse_with_optional_columns() {
        let text = "episode,return_all,return_agent_0,return_good,collisions,min_dist\n\
                    0,-10.5,-10.5,-10.5,2,0.5\n1,-9,-9,-9,1,0.25\n";
        let log = parse_episodes(text.as_bytes()).unwrap();
        assert_eq!(log.episode, vec![0, 1]);
        assert_eq!(log.return_all, vec![-10.5, -9.0]);
        assert_eq!(log.indicator(Indicator::Collisions), Some(&[2.0, 1.0][..]));
        assert_eq!(log.indicator(Indicator::MinDist), Some(&[0.5, 0.25][..]));
        assert_eq!(log.indicator(Indicator::Captures), None);
        assert_eq!(
            log.teams,
            vec![("return_good".to_string(), vec![-10.5, -9.0])]
        );
    }

    #[test]
    fn episode_errors_name_the_line() {
        let bad_number = "episode,return_all\n0,1\n1,abc\n";
        let (line, msg) = parse_episodes(bad_number.as_bytes()).unwrap_err();
        assert_eq!(line, 3);
        assert!(msg.contains("return_all") && msg.contains("abc"), "{msg}");

        let ragged = "episode,return_all\n0,1\n1\n";
        let (line, _) = parse_episodes(ragged.as_bytes()).unwrap_err();
        assert_eq!(line, 3);

        let (line, msg) = parse_episodes("episode,x\n0,1\n".as_bytes()).unwrap_err();
        assert_eq!(line, 1);
        assert!(msg.contains("return_all"), "{msg}");

        let (line, msg) = parse_episodes("episode,return_all\n0,1\n0,2\n".as_bytes()).unwrap_err();
        assert_eq!(line, 3);
        assert!(msg.contains("follow"), "{msg}");

        assert_eq!(parse_episodes("".as_bytes()).unwrap_err().0, 1);
    }
}
