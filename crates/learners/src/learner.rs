//! One learner for MADDPG, DDPG agents, MATD3 and MADDPG-PC: acting, and the update round
//! of docs/algorithms.md (sections 1, 3 and 4), with settings choosing the algorithm per agent
//! and each agent's [`ActionKind`] its actor's head (Gumbel-softmax samples on the simplex, or
//! the deterministic `tanh` actor of continuous MADDPG / MATD3).
//!
//! # The update's equations and the functions that compute them
//!
//! Agent `i`'s update is [`Learner::update_agent`], eight numbered steps; docs/update-round.md
//! walks through them. The step functions, each a link (a renamed function breaks the
//! documentation's build):
//!
//! | Step | Equation | Function |
//! |---|---|---|
//! | 1 | B indices `t_b ~ Uniform{0 … len−1}`, with replacement, drawn by agent i alone | [`Replay::sample_indices`] (drawn by [`Draws::make`] before the pass), gathered by [`Replay::gather_rows`] in [`TargetPiece::run`] |
//! | 2 | `a′_k = softmax(μ′_k(o′_k) + g)`, `g = −ln(−ln U)`, for every agent k the critic sees | [`target_actions`]: [`NetPiece::forward_band`] on the target actor, then [`gumbel::transform`] of uniforms from [`gumbel::draw`] |
//! | 2 | a `Box` agent k instead: `a′_k = tanh(μ′_k(o′_k))` | [`box_head::squash`] |
//! | 2 | smoothing `e = clip(N(0, ς), −λ, λ)`; `a′_k + e − mean(e)` (simplex) or `a′_k + e` (element-wise); a `Box` agent's `clip(a′_k + e, −1, 1)` | [`noise::apply_to`], on normals from [`noise::normals_from`] |
//! | 3 | `y = r_i + γ·(1 − done)·Q′_mean(x′)` (MATD3: `min_j Q′_j`) and `y_j = r_i + γ·(1 − done)·Q′_j(x′)` | [`CriticPiece::targets`] |
//! | 4 | `φ·L_PC + (1 − φ)·Σ_j L_j`, `L_PC = mean_b (Q_mean − y)²`, `L_j = mean_b (Q_j − y_j)²`; its gradient `2φ/(B·U)·(Q_mean − y) + 2(1 − φ)/B·(Q_j − y_j)` | [`CriticPiece::loss`] → [`pc_errors`](crate::critics::pc_errors) |
//! | 4 | MATD3 (and U = 1): `Σ_j mean_b (Q_j − y)²` | [`CriticPiece::loss`] → [`errors_against`](crate::critics::errors_against) |
//! | 4 | back to the parameters, each piece's share summed in piece order | [`NetPiece::backward_band`], [`mlp::finish_all`](crate::mlp::finish_all) |
//! | 5 | per-tensor clip `g ← g·c / max(‖g‖, c)`; Adam | [`Learner::critic_step`] → [`CriticSet::apply_grads`], [`clip_tensor`], [`Adam::step`] |
//! | 6 | `â_i = softmax(μ_i(o_i) + g)` (a `Box` agent: `tanh(μ_i(o_i))`), the others' actions from the buffer | [`Learner::actor_pass`] → [`actor_rows`] |
//! | 6 | `∇_{â_i}` of `−mean_b Q_mean(o, â_i, a_−i)` (MATD3: `Q_1`) | [`AscentPiece::q_and_action_grad`] |
//! | 6 | back through the sample, `∇z = â ⊙ (∇â − ⟨â, ∇â⟩)` (`Box`: `∇â ⊙ (1 − â²)`), plus `2·reg·z/(B·A_i)` | [`logits_gradient`]: [`gumbel::softmax_backward`], [`box_head::squash_backward`] |
//! | 7 | per-tensor clip and Adam on the actor | [`Agent::actor_step`] |
//! | 8 | `θ′ ← (1 − τ)·θ′ + τ·θ` for the target actor and each target critic | [`soft_update`], [`CriticSet::soft_update`] |
//!
//! The schedule lives apart ([`par`]): steps 1–4 are one parallel call of [`TargetPiece`]s,
//! step 6 one of [`actor_rows`]; each index of a call gets its own rows of every buffer, and
//! the next agent's draws run beside steps 7–8 ([`draw_beside`]).

use crate::adam::{clip_tensor, soft_update, Adam};
use crate::box_head;
use crate::critics::{AdamConfig, AscentPiece, CriticPass, CriticPiece, CriticSet};
use crate::diagnostics::Diagnostics;
use crate::draws::{DrawPlan, Draws, Outputs};
use crate::env::ActionKind;
use crate::error::{invalid, Error};
use crate::gumbel;
use smallvec::SmallVec;

use crate::kernels::denormal::FlushGuard;
use crate::kernels::par;
use crate::linalg::{MatMut, MatRef};
use crate::mlp::{Mlp, MlpWork, NetPiece, NetPieces};
use crate::noise;
use crate::real::Real;
use crate::replay::{copy_into, CriticView, MinibatchRows, Replay};
use crate::rng::Rng;
use crate::settings::{AgentSettings, CriticInput, Settings, Smoothing, TargetInit};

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

