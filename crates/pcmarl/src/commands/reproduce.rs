//! `pcmarl reproduce`.

use std::io::{IsTerminal, Write};
use std::process::ExitCode;

use super::{interrupted_code, say};
use crate::args::ReproduceArgs;
use crate::grid;
use crate::signals;

/// Plans the grid, then trains what is unfinished.
pub fn reproduce(args: &ReproduceArgs, out: &mut dyn Write) -> anyhow::Result<ExitCode> {
    let exp = grid::Experiment::load(&args.experiment)?;
    let runs = exp.plan(args.seeds, args.episodes)?;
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
    say!(
        out,
        "{}: {} runs ({}), {} at a time, into {}",
        exp.name,
        runs.len(),
        exp.description,
        args.jobs,
        args.out.display()
    );
    out.flush().map_err(super::output_error)?;
    let t = std::time::Instant::now();
    let o = grid::run_grid(&runs, &args.out, args.jobs, std::io::stderr().is_terminal())?;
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
