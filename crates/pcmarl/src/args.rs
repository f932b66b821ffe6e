//! The command line, parsed once by clap into typed values: the subcommands and their flags.
//! [`crate::commands`] turns them into work.

use std::collections::BTreeSet;
use std::path::PathBuf;

use clap::builder::RangedU64ValueParser;
use clap::{Parser, Subcommand};
use learners::{CriticLoss, NoiseGeometry, TargetInit};
use mpe::{Action, EnvConfig, Flavour, ScenarioKind, Space};

use crate::bench_env::ActionMode;
use crate::config::{AlgorithmChoice, ConfigError, TrainConfig};

/// Parallel-critic multi-agent reinforcement learning on the Multi-agent Particle Environment.
#[derive(Parser, Debug)]
#[command(name = "pcmarl", version, about, long_about = None)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// A count of at least one.
fn at_least_one() -> RangedU64ValueParser<usize> {
    RangedU64ValueParser::<usize>::new().range(1..)
}

/// The subcommands.
#[derive(Subcommand, Debug)]
pub enum Command {
    /// Train agents. With no arguments: the paper's main setting, MADDPG-3PC on cooperative
    /// navigation (simple_spread, N=3, openai flavour, 60,000 episodes of 25 steps).
    Train(Box<TrainArgs>),
    /// Evaluate a trained checkpoint: returns and task indicators over K episodes.
    Eval(EvalArgs),
    /// Write an animated GIF of an episode played by a trained checkpoint.
    Render(RenderArgs),
    /// Run an experiment grid (e.g. experiments/table3.toml): every configuration × seed, in
    /// parallel; re-running skips finished runs and resumes interrupted ones.
    Reproduce(ReproduceArgs),
    /// Read the run directories under DIR and write the paper's metrics, tables (Markdown, CSV)
    /// and figures (PNG, SVG) into --out. DIR may instead be a previous report directory: from
    /// its windows.csv the whole report is rebuilt; from its metrics_runs.csv all but the curve
    /// and indicator figures.
    Report(ReportArgs),
    /// Environment tools: fixture verification, scenario facts, episode rendering.
    #[command(subcommand)]
    Mpe(MpeCommand),
    /// Benchmarks (figures for the README and the issue notes).
    #[command(subcommand)]
    Bench(BenchCommand),
}

