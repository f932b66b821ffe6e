//! Experiment grids on a Slurm cluster: one job array whose tasks each train one unfinished
//! run of the grid (`pcmarl reproduce FILE --out DIR --only N`), on the shared run directories.
//!
//! The run directories are the only shared state. Every task resumes its run's checkpoint when
//! one exists; Slurm signals a task (SIGTERM) before its time limit, and the task checkpoints
//! and exits; re-running the same `--slurm` command submits what is still unfinished. Two
//! submissions that overlap cannot corrupt a run: its lock refuses the second writer.

use std::fmt::Write as _;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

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

/// Refuses a value that would break out of its line in the script: a newline or carriage
/// return ends an `#SBATCH` comment (the rest would run as a command on the compute node) and a
/// NUL cuts the file. Quoting protects the words of a line, not the line itself, so every
/// value that reaches the script passes here; `what` names it (the flag) in the message.
pub fn check_script_value(what: &str, value: &str) -> anyhow::Result<()> {
    if let Some(c) = value.chars().find(|c| matches!(c, '\n' | '\r' | '\0')) {
        let name = match c {
            '\n' => "a newline",
            '\r' => "a carriage return",
            _ => "a NUL byte",
        };
        bail!(
            "{what} holds {name} ({value:?}); a value in the generated sbatch script must be one line, so give it without line breaks"
        );
    }
    Ok(())
}

/// The sbatch script of a job array over `indices` of the grid; each task runs `command`
/// followed by `--only $SLURM_ARRAY_TASK_ID`. Every value is checked by
/// [`check_script_value`] and shell-quoted.
pub fn script(
    job_name: &str,
    indices: &[usize],
    log_dir: &Path,
    command: &[String],
    o: &SlurmOptions,
) -> anyhow::Result<String> {
    let log_dir = log_dir.display().to_string();
    check_script_value("the job name (the experiment's `name`)", job_name)?;
    check_script_value("--out", &log_dir)?;
    for (flag, v) in [
        ("--partition", &o.partition),
        ("--time", &o.time),
        ("--mem", &o.mem),
        ("--account", &o.account),
    ] {
        if let Some(v) = v {
            check_script_value(flag, v)?;
        }
    }
    for e in &o.extra {
        check_script_value("--sbatch-arg", e)?;
    }
    for w in command {
        check_script_value("the task's command line", w)?;
    }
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
    // `%` starts a Slurm file-name pattern: a literal one in the directory is `%%`.
    let pattern = format!("{}/%A_%a.out", log_dir.replace('%', "%%"));
    sb(format!("--output={}", shell_quote(&pattern)));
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
        sb(shell_quote(e));
    }
    s.push_str("\nset -euo pipefail\n");
    s.push_str("exec");
    for w in command {
        s.push(' ');
        s.push_str(&shell_quote(w));
    }
    s.push_str(" --only \"$SLURM_ARRAY_TASK_ID\"\n");
    Ok(s)
}

/// How long `sbatch` and `squeue` may take before they are given up on: 60 s, or the seconds
/// in `PCMARL_SLURM_TIMEOUT_S` (for a slow controller).
pub fn command_timeout() -> Duration {
    let secs = std::env::var("PCMARL_SLURM_TIMEOUT_S")
        .ok()
        .and_then(|s| s.trim().parse::<u64>().ok())
        .filter(|&s| s >= 1)
        .unwrap_or(60);
    Duration::from_secs(secs)
}

