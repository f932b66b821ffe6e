//! One learner for MADDPG, DDPG agents, MATD3 and MADDPG-PC: acting, and the update round
//! of docs/algorithms.md, with settings choosing the algorithm per agent.

use crate::adam::{clip_tensor, soft_update, Adam};
use crate::critics::{AdamConfig, CriticSet};
use crate::error::{invalid, Error};
use crate::gumbel;
use crate::mlp::{Mlp, MlpWork};
use crate::noise;
use crate::real::Real;
use crate::replay::Replay;
use crate::rng::Rng;
use crate::settings::{AgentSettings, CriticInput, Settings, TargetInit};

/// One agent's networks, optimisers and workspaces.
#[derive(Clone, Debug)]
pub(crate) struct Agent<T> {
    pub cfg: AgentSettings,
    pub actor: Mlp<T>,
    pub actor_target: Mlp<T>,
    pub actor_adam: Adam<T>,
    pub actor_grad: Vec<T>,
    pub critics: CriticSet<T>,
    pub critic_updates: u64,
    actor_work: MlpWork<T>,
    target_work: MlpWork<T>,
    act_work: MlpWork<T>,
}

/// The minibatch of the agent being updated, in the layout of its critic input.
#[derive(Clone, Debug)]
pub(crate) struct Batch<T> {
    pub idx: Vec<usize>,
    /// `B × D`: observations then actions (all agents, or the agent's own for a local critic).
    pub x: Vec<T>,
    /// `B × D`: next observations then (smoothed) target actions.
    pub x_next: Vec<T>,
    pub r: Vec<T>,
    pub disc: Vec<T>,
    da: Vec<T>,
    dz: Vec<T>,
    obs1: Vec<T>,
    act1: Vec<T>,
    scratch: Vec<T>,
    noise: noise::NoiseWork,
}

/// Losses of one agent's last update.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct AgentLosses {
    /// Critic objective (see [`crate::settings::Combine`]).
    pub critic: f64,
    /// Actor loss `−mean Q + reg·mean(logits²)`, when the actor updated (policy delay).
    pub actor: Option<f64>,
}

/// Counters and random state that, with the tensors of [`Learner::visit_tensors`], restore a
/// learner exactly.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct LearnerState {
    /// The learner's random stream.
    pub rng: [u64; 4],
    /// Per agent: critic updates so far.
    pub critic_updates: Vec<u64>,
    /// Per agent: actor Adam steps, then each critic's Adam steps.
    pub adam_steps: Vec<Vec<u64>>,
}

/// Actors, critic sets and optimisers of all agents, and one random stream (initialisation,
/// exploration, target-action sampling, smoothing noise and replay sampling), so that the same
/// seed gives bit-identical results. `T` is `f32` for training (`f64` for gradient tests).
#[derive(Clone, Debug)]
pub struct Learner<T: Real = f32> {
    settings: Settings,
    obs_dims: Vec<usize>,
    act_dims: Vec<usize>,
    obs_off: Vec<usize>,
    act_off: Vec<usize>,
    obs_width: usize,
    act_width: usize,
    pub(crate) agents: Vec<Agent<T>>,
    pub(crate) rng: Rng,
    pub(crate) batch: Batch<T>,
    losses: Vec<AgentLosses>,
}

fn offsets(dims: &[usize]) -> Vec<usize> {
    dims.iter()
        .scan(0, |s, &d| {
            let o = *s;
            *s += d;
            Some(o)
        })
        .collect()
}

