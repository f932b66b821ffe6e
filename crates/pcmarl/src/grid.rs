//! Experiment grids (`pcmarl reproduce`): axes of config overrides × seeds, run in parallel and
//! resumable: finished runs are skipped, interrupted ones continue from their checkpoints, and a
//! run whose recorded config differs from what the grid now asks for is refused.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use anyhow::{bail, Context};
use serde::Deserialize;

use crate::config::TrainConfig;
use crate::run::{self, Outcome};

/// An experiment file.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Experiment {
    /// Name recorded in every run's `experiment` key (e.g. `table3`).
    pub name: String,
    /// What the grid reproduces.
    #[serde(default)]
    pub description: String,
    /// Config keys common to every run.
    #[serde(default)]
    pub defaults: toml::Table,
    /// The grid's axes; runs are their product.
    #[serde(rename = "axis")]
    pub axes: Vec<Axis>,
}

/// One axis of the grid.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Axis {
    /// Axis name (for messages).
    pub name: String,
    /// Its values: each an `id` (used in run directory names) and config keys.
    pub values: Vec<toml::Table>,
}

/// One planned run.
#[derive(Clone, Debug)]
pub struct PlannedRun {
    /// Directory name.
    pub name: String,
    /// Its config.
    pub config: TrainConfig,
}

impl Experiment {
    /// Reads an experiment file.
    pub fn load(path: &Path) -> anyhow::Result<Self> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read {}", path.display()))?;
        let exp: Experiment = toml::from_str(&text).map_err(|e| {
            anyhow::anyhow!(
                "in experiment {}: {}",
                path.display(),
                e.to_string().trim_end()
            )
        })?;
        exp.check_names()
            .map_err(|e| anyhow::anyhow!("in experiment {}: {e}", path.display()))?;
        Ok(exp)
    }

    /// Refuses an experiment `name`, axis ids or `[defaults]` keys that would leave the grid's
    /// directory or be overridden by it (see [`check_file_name`]).
    fn check_names(&self) -> anyhow::Result<()> {
        check_file_name("the experiment's `name`", &self.name)?;
        for axis in &self.axes {
            for v in &axis.values {
                if let Some(toml::Value::String(id)) = v.get("id") {
                    check_file_name(&format!("id {id:?} of axis `{}`", axis.name), id)?;
                }
                for key in ["experiment", "seed"] {
                    if v.contains_key(key) {
                        bail!("axis `{}` sets `{key}`, which the grid sets itself (`experiment` from the file's `name`, `seed` from --seeds); remove it", axis.name);
                    }
                }
            }
        }
        for key in ["experiment", "seed"] {
            if self.defaults.contains_key(key) {
                bail!("[defaults] sets `{key}`, which the grid sets itself (`experiment` from the file's `name`, `seed` from --seeds); remove it");
            }
        }
        Ok(())
    }

    /// Every run of the grid for seeds `1..=seeds`, with an optional episode budget override.
    pub fn plan(&self, seeds: u64, episodes: Option<usize>) -> anyhow::Result<Vec<PlannedRun>> {
        if self.axes.iter().any(|a| a.values.is_empty()) {
            bail!(
                "every axis of experiment {} needs at least one value",
                self.name
            );
        }
        let mut combos: Vec<(Vec<String>, toml::Table)> = vec![(Vec::new(), self.defaults.clone())];
        for axis in &self.axes {
            let mut seen = std::collections::BTreeSet::new();
            for v in &axis.values {
                if let Some(toml::Value::String(id)) = v.get("id") {
                    if !seen.insert(id.as_str()) {
                        bail!(
                            "axis `{}` of experiment {} has the id {id:?} twice; ids name run directories and must differ",
                            axis.name,
                            self.name
                        );
                    }
                }
            }
            let mut next = Vec::new();
            for (ids, table) in &combos {
                for v in &axis.values {
                    let mut t = table.clone();
                    let mut ids = ids.clone();
                    let id = match v.get("id") {
                        Some(toml::Value::String(s)) => s.clone(),
                        _ => bail!(
                            "a value of axis `{}` in experiment {} has no `id` string",
                            axis.name,
                            self.name
                        ),
                    };
                    ids.push(id);
                    for (k, val) in v.iter().filter(|(k, _)| k.as_str() != "id") {
                        t.insert(k.clone(), val.clone());
                    }
                    next.push((ids, t));
                }
            }
            combos = next;
        }
        let mut runs: Vec<PlannedRun> = Vec::new();
        let mut names: std::collections::BTreeMap<String, Vec<String>> = Default::default();
        for (ids, _) in &combos {
            if let Some(first) = names.insert(ids.join("-"), ids.clone()) {
                bail!(
                    "experiment {}: the values {:?} and {:?} of its axes both give the run name {:?}; ids joined with `-` must differ across the grid, so rename one of them",
                    self.name,
                    first,
                    ids,
                    ids.join("-")
                );
            }
        }
        for (ids, table) in combos {
            for seed in 1..=seeds {
                let mut t = table.clone();
                t.insert("experiment".into(), toml::Value::String(self.name.clone()));
                t.insert("seed".into(), toml::Value::Integer(seed as i64));
                if let Some(e) = episodes {
                    t.insert("episodes".into(), toml::Value::Integer(e as i64));
                    let every = t
                        .get("checkpoint_every")
                        .and_then(|v| v.as_integer())
                        .map_or(TrainConfig::default().checkpoint_every, |v| {
                            v.max(1) as usize
                        });
                    t.insert(
                        "checkpoint_every".into(),
                        toml::Value::Integer(every.min(e.max(1)) as i64),
                    );
                }
                let name = format!("{}-seed{seed}", ids.join("-"));
                let config: TrainConfig =
                    toml::Value::Table(t)
                        .try_into()
                        .map_err(|e: toml::de::Error| {
                            anyhow::anyhow!("run {name} of {}: {}", self.name, e.message())
                        })?;
                config
                    .validate()
                    .map_err(|e| anyhow::anyhow!("run {name} of experiment {}: {e}", self.name))?;
                runs.push(PlannedRun { name, config });
            }
        }
        Ok(runs)
    }
}

