//! [`MultiAgentEnv`] for the particle environments of the `mpe` crate.

use crate::env::{Ending, EnvError, MultiAgentEnv};

impl MultiAgentEnv for mpe::Env {
    fn num_agents(&self) -> usize {
        mpe::Env::num_agents(self)
    }

    fn obs_dim(&self, i: usize) -> usize {
        mpe::Env::obs_dim(self, i)
    }

    fn action_dim(&self, i: usize) -> usize {
        mpe::Env::action_dim(self, i)
    }

    fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]) -> Result<(), EnvError> {
        self.reset_flat(seed, obs)
            .map_err(|e| EnvError(e.to_string()))
    }

    fn step(
        &mut self,
        actions: &[f32],
        obs: &mut [f32],
        rewards: &mut [f64],
    ) -> Result<Ending, EnvError> {
        let status = self
            .step_flat(actions, obs, rewards)
            .map_err(|e| EnvError(e.to_string()))?;
        Ok(if status.terminated {
            Ending::Terminated
        } else if status.truncated {
            Ending::Truncated
        } else {
            Ending::Running
        })
    }
}
