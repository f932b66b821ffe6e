//! `pcmarl train`.

use std::io::{IsTerminal, Write};
use std::process::ExitCode;

use super::{interrupted_code, say};
use crate::args::TrainArgs;
use crate::run::{self, Outcome};
use crate::signals;

/// Starts (or with `--resume` continues) one run and prints what it reached.
pub fn train(args: &TrainArgs, out: &mut dyn Write) -> anyhow::Result<ExitCode> {
    let options = run::RunOptions {
        show_progress: !args.quiet && std::io::stderr().is_terminal(),
        threads: args.threads,
    };
    let (outcome, dir) = match &args.resume {
        Some(dir) => {
            args.ensure_no_overrides()?;
            (run::resume(dir, options)?, dir.clone())
        }
        None => {
            let config = args.config()?;
            let dir = args
                .out
                .clone()
                .unwrap_or_else(|| run::default_dir(&config));
            (run::start(&config, &dir, options)?, dir)
        }
    };
    let summary = match &outcome {
        Outcome::Interrupted { signal, episodes } => {
            eprintln!(
                "stopped by {} after episode {episodes}; the checkpoint in {} holds it. Continue with: pcmarl train --resume {}",
                signals::name(*signal),
                dir.display(),
                dir.display()
            );
            return Ok(interrupted_code(*signal));
        }
        Outcome::AlreadyFinished(s) => {
            say!(
                out,
                "{}: already finished ({} episodes); nothing to train. Mean all-agent return over the last {}: {:.3}",
                dir.display(),
                s.episodes,
                s.final_window,
                s.final_return_all
            );
            return Ok(ExitCode::SUCCESS);
        }
        Outcome::Finished(s) => s,
    };
    say!(
        out,
        "{}: {} episodes ({} on {} {}), mean all-agent return over the last {}: {:.3}",
        dir.display(),
        summary.episodes,
        summary.label,
        summary.scenario,
        summary.flavour,
        summary.final_window,
        summary.final_return_all
    );
    if let (Some(timing), Some(rate)) = (&summary.timing, summary.episodes_per_sec) {
        say!(
            out,
            "time: {:.1} s (environment {:.1} s, learner {:.1} s of which update rounds {:.1} s at {:.2} ms each (median {:.2}, 95th percentile {:.2}), logging {:.1} s), {:.0} episodes/s",
            timing.wall_s,
            timing.env_s,
            timing.learner_s,
            timing.update_s,
            timing.round_ms,
            timing.round_ms_median,
            timing.round_ms_p95,
            timing.logging_s,
            rate
        );
    }
    Ok(ExitCode::SUCCESS)
}
