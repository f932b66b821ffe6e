//! Training configuration: one typed, flat table whose defaults are the paper's main setting
//! (MADDPG-3PC on cooperative navigation, openai flavour). Every key has one name everywhere —
//! in TOML files, as a `--flag`, in `config.toml` of a run, and in error messages — and one
//! validator, [`TrainConfig::validate`], run before anything is written.

use std::collections::BTreeMap;
use std::fmt;
use std::path::Path;
use std::str::FromStr;

use learners::{
    AgentSettings, Algorithm, CriticLoss, NoiseGeometry, Settings, Smoothing, TargetInit,
};
use mpe::{EnvConfig, Flavour, ScenarioKind};
use serde::{Deserialize, Serialize};

use crate::memory;

/// A value that the configuration refuses, with the key it belongs to.
#[derive(Clone, Debug, PartialEq)]
pub struct ConfigError {
    /// The key as a TOML file writes it (`batch`, `scenario_args.N`, …); empty when the
    /// config as a whole is refused (a run that does not fit in memory).
    pub key: String,
    /// What is wrong and what is valid.
    pub message: String,
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.key.is_empty() {
            return f.write_str(&self.message);
        }
        f.write_str(&self.placed(&format!("`{}`", self.key)))
    }
}

impl std::error::Error for ConfigError {}

/// `place = VALUE is …` for a message that starts with the offending value (`0 is out of
/// range; …`), `place: message` otherwise.
fn placed(place: &str, message: &str) -> String {
    let value = message.split(' ').next().unwrap_or_default();
    if !value.is_empty() && message[value.len()..].starts_with(" is ") {
        format!("{place} = {message}")
    } else {
        format!("{place}: {message}")
    }
}

impl ConfigError {
    /// The message after `place` (a key or a flag): `place = 0 is out of range; valid: …` for
    /// a value out of its range, `place: message` otherwise.
    pub fn placed(&self, place: &str) -> String {
        placed(place, &self.message)
    }

    fn new(key: &str, message: impl Into<String>) -> Self {
        ConfigError {
            key: key.to_string(),
            message: message.into(),
        }
    }
}

/// The algorithm named by the `algorithm`, `adversaries` and `good` keys: `maddpg-pc` (U and
/// smoothing from the `critics` and `smoothing` keys) or a fixed name such as `maddpg`, `ddpg`,
/// `matd3`, `maddpg-3pc`, `maddpg-3pc-wo-ps`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AlgorithmChoice {
    /// MADDPG-PC configured by `critics` and `smoothing`.
    MaddpgPc,
    /// An algorithm fully given by its name.
    Named(Algorithm),
}

impl FromStr for AlgorithmChoice {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        if s.eq_ignore_ascii_case("maddpg-pc") {
            return Ok(AlgorithmChoice::MaddpgPc);
        }
        s.parse::<Algorithm>().map(AlgorithmChoice::Named).map_err(|_| {
            format!("{s:?} is not an algorithm; valid: maddpg, ddpg, matd3, maddpg-pc, maddpg-Upc, maddpg-Upc-wo-ps (U ≥ 1)")
        })
    }
}

impl fmt::Display for AlgorithmChoice {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            AlgorithmChoice::MaddpgPc => f.write_str("maddpg-pc"),
            AlgorithmChoice::Named(a) => write!(f, "{a}"),
        }
    }
}

/// (De)serialises a value through its `Display` / `FromStr` text.
mod as_text {
    use std::fmt::Display;
    use std::str::FromStr;

    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<T: Display, S: Serializer>(v: &T, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(v)
    }

    pub fn deserialize<'de, T, D>(d: D) -> Result<T, D::Error>
    where
        T: FromStr,
        T::Err: Display,
        D: Deserializer<'de>,
    {
        let text = String::deserialize(d)?;
        text.parse().map_err(serde::de::Error::custom)
    }
}

/// The same as [`as_text`] for optional values.
pub(crate) mod opt_text {
    use std::fmt::Display;
    use std::str::FromStr;

    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<T: Display, S: Serializer>(v: &Option<T>, s: S) -> Result<S::Ok, S::Error> {
        match v {
            Some(v) => s.collect_str(v),
            None => s.serialize_none(),
        }
    }

    pub fn deserialize<'de, T, D>(d: D) -> Result<Option<T>, D::Error>
    where
        T: FromStr,
        T::Err: Display,
        D: Deserializer<'de>,
    {
        match Option::<String>::deserialize(d)? {
            Some(text) => text.parse().map(Some).map_err(serde::de::Error::custom),
            None => Ok(None),
        }
    }
}

/// Seeds as TOML integers, and those beyond `i64::MAX`, which TOML's integers do not reach, as
/// text (`seed = "18446744073709551615"`); either reads back.
pub(crate) mod seed_repr {
    use serde::de::{self, Visitor};
    use serde::{Deserializer, Serializer};

    pub fn serialize<S: Serializer>(v: &u64, s: S) -> Result<S::Ok, S::Error> {
        match i64::try_from(*v) {
            Ok(v) => s.serialize_i64(v),
            Err(_) => s.collect_str(v),
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<u64, D::Error> {
        struct Seed;
        impl Visitor<'_> for Seed {
            type Value = u64;
            fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                write!(f, "a whole number from 0 to {}", u64::MAX)
            }
            fn visit_u64<E: de::Error>(self, v: u64) -> Result<u64, E> {
                Ok(v)
            }
            fn visit_i64<E: de::Error>(self, v: i64) -> Result<u64, E> {
                u64::try_from(v).map_err(|_| E::invalid_value(de::Unexpected::Signed(v), &self))
            }
            fn visit_str<E: de::Error>(self, v: &str) -> Result<u64, E> {
                v.parse()
                    .map_err(|_| E::invalid_value(de::Unexpected::Str(v), &self))
            }
        }
        d.deserialize_any(Seed)
    }

    /// [`serialize`] for an optional seed (a flag).
    pub fn serialize_opt<S: Serializer>(v: &Option<u64>, s: S) -> Result<S::Ok, S::Error> {
        match v {
            Some(v) => serialize(v, s),
            None => s.serialize_none(),
        }
    }
}

