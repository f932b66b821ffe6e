//! Replay buffer of joint transitions in flat f32 arrays.

use crate::error::{invalid, Error};
use crate::kernels::prefetch::{advise_huge_pages, prefetch};
use crate::rng::Rng;

/// A FIFO buffer of joint transitions `(o, a, r, o', done)` for all agents at once.
///
/// Each array holds one row per transition: all agents' observations concatenated in agent
/// order (f32), all actions (f32), one reward per agent (f32), all next observations (f32) and
/// one done flag per agent (u8). Bytes per transition:
/// `4 · (2·Σ obs_dim + Σ action_dim + N) + N`; for simple_spread (N = 3, obs 18, action 5)
/// that is `4 · (108 + 15 + 3) + 3 = 507` bytes, so a full buffer of 10⁶ takes 507 MB.
/// Rows are allocated zeroed up front (pages are touched only when written), on 2 MiB pages
/// where the kernel allows.
#[derive(Clone, Debug)]
pub struct Replay {
    capacity: usize,
    len: usize,
    pos: usize,
    agents: usize,
    obs_width: usize,
    act_width: usize,
    obs: Vec<f32>,
    actions: Vec<f32>,
    rewards: Vec<f32>,
    next_obs: Vec<f32>,
    dones: Vec<u8>,
}

/// Read-only views of a buffer's arrays and cursor, for checkpoints.
#[derive(Clone, Copy, Debug)]
pub struct ReplayArrays<'a> {
    /// Number of stored transitions.
    pub len: usize,
    /// Row the next transition is written to.
    pub pos: usize,
    /// `capacity × Σ obs_dim`.
    pub obs: &'a [f32],
    /// `capacity × Σ action_dim`.
    pub actions: &'a [f32],
    /// `capacity × N`.
    pub rewards: &'a [f32],
    /// `capacity × Σ obs_dim`.
    pub next_obs: &'a [f32],
    /// `capacity × N`.
    pub dones: &'a [u8],
}

impl Replay {
    /// Bytes one joint transition occupies.
    pub fn bytes_per_transition(obs_dims: &[usize], action_dims: &[usize]) -> usize {
        let n = obs_dims.len();
        4 * (2 * obs_dims.iter().sum::<usize>() + action_dims.iter().sum::<usize>() + n) + n
    }

    /// An empty buffer of `capacity` joint transitions for agents with these dimensions.
    pub fn new(capacity: usize, obs_dims: &[usize], action_dims: &[usize]) -> Result<Self, Error> {
        if capacity == 0 {
            return Err(invalid("capacity", "must be at least 1"));
        }
        if obs_dims.is_empty() || obs_dims.len() != action_dims.len() {
            return Err(invalid(
                "obs_dims",
                "need one observation and one action size per agent, at least one agent",
            ));
        }
        if obs_dims.iter().chain(action_dims).any(|&d| d == 0) {
            return Err(invalid(
                "obs_dims",
                "observation and action sizes must be at least 1",
            ));
        }
        let agents = obs_dims.len();
        let obs_width: usize = obs_dims.iter().sum();
        let act_width: usize = action_dims.iter().sum();
        let mut replay = Replay {
            capacity,
            len: 0,
            pos: 0,
            agents,
            obs_width,
            act_width,
            obs: vec![0.0; capacity * obs_width],
            actions: vec![0.0; capacity * act_width],
            rewards: vec![0.0; capacity * agents],
            next_obs: vec![0.0; capacity * obs_width],
            dones: vec![0; capacity * agents],
        };
        advise_huge_pages(&mut replay.obs);
        advise_huge_pages(&mut replay.actions);
        advise_huge_pages(&mut replay.rewards);
        advise_huge_pages(&mut replay.next_obs);
        advise_huge_pages(&mut replay.dones);
        Ok(replay)
    }

