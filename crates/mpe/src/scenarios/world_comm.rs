//! `simple_world_comm`: predator–prey with a speaking leader, food for the prey and forests that
//! hide whoever is inside them.
//!
//! Agents, in order: the leader `leadadversary_0`, the adversaries `adversary_0 … adversary_{A−2}`,
//! the good agents `agent_0 … agent_{G−1}` (openai: `agent i` for every agent). Leader and
//! adversaries: size 0.075, accel 3.0, max speed 1.0; good agents: size 0.045, accel 4.0, max
//! speed 1.3. All collide; only the leader speaks. Landmarks, in order: obstacles `landmark i`
//! (size 0.2, collide), food `food i` (size 0.03, no collisions), forests `forest i` (size 0.3,
//! no collisions). Communication size 4.
//!
//! Actions: leader `Box(0, 1, (9,))` = 5 movement + 4 communication entries, or `Discrete(20)`
//! (move + 5·word); every other agent `Box(0, 1, (5,))` or `Discrete(5)`.
//!
//! Reward (`bound` as in `simple_tag`; "overlapping" means centres closer than the sum of radii):
//! - adversary and leader: `−0.1·min_good ‖p_good − p_i‖`, plus 5 for every overlapping
//!   (good agent, adversary) pair over all pairs (the team total).
//! - good agent: −5 for every adversary overlapping it, then `−2·bound(|x|) − 2·bound(|y|)`, then
//!   +2 for every food it overlaps, then mpe2 `−0.05·min_food ‖p_food − p_i‖`, openai
//!   `+0.05·min_food ‖p_food − p_i‖` (the original's sign).
//!
//! Forests: agent i is inside forest f when they overlap. Another agent j is *visible* to i when
//! some forest holds both, or neither is in any forest, or i is the leader; a hidden agent's
//! relative position (and velocity) reads as zeros.
//!
//! Observation of agent i (A adversaries with the leader, G good agents, L obstacles, F food,
//! R forests; `landmark_rel_positions` covers obstacles, food and forests in that order;
//! relative positions `p_other − p_self`, other agents in world order; `in_forest` is +1 for each
//! forest holding agent i, else −1):
//! - leader and adversaries (4 + 2(L+F+R) + 2(A+G−1) + 2G + R + 4; 34 by default):
//!   `[self_vel (2), self_pos (2), landmark_rel_positions (2(L+F+R)),
//!   other_agent_rel_positions (2(A+G−1)), good_agent_vels (2G), in_forest (R), leader_comm (4)]`.
//! - good agents (4 + 2(L+F+R) + 2(A+G−1) + R + 2(G−1); 28 by default):
//!   `[self_vel (2), self_pos (2), landmark_rel_positions (2(L+F+R)),
//!   other_agent_rel_positions (2(A+G−1)), in_forest (R), other_good_agent_vels (2(G−1))]`; no
//!   communication, and `in_forest` comes before the velocities.
//!
//! With partial observability (mpe2 1.2) the landmark slots are those seen, and in the compact
//! layout of a landmark cap or radius each landmark slot is followed, after all positions, by a
//! block of the landmarks' colours (3 per slot). Other agents: in the compact layout of an agent cap
//! or radius, the agents seen (not hidden by a forest) nearest-first, with a block of roles after
//! the positions (`[good, adversary, leader]` one-hot, 3 per slot) and one velocity slot per agent
//! slot (zeros for adversaries); otherwise one slot per other agent as above, empty where not
//! seen.
//!
//! Constructor arguments:
//! - `num_good=2`: good agents G.
//! - `num_adversaries=4`: adversaries A, the leader included.
//! - `num_obstacles=1`: obstacles L.
//! - `num_food=2`: food F.
//! - `num_forests=2`: forests R (at most 64).
//! - `max_cycles=25`: episode length (truncation); openai flavour: none unless given.
//! - `continuous_actions=false` (mpe2 only): action vectors if true, discrete indices if false;
//!   the openai flavour always takes action vectors.
//! - `num_agent_neighbors=None`, `num_landmark_neighbors=None`, `radius=None`,
//!   `knn_mode=compact` (mpe2 only): partial observability
//!   ([docs/environment.md §4.1](../../../docs/environment.md#41-partial-observability)).

use super::sensing;
use super::{
    bound, clear_dynamics, landmarks, place, set_color, Benchmark, Indicators, Layout, ObsWriter,
    Params, Scenario, Sensing,
};
use crate::rng::Rng;
use crate::world::{Entity, World};
use crate::Flavour;

#[derive(Clone, Debug)]
pub(crate) struct WorldComm {
    flavour: Flavour,
    num_good: usize,
    num_adv: usize,
    num_obstacles: usize,
    num_food: usize,
    num_forests: usize,
    sensing: Sensing,
}

