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
//! Constructor arguments:
//! - `num_good=2`: good agents G.
//! - `num_adversaries=4`: adversaries A, the leader included.
//! - `num_obstacles=1`: obstacles L.
//! - `num_food=2`: food F.
//! - `num_forests=2`: forests R (at most 64).
//! - `max_cycles=25`: episode length (truncation); openai flavour: none unless given.
//! - `continuous_actions=false` (mpe2 only): action vectors if true, discrete indices if false;
//!   the openai flavour always takes action vectors.

use super::{
    bound, clear_dynamics, landmarks, place, set_color, Benchmark, Indicators, ObsWriter, Params,
    Scenario,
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
}

impl WorldComm {
    pub(crate) fn new(flavour: Flavour, p: &Params) -> Self {
        WorldComm {
            flavour,
            num_good: p.num_good,
            num_adv: p.num_adversaries,
            num_obstacles: p.num_obstacles,
            num_food: p.num_food,
            num_forests: p.num_forests,
        }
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
        let landmarks = world.n_landmarks();
        let base = 4 + 2 * landmarks + 2 * (self.n_agents() - 1) + self.num_forests;
        if i < self.num_adv {
            base + 2 * self.num_good + 4
        } else {
            base + 2 * (self.num_good - 1)
        }
    }

    fn observe(&self, world: &World, i: usize, out: &mut [f64]) {
        let n = self.n_agents();
        let is_adv = i < self.num_adv;
        let is_leader = i == 0 && is_adv;
        let mine = self.forest_mask(world, i);
        let mut w = ObsWriter::new(out);
        w.push2(world.vel[i]);
        w.push2(world.pos[i]);
        for l in n..world.entities.len() {
            w.push2(world.rel(i, l));
        }
        // Every other agent's position, or zeros when a forest hides it.
        for j in (0..n).filter(|&j| j != i) {
            let theirs = self.forest_mask(world, j);
            let visible = mine & theirs != 0 || (mine == 0 && theirs == 0) || is_leader;
            w.push2(if visible { world.rel(i, j) } else { [0.0, 0.0] });
        }
        let other_vel = |w: &mut ObsWriter| {
            for j in (self.num_adv..n).filter(|&j| j != i) {
                let theirs = self.forest_mask(world, j);
                let visible = mine & theirs != 0 || (mine == 0 && theirs == 0) || is_leader;
                w.push2(if visible { world.vel[j] } else { [0.0, 0.0] });
            }
        };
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
