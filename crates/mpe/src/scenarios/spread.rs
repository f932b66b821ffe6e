//! `simple_spread`: cooperative navigation. N agents should cover N landmarks without colliding.
//!
//! Agents: `agent_0 … agent_{N−1}` (openai: `agent i`), size 0.15, colliding with each other,
//! silent. Landmarks `landmark 0 … landmark N−1`, size 0.05, no collisions. Communication size 2.
//!
//! Actions: `Box(0, 1, (5,))` or `Discrete(5)` for every agent.
//!
//! Reward, with `g = −Σ_l min_j ‖p_j − p_l‖` (minus each landmark's distance to its nearest
//! agent, summed over landmarks):
//! - mpe2: agent i gets `g·(1 − local_ratio) + local_i·local_ratio`, where `local_i` is −1 for
//!   every *other* agent overlapping agent i (centres closer than 0.3).
//! - openai: agent i's own reward is `g` minus 1 for every agent overlapping it, itself included
//!   (so at most `g − 1`); every agent receives the sum of the own rewards over all agents.
//!
//! Observation (6N; 18 for N = 3), the same layout for every agent:
//! `[self_vel (2), self_pos (2), landmark_rel_positions (2N), other_agent_rel_positions (2(N−1)),
//! communication (2(N−1))]`. Relative positions are `p_other − p_self`, other agents in world
//! order; `communication` holds the other agents' communication states, always zeros because
//! every agent is silent. With partial observability the landmark slots, and the other agents'
//! position and communication slots (aligned), are those of the landmarks and agents seen.
//!
//! Constructor arguments:
//! - `N=3`: number of agents and of landmarks.
//! - `local_ratio=0.5` (mpe2 only): weight of the local reward, in [0, 1].
//! - `max_cycles=25`: episode length (truncation); openai flavour: none unless given.
//! - `continuous_actions=false` (mpe2 only): action vectors if true, discrete indices if false;
//!   the openai flavour always takes action vectors.
//! - `terminate_on_success=false` (mpe2 only): end the episode (every agent terminated) once
//!   every landmark has an agent within 0.1 of it.
//! - `curriculum=false` (mpe2 only): mpe2's two-stage curriculum. At stage 0 (where an
//!   environment starts) `local_i` is 0, no collision penalty; from stage 1 on the reward is the
//!   one above. The stage is set by [`Env::set_curriculum_stage`](crate::Env::set_curriculum_stage)
//!   (mpe2's `advance_curriculum` / `set_curriculum_stage`) and kept across resets; without
//!   `curriculum` it changes nothing.
//! - `num_agent_neighbors=None`, `num_landmark_neighbors=None`, `radius=None`,
//!   `knn_mode=compact` (mpe2 only): partial observability
//!   ([docs/environment.md §4.1](../../../docs/environment.md#41-partial-observability)): `4 + 2L' + 4A'`
//!   values for `L'` landmark and `A'` agent slots.
//!
//! Benchmark data (mpe2's `benchmark_data`), the same tuple for every agent but the collisions:
//! `(g − collisions_i, collisions_i, −g, occupied)`, where `collisions_i` counts the other agents
//! overlapping agent i and `occupied` the landmarks with an agent within 0.1.

use super::sensing;
use super::{
    agent_collisions, landmarks, occupied, scatter, set_color, Benchmark, BenchmarkValue,
    Indicators, ObsWriter, Scenario, Sensing,
};
use crate::rng::Rng;
use crate::world::{Entity, World};
use crate::Flavour;

#[derive(Clone, Debug)]
pub(crate) struct Spread {
    flavour: Flavour,
    n: usize,
    local_ratio: f64,
    terminate_on_success: bool,
    curriculum: bool,
    /// The curriculum stage (mpe2's `curriculum_stage`): 0 or 1.
    stage: usize,
    sensing: Sensing,
}

/// mpe2's `CAPTURE_RADIUS`: a landmark is covered by an agent whose centre is nearer than this.
const CAPTURE_RADIUS: f64 = 0.1;

impl Spread {
    pub(crate) fn new(
        flavour: Flavour,
        n: usize,
        local_ratio: f64,
        terminate_on_success: bool,
        curriculum: bool,
        sensing: Sensing,
    ) -> Self {
        Spread {
            flavour,
            n,
            local_ratio,
            terminate_on_success,
            curriculum,
            stage: 0,
            sensing,
        }
    }

    /// Whether the collision penalty counts: always, except at stage 0 of a curriculum.
    fn collision_penalty(&self) -> bool {
        !self.curriculum || self.stage >= 1
    }

    /// Other agents overlapping agent `i` (mpe2's local collision count).
    fn collisions_of(&self, world: &World, i: usize) -> u32 {
        (0..self.n)
            .filter(|&j| j != i && world.overlaps(j, i))
            .count() as u32
    }

