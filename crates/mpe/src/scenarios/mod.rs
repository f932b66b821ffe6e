//! The twelve scenarios: entities, reset draws, observations, rewards and task indicators
//! (docs/environment.md; each scenario module documents its own).

mod adversary;
mod collect_treasure;
mod crypto;
mod formation;
mod line;
mod matching;
mod push;
mod reference;
mod sensing;
mod simple;
mod speaker_listener;
mod spread;
mod tag;
mod world_comm;

pub use sensing::{Layout, Sensing};

use crate::rng::Rng;
use crate::world::{Entity, World};
use crate::Flavour;

/// The scenarios: the nine of the original code and mpe2's three additions (collect_treasure,
/// simple_formation, simple_line), which have no openai flavour.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ScenarioKind {
    /// Collectors carry treasures to the deposit of their type (mpe2 only).
    CollectTreasure,
    /// One agent, one landmark.
    Simple,
    /// Physical deception.
    SimpleAdversary,
    /// Covert communication.
    SimpleCrypto,
    /// Agents stand evenly on a circle around a landmark (mpe2 only).
    SimpleFormation,
    /// Agents stand evenly on the segment between two landmarks (mpe2 only).
    SimpleLine,
    /// Keep-away.
    SimplePush,
    /// Two agents who must tell each other their targets.
    SimpleReference,
    /// Speaker and listener.
    SimpleSpeakerListener,
    /// Cooperative navigation.
    SimpleSpread,
    /// Predator–prey.
    SimpleTag,
    /// Predator–prey with a leader, food and forests.
    SimpleWorldComm,
}

impl ScenarioKind {
    /// Every scenario, in alphabetical order.
    pub const ALL: [ScenarioKind; 12] = [
        ScenarioKind::CollectTreasure,
        ScenarioKind::Simple,
        ScenarioKind::SimpleAdversary,
        ScenarioKind::SimpleCrypto,
        ScenarioKind::SimpleFormation,
        ScenarioKind::SimpleLine,
        ScenarioKind::SimplePush,
        ScenarioKind::SimpleReference,
        ScenarioKind::SimpleSpeakerListener,
        ScenarioKind::SimpleSpread,
        ScenarioKind::SimpleTag,
        ScenarioKind::SimpleWorldComm,
    ];
    /// Their names.
    pub const NAMES: [&'static str; 12] = [
        "collect_treasure",
        "simple",
        "simple_adversary",
        "simple_crypto",
        "simple_formation",
        "simple_line",
        "simple_push",
        "simple_reference",
        "simple_speaker_listener",
        "simple_spread",
        "simple_tag",
        "simple_world_comm",
    ];

    /// The scenario's name (`simple_spread`, …).
    pub fn name(self) -> &'static str {
        Self::NAMES[Self::ALL.iter().position(|&k| k == self).unwrap_or(0)]
    }

    /// The mpe2 module versions whose names it also answers to (`simple_spread_v3`, …): v3 and v4
    /// for the original nine (mpe2 1.1 and 1.2 module names), 1.2's module for the others.
    fn module_versions(self) -> &'static [&'static str] {
        match self {
            ScenarioKind::CollectTreasure => &["v1"],
            ScenarioKind::SimpleFormation | ScenarioKind::SimpleLine => &["v2"],
            _ => &["v3", "v4"],
        }
    }

    /// Whether the original openai code has it (collect_treasure, simple_formation and
    /// simple_line exist in mpe2 only).
    pub fn has_openai(self) -> bool {
        !matches!(
            self,
            ScenarioKind::CollectTreasure
                | ScenarioKind::SimpleFormation
                | ScenarioKind::SimpleLine
        )
    }

    /// Whether it takes `terminate_on_success` (mpe2's simple_formation, simple_line,
    /// simple_spread and simple_tag; the openai code has no such argument).
    pub fn has_terminate_on_success(self) -> bool {
        matches!(
            self,
            ScenarioKind::SimpleFormation
                | ScenarioKind::SimpleLine
                | ScenarioKind::SimpleSpread
                | ScenarioKind::SimpleTag
        )
    }

    /// Whether it takes mpe2 1.2's partial-observability arguments (`num_agent_neighbors`,
    /// `num_landmark_neighbors`, `radius`, `knn_mode`; mpe2 1.1 had the first two on
    /// simple_adversary, simple_spread and simple_tag).
    pub fn has_sensing(self) -> bool {
        matches!(
            self,
            ScenarioKind::CollectTreasure
                | ScenarioKind::SimpleAdversary
                | ScenarioKind::SimplePush
                | ScenarioKind::SimpleSpread
                | ScenarioKind::SimpleTag
                | ScenarioKind::SimpleWorldComm
        )
    }

    /// The constructor arguments (besides `max_cycles`, `continuous_actions`) it takes, with defaults.
    pub fn count_args(self) -> &'static [(&'static str, usize)] {
        match self {
            ScenarioKind::CollectTreasure => &[
                ("num_collectors", 6),
                ("num_deposits", 2),
                ("num_treasures", 6),
            ],
            ScenarioKind::SimpleFormation | ScenarioKind::SimpleLine => &[("N", 4)],
            ScenarioKind::SimpleAdversary => &[("N", 2)],
            ScenarioKind::SimpleSpread => &[("N", 3)],
            ScenarioKind::SimpleTag => &[
                ("num_good", 1),
                ("num_adversaries", 3),
                ("num_obstacles", 2),
            ],
            ScenarioKind::SimpleWorldComm => &[
                ("num_good", 2),
                ("num_adversaries", 4),
                ("num_obstacles", 1),
                ("num_food", 2),
                ("num_forests", 2),
            ],
            _ => &[],
        }
    }

    /// Whether it blends a global and a local reward with `local_ratio` (mpe2 only).
    pub fn has_local_ratio(self) -> bool {
        matches!(
            self,
            ScenarioKind::SimpleSpread | ScenarioKind::SimpleReference
        )
    }
}

