//! `pcmarl`: the Multi-agent Particle Environment, the MADDPG family and the paper's experiments
//! from one command line.

mod bench_env;
mod checkpoint;
mod config;
mod envargs;
mod evaluate;
mod reproduce;
mod run;
mod tracked_env;
mod train_args;

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// Parallel-critic multi-agent reinforcement learning on the Multi-agent Particle Environment.
#[derive(Parser)]
#[command(name = "pcmarl", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Train agents. With no arguments: the paper's main setting, MADDPG-3PC on cooperative
    /// navigation (simple_spread, N=3, openai flavour, 60,000 episodes of 25 steps).
    Train(Box<train_args::TrainArgs>),
    /// Evaluate a trained checkpoint: returns and task indicators over K episodes.
    Eval {
        /// Run directory (or checkpoint file) to load.
        run: PathBuf,
        /// Episodes to play.
        #[arg(long, default_value_t = 100)]
        episodes: usize,
        /// Deterministic actions softmax(logits) instead of Gumbel-softmax samples.
        #[arg(long)]
        deterministic: bool,
        /// Seed of the first reset.
        #[arg(long, default_value_t = 12345)]
        seed: u64,
        /// Directory for eval.csv and eval.json (default: the run directory).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Write an animated GIF of an episode played by a trained checkpoint.
    Render {
        /// Run directory (or checkpoint file) to load.
        run: PathBuf,
        /// Output GIF.
        #[arg(long, default_value = "episode.gif")]
        out: PathBuf,
        /// Deterministic actions softmax(logits) instead of Gumbel-softmax samples.
        #[arg(long)]
        deterministic: bool,
        /// Seed of the reset.
        #[arg(long, default_value_t = 12345)]
        seed: u64,
        /// Frame size in pixels (square).
        #[arg(long, default_value_t = 700)]
        size: u32,
        /// Frames per second.
        #[arg(long, default_value_t = 10)]
        fps: u32,
    },
    /// Run an experiment grid (e.g. experiments/table3.toml): every configuration × seed, in
    /// parallel; re-running skips finished runs and resumes interrupted ones.
    Reproduce {
        /// Experiment file.
        experiment: PathBuf,
        /// Directory for the run directories.
        #[arg(long)]
        out: PathBuf,
        /// Seeds per configuration (1..=K).
        #[arg(long, default_value_t = 5)]
        seeds: u64,
        /// Runs trained at the same time (each is single-threaded).
        #[arg(long, default_value_t = 2)]
        jobs: usize,
        /// Episodes per run instead of the experiment's budget (for a quick look).
        #[arg(long)]
        episodes: Option<usize>,
        /// Only print the planned runs.
        #[arg(long)]
        dry_run: bool,
    },
    /// Read the run directories under DIR and write the paper's metrics, tables (Markdown, CSV)
    /// and figures (PNG, SVG) into --out. DIR may instead be a previous report directory: from
    /// its windows.csv the whole report is rebuilt; from its metrics_runs.csv all but the curve
    /// and indicator figures.
    Report {
        /// Directory holding run directories (searched recursively), or a previous report
        /// directory (windows.csv, else metrics_runs.csv).
        dir: PathBuf,
        /// Output directory.
        #[arg(long)]
        out: PathBuf,
        /// The paper's published numbers, shown beside ours.
        #[arg(long, default_value = "experiments/paper_results.toml")]
        paper: PathBuf,
        /// Episodes per window.
        #[arg(long, default_value_t = 100)]
        window: usize,
        /// Windows from this episode on form the "after" region (the paper: 40,000).
        #[arg(long, default_value_t = 40_000)]
        start_episode: u64,
    },
    /// Environment tools: fixture verification, scenario facts, episode rendering.
    #[command(subcommand)]
    Mpe(MpeCommand),
    /// Benchmarks (figures for the README and the issue notes).
    #[command(subcommand)]
    Bench(BenchCommand),
}

#[derive(Subcommand)]
enum MpeCommand {
    /// Replay every fixture file in DIR and report `N passed, M failed`.
    Verify {
        /// Directory of fixture JSON files (`format: "mpe-fixture/1"`).
        dir: PathBuf,
    },
    /// Print a scenario's agents, observation sizes and action spaces.
    Info {
        #[command(flatten)]
        env: envargs::EnvArgs,
    },
    /// Play one episode with random actions and write it as an animated GIF (and PNG frames).
    Render {
        #[command(flatten)]
        env: envargs::EnvArgs,
        /// Output GIF file.
        #[arg(long, default_value = "episode.gif")]
        out: PathBuf,
        /// Also write every frame as PNG into this directory.
        #[arg(long)]
        png_dir: Option<PathBuf>,
        /// Reset seed.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Steps to play.
        #[arg(long, default_value_t = 25)]
        steps: usize,
        /// Frame size in pixels (square).
        #[arg(long, default_value_t = 700)]
        size: u32,
        /// Frames per second of the GIF.
        #[arg(long, default_value_t = 10)]
        fps: u32,
    },
}

