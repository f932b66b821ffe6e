//! `pcmarl`: the Multi-agent Particle Environment, the MADDPG family and the paper's experiments
//! from one command line. Every subcommand is a function of [`pcmarl::commands`].

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    // Like other command-line tools, end quietly when the reader of our output goes away
    // (`pcmarl eval … | head`) instead of failing on a broken pipe.
    #[cfg(unix)]
    // SAFETY: restoring the default disposition of SIGPIPE before any thread is started.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    if let Err(e) = pcmarl::signals::install() {
        eprintln!("warning: cannot install the SIGINT/SIGTERM handlers: {e}");
    }
    let cli = pcmarl::args::Cli::parse();
    let mut out = std::io::stdout().lock();
    match pcmarl::commands::run(cli.command, &mut out) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {}", pcmarl::commands::message(&e));
            ExitCode::from(2)
        }
    }
}