    /// Stores one joint transition, overwriting the oldest when full.
    pub fn push(
        &mut self,
        obs: &[f32],
        actions: &[f32],
        rewards: &[f64],
        next_obs: &[f32],
        dones: &[bool],
    ) {
        let (ow, aw, n, p) = (self.obs_width, self.act_width, self.agents, self.pos);
        assert!(obs.len() == ow && next_obs.len() == ow && actions.len() == aw);
        assert!(rewards.len() == n && dones.len() == n);
        self.obs[p * ow..(p + 1) * ow].copy_from_slice(obs);
        self.next_obs[p * ow..(p + 1) * ow].copy_from_slice(next_obs);
        self.actions[p * aw..(p + 1) * aw].copy_from_slice(actions);
        for (dst, &r) in self.rewards[p * n..(p + 1) * n].iter_mut().zip(rewards) {
            *dst = r as f32;
        }
        for (dst, &d) in self.dones[p * n..(p + 1) * n].iter_mut().zip(dones) {
            *dst = d as u8;
        }
        self.pos = (p + 1) % self.capacity;
        self.len = (self.len + 1).min(self.capacity);
    }

    /// Fills `idx` with uniform indices of stored transitions, with replacement.
    pub fn sample_indices(&self, rng: &mut Rng, idx: &mut [usize]) {
        assert!(self.len > 0, "sampling from an empty replay buffer");
        for i in idx {
            *i = rng.below(self.len);
        }
    }

    /// Hints the processor to start loading transition `i` (sampled rows are scattered over
    /// hundreds of megabytes, so gathering a minibatch is bound by memory latency).
    #[inline]
    pub fn prefetch(&self, i: usize) {
        let (ow, aw, n) = (self.obs_width, self.act_width, self.agents);
        prefetch(&self.obs[i * ow..(i + 1) * ow]);
        prefetch(&self.next_obs[i * ow..(i + 1) * ow]);
        prefetch(&self.actions[i * aw..(i + 1) * aw]);
        prefetch(&self.rewards[i * n..(i + 1) * n]);
        prefetch(&self.dones[i * n..(i + 1) * n]);
    }

    /// Number of stored transitions.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether nothing is stored.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Maximum number of transitions.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Number of agents.
    pub fn agents(&self) -> usize {
        self.agents
    }

    /// Bytes held by the arrays.
    pub fn allocated_bytes(&self) -> usize {
        4 * (self.obs.capacity()
            + self.actions.capacity()
            + self.rewards.capacity()
            + self.next_obs.capacity())
            + self.dones.capacity()
    }

    /// All agents' observations of transition `i`.
    pub fn obs(&self, i: usize) -> &[f32] {
        &self.obs[i * self.obs_width..(i + 1) * self.obs_width]
    }

    /// All agents' actions of transition `i`.
    pub fn actions(&self, i: usize) -> &[f32] {
        &self.actions[i * self.act_width..(i + 1) * self.act_width]
    }

    /// All agents' rewards of transition `i`.
    pub fn rewards(&self, i: usize) -> &[f32] {
        &self.rewards[i * self.agents..(i + 1) * self.agents]
    }

    /// All agents' next observations of transition `i`.
    pub fn next_obs(&self, i: usize) -> &[f32] {
        &self.next_obs[i * self.obs_width..(i + 1) * self.obs_width]
    }

    /// All agents' done flags of transition `i` (0 or 1).
    pub fn dones(&self, i: usize) -> &[u8] {
        &self.dones[i * self.agents..(i + 1) * self.agents]
    }

