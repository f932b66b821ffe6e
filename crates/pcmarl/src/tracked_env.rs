//! The environment as the learners see it, plus what the logs need: per-episode task indicators
//! and the time spent stepping.

use std::time::{Duration, Instant};

use learners::{Ending, EnvError, MultiAgentEnv};

/// Task indicators accumulated over one episode.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct EpisodeIndicators {
    /// Overlapping agent pairs, summed over the episode's steps.
    pub collisions: u64,
    /// Captures of the prey, summed over steps.
    pub captures: u64,
    /// Occupied landmarks, summed over steps (divide by `steps` for the mean).
    pub occupied_sum: u64,
    /// The scenario's target distance, summed over steps.
    pub min_dist_sum: f64,
    /// Steps taken.
    pub steps: u64,
}

impl EpisodeIndicators {
    /// Adds a step whose state has the indicators `ind`.
    pub fn add(&mut self, ind: &mpe::Indicators) {
        self.collisions += ind.collisions as u64;
        self.captures += ind.captures as u64;
        self.occupied_sum += ind.occupied_landmarks as u64;
        self.min_dist_sum += ind.min_dist;
        self.steps += 1;
    }

    /// Mean occupied landmarks per step.
    pub fn occupied_mean(&self) -> f64 {
        self.occupied_sum as f64 / self.steps.max(1) as f64
    }

    /// Mean target distance per step.
    pub fn min_dist_mean(&self) -> f64 {
        self.min_dist_sum / self.steps.max(1) as f64
    }

    /// The values of episodes.csv's indicator columns, in the order of
    /// [`crate::run::csv_log::INDICATORS`].
    pub fn values(&self) -> Vec<f64> {
        vec![
            self.collisions as f64,
            self.occupied_mean(),
            self.captures as f64,
            self.min_dist_mean(),
        ]
    }
}

/// An `mpe::Env` that records task indicators and stepping time.
pub struct TrackedEnv {
    /// The environment.
    pub env: mpe::Env,
    /// Indicators of the episode in progress (cleared by `reset`).
    pub episode: EpisodeIndicators,
    /// Total time spent in `reset` and `step`.
    pub time: Duration,
}

impl TrackedEnv {
    /// Wraps an environment.
    pub fn new(env: mpe::Env) -> Self {
        TrackedEnv {
            env,
            episode: EpisodeIndicators::default(),
            time: Duration::ZERO,
        }
    }
}

impl MultiAgentEnv for TrackedEnv {
    fn num_agents(&self) -> usize {
        self.env.num_agents()
    }

    fn obs_dim(&self, i: usize) -> usize {
        self.env.obs_dim(i)
    }

    fn action_dim(&self, i: usize) -> usize {
        self.env.action_dim(i)
    }

    fn action_kind(&self, i: usize) -> learners::ActionKind {
        MultiAgentEnv::action_kind(&self.env, i)
    }

    fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]) -> Result<(), EnvError> {
        let t = Instant::now();
        self.episode = EpisodeIndicators::default();
        let r = MultiAgentEnv::reset(&mut self.env, seed, obs);
        self.time += t.elapsed();
        r
    }

    fn step(
        &mut self,
        actions: &[f32],
        obs: &mut [f32],
        rewards: &mut [f64],
    ) -> Result<Ending, EnvError> {
        let t = Instant::now();
        let r = MultiAgentEnv::step(&mut self.env, actions, obs, rewards);
        let ind = self.env.indicators();
        self.time += t.elapsed();
        let ending = r?;
        self.episode.add(&ind);
        Ok(ending)
    }
}

/// An environment a run trains on: a particle environment ([`TrackedEnv`]) or one of the
/// user's own, stepped by the Python bindings. Besides stepping, a run needs what its log
/// adds after the returns, the time spent stepping, and the state a checkpoint keeps.
pub trait RunEnv: MultiAgentEnv {
    /// The values of the columns of episodes.csv after the returns
    /// ([`crate::run::log_columns`]) for the episode that just ended (`steps` long).
    fn indicator_values(&self, steps: usize) -> Vec<f64>;
    /// Total time spent in `reset` and `step`.
    fn env_time(&self) -> Duration;
    /// What a checkpoint keeps of the environment, between episodes.
    fn save(&self) -> anyhow::Result<SavedEnv>;
    /// Restores what [`RunEnv::save`] kept.
    fn restore(&mut self, saved: &SavedEnv) -> anyhow::Result<()>;
}

/// The environment's part of a checkpoint.
#[derive(Clone, Debug, PartialEq)]
pub enum SavedEnv {
    /// A particle environment's full dynamic state.
    Particle(Box<crate::checkpoint::EnvState>),
    /// An own environment's random state, as it describes it (`None`: it keeps none that can
    /// be saved, and a resumed run continues without it).
    External(Option<String>),
}

impl<E: RunEnv + ?Sized> RunEnv for Box<E> {
    fn indicator_values(&self, steps: usize) -> Vec<f64> {
        (**self).indicator_values(steps)
    }
    fn env_time(&self) -> Duration {
        (**self).env_time()
    }
    fn save(&self) -> anyhow::Result<SavedEnv> {
        (**self).save()
    }
    fn restore(&mut self, saved: &SavedEnv) -> anyhow::Result<()> {
        (**self).restore(saved)
    }
}

impl RunEnv for TrackedEnv {
    fn indicator_values(&self, _steps: usize) -> Vec<f64> {
        self.episode.values()
    }

    fn env_time(&self) -> Duration {
        self.time
    }

    fn save(&self) -> anyhow::Result<SavedEnv> {
        Ok(SavedEnv::Particle(Box::new(
            crate::checkpoint::EnvState::of(&self.env),
        )))
    }

    fn restore(&mut self, saved: &SavedEnv) -> anyhow::Result<()> {
        match saved {
            SavedEnv::Particle(s) => s.restore(&mut self.env),
            SavedEnv::External(_) => {
                anyhow::bail!("the checkpoint is of an own environment, not a particle one")
            }
        }
    }
}
