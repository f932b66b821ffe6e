//! `simple`: one agent that should reach one landmark.
//!
//! Agents: `agent_0` (openai: `agent 0`), size 0.05, no collisions, silent. One landmark
//! `landmark 0`, no collisions. Communication size 0.
//!
//! Actions: `Box(0, 1, (5,))` movement vector, or `Discrete(5)`.
//!
//! Reward (both flavours): minus the squared distance to the landmark,
//! `−‖p_agent − p_landmark‖²`.
//!
//! Observation (4): `[self_vel (2), landmark_rel_position (2)]`, with the relative position
//! `p_landmark − p_agent`.
//!
//! Constructor arguments:
//! - `max_cycles=25`: episode length (truncation); openai flavour: none unless given.
//! - `continuous_actions=false` (mpe2 only): action vectors if true, discrete indices if false;
//!   the openai flavour always takes action vectors.

use super::{landmarks, scatter, set_color, Indicators, ObsWriter, Scenario};
use crate::rng::Rng;
use crate::world::{Entity, World};
use crate::Flavour;

#[derive(Clone, Debug)]
pub(crate) struct Simple {
    pub(crate) flavour: Flavour,
}

impl Scenario for Simple {
    fn make_world(&self) -> World {
        let mut a = Entity::agent(super::agent_name(self.flavour, "agent", 0, 0));
        a.collide = false;
        a.silent = true;
        let mut es = vec![a];
        es.extend(landmarks("landmark", 1, 0.05, false));
        World::new(es, 1, 0)
    }

    fn reset(&mut self, world: &mut World, rng: &mut Rng) {
        set_color(&mut world.entities[0].color, &[0.25, 0.25, 0.25]);
        set_color(&mut world.entities[1].color, &[0.75, 0.25, 0.25]);
        scatter(world, rng);
    }

    fn obs_dim(&self, _world: &World, _i: usize) -> usize {
        4
    }

    fn observe(&self, world: &World, i: usize, out: &mut [f64]) {
        let mut w = ObsWriter::new(out);
        w.push2(world.vel[i]);
        w.push2(world.rel(i, 1));
    }

    fn rewards(&self, world: &World, out: &mut [f64]) {
        let d = world.rel(1, 0);
        out[0] = -(d[0] * d[0] + d[1] * d[1]);
    }

    fn indicators(&self, world: &World) -> Indicators {
        let d = world.dist(0, 1);
        Indicators {
            occupied_landmarks: (d < 0.1) as u32,
            min_dist: d,
            ..Default::default()
        }
    }
}