/// `pcmarl eval`.
#[derive(clap::Args, Debug)]
pub struct EvalArgs {
    /// Run directory (or checkpoint file) to load.
    pub run: PathBuf,
    /// Episodes to play.
    #[arg(long, default_value_t = 100, value_parser = at_least_one())]
    pub episodes: usize,
    /// Deterministic actions softmax(logits) instead of Gumbel-softmax samples.
    #[arg(long)]
    pub deterministic: bool,
    /// Seed of the first reset.
    #[arg(long, default_value_t = 12345, value_parser = seed_value, allow_hyphen_values = true)]
    pub seed: u64,
    /// Directory for eval.csv and eval.json (default: the run directory).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// Frame sizes that fit in memory for a whole episode of frames.
/// A seed: a whole number from 0 to 2⁶⁴ − 1 (a negative one is named as such, not taken for a
/// flag).
fn seed_value(s: &str) -> Result<u64, String> {
    s.trim().parse::<u64>().map_err(|_| {
        format!(
            "`seed` must be a whole number from 0 to {}, not {s:?}",
            u64::MAX
        )
    })
}

fn frame_size() -> RangedU64ValueParser<u32> {
    RangedU64ValueParser::<u32>::new().range(16..=4096)
}

/// `pcmarl render`.
#[derive(clap::Args, Debug)]
pub struct RenderArgs {
    /// Run directory (or checkpoint file) to load.
    pub run: PathBuf,
    /// Output GIF.
    #[arg(long, default_value = "episode.gif")]
    pub out: PathBuf,
    /// Deterministic actions softmax(logits) instead of Gumbel-softmax samples.
    #[arg(long)]
    pub deterministic: bool,
    /// Seed of the reset.
    #[arg(long, default_value_t = 12345, value_parser = seed_value, allow_hyphen_values = true)]
    pub seed: u64,
    /// Frame size in pixels (square, 16 to 4096).
    #[arg(long, default_value_t = 700, value_parser = frame_size())]
    pub size: u32,
    /// Frames per second.
    #[arg(long, default_value_t = 10, value_parser = RangedU64ValueParser::<u32>::new().range(1..=100))]
    pub fps: u32,
}

/// `pcmarl reproduce`.
#[derive(clap::Args, Debug)]
pub struct ReproduceArgs {
    /// Experiment file.
    pub experiment: PathBuf,
    /// Directory for the run directories.
    #[arg(long)]
    pub out: PathBuf,
    /// Seeds per configuration (1..=K).
    #[arg(long, default_value_t = 5, value_parser = RangedU64ValueParser::<u64>::new().range(1..))]
    pub seeds: u64,
    /// Runs trained at the same time (the cores are divided among them).
    #[arg(long, default_value_t = 2, value_parser = at_least_one())]
    pub jobs: usize,
    /// Episodes per run instead of the experiment's budget (for a quick look).
    #[arg(long, value_parser = at_least_one())]
    pub episodes: Option<usize>,
    /// Only print the planned runs (with --slurm: write the sbatch script and print it, but
    /// do not submit it).
    #[arg(long)]
    pub dry_run: bool,
    /// Print where every run stands (finished, partial with its episodes, not started; with
    /// the Slurm state of its task where squeue is present) and a summary line.
    #[arg(long, conflicts_with_all = ["slurm", "only"])]
    pub status: bool,
    /// Train only the run with this index in the grid's order (what each Slurm array task
    /// runs); it resumes the run's checkpoint when there is one.
    #[arg(long, value_name = "N", conflicts_with = "slurm")]
    pub only: Option<usize>,
    /// Submit the unfinished runs to Slurm as one job array instead of training them here.
    #[arg(long)]
    pub slurm: bool,
    /// Slurm partition (sbatch --partition).
    #[arg(long, requires = "slurm")]
    pub partition: Option<String>,
    /// Time limit of each task (sbatch --time, e.g. 2:00:00).
    #[arg(long, requires = "slurm")]
    pub time: Option<String>,
    /// Memory of each task (sbatch --mem, e.g. 4G).
    #[arg(long, requires = "slurm")]
    pub mem: Option<String>,
    /// Slurm account (sbatch --account).
    #[arg(long, requires = "slurm")]
    pub account: Option<String>,
    /// Cores of each task (sbatch --cpus-per-task).
    #[arg(long, default_value_t = 1, value_parser = at_least_one(), requires = "slurm")]
    pub cpus_per_task: usize,
    /// At most K tasks at once (the array's %K throttle).
    #[arg(long, value_name = "K", value_parser = at_least_one(), requires = "slurm")]
    pub max_parallel: Option<usize>,
    /// Seconds before the time limit at which Slurm sends SIGTERM (the task checkpoints and
    /// exits; resubmitting continues it).
    #[arg(long, default_value_t = 120, requires = "slurm")]
    pub signal_before: u32,
    /// Let Slurm requeue a task after a node failure or preemption (sbatch --requeue).
    #[arg(long, requires = "slurm")]
    pub requeue: bool,
    /// A further sbatch argument (repeatable), e.g. --sbatch-arg=--qos=low.
    #[arg(
        long = "sbatch-arg",
        value_name = "ARG",
        allow_hyphen_values = true,
        requires = "slurm"
    )]
    pub sbatch_args: Vec<String>,
}

/// `pcmarl report`.
#[derive(clap::Args, Debug)]
pub struct ReportArgs {
    /// Directory holding run directories (searched recursively), or a previous report
    /// directory (windows.csv, else metrics_runs.csv); run directories beside a kept
    /// windows.csv are added to its runs.
    pub dir: PathBuf,
    /// Output directory.
    #[arg(long)]
    pub out: PathBuf,
    /// The paper's published numbers, shown beside ours.
    #[arg(long, default_value = "experiments/paper_results.toml")]
    pub paper: PathBuf,
    /// Episodes per window.
    #[arg(long, default_value_t = 100, value_parser = at_least_one())]
    pub window: usize,
    /// Windows from this episode on form the "after" region (the paper: 40,000).
    #[arg(long, default_value_t = 40_000)]
    pub start_episode: u64,
}