/// Most threads a run may ask for.
pub const MAX_THREADS: usize = 1024;

/// Everything a training run needs. Unknown keys are errors; every value is range-checked by
/// [`TrainConfig::validate`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainConfig {
    /// Experiment this run belongs to (e.g. `table3`); empty for a standalone run.
    pub experiment: String,
    /// Name of the algorithm variant in reports (e.g. `MADDPG-3PC`); derived when empty.
    pub label: String,
    /// Scenario.
    #[serde(with = "as_text")]
    pub scenario: ScenarioKind,
    /// `openai` (the papers' original code) or `mpe2`.
    #[serde(with = "as_text")]
    pub flavour: Flavour,
    /// Size of the scenario's main team: simple_spread, simple_formation and simple_line `N`,
    /// simple_tag and simple_world_comm `num_adversaries`, simple_adversary `N` (good agents),
    /// collect_treasure `num_collectors`. Overrides `scenario_args`.
    pub agents: Option<usize>,
    /// Scenario constructor arguments (`N`, `num_good`, `num_adversaries`, `num_obstacles`, …).
    pub scenario_args: BTreeMap<String, toml::Value>,
    /// Algorithm of every agent.
    #[serde(with = "as_text")]
    pub algorithm: AlgorithmChoice,
    /// Algorithm of the adversary team, if it differs (e.g. `ddpg` for simple_adversary).
    #[serde(with = "opt_text", skip_serializing_if = "Option::is_none")]
    pub adversaries: Option<AlgorithmChoice>,
    /// Algorithm of the good team, if it differs (e.g. `ddpg` for simple_tag's prey).
    #[serde(with = "opt_text", skip_serializing_if = "Option::is_none")]
    pub good: Option<AlgorithmChoice>,
    /// U, the number of parallel critics of `maddpg-pc` agents.
    pub critics: usize,
    /// φ, the weight of the shared loss `L_PC`.
    pub phi: f64,
    /// Target policy smoothing for `maddpg-pc` agents.
    pub smoothing: bool,
    /// ς, the standard deviation of the smoothing noise (also MATD3's).
    pub sigma: f64,
    /// λ, the clip bound of the smoothing noise (also MATD3's).
    pub noise_clip: f64,
    /// Clamp noisy target actions to [0, 1].
    pub clamp_noisy_actions: bool,
    /// `elementwise` (the paper's eq. 13 read literally) or `simplex` (each action vector's
    /// noise minus its mean, so the vector keeps its sum of 1). Unset: each algorithm's own,
    /// `simplex` for `maddpg-pc` and `elementwise` for `matd3`; a run's recorded config writes
    /// it out (see [`TrainConfig::resolved`]).
    #[serde(with = "opt_text", skip_serializing_if = "Option::is_none")]
    pub noise_geometry: Option<NoiseGeometry>,
    /// Also smooth the replay actions the critics are trained on (Algorithm 1's
    /// `Q_j(s, a₁ + φ, …)`), not only the target actions.
    pub smooth_replay_actions: bool,
    /// `per-critic` (each critic minimises φ·L_PC + (1−φ)·L_j) or `sum` (one objective
    /// φ·U·L_PC + (1−φ)·Σ_j L_j: the shared term weighs 1:1 per critic).
    #[serde(with = "as_text")]
    pub critic_loss: CriticLoss,
    /// `independent` (as the original) or `copy`.
    #[serde(with = "as_text")]
    pub target_init: TargetInit,
    /// σ_e, the standard deviation of the Gaussian exploration noise of continuous (`Box`)
    /// agents' training actions, `clip(tanh(z) + N(0, σ_e²), −1, 1)` (default 0.1, TD3's);
    /// simplex agents (every particle-environment agent) do not use it. Written only away from
    /// its default, so configs recorded before it existed keep their bytes.
    #[serde(skip_serializing_if = "is_default_exploration_noise")]
    pub exploration_noise: f64,
    /// Adam learning rate of actors and critics.
    pub lr: f64,
    /// Discount γ.
    pub gamma: f64,
    /// Soft target update rate τ.
    pub tau: f64,
    /// Minibatch size.
    pub batch: usize,
    /// Hidden layer widths.
    pub hidden: Vec<usize>,
    /// Environment steps between update rounds.
    pub update_every: usize,
    /// Replay capacity (joint transitions).
    pub buffer: usize,
    /// Episodes to train.
    pub episodes: usize,
    /// Steps per episode.
    pub episode_len: usize,
    /// Seed of everything (environment and learner).
    #[serde(with = "seed_repr")]
    pub seed: u64,
    /// Episodes between checkpoints (a final one is always written).
    pub checkpoint_every: usize,
    /// `threads` as configs wrote it before the thread count became a run option
    /// ([`crate::run::RunOptions::threads`], `pcmarl train --threads`): read, and used by a run
    /// that is given no thread count, but never written and not part of the run (results are
    /// bit-identical for any thread count).
    #[serde(rename = "threads", skip_serializing)]
    pub legacy_threads: Option<usize>,
    /// Write TensorBoard event files into the run's `tb/` directory (see
    /// [`crate::run::tensorboard`]). Like the other monitoring keys below, it does not change
    /// results and is not compared between configs. The four are written only away from
    /// their defaults, so a run without monitoring records the bytes it did before they
    /// existed.
    #[serde(skip_serializing_if = "is_default_tensorboard")]
    pub tensorboard: bool,
    /// Keep the critic ensembles' diagnostics of the update rounds (losses per critic, values,
    /// disagreement, targets, TD error, gradient norms, smoothing noise) and write them every
    /// `diagnostics_every` episodes into the run's `rounds.csv` (see [`crate::run::monitor`]).
    /// `tensorboard = true` turns them on as well (and writes them as scalars too).
    #[serde(skip_serializing_if = "is_default_diagnostics")]
    pub diagnostics: bool,
    /// Episodes between the diagnostics: for TensorBoard each agent's losses of the last update
    /// round, episodes per second and the median round time; with [`TrainConfig::diagnostics`]
    /// on (or `tensorboard`), the critic ensembles' diagnostics.
    #[serde(skip_serializing_if = "is_default_diagnostics_every")]
    pub diagnostics_every: usize,
    /// Episodes between evaluations of the deterministic policies (0: none), each a row of
    /// `evaluations.csv` (see [`crate::run::monitor`]).
    #[serde(skip_serializing_if = "is_default_eval_every")]
    pub eval_every: usize,
    /// Episodes each evaluation plays.
    #[serde(skip_serializing_if = "is_default_eval_episodes")]
    pub eval_episodes: usize,
    /// Episodes between measurements of the critics' value estimates against Monte-Carlo
    /// returns (0: none), each a row per agent of `values.csv` (see
    /// [`crate::run::values`]).
    #[serde(skip_serializing_if = "is_default_value_every")]
    pub value_every: usize,
    /// The fixed start states of each value measurement: episodes reset from seeds of their
    /// own, the same at every measurement.
    #[serde(skip_serializing_if = "is_default_value_states")]
    pub value_states: usize,
    /// Steps of reward summed into each Monte-Carlo return (beyond them the discounted tail,
    /// at most `γ^H` of the rest, is dropped).
    #[serde(skip_serializing_if = "is_default_value_horizon")]
    pub value_horizon: usize,
    /// The environment of a run trained from Python on an environment of the user's own
    /// (`pcmarl.Trainer`), as `module.Class`; unset for the particle environments, which
    /// `scenario`, `flavour`, `agents` and `scenario_args` describe instead (and which such a
    /// run leaves at their defaults and does not record).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub environment: Option<String>,
    /// In an own environment, the agents whose names start with this form the adversary team
    /// (the algorithm of `adversaries`), the others the good team (`good`); the particle
    /// environments name their teams themselves.
    #[serde(skip_serializing_if = "is_default_adversary_prefix")]
    pub adversary_prefix: String,
}

