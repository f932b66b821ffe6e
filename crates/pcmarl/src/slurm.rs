//! Experiment grids on a Slurm cluster: one job array whose tasks each train one unfinished
//! run of the grid (`pcmarl reproduce FILE --out DIR --only N`), on the shared run directories.
//!
//! The run directories are the only shared state. Every task resumes its run's checkpoint when
//! one exists; Slurm signals a task (SIGTERM) before its time limit, and the task checkpoints
//! and exits; re-running the same `--slurm` command submits what is still unfinished. Two
//! submissions that overlap cannot corrupt a run: its lock refuses the second writer.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{bail, Context};

/// What `sbatch` is asked for.
#[derive(Clone, Debug, Default)]
pub struct SlurmOptions {
    /// `--partition`.
    pub partition: Option<String>,
    /// `--time` (e.g. `2:00:00`).
    pub time: Option<String>,
    /// `--mem` (e.g. `4G`).
    pub mem: Option<String>,
    /// `--account`.
    pub account: Option<String>,
    /// `--cpus-per-task`.
    pub cpus_per_task: usize,
    /// At most this many tasks at once (`%K` of the array).
    pub max_parallel: Option<usize>,
    /// Seconds before the time limit at which Slurm sends SIGTERM.
    pub signal_before: u32,
    /// `--requeue`.
    pub requeue: bool,
    /// Further `#SBATCH` arguments, as given.
    pub extra: Vec<String>,
}

/// Slurm's compact form of a sorted index list: `0-3,5,7-9`.
pub fn array_ranges(indices: &[usize]) -> String {
    let mut out = String::new();
    let mut i = 0;
    while i < indices.len() {
        let start = indices[i];
        let mut end = start;
        while i + 1 < indices.len() && indices[i + 1] == end + 1 {
            i += 1;
            end = indices[i];
        }
        if !out.is_empty() {
            out.push(',');
        }
        if end == start {
            let _ = write!(out, "{start}");
        } else {
            let _ = write!(out, "{start}-{end}");
        }
        i += 1;
    }
    out
}

/// Quotes a word for a POSIX shell.
fn shell_quote(s: &str) -> String {
    if !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_./=:,@%+".contains(c))
    {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', "'\\''"))
    }
}

/// The sbatch script of a job array over `indices` of the grid; each task runs `command`
/// followed by `--only $SLURM_ARRAY_TASK_ID`.
pub fn script(
    job_name: &str,
    indices: &[usize],
    log_dir: &Path,
    command: &[String],
    o: &SlurmOptions,
) -> String {
    let mut s = String::from("#!/bin/bash\n");
    let mut array = array_ranges(indices);
    if let Some(k) = o.max_parallel {
        let _ = write!(array, "%{k}");
    }
    let mut sb = |line: String| {
        s.push_str("#SBATCH ");
        s.push_str(&line);
        s.push('\n');
    };
    sb(format!("--job-name={}", shell_quote(job_name)));
    sb(format!("--array={array}"));
    sb(format!(
        "--output={}",
        shell_quote(&log_dir.join("%A_%a.out").display().to_string())
    ));
    sb("--open-mode=append".into());
    sb("--ntasks=1".into());
    sb(format!("--cpus-per-task={}", o.cpus_per_task.max(1)));
    // Sent to the batch shell, which `exec` makes pcmarl itself: it finishes its episode,
    // writes a checkpoint and exits 143.
    sb(format!("--signal=B:TERM@{}", o.signal_before));
    for (flag, v) in [
        ("partition", &o.partition),
        ("time", &o.time),
        ("mem", &o.mem),
        ("account", &o.account),
    ] {
        if let Some(v) = v {
            sb(format!("--{flag}={}", shell_quote(v)));
        }
    }
    if o.requeue {
        sb("--requeue".into());
    }
    for e in &o.extra {
        sb(e.clone());
    }
    s.push_str("\nset -euo pipefail\n");
    s.push_str("exec");
    for w in command {
        s.push(' ');
        s.push_str(&shell_quote(w));
    }
    s.push_str(" --only \"$SLURM_ARRAY_TASK_ID\"\n");
    s
}