/// `pcmarl mpe …`.
#[derive(Subcommand, Debug)]
pub enum MpeCommand {
    /// Replay every fixture file in DIR and report `N passed, M failed`.
    Verify {
        /// Directory of fixture JSON files (`format: "mpe-fixture/1"`).
        dir: PathBuf,
    },
    /// Print a scenario's agents, observation sizes and action spaces.
    Info {
        /// The scenario and its arguments.
        #[command(flatten)]
        env: EnvArgs,
    },
    /// Play one episode with random actions and write it as an animated GIF (and PNG frames).
    Render {
        /// The scenario and its arguments.
        #[command(flatten)]
        env: EnvArgs,
        /// Output GIF file.
        #[arg(long, default_value = "episode.gif")]
        out: PathBuf,
        /// Also write every frame as PNG into this directory.
        #[arg(long)]
        png_dir: Option<PathBuf>,
        /// Reset seed.
        #[arg(long, default_value_t = 0, value_parser = seed_value, allow_hyphen_values = true)]
        seed: u64,
        /// Steps to play (1 to 1000).
        #[arg(long, default_value_t = 25, value_parser = RangedU64ValueParser::<usize>::new().range(1..=1000))]
        steps: usize,
        /// Frame size in pixels (square, 16 to 4096).
        #[arg(long, default_value_t = 700, value_parser = frame_size())]
        size: u32,
        /// Frames per second of the GIF.
        #[arg(long, default_value_t = 10, value_parser = RangedU64ValueParser::<u32>::new().range(1..=100))]
        fps: u32,
    },
}

/// `pcmarl bench …`.
#[derive(Subcommand, Debug)]
pub enum BenchCommand {
    /// One update round at simple_spread shapes (3 agents, batch 1024, 64-64), against the
    /// matrix-product peak of the same gemm setup.
    Update {
        /// Number of critics U per agent (1 = MADDPG; more = MADDPG-UPC).
        #[arg(long, default_value_t = 1, value_parser = RangedU64ValueParser::<usize>::new().range(1..=64))]
        critics: usize,
        /// Rounds to time.
        #[arg(long, default_value_t = 100, value_parser = at_least_one())]
        rounds: usize,
        /// Transitions in the replay buffer the minibatches are drawn from (1000000: a full
        /// buffer of a 60,000-episode run, whose rows no longer fit in the caches).
        #[arg(long, default_value_t = 100_000, value_parser = RangedU64ValueParser::<usize>::new().range(1024..=10_000_000))]
        buffer: usize,
        /// Threads the rounds run on (results are the same for any count).
        #[arg(long, default_value_t = 1, value_parser = RangedU64ValueParser::<usize>::new().range(1..=1024))]
        threads: usize,
        /// Keep the critic ensembles' diagnostics of every round (as a run's `diagnostics`).
        #[arg(long)]
        diagnostics: bool,
    },
    /// Environment steps per second with random actions and a reset every 25 steps.
    Env {
        /// The scenario and its arguments.
        #[command(flatten)]
        env: EnvArgs,
        /// Action path to drive.
        #[arg(long, value_enum, default_value_t = ActionMode::Continuous)]
        mode: ActionMode,
        /// Seconds to run.
        #[arg(long, default_value_t = 3.0)]
        seconds: f64,
        /// Threads, each stepping its own environments.
        #[arg(long, default_value_t = 1, value_parser = RangedU64ValueParser::<usize>::new().range(1..=256))]
        threads: usize,
        /// Environments per thread, stepped round-robin.
        #[arg(long, default_value_t = 16, value_parser = RangedU64ValueParser::<usize>::new().range(1..=100_000))]
        envs: usize,
    },
}

/// Scenario, flavour and constructor arguments, shared by every subcommand that makes an
/// environment.
#[derive(clap::Args, Clone, Debug)]
pub struct EnvArgs {
    /// Scenario: simple, simple_adversary, simple_crypto, simple_push, simple_reference,
    /// simple_speaker_listener, simple_spread, simple_tag, simple_world_comm, and (mpe2 flavour
    /// only) collect_treasure, simple_formation, simple_line.
    #[arg(long, default_value = "simple_spread")]
    pub scenario: String,
    /// Implementation to reproduce: mpe2 (maintained package) or openai (the papers' original code).
    #[arg(long, default_value = "mpe2")]
    pub flavour: String,
    /// A scenario constructor argument as KEY=VALUE (repeatable), e.g. --arg N=4 --arg continuous_actions=true.
    #[arg(long = "arg", value_name = "KEY=VALUE")]
    pub args: Vec<String>,
}