#[derive(Subcommand)]
enum BenchCommand {
    /// One update round at simple_spread shapes (3 agents, batch 1024, 64-64), against the
    /// matrix-product peak of the same gemm setup.
    Update {
        /// Number of critics U per agent (1 = MADDPG; more = MADDPG-UPC).
        #[arg(long, default_value_t = 1)]
        critics: usize,
        /// Rounds to time.
        #[arg(long, default_value_t = 100)]
        rounds: usize,
    },
    /// Environment steps per second with random actions and a reset every 25 steps.
    Env {
        #[command(flatten)]
        env: envargs::EnvArgs,
        /// Action path to drive.
        #[arg(long, value_enum, default_value_t = bench_env::ActionMode::Continuous)]
        mode: bench_env::ActionMode,
        /// Seconds to run.
        #[arg(long, default_value_t = 3.0)]
        seconds: f64,
        /// Threads, each stepping its own environments.
        #[arg(long, default_value_t = 1)]
        threads: usize,
        /// Environments per thread, stepped round-robin.
        #[arg(long, default_value_t = 16)]
        envs: usize,
    },
}

fn main() -> ExitCode {
    // Like other command-line tools, end quietly when the reader of our output goes away
    // (`pcmarl eval … | head`) instead of failing on a broken pipe.
    #[cfg(unix)]
    // SAFETY: restoring the default disposition of SIGPIPE before any thread is started.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let cli = Cli::parse();
    match run(cli.command) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}