    /// `−Σ_l min_j ‖p_j − p_l‖`, accumulated from 0 in landmark order.
    fn coverage(&self, world: &World) -> f64 {
        let mut g = 0.0;
        for l in self.n..2 * self.n {
            let mut m = f64::INFINITY;
            for a in 0..self.n {
                m = m.min(world.dist(a, l));
            }
            g -= m;
        }
        g
    }
}

impl Scenario for Spread {
    fn make_world(&self) -> World {
        let mut es: Vec<Entity> = (0..self.n)
            .map(|i| {
                let mut a = Entity::agent(super::agent_name(self.flavour, "agent", i, i));
                a.size = 0.15;
                a.silent = true;
                a
            })
            .collect();
        es.extend(landmarks("landmark", self.n, 0.05, false));
        World::new(es, self.n, 2)
    }

    fn reset(&mut self, world: &mut World, rng: &mut Rng) {
        for (i, e) in world.entities.iter_mut().enumerate() {
            let c = if i < self.n {
                [0.35, 0.35, 0.85]
            } else {
                [0.25, 0.25, 0.25]
            };
            set_color(&mut e.color, &c);
        }
        scatter(world, rng);
    }

    fn obs_dim(&self, _world: &World, i: usize) -> usize {
        let landmarks = self.sensing.landmarks(self.n..2 * self.n).slot_count();
        let others = self.sensing.agents(sensing::others(self.n, i)).slot_count();
        4 + 2 * landmarks + 4 * others
    }

    fn observe(&self, world: &World, i: usize, out: &mut [f64]) {
        let mut w = ObsWriter::new(out);
        w.push2(world.vel[i]);
        w.push2(world.pos[i]);
        let all = |_| true;
        let landmarks = self.sensing.landmarks(self.n..2 * self.n);
        landmarks.for_each_slot(world, i, all, |s| w.push2(s.rel(world, i)));
        let others = self.sensing.agents(sensing::others(self.n, i));
        others.for_each_slot(world, i, all, |s| w.push2(s.rel(world, i)));
        others.for_each_slot(world, i, all, |s| match s.seen {
            Some(j) => w.extend(world.comm_of(j)),
            None => w.zeros(world.dim_c),
        });
    }

    fn rewards(&self, world: &World, out: &mut [f64]) {
        let n = self.n;
        match self.flavour {
            Flavour::Mpe2 => {
                let g = self.coverage(world);
                for (i, r) in out.iter_mut().enumerate().take(n) {
                    // −1 per other agent overlapping agent i (exact: a small integer).
                    let local = if self.collision_penalty() {
                        -f64::from(self.collisions_of(world, i))
                    } else {
                        0.0
                    };
                    *r = g * (1.0 - self.local_ratio) + local * self.local_ratio;
                }
            }
            Flavour::OpenAi => {
                // Each agent's own reward counts itself as a collision; every agent gets the sum.
                let g = self.coverage(world);
                let mut shared = 0.0;
                for i in 0..n {
                    let mut own = g;
                    for j in 0..n {
                        if world.overlaps(j, i) {
                            own -= 1.0;
                        }
                    }
                    shared += own;
                }
                out[..n].fill(shared);
            }
        }
    }

    fn is_terminal(&self, world: &World) -> bool {
        self.terminate_on_success
            && (self.n..2 * self.n).all(|l| (0..self.n).any(|a| world.dist(a, l) < CAPTURE_RADIUS))
    }

    fn indicators(&self, world: &World) -> Indicators {
        Indicators {
            collisions: agent_collisions(world, 0..self.n),
            occupied_landmarks: occupied(world, 0..self.n, self.n..2 * self.n),
            captures: 0,
            min_dist: -self.coverage(world),
        }
    }

    fn benchmark_data(&self, world: &World, i: usize) -> Benchmark {
        // mpe2 sums `rew -= d` and `min_dists += d` over landmarks, then `rew -= 1` per collision.
        let (mut rew, mut min_dists, mut occupied) = (0.0, 0.0, 0);
        for l in self.n..2 * self.n {
            let d = (0..self.n)
                .map(|a| world.dist(a, l))
                .fold(f64::INFINITY, f64::min);
            min_dists += d;
            rew -= d;
            occupied += (d < CAPTURE_RADIUS) as i64;
        }
        let collisions = self.collisions_of(world, i);
        for _ in 0..collisions {
            rew -= 1.0;
        }
        Benchmark::Tuple(vec![
            BenchmarkValue::Float(rew),
            BenchmarkValue::Int(collisions.into()),
            BenchmarkValue::Float(min_dists),
            BenchmarkValue::Int(occupied),
        ])
    }

    fn curriculum_stages(&self) -> usize {
        2
    }

    fn curriculum_stage(&self) -> usize {
        self.stage
    }

    fn set_curriculum_stage(&mut self, stage: usize) {
        self.stage = stage;
    }
}