impl std::str::FromStr for ScenarioKind {
    type Err = crate::Error;
    fn from_str(s: &str) -> Result<Self, crate::Error> {
        Self::ALL
            .into_iter()
            .find(|k| {
                let name = k.name();
                s == name
                    || s.strip_prefix(name)
                        .and_then(|rest| rest.strip_prefix('_'))
                        .is_some_and(|v| k.module_versions().contains(&v))
            })
            .ok_or_else(|| crate::Error::UnknownScenario(s.to_string()))
    }
}

impl std::fmt::Display for ScenarioKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Entity counts and reward blending of one scenario instance (validated by the caller).
#[derive(Clone, Debug, PartialEq)]
pub struct Params {
    /// `N` (spread: agents and landmarks; adversary: good agents and landmarks; formation, line:
    /// agents).
    pub n: usize,
    /// Good agents (tag, world_comm).
    pub num_good: usize,
    /// Adversaries (tag, world_comm; the leader counts as one).
    pub num_adversaries: usize,
    /// Obstacles (tag, world_comm).
    pub num_obstacles: usize,
    /// Food (world_comm).
    pub num_food: usize,
    /// Forests (world_comm).
    pub num_forests: usize,
    /// Collectors (collect_treasure).
    pub num_collectors: usize,
    /// Deposits, also the number of treasure types (collect_treasure).
    pub num_deposits: usize,
    /// Treasures (collect_treasure).
    pub num_treasures: usize,
    /// `local_ratio` (mpe2 spread and reference).
    pub local_ratio: f64,
    /// End the episode once every agent is on its target (formation, line).
    pub terminate_on_success: bool,
    /// mpe2's `curriculum` (spread: stage 0 drops the collision penalty; tag: the prey move at
    /// 50 % and 75 % of their speed at stages 0 and 1), staged by
    /// [`Env::set_curriculum_stage`](crate::Env::set_curriculum_stage).
    pub curriculum: bool,
    /// mpe2 1.2's partial observability (collect_treasure, simple_adversary, simple_push,
    /// simple_spread, simple_tag, simple_world_comm).
    pub sensing: Sensing,
}

/// One value in what mpe2's `benchmark_data` returns, as mpe2 computes it: `Float` a numpy
/// float64, `Int` a Python int, `Null` `None`, `Array` a float64 array.
#[derive(Clone, Debug, PartialEq)]
pub enum BenchmarkValue {
    /// A float64 (distances, squared distances, rewards).
    Float(f64),
    /// A count.
    Int(i64),
    /// `None` (collect_treasure: a collector that holds nothing).
    Null,
    /// A vector (crypto: a communication state, a colour).
    Array(Vec<f64>),
}

/// One agent's `scenario.benchmark_data(agent, world)` of mpe2 (the original MPE's benchmark
/// functions), on the state after a step; see each scenario's `benchmark_data` for what it holds.
#[derive(Clone, Debug, PartialEq)]
pub enum Benchmark {
    /// The scenario has none (mpe2 returns `{}`): simple, push, reference, formation, line.
    Empty,
    /// One value.
    Value(BenchmarkValue),
    /// A tuple of values.
    Tuple(Vec<BenchmarkValue>),
}