impl EnvArgs {
    /// The validated environment config.
    pub fn config(&self) -> anyhow::Result<EnvConfig> {
        let scenario: ScenarioKind = self.scenario.parse()?;
        let flavour: Flavour = self.flavour.parse()?;
        let mut config = EnvConfig::new(scenario, flavour);
        for kv in &self.args {
            let (k, v) = kv
                .split_once('=')
                .ok_or_else(|| anyhow::anyhow!("--arg `{kv}` is not KEY=VALUE (e.g. N=4)"))?;
            config.set(k.trim(), v.trim())?;
        }
        config.validate()?;
        Ok(config)
    }
}

/// Plays one episode with uniformly random actions and returns its frames (reset included).
pub fn random_episode_frames(
    config: &EnvConfig,
    seed: u64,
    steps: usize,
    size: u32,
) -> anyhow::Result<Vec<mpe::render::Frame>> {
    let mut config = config.clone();
    config.max_cycles = None;
    let mut env = mpe::Env::new(config)?;
    env.reset(Some(seed));
    let opts = mpe::render::RenderOptions {
        width: size,
        height: size,
        ..Default::default()
    };
    let mut frames = vec![env.render(&opts)];
    let mut state = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    for _ in 0..steps {
        let actions: Vec<Action> = (0..env.num_agents())
            .map(|i| match env.action_space(i) {
                Space::Discrete(n) => Action::Discrete((next() % *n as u64) as usize),
                Space::Box { dim, .. } => Action::Continuous(
                    (0..*dim)
                        .map(|_| (next() >> 40) as f32 / 16_777_216.0)
                        .collect(),
                ),
            })
            .collect();
        let out = env.step(&actions)?;
        frames.push(env.render(&opts));
        if out.terminations.iter().any(|&t| t) {
            break; // terminate_on_success: every agent reached its target
        }
    }
    Ok(frames)
}

/// Options of `pcmarl train`: the command's own, and a flag for each config key
/// ([`ConfigFlags`]).
#[derive(clap::Args, Debug, Default, PartialEq)]
pub struct TrainArgs {
    /// TOML config file (keys as below; unknown keys are errors).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Continue the run in DIR from its last checkpoint, with its recorded config.
    #[arg(long, value_name = "DIR")]
    pub resume: Option<PathBuf>,
    /// Output directory (default: runs/SCENARIO-LABEL-seedN).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// Threads of the update rounds (default: every core; 0: every core). A run option, not a
    /// config key: results are the same for any count, and a run may resume with another.
    #[arg(long, value_parser = RangedU64ValueParser::<usize>::new().range(0..=crate::config::MAX_THREADS as u64))]
    pub threads: Option<usize>,
    /// A scenario argument KEY=VALUE (repeatable), e.g. --arg num_obstacles=3.
    #[arg(long = "arg", value_name = "KEY=VALUE")]
    pub args: Vec<String>,
    /// The config keys given as flags.
    #[command(flatten)]
    pub keys: ConfigFlags,
}

