//! `pcmarl bench update | env`.

use std::io::Write;
use std::process::ExitCode;

use super::say;
use crate::args::BenchCommand;
use crate::bench_env;

/// One update round at simple_spread shapes, against the gemm peak.
pub fn update(
    critics: usize,
    rounds: usize,
    buffer: usize,
    threads: usize,
    diagnostics: bool,
    out: &mut dyn Write,
) -> anyhow::Result<ExitCode> {
    let agent = if critics == 1 {
        learners::AgentSettings::maddpg()
    } else {
        learners::AgentSettings::maddpg_pc(critics)
    };
    // The peak is sampled between the blocks of rounds (one 1024³ product, about 13 ms).
    let mut probe = learners::bench::PeakProbe::new(1024);
    let r = learners::bench::bench_update_round_with(
        agent,
        rounds,
        buffer,
        threads,
        diagnostics,
        &mut || probe.sample(),
    );
    say!(
        out,
        "simple_spread shapes, {} agents, U = {}, batch 1024, hidden 64-64, {} rounds, buffer of {buffer} transitions, {} thread(s), diagnostics {}",
        r.agents,
        r.critics,
        r.rounds,
        r.threads,
        if diagnostics { "on" } else { "off" }
    );
    say!(
        out,
        "flops_per_round: {:.3e}  achieved: {:.1} GFLOP/s  gemm peak (one thread): {:.1} GFLOP/s  fraction: {:.0}% of one thread's peak, {:.0}% of {} threads' peak",
        r.flops_per_round,
        r.gflops,
        r.peak_gflops,
        100.0 * r.fraction_of_peak,
        100.0 * r.fraction_of_peak / r.threads as f64,
        r.threads
    );
    say!(
        out,
        "round_ms: {:.3}  (fastest block of 10; mean over all blocks: {:.3}; median round: {:.3})",
        1e3 * r.seconds_per_round,
        1e3 * r.mean_seconds_per_round,
        1e3 * r.median_seconds_per_round
    );
    say!(
        out,
        "act_us: {:.2}  (one training step's soft actions of all {} agents, fastest block of {} steps)",
        1e6 * r.act_seconds_per_step,
        r.agents,
        learners::bench::ACT_BLOCK
    );
    Ok(ExitCode::SUCCESS)
}

/// Environment steps per second.
pub fn env(command: BenchCommand, out: &mut dyn Write) -> anyhow::Result<ExitCode> {
    let BenchCommand::Env {
        env,
        mode,
        seconds,
        threads,
        envs,
    } = command
    else {
        unreachable!("dispatched on BenchCommand::Env")
    };
    anyhow::ensure!(
        seconds > 0.0 && seconds <= 3600.0,
        "--seconds must be in (0, 3600]"
    );
    let mut config = env.config()?;
    config.max_cycles = None;
    match (mode, config.flavour) {
        (bench_env::ActionMode::Discrete, mpe::Flavour::OpenAi) => {
            anyhow::bail!("the openai flavour takes action vectors only; use --mode continuous")
        }
        (bench_env::ActionMode::Discrete, _) => config.continuous_actions = false,
        (bench_env::ActionMode::Continuous, _) => config.continuous_actions = true,
    }
    let r = bench_env::run(&config, mode, seconds, threads, envs, 25)?;
    say!(
        out,
        "scenario: {} ({}), {:?} actions, {} thread(s) x {} envs",
        config.scenario,
        config.flavour,
        mode,
        threads,
        envs
    );
    say!(
        out,
        "steps: {} in {:.2} s",
        r.steps,
        r.elapsed.as_secs_f64()
    );
    say!(out, "steps_per_sec: {:.0}", r.steps_per_sec());
    Ok(ExitCode::SUCCESS)
}