/// The minibatch of the agent being updated, in the layout of its critic input, and the
/// buffers of acting.
#[derive(Clone, Debug)]
pub(crate) struct Batch<T> {
    /// The B transitions drawn.
    pub indices: Vec<usize>,
    /// `B × D`: observations then actions (all agents, or the agent's own for a local critic).
    pub inputs: Vec<T>,
    /// `B × D`: next observations then (smoothed) target actions.
    pub next_inputs: Vec<T>,
    /// `B`: the updated agent's rewards.
    pub reward: Vec<T>,
    /// `B`: `γ·(1 − done)`.
    pub discount: Vec<T>,
    /// `B × A_i`: gradient of the actor loss with respect to the agent's own action.
    action_grad: Vec<T>,
    /// `B × A_i`: the same with respect to the logits (the pre-activation of a Box agent).
    logits_grad: Vec<T>,
    /// One agent's observation and action when acting.
    one_obs: Vec<T>,
    one_action: Vec<T>,
    /// A Box agent's exploration normals when acting, and the uniforms behind them.
    act_noise: Vec<f32>,
    act_uniforms: Vec<f32>,
    scratch: Vec<T>,
    /// `B × A_k` per agent k, one after another: the uniforms of the target actions' soft
    /// samples, their smoothing normals, and the normals of the noise on the replay actions.
    target_uniforms: Vec<T>,
    target_noise: Vec<f32>,
    replay_noise: Vec<f32>,
    /// The uniforms behind the normals of one agent's draws.
    noise_scratch: Vec<f32>,
    /// Per piece of rows of the actor step: its sum of Q and of the squared logits.
    actor_sums: Vec<f64>,
}

impl<T: Real> Batch<T> {
    /// The buffers the draws before an agent's passes fill.
    fn draw_outputs(&mut self) -> Outputs<'_, T> {
        Outputs {
            indices: &mut self.indices,
            uniforms: &mut self.target_uniforms,
            target_noise: &mut self.target_noise,
            replay_noise: &mut self.replay_noise,
            scratch: &mut self.noise_scratch,
        }
    }

    /// The `n` uniforms of the actor step's soft sample.
    pub(crate) fn draw_actor(&mut self, rng: &mut Rng, n: usize) {
        gumbel::draw(rng, &mut self.scratch[..n]);
    }
}

impl<T: Real> Agent<T> {
    /// Steps 7–8: clips each tensor of the actor's gradient, takes its Adam step, then the
    /// soft updates θ′ ← (1 − τ)·θ′ + τ·θ of the target actor and the target critics.
    fn actor_step(&mut self, clip: f64, tau: f64) {
        let grad = &mut self.actor_grad;
        let mut norm_sq = 0.0;
        self.actor
            .for_each_range(|r| norm_sq += clip_tensor(grad, r, clip));
        if let Some(d) = self.critics.diagnostics_mut() {
            d.actor_grad_norm = Some(norm_sq.sqrt());
        }
        self.actor_adam
            .step(self.actor.params_mut(), &self.actor_grad);
        soft_update(self.actor_target.params_mut(), self.actor.params(), tau);
        self.critics.soft_update(tau);
    }
}

/// Losses of one agent's last update.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct AgentLosses {
    /// Critic objective (see [`crate::settings::Combine`]).
    pub critic: f64,
    /// Actor loss `−mean Q + reg·mean(z²)` (`z` the actor's output: the logits, or a Box
    /// agent's pre-activation), when the actor updated (policy delay).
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
///
/// Each agent's [`ActionKind`] sets its actor's head: a [`Simplex`](ActionKind::Simplex) agent
/// acts by soft Gumbel-softmax samples `softmax(z + g)` of its logits `z`; a
/// [`Box`](ActionKind::Box) agent by the deterministic `a = tanh(z)` ∈ (−1, 1)ⁿ, explored with
/// Gaussian noise `clip(tanh(z) + N(0, σ_e²), −1, 1)` (`Settings::exploration_noise`), its
/// target actions `tanh(μ′(o′))` (smoothed element-wise and clipped to [−1, 1]) and its actor
/// step through the `tanh` (docs/algorithms.md, section 3a).
#[derive(Clone, Debug)]
pub struct Learner<T: Real = f32> {
    settings: Settings,
    obs_dims: Vec<usize>,
    act_dims: Vec<usize>,
    kinds: Vec<ActionKind>,
    obs_off: Vec<usize>,
    act_off: Vec<usize>,
    obs_width: usize,
    act_width: usize,
    pub(crate) agents: Vec<Agent<T>>,
    pub(crate) rng: Rng,
    pub(crate) batch: Batch<T>,
    /// The jumps of the random stream that let the draws run in chunks side by side.
    draws: Draws,
    losses: Vec<AgentLosses>,
    /// The threads update rounds run on.
    team: Threads,
}

/// A learner's team of threads (`None`: the caller's thread only). A clone gets a team of
/// its own of the same size, so that two clones never post to one team.
#[derive(Debug, Default)]
struct Threads(Option<par::Team>);

impl Clone for Threads {
    fn clone(&self) -> Self {
        Threads(
            self.0
                .as_ref()
                .and_then(|t| par::Team::new(t.threads()).ok()),
        )
    }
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
    /// A learner for agents with these observation and action sizes, all of them
    /// [`ActionKind::Simplex`] (Gumbel-softmax actors); `settings.agents` gives each agent's
    /// algorithm. Draws, per agent in order: actor, target actor (unless copied), then the
    /// critic set.
    pub fn new(
        settings: &Settings,
        obs_dims: &[usize],
        action_dims: &[usize],
    ) -> Result<Self, Error> {
        Self::with_action_kinds(
            settings,
            obs_dims,
            action_dims,
            &vec![ActionKind::Simplex; obs_dims.len()],
        )
    }