/// A flag for each config key, which overrides the config file's key of the same name
/// (`--noise-clip` sets `noise_clip`). The fields are the keys: the flags given serialise to
/// the TOML table of the keys they set ([`ConfigFlags::table`]), so a flag reaches its key
/// without a list that names them again.
#[derive(clap::Args, Debug, Default, PartialEq, serde::Serialize)]
pub struct ConfigFlags {
    /// Scenario (simple_spread, simple_tag, simple_adversary, …).
    #[arg(long)]
    #[serde(with = "crate::config::opt_text")]
    pub scenario: Option<ScenarioKind>,
    /// Flavour: openai or mpe2.
    #[arg(long)]
    #[serde(with = "crate::config::opt_text")]
    pub flavour: Option<Flavour>,
    /// Main team size (simple_spread, simple_formation, simple_line N, simple_tag predators,
    /// simple_adversary good agents, collect_treasure collectors).
    #[arg(long, value_parser = at_least_one())]
    pub agents: Option<usize>,
    /// Algorithm of every agent: maddpg, ddpg, matd3, maddpg-pc (or maddpg-3pc, maddpg-3pc-wo-ps).
    #[arg(long)]
    #[serde(with = "crate::config::opt_text")]
    pub algorithm: Option<AlgorithmChoice>,
    /// Algorithm of the adversary team.
    #[arg(long)]
    #[serde(with = "crate::config::opt_text")]
    pub adversaries: Option<AlgorithmChoice>,
    /// Algorithm of the good team.
    #[arg(long)]
    #[serde(with = "crate::config::opt_text")]
    pub good: Option<AlgorithmChoice>,
    /// U, parallel critics per maddpg-pc agent.
    #[arg(long, value_parser = at_least_one())]
    pub critics: Option<usize>,
    /// φ, weight of the shared critic loss, in [0, 1].
    #[arg(long, allow_negative_numbers = true)]
    pub phi: Option<f64>,
    /// Target policy smoothing on or off (true/false).
    #[arg(long, value_name = "BOOL")]
    pub smoothing: Option<bool>,
    /// ς, smoothing noise standard deviation.
    #[arg(long, allow_negative_numbers = true)]
    pub sigma: Option<f64>,
    /// λ, smoothing noise clip.
    #[arg(long, allow_negative_numbers = true)]
    pub noise_clip: Option<f64>,
    /// Clamp noisy target actions to [0, 1] (true/false).
    #[arg(long, value_name = "BOOL")]
    pub clamp_noisy_actions: Option<bool>,
    /// Smoothing noise geometry: elementwise (eq. 13 read literally) or simplex (sum-preserving);
    /// default: simplex for maddpg-pc, elementwise for matd3.
    #[arg(long)]
    #[serde(with = "crate::config::opt_text")]
    pub noise_geometry: Option<NoiseGeometry>,
    /// Also smooth the replay actions the critics are trained on (true/false).
    #[arg(long, value_name = "BOOL")]
    pub smooth_replay_actions: Option<bool>,
    /// σ_e, exploration noise standard deviation of continuous (Box) agents.
    #[arg(long, allow_negative_numbers = true)]
    pub exploration_noise: Option<f64>,
    /// Critic loss convention of maddpg-pc: per-critic or sum.
    #[arg(long)]
    #[serde(with = "crate::config::opt_text")]
    pub critic_loss: Option<CriticLoss>,
    /// Target initialisation: independent or copy.
    #[arg(long)]
    #[serde(with = "crate::config::opt_text")]
    pub target_init: Option<TargetInit>,
    /// Learning rate.
    #[arg(long, allow_negative_numbers = true)]
    pub lr: Option<f64>,
    /// Discount γ, in [0, 1].
    #[arg(long, allow_negative_numbers = true)]
    pub gamma: Option<f64>,
    /// Soft update rate τ, in [0, 1].
    #[arg(long, allow_negative_numbers = true)]
    pub tau: Option<f64>,
    /// Minibatch size.
    #[arg(long, value_parser = at_least_one())]
    pub batch: Option<usize>,
    /// Hidden widths, comma-separated (e.g. 64,64).
    #[arg(long, value_delimiter = ',', value_parser = at_least_one())]
    pub hidden: Option<Vec<usize>>,
    /// Environment steps between update rounds.
    #[arg(long, value_parser = at_least_one())]
    pub update_every: Option<usize>,
    /// Replay capacity.
    #[arg(long, value_parser = at_least_one())]
    pub buffer: Option<usize>,
    /// Episodes to train.
    #[arg(long, value_parser = at_least_one())]
    pub episodes: Option<usize>,
    /// Steps per episode.
    #[arg(long, value_parser = at_least_one())]
    pub episode_len: Option<usize>,
    /// Seed.
    #[arg(long, value_parser = seed_value, allow_hyphen_values = true)]
    #[serde(serialize_with = "crate::config::seed_repr::serialize_opt")]
    pub seed: Option<u64>,
    /// Episodes between checkpoints.
    #[arg(long, value_parser = at_least_one())]
    pub checkpoint_every: Option<usize>,
    /// Write TensorBoard event files into DIR/tb (`--tensorboard` alone: true).
    #[arg(long, value_name = "BOOL", num_args = 0..=1, default_missing_value = "true")]
    pub tensorboard: Option<bool>,
    /// Keep the critic ensembles' diagnostics and write them into DIR/rounds.csv every
    /// `--diagnostics-every` episodes (on with `--tensorboard` too; `--diagnostics` alone: true).
    #[arg(long, value_name = "BOOL", num_args = 0..=1, default_missing_value = "true")]
    pub diagnostics: Option<bool>,
    /// Episodes between the diagnostics (TensorBoard's losses and speed, rounds.csv).
    #[arg(long, value_parser = at_least_one())]
    pub diagnostics_every: Option<usize>,
    /// Episodes between evaluations of the deterministic policies into DIR/evaluations.csv
    /// (0: none).
    #[arg(long)]
    pub eval_every: Option<usize>,
    /// Episodes each evaluation plays.
    #[arg(long, value_parser = at_least_one())]
    pub eval_episodes: Option<usize>,
    /// Episodes between measurements of the critics' values against Monte-Carlo returns into
    /// DIR/values.csv (0: none).
    #[arg(long)]
    pub value_every: Option<usize>,
    /// Fixed start states of each value measurement.
    #[arg(long, value_parser = at_least_one())]
    pub value_states: Option<usize>,
    /// Steps of reward in each Monte-Carlo return.
    #[arg(long, value_parser = at_least_one())]
    pub value_horizon: Option<usize>,
    /// Report label (default: derived from the algorithm).
    #[arg(long)]
    pub label: Option<String>,
    /// Experiment name recorded with the run.
    #[arg(long)]
    pub experiment: Option<String>,
}

