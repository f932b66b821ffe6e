//! The parallel multi-agent API (in the spirit of PettingZoo's `parallel_env`) and its flat,
//! allocation-free counterpart for learners.

use std::collections::HashMap;

use crate::rng::Rng;
use crate::scenarios::{
    self, Benchmark, Goals, Indicators, Layout, Params, Scenario, ScenarioKind, Sensing,
};
use crate::world::World;
use crate::{Error, Flavour, Space};

/// mpe2 1.2's partial-observability arguments (see [`Sensing`]).
const SENSING_KEYS: [&str; 4] = [
    "num_agent_neighbors",
    "num_landmark_neighbors",
    "radius",
    "knn_mode",
];

/// `None`, as mpe2's default of an optional argument.
fn is_none(value: &str) -> bool {
    matches!(value.trim(), "None" | "none" | "null")
}

/// `true`/`True`/`1` or `false`/`False`/`0`.
fn parse_bool(value: &str) -> Option<bool> {
    match value.trim() {
        "true" | "True" | "1" => Some(true),
        "false" | "False" | "0" => Some(false),
        _ => None,
    }
}

/// Everything that defines an environment: scenario, flavour, entity counts and episode rules.
#[derive(Clone, Debug, PartialEq)]
pub struct EnvConfig {
    /// Which scenario.
    pub scenario: ScenarioKind,
    /// Which implementation to reproduce.
    pub flavour: Flavour,
    /// Entity counts and `local_ratio`.
    pub params: Params,
    /// Episode length in steps after which every truncation is true; `None`: never (the original's
    /// behaviour, and the openai flavour's default). mpe2's default is 25.
    pub max_cycles: Option<usize>,
    /// mpe2: `Box(0, 1)` action vectors if true, `Discrete` indices if false (mpe2's default).
    /// The openai flavour always takes action vectors, as the original does.
    pub continuous_actions: bool,
}

impl EnvConfig {
    /// The scenario's defaults in the given flavour.
    pub fn new(scenario: ScenarioKind, flavour: Flavour) -> Self {
        let count = |k: &str| {
            scenario
                .count_args()
                .iter()
                .find(|(n, _)| *n == k)
                .map(|(_, v)| *v)
                .unwrap_or(0)
        };
        EnvConfig {
            scenario,
            flavour,
            params: Params {
                n: count("N"),
                num_good: count("num_good"),
                num_adversaries: count("num_adversaries"),
                num_obstacles: count("num_obstacles"),
                num_food: count("num_food"),
                num_forests: count("num_forests"),
                num_collectors: count("num_collectors"),
                num_deposits: count("num_deposits"),
                num_treasures: count("num_treasures"),
                local_ratio: 0.5,
                terminate_on_success: false,
                curriculum: false,
                sensing: Sensing::default(),
            },
            max_cycles: match flavour {
                Flavour::Mpe2 => Some(25),
                Flavour::OpenAi => None,
            },
            continuous_actions: flavour == Flavour::OpenAi,
        }
    }