/// Entries of a colour and of a role one-hot vector.
const DIM_COLOR: usize = 3;
const DIM_ROLE: usize = 3;

impl WorldComm {
    pub(crate) fn new(flavour: Flavour, p: &Params) -> Self {
        WorldComm {
            flavour,
            num_good: p.num_good,
            num_adv: p.num_adversaries,
            num_obstacles: p.num_obstacles,
            num_food: p.num_food,
            num_forests: p.num_forests,
            sensing: p.sensing,
        }
    }

    /// Whether agent `j` is the leader.
    fn is_leader(&self, j: usize) -> bool {
        j == 0 && self.num_adv > 0
    }

    /// Whether landmark slots carry the landmarks' colours: mpe2 1.2's compact partial
    /// observation of landmarks (a cap or a radius), where slots no longer say which is which.
    fn landmark_colors(&self) -> bool {
        let s = &self.sensing;
        s.layout == Layout::Compact && (s.landmark_neighbors.is_some() || s.radius.is_some())
    }

    /// Whether agents are seen in compact slots, each with its role: mpe2 1.2's compact partial
    /// observation of agents. Otherwise every other agent has its own slot.
    fn compact_agents(&self) -> bool {
        let s = &self.sensing;
        s.layout == Layout::Compact && (s.agent_neighbors.is_some() || s.radius.is_some())
    }

    /// The other agents as agent `i` observes them: compact or in their own slots.
    fn agent_group(&self, i: usize) -> super::sensing::Group<impl Iterator<Item = usize> + Clone> {
        let layout = if self.compact_agents() {
            Layout::Compact
        } else {
            Layout::Masked
        };
        self.sensing
            .agents(sensing::others(self.n_agents(), i))
            .with_layout(layout)
    }

    fn n_agents(&self) -> usize {
        self.num_adv + self.num_good
    }

    fn food(&self) -> std::ops::Range<usize> {
        let s = self.n_agents() + self.num_obstacles;
        s..s + self.num_food
    }

    fn forests(&self) -> std::ops::Range<usize> {
        let s = self.food().end;
        s..s + self.num_forests
    }

    /// Bit f set when entity `e` is inside forest f (the argument check allows at most 64 forests).
    fn forest_mask(&self, world: &World, e: usize) -> u64 {
        let mut m = 0u64;
        for (k, f) in self.forests().enumerate() {
            if world.overlaps(e, f) {
                m |= 1 << k;
            }
        }
        m
    }
}

impl Scenario for WorldComm {
    fn make_world(&self) -> World {
        let mut es: Vec<Entity> = (0..self.n_agents())
            .map(|i| {
                let adv = i < self.num_adv;
                let name = if i == 0 && adv {
                    super::agent_name(self.flavour, "leadadversary", 0, 0)
                } else if adv {
                    super::agent_name(self.flavour, "adversary", i - 1, i)
                } else {
                    super::agent_name(self.flavour, "agent", i - self.num_adv, i)
                };
                let mut a = Entity::agent(name);
                a.silent = i > 0;
                a.adversary = adv;
                a.size = if adv { 0.075 } else { 0.045 };
                a.accel = Some(if adv { 3.0 } else { 4.0 });
                a.max_speed = Some(if adv { 1.0 } else { 1.3 });
                a
            })
            .collect();
        es.extend(landmarks("landmark", self.num_obstacles, 0.2, true));
        es.extend(landmarks("food", self.num_food, 0.03, false));
        es.extend(landmarks("forest", self.num_forests, 0.3, false));
        World::new(es, self.n_agents(), 4)
    }

    fn reset(&mut self, world: &mut World, rng: &mut Rng) {
        let n = self.n_agents();
        for (i, e) in world.entities.iter_mut().enumerate().take(n) {
            let mut c = if i < self.num_adv {
                [0.95, 0.45, 0.45]
            } else {
                [0.45, 0.95, 0.45]
            };
            if i == 0 && self.num_adv > 0 {
                c.iter_mut().for_each(|x| *x -= 0.3);
            }
            set_color(&mut e.color, &c);
        }
        for i in n..world.entities.len() {
            set_color(&mut world.entities[i].color, &[0.25, 0.25, 0.25]);
        }
        for i in self.food() {
            set_color(&mut world.entities[i].color, &[0.15, 0.15, 0.65]);
        }
        for i in self.forests() {
            set_color(&mut world.entities[i].color, &[0.6, 0.9, 0.6]);
        }
        let total = world.entities.len();
        place(world, rng, 0..n, -1.0, 1.0);
        place(world, rng, n..total, -0.9, 0.9);
        place(world, rng, self.food(), -0.9, 0.9);
        place(world, rng, self.forests(), -0.9, 0.9);
        clear_dynamics(world);
    }