/// Hidden per-episode state that some scenarios draw at reset or change while stepping (indices
/// into agents / landmarks); empty for the scenarios that do not have it.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Goals {
    /// The goal landmark (adversary, push, crypto, speaker_listener).
    pub goal_landmark: Option<usize>,
    /// The key landmark (crypto).
    pub key_landmark: Option<usize>,
    /// Per-agent goal landmark (reference).
    pub goal_b: Vec<usize>,
    /// Each treasure's type (collect_treasure).
    pub treasure_types: Vec<usize>,
    /// Whether each treasure is on the field; a dead one was picked up on the last step and
    /// respawns on the next (collect_treasure).
    pub treasure_alive: Vec<bool>,
    /// The treasure type each collector holds (collect_treasure).
    pub holding: Vec<Option<usize>>,
    /// The generator respawns draw from: a copy of the episode's generator taken at reset
    /// (collect_treasure).
    pub respawn_rng: Option<crate::rng::Rng>,
    /// `(cos θ, sin θ)`, the direction from landmark 0 to landmark 1 drawn at reset, along which
    /// the targets lie (simple_line).
    pub line_direction: Option<[f64; 2]>,
}

impl Goals {
    /// Hidden state that is just a goal landmark.
    pub(crate) fn landmark(goal: usize) -> Self {
        Goals {
            goal_landmark: Some(goal),
            ..Default::default()
        }
    }
}

/// The goal landmark of `goals`, checked against the scenario's `n` landmarks.
pub(crate) fn goal_landmark(goals: &Goals, n: usize, scenario: &str) -> Result<usize, String> {
    match goals.goal_landmark {
        Some(g) if g < n => Ok(g),
        other => Err(format!(
            "{scenario} needs goal_landmark in 0..{n}, got {other:?}"
        )),
    }
}

/// Indicators of a predator–prey world: adversaries are agents `0..num_adv`, prey `num_adv..n`.
pub(crate) fn chase_indicators(world: &World, num_adv: usize, n: usize) -> Indicators {
    let mut captures = 0;
    let mut min_dist = f64::INFINITY;
    for g in num_adv..n {
        for a in 0..num_adv {
            captures += world.overlaps(g, a) as u32;
            min_dist = min_dist.min(world.dist(g, a));
        }
    }
    Indicators {
        collisions: agent_collisions(world, 0..n),
        occupied_landmarks: 0,
        captures,
        min_dist,
    }
}

/// `‖p_a − p_b‖²` summed as mpe2's `np.sum(np.square(p_a − p_b))`.
pub(crate) fn sq_dist(world: &World, a: usize, b: usize) -> f64 {
    let (pa, pb) = (world.pos[a], world.pos[b]);
    let (dx, dy) = (pa[0] - pb[0], pa[1] - pb[1]);
    dx * dx + dy * dy
}

/// Benchmark data of a predator–prey world (tag, world_comm): an adversary's count of the good
/// agents it touches; 0 for a good agent.
pub(crate) fn chase_benchmark(world: &World, num_adv: usize, n: usize, i: usize) -> Benchmark {
    let touched = if i < num_adv {
        (num_adv..n).filter(|&g| world.overlaps(g, i)).count() as i64
    } else {
        0
    };
    Benchmark::Value(BenchmarkValue::Int(touched))
}

/// Per-step task indicators, computed on the state after the step; see each field for its scenarios.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Indicators {
    /// Overlapping agent–agent pairs among agents that collide (spread, tag, push, world_comm).
    pub collisions: u32,
    /// Landmarks with an agent centre within 0.1 (spread); goal reached by a good agent
    /// (adversary, push, simple, speaker_listener: 0 or 1); agents whose partner is within 0.1 of
    /// their goal (reference: 0 to 2).
    pub occupied_landmarks: u32,
    /// Overlapping (good agent, adversary) pairs: captures of the prey (tag, world_comm).
    pub captures: u32,
    /// Distance to the task's target: spread, the sum over landmarks of the nearest agent's distance;
    /// tag / world_comm, the smallest predator–prey distance; adversary / push, the nearest good agent's
    /// distance to the goal; simple / speaker_listener / reference, the (mean) agent–target distance;
    /// crypto, 0.
    pub min_dist: f64,
}