    /// The argument names this scenario takes in this flavour.
    pub fn valid_keys(&self) -> Vec<&'static str> {
        let mut keys: Vec<&'static str> =
            self.scenario.count_args().iter().map(|(k, _)| *k).collect();
        if self.flavour == Flavour::Mpe2 && self.scenario.has_local_ratio() {
            keys.push("local_ratio");
        }
        if self.flavour == Flavour::Mpe2 && self.scenario.has_terminate_on_success() {
            keys.push("terminate_on_success");
        }
        if self.flavour == Flavour::Mpe2
            && matches!(
                self.scenario,
                ScenarioKind::SimpleSpread | ScenarioKind::SimpleTag
            )
        {
            keys.push("curriculum");
        }
        if self.flavour == Flavour::Mpe2 && self.scenario.has_sensing() {
            keys.extend(SENSING_KEYS);
        }
        if self.flavour == Flavour::Mpe2 && !self.scenario.has_openai() {
            // mpe2's argument, at its default only: in Rust the data is `Env::benchmark_data`.
            keys.push("benchmark_data");
        }
        keys.push("max_cycles");
        if self.flavour == Flavour::Mpe2 {
            keys.push("continuous_actions");
        }
        keys
    }

    /// Sets one constructor argument from text, as mpe2's keyword arguments (`N`, `num_good`, …).
    pub fn set(&mut self, key: &str, value: &str) -> Result<(), Error> {
        if !self.valid_keys().contains(&key) {
            return Err(Error::UnknownArgument {
                scenario: self.scenario.name().to_string(),
                flavour: self.flavour.name().to_string(),
                key: key.to_string(),
                valid: self.valid_keys().join(", "),
            });
        }
        let bad = |message: String| Error::BadArgument {
            key: key.to_string(),
            message,
        };
        let count = || {
            value
                .trim()
                .parse::<usize>()
                .map_err(|_| bad(format!("`{value}` is not a non-negative integer")))
        };
        match key {
            "N" => self.params.n = count()?,
            "num_good" => self.params.num_good = count()?,
            "num_adversaries" => self.params.num_adversaries = count()?,
            "num_obstacles" => self.params.num_obstacles = count()?,
            "num_food" => self.params.num_food = count()?,
            "num_forests" => self.params.num_forests = count()?,
            "num_collectors" => self.params.num_collectors = count()?,
            "num_deposits" => self.params.num_deposits = count()?,
            "num_treasures" => self.params.num_treasures = count()?,
            "local_ratio" => {
                self.params.local_ratio = value
                    .trim()
                    .parse::<f64>()
                    .map_err(|_| bad(format!("`{value}` is not a number; use a value in [0, 1]")))?
            }
            "max_cycles" => {
                let v = value.trim();
                self.max_cycles =
                    if self.flavour == Flavour::OpenAi && v.eq_ignore_ascii_case("none") {
                        None
                    } else {
                        Some(count()?)
                    }
            }
            "continuous_actions" | "terminate_on_success" | "curriculum" => {
                let flag = parse_bool(value)
                    .ok_or_else(|| bad(format!("`{}` is not true or false", value.trim())))?;
                match key {
                    "continuous_actions" => self.continuous_actions = flag,
                    "terminate_on_success" => self.params.terminate_on_success = flag,
                    _ => self.params.curriculum = flag,
                }
            }
            "num_agent_neighbors" | "num_landmark_neighbors" => {
                let cap = if is_none(value) {
                    None
                } else {
                    match value.trim().parse::<usize>() {
                        Ok(k) if k > 0 => Some(k),
                        _ => {
                            return Err(bad(format!(
                                "`{}` is not a positive integer or None",
                                value.trim()
                            )))
                        }
                    }
                };
                match key {
                    "num_agent_neighbors" => self.params.sensing.agent_neighbors = cap,
                    _ => self.params.sensing.landmark_neighbors = cap,
                }
            }
            "radius" => {
                self.params.sensing.radius = if is_none(value) {
                    None
                } else {
                    match value.trim().parse::<f64>() {
                        Ok(r) if r.is_finite() && r > 0.0 => Some(r),
                        _ => {
                            return Err(bad(format!(
                                "`{}` is not a positive finite number or None",
                                value.trim()
                            )))
                        }
                    }
                }
            }
            "knn_mode" => {
                self.params.sensing.layout = match value.trim() {
                    "compact" => Layout::Compact,
                    "masked" => Layout::Masked,
                    v => return Err(bad(format!("`{v}` is not a mode; valid: compact, masked"))),
                }
            }
            "benchmark_data" => {
                if parse_bool(value) != Some(false) {
                    return Err(bad(format!(
                        "`{}` is not supported: only mpe2's default False is (the benchmark \
                         data is `Env::benchmark_data` in Rust and an option of the Python modules)",
                        value.trim()
                    )));
                }
            }
            other => unreachable!("argument {other} checked against valid_keys without a parser"),
        }
        Ok(())
    }

    /// Checks every value against its valid range.
    pub fn validate(&self) -> Result<(), Error> {
        if self.flavour == Flavour::OpenAi && !self.scenario.has_openai() {
            return Err(Error::NoOpenAiScenario(self.scenario.name().to_string()));
        }
        let p = &self.params;
        let bad = |key: &str, message: String| {
            Err(Error::BadArgument {
                key: key.to_string(),
                message,
            })
        };
        const MAX: usize = 1000;
        for (key, _) in self.scenario.count_args() {
            let v = match *key {
                "N" => p.n,
                "num_good" => p.num_good,
                "num_adversaries" => p.num_adversaries,
                "num_obstacles" => p.num_obstacles,
                "num_food" => p.num_food,
                "num_forests" => p.num_forests,
                "num_collectors" => p.num_collectors,
                "num_deposits" => p.num_deposits,
                "num_treasures" => p.num_treasures,
                other => unreachable!("count argument {other} without a field"),
            };
            let min = usize::from(!matches!(*key, "num_obstacles" | "num_forests"));
            if v < min || v > MAX {
                return bad(key, format!("{v} is out of range; valid: {min}..={MAX}"));
            }
        }
        if self.scenario == ScenarioKind::SimpleWorldComm && p.num_forests > 64 {
            return bad(
                "num_forests",
                format!("{} is out of range; valid: 0..=64", p.num_forests),
            );
        }
        if self.scenario == ScenarioKind::CollectTreasure && p.num_deposits > 6 {
            return bad(
                "num_deposits",
                format!(
                    "{} is out of range; valid: 1..=6 (one colour per treasure type in mpe2's palette)",
                    p.num_deposits
                ),
            );
        }
        // A compact layout has as many slots as its cap: the cap sizes every observation.
        for (key, cap) in [
            ("num_agent_neighbors", p.sensing.agent_neighbors),
            ("num_landmark_neighbors", p.sensing.landmark_neighbors),
        ] {
            if let Some(k) = cap.filter(|&k| k == 0 || k > MAX) {
                return bad(
                    key,
                    format!("{k} is out of range; valid: 1..={MAX} or None"),
                );
            }
        }
        if !(0.0..=1.0).contains(&p.local_ratio) {
            return bad(
                "local_ratio",
                format!("{} is out of range; valid: [0, 1]", p.local_ratio),
            );
        }
        if self.max_cycles == Some(0) {
            return bad(
                "max_cycles",
                "0 is out of range; valid: 1 or more".to_string(),
            );
        }
        if self.flavour == Flavour::OpenAi && !self.continuous_actions {
            return bad(
                "continuous_actions",
                "the openai flavour always takes action vectors (the original's soft one-hot input)"
                    .to_string(),
            );
        }
        Ok(())
    }
}