    /// [`Learner::new`] with each agent's kind of actions, one per agent (`kinds[i]` sets
    /// agent `i`'s actor head; see [`Learner`]). The networks and the draws that initialise
    /// them do not depend on the kinds.
    pub fn with_action_kinds(
        settings: &Settings,
        obs_dims: &[usize],
        action_dims: &[usize],
        kinds: &[ActionKind],
    ) -> Result<Self, Error> {
        let n = obs_dims.len();
        if n != action_dims.len() {
            return Err(invalid(
                "action_dims",
                format!("need one per agent ({n}), got {}", action_dims.len()),
            ));
        }
        if n != kinds.len() {
            return Err(invalid(
                "action_kinds",
                format!("need one per agent ({n}), got {}", kinds.len()),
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
            indices: vec![0; b],
            inputs: vec![T::ZERO; b * max_d],
            next_inputs: vec![T::ZERO; b * max_d],
            reward: vec![T::ZERO; b],
            discount: vec![T::ZERO; b],
            action_grad: vec![T::ZERO; b * max_a],
            logits_grad: vec![T::ZERO; b * max_a],
            one_obs: vec![T::ZERO; max_o],
            one_action: vec![T::ZERO; max_a],
            act_noise: vec![0.0; max_a],
            act_uniforms: vec![0.0; 2 * max_a.div_ceil(2)],
            scratch: vec![T::ZERO; b * max_a],
            actor_sums: vec![0.0; 2 * b.div_ceil(par::ROW_CHUNK)],
            target_uniforms: vec![T::ZERO; b * act_width],
            target_noise: vec![0.0; b * act_width],
            replay_noise: vec![0.0; b * act_width],
            noise_scratch: vec![0.0; 2 * (b * act_width + n)],
        };
        Ok(Learner {
            settings: settings.clone(),
            obs_off: offsets(obs_dims),
            act_off: offsets(action_dims),
            obs_dims: obs_dims.to_vec(),
            act_dims: action_dims.to_vec(),
            kinds: kinds.to_vec(),
            obs_width,
            act_width,
            agents,
            rng,
            batch,
            draws: Draws::default(),
            losses: vec![AgentLosses::default(); n],
            team: Threads::default(),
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

    /// The kind of each agent's actions (its actor's head).
    pub fn action_kinds(&self) -> &[ActionKind] {
        &self.kinds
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

    /// Turns the [`Diagnostics`] of every agent's updates on or off (off by default; off
    /// forgets them). They change nothing else: the same networks, optimisers and random
    /// stream, bit for bit, either way.
    pub fn set_diagnostics(&mut self, on: bool) {
        for agent in &mut self.agents {
            agent.critics.set_diagnostics(on);
        }
    }

    /// Agent `i`'s diagnostics of its last update (`None` while they are off, and until an
    /// update of agent `i` has run with them on). [`Diagnostics::update`] tells one update's
    /// from the next.
    pub fn diagnostics(&self, i: usize) -> Option<&Diagnostics> {
        self.agents[i].critics.diagnostics()
    }

    /// Training actions of every agent from its actor's output `z` on its observation (`obs`
    /// and `actions` concatenated in agent order): for a simplex agent the soft Gumbel-softmax
    /// sample `softmax(z + g)`, for a Box agent `clip(tanh(z) + σ_e·ε, −1, 1)` with
    /// `ε ~ N(0, 1)` per entry. The draws come from the learner's stream, agent after agent
    /// in index order: a simplex agent's `A_i` uniforms of `g`, a Box agent's `2·⌈A_i / 2⌉`
    /// uniforms of the Box–Muller pairs behind `ε` (drawn whatever σ_e, 0 included).
    ///
    /// # Panics
    /// If the buffer lengths are not the sums of the observation and action sizes.
    pub fn act(&mut self, obs: &[f32], actions: &mut [f32]) {
        self.act_with(obs, actions, true);
    }

    /// Evaluation actions: the deterministic `softmax(z)` of every simplex agent's actor (not
    /// the argmax one-hot) and `tanh(z)` of every Box agent's; no draws. Panics like
    /// [`Learner::act`].
    pub fn act_deterministic(&mut self, obs: &[f32], actions: &mut [f32]) {
        self.act_with(obs, actions, false);
    }

    /// The training actions of [`Learner::act`], their draws taken from `rng` instead of the
    /// learner's stream (which stays where it was): what a measurement beside training uses to
    /// follow the training policy without changing the training run. Panics like
    /// [`Learner::act`].
    pub fn act_from(&mut self, rng: &mut Rng, obs: &[f32], actions: &mut [f32]) {
        std::mem::swap(&mut self.rng, rng);
        self.act_with(obs, actions, true);
        std::mem::swap(&mut self.rng, rng);
    }

    /// Agent `i`'s online critics on one joint row: `q[j] = Q_j(x)` for each of its U critics,
    /// with `x = [o_1 … o_N, a_1 … a_N]` for a centralized critic and `[o_i, a_i]` for a local
    /// one (docs/algorithms.md, section 2), `obs` and `actions` concatenated in agent order as
    /// [`Learner::act`] takes them. Allocates its work space; meant for measurements, not for
    /// the update round.
    ///
    /// # Panics
    /// If the buffer lengths are not the sums of the observation and action sizes, or `q` is
    /// not U long.
    pub fn q_values(&self, i: usize, obs: &[f32], actions: &[f32], q: &mut [f64]) {
        assert!(obs.len() == self.obs_width && actions.len() == self.act_width);
        let agent = &self.agents[i];
        assert_eq!(q.len(), agent.critics.len(), "one value per critic");
        let (own_obs, own_action) = (
            &obs[self.obs_off[i]..self.obs_off[i] + self.obs_dims[i]],
            &actions[self.act_off[i]..self.act_off[i] + self.act_dims[i]],
        );
        let input: Vec<T> = match agent.cfg.critic_input {
            CriticInput::Centralized => obs.iter().chain(actions),
            CriticInput::Local => own_obs.iter().chain(own_action),
        }
        .map(|&v| T::from_f32(v))
        .collect();
        for (j, q) in q.iter_mut().enumerate() {
            let critic = agent.critics.online(j);
            let mut work = critic.work(1);
            *q = critic.forward_row(&input, &mut work)[0].to_f64();
        }
    }

    fn act_with(&mut self, obs: &[f32], actions: &mut [f32], sample: bool) {
        assert!(obs.len() == self.obs_width && actions.len() == self.act_width);
        let sigma_e = self.settings.exploration_noise as f32;
        for (i, agent) in self.agents.iter_mut().enumerate() {
            let (obs_dim, act_dim) = (self.obs_dims[i], self.act_dims[i]);
            let (obs_start, act_start) = (self.obs_off[i], self.act_off[i]);
            let own_obs = &mut self.batch.one_obs[..obs_dim];
            copy_into(own_obs, &obs[obs_start..obs_start + obs_dim]);
            let logits = agent.actor.forward_row(own_obs, &mut agent.act_work);
            let action = MatMut::dense(&mut self.batch.one_action[..act_dim], 1, act_dim);
            match self.kinds[i] {
                ActionKind::Simplex => {
                    let logits = MatRef::dense(logits, 1, act_dim);
                    if sample {
                        gumbel::soft_sample(logits, &mut self.rng, action, &mut self.batch.scratch);
                    } else {
                        gumbel::softmax(logits, action, &mut self.batch.scratch);
                    }
                }
                ActionKind::Box => {
                    // a = tanh(z), then (training) a ← clip(a + σ_e·ε, −1, 1)
                    box_head::squash(logits, action);
                    if sample {
                        let eps = &mut self.batch.act_noise[..act_dim];
                        let u = &mut self.batch.act_uniforms[..2 * act_dim.div_ceil(2)];
                        noise::normals_from(&mut self.rng, u, eps);
                        box_head::explore(&mut self.batch.one_action[..act_dim], eps, sigma_e);
                    }
                }
            }
            for (dst, &v) in actions[act_start..act_start + act_dim]
                .iter_mut()
                .zip(&self.batch.one_action[..act_dim])
            {
                *dst = v.to_f32();
            }
        }
    }

    /// Runs update rounds on `threads` threads (1: the caller's thread alone, the default).
    /// Results are bit-identical for any thread count: the work is cut into the same pieces
    /// whatever the count (see `kernels/par.rs`), so this is not part of [`Settings`].
    pub fn set_threads(&mut self, threads: usize) -> Result<(), Error> {
        if threads == 0 {
            return Err(invalid("threads", "must be at least 1"));
        }
        if threads != self.threads() {
            self.team = Threads(None);
            if threads > 1 {
                let team = par::Team::new(threads).map_err(|e| {
                    invalid("threads", format!("cannot start {threads} threads: {e}"))
                })?;
                self.team = Threads(Some(team));
            }
        }
        Ok(())
    }

    /// Threads update rounds run on.
    pub fn threads(&self) -> usize {
        self.team.0.as_ref().map_or(1, |t| t.threads())
    }

    /// One update round: every agent in index order, each on its own minibatch.
    pub fn update_round(&mut self, replay: &Replay) -> Result<(), Error> {
        self.check_replay(replay)?;
        let _flush = FlushGuard::new();
        match self.team.0.take() {
            Some(team) => {
                team.run(|| self.update_agents(replay));
                self.team = Threads(Some(team));
            }
            None => self.update_agents(replay),
        }
        Ok(())
    }

    fn update_agents(&mut self, replay: &Replay) {
        let plan = self.draw_plan(0);
        let Learner {
            draws, rng, batch, ..
        } = self;
        draw_beside(draws, &plan, rng, batch, replay, || {});
        for i in 0..self.agents.len() {
            let next = (i + 1 < self.agents.len()).then(|| self.draw_plan(i + 1));
            self.update_agent(i, replay, next.as_ref());
        }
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
    ///
    /// The same update, one row at a time, without matrix products: `hand_critic` and
    /// `a_hand_computed_update_round_matches` in `learner_tests.rs`, which check this one
    /// against it.
    ///
    /// Agent `i`'s draws are made before ([`draw_beside`]); the next agent's (`next`) are made
    /// beside its last step (in chunks of the stream, each from its own first value), and the
    /// actor's noise beside its critic step: every value is the one the stream gives drawn in
    /// order, one step after another.
    pub(crate) fn update_agent(&mut self, i: usize, replay: &Replay, next: Option<&DrawPlan>) {
        // 1. minibatch, 2. target actions on o′ (+ smoothing), 3. y, y_j, and, row by row in
        // the same pass, 4. critic loss φ·L_PC + (1 − φ)·Σ_j L_j and its gradient
        let critic = self.target_pass(i, replay, true).expect("asked for");
        let agent = &self.agents[i];
        let actor_turn = (agent.critic_updates + 1).is_multiple_of(agent.cfg.policy_delay as u64);
        // 5. critic step: clip each tensor's gradient, Adam (beside the actor's noise)
        self.critic_step(i, actor_turn);
        // 6. actor loss −mean Q(o, a_i, a_−i) and its gradient, a_i = softmax(μ_i(o_i) + g)
        //    (simplex) or tanh(μ_i(o_i)) (Box)
        let actor = actor_turn.then(|| self.actor_pass(i));
        // 7. actor step, 8. soft updates (beside the next agent's draws)
        let (clip, tau) = (self.settings.grad_clip, self.settings.tau);
        let Learner {
            agents,
            rng,
            batch,
            draws,
            ..
        } = self;
        let agent = &mut agents[i];
        let mut step = || {
            if actor_turn {
                agent.actor_step(clip, tau);
            }
        };
        match next {
            Some(plan) => draw_beside(draws, plan, rng, batch, replay, step),
            None => step(),
        }
        self.losses[i] = AgentLosses { critic, actor };
    }

    /// Step 5 of agent `i`'s update, with the draws of its actor step beside it when
    /// `actor_turn`; then the critic update is counted and its diagnostics recorded.
    fn critic_step(&mut self, i: usize, actor_turn: bool) {
        let smoothed = self.smoothed_entries(i);
        let actor_noise = self.actor_draws(i);
        let (batch_size, clip) = (self.settings.batch, self.settings.grad_clip);
        let Learner {
            agents, rng, batch, ..
        } = self;
        let agent = &mut agents[i];
        agent.critics.apply_grads(clip, || {
            if actor_turn {
                batch.draw_actor(rng, actor_noise);
            }
        });
        agent.critic_updates += 1;
        agent
            .critics
            .record_diagnostics(batch_size, agent.critic_updates, smoothed);
    }

    /// For the diagnostics, when agent `i` smooths: how many entries of target actions an
    /// update smooths (the batch times the widths of the actions its critic sees).
    fn smoothed_entries(&self, i: usize) -> Option<usize> {
        self.agents[i].cfg.smoothing.map(|_| {
            let seen = (0..self.agents.len()).filter(|&k| self.layout(i, k).1.is_some());
            self.settings.batch * seen.map(|k| self.act_dims[k]).sum::<usize>()
        })
    }

    /// The uniforms of agent `i`'s actor step: `B × A_i` for a simplex agent's soft sample,
    /// none for a Box agent's deterministic `tanh(μ_i(o_i))`.
    fn actor_draws(&self, i: usize) -> usize {
        match self.kinds[i] {
            ActionKind::Simplex => self.settings.batch * self.act_dims[i],
            ActionKind::Box => 0,
        }
    }

    /// What agent `i`'s update draws before its passes ([`draw_beside`]).
    pub(crate) fn draw_plan(&self, i: usize) -> DrawPlan {
        let b = self.settings.batch;
        let smoothing = self.agents[i].cfg.smoothing;
        let seen = || (0..self.agents.len()).filter(|&k| self.layout(i, k).1.is_some());
        DrawPlan {
            batch: b,
            regions: seen()
                .map(|k| b * self.act_off[k]..b * (self.act_off[k] + self.act_dims[k]))
                .collect(),
            sampled: seen()
                .map(|k| self.kinds[k] == ActionKind::Simplex)
                .collect(),
            smoothing: smoothing.is_some(),
            replay_smoothing: smoothing.is_some_and(|s| s.on_replay_actions),
        }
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

    /// Steps 1–3 of agent `i`'s update: draws its indices, gathers its minibatch, computes
    /// every needed target action (fresh soft samples of the simplex agents' target actors on
    /// o′, `tanh` of the Box agents', then smoothing) and the targets y, y_j.
    ///
    /// Every random draw comes first, in the order of the steps ([`DrawPlan`]); then one
    /// parallel call takes each piece of rows through all of it. (An update round makes the
    /// draws beside the previous agent's last step, [`Learner::update_agent`].)
    #[cfg(test)]
    pub(crate) fn prepare(&mut self, i: usize, replay: &Replay) {
        let plan = self.draw_plan(i);
        let Learner {
            draws, rng, batch, ..
        } = self;
        draw_beside(draws, &plan, rng, batch, replay, || {});
        self.target_pass(i, replay, false);
    }

    /// Steps 1–3 once the draws are made (`Learner::prepare` makes them first): one parallel
    /// call takes each piece of rows through the gather, the target actors and the target
    /// critics, and, with `loss`, on through the critics to its share of their gradient
    /// (step 4; the targets of a piece's rows are all it needs); returns the critic objective
    /// then.
    fn target_pass(&mut self, i: usize, replay: &Replay, loss: bool) -> Option<f64> {
        par::for_each(self.target_pieces(i, replay, loss), |_, piece| piece.run());
        loss.then(|| self.agents[i].critics.finish_loss(self.settings.batch))
    }

    /// Agent `i`'s minibatch, the agents its critic sees and its critics, in the pieces of
    /// rows of a [`Learner::target_pass`].
    fn target_pieces<'w>(
        &'w mut self,
        i: usize,
        replay: &'w Replay,
        loss: bool,
    ) -> TargetPass<'w, T> {
        let b = self.settings.batch;
        let (width, _) = self.layout(i, i);
        let view = self.critic_view(i);
        let seen = self.seen_columns(i);
        let smoothing = self.agents[i].cfg.smoothing;
        let smoothings = Smoothings {
            target: smoothing,
            replay: smoothing.filter(|s| s.on_replay_actions),
        };
        let gamma = self.settings.gamma;
        let Learner {
            agents,
            batch,
            kinds,
            obs_dims,
            act_dims,
            ..
        } = self;
        let Batch {
            indices,
            inputs,
            next_inputs,
            reward,
            discount,
            target_uniforms,
            target_noise,
            replay_noise,
            ..
        } = batch;
        let (actors, critic) = seen_and_critics(
            agents,
            i,
            &seen,
            (kinds, obs_dims, act_dims),
            b,
            loss,
            (target_uniforms, target_noise, replay_noise),
        );
        let bands =
            |v: &'w mut Vec<T>| par::RowBands::new(MatMut::dense(&mut v[..b * width], b, width));
        TargetPass {
            indices,
            replay,
            view,
            gamma,
            smoothings,
            loss,
            diagnosing: critic.diagnosing(),
            fields: (
                par::RowPieces::new(reward, b, 1),
                par::RowPieces::new(discount, b, 1),
                bands(inputs),
                bands(next_inputs),
                actors,
                critic,
            ),
        }
    }

    /// The columns of agent `i`'s critic input that agent `k`'s observation and action fill,
    /// for each agent `k` the critic sees: `(k, column of o_k, column of a_k)`.
    fn seen_columns(&self, i: usize) -> SmallVec<[(usize, usize, usize); 8]> {
        (0..self.agents.len())
            .filter_map(|k| self.layout(i, k).1.map(|(o, a)| (k, o, a)))
            .collect()
    }

    /// Which columns of a transition agent `i`'s critic sees.
    fn critic_view(&self, i: usize) -> CriticView {
        match self.agents[i].cfg.critic_input {
            CriticInput::Local => CriticView {
                agent: i,
                obs: self.obs_off[i]..self.obs_off[i] + self.obs_dims[i],
                act: self.act_off[i]..self.act_off[i] + self.act_dims[i],
            },
            CriticInput::Centralized => CriticView {
                agent: i,
                obs: 0..self.obs_width,
                act: 0..self.act_width,
            },
        }
    }

    /// Step 4: agent `i`'s critic objective and gradient on the prepared minibatch.
    #[cfg(test)]
    pub(crate) fn critic_loss_grad(&mut self, i: usize) -> f64 {
        let (width, _) = self.layout(i, i);
        let batch_size = self.settings.batch;
        let inputs = MatRef::dense(&self.batch.inputs[..batch_size * width], batch_size, width);
        self.agents[i].critics.loss_and_grad(inputs)
    }

    /// Step 6: agent `i`'s actor loss and gradient on the prepared minibatch: its own action
    /// a fresh soft sample of its actor on o (a Box agent's `tanh(μ_i(o_i))`, written over its
    /// buffer action), the others' from the buffer, through the critic(s) it ascends; plus the
    /// regulariser on the actor's output.
    #[cfg(test)]
    pub(crate) fn actor_loss_grad(&mut self, i: usize) -> f64 {
        let n = self.actor_draws(i);
        self.batch.draw_actor(&mut self.rng, n);
        self.actor_pass(i)
    }

    /// Step 6 once its draws are made ([`Batch::draw_actor`]; `Learner::actor_loss_grad`
    /// makes them first). The weights of the actor and the critic(s) are transposed for the
    /// backward passes, then one parallel call takes each piece of rows through
    /// [`actor_rows`]; returns the actor loss.
    fn actor_pass(&mut self, i: usize) -> f64 {
        let b = self.settings.batch;
        let (width, Some((obs_col, act_col))) = self.layout(i, i) else {
            unreachable!()
        };
        let (obs_dim, act_dim) = (self.obs_dims[i], self.act_dims[i]);
        let reg = self.settings.logits_reg;
        let step = ActorStep {
            kind: self.kinds[i],
            own_obs: obs_col..obs_col + obs_dim,
            own_action: act_col..act_col + act_dim,
            scale: T::from_f64(2.0 * reg / (b * act_dim) as f64),
        };
        let Learner { agents, batch, .. } = self;
        let agent = &mut agents[i];
        crate::mlp::transpose_all(
            std::iter::once((&agent.actor, &mut agent.actor_work))
                .chain(agent.critics.ascended_nets()),
        );
        let pieces = b.div_ceil(par::ROW_CHUNK);
        let parts = (
            agent.actor.pieces(&mut agent.actor_work, b, true, true),
            par::RowBands::new(MatMut::dense(&mut batch.inputs[..b * width], b, width)),
            par::RowPieces::new(&mut batch.scratch[..b * act_dim], b, act_dim),
            par::RowPieces::new(&mut batch.action_grad, b, act_dim),
            par::RowPieces::new(&mut batch.logits_grad, b, act_dim),
            par::Slots::new(&mut batch.actor_sums[..2 * pieces], 2, pieces),
            agent.critics.ascent(b),
        );
        par::for_each(parts, |_, part| actor_rows(&step, part));
        crate::mlp::finish_all(
            b,
            std::iter::once((&agent.actor_work, &mut agent.actor_grad[..])),
        );
        let sums = &batch.actor_sums[..2 * pieces];
        let q_mean = agent
            .critics
            .ascent_mean(b, sums.iter().step_by(2).copied());
        let sum_sq: f64 = sums.iter().skip(1).step_by(2).sum();
        -q_mean + reg * sum_sq / (b * act_dim) as f64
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

/// The draws of `plan` into the batch, beside `beside` (an independent task): on a team of
/// threads, in twice as many chunks of the stream (so that the task beside and the chunks
/// spread evenly), each from its own first value; on one thread, in order. The same values
/// either way.
fn draw_beside<T: Real>(
    draws: &mut Draws,
    plan: &DrawPlan,
    rng: &mut Rng,
    batch: &mut Batch<T>,
    replay: &Replay,
    beside: impl FnOnce() + Send,
) {
    let chunks = match par::threads() {
        1 => 1,
        t => 2 * t,
    };
    draws.make(plan, chunks, rng, replay, batch.draw_outputs(), beside);
}

/// Agent `i`'s update before its critic step, in pieces of rows ([`Learner::target_pass`]):
/// the minibatch's buffers, the agents its critic sees and its critics.
struct TargetPass<'w, T: Real> {
    indices: &'w [usize],
    replay: &'w Replay,
    view: CriticView,
    gamma: f64,
    smoothings: Smoothings,
    /// Whether step 4 runs in the same pass.
    loss: bool,
    diagnosing: bool,
    fields: TargetFields<'w, T>,
}

/// The parts of a [`TargetPass`]: its rows of the rewards, the discounts, `x` and `x′`, of the
/// agents seen and of the critics.
type TargetFields<'w, T> = (
    par::RowPieces<'w, T>,
    par::RowPieces<'w, T>,
    par::RowBands<'w, T>,
    par::RowBands<'w, T>,
    par::Each<SeenActor<'w, T>>,
    CriticPass<'w, T>,
);

impl<'p, T: Real> par::Part<'p> for TargetPass<'_, T> {
    type Out = TargetPiece<'p, T>;
}

impl<'w, T: Real> par::Compose for TargetPass<'w, T> {
    type Fields = TargetFields<'w, T>;

    fn fields(&self) -> &Self::Fields {
        &self.fields
    }

    fn compose<'p>(
        &'p self,
        ((first, reward), (_, discount), x, x_next, actors, critic): par::PartOf<'p, Self::Fields>,
    ) -> TargetPiece<'p, T> {
        TargetPiece {
            replay: self.replay,
            view: &self.view,
            gamma: self.gamma,
            smoothings: self.smoothings,
            loss: self.loss,
            diagnosing: self.diagnosing,
            indices: &self.indices[first..first + reward.len()],
            rows: MinibatchRows {
                x,
                x_next,
                reward,
                discount,
            },
            actors,
            critic,
        }
    }
}

/// One piece of rows of a [`TargetPass`].
struct TargetPiece<'p, T: Real> {
    replay: &'p Replay,
    view: &'p CriticView,
    gamma: f64,
    smoothings: Smoothings,
    loss: bool,
    diagnosing: bool,
    indices: &'p [usize],
    rows: MinibatchRows<'p, T>,
    actors: par::EachPart<SeenPiece<'p, T>>,
    critic: CriticPiece<'p, T>,
}

impl<T: Real> TargetPiece<'_, T> {
    /// Steps 1–4 on the piece's rows.
    fn run(mut self) {
        // 1. rows of x = (o, a) and of the observation columns of x′ = (o′, a′), agent i's
        //    reward and γ·(1 − done)
        self.replay
            .gather_rows(self.indices, self.view, self.gamma, &mut self.rows);
        let MinibatchRows {
            mut x,
            mut x_next,
            reward,
            discount,
        } = self.rows;
        // 1b. the noise on the replay actions, 2. the target actions a′ (+ smoothing)
        let smoothed = target_actions(
            &mut self.actors,
            x.rb_mut(),
            x_next.rb_mut(),
            self.smoothings,
            self.diagnosing,
        );
        // 3. y = r + γ(1 − done)·Q′_comb(x′) and y_j = r + γ(1 − done)·Q′_j(x′)
        self.critic.targets(x_next.as_ref(), reward, discount);
        // 4. the critics on x, their errors against y and y_j, back to their gradients
        if self.loss {
            self.critic.loss(x.as_ref(), smoothed);
        }
    }
}

/// One agent whose action agent `i`'s critic sees, as the target pass of agent `i` takes it:
/// its target actor's pieces of rows, its columns in `x` and `x′`, and its pieces of the draws.
struct SeenActor<'w, T: Real> {
    kind: ActionKind,
    obs_cols: std::ops::Range<usize>,
    act_cols: std::ops::Range<usize>,
    /// The target actor's pieces, then the uniforms of its soft sample, its smoothing normals
    /// and the normals of the noise on its replay action.
    fields: (
        NetPieces<'w, T>,
        par::RowPieces<'w, T>,
        par::RowPieces<'w, f32>,
        par::RowPieces<'w, f32>,
    ),
}