/// One scenario's behaviour. Implementations hold their flavour and parameters.
pub(crate) trait Scenario: CloneScenario + Send + Sync + std::fmt::Debug {
    /// The entities (agents first), communication dimension, and agents' names.
    /// Heap bytes the scenario itself owns (buffers kept between steps), for
    /// [`Env::memory_bytes`](crate::Env::memory_bytes).
    fn heap_bytes(&self) -> usize {
        0
    }
    fn make_world(&self) -> World;
    /// Draws a new episode's state (docs/environment.md, section 5) and sets colours and goals.
    fn reset(&mut self, world: &mut World, rng: &mut Rng);
    /// Observation length of agent `i`.
    fn obs_dim(&self, world: &World, i: usize) -> usize;
    /// Writes agent `i`'s float64 observation into `out` (length `obs_dim`).
    fn observe(&self, world: &World, i: usize, out: &mut [f64]);
    /// Runs after the physics step and before the rewards: collect_treasure's pickups,
    /// deliveries and respawns (mpe2's `post_step`); simple_formation's and simple_line's
    /// matching of agents to targets (what their `global_reward` computes and keeps for
    /// `is_terminal`).
    fn post_step(&mut self, _world: &mut World) {}
    /// Writes every agent's reward.
    fn rewards(&self, world: &World, out: &mut [f64]);
    /// Whether the episode ends after this step (mpe2's `is_terminal`), asked after the rewards.
    fn is_terminal(&self, _world: &World) -> bool {
        false
    }
    /// Whether entity `i` is drawn (collect_treasure hides the treasures picked up).
    #[cfg(feature = "render")]
    fn is_visible(&self, _i: usize) -> bool {
        true
    }
    /// Task indicators of the current state.
    fn indicators(&self, world: &World) -> Indicators;
    /// Agent `i`'s mpe2 `benchmark_data` on the current state (none by default).
    fn benchmark_data(&self, _world: &World, _i: usize) -> Benchmark {
        Benchmark::Empty
    }
    /// The number of curriculum stages (mpe2's `len(CURRICULUM_STAGES)`; 0: no curriculum).
    fn curriculum_stages(&self) -> usize {
        0
    }
    /// The curriculum stage, in `0..curriculum_stages()`.
    fn curriculum_stage(&self) -> usize {
        0
    }
    /// Sets the curriculum stage (the caller clamps it to `0..curriculum_stages()`).
    fn set_curriculum_stage(&mut self, _stage: usize) {}
    /// The hidden state drawn at reset (none by default).
    fn goals(&self) -> Goals {
        Goals::default()
    }
    /// Restores hidden state (and the colours that follow from it).
    fn set_goals(&mut self, _world: &mut World, _goals: &Goals) -> Result<(), String> {
        Ok(())
    }
}

/// Boxed copies of scenarios (implemented for every `Clone` scenario).
pub(crate) trait CloneScenario {
    /// A boxed copy.
    fn clone_box(&self) -> Box<dyn Scenario>;
}

impl<T: Scenario + Clone + 'static> CloneScenario for T {
    fn clone_box(&self) -> Box<dyn Scenario> {
        Box::new(self.clone())
    }
}

impl Clone for Box<dyn Scenario> {
    fn clone(&self) -> Self {
        self.clone_box()
    }
}

/// Builds a scenario instance.
pub(crate) fn build(kind: ScenarioKind, flavour: Flavour, p: &Params) -> Box<dyn Scenario> {
    match kind {
        ScenarioKind::CollectTreasure => Box::new(collect_treasure::CollectTreasure::new(
            p.num_collectors,
            p.num_deposits,
            p.num_treasures,
            p.sensing,
        )),
        ScenarioKind::SimpleFormation => {
            Box::new(formation::Formation::new(p.n, p.terminate_on_success))
        }
        ScenarioKind::SimpleLine => Box::new(line::Line::new(p.n, p.terminate_on_success)),
        ScenarioKind::Simple => Box::new(simple::Simple { flavour }),
        ScenarioKind::SimpleAdversary => {
            Box::new(adversary::Adversary::new(flavour, p.n, p.sensing))
        }
        ScenarioKind::SimpleCrypto => Box::new(crypto::Crypto::new(flavour)),
        ScenarioKind::SimplePush => Box::new(push::Push::new(flavour, p.sensing)),
        ScenarioKind::SimpleReference => {
            Box::new(reference::Reference::new(flavour, p.local_ratio))
        }
        ScenarioKind::SimpleSpeakerListener => {
            Box::new(speaker_listener::SpeakerListener::new(flavour))
        }
        ScenarioKind::SimpleSpread => Box::new(spread::Spread::new(
            flavour,
            p.n,
            p.local_ratio,
            p.terminate_on_success,
            p.curriculum,
            p.sensing,
        )),
        ScenarioKind::SimpleTag => Box::new(tag::Tag::new(flavour, p)),
        ScenarioKind::SimpleWorldComm => Box::new(world_comm::WorldComm::new(flavour, p)),
    }
}