/// One agent's action in the structured API.
#[derive(Clone, Debug, PartialEq)]
pub enum Action {
    /// An index into a `Discrete(n)` space.
    Discrete(usize),
    /// A vector for a `Box` space.
    Continuous(Vec<f32>),
}

/// What one structured `step` returns, every list in agent order.
#[derive(Clone, Debug, PartialEq)]
pub struct StepResult {
    /// Observations after the step (float32, as the API returns them).
    pub observations: Vec<Vec<f32>>,
    /// Rewards (float64).
    pub rewards: Vec<f64>,
    /// Terminations: true for everybody when the scenario's success condition holds
    /// (simple_formation, simple_line, simple_spread and simple_tag with
    /// `terminate_on_success`; never otherwise).
    pub terminations: Vec<bool>,
    /// Truncations: true for everybody once `max_cycles` steps have run.
    pub truncations: Vec<bool>,
    /// Task indicators of the state after the step (shared by all agents).
    pub infos: Indicators,
}

/// Episode flags after a flat step (they hold for every agent).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct StepStatus {
    /// The scenario's terminal condition held.
    pub terminated: bool,
    /// `max_cycles` steps have run.
    pub truncated: bool,
}

impl StepStatus {
    /// Whether the episode has ended and `reset` must come next.
    pub fn done(&self) -> bool {
        self.terminated || self.truncated
    }
}

/// The full dynamic state of an environment: enough to restore it exactly.
#[derive(Clone, Debug, PartialEq)]
pub struct WorldState {
    /// Positions of every entity (agents, then landmarks).
    pub pos: Vec<[f64; 2]>,
    /// Velocities of every entity.
    pub vel: Vec<[f64; 2]>,
    /// Comm state of every agent.
    pub comm: Vec<Vec<f64>>,
    /// Hidden goals drawn at reset.
    pub goals: Goals,
    /// Steps taken in the current episode.
    pub steps: usize,
    /// Whether the episode has ended.
    pub ended: bool,
    /// The random generator (it continues into the next unseeded reset).
    pub rng: Rng,
}

/// A Multi-agent Particle Environment instance.
#[derive(Clone, Debug)]
pub struct Env {
    config: EnvConfig,
    scenario: Box<dyn Scenario>,
    world: World,
    rng: Rng,
    names: Vec<String>,
    obs_dims: Vec<usize>,
    obs_offsets: Vec<usize>,
    action_spaces: Vec<Space>,
    action_offsets: Vec<usize>,
    steps: usize,
    ended: bool,
    obs64: Vec<f64>,
    rewards: Vec<f64>,
}