    /// The whole arrays and cursor.
    pub fn arrays(&self) -> ReplayArrays<'_> {
        ReplayArrays {
            len: self.len,
            pos: self.pos,
            obs: &self.obs,
            actions: &self.actions,
            rewards: &self.rewards,
            next_obs: &self.next_obs,
            dones: &self.dones,
        }
    }

    /// Replaces the contents with arrays of the same shapes (as returned by [`Replay::arrays`]).
    pub fn restore(&mut self, a: ReplayArrays<'_>) -> Result<(), Error> {
        let same = a.obs.len() == self.obs.len()
            && a.actions.len() == self.actions.len()
            && a.rewards.len() == self.rewards.len()
            && a.next_obs.len() == self.next_obs.len()
            && a.dones.len() == self.dones.len();
        if !same {
            return Err(invalid(
                "replay",
                "arrays do not match this buffer's capacity and dimensions",
            ));
        }
        if a.len > self.capacity
            || a.pos >= self.capacity
            || (a.len < self.capacity && a.pos != a.len)
        {
            return Err(invalid(
                "replay",
                "length and position are inconsistent with the capacity",
            ));
        }
        self.obs.copy_from_slice(a.obs);
        self.actions.copy_from_slice(a.actions);
        self.rewards.copy_from_slice(a.rewards);
        self.next_obs.copy_from_slice(a.next_obs);
        self.dones.copy_from_slice(a.dones);
        self.len = a.len;
        self.pos = a.pos;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fifo_overwrites_the_oldest_and_keeps_every_field() {
        let mut r = Replay::new(3, &[2, 1], &[1, 2]).unwrap();
        for t in 0..5 {
            let f = t as f32;
            r.push(
                &[f, f + 0.1, f + 0.2],
                &[-f, -f - 0.5, 1.0],
                &[t as f64, 2.0 * t as f64],
                &[f + 1.0; 3],
                &[t % 2 == 0, false],
            );
        }
        assert_eq!(r.len(), 3);
        // Rows 0, 1, 2 now hold t = 3, 4, 2.
        assert_eq!(r.obs(0), &[3.0, 3.1, 3.2]);
        assert_eq!(r.obs(1), &[4.0, 4.1, 4.2]);
        assert_eq!(r.actions(2), &[-2.0, -2.5, 1.0]);
        assert_eq!(r.rewards(1), &[4.0, 8.0]);
        assert_eq!(r.next_obs(2), &[3.0; 3]);
        assert_eq!(r.dones(0), &[0, 0]);
        assert_eq!(r.dones(1), &[1, 0]);
    }

    #[test]
    fn sampling_is_uniform_with_replacement_over_stored_rows() {
        let mut r = Replay::new(100, &[1], &[1]).unwrap();
        for _ in 0..10 {
            r.push(&[0.0], &[0.0], &[0.0], &[0.0], &[false]);
        }
        let mut rng = Rng::new(5);
        let mut idx = vec![0; 20_000];
        r.sample_indices(&mut rng, &mut idx);
        let mut counts = [0usize; 10];
        idx.iter().for_each(|&i| counts[i] += 1);
        assert!(
            counts.iter().all(|&c| (1800..2200).contains(&c)),
            "{counts:?}"
        );
    }

    #[test]
    fn a_full_simple_spread_buffer_fits_in_600_mb() {
        let (obs, act) = ([18; 3], [5; 3]);
        assert_eq!(Replay::bytes_per_transition(&obs, &act), 507);
        let r = Replay::new(1_000_000, &obs, &act).unwrap();
        assert!(
            r.allocated_bytes() <= 600_000_000,
            "{}",
            r.allocated_bytes()
        );
        assert_eq!(r.allocated_bytes(), 507_000_000);
    }

    #[test]
    fn arrays_restore_into_a_fresh_buffer() {
        let mut a = Replay::new(4, &[1, 2], &[2, 1]).unwrap();
        for t in 0..6 {
            let f = t as f32;
            a.push(
                &[f, f, f],
                &[f; 3],
                &[f as f64, 1.0],
                &[-f; 3],
                &[t == 3, false],
            );
        }
        let mut b = Replay::new(4, &[1, 2], &[2, 1]).unwrap();
        b.restore(a.arrays()).unwrap();
        for i in 0..4 {
            assert_eq!(
                (
                    a.obs(i),
                    a.actions(i),
                    a.rewards(i),
                    a.next_obs(i),
                    a.dones(i)
                ),
                (
                    b.obs(i),
                    b.actions(i),
                    b.rewards(i),
                    b.next_obs(i),
                    b.dones(i)
                )
            );
        }
        a.push(
            &[9.0; 3],
            &[9.0; 3],
            &[9.0, 9.0],
            &[9.0; 3],
            &[false, false],
        );
        b.push(
            &[9.0; 3],
            &[9.0; 3],
            &[9.0, 9.0],
            &[9.0; 3],
            &[false, false],
        );
        assert_eq!(a.arrays().obs, b.arrays().obs);
        let mut c = Replay::new(5, &[1, 2], &[2, 1]).unwrap();
        assert!(c.restore(a.arrays()).is_err());
    }

    #[test]
    fn bad_shapes_are_errors() {
        assert!(Replay::new(0, &[1], &[1]).is_err());
        assert!(Replay::new(5, &[1, 2], &[1]).is_err());
        assert!(Replay::new(5, &[0], &[1]).is_err());
    }
}