/// The agents, their teams and sizes of an environment a config is validated against.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct EnvShape {
    /// Agent names, in the environment's order.
    pub names: Vec<String>,
    /// Whether each agent is an adversary.
    pub adversary: Vec<bool>,
    /// Observation sizes.
    pub obs_dims: Vec<usize>,
    /// Action sizes (the actors' output widths).
    pub action_dims: Vec<usize>,
}

impl EnvShape {
    /// The shape of a particle environment.
    pub fn of(env: &mpe::Env) -> EnvShape {
        EnvShape {
            names: env.agents().to_vec(),
            adversary: (0..env.num_agents()).map(|i| env.is_adversary(i)).collect(),
            obs_dims: env.obs_dims().to_vec(),
            action_dims: (0..env.num_agents()).map(|i| env.action_dim(i)).collect(),
        }
    }
}

impl TrainConfig {
    /// Whether the run keeps the critic ensembles' diagnostics (`diagnostics` or
    /// `tensorboard`), written into `rounds.csv`.
    pub fn diagnostics_on(&self) -> bool {
        self.diagnostics || self.tensorboard
    }
}

impl Default for TrainConfig {
    fn default() -> Self {
        let s = Settings::default();
        let pc = AgentSettings::maddpg_pc(3);
        let smoothing = pc.smoothing.unwrap_or_default();
        TrainConfig {
            experiment: String::new(),
            label: String::new(),
            scenario: ScenarioKind::SimpleSpread,
            flavour: Flavour::OpenAi,
            agents: None,
            scenario_args: BTreeMap::new(),
            algorithm: AlgorithmChoice::MaddpgPc,
            adversaries: None,
            good: None,
            critics: pc.critics,
            phi: pc.phi,
            smoothing: true,
            sigma: smoothing.sigma,
            noise_clip: smoothing.noise_clip,
            clamp_noisy_actions: smoothing.clamp_noisy_actions,
            noise_geometry: None,
            smooth_replay_actions: smoothing.on_replay_actions,
            critic_loss: pc.critic_loss,
            target_init: s.target_init,
            exploration_noise: s.exploration_noise,
            lr: s.lr,
            gamma: s.gamma,
            tau: s.tau,
            batch: s.batch,
            hidden: s.hidden,
            update_every: s.update_every,
            buffer: s.buffer,
            episodes: 60_000,
            episode_len: s.episode_len,
            seed: 1,
            checkpoint_every: 10_000,
            legacy_threads: None,
            tensorboard: false,
            diagnostics: false,
            diagnostics_every: 100,
            eval_every: 0,
            eval_episodes: 10,
            value_every: 0,
            value_states: 10,
            value_horizon: 150,
            environment: None,
            adversary_prefix: "adversary".into(),
        }
    }
}

/// The scenario argument that the `agents` key sets.
fn agents_key(kind: ScenarioKind) -> Option<&'static str> {
    match kind {
        ScenarioKind::SimpleSpread
        | ScenarioKind::SimpleAdversary
        | ScenarioKind::SimpleFormation
        | ScenarioKind::SimpleLine => Some("N"),
        ScenarioKind::SimpleTag | ScenarioKind::SimpleWorldComm => Some("num_adversaries"),
        ScenarioKind::CollectTreasure => Some("num_collectors"),
        _ => None,
    }
}

/// The config key of a learner settings field (`agents[2].smoothing.sigma` → `sigma`).
fn key_of_learner_field(field: &str) -> &str {
    let field = match field.split_once("].") {
        Some((prefix, rest)) if prefix.starts_with("agents[") => rest,
        _ => field,
    };
    let field = field.strip_prefix("smoothing.").unwrap_or(field);
    match field {
        "policy_delay" | "critic_input" | "combine" => "algorithm",
        other => other,
    }
}

fn is_default_exploration_noise(v: &f64) -> bool {
    v.to_bits() == TrainConfig::default().exploration_noise.to_bits()
}
fn is_default_tensorboard(v: &bool) -> bool {
    *v == TrainConfig::default().tensorboard
}
fn is_default_diagnostics(v: &bool) -> bool {
    *v == TrainConfig::default().diagnostics
}
fn is_default_diagnostics_every(v: &usize) -> bool {
    *v == TrainConfig::default().diagnostics_every
}
fn is_default_eval_every(v: &usize) -> bool {
    *v == TrainConfig::default().eval_every
}
fn is_default_eval_episodes(v: &usize) -> bool {
    *v == TrainConfig::default().eval_episodes
}