/// Refuses a name that goes into a file or directory name or a generated script: it must be
/// 1 to 100 characters of `A-Z a-z 0-9 . _ + -`, not starting with `.` or `-` (so no `/`, no
/// `..`, no absolute path, no newline, no shell syntax). `what` names the value in the message.
pub fn check_file_name(what: &str, name: &str) -> anyhow::Result<()> {
    let allowed = |c: char| c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '+' | '-');
    if name.is_empty()
        || name.len() > 100
        || name.starts_with(['.', '-'])
        || !name.chars().all(allowed)
    {
        bail!(
            "{what} is {name:?}; it names files and directories, so it must be 1 to 100 characters of letters, digits, `.`, `_`, `+` and `-`, not starting with `.` or `-`"
        );
    }
    Ok(())
}

/// What happened to each run.
#[derive(Debug, Default)]
pub struct GridOutcome {
    /// Runs already finished before this invocation.
    pub skipped: usize,
    /// Runs trained (started or resumed) to completion now.
    pub completed: usize,
    /// Runs another process is training now (each with the holder's description).
    pub busy: Vec<(String, String)>,
    /// Runs that failed, with their error.
    pub failed: Vec<(String, String)>,
    /// The signal that stopped the grid, if one did (every started run was checkpointed).
    pub interrupted: Option<i32>,
}

/// Where a planned run stands on disk.
#[derive(Clone, Debug, PartialEq)]
pub enum RunState {
    /// No directory, or one without a config.
    NotStarted,
    /// Trained up to this many episodes.
    Partial(usize),
    /// This many episodes logged but no checkpoint written yet (killed before the first one):
    /// the next call trains it again from episode 0, which gives the same results.
    Restarts(usize),
    /// Every episode logged and summarised.
    Finished,
}

/// Where `run` stands under `out`; a recorded config that differs from the planned one is an
/// error naming the keys and how to proceed.
pub fn state(out: &Path, run: &PlannedRun) -> anyhow::Result<RunState> {
    let dir = out.join(&run.name);
    let config_path = dir.join(run::CONFIG_FILE);
    if !config_path.is_file() {
        return Ok(RunState::NotStarted);
    }
    let recorded = TrainConfig::load(&config_path)?;
    if !recorded.same_run(&run.config) {
        bail!(
            "{} was made with other settings than the experiment now asks for ({}); to keep it, restore the experiment file; to train it anew, delete that directory; or give another --out",
            dir.display(),
            recorded.differences(&run.config, "the run directory", "in the experiment").join("; ")
        );
    }
    let rows = run::csv_log::complete_rows(&dir.join(run::EPISODES_FILE))?.unwrap_or(0);
    Ok(
        if dir.join(run::SUMMARY_FILE).exists() && rows >= run.config.episodes {
            RunState::Finished
        } else if rows > 0 && crate::checkpoint::find(&dir)?.is_none() {
            RunState::Restarts(rows)
        } else {
            RunState::Partial(rows)
        },
    )
}