fn entropy_seed() -> u64 {
    use std::hash::{BuildHasher, Hasher};
    let mut h = std::collections::hash_map::RandomState::new().build_hasher();
    h.write_u64(
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos() as u64)
            .unwrap_or(0),
    );
    h.finish()
}

impl Env {
    /// Builds an environment from a validated config. Like mpe2's constructor, it is reset once
    /// from an unpredictable seed; call `reset(Some(seed))` for a reproducible episode.
    pub fn new(config: EnvConfig) -> Result<Self, Error> {
        config.validate()?;
        let scenario = scenarios::build(config.scenario, config.flavour, &config.params);
        let world = scenario.make_world();
        let n = world.n_agents;
        let names = world.entities[..n].iter().map(|e| e.name.clone()).collect();
        let obs_dims: Vec<usize> = (0..n).map(|i| scenario.obs_dim(&world, i)).collect();
        let action_spaces: Vec<Space> = world.entities[..n]
            .iter()
            .map(|e| {
                let m = if e.movable { 5 } else { 0 };
                let k = if e.silent { 0 } else { world.dim_c };
                if config.continuous_actions {
                    Space::Box {
                        low: 0.0,
                        high: 1.0,
                        dim: m + k,
                    }
                } else {
                    Space::Discrete(m.max(1) * k.max(1))
                }
            })
            .collect();
        let offsets = |dims: &mut dyn Iterator<Item = usize>| {
            let mut acc = 0;
            let mut v: Vec<usize> = dims
                .map(|d| {
                    let o = acc;
                    acc += d;
                    o
                })
                .collect();
            v.push(acc);
            v
        };
        let obs_offsets = offsets(&mut obs_dims.iter().copied());
        let action_offsets = offsets(&mut action_spaces.iter().map(Space::flat_dim));
        let mut env = Env {
            obs64: vec![0.0; obs_offsets[n]],
            rewards: vec![0.0; n],
            config,
            scenario,
            world,
            rng: Rng::from_seed(entropy_seed()),
            names,
            obs_dims,
            obs_offsets,
            action_spaces,
            action_offsets,
            steps: 0,
            ended: false,
        };
        env.reset_world(None);
        Ok(env)
    }

    /// Builds an environment from a scenario name and mpe2-style keyword arguments given as text,
    /// e.g. `Env::from_args("simple_tag", Flavour::OpenAi, &[("num_adversaries", "4")])`.
    pub fn from_args(
        scenario: &str,
        flavour: Flavour,
        args: &[(&str, &str)],
    ) -> Result<Self, Error> {
        let mut config = EnvConfig::new(scenario.parse()?, flavour);
        for (k, v) in args {
            config.set(k, v)?;
        }
        Env::new(config)
    }

    /// The config this environment was built from.
    pub fn config(&self) -> &EnvConfig {
        &self.config
    }

    /// Number of agents.
    pub fn num_agents(&self) -> usize {
        self.names.len()
    }

    /// Agent names in API order (`possible_agents`).
    pub fn agents(&self) -> &[String] {
        &self.names
    }

    /// Whether agent `i` is on the adversary team (see [`crate::world::Entity::adversary`]).
    pub fn is_adversary(&self, i: usize) -> bool {
        self.world.entities[i].adversary
    }

    /// Observation length of agent `i`.
    pub fn obs_dim(&self, i: usize) -> usize {
        self.obs_dims[i]
    }

    /// Observation lengths of all agents.
    pub fn obs_dims(&self) -> &[usize] {
        &self.obs_dims
    }

    /// Total length of the flat observation buffer (all agents).
    pub fn total_obs_dim(&self) -> usize {
        self.obs_offsets[self.num_agents()]
    }

    /// Agent `i`'s observation space: `Box(−inf, inf, (dim,), float32)`.
    pub fn observation_space(&self, i: usize) -> Space {
        Space::Box {
            low: f32::NEG_INFINITY,
            high: f32::INFINITY,
            dim: self.obs_dims[i],
        }
    }

    /// Agent `i`'s action space.
    pub fn action_space(&self, i: usize) -> &Space {
        &self.action_spaces[i]
    }

    /// Number of f32 values agent `i`'s action takes in a flat buffer.
    pub fn action_dim(&self, i: usize) -> usize {
        self.action_spaces[i].flat_dim()
    }

    /// Total length of the flat action buffer (all agents).
    pub fn total_action_dim(&self) -> usize {
        self.action_offsets[self.num_agents()]
    }