impl<T: Real> Learner<T> {
    /// A learner for agents with these observation and action sizes; `settings.agents` gives
    /// each agent's algorithm. Draws, per agent in order: actor, target actor (unless copied),
    /// then the critic set.
    pub fn new(
        settings: &Settings,
        obs_dims: &[usize],
        action_dims: &[usize],
    ) -> Result<Self, Error> {
        let n = obs_dims.len();
        if n != action_dims.len() {
            return Err(invalid(
                "action_dims",
                format!("need one per agent ({n}), got {}", action_dims.len()),
            ));
        }
        settings.validate(n)?;
        if obs_dims.iter().chain(action_dims).any(|&d| d == 0) {
            return Err(invalid(
                "obs_dims",
                "observation and action sizes must be at least 1",
            ));
        }
        let mut rng = Rng::new(settings.seed);
        let (obs_width, act_width) = (
            obs_dims.iter().sum::<usize>(),
            action_dims.iter().sum::<usize>(),
        );
        let b = settings.batch;
        let adam = AdamConfig {
            lr: settings.lr,
            beta1: settings.adam_beta1,
            beta2: settings.adam_beta2,
            eps: settings.adam_eps,
        };
        let mut agents = Vec::with_capacity(n);
        let mut max_d = 0;
        for i in 0..n {
            let cfg = *settings.agent(i);
            let sizes = |i_dim: usize, o_dim: usize| {
                let mut s = vec![i_dim];
                s.extend(&settings.hidden);
                s.push(o_dim);
                s
            };
            let actor_sizes = sizes(obs_dims[i], action_dims[i]);
            let d = match cfg.critic_input {
                CriticInput::Centralized => obs_width + act_width,
                CriticInput::Local => obs_dims[i] + action_dims[i],
            };
            max_d = max_d.max(d);
            let actor = Mlp::glorot(&actor_sizes, &mut rng);
            let actor_target = match settings.target_init {
                TargetInit::Independent => Mlp::glorot(&actor_sizes, &mut rng),
                TargetInit::Copy => actor.clone(),
            };
            let critics =
                CriticSet::new(&sizes(d, 1), &cfg, settings.target_init, adam, b, &mut rng);
            let np = actor.params().len();
            agents.push(Agent {
                cfg,
                actor_adam: adam.build(np),
                actor_grad: vec![T::ZERO; np],
                actor_work: actor.work(b),
                target_work: actor_target.work(b),
                act_work: actor.work(1),
                actor,
                actor_target,
                critics,
                critic_updates: 0,
            });
        }
        let max_a = *action_dims.iter().max().unwrap();
        let max_o = *obs_dims.iter().max().unwrap();
        let batch = Batch {
            idx: vec![0; b],
            x: vec![T::ZERO; b * max_d],
            x_next: vec![T::ZERO; b * max_d],
            r: vec![T::ZERO; b],
            disc: vec![T::ZERO; b],
            da: vec![T::ZERO; b * max_a],
            dz: vec![T::ZERO; b * max_a],
            obs1: vec![T::ZERO; max_o],
            act1: vec![T::ZERO; max_a],
            scratch: vec![T::ZERO; b * max_a],
            noise: noise::NoiseWork::new(b * max_a),
        };
        Ok(Learner {
            settings: settings.clone(),
            obs_off: offsets(obs_dims),
            act_off: offsets(action_dims),
            obs_dims: obs_dims.to_vec(),
            act_dims: action_dims.to_vec(),
            obs_width,
            act_width,
            agents,
            rng,
            batch,
            losses: vec![AgentLosses::default(); n],
        })
    }

    /// The settings this learner was built with.
    pub fn settings(&self) -> &Settings {
        &self.settings
    }

    /// Number of agents.
    pub fn num_agents(&self) -> usize {
        self.agents.len()
    }

    /// Observation sizes per agent.
    pub fn obs_dims(&self) -> &[usize] {
        &self.obs_dims
    }

    /// Action sizes per agent.
    pub fn action_dims(&self) -> &[usize] {
        &self.act_dims
    }

    /// Agent `i`'s actor.
    pub fn actor(&self, i: usize) -> &Mlp<T> {
        &self.agents[i].actor
    }

    /// Agent `i`'s target actor.
    pub fn actor_target(&self, i: usize) -> &Mlp<T> {
        &self.agents[i].actor_target
    }

    /// Agent `i`'s critics and target critics.
    pub fn critics(&self, i: usize) -> &CriticSet<T> {
        &self.agents[i].critics
    }

    /// Agent `i`'s algorithm settings.
    pub fn agent_settings(&self, i: usize) -> &AgentSettings {
        &self.agents[i].cfg
    }

    /// Losses of each agent's last update.
    pub fn last_losses(&self) -> &[AgentLosses] {
        &self.losses
    }

    /// Training actions: for every agent a soft Gumbel-softmax sample
    /// `softmax(logits + g)` of its actor on its observation (`obs` and `actions`
    /// concatenated in agent order).
    ///
    /// # Panics
    /// If the buffer lengths are not the sums of the observation and action sizes.
    pub fn act(&mut self, obs: &[f32], actions: &mut [f32]) {
        self.act_with(obs, actions, true);
    }

    /// Evaluation actions: the deterministic `softmax(logits)` of every agent's actor (not the
    /// argmax one-hot). Panics like [`Learner::act`].
    pub fn act_deterministic(&mut self, obs: &[f32], actions: &mut [f32]) {
        self.act_with(obs, actions, false);
    }

