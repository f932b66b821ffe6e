//! Every knob of the learner, with the MADDPG paper's defaults, and its validation.

use std::fmt;
use std::str::FromStr;

use crate::error::{invalid, Error};

/// How target networks start.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TargetInit {
    /// Their own random initialisation, as in the original MADDPG code.
    Independent,
    /// A copy of the online network.
    Copy,
}

impl fmt::Display for TargetInit {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            TargetInit::Independent => "independent",
            TargetInit::Copy => "copy",
        })
    }
}

impl FromStr for TargetInit {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "independent" => Ok(TargetInit::Independent),
            "copy" => Ok(TargetInit::Copy),
            other => Err(format!("{other:?} is not valid; valid: independent, copy")),
        }
    }
}

/// What an agent's critics see.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CriticInput {
    /// All observations then all actions, in agent order (MADDPG).
    Centralized,
    /// Own observation then own action (DDPG agents).
    Local,
}

/// How an agent's U target critics combine, and which loss the critics minimise.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Combine {
    /// MADDPG-PC: `y = r + γ·Q'_mean`, `y_j = r + γ·Q'_j`; loss `φ·L_PC + (1−φ)·Σ_j L_j`;
    /// the actor ascends `Q_mean`. With U = 1 this is plain MADDPG.
    Mean,
    /// MATD3: every critic regresses to `y = r + γ·min_j Q'_j`; loss `Σ_j mean (Q_j − y)²`;
    /// the actor ascends `Q_1`.
    Min,
}

/// The shape of the smoothing noise on one agent's action vector.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum NoiseGeometry {
    /// `e_j = clip(σ·z_j, −λ, λ)`, independently per entry (the paper's eq. 13 read literally).
    #[default]
    Elementwise,
    /// The element-wise noise minus its mean over the vector: `e_j − mean(e)`, so that a
    /// probability vector keeps its sum of 1 (the direction replay actions never move in).
    Simplex,
}

impl fmt::Display for NoiseGeometry {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            NoiseGeometry::Elementwise => "elementwise",
            NoiseGeometry::Simplex => "simplex",
        })
    }
}

impl FromStr for NoiseGeometry {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "elementwise" => Ok(NoiseGeometry::Elementwise),
            "simplex" => Ok(NoiseGeometry::Simplex),
            other => Err(format!(
                "{other:?} is not valid; valid: elementwise, simplex"
            )),
        }
    }
}

/// Target policy smoothing: `ã' = a' + clip(N(0, σ), −clip, clip)` on the target actions the
/// updating agent's critics see, element-wise (or sum-preserving, see [`NoiseGeometry`]), drawn
/// once per update and shared by the target critics.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Smoothing {
    /// Standard deviation σ (ς in the paper), ≥ 0.
    pub sigma: f64,
    /// Clip bound λ, ≥ 0.
    pub noise_clip: f64,
    /// Clamp the noisy action to [0, 1] afterwards.
    pub clamp_noisy_actions: bool,
    /// Element-wise or sum-preserving noise.
    pub geometry: NoiseGeometry,
    /// Also add fresh noise of the same kind to the replay actions the critics are trained on
    /// (the paper's Algorithm 1 writes `Q_j(s, a₁ + φ, …)`), so that online and target critics
    /// see actions from the same distribution.
    pub on_replay_actions: bool,
}

impl Default for Smoothing {
    /// σ = 0.2, λ = 0.5, no clamp, element-wise, target actions only (TD3/MATD3 values).
    fn default() -> Self {
        Smoothing {
            sigma: 0.2,
            noise_clip: 0.5,
            clamp_noisy_actions: false,
            geometry: NoiseGeometry::Elementwise,
            on_replay_actions: false,
        }
    }
}

impl Smoothing {
    /// MADDPG-PC's default: σ = 0.2, λ = 0.5 as [`Smoothing::default`], with
    /// [`NoiseGeometry::Simplex`] noise. The paper leaves the noise's shape open. Of the
    /// readings compared on its three scenarios, sum-preserving noise gave MADDPG-3PC the best
    /// mean in cooperative navigation, where the element-wise reading put it below MADDPG. In
    /// physical deception it was level with the element-wise reading, and in predator–prey it
    /// had a lower mean and a lower STD.
    pub fn maddpg_pc() -> Self {
        Smoothing {
            geometry: NoiseGeometry::Simplex,
            ..Smoothing::default()
        }
    }
}

