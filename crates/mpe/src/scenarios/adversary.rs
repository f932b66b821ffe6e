//! `simple_adversary`: physical deception. Good agents cover the goal landmark while hiding which
//! one it is from an adversary that does not know it.
//!
//! Agents, in order: `adversary_0`, then `agent_0 … agent_{N−1}` (openai: `agent 0` is the
//! adversary, `agent 1 … agent N` the good agents); size 0.15, no collisions, silent. Landmarks
//! `landmark 0 … landmark N−1`: size 0.08, no collisions. One landmark, drawn at reset, is the
//! goal of every good agent. No entity collides, so there are no contact forces. Communication
//! size 2.
//!
//! Actions: `Box(0, 1, (5,))` or `Discrete(5)` for every agent.
//!
//! Reward:
//! - adversary: mpe2 `−‖p_adv − p_goal‖`; openai `−‖p_adv − p_goal‖²`.
//! - every good agent, the same value in both flavours:
//!   `−min_g ‖p_g − p_goal‖ + ‖p_adv − p_goal‖` (nearest good agent to the goal).
//!
//! Observation (relative positions `p_other − p_self`, other agents in world order; neither role
//! sees its own position or velocity):
//! - adversary (4N; 8 by default): `[landmark_rel_positions (2N), other_agent_rel_positions (2N)]`.
//! - good agent (2 + 4N; 10 by default): `[goal_rel_position (2), landmark_rel_positions (2N),
//!   other_agent_rel_positions (2N)]`.
//!
//! With partial observability the landmark and other-agent slots are those seen; a good agent
//! always sees the goal.
//!
//! Constructor arguments:
//! - `N=2`: good agents and landmarks (there is always exactly one adversary).
//! - `max_cycles=25`: episode length (truncation); openai flavour: none unless given.
//! - `continuous_actions=false` (mpe2 only): action vectors if true, discrete indices if false;
//!   the openai flavour always takes action vectors.
//! - `num_agent_neighbors=None`, `num_landmark_neighbors=None`, `radius=None`,
//!   `knn_mode=compact` (mpe2 only): partial observability
//!   ([docs/environment.md §4.1](../../../docs/environment.md#41-partial-observability)).

use super::sensing;
use super::{
    landmarks, scatter, set_color, sq_dist, Benchmark, BenchmarkValue, Goals, Indicators,
    ObsWriter, Scenario, Sensing,
};
use crate::rng::Rng;
use crate::world::{Entity, World};
use crate::Flavour;

#[derive(Clone, Debug)]
pub(crate) struct Adversary {
    flavour: Flavour,
    n: usize,
    goal: usize,
    sensing: Sensing,
}

impl Adversary {
    pub(crate) fn new(flavour: Flavour, n: usize, sensing: Sensing) -> Self {
        Adversary {
            flavour,
            n,
            goal: 0,
            sensing,
        }
    }

    /// The landmarks.
    fn landmarks(&self) -> std::ops::Range<usize> {
        self.n + 1..2 * self.n + 1
    }

    /// Entity index of the goal landmark.
    fn goal_entity(&self) -> usize {
        self.n + 1 + self.goal
    }

    fn color(&self, world: &mut World) {
        for (i, e) in world.entities.iter_mut().enumerate() {
            let c = if i == 0 {
                [0.85, 0.35, 0.35]
            } else if i <= self.n {
                [0.35, 0.35, 0.85]
            } else {
                [0.15, 0.15, 0.15]
            };
            set_color(&mut e.color, &c);
        }
        set_color(
            &mut world.entities[self.goal_entity()].color,
            &[0.15, 0.65, 0.15],
        );
    }
}

impl Scenario for Adversary {
    fn make_world(&self) -> World {
        let mut es: Vec<Entity> = (0..=self.n)
            .map(|i| {
                let name = if i == 0 {
                    super::agent_name(self.flavour, "adversary", 0, 0)
                } else {
                    super::agent_name(self.flavour, "agent", i - 1, i)
                };
                let mut a = Entity::agent(name);
                a.size = 0.15;
                a.collide = false;
                a.silent = true;
                a.adversary = i == 0;
                a
            })
            .collect();
        es.extend(landmarks("landmark", self.n, 0.08, false));
        World::new(es, self.n + 1, 2)
    }

    fn reset(&mut self, world: &mut World, rng: &mut Rng) {
        self.goal = rng.integers(self.n as u32) as usize;
        self.color(world);
        scatter(world, rng);
    }

    fn obs_dim(&self, _world: &World, i: usize) -> usize {
        let landmarks = self.sensing.landmarks(self.landmarks()).slot_count();
        let others = self
            .sensing
            .agents(sensing::others(self.n + 1, i))
            .slot_count();
        let goal = if i == 0 { 0 } else { 2 };
        goal + 2 * landmarks + 2 * others
    }

    fn observe(&self, world: &World, i: usize, out: &mut [f64]) {
        let mut w = ObsWriter::new(out);
        if i > 0 {
            // The goal is the good agents' private information: seen at any distance.
            w.push2(world.rel(i, self.goal_entity()));
        }
        let all = |_| true;
        let landmarks = self.sensing.landmarks(self.landmarks());
        landmarks.for_each_slot(world, i, all, |s| w.push2(s.rel(world, i)));
        let others = self.sensing.agents(sensing::others(self.n + 1, i));
        others.for_each_slot(world, i, all, |s| w.push2(s.rel(world, i)));
    }

    fn rewards(&self, world: &World, out: &mut [f64]) {
        let goal = self.goal_entity();
        let adv_dist = world.dist(0, goal);
        out[0] = match self.flavour {
            Flavour::Mpe2 => -adv_dist,
            Flavour::OpenAi => {
                let d = world.rel(goal, 0);
                -(d[0] * d[0] + d[1] * d[1])
            }
        };
        let mut nearest = f64::INFINITY;
        for g in 1..=self.n {
            nearest = nearest.min(world.dist(g, goal));
        }
        let good = -nearest + (0.0 + adv_dist);
        out[1..=self.n].fill(good);
    }

    fn indicators(&self, world: &World) -> Indicators {
        let goal = self.goal_entity();
        let nearest = (1..=self.n)
            .map(|g| world.dist(g, goal))
            .fold(f64::INFINITY, f64::min);
        Indicators {
            occupied_landmarks: (nearest < 0.1) as u32,
            min_dist: nearest,
            ..Default::default()
        }
    }

    /// The adversary's squared distance to the goal; a good agent's squared distances to every
    /// landmark, then to the goal.
    fn benchmark_data(&self, world: &World, i: usize) -> Benchmark {
        let goal = self.goal_entity();
        if i == 0 {
            return Benchmark::Value(BenchmarkValue::Float(sq_dist(world, i, goal)));
        }
        let landmarks = self.n + 1..=2 * self.n;
        Benchmark::Tuple(
            landmarks
                .chain([goal])
                .map(|l| BenchmarkValue::Float(sq_dist(world, i, l)))
                .collect(),
        )
    }

    fn goals(&self) -> Goals {
        Goals::landmark(self.goal)
    }

    fn set_goals(&mut self, world: &mut World, goals: &Goals) -> Result<(), String> {
        self.goal = super::goal_landmark(goals, self.n, "simple_adversary")?;
        self.color(world);
        Ok(())
    }
}