/// One piece of rows of a [`SeenActor`].
struct SeenPiece<'p, T: Real> {
    kind: ActionKind,
    obs_cols: &'p std::ops::Range<usize>,
    act_cols: &'p std::ops::Range<usize>,
    net: NetPiece<'p, T>,
    uniforms: &'p mut [T],
    target_noise: &'p mut [f32],
    replay_noise: &'p mut [f32],
}

impl<'p, T: Real> par::Part<'p> for SeenActor<'_, T> {
    type Out = SeenPiece<'p, T>;
}

impl<'w, T: Real> par::Compose for SeenActor<'w, T> {
    type Fields = (
        NetPieces<'w, T>,
        par::RowPieces<'w, T>,
        par::RowPieces<'w, f32>,
        par::RowPieces<'w, f32>,
    );

    fn fields(&self) -> &Self::Fields {
        &self.fields
    }

    fn compose<'p>(
        &'p self,
        (net, (_, uniforms), (_, target_noise), (_, replay_noise)): par::PartOf<'p, Self::Fields>,
    ) -> SeenPiece<'p, T> {
        SeenPiece {
            kind: self.kind,
            obs_cols: &self.obs_cols,
            act_cols: &self.act_cols,
            net,
            uniforms,
            target_noise,
            replay_noise,
        }
    }
}