    fn act_with(&mut self, obs: &[f32], actions: &mut [f32], sample: bool) {
        assert!(obs.len() == self.obs_width && actions.len() == self.act_width);
        for (i, ag) in self.agents.iter_mut().enumerate() {
            let (od, ad) = (self.obs_dims[i], self.act_dims[i]);
            let o = &mut self.batch.obs1[..od];
            for (dst, &v) in o
                .iter_mut()
                .zip(&obs[self.obs_off[i]..self.obs_off[i] + od])
            {
                *dst = T::from_f32(v);
            }
            let logits = ag.actor.forward(o, od, 1, &mut ag.act_work);
            let a = &mut self.batch.act1[..ad];
            if sample {
                gumbel::soft_sample(logits, 1, ad, &mut self.rng, a, ad, &mut self.batch.scratch);
            } else {
                gumbel::softmax(logits, 1, ad, a, ad, &mut self.batch.scratch);
            }
            for (dst, &v) in actions[self.act_off[i]..self.act_off[i] + ad]
                .iter_mut()
                .zip(a.iter())
            {
                *dst = v.to_f32();
            }
        }
    }

    /// One update round: every agent in index order, each on its own minibatch.
    pub fn update_round(&mut self, replay: &Replay) -> Result<(), Error> {
        self.check_replay(replay)?;
        for i in 0..self.agents.len() {
            self.update_agent(i, replay);
        }
        Ok(())
    }

    fn check_replay(&self, replay: &Replay) -> Result<(), Error> {
        if replay.agents() != self.agents.len()
            || replay.obs(0).len() != self.obs_width
            || replay.actions(0).len() != self.act_width
        {
            return Err(invalid(
                "replay",
                "buffer dimensions do not match the learner's agents",
            ));
        }
        if replay.is_empty() {
            return Err(invalid("replay", "buffer is empty"));
        }
        Ok(())
    }

    /// Agent `i`'s update: critic step; then, every `policy_delay`-th time, actor step and
    /// soft updates of its target actor and target critics.
    pub(crate) fn update_agent(&mut self, i: usize, replay: &Replay) {
        self.prepare(i, replay);
        let critic = self.critic_loss_grad(i);
        let clip = self.settings.grad_clip;
        let ag = &mut self.agents[i];
        ag.critics.apply_grads(clip);
        ag.critic_updates += 1;
        let mut actor = None;
        if ag.critic_updates.is_multiple_of(ag.cfg.policy_delay as u64) {
            actor = Some(self.actor_loss_grad(i));
            let tau = self.settings.tau;
            let ag = &mut self.agents[i];
            ag.actor
                .for_each_range(|r| clip_tensor(&mut ag.actor_grad, r, clip));
            ag.actor_adam.step(ag.actor.params_mut(), &ag.actor_grad);
            soft_update(ag.actor_target.params_mut(), ag.actor.params(), tau);
            ag.critics.soft_update(tau);
        }
        self.losses[i] = AgentLosses { critic, actor };
    }

    /// Critic input width of agent `i` and the column of agent `k`'s observation and action
    /// in it (`None` when a local critic does not see agent `k`).
    fn layout(&self, i: usize, k: usize) -> (usize, Option<(usize, usize)>) {
        match self.agents[i].cfg.critic_input {
            CriticInput::Centralized => (
                self.obs_width + self.act_width,
                Some((self.obs_off[k], self.obs_width + self.act_off[k])),
            ),
            CriticInput::Local => (
                self.obs_dims[i] + self.act_dims[i],
                (k == i).then_some((0, self.obs_dims[i])),
            ),
        }
    }

