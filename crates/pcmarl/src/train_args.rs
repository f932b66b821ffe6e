//! `pcmarl train` flags: a config file and per-key overrides.

use std::path::PathBuf;

use crate::config::TrainConfig;

/// Options of `pcmarl train`; every flag overrides the config file's key of the same name.
#[derive(clap::Args, Debug, Default)]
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
    /// Scenario (simple_spread, simple_tag, simple_adversary, …).
    #[arg(long)]
    pub scenario: Option<String>,
    /// Flavour: openai or mpe2.
    #[arg(long)]
    pub flavour: Option<String>,
    /// A scenario argument KEY=VALUE (repeatable), e.g. --arg num_obstacles=3.
    #[arg(long = "arg", value_name = "KEY=VALUE")]
    pub args: Vec<String>,
    /// Main team size (simple_spread N, simple_tag predators, simple_adversary good agents).
    #[arg(long)]
    pub agents: Option<usize>,
    /// Algorithm of every agent: maddpg, ddpg, matd3, maddpg-pc (or maddpg-3pc, maddpg-3pc-wo-ps).
    #[arg(long)]
    pub algorithm: Option<String>,
    /// Algorithm of the adversary team.
    #[arg(long)]
    pub adversaries: Option<String>,
    /// Algorithm of the good team.
    #[arg(long)]
    pub good: Option<String>,
    /// U, parallel critics per maddpg-pc agent.
    #[arg(long)]
    pub critics: Option<usize>,
    /// φ, weight of the shared critic loss.
    #[arg(long)]
    pub phi: Option<f64>,
    /// Target policy smoothing on or off (true/false).
    #[arg(long, value_name = "BOOL")]
    pub smoothing: Option<bool>,
    /// ς, smoothing noise standard deviation.
    #[arg(long)]
    pub sigma: Option<f64>,
    /// λ, smoothing noise clip.
    #[arg(long)]
    pub noise_clip: Option<f64>,
    /// Clamp noisy target actions to [0, 1] (true/false).
    #[arg(long, value_name = "BOOL")]
    pub clamp_noisy_actions: Option<bool>,
    /// Target initialisation: independent or copy.
    #[arg(long)]
    pub target_init: Option<String>,
    /// Learning rate.
    #[arg(long)]
    pub lr: Option<f64>,
    /// Discount γ.
    #[arg(long)]
    pub gamma: Option<f64>,
    /// Soft update rate τ.
    #[arg(long)]
    pub tau: Option<f64>,
    /// Minibatch size.
    #[arg(long)]
    pub batch: Option<usize>,
    /// Hidden widths, comma-separated (e.g. 64,64).
    #[arg(long, value_delimiter = ',')]
    pub hidden: Option<Vec<usize>>,
    /// Environment steps between update rounds.
    #[arg(long)]
    pub update_every: Option<usize>,
    /// Replay capacity.
    #[arg(long)]
    pub buffer: Option<usize>,
    /// Episodes to train.
    #[arg(long)]
    pub episodes: Option<usize>,
    /// Steps per episode.
    #[arg(long)]
    pub episode_len: Option<usize>,
    /// Seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Episodes between checkpoints.
    #[arg(long)]
    pub checkpoint_every: Option<usize>,
    /// Report label (default: derived from the algorithm).
    #[arg(long)]
    pub label: Option<String>,
    /// Experiment name recorded with the run.
    #[arg(long)]
    pub experiment: Option<String>,
}

macro_rules! overrides {
    ($self:ident, $cfg:ident; $($field:ident),*; $($opt:ident),*) => {{
        $( if let Some(v) = &$self.$field { $cfg.$field = v.clone(); } )*
        $( if let Some(v) = &$self.$opt { $cfg.$opt = Some(v.clone()); } )*
    }};
}

impl TrainArgs {
    /// The config file (or the defaults) with every given flag applied, validated.
    pub fn config(&self) -> anyhow::Result<TrainConfig> {
        let mut c = match &self.config {
            Some(p) => TrainConfig::load(p)?,
            None => TrainConfig::default(),
        };
        overrides!(self, c;
            scenario, flavour, algorithm, critics, phi, smoothing, sigma, noise_clip,
            clamp_noisy_actions, target_init, lr, gamma, tau, batch, hidden, update_every, buffer,
            episodes, episode_len, seed, checkpoint_every, label, experiment;
            agents, adversaries, good);
        for kv in &self.args {
            let (k, v) = kv
                .split_once('=')
                .ok_or_else(|| anyhow::anyhow!("--arg `{kv}` is not KEY=VALUE (e.g. N=4)"))?;
            c.set(&format!("scenario_args.{}", k.trim()), v.trim())?;
        }
        c.validate()?;
        Ok(c)
    }

    /// `--resume` takes the run's recorded config: refuse flags that would silently be ignored.
    pub fn ensure_no_overrides(&self) -> anyhow::Result<()> {
        let probe = TrainArgs {
            resume: self.resume.clone(),
            quiet: self.quiet,
            ..Default::default()
        };
        if format!("{self:?}") != format!("{probe:?}") {
            anyhow::bail!("--resume continues a run with the config recorded in its directory; remove the other options (or start a new run with --out)");
        }
        Ok(())
    }
}