/// How the U critics of a MADDPG-PC agent weigh the shared loss `L_PC = mean (Q_mean − y)²`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum CriticLoss {
    /// Each critic j minimises `φ·L_PC + (1−φ)·L_j`: through `Q_mean`, the shared term's
    /// gradient reaches each critic with weight `φ/U` next to `(1−φ)` for its own.
    #[default]
    PerCritic,
    /// One objective `φ·U·L_PC + (1−φ)·Σ_j L_j`: the shared term reaches each critic with
    /// weight `φ`, 1:1 with `(1−φ)` for its own.
    Sum,
}

impl fmt::Display for CriticLoss {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            CriticLoss::PerCritic => "per-critic",
            CriticLoss::Sum => "sum",
        })
    }
}

impl FromStr for CriticLoss {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "per-critic" => Ok(CriticLoss::PerCritic),
            "sum" => Ok(CriticLoss::Sum),
            other => Err(format!("{other:?} is not valid; valid: per-critic, sum")),
        }
    }
}

/// One agent's algorithm: the settings that differ between MADDPG, DDPG, MATD3 and MADDPG-PC.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AgentSettings {
    /// Centralized or local critic input.
    pub critic_input: CriticInput,
    /// Number U ≥ 1 of critics (and of target critics).
    pub critics: usize,
    /// Combination of the critics.
    pub combine: Combine,
    /// φ ∈ [0, 1]: weight of the shared loss `L_PC` (used by [`Combine::Mean`] with U > 1).
    pub phi: f64,
    /// How the shared loss is weighed per critic (used by [`Combine::Mean`] with U > 1).
    pub critic_loss: CriticLoss,
    /// Target policy smoothing, or `None`.
    pub smoothing: Option<Smoothing>,
    /// The actor and all targets update every `policy_delay`-th critic update (≥ 1).
    pub policy_delay: usize,
}

impl AgentSettings {
    /// MADDPG: one centralized critic, no smoothing.
    pub fn maddpg() -> Self {
        AgentSettings {
            critic_input: CriticInput::Centralized,
            critics: 1,
            combine: Combine::Mean,
            phi: 0.5,
            critic_loss: CriticLoss::PerCritic,
            smoothing: None,
            policy_delay: 1,
        }
    }

    /// A DDPG agent: MADDPG with a local critic.
    pub fn ddpg() -> Self {
        AgentSettings {
            critic_input: CriticInput::Local,
            ..Self::maddpg()
        }
    }

    /// MATD3: twin centralized critics, min target, smoothing 0.2 / 0.5, policy delay 2.
    pub fn matd3() -> Self {
        AgentSettings {
            critics: 2,
            combine: Combine::Min,
            smoothing: Some(Smoothing::default()),
            policy_delay: 2,
            ..Self::maddpg()
        }
    }

    /// MADDPG-UPC: U centralized critics, φ = 0.5, smoothing ς = 0.2, λ = 0.5 with simplex
    /// noise ([`Smoothing::maddpg_pc`]).
    pub fn maddpg_pc(critics: usize) -> Self {
        AgentSettings {
            critics,
            smoothing: Some(Smoothing::maddpg_pc()),
            ..Self::maddpg()
        }
    }

    /// Checks every field; `field` prefixes the names in error messages.
    pub fn validate(&self, field: &str) -> Result<(), Error> {
        if !(1..=64).contains(&self.critics) {
            return Err(invalid(
                &format!("{field}.critics"),
                format!("{} is out of range; valid: 1..=64", self.critics),
            ));
        }
        if !(0.0..=1.0).contains(&self.phi) {
            return Err(invalid(
                &format!("{field}.phi"),
                format!("{} is out of range; valid: [0, 1] (φ)", self.phi),
            ));
        }
        if self.policy_delay == 0 {
            return Err(invalid(
                &format!("{field}.policy_delay"),
                "0 is out of range; valid: 1 or more",
            ));
        }
        if let Some(s) = self.smoothing {
            if !s.sigma.is_finite() || s.sigma < 0.0 {
                return Err(invalid(
                    &format!("{field}.smoothing.sigma"),
                    format!("{} is out of range; valid: 0 or more (finite)", s.sigma),
                ));
            }
            if s.noise_clip.is_nan() || s.noise_clip < 0.0 {
                return Err(invalid(
                    &format!("{field}.smoothing.noise_clip"),
                    format!("{} is out of range; valid: 0 or more", s.noise_clip),
                ));
            }
        }
        Ok(())
    }
}

