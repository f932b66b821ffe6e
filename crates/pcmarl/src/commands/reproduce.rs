//! `pcmarl reproduce`: a grid trained here, one run of it (`--only`), its status (`--status`),
//! or the grid submitted to Slurm (`--slurm`).

use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use super::{interrupted_code, say};
use crate::args::ReproduceArgs;
use crate::grid::{self, PlannedRun, RunState};
use crate::run::Outcome;
use crate::{signals, slurm};

/// Plans the grid, then does what the flags ask.
pub fn reproduce(args: &ReproduceArgs, out: &mut dyn Write) -> anyhow::Result<ExitCode> {
    let exp = grid::Experiment::load(&args.experiment)?;
    let runs = exp.plan(args.seeds, args.episodes)?;
    if args.status {
        return status(args, &runs, out);
    }
    if let Some(n) = args.only {
        return only(args, &runs, n, out);
    }
    if args.slurm {
        return submit(args, &exp, &runs, out);
    }
    if args.dry_run {
        for r in &runs {
            say!(
                out,
                "{}  ({}, {} episodes)",
                r.name,
                r.config.resolved_label(),
                r.config.episodes
            );
        }
        say!(out, "{} runs", runs.len());
        return Ok(ExitCode::SUCCESS);
    }
    // Each of the J runs at a time gets its share of the cores.
    let threads = (crate::run::available_cores() / args.jobs.max(1)).max(1);
    say!(
        out,
        "{}: {} runs ({}), {} at a time with {threads} thread(s) each, into {}",
        exp.name,
        runs.len(),
        exp.description,
        args.jobs,
        args.out.display()
    );
    out.flush().map_err(super::output_error)?;
    let t = std::time::Instant::now();
    let o = grid::run_grid(
        &runs,
        &args.out,
        args.jobs,
        Some(threads),
        std::io::stderr().is_terminal(),
    )?;
    say!(
        out,
        "{} trained, {} already finished, {} failed, {} busy, in {:.1} s",
        o.completed,
        o.skipped,
        o.failed.len(),
        o.busy.len(),
        t.elapsed().as_secs_f64()
    );
    for (name, e) in &o.failed {
        eprintln!("run {name} failed: {e}");
    }
    for (name, holder) in &o.busy {
        eprintln!("run {name} is being trained by another process ({holder}); it was left to it");
    }
    if let Some(signal) = o.interrupted {
        eprintln!(
            "stopped by {}; every run in progress was checkpointed. Continue with the same command.",
            signals::name(signal)
        );
        return Ok(interrupted_code(signal));
    }
    Ok(if o.failed.is_empty() && o.busy.is_empty() {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}

/// `--only N`: one run of the grid.
fn only(
    args: &ReproduceArgs,
    runs: &[PlannedRun],
    n: usize,
    out: &mut dyn Write,
) -> anyhow::Result<ExitCode> {
    let Some(r) = runs.get(n) else {
        anyhow::bail!(
            "--only {n}: the grid has {} runs (indices 0..={})",
            runs.len(),
            runs.len().saturating_sub(1)
        );
    };
    std::fs::create_dir_all(&args.out)
        .map_err(|e| anyhow::anyhow!("cannot create {}: {e}", args.out.display()))?;
    match grid::run_one(&args.out, r, crate::run::RunOptions::default())? {
        Outcome::Finished(s) | Outcome::AlreadyFinished(s) => {
            say!(
                out,
                "{}: finished ({} episodes), mean all-agent return over the last {}: {:.3}",
                r.name,
                s.episodes,
                s.final_window,
                s.final_return_all
            );
            Ok(ExitCode::SUCCESS)
        }
        Outcome::Interrupted { signal, episodes } => {
            eprintln!(
                "{}: stopped by {} after episode {episodes}; checkpointed. Run the same command (or resubmit the grid) to continue.",
                r.name,
                signals::name(signal)
            );
            Ok(interrupted_code(signal))
        }
    }
}

/// `--status`: where every run stands.
fn status(
    args: &ReproduceArgs,
    runs: &[PlannedRun],
    out: &mut dyn Write,
) -> anyhow::Result<ExitCode> {
    let queue = slurm::queue_states(&args.out);
    let (mut finished, mut partial, mut fresh, mut queued, mut refused) = (0, 0, 0, 0, 0);
    for (k, r) in runs.iter().enumerate() {
        let what = match grid::state(&args.out, r) {
            Err(e) => {
                refused += 1;
                format!("cannot be continued: {e:#}")
            }
            Ok(RunState::Finished) => {
                finished += 1;
                "finished".to_string()
            }
            Ok(RunState::Partial(done)) => {
                partial += 1;
                format!("partial ({done}/{} episodes)", r.config.episodes)
            }
            Ok(RunState::Restarts(done)) => {
                partial += 1;
                format!(
                    "no checkpoint yet ({done}/{} episodes logged): trains again from episode 0 on the next call",
                    r.config.episodes
                )
            }
            Ok(RunState::NotStarted) => {
                fresh += 1;
                "not started".to_string()
            }
        };
        let slurm_state = queue
            .as_ref()
            .and_then(|q| q.get(&k))
            .map(|s| {
                queued += 1;
                format!("  [slurm: {s}]")
            })
            .unwrap_or_default();
        say!(out, "{k:>4}  {:<40} {what}{slurm_state}", r.name);
    }
    let queue_note = match &queue {
        Some(_) => format!(", {queued} in the Slurm queue"),
        None => String::new(),
    };
    let refused_note = if refused > 0 {
        format!(", {refused} whose directory differs from the experiment")
    } else {
        String::new()
    };
    say!(
        out,
        "{} runs: {finished} finished, {partial} partial, {fresh} not started{refused_note}{queue_note}",
        runs.len()
    );
    Ok(ExitCode::SUCCESS)
}

fn absolute(p: &Path) -> anyhow::Result<PathBuf> {
    std::path::absolute(p).map_err(|e| anyhow::anyhow!("cannot resolve {}: {e}", p.display()))
}

/// `--slurm`: a job array over the unfinished runs.
fn submit(
    args: &ReproduceArgs,
    exp: &grid::Experiment,
    runs: &[PlannedRun],
    out: &mut dyn Write,
) -> anyhow::Result<ExitCode> {
    let mut todo = Vec::new();
    for (k, r) in runs.iter().enumerate() {
        if grid::state(&args.out, r)? != RunState::Finished {
            todo.push(k);
        }
    }
    if todo.is_empty() {
        say!(
            out,
            "{}: all {} runs are finished; nothing to submit",
            exp.name,
            runs.len()
        );
        return Ok(ExitCode::SUCCESS);
    }
    slurm::check_script_value("--out", &args.out.display().to_string())?;
    std::fs::create_dir_all(&args.out)
        .map_err(|e| anyhow::anyhow!("cannot create {}: {e}", args.out.display()))?;
    let out_dir = absolute(&args.out)?;
    let logs = out_dir.join("slurm-logs");
    std::fs::create_dir_all(&logs)
        .map_err(|e| anyhow::anyhow!("cannot create {}: {e}", logs.display()))?;
    let program = std::env::current_exe()
        .map_err(|e| anyhow::anyhow!("cannot find the pcmarl executable: {e}"))?;
    let mut command = vec![
        program.display().to_string(),
        "reproduce".to_string(),
        absolute(&args.experiment)?.display().to_string(),
        "--out".to_string(),
        out_dir.display().to_string(),
        "--seeds".to_string(),
        args.seeds.to_string(),
    ];
    if let Some(e) = args.episodes {
        command.extend(["--episodes".to_string(), e.to_string()]);
    }
    let options = slurm::SlurmOptions {
        partition: args.partition.clone(),
        time: args.time.clone(),
        mem: args.mem.clone(),
        account: args.account.clone(),
        cpus_per_task: args.cpus_per_task,
        max_parallel: args.max_parallel,
        signal_before: args.signal_before,
        requeue: args.requeue,
        extra: args.sbatch_args.clone(),
    };
    let text = slurm::script(
        &format!("pcmarl-{}", exp.name),
        &todo,
        &logs,
        &command,
        &options,
    )?;
    let path = out_dir.join(format!("pcmarl-{}.sbatch", exp.name));
    crate::run::files::write_atomic(&path, text.as_bytes())?;
    if args.dry_run {
        say!(out, "{text}");
        say!(
            out,
            "wrote {} ({} of {} runs unfinished); not submitted (--dry-run)",
            path.display(),
            todo.len(),
            runs.len()
        );
        return Ok(ExitCode::SUCCESS);
    }
    let id = slurm::submit(&path)?;
    slurm::record_job(&out_dir, &id)?;
    say!(
        out,
        "submitted job {id}: {} array tasks ({} of {} runs unfinished), script {}",
        todo.len(),
        todo.len(),
        runs.len(),
        path.display()
    );
    say!(
        out,
        "follow it with `squeue -j {id}` or `pcmarl reproduce {} --out {} --seeds {} --status`; logs in {}",
        args.experiment.display(),
        args.out.display(),
        args.seeds,
        logs.display()
    );
    Ok(ExitCode::SUCCESS)
}