fn is_default_value_every(v: &usize) -> bool {
    *v == TrainConfig::default().value_every
}

fn is_default_value_states(v: &usize) -> bool {
    *v == TrainConfig::default().value_states
}

fn is_default_value_horizon(v: &usize) -> bool {
    *v == TrainConfig::default().value_horizon
}
fn is_default_adversary_prefix(v: &str) -> bool {
    v == TrainConfig::default().adversary_prefix
}

/// The keys that describe a particle environment, which a run on an own environment leaves
/// unset.
const PARTICLE_KEYS: [&str; 4] = ["scenario", "flavour", "agents", "scenario_args"];

impl TrainConfig {
    /// Reads a TOML file; unknown keys and malformed values are errors naming the key and line.
    pub fn load(path: &Path) -> anyhow::Result<Self> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| anyhow::anyhow!("cannot read config {}: {e}", path.display()))?;
        Self::parse(&text).map_err(|e| anyhow::anyhow!("in config {}: {e}", path.display()))
    }

    /// Parses TOML text.
    pub fn parse(text: &str) -> anyhow::Result<Self> {
        toml::from_str(text).map_err(|e| {
            let (line, key) = location(text, &e);
            let message = match key {
                Some(key) => placed(&format!("`{key}`"), e.message()),
                None => e.message().to_string(),
            };
            anyhow::anyhow!("{line}: {message}")
        })
    }

    /// The TOML text that reproduces this config (for a run on an own environment, without
    /// the particle environment's keys, which it does not use).
    pub fn to_toml(&self) -> String {
        if self.environment.is_none() {
            return toml::to_string(self).expect("a TrainConfig always serialises");
        }
        let mut table = toml::Table::try_from(self).expect("a TrainConfig always serialises");
        for key in PARTICLE_KEYS {
            table.remove(key);
        }
        toml::to_string(&table).expect("a table always serialises")
    }

    /// The keys a TOML text sets (for messages that say where a value came from).
    pub fn keys_in(text: &str) -> Vec<String> {
        let Ok(table) = text.parse::<toml::Table>() else {
            return Vec::new();
        };
        let mut keys = Vec::new();
        for (k, v) in &table {
            match (k.as_str(), v) {
                ("scenario_args", toml::Value::Table(args)) => {
                    keys.extend(args.keys().map(|a| format!("scenario_args.{a}")))
                }
                _ => keys.push(k.clone()),
            }
        }
        keys
    }

    /// The environment config (episodes are cut by the runner, so no `max_cycles`).
    pub fn env_config(&self) -> Result<EnvConfig, ConfigError> {
        if self.flavour == Flavour::OpenAi && !self.scenario.has_openai() {
            // Worded to end in the flavour, which the command line may follow with "(the default)".
            let message = format!("{} exists in mpe2 only (the original openai/multiagent-particle-envs code has no such scenario): use the mpe2 flavour, not openai", self.scenario);
            return Err(ConfigError::new("flavour", message));
        }
        let mut cfg = EnvConfig::new(self.scenario, self.flavour);
        for (k, v) in &self.scenario_args {
            let key = format!("scenario_args.{k}");
            if k == "max_cycles" || k == "continuous_actions" {
                return Err(ConfigError::new(&key, "is set by the trainer (episodes last `episode_len` steps; actions are vectors); remove it"));
            }
            let text = match v {
                toml::Value::String(s) => s.clone(),
                other => other.to_string(),
            };
            cfg.set(k, &text)
                .map_err(|e| ConfigError::new(&key, e.to_string()))?;
        }
        if cfg.params.terminate_on_success {
            return Err(ConfigError::new("scenario_args.terminate_on_success", "must be false: the trainer runs every episode for `episode_len` steps and cannot end one early"));
        }
        if cfg.params.curriculum {
            return Err(ConfigError::new("scenario_args.curriculum", "must be false: the trainer never advances a curriculum, so every episode would stay at stage 0 (the easiest); stage it from Python with the module's advance_curriculum()"));
        }
        cfg.max_cycles = None;
        cfg.continuous_actions = true;
        cfg.validate()
            .map_err(|e| ConfigError::new("scenario_args", e.to_string()))?;
        if let Some(n) = self.agents {
            let Some(arg) = agents_key(self.scenario) else {
                return Err(ConfigError::new("agents", format!("applies to simple_spread, simple_tag, simple_adversary, simple_world_comm, simple_formation, simple_line and collect_treasure, not {}; use `scenario_args`", self.scenario)));
            };
            if let Some(v) = self.scenario_args.get(arg) {
                return Err(ConfigError::new(
                    "agents",
                    format!("{n} and `scenario_args.{arg}` = {v} both set {}'s `{arg}`; keep one of them", self.scenario),
                ));
            }
            cfg.set(arg, &n.to_string())
                .and_then(|_| cfg.validate())
                .map_err(|e| ConfigError::new("agents", e.to_string()))?;
        }
        Ok(cfg)
    }

    /// The algorithm's own settings, before this config's keys apply.
    fn algorithm_defaults(&self, choice: AlgorithmChoice) -> AgentSettings {
        match choice {
            AlgorithmChoice::MaddpgPc => {
                let s = AgentSettings::maddpg_pc(self.critics);
                AgentSettings {
                    smoothing: s.smoothing.filter(|_| self.smoothing),
                    ..s
                }
            }
            AlgorithmChoice::Named(alg) => alg.settings(),
        }
    }

    fn agent_settings(&self, choice: AlgorithmChoice) -> AgentSettings {
        let mut s = self.algorithm_defaults(choice);
        s.smoothing = s.smoothing.map(|own| Smoothing {
            sigma: self.sigma,
            noise_clip: self.noise_clip,
            clamp_noisy_actions: self.clamp_noisy_actions,
            geometry: self.noise_geometry.unwrap_or(own.geometry),
            on_replay_actions: self.smooth_replay_actions,
        });
        s.phi = self.phi;
        s.critic_loss = self.critic_loss;
        s
    }

    /// The algorithm of the adversary team and of the good team.
    pub fn team_algorithms(&self) -> (AlgorithmChoice, AlgorithmChoice) {
        (
            self.adversaries.unwrap_or(self.algorithm),
            self.good.unwrap_or(self.algorithm),
        )
    }

    /// The report label: `label` if set, else derived from `algorithm` (e.g. `MADDPG-3PC wo/ps`).
    pub fn resolved_label(&self) -> String {
        if !self.label.is_empty() {
            return self.label.clone();
        }
        let (critics, smoothing) = match self.algorithm {
            AlgorithmChoice::MaddpgPc => (self.critics, self.smoothing),
            AlgorithmChoice::Named(Algorithm::MaddpgPc { critics, smoothing }) => {
                (critics, smoothing)
            }
            AlgorithmChoice::Named(a) => return a.to_string().to_uppercase(),
        };
        let ps = if smoothing { "" } else { " wo/ps" };
        format!("MADDPG-{critics}PC{ps}")
    }

    /// The learner settings for an environment whose agent `i` is an adversary when
    /// `adversary[i]` (not validated: see [`TrainConfig::validate`]).
    pub fn settings(&self, adversary: &[bool]) -> Settings {
        let (adv, good) = self.team_algorithms();
        let (adv, good) = (self.agent_settings(adv), self.agent_settings(good));
        Settings {
            lr: self.lr,
            gamma: self.gamma,
            batch: self.batch,
            hidden: self.hidden.clone(),
            update_every: self.update_every,
            tau: self.tau,
            episode_len: self.episode_len,
            buffer: self.buffer,
            target_init: self.target_init,
            exploration_noise: self.exploration_noise,
            seed: self.seed,
            agents: adversary
                .iter()
                .map(|&a| if a { adv } else { good })
                .collect(),
            ..Settings::default()
        }
    }

    /// Checks every value — the environment's arguments, the learner's settings, the run's
    /// own keys, and that the run fits in memory — and returns the environment and learner
    /// settings it describes. The error names the key and its valid range.
    pub fn validate(&self) -> Result<(EnvConfig, Settings), ConfigError> {
        if let Some(name) = &self.environment {
            return Err(ConfigError::new(
                "environment",
                format!("this run trains on {name}, an environment of your own: resume it from Python with `pcmarl.Trainer.resume(dir, env)`"),
            ));
        }
        let env_config = self.env_config()?;
        let env = mpe::Env::new(env_config.clone())
            .map_err(|e| ConfigError::new("scenario_args", e.to_string()))?;
        let settings = self.validate_for(&EnvShape::of(&env))?;
        Ok((env_config, settings))
    }

    /// Checks a run on an own environment (`environment` set) of this shape, whose teams
    /// `adversary_prefix` splits ([`TrainConfig::adversary_of`]): the particle environment's
    /// keys must be left unset.
    pub fn validate_external(&self, shape: &EnvShape) -> Result<Settings, ConfigError> {
        let defaults = TrainConfig::default();
        let set: [(&str, bool); 4] = [
            ("scenario", self.scenario != defaults.scenario),
            ("flavour", self.flavour != defaults.flavour),
            ("agents", self.agents.is_some()),
            ("scenario_args", !self.scenario_args.is_empty()),
        ];
        if let Some((key, _)) = set.iter().find(|(_, s)| *s) {
            return Err(ConfigError::new(
                key,
                "describes a particle environment; a Trainer trains on the environment it is given: remove it",
            ));
        }
        if self.environment.is_none() {
            return Err(ConfigError::new(
                "environment",
                "must name the environment (module.Class)",
            ));
        }
        if self.eval_every != 0 {
            return Err(ConfigError::new(
                "eval_every",
                "periodic evaluation plays the particle environments only; evaluate your own environment's policy with `trainer.policy` (`pcmarl.load_policy`)",
            ));
        }
        if self.value_every != 0 {
            return Err(ConfigError::new(
                "value_every",
                "value measurements play the particle environments only (they step copies of the environment past the episode's end)",
            ));
        }
        self.validate_for(shape)
    }

    /// Whether each agent of an own environment is in the adversary team: its name starts
    /// with `adversary_prefix` (an empty prefix puts no agent there).
    pub fn adversary_of(&self, names: &[String]) -> Vec<bool> {
        names
            .iter()
            .map(|n| !self.adversary_prefix.is_empty() && n.starts_with(&self.adversary_prefix))
            .collect()
    }

    /// The checks of [`TrainConfig::validate`] against an environment of this shape.
    fn validate_for(&self, shape: &EnvShape) -> Result<Settings, ConfigError> {
        let adversary = &shape.adversary;
        let settings = self.settings(adversary);
        settings.validate(adversary.len()).map_err(|e| match e {
            learners::Error::Invalid { field, message } => {
                match (key_of_learner_field(&field), self.named_critics()) {
                    // U came from a name such as `maddpg-99999pc`, not from `critics`.
                    ("critics", Some((key, name))) => ConfigError::new(
                        key,
                        format!(
                            "{name:?} asks for {} critics; valid: 1 to 64 (`maddpg-1pc` … `maddpg-64pc`)",
                            message.split(' ').next().unwrap_or_default()
                        ),
                    ),
                    (key, _) => ConfigError::new(key, message),
                }
            }
            other => ConfigError::new("algorithm", other.to_string()),
        })?;
        for (key, v) in [
            ("episodes", self.episodes),
            ("checkpoint_every", self.checkpoint_every),
            ("diagnostics_every", self.diagnostics_every),
            ("eval_episodes", self.eval_episodes),
            ("value_states", self.value_states),
            ("value_horizon", self.value_horizon),
        ] {
            if v == 0 {
                return Err(ConfigError::new(key, "0 is out of range; valid: 1 or more"));
            }
        }
        if let Some(threads) = self.legacy_threads.filter(|&t| t > MAX_THREADS) {
            return Err(ConfigError::new(
                "threads",
                format!("{threads} is out of range; valid: 0 (every core) to {MAX_THREADS}"),
            ));
        }
        memory::check(&settings, &shape.obs_dims, &shape.action_dims)
            .map_err(|m| ConfigError::new("", m.to_string()))?;
        Ok(settings)
    }

    /// The memory a run of this config is estimated to need, in bytes ([`memory::estimate`]).
    pub fn memory_need(&self) -> Result<u128, ConfigError> {
        let env = mpe::Env::new(self.env_config()?)
            .map_err(|e| ConfigError::new("scenario_args", e.to_string()))?;
        let adversary: Vec<bool> = (0..env.num_agents()).map(|i| env.is_adversary(i)).collect();
        let action_dims: Vec<usize> = (0..env.num_agents()).map(|i| env.action_dim(i)).collect();
        let (replay, networks) =
            memory::estimate(&self.settings(&adversary), env.obs_dims(), &action_dims);
        Ok(replay + networks)
    }

    /// The key and name of an algorithm that fixes U itself (`maddpg-3pc`), if one does.
    fn named_critics(&self) -> Option<(&'static str, String)> {
        [
            ("algorithm", Some(self.algorithm)),
            ("adversaries", self.adversaries),
            ("good", self.good),
        ]
        .into_iter()
        .find_map(|(key, choice)| match choice {
            Some(AlgorithmChoice::Named(a)) if a.to_string().contains("pc") => {
                Some((key, a.to_string()))
            }
            _ => None,
        })
    }

    /// Sets the keys of `table` to its values (a whole `scenario_args` table replaces the
    /// config's).
    pub fn merge(&mut self, table: toml::Table) -> Result<(), ConfigError> {
        let mut mine = toml::Table::try_from(&*self).expect("a TrainConfig always serialises");
        let first = table.keys().next().cloned().unwrap_or_default();
        // The legacy `threads` is read but never written: kept unless the table sets it.
        let legacy_threads = (!table.contains_key("threads")).then_some(self.legacy_threads);
        mine.extend(table);
        *self = toml::Value::Table(mine)
            .try_into()
            .map_err(|e: toml::de::Error| ConfigError::new(&first, e.message()))?;
        if let Some(threads) = legacy_threads {
            self.legacy_threads = threads;
        }
        Ok(())
    }

    /// Applies a `KEY=VALUE` override with a TOML value (bare words are taken as strings).
    pub fn set(&mut self, key: &str, value: &str) -> Result<(), ConfigError> {
        let parsed: toml::Value = toml::from_str::<toml::Table>(&format!("v = {value}"))
            .ok()
            .and_then(|mut t| t.remove("v"))
            .unwrap_or_else(|| toml::Value::String(value.to_string()));
        if let Some(arg) = key.strip_prefix("scenario_args.") {
            self.scenario_args.insert(arg.to_string(), parsed);
            return Ok(());
        }
        self.merge(toml::Table::from_iter([(key.to_string(), parsed)]))
    }

    /// This config with an unset `noise_geometry` written out, when every team that smooths
    /// its target actions has the same default geometry: what a run records, so that its
    /// config says what it ran even if a default changes later.
    pub fn resolved(&self) -> TrainConfig {
        let mut c = self.clone();
        if c.noise_geometry.is_none() {
            let (adv, good) = self.team_algorithms();
            let own: Vec<NoiseGeometry> = [adv, good]
                .into_iter()
                .filter_map(|a| self.algorithm_defaults(a).smoothing)
                .map(|s| s.geometry)
                .collect();
            if own.windows(2).all(|w| w[0] == w[1]) {
                c.noise_geometry = own.first().copied();
            }
        }
        c
    }

    /// This config with the keys that do not change a run's results at their defaults:
    /// a legacy `threads` and the monitoring keys (`tensorboard`, `diagnostics`, `diagnostics_every`,
    /// `eval_every`, `eval_episodes`, `value_every`, `value_states`, `value_horizon`). What a checkpoint records, so that its bytes do not
    /// depend on them.
    pub fn results_only(&self) -> TrainConfig {
        let d = TrainConfig::default();
        TrainConfig {
            legacy_threads: d.legacy_threads,
            tensorboard: d.tensorboard,
            diagnostics: d.diagnostics,
            diagnostics_every: d.diagnostics_every,
            eval_every: d.eval_every,
            eval_episodes: d.eval_episodes,
            value_every: d.value_every,
            value_states: d.value_states,
            value_horizon: d.value_horizon,
            ..self.clone()
        }
    }

    /// Whether two configs describe the same run: equal in every key that changes results
    /// (all but those [`TrainConfig::results_only`] resets), once
    /// [resolved](TrainConfig::resolved).
    pub fn same_run(&self, other: &TrainConfig) -> bool {
        self.resolved().results_only() == other.resolved().results_only()
    }

    /// The keys whose values differ between this config (called `this`) and `other`, as
    /// ``"`key` is A in this, B in other"`` phrases (those that do not change results left
    /// out: see [`TrainConfig::same_run`]).
    pub fn differences(&self, other: &TrainConfig, this: &str, other_name: &str) -> Vec<String> {
        let (ta, tb) = (
            toml::Table::try_from(self.resolved().results_only()).unwrap_or_default(),
            toml::Table::try_from(other.resolved().results_only()).unwrap_or_default(),
        );
        let mut keys: Vec<&String> = ta.keys().chain(tb.keys()).collect();
        keys.sort();
        keys.dedup();
        keys.into_iter()
            .filter(|k| ta.get(*k) != tb.get(*k))
            .map(|k| {
                let show =
                    |t: &toml::Table| t.get(k).map_or("(unset)".to_string(), |v| v.to_string());
                format!(
                    "`{k}` is {} in {this}, {} {other_name}",
                    show(&ta),
                    show(&tb)
                )
            })
            .collect()
    }
}