/// An agent's name: mpe2's role name, or the original's `agent i`.
pub(crate) fn agent_name(
    flavour: Flavour,
    role: &str,
    role_index: usize,
    world_index: usize,
) -> String {
    match flavour {
        Flavour::Mpe2 => format!("{role}_{role_index}"),
        Flavour::OpenAi => format!("agent {world_index}"),
    }
}

/// `n` landmarks named `{base} i`, with the given size and collide flag.
pub(crate) fn landmarks(base: &str, n: usize, size: f64, collide: bool) -> Vec<Entity> {
    landmarks_named(n, size, collide, |i| format!("{base} {i}"))
}

/// `n` landmarks named `name(i)`, with the given size and collide flag.
pub(crate) fn landmarks_named(
    n: usize,
    size: f64,
    collide: bool,
    name: impl Fn(usize) -> String,
) -> Vec<Entity> {
    (0..n)
        .map(|i| {
            let mut e = Entity::landmark(name(i));
            e.size = size;
            e.collide = collide;
            e
        })
        .collect()
}

/// Sets an entity's colour, reusing its buffer (resets allocate nothing).
pub(crate) fn set_color(color: &mut Vec<f64>, c: &[f64]) {
    color.clear();
    color.extend_from_slice(c);
}

/// Zeroes velocities and comm states (every reset does this).
pub(crate) fn clear_dynamics(world: &mut World) {
    world.vel.iter_mut().for_each(|v| *v = [0.0; 2]);
    world.comm.iter_mut().for_each(|c| *c = 0.0);
}

/// The reset most scenarios share: every agent, then every landmark, at `U(−1, 1)²`; velocities
/// and comm states zero.
pub(crate) fn scatter(world: &mut World, rng: &mut Rng) {
    let n = world.entities.len();
    place(world, rng, 0..n, -1.0, 1.0);
    clear_dynamics(world);
}

/// Draws `U(lo, hi)²` for each entity in `range`, in order.
pub(crate) fn place(
    world: &mut World,
    rng: &mut Rng,
    range: std::ops::Range<usize>,
    lo: f64,
    hi: f64,
) {
    for i in range {
        world.pos[i] = rng.uniform2(lo, hi);
    }
}

/// Writes values into an observation buffer in order.
pub(crate) struct ObsWriter<'a> {
    out: &'a mut [f64],
    k: usize,
}

impl<'a> ObsWriter<'a> {
    pub(crate) fn new(out: &'a mut [f64]) -> Self {
        ObsWriter { out, k: 0 }
    }
    #[inline(always)]
    pub(crate) fn push(&mut self, x: f64) {
        self.out[self.k] = x;
        self.k += 1;
    }
    #[inline(always)]
    pub(crate) fn push2(&mut self, v: [f64; 2]) {
        self.push(v[0]);
        self.push(v[1]);
    }
    #[inline(always)]
    pub(crate) fn zeros(&mut self, n: usize) {
        self.out[self.k..self.k + n].fill(0.0);
        self.k += n;
    }
    #[inline(always)]
    pub(crate) fn extend(&mut self, v: &[f64]) {
        self.out[self.k..self.k + v.len()].copy_from_slice(v);
        self.k += v.len();
    }
}

/// simple_tag's and simple_world_comm's boundary penalty for `|coordinate| = x`.
#[inline]
pub(crate) fn bound(x: f64) -> f64 {
    if x < 0.9 {
        0.0
    } else if x < 1.0 {
        (x - 0.9) * 10.0
    } else {
        (2.0 * x - 2.0).exp().min(10.0)
    }
}

/// Number of landmarks in `landmarks` with some agent of `agents` within distance 0.1.
pub(crate) fn occupied(
    world: &World,
    agents: std::ops::Range<usize>,
    landmarks: std::ops::Range<usize>,
) -> u32 {
    landmarks
        .filter(|&l| agents.clone().any(|a| world.dist(a, l) < 0.1))
        .count() as u32
}

/// Overlapping pairs among the colliding agents `agents`.
pub(crate) fn agent_collisions(world: &World, agents: std::ops::Range<usize>) -> u32 {
    let mut n = 0;
    for a in agents.clone() {
        for b in a + 1..agents.end {
            if world.entities[a].collide && world.entities[b].collide && world.overlaps(a, b) {
                n += 1;
            }
        }
    }
    n
}
