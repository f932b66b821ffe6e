//! `simple_tag`: predator–prey. Slower adversaries chase faster good agents among obstacles.
//!
//! Agents, in order: adversaries `adversary_0 … adversary_{A−1}` (size 0.075, accel 3.0, max
//! speed 1.0), then good agents `agent_0 … agent_{G−1}` (size 0.05, accel 4.0, max speed 1.3);
//! openai: `agent i` for every agent. All collide, all are silent. Obstacles
//! `landmark 0 … landmark L−1`: size 0.2, collide, immovable. Communication size 2.
//!
//! Actions: `Box(0, 1, (5,))` or `Discrete(5)` for every agent.
//!
//! Reward (both flavours):
//! - adversary: +10 for every overlapping (good agent, adversary) pair, over all pairs: every
//!   adversary receives the team total.
//! - good agent: −10 for every adversary overlapping it, then minus `bound(|x|) + bound(|y|)` of
//!   its position, where `bound(v)` is 0 below 0.9, `10·(v − 0.9)` below 1 and
//!   `min(exp(2v − 2), 10)` from 1 on.
//!
//! Observation of agent i (A adversaries, G good agents, L obstacles):
//! `[self_vel (2), self_pos (2), landmark_rel_positions (2L), other_agent_rel_positions (2(A+G−1)),
//! other_good_agent_vels (2 per good agent other than i)]`, relative positions `p_other − p_self`,
//! others in world order.
//! - adversary: 4 + 2L + 2(A+G−1) + 2G values (16 by default);
//! - good agent: 4 + 2L + 2(A+G−1) + 2(G−1) values (14 by default: a single prey sees no
//!   velocities).
//!
//! With partial observability the obstacle and other-agent slots are those seen; velocity slots
//! follow the agent slots in the compact layout of a cap or radius (zeros for adversaries and
//! empty slots), and are one per other good agent otherwise (zeros where not seen).
//!
//! Constructor arguments:
//! - `num_good=1`: good agents G.
//! - `num_adversaries=3`: adversaries A.
//! - `num_obstacles=2`: obstacles L.
//! - `max_cycles=25`: episode length (truncation); openai flavour: none unless given.
//! - `continuous_actions=false` (mpe2 only): action vectors if true, discrete indices if false;
//!   the openai flavour always takes action vectors.
//! - `terminate_on_success=false` (mpe2 only): end the episode (every agent terminated) once
//!   every good agent touches an adversary.
//! - `curriculum=false` (mpe2 only): mpe2's three-stage curriculum. At each reset the prey get
//!   `1.3·f` maximum speed and `4·f` acceleration, `f` = 0.5, 0.75, 1 at stages 0, 1, 2 (set by
//!   [`Env::set_curriculum_stage`](crate::Env::set_curriculum_stage), kept across resets).
//! - `num_agent_neighbors=None`, `num_landmark_neighbors=None`, `radius=None`,
//!   `knn_mode=compact` (mpe2 only): partial observability
//!   ([docs/environment.md §4.1](../../../docs/environment.md#41-partial-observability)).
//!
//! Benchmark data (mpe2's `benchmark_data`): an adversary's count of the prey it touches; 0 for
//! the prey.

use super::sensing;
use super::{
    bound, clear_dynamics, landmarks, place, set_color, Benchmark, Indicators, ObsWriter, Params,
    Scenario, Sensing,
};
use crate::rng::Rng;
use crate::world::{Entity, World};
use crate::Flavour;

#[derive(Clone, Debug)]
pub(crate) struct Tag {
    flavour: Flavour,
    num_good: usize,
    num_adv: usize,
    num_obstacles: usize,
    terminate_on_success: bool,
    curriculum: bool,
    /// The curriculum stage (mpe2's `curriculum_stage`), an index into [`PREY_SPEED_FACTORS`].
    stage: usize,
    sensing: Sensing,
}

/// The prey's speed factor at each curriculum stage (mpe2's `CURRICULUM_STAGES`).
const PREY_SPEED_FACTORS: [f64; 3] = [0.5, 0.75, 1.0];
/// The prey's maximum speed and acceleration at full difficulty (and without a curriculum).
const PREY_MAX_SPEED: f64 = 1.3;
const PREY_ACCEL: f64 = 4.0;

impl Tag {
    pub(crate) fn new(flavour: Flavour, p: &Params) -> Self {
        Tag {
            flavour,
            num_good: p.num_good,
            num_adv: p.num_adversaries,
            num_obstacles: p.num_obstacles,
            terminate_on_success: p.terminate_on_success,
            curriculum: p.curriculum,
            stage: 0,
            sensing: p.sensing,
        }
    }

    fn n_agents(&self) -> usize {
        self.num_adv + self.num_good
    }