fn run(command: Command) -> anyhow::Result<ExitCode> {
    match command {
        Command::Train(args) => {
            use std::io::IsTerminal;
            let show = !args.quiet && std::io::stderr().is_terminal();
            let (summary, dir) = match &args.resume {
                Some(dir) => {
                    args.ensure_no_overrides()?;
                    (run::resume(dir, show)?, dir.clone())
                }
                None => {
                    let config = args.config()?;
                    let dir = args
                        .out
                        .clone()
                        .unwrap_or_else(|| run::default_dir(&config));
                    (run::start(&config, &dir, show)?, dir)
                }
            };
            println!(
                "{}: {} episodes ({} on {} {}), mean all-agent return over the last 100: {:.3}",
                dir.display(),
                summary.episodes,
                summary.label,
                summary.scenario,
                summary.flavour,
                summary.final_return_all
            );
            println!(
                "time: {:.1} s (environment {:.1} s, learner {:.1} s, logging {:.1} s), {:.0} episodes/s",
                summary.timing.wall_s,
                summary.timing.env_s,
                summary.timing.learner_s,
                summary.timing.logging_s,
                summary.episodes_per_sec
            );
            Ok(ExitCode::SUCCESS)
        }
        Command::Reproduce {
            experiment,
            out,
            seeds,
            jobs,
            episodes,
            dry_run,
        } => {
            use std::io::IsTerminal;
            anyhow::ensure!(seeds >= 1, "--seeds must be at least 1");
            anyhow::ensure!(jobs >= 1, "--jobs must be at least 1");
            anyhow::ensure!(episodes != Some(0), "--episodes must be at least 1");
            let exp = reproduce::Experiment::load(&experiment)?;
            let runs = exp.plan(seeds, episodes)?;
            if dry_run {
                for r in &runs {
                    println!(
                        "{}  ({}, {} episodes)",
                        r.name,
                        r.config.resolved_label(),
                        r.config.episodes
                    );
                }
                println!("{} runs", runs.len());
                return Ok(ExitCode::SUCCESS);
            }
            println!(
                "{}: {} runs ({}), {jobs} at a time, into {}",
                exp.name,
                runs.len(),
                exp.description,
                out.display()
            );
            let t = std::time::Instant::now();
            let o = reproduce::run_grid(&runs, &out, jobs, std::io::stderr().is_terminal())?;
            println!(
                "{} trained, {} already finished, {} failed, in {:.1} s",
                o.completed,
                o.skipped,
                o.failed.len(),
                t.elapsed().as_secs_f64()
            );
            for (name, e) in &o.failed {
                eprintln!("run {name} failed: {e}");
            }
            Ok(if o.failed.is_empty() {
                ExitCode::SUCCESS
            } else {
                ExitCode::FAILURE
            })
        }
        Command::Report {
            dir,
            out,
            paper,
            window,
            start_episode,
        } => {
            anyhow::ensure!(window >= 1, "--window must be at least 1");
            let paper = if paper.exists() {
                Some(report::load_paper_results(&paper)?)
            } else {
                eprintln!(
                    "note: {} not found; the paper columns will read n/a",
                    paper.display()
                );
                None
            };
            let options = report::Options {
                params: report::MetricsParams {
                    window,
                    start_episode,
                },
                paper,
                ..Default::default()
            };
            let summary = report::build_with(&dir, &out, &options)?;
            println!("{summary}");
            println!("wrote {} files to {}", summary.files.len(), out.display());
            Ok(ExitCode::SUCCESS)
        }
        Command::Eval {
            run,
            episodes,
            deterministic,
            seed,
            out,
        } => eval(&run, episodes, deterministic, seed, out),
        Command::Render {
            run,
            out,
            deterministic,
            seed,
            size,
            fps,
        } => {
            let mut policy = evaluate::load_policy(&run)?;
            let opts = mpe::render::RenderOptions {
                width: size,
                height: size,
                ..Default::default()
            };
            let mut frames = Vec::new();
            let eps = policy.play(1, deterministic, seed, |env| frames.push(env.render(&opts)))?;
            mpe::render::save_gif(&frames, &out, fps)?;
            println!(
                "wrote {} frames to {} (all-agent return {:.3})",
                frames.len(),
                out.display(),
                eps[0].return_all
            );
            Ok(ExitCode::SUCCESS)
        }
        Command::Bench(BenchCommand::Update { critics, rounds }) => {
            anyhow::ensure!(critics >= 1, "--critics must be at least 1");
            anyhow::ensure!(rounds >= 1, "--rounds must be at least 1");
            let peak = learners::bench::gemm_peak_gflops(1024, 4);
            let agent = if critics == 1 {
                learners::AgentSettings::maddpg()
            } else {
                learners::AgentSettings::maddpg_pc(critics)
            };
            let r = learners::bench::bench_update_round(agent, rounds, 100_000, peak);
            println!(
                "simple_spread shapes, {} agents, U = {}, batch 1024, hidden 64-64, {} rounds",
                r.agents, r.critics, r.rounds
            );
            println!(
                "flops_per_round: {:.3e}  achieved: {:.1} GFLOP/s  gemm peak: {:.1} GFLOP/s  fraction: {:.0}%",
                r.flops_per_round,
                r.gflops,
                r.peak_gflops,
                100.0 * r.fraction_of_peak
            );
            println!("round_ms: {:.3}", 1e3 * r.seconds_per_round);
            Ok(ExitCode::SUCCESS)
        }
        Command::Mpe(MpeCommand::Verify { dir }) => verify(&dir),
        Command::Mpe(MpeCommand::Info { env }) => {
            let e = mpe::Env::new(env.config()?)?;
            println!("{} ({})", e.config().scenario, e.config().flavour);
            for i in 0..e.num_agents() {
                println!(
                    "  {:<18} obs {:>3}  action {}",
                    e.agents()[i],
                    e.obs_dim(i),
                    e.action_space(i)
                );
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Mpe(MpeCommand::Render {
            env,
            out,
            png_dir,
            seed,
            steps,
            size,
            fps,
        }) => {
            let frames = envargs::random_episode_frames(&env.config()?, seed, steps, size)?;
            mpe::render::save_gif(&frames, &out, fps)?;
            if let Some(dir) = png_dir {
                std::fs::create_dir_all(&dir)
                    .map_err(|e| anyhow::anyhow!("cannot create {}: {e}", dir.display()))?;
                for (k, f) in frames.iter().enumerate() {
                    f.save_png(&dir.join(format!("frame_{k:03}.png")))?;
                }
            }
            println!("wrote {} frames to {}", frames.len(), out.display());
            Ok(ExitCode::SUCCESS)
        }
        Command::Bench(BenchCommand::Env {
            env,
            mode,
            seconds,
            threads,
            envs,
        }) => {
            anyhow::ensure!(seconds > 0.0, "--seconds must be positive");
            anyhow::ensure!(threads >= 1, "--threads must be at least 1");
            let mut config = env.config()?;
            config.max_cycles = None;
            match (mode, config.flavour) {
                (bench_env::ActionMode::Discrete, mpe::Flavour::OpenAi) => anyhow::bail!(
                    "the openai flavour takes action vectors only; use --mode continuous"
                ),
                (bench_env::ActionMode::Discrete, _) => config.continuous_actions = false,
                (bench_env::ActionMode::Continuous, _) => config.continuous_actions = true,
            }
            let r = bench_env::run(&config, mode, seconds, threads, envs, 25)?;
            println!(
                "scenario: {} ({}), {:?} actions, {} thread(s) x {} envs",
                config.scenario, config.flavour, mode, threads, envs
            );
            println!("steps: {} in {:.2} s", r.steps, r.elapsed.as_secs_f64());
            println!("steps_per_sec: {:.0}", r.steps_per_sec());
            Ok(ExitCode::SUCCESS)
        }
    }
}

fn eval(
    run: &std::path::Path,
    episodes: usize,
    deterministic: bool,
    seed: u64,
    out: Option<PathBuf>,
) -> anyhow::Result<ExitCode> {
    anyhow::ensure!(episodes >= 1, "--episodes must be at least 1");
    let mut policy = evaluate::load_policy(run)?;
    let eps = policy.play(episodes, deterministic, seed, |_| {})?;
    let names = policy.env.agents().to_vec();
    let dir = out.unwrap_or_else(|| {
        if run.is_dir() {
            run.to_path_buf()
        } else {
            run.parent().map(|p| p.to_path_buf()).unwrap_or_default()
        }
    });
    std::fs::create_dir_all(&dir)
        .map_err(|e| anyhow::anyhow!("cannot create {}: {e}", dir.display()))?;
    let mut csv = String::from("episode,return_all");
    for n in &names {
        let clean: String = n
            .chars()
            .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
            .collect();
        csv.push_str(&format!(",return_{clean}"));
    }
    csv.push_str(",collisions,occupied_landmarks,captures,min_dist\n");
    for (k, e) in eps.iter().enumerate() {
        csv.push_str(&format!("{k},{}", e.return_all));
        for r in &e.returns {
            csv.push_str(&format!(",{r}"));
        }
        csv.push_str(&format!(
            ",{},{},{},{}\n",
            e.collisions, e.occupied_landmarks, e.captures, e.min_dist
        ));
    }
    let col = |f: &dyn Fn(&evaluate::EvalEpisode) -> f64| {
        evaluate::mean_std(&eps.iter().map(f).collect::<Vec<_>>())
    };
    let stats = [
        ("return_all (all-agent summed)", col(&|e| e.return_all)),
        ("collisions (per episode)", col(&|e| e.collisions as f64)),
        (
            "occupied_landmarks (mean per step)",
            col(&|e| e.occupied_landmarks),
        ),
        ("captures (per episode)", col(&|e| e.captures as f64)),
        ("min_dist (mean per step)", col(&|e| e.min_dist)),
    ];
    let mode = if deterministic {
        "deterministic softmax(logits)"
    } else {
        "Gumbel-softmax samples"
    };
    println!(
        "{} after {} training episodes: {episodes} evaluation episodes, {mode}",
        policy.config.resolved_label(),
        policy.episodes_trained
    );
    let mut json = serde_json::Map::new();
    for (name, (m, s)) in &stats {
        println!("  {name:<36} mean {m:>10.4}  std {s:>9.4}");
        json.insert(
            name.split(' ').next().unwrap_or(name).to_string(),
            serde_json::json!({"mean": m, "std": s}),
        );
    }
    json.insert("episodes".into(), serde_json::json!(episodes));
    json.insert("deterministic".into(), serde_json::json!(deterministic));
    json.insert(
        "trained_episodes".into(),
        serde_json::json!(policy.episodes_trained),
    );
    let write = |name: &str, text: &str| {
        let p = dir.join(name);
        std::fs::write(&p, text).map_err(|e| anyhow::anyhow!("cannot write {}: {e}", p.display()))
    };
    write("eval.csv", &csv)?;
    write("eval.json", &serde_json::to_string_pretty(&json)?)?;
    println!(
        "wrote {} and {}",
        dir.join("eval.csv").display(),
        dir.join("eval.json").display()
    );
    Ok(ExitCode::SUCCESS)
}

fn verify(dir: &std::path::Path) -> anyhow::Result<ExitCode> {
    let reports = mpe::conformance::replay_dir(dir).map_err(anyhow::Error::msg)?;
    anyhow::ensure!(
        !reports.is_empty(),
        "no fixture files (format mpe-fixture/1) in {}",
        dir.display()
    );
    let mut failed = 0;
    for r in &reports {
        match &r.mismatch {
            None => println!("ok    {} ({} steps)", r.case_id, r.steps),
            Some(m) => {
                failed += 1;
                let name = r.path.file_name().unwrap_or_default().to_string_lossy();
                println!("FAIL  {} ({name}): {m}", r.case_id);
            }
        }
    }
    println!("{} passed, {} failed", reports.len() - failed, failed);
    Ok(if failed == 0 {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}