/// A named algorithm, as written on a command line: `maddpg`, `ddpg`, `matd3`, `maddpg-Upc`
/// (e.g. `maddpg-3pc`) and `maddpg-Upc-wo-ps` (without policy smoothing).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Algorithm {
    /// MADDPG.
    Maddpg,
    /// DDPG agent (local critic).
    Ddpg,
    /// MATD3.
    Matd3,
    /// MADDPG-PC with `critics` critics, with or without target policy smoothing.
    MaddpgPc {
        /// U.
        critics: usize,
        /// Target policy smoothing on.
        smoothing: bool,
    },
}

impl Algorithm {
    /// The agent settings with this algorithm's defaults.
    pub fn settings(self) -> AgentSettings {
        match self {
            Algorithm::Maddpg => AgentSettings::maddpg(),
            Algorithm::Ddpg => AgentSettings::ddpg(),
            Algorithm::Matd3 => AgentSettings::matd3(),
            Algorithm::MaddpgPc { critics, smoothing } => AgentSettings {
                smoothing: smoothing.then(Smoothing::maddpg_pc),
                ..AgentSettings::maddpg_pc(critics)
            },
        }
    }
}

impl fmt::Display for Algorithm {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Algorithm::Maddpg => write!(f, "maddpg"),
            Algorithm::Ddpg => write!(f, "ddpg"),
            Algorithm::Matd3 => write!(f, "matd3"),
            Algorithm::MaddpgPc {
                critics,
                smoothing: true,
            } => write!(f, "maddpg-{critics}pc"),
            Algorithm::MaddpgPc {
                critics,
                smoothing: false,
            } => write!(f, "maddpg-{critics}pc-wo-ps"),
        }
    }
}

impl FromStr for Algorithm {
    type Err = Error;

    fn from_str(s: &str) -> Result<Self, Error> {
        let lower = s.to_ascii_lowercase();
        let bad = || {
            invalid("algorithm", format!("unknown algorithm {s:?}: expected maddpg, ddpg, matd3, maddpg-Upc or maddpg-Upc-wo-ps with U ≥ 1"))
        };
        match lower.as_str() {
            "maddpg" => return Ok(Algorithm::Maddpg),
            "ddpg" => return Ok(Algorithm::Ddpg),
            "matd3" => return Ok(Algorithm::Matd3),
            _ => {}
        }
        let rest = lower.strip_prefix("maddpg-").ok_or_else(bad)?;
        let (rest, smoothing) = match rest.strip_suffix("-wo-ps") {
            Some(r) => (r, false),
            None => (rest, true),
        };
        let u = rest.strip_suffix("pc").ok_or_else(bad)?;
        let critics: usize = if u.is_empty() {
            1
        } else {
            u.parse().map_err(|_| bad())?
        };
        if critics == 0 {
            return Err(invalid(
                "algorithm",
                "0 is out of range; valid: 1 or more (U, the number of critics)",
            ));
        }
        Ok(Algorithm::MaddpgPc { critics, smoothing })
    }
}

