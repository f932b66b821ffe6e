//! Loading trained policies from checkpoints: evaluation episodes and episode animations.

use std::path::{Path, PathBuf};

use learners::ActionKind;
use learners::Learner;

use crate::checkpoint;
use crate::config::TrainConfig;
use crate::run::csv_log::RowValues;
use crate::tracked_env::EpisodeIndicators;

/// A trained policy and the environment it was trained in.
pub struct Policy {
    /// The run's config.
    pub config: TrainConfig,
    /// A fresh environment of the run's scenario.
    pub env: mpe::Env,
    /// The learner with the checkpoint's weights.
    pub learner: Learner<f32>,
    /// Episodes the checkpoint had trained.
    pub episodes_trained: usize,
}

/// The checkpoint file for a run directory or a checkpoint path.
pub fn checkpoint_path(path: &Path) -> PathBuf {
    if path.is_dir() {
        path.join(checkpoint::FILE)
    } else {
        path.to_path_buf()
    }
}

/// Loads the policy stored in a run directory or checkpoint file.
pub fn load_policy(path: &Path) -> anyhow::Result<Policy> {
    let ckpt = checkpoint::load(&checkpoint_path(path))?;
    let config = ckpt.meta.config.clone();
    let env = mpe::Env::new(config.env_config()?)?;
    let adversary: Vec<bool> = (0..env.num_agents()).map(|i| env.is_adversary(i)).collect();
    let action_dims: Vec<usize> = (0..env.num_agents()).map(|i| env.action_dim(i)).collect();
    if ckpt.meta.obs_dims != env.obs_dims() || ckpt.meta.action_dims != action_dims {
        anyhow::bail!(
            "checkpoint does not fit its own scenario: observation sizes {:?} vs {:?}",
            ckpt.meta.obs_dims,
            env.obs_dims()
        );
    }
    let settings = config.settings(&adversary);
    settings
        .validate(adversary.len())
        .map_err(|e| anyhow::anyhow!("checkpoint {}: {e}", path.display()))?;
    // Acting needs the networks only: the size check without the replay buffer.
    let acting = learners::Settings {
        buffer: 0,
        ..settings.clone()
    };
    crate::memory::check(&acting, env.obs_dims(), &action_dims)
        .map_err(|e| anyhow::anyhow!("checkpoint {}: {e}", path.display()))?;
    let mut learner = Learner::new(&settings, env.obs_dims(), &action_dims)?;
    ckpt.restore_learner(&mut learner)?;
    Ok(Policy {
        config,
        env,
        learner,
        episodes_trained: ckpt.meta.episodes_done,
    })
}

/// The networks of any run's checkpoint (a particle environment's or an own one's), with its
/// metadata: what `pcmarl.load_policy` acts with.
pub fn load_networks(path: &Path) -> anyhow::Result<(crate::checkpoint::Meta, Learner<f32>)> {
    let ckpt = checkpoint::load(&checkpoint_path(path))?;
    if ckpt.meta.external.is_none() {
        let policy = load_policy(path)?;
        return Ok((ckpt.meta, policy.learner));
    }
    let meta = &ckpt.meta;
    let n = meta.agents.len();
    if meta.adversary.len() != n || meta.obs_dims.len() != n || meta.action_dims.len() != n {
        anyhow::bail!(
            "checkpoint {}: its agents, teams and sizes do not match in count",
            path.display()
        );
    }
    let settings = meta.config.settings(&meta.adversary);
    settings
        .validate(n)
        .map_err(|e| anyhow::anyhow!("checkpoint {}: {e}", path.display()))?;
    let acting = learners::Settings {
        buffer: 0,
        ..settings.clone()
    };
    crate::memory::check(&acting, &meta.obs_dims, &meta.action_dims)
        .map_err(|e| anyhow::anyhow!("checkpoint {}: {e}", path.display()))?;
    let kinds = external_action_kinds(&meta.external.as_ref().expect("checked").spaces, n)
        .map_err(|e| anyhow::anyhow!("checkpoint {}: {e}", path.display()))?;
    let mut learner =
        Learner::with_action_kinds(&settings, &meta.obs_dims, &meta.action_dims, &kinds)?;
    ckpt.restore_learner(&mut learner)?;
    Ok((ckpt.meta, learner))
}