/// Runs `cmd` with its output captured, killing it after `limit`: (exit success, stdout,
/// stderr), or an error naming the program when it could not run or did not finish.
fn run_bounded(cmd: &mut Command, limit: Duration) -> anyhow::Result<(bool, String, String)> {
    let program = cmd.get_program().to_string_lossy().into_owned();
    let mut child = cmd
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .with_context(|| format!("cannot run {program} (is Slurm installed here, and on PATH?)"))?;
    let read = |pipe: Option<Box<dyn Read + Send>>| {
        std::thread::spawn(move || {
            let mut text = Vec::new();
            if let Some(mut p) = pipe {
                let _ = p.by_ref().take(1 << 20).read_to_end(&mut text);
            }
            String::from_utf8_lossy(&text).into_owned()
        })
    };
    let out = read(
        child
            .stdout
            .take()
            .map(|p| Box::new(p) as Box<dyn Read + Send>),
    );
    let err = read(
        child
            .stderr
            .take()
            .map(|p| Box::new(p) as Box<dyn Read + Send>),
    );
    let started = Instant::now();
    let status = loop {
        if let Some(status) = child.try_wait()? {
            break status;
        }
        if started.elapsed() >= limit {
            let _ = child.kill();
            let _ = child.wait();
            bail!(
                "{program} did not answer within {} s and was stopped; check the Slurm controller (`{program}` by hand), then run the command again",
                limit.as_secs()
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let out = out.join().unwrap_or_default();
    let err = err.join().unwrap_or_default();
    Ok((status.success(), out, err))
}

/// Submits `script_path` with `sbatch --parsable`; returns the job id (the digits before any
/// `;cluster` of the first line; anything else sbatch printed is not taken for an id).
pub fn submit(script_path: &Path) -> anyhow::Result<String> {
    let (ok, stdout, stderr) = run_bounded(
        Command::new("sbatch").arg("--parsable").arg(script_path),
        command_timeout(),
    )?;
    if !ok {
        bail!(
            "sbatch refused {}: {}",
            script_path.display(),
            stderr.trim()
        );
    }
    let id = stdout
        .lines()
        .map(str::trim)
        .find(|l| !l.is_empty())
        .unwrap_or_default()
        .split(';')
        .next()
        .unwrap_or_default()
        .to_string();
    if id.is_empty() || !id.chars().all(|c| c.is_ascii_digit()) {
        bail!(
            "sbatch printed no job id for {} (its output: {:?}); look for the job with squeue before submitting again",
            script_path.display(),
            stdout.trim()
        );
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
        return run_bounded(Command::new("squeue").arg("--version"), command_timeout())
            .ok()
            .map(|_| states);
    }
    let (_, stdout, _) = match run_bounded(
        Command::new("squeue").args(["-h", "-r", "-o", "%K %T", "-j", &ids.join(",")]),
        command_timeout(),
    ) {
        Ok(o) => o,
        Err(e) => {
            eprintln!("warning: {e:#}; the Slurm states are left out");
            return None;
        }
    };
    for line in stdout.lines() {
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
        )
        .unwrap();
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

#[cfg(test)]
mod script_values {
    use super::*;
    use proptest::prelude::*;

    fn options_with(field: usize, v: &str) -> SlurmOptions {
        let mut o = SlurmOptions::default();
        let v = v.to_string();
        match field {
            0 => o.partition = Some(v),
            1 => o.time = Some(v),
            2 => o.mem = Some(v),
            3 => o.account = Some(v),
            _ => o.extra = vec![v],
        }
        o
    }

    proptest! {
        /// Defect 13 of the second probe, as a class: whatever the values, the script either is
        /// refused or has exactly its own lines (`#!`, the `#SBATCH` lines, one blank line,
        /// `set`, `exec`), so no value can add a command.
        #[test]
        fn no_value_adds_a_line_to_the_script(
            field in 0usize..6,
            value in "[a-z \n\r\x00;$`'\"#%/.]{0,12}",
        ) {
            let (name, dir, o) = match field {
                5 => (value.clone(), "/r/logs".to_string(), SlurmOptions::default()),
                f => ("pcmarl-t".to_string(), "/r/lo%gs".to_string(), options_with(f, &value)),
            };
            let cmd = vec!["/bin/pcmarl".to_string(), "reproduce".into()];
            let result = script(&name, &[0, 2], Path::new(&dir), &cmd, &o);
            let breaks = value.contains(['\n', '\r', '\0']);
            prop_assert_eq!(result.is_err(), breaks);
            if let Ok(s) = result {
                let lines: Vec<&str> = s.lines().collect();
                let sbatch = lines.iter().filter(|l| l.starts_with("#SBATCH ")).count();
                prop_assert_eq!(lines.len(), sbatch + 4, "{}", s);
                prop_assert!(lines[lines.len() - 1].starts_with("exec "));
                prop_assert!(s.contains("--output=/r/lo%%gs/%A_%a.out") || field == 5);
            }
        }
    }

    #[test]
    fn a_newline_is_refused_naming_the_flag() {
        let o = options_with(0, "cpu\ntouch /tmp/pwned\n#");
        let cmd = vec!["/bin/pcmarl".to_string()];
        let e = script("pcmarl-t", &[0], Path::new("/r"), &cmd, &o)
            .unwrap_err()
            .to_string();
        assert!(e.contains("--partition holds a newline"), "{e}");
    }
}
