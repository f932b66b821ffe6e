//! `simple_push`: keep-away. A good agent heads for the goal; an adversary pushes it away.
//!
//! Agents, in order: `adversary_0`, `agent_0` (openai: `agent 0`, `agent 1`); size 0.05,
//! colliding with each other, silent. Landmarks `landmark 0`, `landmark 1`: size 0.05, no
//! collisions, colours (0.1, 0.9, 0.1) and (0.1, 0.1, 0.9). One landmark, drawn at reset, is the
//! goal; the good agent's colour, (0.25, 0.25, 0.25) with 0.5 added to channel `goal + 1`, tells
//! it which. Communication size 2.
//!
//! Actions: `Box(0, 1, (5,))` or `Discrete(5)` for both agents.
//!
//! Reward (both flavours):
//! - good agent: `−‖p_good − p_goal‖`.
//! - adversary: `‖p_good − p_goal‖ − ‖p_adv − p_goal‖`.
//!
//! Observation (relative positions `p_other − p_self`):
//! - adversary (8): `[self_vel (2), landmark_rel_positions (4), good_agent_rel_position (2)]`; it
//!   is not told the goal.
//! - good agent (19): `[self_vel (2), goal_rel_position (2), self_colour (3),
//!   landmark_rel_positions (4), landmark_colours (6), adversary_rel_position (2)]`.
//!
//! With partial observability the landmark slots (positions and the good agent's colour slots,
//! aligned) and the other agent's slot are those seen; the good agent always sees its goal.
//!
//! Constructor arguments:
//! - `max_cycles=25`: episode length (truncation); openai flavour: none unless given.
//! - `continuous_actions=false` (mpe2 only): action vectors if true, discrete indices if false;
//!   the openai flavour always takes action vectors.
//! - `num_agent_neighbors=None`, `num_landmark_neighbors=None`, `radius=None`,
//!   `knn_mode=compact` (mpe2 only): partial observability
//!   ([docs/environment.md §4.1](../../../docs/environment.md#41-partial-observability)).

use super::{
    agent_collisions, landmarks, scatter, set_color, Goals, Indicators, ObsWriter, Scenario,
    Sensing,
};
use crate::rng::Rng;
use crate::world::{Entity, World};
use crate::Flavour;

const LANDMARKS: usize = 2;

#[derive(Clone, Debug)]
pub(crate) struct Push {
    flavour: Flavour,
    goal: usize,
    sensing: Sensing,
}

/// Entries of a colour.
const DIM_COLOR: usize = 3;

impl Push {
    pub(crate) fn new(flavour: Flavour, sensing: Sensing) -> Self {
        Push {
            flavour,
            goal: 0,
            sensing,
        }
    }

    fn color(&self, world: &mut World) {
        for l in 0..LANDMARKS {
            let mut c = [0.1, 0.1, 0.1];
            c[l + 1] += 0.8;
            set_color(&mut world.entities[2 + l].color, &c);
        }
        set_color(&mut world.entities[0].color, &[0.75, 0.25, 0.25]);
        let mut c = [0.25, 0.25, 0.25];
        c[self.goal + 1] += 0.5;
        set_color(&mut world.entities[1].color, &c);
    }
}

impl Scenario for Push {
    fn make_world(&self) -> World {
        let mut es = Vec::new();
        for i in 0..2 {
            let name = if i == 0 {
                super::agent_name(self.flavour, "adversary", 0, 0)
            } else {
                super::agent_name(self.flavour, "agent", 0, 1)
            };
            let mut a = Entity::agent(name);
            a.silent = true;
            a.adversary = i == 0;
            es.push(a);
        }
        es.extend(landmarks("landmark", LANDMARKS, 0.05, false));
        World::new(es, 2, 2)
    }

    fn reset(&mut self, world: &mut World, rng: &mut Rng) {
        self.goal = rng.integers(LANDMARKS as u32) as usize;
        self.color(world);
        scatter(world, rng);
    }

    fn obs_dim(&self, _world: &World, i: usize) -> usize {
        let landmarks = self.sensing.landmarks(2..2 + LANDMARKS).slot_count();
        let others = self.sensing.agents(1 - i..2 - i).slot_count();
        if i == 0 {
            2 + 2 * landmarks + 2 * others
        } else {
            2 + 2 + DIM_COLOR + (2 + DIM_COLOR) * landmarks + 2 * others
        }
    }

    fn observe(&self, world: &World, i: usize, out: &mut [f64]) {
        let mut w = ObsWriter::new(out);
        w.push2(world.vel[i]);
        if i == 1 {
            w.push2(world.rel(i, 2 + self.goal));
            w.extend(&world.entities[i].color);
        }
        let all = |_| true;
        let landmarks = self.sensing.landmarks(2..2 + LANDMARKS);
        landmarks.for_each_slot(world, i, all, |s| w.push2(s.rel(world, i)));
        if i == 1 {
            landmarks.for_each_slot(world, i, all, |s| match s.seen {
                Some(l) => w.extend(&world.entities[l].color),
                None => w.zeros(DIM_COLOR),
            });
        }
        let other = self.sensing.agents(1 - i..2 - i);
        other.for_each_slot(world, i, all, |s| w.push2(s.rel(world, i)));
    }

    fn rewards(&self, world: &World, out: &mut [f64]) {
        let goal = 2 + self.goal;
        let good = world.dist(1, goal);
        out[1] = -good;
        let goal_to_adv = {
            let d = world.rel(0, goal);
            (d[0] * d[0] + d[1] * d[1]).sqrt()
        };
        out[0] = good - goal_to_adv;
    }

    fn indicators(&self, world: &World) -> Indicators {
        let d = world.dist(1, 2 + self.goal);
        Indicators {
            collisions: agent_collisions(world, 0..2),
            occupied_landmarks: (d < 0.1) as u32,
            captures: 0,
            min_dist: d,
        }
    }

    fn goals(&self) -> Goals {
        Goals::landmark(self.goal)
    }

    fn set_goals(&mut self, world: &mut World, goals: &Goals) -> Result<(), String> {
        self.goal = super::goal_landmark(goals, LANDMARKS, "simple_push")?;
        self.color(world);
        Ok(())
    }
}