    /// Draws agent `i`'s indices, gathers its minibatch, computes every needed target action
    /// (fresh soft samples of the target actors on o', then smoothing) and the targets y, y_j.
    pub(crate) fn prepare(&mut self, i: usize, replay: &Replay) {
        let b = self.settings.batch;
        let (d, _) = self.layout(i, i);
        replay.sample_indices(&mut self.rng, &mut self.batch.idx);
        let gamma = self.settings.gamma;
        let (ow, aw) = (self.obs_width, self.act_width);
        let local = self.agents[i].cfg.critic_input == CriticInput::Local;
        let (oi, ai) = (self.obs_off[i], self.act_off[i]);
        let (od, ad) = (self.obs_dims[i], self.act_dims[i]);
        let bt = &mut self.batch;
        const AHEAD: usize = 8;
        for &t in bt.idx.iter().take(AHEAD) {
            replay.prefetch(t);
        }
        for (row, &t) in bt.idx.iter().enumerate() {
            if let Some(&ahead) = bt.idx.get(row + AHEAD) {
                replay.prefetch(ahead);
            }
            let x = &mut bt.x[row * d..(row + 1) * d];
            let xn = &mut bt.x_next[row * d..(row + 1) * d];
            let (o, a, o2) = (replay.obs(t), replay.actions(t), replay.next_obs(t));
            if local {
                copy_into(&mut x[..od], &o[oi..oi + od]);
                copy_into(&mut x[od..], &a[ai..ai + ad]);
                copy_into(&mut xn[..od], &o2[oi..oi + od]);
            } else {
                copy_into(&mut x[..ow], o);
                copy_into(&mut x[ow..ow + aw], a);
                copy_into(&mut xn[..ow], o2);
            }
            bt.r[row] = T::from_f32(replay.rewards(t)[i]);
            let done = replay.dones(t)[i] != 0;
            bt.disc[row] = T::from_f64(if done { 0.0 } else { gamma });
        }
        let smoothing = self.agents[i].cfg.smoothing;
        for k in 0..self.agents.len() {
            let Some((oc, ac)) = self.layout(i, k).1 else {
                continue;
            };
            let adk = self.act_dims[k];
            let ag = &mut self.agents[k];
            let logits =
                ag.actor_target
                    .forward(&self.batch.x_next[oc..], d, b, &mut ag.target_work);
            let bt = &mut self.batch;
            gumbel::soft_sample(
                logits,
                b,
                adk,
                &mut self.rng,
                &mut bt.x_next[ac..],
                d,
                &mut bt.scratch,
            );
            if let Some(s) = smoothing {
                let bt = &mut self.batch;
                noise::smooth(
                    &mut bt.x_next[ac..],
                    b,
                    adk,
                    d,
                    &s,
                    &mut self.rng,
                    &mut bt.noise,
                );
            }
        }
        let bt = &self.batch;
        self.agents[i]
            .critics
            .compute_targets(&bt.x_next, d, b, &bt.r, &bt.disc);
    }

    /// Agent `i`'s critic objective and gradient on the prepared minibatch.
    pub(crate) fn critic_loss_grad(&mut self, i: usize) -> f64 {
        let (d, _) = self.layout(i, i);
        let b = self.settings.batch;
        self.agents[i].critics.loss_and_grad(&self.batch.x, d, b)
    }

    /// Agent `i`'s actor loss and gradient on the prepared minibatch: its own action a fresh
    /// soft sample of its actor on o (written over its buffer action), the others' from the
    /// buffer, through the critic(s) it ascends; plus the logits regulariser.
    pub(crate) fn actor_loss_grad(&mut self, i: usize) -> f64 {
        let (d, Some((oc, ac))) = self.layout(i, i) else {
            unreachable!()
        };
        let b = self.settings.batch;
        let ad = self.act_dims[i];
        let reg = self.settings.logits_reg;
        let ag = &mut self.agents[i];
        let bt = &mut self.batch;
        let logits = ag.actor.forward(&bt.x[oc..], d, b, &mut ag.actor_work);
        gumbel::soft_sample(
            logits,
            b,
            ad,
            &mut self.rng,
            &mut bt.x[ac..],
            d,
            &mut bt.scratch,
        );
        let q_mean = ag.critics.actor_grad(&bt.x, d, b, ac..ac + ad, &mut bt.da);
        gumbel::softmax_backward(&bt.x[ac..], d, &bt.da, ad, b, ad, &mut bt.dz[..b * ad]);
        let (logits, dlogits) = ag.actor_work.output_and_out_grad(b);
        let scale = T::from_f64(2.0 * reg / (b * ad) as f64);
        let mut sq = 0.0;
        for ((g, &dz), &z) in dlogits.iter_mut().zip(&bt.dz[..b * ad]).zip(logits) {
            *g = dz + scale * z;
            sq += z.to_f64() * z.to_f64();
        }
        ag.actor.backward(
            &bt.x[oc..],
            d,
            b,
            &mut ag.actor_work,
            Some(&mut ag.actor_grad),
            None,
        );
        -q_mean + reg * sq / (b * ad) as f64
    }