/// Trains one planned run under `out` (starting or resuming it).
pub fn run_one(out: &Path, r: &PlannedRun, options: run::RunOptions) -> anyhow::Result<Outcome> {
    let dir: PathBuf = out.join(&r.name);
    match state(out, r)? {
        RunState::NotStarted => run::start(&r.config, &dir, options),
        _ => run::resume(&dir, options),
    }
}

/// Refuses `jobs` runs at a time when the largest `jobs` of `runs` together need more memory
/// than `available` (each run alone was checked when it was planned).
pub fn check_memory_of_jobs(
    runs: &[PlannedRun],
    jobs: usize,
    available: Option<u128>,
) -> anyhow::Result<()> {
    let Some(limit) = available else {
        return Ok(());
    };
    let mut needs = runs
        .iter()
        .map(|r| r.config.memory_need())
        .collect::<Result<Vec<u128>, _>>()?;
    needs.sort_unstable_by(|a, b| b.cmp(a));
    let at_once: u128 = needs.iter().take(jobs.max(1)).sum();
    if at_once <= limit {
        return Ok(());
    }
    let mut fit = 0;
    let mut sum = 0;
    for n in &needs {
        if sum + n > limit {
            break;
        }
        sum += n;
        fit += 1;
    }
    use crate::memory::Bytes;
    bail!(
        "{} runs at a time would need about {} of memory (the largest {} each) but this machine has {} available; use --jobs {}",
        jobs.min(needs.len()),
        Bytes(at_once),
        Bytes(needs[0]),
        Bytes(limit),
        fit.max(1)
    )
}

/// Runs every planned run under `out` with `jobs` runs at a time, each on `threads` threads
/// ([`run::RunOptions::threads`]).
pub fn run_grid(
    runs: &[PlannedRun],
    out: &Path,
    jobs: usize,
    threads: Option<usize>,
    show_progress: bool,
) -> anyhow::Result<GridOutcome> {
    check_memory_of_jobs(runs, jobs, crate::memory::available())?;
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let next = AtomicUsize::new(0);
    let outcome = Mutex::new(GridOutcome::default());
    let bar = if show_progress {
        let b = indicatif::ProgressBar::new(runs.len() as u64);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{bar:30} {pos}/{len} runs  elapsed {elapsed}  ETA {eta}  {msg}",
            )
            .expect("valid template"),
        );
        b
    } else {
        indicatif::ProgressBar::hidden()
    };
    std::thread::scope(|s| {
        for _ in 0..jobs.max(1) {
            s.spawn(|| loop {
                if crate::signals::requested().is_some() {
                    break;
                }
                let k = next.fetch_add(1, Ordering::SeqCst);
                let Some(r) = runs.get(k) else { break };
                if matches!(state(out, r), Ok(RunState::Finished)) {
                    outcome.lock().unwrap().skipped += 1;
                    bar.inc(1);
                    continue;
                }
                let options = run::RunOptions {
                    show_progress: false,
                    threads,
                };
                let result = run_one(out, r, options);
                let mut o = outcome.lock().unwrap();
                match result {
                    Ok(Outcome::Finished(_)) => o.completed += 1,
                    Ok(Outcome::AlreadyFinished(_)) => o.skipped += 1,
                    Ok(Outcome::Interrupted { signal, .. }) => o.interrupted = Some(signal),
                    Err(e) => match e.downcast_ref::<run::lock::Busy>() {
                        Some(b) => o.busy.push((r.name.clone(), b.holder.clone())),
                        None => o.failed.push((r.name.clone(), format!("{e:#}"))),
                    },
                }
                bar.set_message(r.name.clone());
                bar.inc(1);
            });
        }
    });
    bar.finish_and_clear();
    Ok(outcome.into_inner().unwrap())
}

#[cfg(test)]
mod tests {
    use super::*;

    const GRID: &str = r#"
name = "t"
[defaults]
episodes = 10
[[axis]]
name = "algorithm"
[[axis.values]]
id = "MADDPG"
algorithm = "maddpg"
[[axis.values]]
id = "PC"
algorithm = "maddpg-pc"
critics = 2
"#;