    fn obs_dim(&self, world: &World, i: usize) -> usize {
        let landmarks = self
            .sensing
            .landmarks(self.n_agents()..world.entities.len());
        let per_landmark = if self.landmark_colors() {
            2 + DIM_COLOR
        } else {
            2
        };
        let agents = self.agent_group(i);
        let (roles, vels) = if self.compact_agents() {
            (DIM_ROLE * agents.slot_count(), 2 * agents.slot_count())
        } else {
            let good = |j| j >= self.num_adv;
            (0, 2 * agents.kept_slot_count(good))
        };
        let comm = if i < self.num_adv { 4 } else { 0 };
        4 + per_landmark * landmarks.slot_count()
            + 2 * agents.slot_count()
            + roles
            + vels
            + self.num_forests
            + comm
    }

    fn observe(&self, world: &World, i: usize, out: &mut [f64]) {
        let n = self.n_agents();
        let is_adv = i < self.num_adv;
        let mine = self.forest_mask(world, i);
        let mut w = ObsWriter::new(out);
        w.push2(world.vel[i]);
        w.push2(world.pos[i]);
        let landmarks = self.sensing.landmarks(n..world.entities.len());
        landmarks.for_each_slot(world, i, |_| true, |s| w.push2(s.rel(world, i)));
        if self.landmark_colors() {
            landmarks.for_each_slot(
                world,
                i,
                |_| true,
                |s| match s.seen {
                    Some(l) => w.extend(&world.entities[l].color),
                    None => w.zeros(DIM_COLOR),
                },
            );
        }
        // Agent j can be seen when some forest holds both, or neither is in a forest, or i leads.
        let unhidden = |j: usize| {
            let theirs = self.forest_mask(world, j);
            mine & theirs != 0 || (mine == 0 && theirs == 0) || self.is_leader(i)
        };
        let agents = self.agent_group(i);
        agents.for_each_slot(world, i, unhidden, |s| w.push2(s.rel(world, i)));
        let good = |j: usize| j >= self.num_adv;
        let other_vel = |w: &mut ObsWriter| {
            agents.for_each_kept_slot(world, i, unhidden, good, |j| {
                w.push2(j.map_or([0.0; 2], |j| world.vel[j]))
            })
        };
        if self.compact_agents() {
            agents.for_each_slot(world, i, unhidden, |s| {
                let role = s.seen.map_or([0.0; DIM_ROLE], |j| {
                    let (leader, adv) = (self.is_leader(j), j < self.num_adv);
                    [
                        !adv as u8 as f64,
                        (adv && !leader) as u8 as f64,
                        leader as u8 as f64,
                    ]
                });
                w.extend(&role);
            });
        }
        let in_forest = |w: &mut ObsWriter| {
            for k in 0..self.num_forests {
                w.push(if mine >> k & 1 == 1 { 1.0 } else { -1.0 });
            }
        };
        if is_adv {
            other_vel(&mut w);
            in_forest(&mut w);
            w.extend(world.comm_of(0));
        } else {
            in_forest(&mut w);
            other_vel(&mut w);
        }
    }

    fn rewards(&self, world: &World, out: &mut [f64]) {
        let n = self.n_agents();
        let mut catches = 0;
        for g in self.num_adv..n {
            for a in 0..self.num_adv {
                catches += world.overlaps(g, a) as u32;
            }
        }
        for (a, r) in out.iter_mut().enumerate().take(self.num_adv) {
            let nearest = (self.num_adv..n)
                .map(|g| world.dist(g, a))
                .fold(f64::INFINITY, f64::min);
            let mut rew = 0.0;
            rew -= 0.1 * nearest;
            for _ in 0..catches {
                rew += 5.0;
            }
            *r = rew;
        }
        for (g, r) in out.iter_mut().enumerate().take(n).skip(self.num_adv) {
            let mut rew = 0.0;
            for a in 0..self.num_adv {
                if world.overlaps(a, g) {
                    rew -= 5.0;
                }
            }
            rew -= 2.0 * bound(world.pos[g][0].abs());
            rew -= 2.0 * bound(world.pos[g][1].abs());
            for f in self.food() {
                if world.overlaps(g, f) {
                    rew += 2.0;
                }
            }
            let nearest = self
                .food()
                .map(|f| world.dist(f, g))
                .fold(f64::INFINITY, f64::min);
            // The original adds the food distance (a sign slip that mpe2 fixed).
            match self.flavour {
                Flavour::Mpe2 => rew -= 0.05 * nearest,
                Flavour::OpenAi => rew += 0.05 * nearest,
            }
            *r = rew;
        }
    }

    fn indicators(&self, world: &World) -> Indicators {
        super::chase_indicators(world, self.num_adv, self.n_agents())
    }

    fn benchmark_data(&self, world: &World, i: usize) -> Benchmark {
        super::chase_benchmark(world, self.num_adv, self.n_agents(), i)
    }
}