/// Submits `script_path` with `sbatch --parsable`; returns the job id.
pub fn submit(script_path: &Path) -> anyhow::Result<String> {
    let out = Command::new("sbatch")
        .arg("--parsable")
        .arg(script_path)
        .output()
        .context("cannot run sbatch (is Slurm installed here, and on PATH?)")?;
    if !out.status.success() {
        bail!(
            "sbatch refused {}: {}",
            script_path.display(),
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    let text = String::from_utf8_lossy(&out.stdout);
    let id = text
        .trim()
        .split(';')
        .next()
        .unwrap_or_default()
        .to_string();
    if id.is_empty() {
        bail!("sbatch printed no job id for {}", script_path.display());
    }
    Ok(id)
}

/// Where the job ids of a grid's submissions are recorded, one per line.
pub fn jobs_file(out: &Path) -> PathBuf {
    out.join("slurm-jobs.txt")
}

/// Records a submitted job id.
pub fn record_job(out: &Path, id: &str) -> anyhow::Result<()> {
    use std::io::Write;
    let path = jobs_file(out);
    let mut f = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&path)
        .with_context(|| format!("cannot write {}", path.display()))?;
    writeln!(f, "{id}").with_context(|| format!("cannot write {}", path.display()))
}

/// The Slurm state of each array task of the recorded jobs (task index → state, e.g.
/// `RUNNING`, `PENDING`), or `None` where `squeue` is not available.
pub fn queue_states(out: &Path) -> Option<std::collections::BTreeMap<usize, String>> {
    let ids = std::fs::read_to_string(jobs_file(out)).unwrap_or_default();
    let ids: Vec<&str> = ids
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect();
    let mut states = std::collections::BTreeMap::new();
    if ids.is_empty() {
        return Command::new("squeue")
            .arg("--version")
            .output()
            .ok()
            .map(|_| states);
    }
    let o = Command::new("squeue")
        .args(["-h", "-r", "-o", "%K %T", "-j", &ids.join(",")])
        .output()
        .ok()?;
    for line in String::from_utf8_lossy(&o.stdout).lines() {
        let mut parts = line.split_whitespace();
        if let (Some(task), Some(state)) = (parts.next(), parts.next()) {
            if let Ok(t) = task.parse::<usize>() {
                states.insert(t, state.to_string());
            }
        }
    }
    Some(states)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn array_ranges_are_compact() {
        assert_eq!(array_ranges(&[0, 1, 2, 3, 5, 7, 8, 9]), "0-3,5,7-9");
        assert_eq!(array_ranges(&[4]), "4");
        assert_eq!(array_ranges(&[]), "");
    }

    #[test]
    fn the_script_asks_for_a_signal_and_runs_one_task_per_index() {
        let o = SlurmOptions {
            partition: Some("cpu".into()),
            time: Some("1:00:00".into()),
            max_parallel: Some(4),
            cpus_per_task: 1,
            signal_before: 120,
            requeue: true,
            extra: vec!["--qos=low".into()],
            ..Default::default()
        };
        let cmd: Vec<String> = ["/bin/pcmarl", "reproduce", "/x/t 4.toml", "--out", "/r"]
            .map(String::from)
            .to_vec();
        let s = script(
            "pcmarl-t4",
            &[0, 1, 5],
            Path::new("/r/slurm-logs"),
            &cmd,
            &o,
        );
        for want in [
            "#SBATCH --array=0-1,5%4\n",
            "#SBATCH --signal=B:TERM@120\n",
            "#SBATCH --partition=cpu\n",
            "#SBATCH --time=1:00:00\n",
            "#SBATCH --requeue\n",
            "#SBATCH --qos=low\n",
            "#SBATCH --output=/r/slurm-logs/%A_%a.out\n",
            "exec /bin/pcmarl reproduce '/x/t 4.toml' --out /r --only \"$SLURM_ARRAY_TASK_ID\"\n",
        ] {
            assert!(s.contains(want), "{want:?} missing from\n{s}");
        }
        assert!(!s.contains("--mem"), "{s}");
    }
}
