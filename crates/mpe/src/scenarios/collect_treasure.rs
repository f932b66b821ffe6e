//! `collect_treasure` (mpe2 only): collectors pick up treasures and carry each to the deposit of
//! its type.
//!
//! Agents, in order: collectors `collector_0 … collector_{C−1}` (size 0.05, mass 1), then
//! deposits `deposit_0 … deposit_{D−1}` (size 0.075, mass 2.25); all accel 1.5, max speed 1.0,
//! silent, and none collides (no contact forces at all). Deposit d accepts treasures of type d.
//! Landmarks `treasure_0 … treasure_{L−1}`, size 0.025, no collisions. Communication size 2
//! (unused: every agent is silent, so every communication state is zeros).
//!
//! Actions: `Box(0, 1, (5,))` or `Discrete(5)` for every agent.
//!
//! Reset draws: each agent `U(−1, 1)²`; then per treasure its type `integers(D)` and its position
//! `U(−0.95, 0.95)²`. Nobody holds anything and every treasure is alive. Respawns draw from a
//! *copy* of the episode's generator taken before those draws (mpe2 deep-copies it into the
//! world at reset), so they repeat the reset's stream from its start, and the environment's own
//! generator continues after the reset draws for the next unseeded reset.
//!
//! After the physics step, before rewards ("touching" means centres closer than the sum of
//! radii), in this order:
//! 1. Pickups and respawns, per treasure in order: an alive treasure touched by a collector that
//!    holds nothing is picked up by the first such collector (+5 to the step's global reward),
//!    which now holds its type; the treasure is dead and moves to (−999, −999). A dead treasure
//!    (picked up on the previous step) respawns: one `uniform()` draw (compared with the respawn
//!    probability 1), a position `U(−0.95, 0.95)²`, then a type `integers(D)`.
//! 2. Deliveries, per collector in order: a collector holding type t that touches deposit t
//!    delivers (+5 to the global reward) and holds nothing again.
//!
//! Reward, with `G` the global reward of the step (pickups and deliveries, 5 each):
//! - collector: −5 for every other collector touching it; then `−0.1 · min ‖p_l − p_i‖` over the
//!   alive treasures when it holds nothing (no term when none is alive), or
//!   `−0.1 · ‖p_deposit − p_i‖` to the deposit of the type it holds; then `+ G`.
//! - deposit d: `−0.1 · min ‖p_c − p_d‖` over the collectors holding type d, or, when none does,
//!   `−0.1 · ‖mean_c p_c − p_d‖` to the collectors' centroid; then `+ G`.
//!
//! Observation of agent i, with `enc(j)` = `[deposit_type (D), held_type (D)]` one-hot vectors
//! (a collector's deposit part and a deposit's held part are zeros):
//! `[self_pos (2), self_vel (2), held_type (D, collectors only),
//! per other agent nearest-first: [rel_position (2), velocity (2), enc (2D)],
//! per alive treasure nearest-first: [rel_position (2), type (D)],
//! zeros (2 + D) per dead treasure]` — note position before velocity. Relative positions are
//! `p_other − p_self`; "nearest-first" orders by `‖p_other − p_self‖` (numpy's `argsort`; equal
//! distances, which random positions never produce, in world order). Sizes:
//! `4 + D + (C + D − 1)(4 + 2D) + L(2 + D)` for collectors, `D` less for deposits (86 and 84 by
//! default).
//!
//! Hidden state ([`super::Goals`]): the treasures' types and alive flags, what each collector
//! holds, and the respawn generator. Colours follow it: a collector holding type t is drawn at
//! 0.85 of t's colour, grey (0.85, 0.85, 0.85) when it holds nothing; deposit d at 0.35 of d's
//! colour; a treasure in its type's colour. Picked-up treasures are not drawn.
//!
//! Constructor arguments:
//! - `num_collectors=6`: C.
//! - `num_deposits=2`: D, also the number of treasure types (at most 6, mpe2's palette).
//! - `num_treasures=6`: L.
//! - `num_agent_neighbors=None`, `num_landmark_neighbors=None`, `radius=None`,
//!   `knn_mode=compact`: partial observability
//!   ([docs/environment.md §4.1](../../../docs/environment.md#41-partial-observability)). The
//!   compact layout is nearest-first even without a cap (mpe2 caps it at the group's size: the
//!   default above); in the masked layout each other agent and each treasure keeps its own slot,
//!   zeros where not seen (a picked-up treasure is never seen).
//! - `benchmark_data=false`: only false (mpe2's per-agent benchmark tuples are not reproduced).
//! - `max_cycles=25`: episode length (truncation).
//! - `continuous_actions=false`: action vectors if true, discrete indices if false.