    /// Steps taken in the current episode.
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// Memory the environment occupies, in bytes: its own size and every buffer it owns (by
    /// capacity, with the allocator's bookkeeping). A batch of environments can be sized with it
    /// before it is built; `N = 1000` in simple_spread takes far more than the default (the
    /// world keeps every pair of colliding entities).
    pub fn memory_bytes(&self) -> usize {
        use crate::world::{heap_block, heap_of};
        std::mem::size_of::<Env>()
            + heap_block(std::mem::size_of_val(&*self.scenario))
            + self.scenario.heap_bytes()
            + self.world.heap_bytes()
            + heap_of(&self.names)
            + self
                .names
                .iter()
                .map(|n| heap_block(n.capacity()))
                .sum::<usize>()
            + heap_of(&self.obs_dims)
            + heap_of(&self.obs_offsets)
            + heap_of(&self.action_spaces)
            + heap_of(&self.action_offsets)
            + heap_of(&self.obs64)
            + heap_of(&self.rewards)
    }

    /// Read access to the world (entities, positions, velocities).
    pub fn world(&self) -> &World {
        &self.world
    }

    fn reset_world(&mut self, seed: Option<u64>) {
        if let Some(s) = seed {
            self.rng = Rng::from_seed(s);
        }
        self.scenario.reset(&mut self.world, &mut self.rng);
        self.steps = 0;
        self.ended = false;
        self.observe_all();
    }

    fn observe_all(&mut self) {
        for i in 0..self.num_agents() {
            let (a, b) = (self.obs_offsets[i], self.obs_offsets[i + 1]);
            self.scenario.observe(&self.world, i, &mut self.obs64[a..b]);
        }
    }

    fn check_buffer(what: &'static str, expected: usize, got: usize) -> Result<(), Error> {
        if expected == got {
            Ok(())
        } else {
            Err(Error::WrongBufferLength {
                what,
                expected,
                got,
            })
        }
    }

    fn write_obs(&self, obs: &mut [f32]) {
        for (o, &x) in obs.iter_mut().zip(&self.obs64) {
            *o = x as f32;
        }
    }

    /// Starts a new episode: with `Some(seed)` from a fresh generator (the same world as mpe2's
    /// `reset(seed=seed)`), with `None` continuing the current random stream. Writes every agent's
    /// observation into `obs` (agents concatenated in order).
    pub fn reset_flat(&mut self, seed: Option<u64>, obs: &mut [f32]) -> Result<(), Error> {
        Self::check_buffer("observation", self.total_obs_dim(), obs.len())?;
        self.reset_world(seed);
        self.write_obs(obs);
        Ok(())
    }

    /// Starts a new episode (see [`Env::reset_flat`]) and returns each agent's observation.
    pub fn reset(&mut self, seed: Option<u64>) -> Vec<Vec<f32>> {
        self.reset_world(seed);
        self.observations()
    }

    /// Each agent's current observation as float32.
    pub fn observations(&self) -> Vec<Vec<f32>> {
        (0..self.num_agents())
            .map(|i| {
                self.obs64[self.obs_offsets[i]..self.obs_offsets[i + 1]]
                    .iter()
                    .map(|&x| x as f32)
                    .collect()
            })
            .collect()
    }

    /// The current observations in float64, all agents concatenated (the original code returns
    /// float64; mpe2 casts these values to float32).
    pub fn observations_f64(&self) -> &[f64] {
        &self.obs64
    }

    /// PettingZoo's `state()`: all agents' float32 observations concatenated.
    pub fn state(&self) -> Vec<f32> {
        self.obs64.iter().map(|&x| x as f32).collect()
    }

    /// The rewards of the last step.
    pub fn rewards(&self) -> &[f64] {
        &self.rewards
    }

    /// Task indicators of the current state.
    pub fn indicators(&self) -> Indicators {
        self.scenario.indicators(&self.world)
    }

    /// Agent `i`'s benchmark data on the current state: what mpe2's `benchmark_data=True` puts
    /// into `infos[agent]["benchmark_data"]` after every step (mpe2's definitions in either
    /// flavour; [`Benchmark::Empty`] where the scenario has none).
    pub fn benchmark_data(&self, i: usize) -> Benchmark {
        self.scenario.benchmark_data(&self.world, i)
    }

    /// The curriculum stage (mpe2's `curriculum_stage`) of a scenario that has one
    /// (simple_spread: 0, where it starts, or 1; simple_tag: 0, 1 or 2); `None` for the others.
    pub fn curriculum_stage(&self) -> Option<usize> {
        (self.scenario.curriculum_stages() > 0).then(|| self.scenario.curriculum_stage())
    }