    /// The obstacles.
    fn obstacles(&self) -> std::ops::Range<usize> {
        self.n_agents()..self.n_agents() + self.num_obstacles
    }
}

impl Scenario for Tag {
    fn make_world(&self) -> World {
        let mut es: Vec<Entity> = (0..self.n_agents())
            .map(|i| {
                let adv = i < self.num_adv;
                let (role, idx) = if adv {
                    ("adversary", i)
                } else {
                    ("agent", i - self.num_adv)
                };
                let mut a = Entity::agent(super::agent_name(self.flavour, role, idx, i));
                a.silent = true;
                a.adversary = adv;
                a.size = if adv { 0.075 } else { 0.05 };
                a.accel = Some(if adv { 3.0 } else { PREY_ACCEL });
                a.max_speed = Some(if adv { 1.0 } else { PREY_MAX_SPEED });
                a
            })
            .collect();
        es.extend(landmarks("landmark", self.num_obstacles, 0.2, true));
        World::new(es, self.n_agents(), 2)
    }

    fn reset(&mut self, world: &mut World, rng: &mut Rng) {
        let n = self.n_agents();
        for (i, e) in world.entities.iter_mut().enumerate() {
            let c = if i < self.num_adv {
                [0.85, 0.35, 0.35]
            } else if i < n {
                [0.35, 0.85, 0.35]
            } else {
                [0.25, 0.25, 0.25]
            };
            set_color(&mut e.color, &c);
        }
        place(world, rng, 0..n, -1.0, 1.0);
        place(world, rng, n..n + self.num_obstacles, -0.9, 0.9);
        clear_dynamics(world);
        if self.curriculum {
            // The stage's prey speed takes effect at the reset, as in mpe2.
            let f = PREY_SPEED_FACTORS[self.stage];
            for prey in &mut world.entities[self.num_adv..n] {
                prey.max_speed = Some(PREY_MAX_SPEED * f);
                prey.accel = Some(PREY_ACCEL * f);
            }
        }
    }

    fn obs_dim(&self, _world: &World, i: usize) -> usize {
        let good = |j| j >= self.num_adv;
        let others = self.sensing.agents(sensing::others(self.n_agents(), i));
        4 + 2 * self.sensing.landmarks(self.obstacles()).slot_count()
            + 2 * others.slot_count()
            + 2 * others.kept_slot_count(good)
    }

    fn observe(&self, world: &World, i: usize, out: &mut [f64]) {
        let mut w = ObsWriter::new(out);
        w.push2(world.vel[i]);
        w.push2(world.pos[i]);
        let all = |_| true;
        let obstacles = self.sensing.landmarks(self.obstacles());
        obstacles.for_each_slot(world, i, all, |s| w.push2(s.rel(world, i)));
        let others = self.sensing.agents(sensing::others(self.n_agents(), i));
        others.for_each_slot(world, i, all, |s| w.push2(s.rel(world, i)));
        // The velocities of the good agents seen.
        let good = |j| j >= self.num_adv;
        others.for_each_kept_slot(world, i, all, good, |j| {
            w.push2(j.map_or([0.0; 2], |j| world.vel[j]))
        });
    }

    fn rewards(&self, world: &World, out: &mut [f64]) {
        let n = self.n_agents();
        let mut caught = 0.0;
        for g in self.num_adv..n {
            for a in 0..self.num_adv {
                if world.overlaps(g, a) {
                    caught += 10.0;
                }
            }
        }
        out[..self.num_adv].fill(caught);
        for (g, r) in out.iter_mut().enumerate().take(n).skip(self.num_adv) {
            let mut rew = 0.0;
            for a in 0..self.num_adv {
                if world.overlaps(a, g) {
                    rew -= 10.0;
                }
            }
            rew -= bound(world.pos[g][0].abs());
            rew -= bound(world.pos[g][1].abs());
            *r = rew;
        }
    }

    /// With `terminate_on_success` (mpe2 only): every good agent touches an adversary.
    fn is_terminal(&self, world: &World) -> bool {
        self.terminate_on_success
            && (self.num_adv..self.n_agents())
                .all(|g| (0..self.num_adv).any(|a| world.overlaps(g, a)))
    }

    fn indicators(&self, world: &World) -> Indicators {
        super::chase_indicators(world, self.num_adv, self.n_agents())
    }

    fn benchmark_data(&self, world: &World, i: usize) -> Benchmark {
        super::chase_benchmark(world, self.num_adv, self.n_agents(), i)
    }

    fn curriculum_stages(&self) -> usize {
        PREY_SPEED_FACTORS.len()
    }

    fn curriculum_stage(&self) -> usize {
        self.stage
    }

    fn set_curriculum_stage(&mut self, stage: usize) {
        self.stage = stage;
    }
}
