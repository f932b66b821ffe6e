//! `pcmarl report`.

use std::io::Write;
use std::process::ExitCode;

use super::say;
use crate::args::ReportArgs;

/// Reads the run directories and writes metrics, tables and figures.
pub fn report(args: &ReportArgs, out: &mut dyn Write) -> anyhow::Result<ExitCode> {
    let paper = if args.paper.exists() {
        Some(report::load_paper_results(&args.paper)?)
    } else {
        eprintln!(
            "note: {} not found; the paper columns will read n/a",
            args.paper.display()
        );
        None
    };
    let options = report::Options {
        params: report::MetricsParams {
            window: args.window,
            start_episode: args.start_episode,
        },
        paper,
        ..Default::default()
    };
    let summary = report::build_with(&args.dir, &args.out, &options)?;
    say!(out, "{summary}");
    say!(
        out,
        "wrote {} files to {}",
        summary.files.len(),
        args.out.display()
    );
    Ok(ExitCode::SUCCESS)
}