    #[test]
    fn a_grid_is_the_product_of_its_axes_and_seeds() {
        let exp: Experiment = toml::from_str(GRID).unwrap();
        let runs = exp.plan(2, None).unwrap();
        let names: Vec<&str> = runs.iter().map(|r| r.name.as_str()).collect();
        assert_eq!(
            names,
            ["MADDPG-seed1", "MADDPG-seed2", "PC-seed1", "PC-seed2"]
        );
        assert_eq!(runs[3].config.critics, 2);
        assert_eq!(runs[3].config.seed, 2);
        assert_eq!(runs[0].config.experiment, "t");
        let short = exp.plan(1, Some(5)).unwrap();
        assert_eq!(short[0].config.episodes, 5);
        assert_eq!(short[0].config.checkpoint_every, 5);
    }

    #[test]
    fn duplicate_ids_are_refused() {
        let text = GRID.replace("id = \"PC\"", "id = \"MADDPG\"");
        let exp: Experiment = toml::from_str(&text).unwrap();
        let e = exp.plan(1, None).unwrap_err().to_string();
        assert!(e.contains("\"MADDPG\" twice"), "{e}");
    }

    /// Defect 26 of the second probe: `--jobs J` started J runs whatever their memory.
    #[test]
    fn jobs_that_do_not_fit_in_memory_together_are_refused_with_a_count_that_does() {
        let exp: Experiment = toml::from_str(GRID).unwrap();
        let runs = exp.plan(2, None).unwrap();
        let one = runs
            .iter()
            .map(|r| r.config.memory_need().unwrap())
            .max()
            .unwrap();
        check_memory_of_jobs(&runs, 2, Some(2 * one + 1)).unwrap();
        let e = check_memory_of_jobs(&runs, 4, Some(2 * one + 1))
            .unwrap_err()
            .to_string();
        assert!(e.contains("4 runs at a time"), "{e}");
        assert!(e.contains("use --jobs 2"), "{e}");
        check_memory_of_jobs(&runs, 4, None).unwrap();
    }

    /// Defect 14, as a class: whatever an id holds, it is refused or its runs are direct
    /// children of `--out`.
    #[test]
    fn every_planned_run_is_a_direct_child_of_out_or_refused() {
        use proptest::prelude::*;
        proptest!(ProptestConfig::with_cases(200), |(id in "[a-z./~$ -]{0,8}")| {
            let text = format!(
                "name = \"t\"\n[defaults]\nepisodes = 5\n[[axis]]\nname = \"a\"\n[[axis.values]]\nid = {}\n",
                toml::Value::String(id.clone())
            );
            let planned = toml::from_str::<Experiment>(&text)
                .map_err(anyhow::Error::from)
                .and_then(|e| e.check_names().and_then(|_| e.plan(1, None)));
            if let Ok(runs) = planned {
                for r in runs {
                    let p = Path::new("/out").join(&r.name);
                    prop_assert_eq!(p.parent(), Some(Path::new("/out")));
                    prop_assert!(!r.name.starts_with('.'));
                    prop_assert!(r.name != ".." && !r.name.contains('/'));
                }
            }
        });
    }

    #[test]
    fn a_recorded_config_that_differs_is_refused_with_the_keys() {
        let out = std::env::temp_dir().join(format!("pcmarl-grid-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&out);
        let exp: Experiment = toml::from_str(GRID).unwrap();
        let runs = exp.plan(1, None).unwrap();
        assert_eq!(state(&out, &runs[0]).unwrap(), RunState::NotStarted);
        let dir = out.join(&runs[0].name);
        std::fs::create_dir_all(&dir).unwrap();
        let mut other = runs[0].config.clone();
        other.lr = 0.001;
        std::fs::write(dir.join(run::CONFIG_FILE), other.to_toml()).unwrap();
        let e = state(&out, &runs[0]).unwrap_err().to_string();
        assert!(
            e.contains("`lr` is 0.001 in the run directory, 0.01 in the experiment"),
            "{e}"
        );
        std::fs::write(dir.join(run::CONFIG_FILE), runs[0].config.to_toml()).unwrap();
        assert_eq!(state(&out, &runs[0]).unwrap(), RunState::Partial(0));
        std::fs::remove_dir_all(&out).unwrap();
    }
}