use super::sensing::Group;
use super::{
    clear_dynamics, landmarks_named, set_color, Benchmark, BenchmarkValue, Goals, Indicators,
    Layout, ObsWriter, Scenario, Sensing,
};
use crate::rng::Rng;
use crate::world::{norm, Entity, World};

/// One colour per treasure type (`_TYPE_COLORS`); deposits are drawn at 0.35 of it, a collector
/// holding the type at 0.85.
pub(crate) const TYPE_COLORS: [[f64; 3]; 6] = [
    [0.212, 0.408, 0.776],
    [0.945, 0.553, 0.000],
    [0.169, 0.627, 0.173],
    [0.839, 0.149, 0.157],
    [0.580, 0.404, 0.741],
    [0.549, 0.337, 0.294],
];

/// A collector that holds nothing.
const GREY: [f64; 3] = [0.85, 0.85, 0.85];

/// Treasures and respawned treasures are drawn in `U(−BOUND, BOUND)²`.
const BOUND: f64 = 0.95;

/// Where a picked-up treasure waits until it respawns.
const OFF_SCREEN: [f64; 2] = [-999.0, -999.0];

/// Each dead treasure respawns on the next step with this probability (`respawn_prob`).
const RESPAWN_PROB: f64 = 1.0;

/// Reward of one pickup and of one delivery.
const EVENT_REWARD: f64 = 5.0;

#[derive(Clone, Debug)]
pub(crate) struct CollectTreasure {
    num_collectors: usize,
    num_deposits: usize,
    num_treasures: usize,
    /// Each treasure's type.
    types: Vec<usize>,
    /// Whether each treasure is on the field.
    alive: Vec<bool>,
    /// The type each collector holds.
    holding: Vec<Option<usize>>,
    /// The generator of respawns (mpe2's `world.np_random`).
    respawn: Rng,
    /// The global reward of the last step: pickups and deliveries (mpe2's cached rewards).
    global: f64,
    sensing: Sensing,
}

/// `c · k` per component (mpe2 scales colour arrays).
fn scaled(c: [f64; 3], k: f64) -> [f64; 3] {
    c.map(|x| x * k)
}

impl CollectTreasure {
    pub(crate) fn new(
        num_collectors: usize,
        num_deposits: usize,
        num_treasures: usize,
        sensing: Sensing,
    ) -> Self {
        CollectTreasure {
            sensing,
            num_collectors,
            num_deposits,
            num_treasures,
            types: vec![0; num_treasures],
            alive: vec![true; num_treasures],
            holding: vec![None; num_collectors],
            respawn: Rng::from_seed(0),
            global: 0.0,
        }
    }

    fn n_agents(&self) -> usize {
        self.num_collectors + self.num_deposits
    }

    fn collectors(&self) -> std::ops::Range<usize> {
        0..self.num_collectors
    }

    /// World index of deposit `d` (it accepts type `d`).
    fn deposit(&self, d: usize) -> usize {
        self.num_collectors + d
    }

    /// World index of treasure `l`.
    fn treasure(&self, l: usize) -> usize {
        self.n_agents() + l
    }