/// Every knob of the learner and its training cadence. `Default` gives the MADDPG paper's
/// values.
#[derive(Clone, Debug, PartialEq)]
pub struct Settings {
    /// Adam learning rate of actors and critics (0.01).
    pub lr: f64,
    /// Adam β₁ (0.9).
    pub adam_beta1: f64,
    /// Adam β₂ (0.999).
    pub adam_beta2: f64,
    /// Adam ε (1e-8).
    pub adam_eps: f64,
    /// Discount γ (0.95).
    pub gamma: f64,
    /// Minibatch size (1024).
    pub batch: usize,
    /// Hidden layer widths of actors and critics (64, 64).
    pub hidden: Vec<usize>,
    /// Environment steps between update rounds (100).
    pub update_every: usize,
    /// Soft target update rate τ (0.01).
    pub tau: f64,
    /// Steps per episode (25); learning starts at `batch · episode_len` transitions.
    pub episode_len: usize,
    /// Replay capacity in joint transitions (10⁶).
    pub buffer: usize,
    /// Per-tensor gradient L2-norm clip (0.5).
    pub grad_clip: f64,
    /// Weight of the actor's `mean(logits²)` regulariser (1e-3); for a
    /// [`Box`](crate::ActionKind::Box) agent, on the pre-activation `z` of `a = tanh(z)`.
    pub logits_reg: f64,
    /// σ_e, the standard deviation of the Gaussian exploration noise of
    /// [`Box`](crate::ActionKind::Box) agents' training actions,
    /// `a = clip(tanh(z) + N(0, σ_e²), −1, 1)` (0.1, as TD3); simplex agents explore by their
    /// Gumbel-softmax samples and do not use it.
    pub exploration_noise: f64,
    /// Target network initialisation (independent).
    pub target_init: TargetInit,
    /// Seed of the learner's random stream (initialisation, exploration, noise, sampling).
    pub seed: u64,
    /// Per-agent algorithms: one entry for all agents, or one per agent (MADDPG).
    pub agents: Vec<AgentSettings>,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            lr: 0.01,
            adam_beta1: 0.9,
            adam_beta2: 0.999,
            adam_eps: 1e-8,
            gamma: 0.95,
            batch: 1024,
            hidden: vec![64, 64],
            update_every: 100,
            tau: 0.01,
            episode_len: 25,
            buffer: 1_000_000,
            grad_clip: 0.5,
            logits_reg: 1e-3,
            exploration_noise: 0.1,
            target_init: TargetInit::Independent,
            seed: 0,
            agents: vec![AgentSettings::maddpg()],
        }
    }
}

impl Settings {
    /// Default settings with `algorithm` for every agent.
    pub fn with_algorithm(algorithm: Algorithm) -> Self {
        Settings {
            agents: vec![algorithm.settings()],
            ..Settings::default()
        }
    }

    /// Default settings with one algorithm for the adversary team and another for the good
    /// team; `is_adversary[i]` says agent `i`'s team.
    pub fn with_teams(adversaries: Algorithm, good: Algorithm, is_adversary: &[bool]) -> Self {
        let agents = is_adversary
            .iter()
            .map(|&adv| {
                if adv {
                    adversaries.settings()
                } else {
                    good.settings()
                }
            })
            .collect();
        Settings {
            agents,
            ..Settings::default()
        }
    }

    /// Number of stored transitions before the first update round (`batch · episode_len`).
    pub fn warmup(&self) -> usize {
        self.batch * self.episode_len
    }

    /// Agent `i`'s settings (the single entry when one is given for all).
    pub fn agent(&self, i: usize) -> &AgentSettings {
        if self.agents.len() == 1 {
            &self.agents[0]
        } else {
            &self.agents[i]
        }
    }