    /// Sets the curriculum stage, clamped to the valid stages as mpe2's `set_curriculum_stage`
    /// clamps it (`advance_curriculum` is `set_curriculum_stage(stage + 1)`). It holds until set
    /// again, across resets, and matters only with `curriculum=true`: simple_spread's rewards
    /// follow it from the next step, simple_tag's prey speed from the next reset.
    pub fn set_curriculum_stage(&mut self, stage: i64) -> Result<(), Error> {
        let stages = self.scenario.curriculum_stages();
        if stages == 0 {
            return Err(Error::NoCurriculum {
                scenario: self.config.scenario.name().to_string(),
            });
        }
        let last = stages as i64 - 1;
        self.scenario
            .set_curriculum_stage(stage.clamp(0, last) as usize);
        Ok(())
    }

    fn check_running(&self) -> Result<(), Error> {
        if !self.ended {
            return Ok(());
        }
        let truncated = self.config.max_cycles.is_none_or(|m| self.steps >= m);
        if self.config.params.terminate_on_success && !truncated {
            return Err(Error::Terminated { steps: self.steps });
        }
        Err(Error::NeedsReset {
            steps: self.steps,
            max_cycles: self.config.max_cycles.unwrap_or(self.steps),
        })
    }

    fn space_mismatch(&self, i: usize, got: &'static str) -> Error {
        let expected = match self.action_spaces[i] {
            Space::Box { .. } => "continuous",
            Space::Discrete(_) => "discrete",
        };
        Error::WrongActionKind {
            agent: self.names[i].clone(),
            expected,
            got,
            space: self.action_spaces[i].to_string(),
        }
    }

    /// Checks agent `i`'s action vector (length, finiteness) without changing anything.
    fn check_vector(&self, i: usize, a: &[f32]) -> Result<(), Error> {
        let Space::Box { dim, .. } = self.action_spaces[i] else {
            return Err(self.space_mismatch(i, "continuous"));
        };
        if a.len() != dim {
            return Err(Error::WrongActionLength {
                agent: self.names[i].clone(),
                expected: dim,
                got: a.len(),
                space: self.action_spaces[i].to_string(),
            });
        }
        if let Some(k) = a.iter().position(|x| !x.is_finite()) {
            return Err(Error::NonFiniteAction {
                agent: self.names[i].clone(),
                index: k,
                value: a[k],
            });
        }
        Ok(())
    }

    fn check_index(&self, i: usize, index: usize) -> Result<(), Error> {
        let Space::Discrete(n) = self.action_spaces[i] else {
            return Err(self.space_mismatch(i, "discrete"));
        };
        if index >= n {
            return Err(Error::ActionOutOfRange {
                agent: self.names[i].clone(),
                index,
                n,
            });
        }
        Ok(())
    }

    /// Decodes a checked action vector (docs/environment.md, section 2.1; the openai flavour does
    /// not clip).
    #[inline]
    fn decode_vector(&mut self, i: usize, a: &[f32]) {
        let e = &self.world.entities[i];
        let clip = |x: f32| match self.config.flavour {
            Flavour::Mpe2 => x.clamp(0.0, 1.0),
            Flavour::OpenAi => x,
        };
        let mut rest = a;
        if e.movable {
            let s = e.sensitivity();
            let (a1, a2, a3, a4) = (clip(a[1]), clip(a[2]), clip(a[3]), clip(a[4]));
            let (ux, uy) = match self.config.flavour {
                Flavour::Mpe2 => (a2 - a1, a4 - a3),
                Flavour::OpenAi => (a1 - a2, a3 - a4),
            };
            self.world.action_u[i] = [(0.0 + ux as f64) * s, (0.0 + uy as f64) * s];
            rest = &a[5..];
        } else {
            self.world.action_u[i] = [0.0, 0.0];
        }
        let dc = self.world.dim_c;
        let c = &mut self.world.action_c[i * dc..(i + 1) * dc];
        if e.silent {
            c.fill(0.0);
        } else {
            for (ck, &x) in c.iter_mut().zip(rest) {
                *ck = clip(x) as f64;
            }
        }
    }