    /// Sets treasure `l`'s type and colour.
    fn set_type(&mut self, world: &mut World, l: usize, t: usize) {
        self.types[l] = t;
        set_color(&mut world.entities[self.treasure(l)].color, &TYPE_COLORS[t]);
    }

    /// Sets what collector `c` holds and its colour.
    fn set_holding(&mut self, world: &mut World, c: usize, held: Option<usize>) {
        self.holding[c] = held;
        let color = held.map_or(GREY, |t| scaled(TYPE_COLORS[t], 0.85));
        set_color(&mut world.entities[c].color, &color);
    }

    /// The distance collector `c`'s reward shapes: to the nearest alive treasure when it holds
    /// nothing (`None` when none is alive), else to the deposit of the type it holds.
    fn collector_target_distance(&self, world: &World, c: usize) -> Option<f64> {
        match self.holding[c] {
            None => (0..self.num_treasures)
                .filter(|&l| self.alive[l])
                .map(|l| world.dist(self.treasure(l), c))
                .reduce(f64::min),
            Some(t) => Some(world.dist(self.deposit(t), c)),
        }
    }

    /// The groups agent `i` observes: the other agents and the treasures. In the compact layout
    /// both are nearest-first even at full observability (mpe2 caps them at the group's size).
    fn groups(
        &self,
        i: usize,
    ) -> (
        Group<impl Iterator<Item = usize> + Clone>,
        Group<std::ops::Range<usize>>,
    ) {
        let others = super::sensing::others(self.n_agents(), i);
        let treasures = self.treasure(0)..self.treasure(self.num_treasures);
        let mut agents = self.sensing.agents(others);
        let mut treasure = self.sensing.landmarks(treasures);
        if self.sensing.layout == Layout::Compact {
            agents = agents.with_cap(Some(
                self.sensing.agent_neighbors.unwrap_or(self.n_agents() - 1),
            ));
            treasure = treasure.with_cap(Some(
                self.sensing
                    .landmark_neighbors
                    .unwrap_or(self.num_treasures),
            ));
        }
        (agents, treasure)
    }

    /// Writes `[onehot(t) for t in 0..D]`, all zeros for `None`.
    fn one_hot(&self, w: &mut ObsWriter, t: Option<usize>) {
        for k in 0..self.num_deposits {
            w.push(if t == Some(k) { 1.0 } else { 0.0 });
        }
    }
}

impl Scenario for CollectTreasure {
    fn heap_bytes(&self) -> usize {
        use crate::world::heap_of;
        heap_of(&self.types) + heap_of(&self.alive) + heap_of(&self.holding)
    }

    fn make_world(&self) -> World {
        let c = self.num_collectors;
        let mut es: Vec<Entity> = (0..self.n_agents())
            .map(|i| {
                let collector = i < c;
                let mut a = Entity::agent(if collector {
                    format!("collector_{i}")
                } else {
                    format!("deposit_{}", i - c)
                });
                a.collide = false;
                a.silent = true;
                a.size = if collector { 0.05 } else { 0.075 };
                a.accel = Some(1.5);
                a.max_speed = Some(1.0);
                a.mass = if collector { 1.0 } else { 2.25 };
                a.color = if collector {
                    GREY.to_vec()
                } else {
                    scaled(TYPE_COLORS[i - c], 0.35).to_vec()
                };
                a
            })
            .collect();
        let mut treasures = landmarks_named(self.num_treasures, 0.025, false, |i| {
            format!("treasure_{i}")
        });
        for t in &mut treasures {
            t.color = TYPE_COLORS[0].to_vec();
        }
        es.extend(treasures);
        World::new(es, self.n_agents(), 2)
    }