    /// Calls `f(name, tensor)` for every parameter and optimiser tensor, in a fixed order.
    /// Names: `agent{i}.{net}.{tensor}` and `agent{i}.{net}.adam_m.{tensor}` / `adam_v`, with
    /// `net` one of `actor`, `actor_target`, `critic{j}`, `critic{j}_target` and `tensor`
    /// `l{k}.w` / `l{k}.b`.
    pub fn visit_tensors(&self, mut f: impl FnMut(&str, &[T])) {
        for (i, ag) in self.agents.iter().enumerate() {
            let net =
                |f: &mut dyn FnMut(&str, &[T]), name: &str, m: &Mlp<T>, adam: Option<&Adam<T>>| {
                    m.for_each_tensor(|t, r| {
                        f(&format!("agent{i}.{name}.{t}"), &m.params()[r.clone()]);
                        if let Some(a) = adam {
                            f(&format!("agent{i}.{name}.adam_m.{t}"), &a.m[r.clone()]);
                            f(&format!("agent{i}.{name}.adam_v.{t}"), &a.v[r]);
                        }
                    });
                };
            net(&mut f, "actor", &ag.actor, Some(&ag.actor_adam));
            net(&mut f, "actor_target", &ag.actor_target, None);
            for j in 0..ag.critics.len() {
                net(
                    &mut f,
                    &format!("critic{j}"),
                    &ag.critics.online[j],
                    Some(&ag.critics.adam[j]),
                );
                net(
                    &mut f,
                    &format!("critic{j}_target"),
                    &ag.critics.target[j],
                    None,
                );
            }
        }
    }

    /// Like [`Learner::visit_tensors`], with writable tensors (same names and order).
    pub fn visit_tensors_mut(&mut self, mut f: impl FnMut(&str, &mut [T])) {
        for (i, ag) in self.agents.iter_mut().enumerate() {
            let net = |f: &mut dyn FnMut(&str, &mut [T]),
                       name: &str,
                       m: &mut Mlp<T>,
                       adam: Option<&mut Adam<T>>| {
                let ranges: Vec<(String, std::ops::Range<usize>)> = {
                    let mut v = Vec::new();
                    m.for_each_tensor(|t, r| v.push((t.to_string(), r)));
                    v
                };
                let mut adam = adam;
                for (t, r) in ranges {
                    f(
                        &format!("agent{i}.{name}.{t}"),
                        &mut m.params_mut()[r.clone()],
                    );
                    if let Some(a) = adam.as_deref_mut() {
                        f(&format!("agent{i}.{name}.adam_m.{t}"), &mut a.m[r.clone()]);
                        f(&format!("agent{i}.{name}.adam_v.{t}"), &mut a.v[r]);
                    }
                }
            };
            net(&mut f, "actor", &mut ag.actor, Some(&mut ag.actor_adam));
            net(&mut f, "actor_target", &mut ag.actor_target, None);
            let cs = &mut ag.critics;
            for j in 0..cs.online.len() {
                net(
                    &mut f,
                    &format!("critic{j}"),
                    &mut cs.online[j],
                    Some(&mut cs.adam[j]),
                );
                net(
                    &mut f,
                    &format!("critic{j}_target"),
                    &mut cs.target[j],
                    None,
                );
            }
        }
    }

    /// Random state and counters (everything not in [`Learner::visit_tensors`]).
    pub fn state(&self) -> LearnerState {
        LearnerState {
            rng: self.rng.state(),
            critic_updates: self.agents.iter().map(|a| a.critic_updates).collect(),
            adam_steps: self
                .agents
                .iter()
                .map(|a| {
                    std::iter::once(a.actor_adam.t)
                        .chain(a.critics.adam.iter().map(|c| c.t))
                        .collect()
                })
                .collect(),
        }
    }

    /// Restores a state returned by [`Learner::state`] of a learner with the same settings.
    pub fn set_state(&mut self, s: &LearnerState) -> Result<(), Error> {
        let shapes_match = s.critic_updates.len() == self.agents.len()
            && s.adam_steps.len() == self.agents.len()
            && s.adam_steps
                .iter()
                .zip(&self.agents)
                .all(|(v, a)| v.len() == 1 + a.critics.len());
        if !shapes_match {
            return Err(invalid(
                "state",
                "agent or critic counts do not match this learner",
            ));
        }
        self.rng.set_state(s.rng);
        for ((a, &c), steps) in self
            .agents
            .iter_mut()
            .zip(&s.critic_updates)
            .zip(&s.adam_steps)
        {
            a.critic_updates = c;
            a.actor_adam.t = steps[0];
            for (adam, &t) in a.critics.adam.iter_mut().zip(&steps[1..]) {
                adam.t = t;
            }
        }
        Ok(())
    }
}

fn copy_into<T: Real>(dst: &mut [T], src: &[f32]) {
    for (d, &s) in dst.iter_mut().zip(src) {
        *d = T::from_f32(s);
    }
}

#[cfg(test)]
#[path = "learner_tests.rs"]
mod tests;
