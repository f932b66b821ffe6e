//! The environment interface the training loop drives.

use std::fmt;

/// A multi-agent environment with flat buffers: observations and actions are all agents'
/// vectors concatenated in agent order; rewards are one per agent.
///
/// The set of agents is fixed: every agent acts at every step, and an episode ends for all of
/// them at once ([`Ending`]).
pub trait MultiAgentEnv {
    /// Number of agents.
    fn num_agents(&self) -> usize;
    /// Observation size of agent `i`.
    fn obs_dim(&self, i: usize) -> usize;
    /// Action size of agent `i` (the width of its actor's output).
    fn action_dim(&self, i: usize) -> usize;
    /// What agent `i`'s actions are; a point of the simplex unless the environment says
    /// otherwise (the particle environments' soft actions).
    fn action_kind(&self, _i: usize) -> ActionKind {
        ActionKind::Simplex
    }
    /// Starts an episode (reseeding when `seed` is given) and writes the first observations.
    fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]) -> Result<(), EnvError>;
    /// Applies `actions`, writes the next observations and the rewards, and says whether the
    /// episode goes on.
    fn step(
        &mut self,
        actions: &[f32],
        obs: &mut [f32],
        rewards: &mut [f64],
    ) -> Result<Ending, EnvError>;
}

impl<E: MultiAgentEnv + ?Sized> MultiAgentEnv for Box<E> {
    fn num_agents(&self) -> usize {
        (**self).num_agents()
    }
    fn obs_dim(&self, i: usize) -> usize {
        (**self).obs_dim(i)
    }
    fn action_dim(&self, i: usize) -> usize {
        (**self).action_dim(i)
    }
    fn action_kind(&self, i: usize) -> ActionKind {
        (**self).action_kind(i)
    }
    fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]) -> Result<(), EnvError> {
        (**self).reset(seed, obs)
    }
    fn step(
        &mut self,
        actions: &[f32],
        obs: &mut [f32],
        rewards: &mut [f64],
    ) -> Result<Ending, EnvError> {
        (**self).step(actions, obs, rewards)
    }
}

/// How an episode stands after a step.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Ending {
    /// The episode goes on.
    Running,
    /// A terminal state was reached: the transition's target does not bootstrap
    /// (`y = r`).
    Terminated,
    /// Cut by a time limit: the next state still has a value, so the target bootstraps as
    /// usual (`y = r + γ·Q′(o′, a′)`).
    Truncated,
}

/// The kind of an agent's actions, which sets its actor's output head.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ActionKind {
    /// A point of the probability simplex: the Gumbel-softmax actor (the particle
    /// environments' soft actions, or a distribution whose index a discrete environment takes).
    Simplex,
    /// A vector in `[−1, 1]ⁿ`: a deterministic actor squashed by `tanh`, with Gaussian
    /// exploration noise (the environment maps `[−1, 1]` onto its own bounds).
    Box,
}

/// An error reported by an environment.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct EnvError(pub String);

impl fmt::Display for EnvError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for EnvError {}

/// Observation sizes of all agents.
pub fn obs_dims<E: MultiAgentEnv + ?Sized>(env: &E) -> Vec<usize> {
    (0..env.num_agents()).map(|i| env.obs_dim(i)).collect()
}

/// Action sizes of all agents.
pub fn action_dims<E: MultiAgentEnv + ?Sized>(env: &E) -> Vec<usize> {
    (0..env.num_agents()).map(|i| env.action_dim(i)).collect()
}

/// Action kinds of all agents.
pub fn action_kinds<E: MultiAgentEnv + ?Sized>(env: &E) -> Vec<ActionKind> {
    (0..env.num_agents()).map(|i| env.action_kind(i)).collect()
}