/// The line of a parse error and, for a value that a key's type refused, that key.
fn location(text: &str, e: &toml::de::Error) -> (String, Option<String>) {
    let Some(span) = e.span() else {
        return ("in the config".to_string(), None);
    };
    let start = span.start.min(text.len());
    let line = text[..start].matches('\n').count() + 1;
    let line_text = text.lines().nth(line - 1).unwrap_or_default();
    let key = line_text
        .split_once('=')
        .map(|(k, _)| k.trim().to_string())
        .filter(|k| !k.is_empty() && !k.contains(' ') && e.message().contains(" is "));
    (format!("at line {line}"), key)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_the_papers_main_setting_and_valid() {
        let c = TrainConfig::default();
        assert_eq!(c.scenario, ScenarioKind::SimpleSpread);
        assert_eq!(c.flavour, Flavour::OpenAi);
        assert_eq!(c.resolved_label(), "MADDPG-3PC");
        assert_eq!((c.lr, c.gamma, c.batch, c.tau), (0.01, 0.95, 1024, 0.01));
        assert_eq!(
            (c.episodes, c.episode_len, c.update_every),
            (60_000, 25, 100)
        );
        let (_, s) = c.validate().unwrap();
        assert_eq!(s.agents.len(), 3);
        assert_eq!(s.agents[0].critics, 3);
    }

    #[test]
    fn noise_geometry_defaults_per_algorithm_and_is_recorded_resolved() {
        let geometry = |c: &TrainConfig| {
            let (_, s) = c.validate().unwrap();
            s.agents
                .iter()
                .map(|a| a.smoothing.map(|s| s.geometry))
                .collect::<Vec<_>>()
        };
        let pc = TrainConfig::default();
        assert_eq!(pc.noise_geometry, None);
        assert_eq!(geometry(&pc), vec![Some(NoiseGeometry::Simplex); 3]);
        let matd3 = TrainConfig {
            algorithm: "matd3".parse().unwrap(),
            ..TrainConfig::default()
        };
        assert_eq!(geometry(&matd3), vec![Some(NoiseGeometry::Elementwise); 3]);
        let literal = TrainConfig {
            noise_geometry: Some(NoiseGeometry::Elementwise),
            ..TrainConfig::default()
        };
        assert_eq!(
            geometry(&literal),
            vec![Some(NoiseGeometry::Elementwise); 3]
        );
        // A run records what it ran: the unset key written out, so `same_run` holds between the
        // planned config and the recorded one, and not against the other geometry.
        assert_eq!(pc.resolved().noise_geometry, Some(NoiseGeometry::Simplex));
        assert_eq!(
            matd3.resolved().noise_geometry,
            Some(NoiseGeometry::Elementwise)
        );
        let recorded = TrainConfig::parse(&pc.resolved().to_toml()).unwrap();
        assert!(recorded.to_toml().contains("noise_geometry = \"simplex\""));
        assert!(recorded.same_run(&pc));
        assert!(!literal.same_run(&pc));
        assert_eq!(
            literal.differences(&pc, "a", "b"),
            vec!["`noise_geometry` is \"elementwise\" in a, \"simplex\" b".to_string()]
        );
        // Teams whose defaults differ leave it unset; a team that does not smooth has no say.
        let mixed = TrainConfig {
            scenario: ScenarioKind::SimpleTag,
            good: Some("matd3".parse().unwrap()),
            ..TrainConfig::default()
        };
        assert_eq!(mixed.resolved().noise_geometry, None);
        let ddpg_prey = TrainConfig {
            good: Some("ddpg".parse().unwrap()),
            ..mixed.clone()
        };
        assert_eq!(
            ddpg_prey.resolved().noise_geometry,
            Some(NoiseGeometry::Simplex)
        );
        let no_smoothing = TrainConfig {
            smoothing: false,
            ..TrainConfig::default()
        };
        assert_eq!(no_smoothing.resolved().noise_geometry, None);
    }

    #[test]
    fn toml_round_trips_with_text_for_typed_keys() {
        let c = TrainConfig {
            good: Some("ddpg".parse().unwrap()),
            target_init: TargetInit::Copy,
            ..TrainConfig::default()
        };
        let text = c.to_toml();
        assert!(text.contains("flavour = \"openai\""), "{text}");
        assert!(text.contains("algorithm = \"maddpg-pc\""), "{text}");
        assert!(text.contains("good = \"ddpg\""), "{text}");
        assert!(text.contains("target_init = \"copy\""), "{text}");
        assert_eq!(TrainConfig::parse(&text).unwrap(), c);
    }

    #[test]
    fn errors_name_the_key_as_written() {
        let cases: Vec<(&str, &str, &str)> = vec![
            ("batch", "1024", "buffer"),
            ("critics", "0", "critics"),
            ("phi", "1.5", "phi"),
            ("sigma", "-1.0", "sigma"),
            ("noise_clip", "-0.5", "noise_clip"),
            ("lr", "0.0", "lr"),
            ("gamma", "2.0", "gamma"),
            ("hidden", "[]", "hidden"),
            ("episodes", "0", "episodes"),
            ("checkpoint_every", "0", "checkpoint_every"),
            ("diagnostics_every", "0", "diagnostics_every"),
            ("eval_episodes", "0", "eval_episodes"),
            ("value_states", "0", "value_states"),
            ("value_horizon", "0", "value_horizon"),
            ("scenario_args.N", "0", "scenario_args"),
            ("scenario_args.bogus", "1", "scenario_args.bogus"),
            ("agents", "0", "agents"),
        ];
        for (key, value, expect) in cases {
            let mut c = TrainConfig::default();
            if key == "batch" {
                c.buffer = 20_000;
            }
            c.set(key, value).unwrap();
            let e = c.validate().unwrap_err();
            let named = if expect == "buffer" { "batch" } else { expect };
            assert_eq!(e.key, named, "{key}={value}: {e}");
            if expect == "buffer" {
                assert!(e.message.contains("buffer"), "{e}");
                assert!(!e.message.contains("batch_size"), "{e}");
            }
        }
    }

    #[test]
    fn options_that_end_or_stage_episodes_are_refused() {
        for key in [
            "scenario_args.terminate_on_success",
            "scenario_args.curriculum",
        ] {
            let mut c = TrainConfig::default();
            c.set("flavour", "\"mpe2\"").unwrap();
            c.set(key, "true").unwrap();
            let e = c.validate().unwrap_err();
            assert_eq!(e.key, key, "{e}");
            assert!(e.message.starts_with("must be false"), "{e}");
        }
    }

    #[test]
    fn bad_typed_values_are_refused_while_parsing() {
        for (key, value) in [
            ("flavour", "\"gym\""),
            ("scenario", "\"simple_maze\""),
            ("algorithm", "\"sac\""),
            ("target_init", "\"zeros\""),
            ("batch", "-3"),
            ("nonsense", "1"),
        ] {
            let mut c = TrainConfig::default();
            let e = c.set(key, value).unwrap_err();
            assert_eq!(e.key, key, "{e}");
        }
        let e = TrainConfig::parse("lr = 0.01\nflavour = \"gym\"\n").unwrap_err();
        assert!(e.to_string().starts_with("at line 2: "), "{e}");
        assert!(e.to_string().contains("mpe2, openai"), "{e}");
        let e = TrainConfig::parse("algorithm = \"sac\"\n").unwrap_err();
        assert!(
            e.to_string()
                .starts_with("at line 1: `algorithm` = \"sac\" is not an algorithm"),
            "{e}"
        );
    }

    #[test]
    fn labels_follow_the_algorithm() {
        let mut c = TrainConfig {
            smoothing: false,
            ..TrainConfig::default()
        };
        assert_eq!(c.resolved_label(), "MADDPG-3PC wo/ps");
        c.algorithm = "maddpg".parse().unwrap();
        assert_eq!(c.resolved_label(), "MADDPG");
        c.algorithm = "maddpg-4pc".parse().unwrap();
        assert_eq!(c.resolved_label(), "MADDPG-4PC");
        c.label = "mine".into();
        assert_eq!(c.resolved_label(), "mine");
    }

    #[test]
    fn differences_list_changed_keys() {
        let a = TrainConfig::default();
        let mut b = a.clone();
        b.seed = 2;
        b.episodes = 100;
        let d = a.differences(&b, "the checkpoint", "here");
        assert_eq!(d.len(), 2, "{d:?}");
        assert_eq!(d[0], "`episodes` is 60000 in the checkpoint, 100 here");
        assert!(a.differences(&a, "a", "b").is_empty());
    }

    #[test]
    fn exploration_noise_is_written_only_away_from_its_default() {
        let a = TrainConfig::default();
        assert_eq!(a.exploration_noise, 0.1);
        assert!(!a.to_toml().contains("exploration_noise"));
        assert_eq!(a.validate().unwrap().1.exploration_noise, 0.1);
        let mut b = a.clone();
        b.set("exploration_noise", "0.3").unwrap();
        assert!(
            b.to_toml().contains("exploration_noise = 0.3"),
            "{}",
            b.to_toml()
        );
        assert_eq!(TrainConfig::parse(&b.to_toml()).unwrap(), b);
        assert_eq!(b.validate().unwrap().1.exploration_noise, 0.3);
        assert!(!a.same_run(&b));
        assert_eq!(
            a.differences(&b, "a", "b"),
            vec!["`exploration_noise` is (unset) in a, 0.3 b".to_string()]
        );
        for bad in ["-0.1", "nan", "inf"] {
            let mut c = TrainConfig::default();
            c.set("exploration_noise", bad).unwrap();
            let e = c.validate().unwrap_err();
            assert_eq!(e.key, "exploration_noise", "{bad}: {e}");
        }
    }

    /// Seeds reach `u64::MAX`: beyond `i64::MAX` (where TOML's integers stop) a config
    /// records them as text, and reads both forms back; `set` and `merge` take them.
    #[test]
    fn seeds_beyond_toml_integers_round_trip() {
        let mut c = TrainConfig::default();
        c.set("seed", "18446744073709551615").unwrap();
        assert_eq!(c.seed, u64::MAX);
        assert!(c.to_toml().contains("seed = \"18446744073709551615\""));
        assert_eq!(TrainConfig::parse(&c.to_toml()).unwrap(), c);
        assert_eq!(
            TrainConfig::parse("seed = 18446744073709551615")
                .unwrap()
                .seed,
            u64::MAX
        );
        c.set("batch", "64").unwrap();
        assert_eq!((c.seed, c.batch), (u64::MAX, 64));
        c.set("seed", "7").unwrap();
        assert!(c.to_toml().contains("seed = 7\n"));
        for bad in ["-1", "\"x\"", "1.5"] {
            assert!(
                TrainConfig::parse(&format!("seed = {bad}")).is_err(),
                "{bad}"
            );
        }
    }

    #[test]
    fn monitoring_keys_are_not_part_of_the_run() {
        let a = TrainConfig::default();
        let mut b = a.clone();
        for (key, value) in [
            ("tensorboard", "true"),
            ("diagnostics", "true"),
            ("diagnostics_every", "7"),
            ("eval_every", "50"),
            ("eval_episodes", "3"),
            ("value_every", "100"),
            ("value_states", "4"),
            ("value_horizon", "60"),
        ] {
            b.set(key, value).unwrap();
        }
        assert!(b.tensorboard && b.eval_every == 50);
        assert!(a.same_run(&b));
        assert!(a.differences(&b, "a", "b").is_empty());
        assert_eq!(b.results_only(), a);
        assert_eq!(TrainConfig::parse(&b.to_toml()).unwrap(), b);
    }

    /// `threads`, a config key before it became a run option: configs that set it still
    /// read (the run uses it when given no thread count), keep it through other keys' changes,
    /// never write it, and do not count it as part of the run.
    #[test]
    fn legacy_threads_are_read_but_not_written() {
        let mut c = TrainConfig::parse("threads = 2\nbatch = 64\n").unwrap();
        assert_eq!(c.legacy_threads, Some(2));
        c.set("seed", "5").unwrap();
        assert_eq!((c.legacy_threads, c.seed), (Some(2), 5));
        assert!(!c.to_toml().contains("threads"));
        assert!(c.same_run(&TrainConfig::parse(&c.to_toml()).unwrap()));
        let e = TrainConfig::parse("threads = 2000")
            .unwrap()
            .validate()
            .unwrap_err();
        assert_eq!(e.key, "threads", "{e}");
    }
}