    fn reset(&mut self, world: &mut World, rng: &mut Rng) {
        self.respawn = rng.clone();
        self.global = 0.0;
        for i in 0..self.n_agents() {
            world.pos[i] = rng.uniform2(-1.0, 1.0);
        }
        for c in self.collectors() {
            self.set_holding(world, c, None);
        }
        for l in 0..self.num_treasures {
            let t = rng.integers(self.num_deposits as u32) as usize;
            self.set_type(world, l, t);
            world.pos[self.treasure(l)] = rng.uniform2(-BOUND, BOUND);
            self.alive[l] = true;
        }
        clear_dynamics(world);
    }

    fn obs_dim(&self, _world: &World, i: usize) -> usize {
        let d = self.num_deposits;
        let own = if i < self.num_collectors { d } else { 0 };
        let (agents, treasures) = self.groups(i);
        4 + own + agents.slot_count() * (4 + 2 * d) + treasures.slot_count() * (2 + d)
    }

    fn observe(&self, world: &World, i: usize, out: &mut [f64]) {
        let mut w = ObsWriter::new(out);
        w.push2(world.pos[i]);
        w.push2(world.vel[i]);
        if i < self.num_collectors {
            self.one_hot(&mut w, self.holding[i]);
        }
        let (agents, treasures) = self.groups(i);
        agents.for_each_slot(
            world,
            i,
            |_| true,
            |s| match s.seen {
                Some(j) => {
                    w.push2(world.rel(i, j));
                    w.push2(world.vel[j]);
                    if j < self.num_collectors {
                        self.one_hot(&mut w, None);
                        self.one_hot(&mut w, self.holding[j]);
                    } else {
                        self.one_hot(&mut w, Some(j - self.num_collectors));
                        self.one_hot(&mut w, None);
                    }
                }
                None => w.zeros(4 + 2 * self.num_deposits),
            },
        );
        let alive = |t: usize| self.alive[t - self.treasure(0)];
        treasures.for_each_slot(world, i, alive, |s| match s.seen {
            Some(t) => {
                w.push2(world.rel(i, t));
                self.one_hot(&mut w, Some(self.types[t - self.treasure(0)]));
            }
            None => w.zeros(2 + self.num_deposits),
        });
    }

    fn post_step(&mut self, world: &mut World) {
        let mut collecting = 0.0;
        for l in 0..self.num_treasures {
            let t = self.treasure(l);
            if self.alive[l] {
                let picker = self
                    .collectors()
                    .find(|&c| self.holding[c].is_none() && world.overlaps(t, c));
                if let Some(c) = picker {
                    collecting += EVENT_REWARD;
                    self.alive[l] = false;
                    self.set_holding(world, c, Some(self.types[l]));
                    world.pos[t] = OFF_SCREEN;
                }
            } else if self.respawn.uniform(0.0, 1.0) <= RESPAWN_PROB {
                world.pos[t] = self.respawn.uniform2(-BOUND, BOUND);
                let ty = self.respawn.integers(self.num_deposits as u32) as usize;
                self.set_type(world, l, ty);
                self.alive[l] = true;
            }
        }
        let mut deposit = 0.0;
        for c in self.collectors() {
            if let Some(t) = self.holding[c] {
                if world.overlaps(c, self.deposit(t)) {
                    deposit += EVENT_REWARD;
                    self.set_holding(world, c, None);
                }
            }
        }
        self.global = collecting + deposit;
    }

    fn rewards(&self, world: &World, out: &mut [f64]) {
        for c in self.collectors() {
            let mut rew = 0.0;
            for other in self.collectors() {
                if other != c && world.overlaps(c, other) {
                    rew -= 5.0;
                }
            }
            if let Some(d) = self.collector_target_distance(world, c) {
                rew -= 0.1 * d;
            }
            out[c] = rew + self.global;
        }
        let n_c = self.num_collectors;
        for d in 0..self.num_deposits {
            let i = self.deposit(d);
            let nearest_carrier = self
                .collectors()
                .filter(|&c| self.holding[c] == Some(d))
                .map(|c| world.dist(c, i))
                .reduce(f64::min);
            let dist = nearest_carrier.unwrap_or_else(|| {
                // No collector carries this type: the collectors' centroid (np.mean, axis 0).
                let sum = self.collectors().fold([0.0, 0.0], |s, c| {
                    [s[0] + world.pos[c][0], s[1] + world.pos[c][1]]
                });
                let centroid = [sum[0] / n_c as f64, sum[1] / n_c as f64];
                norm(centroid[0] - world.pos[i][0], centroid[1] - world.pos[i][1])
            });
            out[i] = 0.0 - 0.1 * dist + self.global;
        }
    }