/// For agent `i`'s target pass ([`Learner::target_pieces`]): the agents its critic sees
/// (`seen`, with their columns), each with its target actor and its regions of the draws, and
/// agent `i`'s critics.
#[allow(clippy::type_complexity)]
fn seen_and_critics<'w, T: Real>(
    agents: &'w mut [Agent<T>],
    i: usize,
    seen: &[(usize, usize, usize)],
    (kinds, obs_dims, act_dims): (&[ActionKind], &[usize], &[usize]),
    b: usize,
    loss: bool,
    (uniforms, noise, replay_noise): (&'w mut [T], &'w mut [f32], &'w mut [f32]),
) -> (par::Each<SeenActor<'w, T>>, CriticPass<'w, T>) {
    let (mut actors, mut critic) = (SmallVec::new(), None);
    // Each agent's B × A_k region of the draws, one after another.
    let (mut uniforms, mut noise, mut replay_noise) = (uniforms, noise, replay_noise);
    for (k, agent) in agents.iter_mut().enumerate() {
        let a = act_dims[k];
        let (u, z, z_replay) = (
            take_rows(&mut uniforms, b * a),
            take_rows(&mut noise, b * a),
            take_rows(&mut replay_noise, b * a),
        );
        if let Some(&(_, obs_col, act_col)) = seen.iter().find(|s| s.0 == k) {
            actors.push(SeenActor {
                kind: kinds[k],
                obs_cols: obs_col..obs_col + obs_dims[k],
                act_cols: act_col..act_col + a,
                fields: (
                    agent
                        .actor_target
                        .pieces(&mut agent.target_work, b, false, false),
                    par::RowPieces::new(u, b, a),
                    par::RowPieces::new(z, b, a),
                    par::RowPieces::new(z_replay, b, a),
                ),
            });
        }
        if k == i {
            critic = Some(agent.critics.target_pass(b, loss));
        }
    }
    (par::Each(actors), critic.expect("agent i"))
}

