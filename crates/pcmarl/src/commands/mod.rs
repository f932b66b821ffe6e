//! One function per subcommand: each takes its parsed arguments and the writer for standard
//! output, does the work through the library, and returns the exit code.

mod bench;
mod eval;
mod mpe_tools;
mod report;
mod reproduce;
mod train;

use std::io::Write;
use std::process::ExitCode;

use crate::args::{BenchCommand, Command, MpeCommand};

/// Writes one line of output; a failed write (a full disk behind a redirection, say) is an
/// error that says so.
macro_rules! say {
    ($out:expr, $($fmt:tt)*) => {
        writeln!($out, $($fmt)*).map_err($crate::commands::output_error)?
    };
}
pub(crate) use say;

/// The error for a failed write to standard output.
pub(crate) fn output_error(e: std::io::Error) -> anyhow::Error {
    anyhow::anyhow!("cannot write to standard output: {e}")
}

/// Exit code of a run stopped by `signal` (as a shell reports a process it killed).
pub fn interrupted_code(signal: i32) -> ExitCode {
    ExitCode::from((128 + signal).clamp(0, 255) as u8)
}

/// An error and its causes on one line, each cause once: a cause whose text a message already
/// carries (`cannot write x.gif: No such file or directory (os error 2)` over the I/O error
/// itself) is not repeated.
pub fn message(e: &anyhow::Error) -> String {
    let mut text = String::new();
    for cause in e.chain() {
        let part = cause.to_string();
        if text.contains(&part) {
            continue;
        }
        if !text.is_empty() {
            text.push_str(": ");
        }
        text.push_str(&part);
    }
    text
}

/// Runs one subcommand, writing its report to `out`.
pub fn run(command: Command, out: &mut dyn Write) -> anyhow::Result<ExitCode> {
    let code = match command {
        Command::Train(args) => train::train(&args, out)?,
        Command::Eval(args) => eval::eval(&args, out)?,
        Command::Render(args) => eval::render(&args, out)?,
        Command::Reproduce(args) => reproduce::reproduce(&args, out)?,
        Command::Report(args) => report::report(&args, out)?,
        Command::Mpe(MpeCommand::Verify { dir }) => mpe_tools::verify(&dir, out)?,
        Command::Mpe(MpeCommand::Info { env }) => mpe_tools::info(&env, out)?,
        Command::Mpe(render @ MpeCommand::Render { .. }) => mpe_tools::render(render, out)?,
        Command::Bench(BenchCommand::Update {
            critics,
            rounds,
            buffer,
            threads,
            diagnostics,
        }) => bench::update(critics, rounds, buffer, threads, diagnostics, out)?,
        Command::Bench(env @ BenchCommand::Env { .. }) => bench::env(env, out)?,
    };
    out.flush().map_err(output_error)?;
    Ok(code)
}

#[cfg(test)]
mod message_tests {
    use super::*;

    #[test]
    fn a_cause_is_said_once() {
        let io = std::io::Error::from(std::io::ErrorKind::NotFound);
        let said = io.to_string();
        let e = anyhow::Error::new(mpe::render::RenderError::Io {
            path: "/proc/x.gif".into(),
            source: io,
        });
        assert_eq!(message(&e), format!("cannot write /proc/x.gif: {said}"));
        let e = anyhow::anyhow!("disk full").context("cannot write a.csv");
        assert_eq!(message(&e), "cannot write a.csv: disk full");
    }
}