    /// Checks every field for a run with `num_agents` agents.
    pub fn validate(&self, num_agents: usize) -> Result<(), Error> {
        let positive = |name: &str, v: f64| {
            if v > 0.0 && v.is_finite() {
                Ok(())
            } else {
                Err(invalid(
                    name,
                    format!("{v} is out of range; valid: a finite number > 0"),
                ))
            }
        };
        let unit = |name: &str, v: f64| {
            if (0.0..=1.0).contains(&v) {
                Ok(())
            } else {
                Err(invalid(name, format!("{v} is out of range; valid: [0, 1]")))
            }
        };
        let open_unit = |name: &str, v: f64| {
            if (0.0..1.0).contains(&v) {
                Ok(())
            } else {
                Err(invalid(name, format!("{v} is out of range; valid: [0, 1)")))
            }
        };
        positive("lr", self.lr)?;
        open_unit("adam_beta1", self.adam_beta1)?;
        open_unit("adam_beta2", self.adam_beta2)?;
        positive("adam_eps", self.adam_eps)?;
        unit("gamma", self.gamma)?;
        if !(self.tau > 0.0 && self.tau <= 1.0) {
            return Err(invalid(
                "tau",
                format!("{} is out of range; valid: (0, 1]", self.tau),
            ));
        }
        positive("grad_clip", self.grad_clip)?;
        if !self.logits_reg.is_finite() || self.logits_reg < 0.0 {
            return Err(invalid(
                "logits_reg",
                format!("must be finite and ≥ 0, got {}", self.logits_reg),
            ));
        }
        if !self.exploration_noise.is_finite() || self.exploration_noise < 0.0 {
            return Err(invalid(
                "exploration_noise",
                format!(
                    "{} is out of range; valid: 0 or more (finite)",
                    self.exploration_noise
                ),
            ));
        }
        if self.batch == 0 {
            return Err(invalid("batch", "0 is out of range; valid: 1 or more"));
        }
        if self.hidden.is_empty() || self.hidden.contains(&0) {
            return Err(invalid(
                "hidden",
                "need at least one hidden layer, each of width ≥ 1",
            ));
        }
        if self.hidden.len() >= crate::mlp::MAX_LAYERS {
            return Err(invalid(
                "hidden",
                format!(
                    "{} hidden layers is too many; valid: at most {}",
                    self.hidden.len(),
                    crate::mlp::MAX_LAYERS - 1
                ),
            ));
        }
        if self.update_every == 0 {
            return Err(invalid(
                "update_every",
                "0 is out of range; valid: 1 or more",
            ));
        }
        if self.episode_len == 0 {
            return Err(invalid(
                "episode_len",
                "0 is out of range; valid: 1 or more",
            ));
        }
        if self.buffer == 0 {
            return Err(invalid("buffer", "0 is out of range; valid: 1 or more"));
        }
        if self.batch > self.buffer {
            return Err(invalid(
                "batch",
                format!(
                    "{} is larger than `buffer` = {}: the replay buffer cannot hold a batch",
                    self.batch, self.buffer
                ),
            ));
        }
        if self.episode_len > self.buffer {
            // No batch size could fit: the episode length is what is wrong.
            return Err(invalid(
                "episode_len",
                format!(
                    "{} is longer than `buffer` = {}: learning starts after batch · episode_len transitions, which must fit in the buffer; need episode_len ≤ {}",
                    self.episode_len,
                    self.buffer,
                    self.buffer / self.batch.max(1)
                ),
            ));
        }
        if self.batch.saturating_mul(self.episode_len) > self.buffer {
            return Err(invalid(
                "batch",
                format!(
                    "batch · episode_len = {} · {} exceeds buffer {}: learning would never start; \
                     need batch ≤ {}",
                    self.batch,
                    self.episode_len,
                    self.buffer,
                    self.buffer / self.episode_len
                ),
            ));
        }
        if num_agents == 0 {
            return Err(invalid("agents", "need at least one agent"));
        }
        if self.agents.len() != 1 && self.agents.len() != num_agents {
            return Err(invalid(
                "agents",
                format!(
                    "give one agent setting for all or one per agent ({num_agents}), got {}",
                    self.agents.len()
                ),
            ));
        }
        for (i, a) in self.agents.iter().enumerate() {
            a.validate(&format!("agents[{i}]"))?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn field_of(e: Error) -> String {
        match e {
            Error::Invalid { field, .. } => field,
            other => panic!("unexpected {other:?}"),
        }
    }

    #[test]
    fn defaults_are_the_papers_and_valid() {
        let s = Settings::default();
        assert_eq!(
            (s.lr, s.gamma, s.batch, s.tau, s.episode_len),
            (0.01, 0.95, 1024, 0.01, 25)
        );
        assert_eq!(
            (s.hidden.clone(), s.update_every, s.buffer),
            (vec![64, 64], 100, 1_000_000)
        );
        assert_eq!(s.warmup(), 25_600);
        s.validate(3).unwrap();
        let pc = AgentSettings::maddpg_pc(3);
        assert_eq!(pc.phi, 0.5);
        assert_eq!(
            pc.smoothing,
            Some(Smoothing {
                sigma: 0.2,
                noise_clip: 0.5,
                clamp_noisy_actions: false,
                geometry: NoiseGeometry::Simplex,
                on_replay_actions: false,
            })
        );
        let matd3 = AgentSettings::matd3().smoothing.unwrap();
        assert_eq!(matd3.geometry, NoiseGeometry::Elementwise);
    }

    #[test]
    fn bad_values_name_their_field() {
        let with_agent = |a: AgentSettings| Settings {
            agents: vec![a],
            ..Settings::default()
        };
        let cases: Vec<(Settings, &str)> = vec![
            (
                with_agent(AgentSettings {
                    critics: 0,
                    ..AgentSettings::maddpg()
                }),
                "agents[0].critics",
            ),
            (
                with_agent(AgentSettings {
                    phi: 1.5,
                    ..AgentSettings::maddpg_pc(2)
                }),
                "agents[0].phi",
            ),
            (
                with_agent(AgentSettings {
                    phi: -0.1,
                    ..AgentSettings::maddpg_pc(2)
                }),
                "agents[0].phi",
            ),
            (
                with_agent(AgentSettings {
                    smoothing: Some(Smoothing {
                        sigma: -0.2,
                        ..Smoothing::default()
                    }),
                    ..AgentSettings::maddpg_pc(2)
                }),
                "agents[0].smoothing.sigma",
            ),
            (
                with_agent(AgentSettings {
                    smoothing: Some(Smoothing {
                        noise_clip: -1.0,
                        ..Smoothing::default()
                    }),
                    ..AgentSettings::maddpg_pc(2)
                }),
                "agents[0].smoothing.noise_clip",
            ),
            (
                with_agent(AgentSettings {
                    policy_delay: 0,
                    ..AgentSettings::matd3()
                }),
                "agents[0].policy_delay",
            ),
            (
                Settings {
                    batch: 50_000,
                    ..Settings::default()
                },
                "batch",
            ),
            (
                Settings {
                    batch: 0,
                    ..Settings::default()
                },
                "batch",
            ),
            (
                Settings {
                    lr: 0.0,
                    ..Settings::default()
                },
                "lr",
            ),
            (
                Settings {
                    gamma: 1.2,
                    ..Settings::default()
                },
                "gamma",
            ),
            (
                Settings {
                    tau: -0.1,
                    ..Settings::default()
                },
                "tau",
            ),
            (
                Settings {
                    hidden: vec![],
                    ..Settings::default()
                },
                "hidden",
            ),
            (
                Settings {
                    update_every: 0,
                    ..Settings::default()
                },
                "update_every",
            ),
            (
                Settings {
                    episode_len: 0,
                    ..Settings::default()
                },
                "episode_len",
            ),
            (
                Settings {
                    grad_clip: f64::NAN,
                    ..Settings::default()
                },
                "grad_clip",
            ),
            (
                Settings {
                    agents: vec![AgentSettings::maddpg(); 2],
                    ..Settings::default()
                },
                "agents",
            ),
        ];
        for (s, field) in cases {
            let e = s.validate(3).unwrap_err();
            let msg = e.to_string();
            assert_eq!(field_of(e), field, "{msg}");
            assert!(msg.contains(field), "{msg}");
        }
    }

    #[test]
    fn exploration_noise_is_at_least_zero_and_finite() {
        assert_eq!(Settings::default().exploration_noise, 0.1);
        for bad in [-0.1, f64::NAN, f64::INFINITY] {
            let e = Settings {
                exploration_noise: bad,
                ..Settings::default()
            }
            .validate(2)
            .unwrap_err();
            let msg = e.to_string();
            assert_eq!(field_of(e), "exploration_noise", "{msg}");
            assert!(msg.contains("exploration_noise"), "{msg}");
        }
        Settings {
            exploration_noise: 0.0,
            ..Settings::default()
        }
        .validate(2)
        .unwrap();
    }

    #[test]
    fn algorithm_names_round_trip() {
        for a in [
            Algorithm::Maddpg,
            Algorithm::Ddpg,
            Algorithm::Matd3,
            Algorithm::MaddpgPc {
                critics: 3,
                smoothing: true,
            },
            Algorithm::MaddpgPc {
                critics: 2,
                smoothing: false,
            },
        ] {
            assert_eq!(a.to_string().parse::<Algorithm>().unwrap(), a);
        }
        assert!("maddpg-0pc".parse::<Algorithm>().is_err());
        assert!("sac".parse::<Algorithm>().is_err());
        assert_eq!(Algorithm::Matd3.settings(), AgentSettings::matd3());
        let pc3 = Algorithm::MaddpgPc {
            critics: 3,
            smoothing: true,
        };
        let teams = Settings::with_teams(pc3, Algorithm::Ddpg, &[true, true, false]);
        assert_eq!(
            teams.agents,
            vec![pc3.settings(), pc3.settings(), AgentSettings::ddpg()]
        );
        teams.validate(3).unwrap();
    }
}