/// The first `n` values of `rows`, which keeps the rest.
fn take_rows<'w, X>(rows: &mut &'w mut [X], n: usize) -> &'w mut [X] {
    let (first, rest) = std::mem::take(rows).split_at_mut(n);
    *rows = rest;
    first
}

/// Target policy smoothing of an update: on the target actions, and on the replay actions.
#[derive(Clone, Copy)]
struct Smoothings {
    target: Option<Smoothing>,
    replay: Option<Smoothing>,
}

/// Steps 1b and 2 on a piece of the minibatch (rows `x`, `x_next`), for every agent the critic
/// sees: the noise on its replay actions in `x` (with replay smoothing), then its target
/// action `a′_k = softmax(μ′_k(o′_k) + g)` (simplex) or `tanh(μ′_k(o′_k))` (Box) in `x_next`,
/// then `a′_k + clip(N(0, ς), −λ, λ)` (with smoothing; a Box agent's element-wise, then
/// clipped to [−1, 1]). Returns the absolute sum of the smoothing applied when `diagnosing`.
fn target_actions<T: Real>(
    actors: &mut [SeenPiece<'_, T>],
    mut x: MatMut<'_, T>,
    mut x_next: MatMut<'_, T>,
    smoothing: Smoothings,
    diagnosing: bool,
) -> f64 {
    let mut smoothed = 0.0;
    for piece in actors {
        let (kind, obs_cols, act_cols) = (&piece.kind, piece.obs_cols, piece.act_cols);
        if let Some(s) = &smoothing.replay {
            noise::apply_to(
                *kind,
                x.rb_mut().columns(act_cols.clone()),
                piece.replay_noise,
                s,
            );
        }
        piece
            .net
            .forward_band(x_next.as_ref().columns(obs_cols.clone()));
        let a_next = x_next.rb_mut().columns(act_cols.clone());
        match kind {
            ActionKind::Simplex => gumbel::transform(piece.uniforms, piece.net.output(), a_next),
            ActionKind::Box => box_head::squash(piece.net.output(), a_next),
        }
        if let Some(s) = &smoothing.target {
            let z = &mut *piece.target_noise;
            noise::apply_to(*kind, x_next.rb_mut().columns(act_cols.clone()), z, s);
            if diagnosing {
                smoothed += noise::applied_abs_sum_for(*kind, z, act_cols.len(), s);
            }
        }
    }
    smoothed
}

/// What step 6 needs to know of agent `i` ([`actor_rows`]).
struct ActorStep<T> {
    kind: ActionKind,
    /// The columns of the agent's observation and action in its critic input `x`.
    own_obs: std::ops::Range<usize>,
    own_action: std::ops::Range<usize>,
    /// `2·reg / (B·A_i)`: the regulariser's gradient per logit.
    scale: T,
}

/// The parts of one piece of rows in step 6: the actor's piece, its rows of `x`, of the
/// uniforms, of `∇a` and `∇z`, its slot of the sums, and the critics' piece.
type ActorRows<'p, T> = (
    NetPiece<'p, T>,
    MatMut<'p, T>,
    (usize, &'p mut [T]),
    (usize, &'p mut [T]),
    (usize, &'p mut [T]),
    &'p mut [f64],
    AscentPiece<'p, T>,
);

/// Step 6 on one piece of rows: forward through the actor, its own action (sampled, or tanh)
/// over its buffer action, through the critic(s) to that action, back through the sample (or
/// the tanh) and the actor to the actor's share of the gradient. Writes the piece's sum of Q
/// and of the squared logits into its slot.
fn actor_rows<T: Real>(
    step: &ActorStep<T>,
    (mut actor, mut x, (_, u), (_, da), (_, dz), sums, mut critics): ActorRows<'_, T>,
) {
    let (n, act_dim) = (actor.rows(), step.own_action.len());
    actor.forward_band(x.as_ref().columns(step.own_obs.clone()));
    // a_i = softmax(z + g) (simplex) or tanh(z) (Box)
    let a = x.rb_mut().columns(step.own_action.clone());
    match step.kind {
        ActionKind::Simplex => gumbel::transform(u, actor.output(), a),
        ActionKind::Box => box_head::squash(actor.output(), a),
    }
    // ∇_{a_i} of −mean Q over the critics ascended (Q_mean, or Q_1 for MATD3)
    let q_sum = critics.q_and_action_grad(
        x.as_ref(),
        step.own_action.clone(),
        MatMut::dense(&mut *da, n, act_dim),
    );
    // back through the sample (or the tanh) to the actor's output, plus the regulariser
    let a = x.as_ref().columns(step.own_action.clone());
    let (logits, out_grad) = actor.output_and_out_grad();
    let sum_sq = logits_gradient(
        step.kind,
        a,
        MatRef::dense(da, n, act_dim),
        dz,
        step.scale,
        logits,
        out_grad,
    );
    // back through the actor to its share of the parameter gradient
    actor.backward_band(x.as_ref().columns(step.own_obs.clone()), None);
    sums.copy_from_slice(&[q_sum, sum_sq]);
}

/// Step 6, back from `da = ∇_{a_i}` to the actor's output `z` (`logits`): through the soft
/// sample, `dz = a ⊙ (da − ⟨a, da⟩)` (simplex), or the tanh, `dz = da ⊙ (1 − a²)` (Box), into
/// `dz`, then `out_grad = dz + scale·z`, the gradient of the regulariser `reg·mean(z²)` added
/// (`scale = 2·reg / (B·A_i)`). Returns `Σ z²`.
fn logits_gradient<T: Real>(
    kind: ActionKind,
    a: MatRef<'_, T>,
    da: MatRef<'_, T>,
    dz: &mut [T],
    scale: T,
    logits: &[T],
    out_grad: &mut [T],
) -> f64 {
    let dz_mat = MatMut::dense(&mut *dz, a.rows(), a.cols());
    match kind {
        ActionKind::Simplex => gumbel::softmax_backward(a, da, dz_mat),
        ActionKind::Box => box_head::squash_backward(a, da, dz_mat),
    }
    let mut sum_sq = 0.0;
    for ((g, &d), &z) in out_grad.iter_mut().zip(&*dz).zip(logits) {
        *g = d + scale * z;
        sum_sq += z.to_f64() * z.to_f64();
    }
    sum_sq
}

#[cfg(test)]
#[path = "learner_tests.rs"]
mod tests;
