//! A minimal training loop: environment, learner and replay buffer; no files, no printing.

use std::time::{Duration, Instant};

use crate::env::{action_dims, action_kinds, obs_dims, Ending, MultiAgentEnv};
use crate::error::Error;
use crate::learner::Learner;
use crate::replay::Replay;
use crate::settings::Settings;

/// Returns of one finished episode.
#[derive(Clone, Debug, PartialEq)]
pub struct EpisodeReport {
    /// Episode number, from 0.
    pub episode: usize,
    /// The episode's return summed over all agents (the original MADDPG's "episode reward").
    pub total_return: f64,
    /// Each agent's own return.
    pub agent_returns: Vec<f64>,
    /// Steps the episode took.
    pub steps: usize,
    /// How it ended: [`Ending::Terminated`] or [`Ending::Truncated`] by the environment, or
    /// [`Ending::Running`] when cut at `episode_len` steps (a time limit, so not terminal).
    pub ending: Ending,
}

/// Runs episodes of at most `settings.episode_len` steps: actions from the learner, every
/// transition stored with done = 1 only when the environment reports a terminal state (a
/// truncation, or the cut at `episode_len`, is a time limit: done = 0, so the target still
/// bootstraps), and an update round every `update_every` global steps once the buffer holds
/// `batch · episode_len` transitions.
pub struct Trainer<E> {
    env: E,
    learner: Learner<f32>,
    replay: Replay,
    env_seed: Option<u64>,
    obs: Vec<f32>,
    next_obs: Vec<f32>,
    actions: Vec<f32>,
    rewards: Vec<f64>,
    dones: Vec<bool>,
    returns: Vec<f64>,
    global_step: u64,
    episodes: usize,
    update_time: Duration,
    round_micros: Vec<u32>,
}

impl<E: MultiAgentEnv> Trainer<E> {
    /// A trainer with a fresh learner and an empty buffer of `settings.buffer`;
    /// the first reset seeds the environment with `env_seed`, later resets continue its stream.
    pub fn new(env: E, settings: &Settings, env_seed: Option<u64>) -> Result<Self, Error> {
        let (od, ad) = (obs_dims(&env), action_dims(&env));
        let learner = Learner::with_action_kinds(settings, &od, &ad, &action_kinds(&env))?;
        let replay = Replay::new(settings.buffer, &od, &ad)?;
        let n = od.len();
        let (ow, aw) = (od.iter().sum(), ad.iter().sum());
        Ok(Trainer {
            env,
            learner,
            replay,
            env_seed,
            obs: vec![0.0; ow],
            next_obs: vec![0.0; ow],
            actions: vec![0.0; aw],
            rewards: vec![0.0; n],
            dones: vec![false; n],
            returns: vec![0.0; n],
            global_step: 0,
            episodes: 0,
            update_time: Duration::ZERO,
            round_micros: Vec::new(),
        })
    }

    /// Plays one episode (until the environment ends it, or `episode_len` steps), storing every
    /// transition and running the update rounds that fall due, and returns its returns.
    pub fn run_episode(&mut self) -> Result<EpisodeReport, Error> {
        let s = self.learner.settings();
        let (len, every, warmup) = (s.episode_len, s.update_every as u64, s.warmup());
        self.env
            .reset(self.env_seed.take(), &mut self.obs)
            .map_err(|e| Error::Env(e.0))?;
        self.returns.fill(0.0);
        let (mut steps, mut ending) = (0, Ending::Running);
        while steps < len && ending == Ending::Running {
            self.learner.act(&self.obs, &mut self.actions);
            ending = self
                .env
                .step(&self.actions, &mut self.next_obs, &mut self.rewards)
                .map_err(|e| Error::Env(e.0))?;
            steps += 1;
            self.dones.fill(ending == Ending::Terminated);
            self.replay.push(
                &self.obs,
                &self.actions,
                &self.rewards,
                &self.next_obs,
                &self.dones,
            );
            for (r, &x) in self.returns.iter_mut().zip(&self.rewards) {
                *r += x;
            }
            std::mem::swap(&mut self.obs, &mut self.next_obs);
            self.global_step += 1;
            if self.global_step.is_multiple_of(every) && self.replay.len() >= warmup {
                let t = Instant::now();
                self.learner.update_round(&self.replay)?;
                let took = t.elapsed();
                self.update_time += took;
                self.round_micros
                    .push(u32::try_from(took.as_micros()).unwrap_or(u32::MAX));
            }
        }
        let report = EpisodeReport {
            episode: self.episodes,
            total_return: self.returns.iter().sum(),
            agent_returns: self.returns.clone(),
            steps,
            ending,
        };
        self.episodes += 1;
        Ok(report)
    }

    /// Runs `episodes` more episodes, calling `on_episode` after each.
    pub fn run(
        &mut self,
        episodes: usize,
        mut on_episode: impl FnMut(&EpisodeReport),
    ) -> Result<(), Error> {
        for _ in 0..episodes {
            on_episode(&self.run_episode()?);
        }
        Ok(())
    }

    /// The learner.
    pub fn learner(&self) -> &Learner<f32> {
        &self.learner
    }

    /// The learner, writable (e.g. to restore a checkpoint).
    pub fn learner_mut(&mut self) -> &mut Learner<f32> {
        &mut self.learner
    }

    /// The replay buffer.
    pub fn replay(&self) -> &Replay {
        &self.replay
    }

    /// The replay buffer, writable.
    pub fn replay_mut(&mut self) -> &mut Replay {
        &mut self.replay
    }

    /// The environment.
    pub fn env(&self) -> &E {
        &self.env
    }

    /// The environment, writable (stepping it between episodes changes what training sees).
    pub fn env_mut(&mut self) -> &mut E {
        &mut self.env
    }

    /// Wall time spent in update rounds by this trainer, and the number of those rounds (the
    /// figure to hold against `pcmarl bench update`; not restored from checkpoints).
    pub fn update_time(&self) -> (Duration, u64) {
        (self.update_time, self.round_micros.len() as u64)
    }

    /// The wall time of each of those rounds in microseconds, in the order they ran: its
    /// median and tail tell a machine's noise from a round that became slower.
    pub fn round_micros(&self) -> &[u32] {
        &self.round_micros
    }

    /// Environment steps taken so far.
    pub fn global_step(&self) -> u64 {
        self.global_step
    }

    /// Episodes finished so far.
    pub fn episodes(&self) -> usize {
        self.episodes
    }

    /// Sets the step and episode counters, when resuming from a checkpoint taken between
    /// episodes (with the learner, buffer and environment restored separately).
    pub fn set_progress(&mut self, global_step: u64, episodes: usize) {
        self.global_step = global_step;
        self.episodes = episodes;
        self.env_seed = None;
    }
}

/// Trains a fresh learner for `episodes` episodes and returns every episode's report.
pub fn train<E: MultiAgentEnv>(
    env: E,
    settings: &Settings,
    env_seed: Option<u64>,
    episodes: usize,
) -> Result<(Learner<f32>, Vec<EpisodeReport>), Error> {
    let mut t = Trainer::new(env, settings, env_seed)?;
    let mut reports = Vec::with_capacity(episodes);
    t.run(episodes, |r| reports.push(r.clone()))?;
    Ok((t.learner, reports))
}