/// The action kinds of an own environment's agents from the spaces its checkpoint records
/// (`[{"action": "discrete" | "simplex" | "box", ...}, ...]`, one entry per agent).
pub fn external_action_kinds(spaces: &str, agents: usize) -> anyhow::Result<Vec<ActionKind>> {
    let entries: Vec<serde_json::Value> = serde_json::from_str(spaces)
        .map_err(|e| anyhow::anyhow!("its spaces are not readable: {e}"))?;
    if entries.len() != agents {
        anyhow::bail!(
            "its spaces describe {} agents, its networks {agents}",
            entries.len()
        );
    }
    entries
        .iter()
        .map(|e| match e.get("action").and_then(|a| a.as_str()) {
            Some("discrete") | Some("simplex") => Ok(ActionKind::Simplex),
            Some("box") => Ok(ActionKind::Box),
            other => anyhow::bail!("unknown action kind {other:?} in its spaces"),
        })
        .collect()
}

/// One evaluation episode.
#[derive(Clone, Debug)]
pub struct EvalEpisode {
    /// All-agent summed return.
    pub return_all: f64,
    /// Per-agent returns.
    pub returns: Vec<f64>,
    /// The task indicators, accumulated as a training episode's are.
    pub indicators: EpisodeIndicators,
}

impl EvalEpisode {
    /// The episode's values as a row of episodes.csv has them.
    pub fn values(&self) -> RowValues {
        RowValues {
            total: self.return_all,
            agents: self.returns.clone(),
            indicators: self.indicators.values(),
        }
    }
}

impl Policy {
    /// Plays `episodes` episodes (see [`play`]).
    pub fn play(
        &mut self,
        episodes: usize,
        deterministic: bool,
        seed: u64,
        on_step: impl FnMut(&mpe::Env),
    ) -> anyhow::Result<Vec<EvalEpisode>> {
        let len = self.config.episode_len;
        let (env, learner) = (&mut self.env, &mut self.learner);
        play(env, learner, len, episodes, deterministic, seed, on_step)
    }
}

/// Plays `episodes` episodes of `episode_len` steps in `env` with `learner`'s actors
/// (stochastic Gumbel-softmax actions, or the deterministic `softmax(logits)`, which draws
/// nothing from the learner's random stream), the first reset seeded with `seed` and the
/// later ones continuing its stream; `on_step` sees the env after each step.
pub fn play(
    env: &mut mpe::Env,
    learner: &mut Learner<f32>,
    episode_len: usize,
    episodes: usize,
    deterministic: bool,
    seed: u64,
    mut on_step: impl FnMut(&mpe::Env),
) -> anyhow::Result<Vec<EvalEpisode>> {
    let n = env.num_agents();
    let mut obs = vec![0.0f32; env.total_obs_dim()];
    let mut actions = vec![0.0f32; env.total_action_dim()];
    let mut rewards = vec![0.0f64; n];
    let mut out = Vec::with_capacity(episodes);
    for k in 0..episodes {
        env.reset_flat((k == 0).then_some(seed), &mut obs)?;
        on_step(env);
        let mut ep = EvalEpisode {
            return_all: 0.0,
            returns: vec![0.0; n],
            indicators: EpisodeIndicators::default(),
        };
        for _ in 0..episode_len {
            if deterministic {
                learner.act_deterministic(&obs, &mut actions);
            } else {
                learner.act(&obs, &mut actions);
            }
            env.step_flat(&actions, &mut obs, &mut rewards)?;
            on_step(env);
            for (r, x) in ep.returns.iter_mut().zip(&rewards) {
                *r += x;
            }
            ep.indicators.add(&env.indicators());
        }
        ep.return_all = ep.returns.iter().sum();
        out.push(ep);
    }
    Ok(out)
}

/// Mean and population standard deviation.
pub fn mean_std(xs: &[f64]) -> (f64, f64) {
    let n = xs.len().max(1) as f64;
    let m = xs.iter().sum::<f64>() / n;
    let v = xs.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / n;
    (m, v.sqrt())
}