impl ConfigFlags {
    /// The keys the given flags set, with their values.
    pub fn table(&self) -> toml::Table {
        toml::Table::try_from(self).expect("flags always serialise")
    }
}

impl TrainArgs {
    /// The config file (or the defaults) with every given flag applied, validated. An error
    /// names the key as the user gave it: `--batch` for a flag, `batch` in FILE for the file.
    pub fn config(&self) -> anyhow::Result<TrainConfig> {
        let (mut c, in_file) = match &self.config {
            Some(p) => {
                let text = std::fs::read_to_string(p)
                    .map_err(|e| anyhow::anyhow!("cannot read config {}: {e}", p.display()))?;
                let c = TrainConfig::parse(&text)
                    .map_err(|e| anyhow::anyhow!("in config {}: {e}", p.display()))?;
                (c, TrainConfig::keys_in(&text))
            }
            None => (TrainConfig::default(), Vec::new()),
        };
        let flags = self.keys.table();
        let mut given: BTreeSet<String> = flags.keys().cloned().collect();
        c.merge(flags)
            .map_err(|e| self.explain(&e, &given, &in_file))?;
        for kv in &self.args {
            let (k, v) = kv
                .split_once('=')
                .ok_or_else(|| anyhow::anyhow!("--arg `{kv}` is not KEY=VALUE (e.g. N=4)"))?;
            let key = format!("scenario_args.{}", k.trim());
            c.set(&key, v.trim())
                .map_err(|e| self.explain(&e, &given, &in_file))?;
            given.insert(key);
        }
        c.validate()
            .map_err(|e| self.explain(&e, &given, &in_file))?;
        Ok(c)
    }

    /// Says where the offending value came from.
    fn explain(
        &self,
        e: &ConfigError,
        given: &BTreeSet<String>,
        in_file: &[String],
    ) -> anyhow::Error {
        let flag = |key: &str| match key.strip_prefix("scenario_args.") {
            Some(arg) => format!("--arg {arg}=…"),
            None => format!("--{}", key.replace('_', "-")),
        };
        let from_flags = given.contains(&e.key)
            || (e.key == "scenario_args" && given.iter().any(|k| k.starts_with("scenario_args.")));
        let from_file = in_file
            .iter()
            .any(|k| k == &e.key || k.starts_with(&format!("{}.", e.key)));
        if e.key.is_empty() {
            anyhow::anyhow!("{e}")
        } else if from_flags {
            let key = if e.key == "scenario_args" {
                "scenario_args.…"
            } else {
                &e.key
            };
            anyhow::anyhow!("{}: {e}", flag(key))
        } else if let (true, Some(p)) = (from_file, &self.config) {
            anyhow::anyhow!("in config {}: {e}", p.display())
        } else {
            anyhow::anyhow!("{e} (the default)")
        }
    }