    /// Decodes a checked discrete index (docs/environment.md, section 2.2).
    #[inline]
    fn decode_index(&mut self, i: usize, index: usize) {
        let e = &self.world.entities[i];
        let (mv, word) = if e.movable {
            (index % 5, index / 5)
        } else {
            (0, index)
        };
        let s = e.sensitivity();
        let u = match mv {
            1 => [-1.0, 0.0],
            2 => [1.0, 0.0],
            3 => [0.0, -1.0],
            4 => [0.0, 1.0],
            _ => [0.0, 0.0],
        };
        self.world.action_u[i] = if e.movable {
            [u[0] * s, u[1] * s]
        } else {
            [0.0, 0.0]
        };
        let dc = self.world.dim_c;
        let silent = e.silent;
        let c = &mut self.world.action_c[i * dc..(i + 1) * dc];
        c.fill(0.0);
        if !silent {
            c[word] = 1.0;
        }
    }

    /// Runs the physics step on decoded actions, then the scenario's own step logic, rewards,
    /// counters, the episode's end and observations. As in mpe2 1.2, a success on the last cycle
    /// is a termination, not a truncation.
    fn advance(&mut self) -> StepStatus {
        self.world.step(self.config.flavour);
        self.scenario.post_step(&mut self.world);
        self.scenario.rewards(&self.world, &mut self.rewards);
        self.steps += 1;
        let terminated = self.scenario.is_terminal(&self.world);
        let truncated = !terminated && self.config.max_cycles.is_some_and(|m| self.steps >= m);
        self.ended = terminated || truncated;
        self.observe_all();
        StepStatus {
            terminated,
            truncated,
        }
    }

    /// Steps with action vectors, all agents concatenated in `actions` (each agent's `Box` length);
    /// writes observations and rewards. Allocates nothing. mpe2 clips components to [0, 1] as
    /// PettingZoo's clip wrapper does; the openai flavour reads them as given, like the original.
    /// Invalid input returns an error and changes nothing.
    pub fn step_flat(
        &mut self,
        actions: &[f32],
        obs: &mut [f32],
        rewards: &mut [f64],
    ) -> Result<StepStatus, Error> {
        self.check_running()?;
        Self::check_buffer("action", self.total_action_dim(), actions.len())?;
        Self::check_buffer("observation", self.total_obs_dim(), obs.len())?;
        Self::check_buffer("reward", self.num_agents(), rewards.len())?;
        for i in 0..self.num_agents() {
            let a = &actions[self.action_offsets[i]..self.action_offsets[i + 1]];
            self.check_vector(i, a)?;
        }
        for i in 0..self.num_agents() {
            let (lo, hi) = (self.action_offsets[i], self.action_offsets[i + 1]);
            self.decode_vector(i, &actions[lo..hi]);
        }
        let status = self.advance();
        self.write_obs(obs);
        rewards.copy_from_slice(&self.rewards);
        Ok(status)
    }

    /// Steps with one discrete index per agent (mpe2 with `continuous_actions = false`).
    /// Allocates nothing; invalid input returns an error and changes nothing.
    pub fn step_discrete(
        &mut self,
        actions: &[usize],
        obs: &mut [f32],
        rewards: &mut [f64],
    ) -> Result<StepStatus, Error> {
        self.check_running()?;
        self.check_count(actions.len())?;
        Self::check_buffer("observation", self.total_obs_dim(), obs.len())?;
        Self::check_buffer("reward", self.num_agents(), rewards.len())?;
        for (i, &a) in actions.iter().enumerate() {
            self.check_index(i, a)?;
        }
        for (i, &a) in actions.iter().enumerate() {
            self.decode_index(i, a);
        }
        let status = self.advance();
        self.write_obs(obs);
        rewards.copy_from_slice(&self.rewards);
        Ok(status)
    }

    fn check_count(&self, got: usize) -> Result<(), Error> {
        if got == self.num_agents() {
            Ok(())
        } else {
            Err(Error::WrongAgentCount {
                expected: self.num_agents(),
                got,
                agents: self.names.join(", "),
            })
        }
    }

    /// Steps with one action per agent, in agent order, and returns everything PettingZoo's
    /// parallel `step` returns. Invalid input returns an error and changes nothing.
    pub fn step(&mut self, actions: &[Action]) -> Result<StepResult, Error> {
        self.check_running()?;
        self.check_count(actions.len())?;
        for (i, a) in actions.iter().enumerate() {
            match a {
                Action::Continuous(v) => self.check_vector(i, v)?,
                Action::Discrete(k) => self.check_index(i, *k)?,
            }
        }
        for (i, a) in actions.iter().enumerate() {
            match a {
                Action::Continuous(v) => self.decode_vector(i, v),
                Action::Discrete(k) => self.decode_index(i, *k),
            }
        }
        let status = self.advance();
        let n = self.num_agents();
        Ok(StepResult {
            observations: self.observations(),
            rewards: self.rewards.clone(),
            terminations: vec![status.terminated; n],
            truncations: vec![status.truncated; n],
            infos: self.indicators(),
        })
    }