    /// A collector's held type (`None` when it holds nothing), a deposit's count of the
    /// collectors holding its type; then the number of treasures on the field.
    fn benchmark_data(&self, _world: &World, i: usize) -> Benchmark {
        let first = if i < self.num_collectors {
            self.holding[i].map_or(BenchmarkValue::Null, |t| BenchmarkValue::Int(t as i64))
        } else {
            let d = i - self.num_collectors;
            BenchmarkValue::Int(self.holding.iter().filter(|&&h| h == Some(d)).count() as i64)
        };
        let alive = self.alive.iter().filter(|&&a| a).count() as i64;
        Benchmark::Tuple(vec![first, BenchmarkValue::Int(alive)])
    }

    fn indicators(&self, world: &World) -> Indicators {
        let mut collisions = 0;
        for a in self.collectors() {
            for b in a + 1..self.num_collectors {
                collisions += world.overlaps(a, b) as u32;
            }
        }
        let (sum, count) = self
            .collectors()
            .filter_map(|c| self.collector_target_distance(world, c))
            .fold((0.0, 0usize), |(s, n), d| (s + d, n + 1));
        Indicators {
            collisions,
            occupied_landmarks: self.holding.iter().filter(|h| h.is_some()).count() as u32,
            captures: self.alive.iter().filter(|&&a| !a).count() as u32,
            min_dist: if count == 0 { 0.0 } else { sum / count as f64 },
        }
    }

    fn goals(&self) -> Goals {
        Goals {
            treasure_types: self.types.clone(),
            treasure_alive: self.alive.clone(),
            holding: self.holding.clone(),
            respawn_rng: Some(self.respawn.clone()),
            ..Default::default()
        }
    }

    fn set_goals(&mut self, world: &mut World, goals: &Goals) -> Result<(), String> {
        let (l, d) = (self.num_treasures, self.num_deposits);
        let fits = goals.treasure_types.len() == l
            && goals.treasure_types.iter().all(|&t| t < d)
            && goals.treasure_alive.len() == l
            && goals.holding.len() == self.num_collectors
            && goals.holding.iter().flatten().all(|&t| t < d);
        let (true, Some(respawn)) = (fits, &goals.respawn_rng) else {
            return Err(format!(
                "collect_treasure needs treasure_types and treasure_alive for its {l} treasures \
                 (types in 0..{d}), holding for its {} collectors (None or a type in 0..{d}) and \
                 respawn_rng; got types {:?}, alive {:?}, holding {:?}, respawn_rng {}",
                self.num_collectors,
                goals.treasure_types,
                goals.treasure_alive,
                goals.holding,
                if goals.respawn_rng.is_some() {
                    "set"
                } else {
                    "missing"
                },
            ));
        };
        self.respawn = respawn.clone();
        for (k, &t) in goals.treasure_types.iter().enumerate() {
            self.set_type(world, k, t);
        }
        for (c, &held) in goals.holding.iter().enumerate() {
            self.set_holding(world, c, held);
        }
        self.alive.clone_from(&goals.treasure_alive);
        Ok(())
    }

    #[cfg(feature = "render")]
    fn is_visible(&self, entity: usize) -> bool {
        entity < self.n_agents() || self.alive[entity - self.n_agents()]
    }
}