    /// `--resume` takes the run's recorded config: refuse flags that would silently be ignored
    /// (the run options `--quiet` and `--threads` apply).
    pub fn ensure_no_overrides(&self) -> anyhow::Result<()> {
        let probe = TrainArgs {
            resume: self.resume.clone(),
            quiet: self.quiet,
            threads: self.threads,
            ..Default::default()
        };
        if *self != probe {
            anyhow::bail!("--resume continues a run with the config recorded in its directory; remove the other options (or start a new run with --out)");
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(args: &[&str]) -> Result<Cli, clap::Error> {
        Cli::try_parse_from(std::iter::once("pcmarl").chain(args.iter().copied()))
    }

    fn train_error(args: &[&str]) -> String {
        match parse(args).unwrap().command {
            Command::Train(t) => t.config().unwrap_err().to_string(),
            _ => unreachable!(),
        }
    }

    #[test]
    fn errors_name_the_flag_the_user_typed() {
        let e = train_error(&["train", "--batch", "1024", "--buffer", "20000"]);
        assert!(e.starts_with("--batch:"), "{e}");
        assert!(e.contains("buffer 20000"), "{e}");
        assert!(
            !e.contains("batch_size") && !e.contains("buffer_capacity"),
            "{e}"
        );
        let e = train_error(&["train", "--noise-clip", "-1"]);
        assert!(
            e.starts_with("--noise-clip: `noise_clip` = -1 is out of range"),
            "{e}"
        );
        let e = train_error(&["train", "--arg", "N=0"]);
        assert!(
            e.starts_with("--arg scenario_args.…") || e.starts_with("--arg"),
            "{e}"
        );
    }

    #[test]
    fn errors_name_the_key_of_the_file() {
        let dir = std::env::temp_dir().join(format!("pcmarl-args-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("c.toml");
        std::fs::write(&p, "phi = 2.0\n").unwrap();
        let e = train_error(&["train", "--config", p.to_str().unwrap()]);
        assert!(
            e.starts_with(&format!(
                "in config {}: `phi` = 2 is out of range",
                p.display()
            )),
            "{e}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn typed_flags_are_checked_by_clap() {
        for args in [
            ["train", "--flavour", "gym"],
            ["train", "--algorithm", "sac"],
            ["train", "--batch", "0"],
            ["train", "--target-init", "zeros"],
        ] {
            let e = parse(&args).unwrap_err().to_string();
            assert!(e.contains(args[1]), "{e}");
        }
        assert!(parse(&["mpe", "render", "--size", "100000"]).is_err());
    }

    #[test]
    fn tensorboard_is_a_flag_that_also_takes_a_value() {
        let config = |args: &[&str]| match parse(args).unwrap().command {
            Command::Train(t) => t.config().unwrap(),
            _ => unreachable!(),
        };
        let c = config(&["train", "--tensorboard", "--eval-every", "50"]);
        assert!(c.tensorboard);
        assert_eq!(
            (c.eval_every, c.eval_episodes, c.diagnostics_every),
            (50, 10, 100)
        );
        assert!(!config(&["train", "--tensorboard", "false"]).tensorboard);
        assert!(!config(&["train"]).tensorboard);
        assert!(parse(&["train", "--eval-episodes", "0"]).is_err());
    }

    /// Every flag of [`ConfigFlags`] is a config key: setting it is never an unknown key.
    #[test]
    fn every_config_flag_is_a_config_key() {
        use clap::Args;
        let command = ConfigFlags::augment_args(clap::Command::new("train"));
        let ids: Vec<String> = command
            .get_arguments()
            .map(|a| a.get_id().to_string())
            .collect();
        assert!(ids.len() > 30, "{ids:?}");
        for id in ids {
            if let Err(e) = TrainConfig::default().set(&id, "0") {
                assert!(!e.message.contains("unknown field"), "--{id}: {e}");
            }
        }
    }

    /// Flags override the file's keys, and the huge seeds they may give are kept exactly.
    #[test]
    fn flags_set_their_keys() {
        let c = match parse(&[
            "train",
            "--seed",
            "18446744073709551615",
            "--hidden",
            "32,16",
            "--algorithm",
            "matd3",
            "--agents",
            "4",
        ])
        .unwrap()
        .command
        {
            Command::Train(t) => t.config().unwrap(),
            _ => unreachable!(),
        };
        assert_eq!(c.seed, u64::MAX);
        assert_eq!(c.hidden, vec![32, 16]);
        assert_eq!(c.algorithm.to_string(), "matd3");
        assert_eq!(c.agents, Some(4));
    }
}