    /// Like [`Env::step`], with actions keyed by agent name (every agent exactly once).
    pub fn step_named(&mut self, actions: &HashMap<String, Action>) -> Result<StepResult, Error> {
        let unknown: Vec<&str> = actions
            .keys()
            .filter(|k| !self.names.contains(k))
            .map(String::as_str)
            .collect();
        let missing: Vec<&str> = self
            .names
            .iter()
            .filter(|n| !actions.contains_key(*n))
            .map(String::as_str)
            .collect();
        if !unknown.is_empty() || !missing.is_empty() {
            return Err(Error::AgentNames(format!(
                "actions must name every agent exactly once (agents: {}); unknown: [{}], missing: [{}]",
                self.names.join(", "),
                unknown.join(", "),
                missing.join(", ")
            )));
        }
        let ordered: Vec<Action> = self.names.iter().map(|n| actions[n].clone()).collect();
        self.step(&ordered)
    }

    /// A copy of the full dynamic state.
    pub fn get_state(&self) -> WorldState {
        let w = &self.world;
        WorldState {
            pos: w.pos.clone(),
            vel: w.vel.clone(),
            comm: (0..w.n_agents).map(|i| w.comm_of(i).to_vec()).collect(),
            goals: self.scenario.goals(),
            steps: self.steps,
            ended: self.ended,
            rng: self.rng.clone(),
        }
    }

    /// Restores a state from [`Env::get_state`] (or injects one, e.g. a recorded reset state);
    /// observations are recomputed. A state that does not fit is refused and changes nothing.
    pub fn set_state(&mut self, state: &WorldState) -> Result<(), Error> {
        let w = &self.world;
        let ne = w.entities.len();
        if state.pos.len() != ne || state.vel.len() != ne {
            return Err(Error::BadState(format!(
                "{} entities here, the state has {} positions and {} velocities",
                ne,
                state.pos.len(),
                state.vel.len()
            )));
        }
        if state.comm.len() != w.n_agents || state.comm.iter().any(|c| c.len() != w.dim_c) {
            return Err(Error::BadState(format!(
                "expected {} comm vectors of length {}",
                w.n_agents, w.dim_c
            )));
        }
        let finite = |v: &[[f64; 2]]| v.iter().flatten().all(|x| x.is_finite());
        if !finite(&state.pos) || !finite(&state.vel) {
            return Err(Error::BadState(
                "non-finite position or velocity".to_string(),
            ));
        }
        let mut scenario = self.scenario.clone();
        let mut world = self.world.clone();
        scenario
            .set_goals(&mut world, &state.goals)
            .map_err(Error::BadState)?;
        world.pos.clone_from(&state.pos);
        world.vel.clone_from(&state.vel);
        for (i, c) in state.comm.iter().enumerate() {
            world.comm[i * world.dim_c..(i + 1) * world.dim_c].copy_from_slice(c);
        }
        self.scenario = scenario;
        self.world = world;
        self.steps = state.steps;
        self.ended = state.ended;
        self.rng = state.rng.clone();
        self.observe_all();
        Ok(())
    }

    /// What the renderer draws: every visible entity as a circle, in world order (collect_treasure
    /// leaves out the treasures picked up, as its `draw()` does).
    #[cfg(feature = "render")]
    pub fn render_circles(&self) -> Vec<crate::render::Circle> {
        self.world
            .entities
            .iter()
            .zip(&self.world.pos)
            .enumerate()
            .filter(|(i, _)| self.scenario.is_visible(*i))
            .map(|(_, (e, p))| crate::render::Circle {
                pos: *p,
                radius: e.size,
                color: [
                    e.color.first().copied().unwrap_or(0.0),
                    e.color.get(1).copied().unwrap_or(0.0),
                    e.color.get(2).copied().unwrap_or(0.0),
                ],
                is_agent: e.is_agent,
            })
            .collect()
    }

    /// The current state drawn as mpe2 draws it.
    #[cfg(feature = "render")]
    pub fn render(&self, opts: &crate::render::RenderOptions) -> crate::render::Frame {
        crate::render::render_frame(&self.render_circles(), opts)
    }
}
